"""One simulator, sessions one after another (issue 12): ``wamctl sim serve`` as a HIL peer.

Across processes (``wamctl sim serve --port 0`` in a subprocess, the driver's CLI in this
one) and in process: two gravity-compensation sessions in a row against one simulator, each
activated by the simulated person, each with every joint held (``max_joint_drift_rad`` ≤ 0.02
rad over 10 s) in lockstep, in process real time and across processes in real time; the
pendant and status commands over the control interface; the clock check of ``gravity-comp``.
The real-time runs use a lenient watchdog (and across processes ask for SCHED_FIFO, granted
here, never required): they measure the drift, not this shared VM's lateness. A stall of this VM longer
than the safety board's 50 ms heartbeat is a heartbeat fault, as on the robot; the real-time
tests then do what the person would (press Shift+Idle, which lifts the hold) and run that
session again, at most :data:`ATTEMPTS` times.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tests.emu.conftest import free_port
from wamctl.cli.main import main

pytestmark = [pytest.mark.remote, pytest.mark.timeout(240)]

DRIFT_BOUND = 0.02  # rad, over 10 s (issue 12)
LENIENT = ["--max-missed", "50", "--max-late", "1000000", "--sched-fifo"]
ATTEMPTS = 3
STALLS = ("heartbeat", "WatchdogError")  # what a host stall looks like


def _stalled(error: str) -> bool:
    return any(s in error for s in STALLS)


def _cli(capsys, *argv: str) -> tuple[int, dict]:
    capsys.readouterr()
    rc = main(list(argv))
    out = capsys.readouterr().out.strip().splitlines()
    return rc, json.loads(out[-1]) if out else {}


def _gravity_comp(capsys, url: str, *extra: str) -> dict:
    rc, out = _cli(capsys, "gravity-comp", "--bus", url, "--seconds", "10", "--json",
                   "--activate-timeout", "20", *extra)
    assert rc == 0, out
    return out


def test_two_gravity_comp_sessions_in_a_row_lockstep_across_processes(sim_process, capsys):
    sp = sim_process("--lockstep", "--seed", "4")
    assert sp.info["clock"] == "lockstep"
    for _ in range(2):
        out = _gravity_comp(capsys, sp.spec, "--lockstep")
        assert out["mode"] == "lockstep" and out["sim_clock"] == "lockstep"
        assert out["active_seconds"] == pytest.approx(10.0)
        assert out["max_joint_drift_rad"] <= DRIFT_BOUND
    rc, st = _cli(capsys, "sim", "status", "--port", str(sp.info["port"]), "--json")
    assert rc == 0
    assert st["safety"]["pendant"]["sessions"] == 2
    assert [e[1] for e in st["events"]].count("auto_activate") == 2
    assert st["safety"]["latched_faults"] == []


def test_gravity_comp_refuses_a_clock_mismatch(sim_process, capsys):
    lock = sim_process("--lockstep")
    rc, out = _cli(capsys, "gravity-comp", "--bus", lock.spec, "--seconds", "1", "--json")
    assert rc == 2 and out["error"] == "ConfigurationError"
    assert "runs in lockstep" in out["message"] and "--lockstep" in out["message"]
    real = sim_process()
    rc, out = _cli(capsys, "gravity-comp", "--bus", real.spec, "--seconds", "1", "--json",
                   "--lockstep")
    assert rc == 2 and "real-time simulator" in out["message"]


def test_pendant_and_status_over_the_control_interface(sim_process, capsys):
    sp = sim_process("--lockstep", "--seed", "3", "--scene", "empty")
    port = str(sp.info["port"])
    assert sp.info["control"] == f"http://127.0.0.1:{port}/sim"
    rc, st = _cli(capsys, "sim", "status", "--port", port, "--json")
    assert rc == 0
    assert st["clock"]["kind"] == "lockstep" and st["seed"] == 3 and st["scene"] == "empty"
    assert st["safety"]["mode"] == "IDLE" and st["sim_time"] == 0.0
    assert set(st["pucks"]) == {"1", "2", "3", "4", "5", "6", "7", "10", "11", "12", "13", "14"}
    assert {"frames_in", "frames_out", "bad_frames"} <= set(st["counters"])
    rc, out = _cli(capsys, "sim", "pendant", "estop", "--port", port, "--json")
    assert rc == 0 and out == {"button": "estop", "mode_before": "IDLE", "mode": "ESTOP"}
    rc, st = _cli(capsys, "sim", "status", "--port", port, "--json")
    assert st["safety"]["mode"] == "ESTOP" and st["pucks"]["1"]["stat"] == "OFF"
    assert st["safety"]["pendant"]["display"] == "E"
    rc, out = _cli(capsys, "sim", "pendant", "reset", "--port", port, "--json")
    assert out["mode"] == "IDLE"
    rc, out = _cli(capsys, "sim", "pendant", "activate", "--port", port, "--json")
    assert out["mode"] == "ACTIVE"
    capsys.readouterr()
    assert main(["sim", "status", "--port", port]) == 0
    text = capsys.readouterr().out
    assert "lockstep" in text and "ACTIVE" in text and "frames in" in text


def test_no_simulator_and_a_busy_port_are_one_line(sim_process, capsys):
    port = free_port()
    capsys.readouterr()
    assert main(["sim", "status", "--port", str(port)]) == 3  # a bus error: nobody listens
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "no simulator on 127.0.0.1" in err
    sp = sim_process("--lockstep")
    busy = subprocess.run(
        [sys.executable, "-m", "wamctl", "sim", "serve", "--port", str(sp.info["port"])],
        capture_output=True, text=True, timeout=60,
    )
    assert busy.returncode == 2
    assert len(busy.stderr.strip().splitlines()) == 1
    assert "already in use" in busy.stderr  # the CLI checks the port before it starts


@pytest.mark.slow
def test_two_sessions_in_a_row_real_time_across_processes(sim_process, capsys):
    sp = sim_process("--seed", "5", "--sched-fifo")  # requested, not required
    assert sp.info["clock"] == "realtime"
    port = str(sp.info["port"])
    for _ in range(2):
        for _attempt in range(ATTEMPTS):
            rc, out = _cli(capsys, "gravity-comp", "--bus", sp.spec, "--seconds", "10", "--json",
                           "--activate-timeout", "20", *LENIENT)
            if rc == 0 or not _stalled(out.get("message", "") + out.get("error", "")):
                break
            assert _cli(capsys, "sim", "pendant", "idle", "--port", port, "--json")[0] == 0
        assert rc == 0, out
        assert out["mode"] == "realtime" and out["sim_clock"] == "realtime"
        assert out["active_seconds"] == pytest.approx(10.0)
        assert out["max_joint_drift_rad"] <= DRIFT_BOUND, out


def _session(server, clock, seconds: float = 10.0) -> dict:
    from wamctl.bus import Dispatcher, open_bus
    from wamctl.control import Watchdog
    from wamctl.control.apps import run_gravity_compensation
    from wamctl.dynamics import WamDynamics
    from wamctl.robot import connect

    bus = open_bus(server.channel)
    d = Dispatcher(bus)
    try:
        robot = connect(d, wake_settle=0.05, ft=False, probe_window=1.0)  # a loaded host
        return run_gravity_compensation(
            robot.wam, seconds=seconds, clock=clock, dynamics=WamDynamics(),
            watchdog=Watchdog(max_missed=50, max_late=10**6), activate_timeout=20.0)
    finally:
        d.close()
        bus.shutdown()


def test_two_sessions_in_a_row_lockstep_in_process(sim_server):
    from wamctl.control import LockstepClock

    server = sim_server(lockstep=True, seed=6)
    for n in (1, 2):
        res = _session(server, LockstepClock())
        assert res["active_seconds"] == pytest.approx(10.0)
        assert res["max_joint_drift_rad"] <= DRIFT_BOUND
        assert server.safety.sessions == n
    assert server.safety.state()["latched_faults"] == []


@pytest.mark.slow
def test_two_sessions_in_a_row_real_time_in_process(sim_server):
    from wamctl.control import RealTimeClock

    from wamctl.errors import SafetyFault, WatchdogError

    server = sim_server(lockstep=False, seed=7)
    done = 0
    stalls: list[str] = []
    for _attempt in range(2 * ATTEMPTS):
        try:
            res = _session(server, RealTimeClock(spin=350e-6))
        except (SafetyFault, WatchdogError) as exc:
            assert _stalled(f"{type(exc).__name__} {exc}"), exc
            stalls.append(f"{type(exc).__name__}: {exc}")
            server.press_pendant("idle")
            continue
        assert res["active_seconds"] == pytest.approx(10.0)
        assert res["max_joint_drift_rad"] <= DRIFT_BOUND, {
            k: res.get(k) for k in ("max_joint_drift_rad", "q_start", "q_end", "late_ticks",
                                    "missed_replies", "skipped_deadlines", "lateness_us")}
        done += 1
        if done == 2:
            break
    assert done == 2, stalls


def test_no_press_names_the_pendant_command(sim_process, capsys):
    sp = sim_process("--lockstep", "--auto-activate", "off")
    rc, out = _cli(capsys, "gravity-comp", "--bus", sp.spec, "--lockstep", "--seconds", "1",
                   "--json", "--activate-timeout", "1")
    assert rc == 4 and out["error"] == "SafetyFault"  # the documented safety-fault exit
    assert f"wamctl sim pendant activate --port {sp.info['port']}" in out["message"]

"""The shared CLI machinery: exit codes, validators, guarded stops, wrong simulator state."""

from __future__ import annotations

import argparse
import os
import socket

import can
import numpy as np
import pytest

from tests.cli.conftest import SIM
from wamctl.cli import common as C
from wamctl.errors import (
    BusError,
    ConfigurationError,
    ControlError,
    DiscoveryError,
    ProtocolError,
    PuckTimeoutError,
    SafetyFault,
    UnsupportedPropertyError,
    WakeError,
    WatchdogError,
)

pytestmark = pytest.mark.timeout(60)


@pytest.mark.parametrize("exc,code", [
    (ConfigurationError("x"), 2), (UnsupportedPropertyError("x"), 2),
    (BusError("x"), 3), (PuckTimeoutError("x"), 3), (ProtocolError("x"), 3), (WakeError("x"), 3),
    (DiscoveryError("x"), 3), (C.RobotStateError("x"), 3),
    (SafetyFault("x"), 4), (WatchdogError("x"), 4), (ControlError("x"), 4),
    (KeyboardInterrupt(), 130), (BrokenPipeError(), 141), (PermissionError(13, "denied"), 1),
])
def test_exit_codes(exc, code):
    assert C.exit_code_for(exc) == code


class _Arm:
    def __init__(self):
        self.stopped = 0

    def safe_stop(self):
        self.stopped += 1
        return True


def _session_args(**kw):
    return argparse.Namespace(command="fake", json=False, bus="virtual:cli-common-" + str(os.getpid()),
                              sim=False, **kw)


@pytest.mark.parametrize("exc,code", [(SafetyFault("torque fault on J3", code="torque"), 4),
                                      (KeyboardInterrupt("SIGTERM"), 130),
                                      (BusError("bus gone"), 3)])
def test_a_guarded_arm_is_stopped_and_the_line_says_so(capsys, exc, code):
    arm = _Arm()

    def run(args):
        with C.bus_session(args) as session:
            session.guard(arm)
            raise exc

    rc = C.run_command(_session_args(func=run))
    err = capsys.readouterr().err
    assert rc == code and arm.stopped == 1
    assert len(err.strip().splitlines()) == 1 and "arm stopped: zero torque, MODE IDLE" in err


def test_nothing_guarded_says_no_torque(capsys):
    def run(args):
        raise KeyboardInterrupt()

    assert C.run_command(_session_args(func=run)) == 130
    assert "no torque was commanded" in capsys.readouterr().err


def test_json_output_is_valid_json_with_missing_readings(capsys):
    import json

    C.emit(argparse.Namespace(json=True), {"q": np.array([1.0, np.nan]), "t": float("inf"), "n": 1})
    assert json.loads(capsys.readouterr().out) == {"q": [1.0, None], "t": None, "n": 1}


def test_validators():
    assert C.finite_float("1.5") == 1.5
    for bad in ("nan", "inf", "-inf", "x", ""):
        with pytest.raises(argparse.ArgumentTypeError):
            C.finite_float(bad)
    f = C.float_in(0, 10, low_open=True, name="rate")
    assert f("10") == 10
    for bad in ("0", "10.01", "nan"):
        with pytest.raises(argparse.ArgumentTypeError):
            f(bad)
    assert C.int_in(1, 31)("0x1f") == 31
    with pytest.raises(argparse.ArgumentTypeError):
        C.port_arg()("65536")
    with pytest.raises(argparse.ArgumentTypeError):
        C.bus_spec_arg("remote:ws://127.0.0.1:0/")


def test_joint_and_hand_checks():
    from wamctl.models.config import HOME_WAM7W, JOINT_LIMITS

    C.check_joint_values(HOME_WAM7W, "wam7w")
    q = np.array(HOME_WAM7W, dtype=float)
    q[3] = JOINT_LIMITS[3][1] + 1e-6
    with pytest.raises(ConfigurationError, match="joint 4"):
        C.check_joint_values(q, "wam7w")
    with pytest.raises(ConfigurationError, match="4 values"):
        C.check_joint_values([0, 0, 0], "wam4")
    C.check_hand_radians([0, 1, 2.4, 3.1])
    with pytest.raises(ConfigurationError, match="F2"):
        C.check_hand_radians([0, -0.01, 0, 0])
    C.check_hand_counts([0, 195000, 0, 35000])
    with pytest.raises(ConfigurationError, match="SPREAD"):
        C.check_hand_counts([0, 0, 0, 40000])


def test_check_writable_probes_and_leaves_nothing(tmp_path):
    C.check_writable(tmp_path / "a.toml")
    C.check_writable(tmp_path / "new-dir", directory=True)
    assert sorted(os.listdir(tmp_path)) == ["new-dir"] and os.listdir(tmp_path / "new-dir") == []
    with pytest.raises(ConfigurationError, match="does not exist"):
        C.check_writable(tmp_path / "no" / "a.toml")
    with pytest.raises(ConfigurationError, match="directory"):
        C.check_writable(tmp_path)
    with pytest.raises(ConfigurationError):
        C.check_writable("/proc/version")  # exists, not writable even for root


def test_check_port_free():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen()
    try:
        with pytest.raises(ConfigurationError, match="in use"):
            C.check_port_free(s.getsockname()[1])
    finally:
        s.close()
    assert C.check_port_free(0) == 0


def test_monitor_velocities_use_simulated_time_in_lockstep(cli):
    from wamctl.simulation import SimServer

    channel = f"cli-monitor-{os.getpid()}"
    server = SimServer(f"virtual:{channel}", lockstep=True, seed=0, hand=False)
    server.start()
    try:
        # the unpowered arm rests until first driven: the test moves its joints itself, along
        # a ramp in simulated time (a step hook of the world), so the encoders change each tick
        world = server.world
        q0 = world.arm_joint_positions().copy()

        def ramp(w):
            w.set_arm_joint_positions(q0 + 0.2 * w.time)

        world.add_step_hook(ramp)
        r = cli("monitor", "--count", "40", "--json", "--bus", f"virtual:{channel}")
    finally:
        server.stop()
    assert r.code == 0, r.err
    samples = r.json_lines()
    q = np.array([s["q"] for s in samples])
    dq = np.array([s["dq"] for s in samples])
    t = np.array([s["t"] for s in samples])
    np.testing.assert_allclose(np.diff(t), 0.002, atol=1e-9)
    moving = np.abs(np.diff(q, axis=0)).max() > 0
    assert moving, "the pushed arm must move"
    np.testing.assert_allclose(dq[1:], np.diff(q, axis=0) / 0.002, rtol=1e-6, atol=1e-9)


def test_commands_refuse_an_already_active_simulator(cli):
    from wamctl.simulation import SimServer

    channel = f"cli-active-{os.getpid()}"
    server = SimServer(f"virtual:{channel}", lockstep=True, seed=0, hand=False, auto_activate=False)
    server.start()
    tap = can.Bus(interface="virtual", channel=channel)
    try:
        server.pendant.press("shift_activate")
        for argv in (["gravity-comp", "--seconds", "1"], ["zero", "--yes", "--force"]):
            r = cli(*argv, "--bus", f"virtual:{channel}")
            assert r.code == 3, r
            assert len(r.err_lines) == 1 and "already ACTIVE" in r.err
        sent = []
        while (m := tap.recv(0.0)) is not None:
            sent.append(m)
        # nothing was written to the arm: only the GETs that read the safety puck's state
        assert sent and all(len(m.data) == 1 for m in sent if m.arbitration_id & 0x3E0 == 0)
    finally:
        tap.shutdown()
        server.stop()

"""The simulated pendant and the person behind it (issue 12): per-session auto-activation,
the hold after a fault or an E-stop, the pendant verbs, the resting arm, ``status()`` and the
clock signature, in process (lockstep unless said otherwise)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from sim_bus.control import handle_request
from wamctl.models import config as C
from wamctl.puck import sim_clock
from wamctl.puck.ids import ARM_IDS

pytestmark = pytest.mark.timeout(60)

IDLE, ACTIVE, ESTOP = 1, 2, 0


def _wake_and_zero(h) -> None:
    """What ``connect`` does on a fresh arm: wake, MODE IDLE, zero at home, ZERO := 1."""
    h.wake(list(ARM_IDS))
    h.set(4, "MODE", 0, group=True)
    h.set(10, "IFAULT", 5)
    counts = C.J2MP_WAM7W @ np.asarray(C.HOME_WAM7W) * 4096 / (2 * math.pi)
    for n, c in zip(ARM_IDS, counts, strict=True):
        h.set(n, "P", math.floor(c))
    h.set(10, "ZERO", 1)


def _end_session(h) -> None:
    """The driver's clean stop: MODE IDLE to every arm puck (then it closes)."""
    h.set_blocking(1, "MODE", 0)  # puck 1 confirms the order of the frames
    h.set(4, "MODE", 0, group=True)
    h.get(1, "STAT")


def _next_session(h) -> int:
    """A new driver session on an arm already zeroed: MODE IDLE to group 4, GET ZERO."""
    h.set(4, "MODE", 0, group=True)
    return h.get(10, "ZERO")


def _events(server, kind: str) -> int:
    return [e[1] for e in server.events].count(kind)


def test_per_session_activates_every_session(sim_server, host):
    server = sim_server(lockstep=True, seed=1)
    h = host(server.channel)
    _wake_and_zero(h)
    for _ in range(5):
        h.tick()
    assert h.get(10, "MODE") == ACTIVE
    for session in range(2, 4):
        _end_session(h)
        assert h.get(10, "MODE") == ACTIVE  # lockstep: no time passed, no heartbeat gap
        assert _next_session(h) == 1  # the new session finds ZERO = 1 ...
        assert h.get(10, "MODE") == IDLE  # ... and the person first pressed Shift+Idle
        for _ in range(4):
            h.tick()
        assert h.get(10, "MODE") == IDLE  # 5 cycles, not 4
        h.tick()
        assert h.get(10, "MODE") == ACTIVE
        assert [h.get(n, "MODE") for n in ARM_IDS] == [2] * 7
        assert _events(server, "auto_activate") == session
    assert not server.safety.auto_hold


def test_per_zeroing_activates_once(sim_server, host):
    server = sim_server(lockstep=True, seed=1, auto_activate="per-zeroing")
    h = host(server.channel)
    _wake_and_zero(h)
    for _ in range(5):
        h.tick()
    assert h.get(10, "MODE") == ACTIVE
    _end_session(h)
    server.pendant.press("idle")
    assert _next_session(h) == 1
    for _ in range(10):
        h.tick()
    assert h.get(10, "MODE") == IDLE
    assert _events(server, "auto_activate") == 1


def test_off_never_activates(sim_server, host):
    server = sim_server(lockstep=True, seed=1, auto_activate="off")
    h = host(server.channel)
    _wake_and_zero(h)
    for _ in range(10):
        h.tick()
    assert h.get(10, "MODE") == IDLE
    server.pendant.press("activate")
    assert h.get(10, "MODE") == ACTIVE


def test_unknown_policy_is_refused(sim_server):
    with pytest.raises(ValueError, match="auto-activate policy"):
        sim_server(lockstep=True, auto_activate="sometimes")


def test_after_a_fault_it_waits_for_a_press(sim_server, host):
    server = sim_server(lockstep=True, seed=2)
    h = host(server.channel)
    _wake_and_zero(h)
    for _ in range(5):
        h.tick()
    assert h.get(10, "MODE") == ACTIVE
    h.tick([0, 0, 0, 0, 0, 0, 6000])  # above TL2 = 5204: torque fault
    assert h.get(10, "MODE") == IDLE
    assert server.safety.auto_hold
    _end_session(h)
    assert _next_session(h) == 1
    for _ in range(20):
        h.tick()
    assert h.get(10, "MODE") == IDLE  # no automatic press after a fault
    assert server.status()["safety"]["pendant"]["auto_hold"]
    server.press_pendant("activate")
    assert h.get(10, "MODE") == ACTIVE
    assert not server.safety.auto_hold
    # the person pressed: the next session is activated automatically again
    _end_session(h)
    assert _next_session(h) == 1
    for _ in range(5):
        h.tick()
    assert h.get(10, "MODE") == ACTIVE


def test_estop_and_reset_from_the_pendant(sim_server, host):
    server = sim_server(lockstep=True, seed=3)
    h = host(server.channel)
    _wake_and_zero(h)
    for _ in range(6):
        h.tick()  # activated on the 5th, driven (left its rest) on the 6th
    assert not server.resting
    out = server.press_pendant("estop")
    assert out == {"button": "estop", "mode_before": "ACTIVE", "mode": "ESTOP"}
    assert h.get(10, "MODE") == ESTOP and h.get(10, "ZERO") == 0
    assert all(not p.powered for p in server.arm_pucks)
    assert server.status()["pucks"]["1"]["stat"] == "OFF"
    # the unpowered arm sinks; reset puts it back home, at rest, pucks in RESET
    server.advance(500)
    assert np.abs(server.world.arm_joint_positions() - C.HOME_WAM7W).max() > 1e-3
    out = server.press_pendant("reset")
    assert out["mode"] == "IDLE" and h.get(10, "MODE") == IDLE
    assert np.abs(server.world.arm_joint_positions() - C.HOME_WAM7W).max() < 1e-9
    assert server.resting and not server.safety.auto_hold
    assert server.status()["pucks"]["1"]["stat"] == "RESET"
    # and the next session (wake, zero, 5 cycles) is activated
    _wake_and_zero(h)
    for _ in range(5):
        h.tick()
    assert h.get(10, "MODE") == ACTIVE


def test_pendant_verbs_and_unknown_buttons(sim_server):
    server = sim_server(lockstep=True)
    with pytest.raises(ValueError, match="unknown pendant button"):
        server.press_pendant("jump")
    assert server.press_pendant("idle")["mode"] == "IDLE"
    assert server.press_pendant("activate")["mode"] == "ACTIVE"  # the board allows it unzeroed
    assert server.press_pendant("idle")["mode"] == "IDLE"
    assert server.safety.last_press[1:] == ("shift_idle", "person")


def test_the_arm_rests_until_first_driven(sim_server, host):
    server = sim_server(lockstep=True, seed=4)
    h = host(server.channel)
    q0 = server.world.arm_joint_positions()
    server.advance(2500)  # 5 s with the pucks unpowered-then-IDLE: nobody holds the wrist
    _wake_and_zero(h)
    server.advance(2500)
    assert np.abs(server.world.arm_joint_positions() - q0).max() < 1e-4
    assert server.resting
    for _ in range(5):
        h.tick()  # auto-activation: TORQUE, released
    server.advance(1)
    assert not server.resting
    _end_session(h)  # IDLE again: resistive braking only, the wrist sinks
    q1 = server.world.arm_joint_positions()
    server.advance(1000)
    assert np.abs(server.world.arm_joint_positions() - q1)[4:].max() > 1e-3
    assert _events(server, "arm_released") == 1


def test_clock_signature_on_the_safety_puck(sim_server, host):
    for lockstep, code in ((True, sim_clock.CLOCK_LOCKSTEP), (False, sim_clock.CLOCK_REALTIME)):
        server = sim_server(lockstep=lockstep)
        h = host(server.channel)
        assert h.get(10, sim_clock.SIGNATURE_PROP) == sim_clock.SIGNATURE
        assert h.get(10, sim_clock.CLOCK_PROP) == code
        h.set_blocking(10, sim_clock.CLOCK_PROP, 0)  # read-only
        assert h.get(10, sim_clock.CLOCK_PROP) == code
        got = sim_clock.peer_clock(lambda n, h=h: h.get(10, n))
        assert got == ("lockstep" if lockstep else "realtime")
    assert sim_clock.peer_clock(lambda n: 0) is None
    assert sim_clock.peer_clock(lambda n: (_ for _ in ()).throw(TimeoutError())) is None


def test_status_shows_clock_safety_pucks_faults_counters(sim_server, host):
    server = sim_server(lockstep=True, seed=5, scene="empty")
    h = host(server.channel)
    _wake_and_zero(h)
    for _ in range(3):
        h.tick()
    server.faults.silent.add(12)
    st = server.status()
    assert st["clock"]["kind"] == "lockstep" and st["clock"]["control_period"] == 0.002
    assert st["scene"] == "empty" and st["seed"] == 5
    assert st["sim_time"] == pytest.approx(3 * 0.002)
    saf = st["safety"]
    assert saf["mode"] == "IDLE" and saf["zero"] == 1
    assert saf["pendant"]["auto_activate"] == "per-session"
    assert saf["pendant"]["waiting_cycles"] == 2
    assert st["pucks"]["1"] == {"stat": "READY", "mode": "IDLE"}
    assert st["pucks"]["10"] == {"stat": "READY"}
    assert st["faults"] == {"silent": [12]}
    assert st["counters"]["ticks"] == 3 and st["counters"]["frames_in"] > 10
    assert st["counters"]["bad_frames"] == 0
    assert st["arm_resting"]  # not yet driven


def test_control_requests(sim_server):
    server = sim_server(lockstep=True)
    assert handle_request(server, {"cmd": "status"})["status"]["seed"] == 0
    assert handle_request(server, {"cmd": "pendant", "button": "estop"})["pendant"]["mode"] == (
        "ESTOP"
    )
    bad = [
        handle_request(server, {"cmd": "pendant", "button": "jump"}),
        handle_request(server, {"cmd": "pendant"}),
        handle_request(server, {"cmd": "fly"}),
        handle_request(server, ["status"]),
    ]
    assert all(not b["ok"] and "\n" not in b["error"] for b in bad)


def test_realtime_clean_end_is_a_session_end_not_a_heartbeat_fault(sim_server, host):
    server = sim_server(lockstep=False, seed=6)
    h = host(server.channel)
    _wake_and_zero(h)
    deadline = time.monotonic() + 10.0
    while h.get(10, "MODE") != ACTIVE:  # the loop runs until the auto-activation
        assert time.monotonic() < deadline, "no auto-activation"
        h.tick()
        time.sleep(0.002)
    for _ in range(5):
        h.tick()
    _end_session(h)  # ... and the driver leaves: the replies stop
    while h.get(10, "MODE") != IDLE:
        assert time.monotonic() < deadline + 10.0, "the board stayed ACTIVE"
        time.sleep(0.02)
    assert server.safety.state()["latched_faults"] == []
    assert not server.safety.auto_hold
    assert _events(server, "session_end") == 1 and _events(server, "fault") == 0
    # the same gap with the arm still in TORQUE (a driver that died) is a heartbeat fault
    assert _next_session(h) == 1
    while h.get(10, "MODE") != ACTIVE:
        assert time.monotonic() < deadline + 20.0, "no second auto-activation"
        h.tick()
        time.sleep(0.002)
    for _ in range(5):
        h.tick()
    while h.get(10, "MODE") != IDLE:
        assert time.monotonic() < deadline + 30.0, "no heartbeat fault"
        time.sleep(0.02)
    assert server.safety.state()["latched_faults"] == ["heartbeat"]
    assert server.safety.auto_hold

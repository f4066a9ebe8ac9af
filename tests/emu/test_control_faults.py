"""Faults against the emulator: a stopped control thread (heartbeat), missed replies (watchdog),
a torque over TL2 and an E-stop (SafetyFault to the caller)."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from wamctl.control import (
    GravityCompensation,
    LockstepClock,
    LoopRunner,
    RealTimeClock,
    Watchdog,
)
from wamctl.control.apps import arm_estimator, arm_torque_limits
from wamctl.errors import SafetyFault, WatchdogError
from wamctl.puck.properties import MotorMode, SafetyMode

pytestmark = pytest.mark.timeout(120)


class Hang:
    """A block that blocks the control thread once ``trigger`` is set, until ``release``."""

    def __init__(self) -> None:
        self.trigger = threading.Event()
        self.release = threading.Event()
        self.hung = threading.Event()

    def update(self, state):
        if self.trigger.is_set() and not self.release.is_set():
            self.hung.set()
            self.release.wait(10.0)
        return state.command


class Kick:
    """Adds ``tau`` once, on tick ``at``; remembers when."""

    def __init__(self, tau, at: int) -> None:
        self.tau = np.asarray(tau, dtype=float)
        self.at = at
        self.sent_tick = None

    def update(self, state):
        if state.tick == self.at:
            self.sent_tick = state.tick
            return state.command + self.tau
        return state.command


class Press:
    """Presses a pendant button on tick ``at`` (from the control thread)."""

    def __init__(self, server, button: str, at: int) -> None:
        self.server, self.button, self.at = server, button, at

    def update(self, state):
        if state.tick == self.at:
            self.server.pendant.press(self.button)
        return state.command


def _arm_modes(server):
    with server.lock:
        return [int(p.values["MODE"]) for p in server.arm_pucks]


def _safety_mode(server):
    with server.lock:
        return int(server.safety.values["MODE"])


def test_stopped_control_thread_heartbeat_faults_the_pucks_to_idle(robot_on, dyn):
    """Real time: the loop hangs; the safety puck misses the position stream and drops the
    arm to IDLE; when the loop wakes up it sees the fault and raises SafetyFault."""
    server, robot = robot_on(lockstep=False, activate=False)
    wam = robot.wam
    hang = Hang()
    runner = LoopRunner(
        wam, [GravityCompensation(dyn), hang, arm_torque_limits(wam)],
        RealTimeClock(freeze_gc=False), estimator=arm_estimator(wam, 0.002),
        watchdog=Watchdog(max_missed=50, max_late=10_000), require_active=False,
        activate_timeout=10.0,
    )
    runner.start()
    try:
        deadline = time.monotonic() + 10.0
        while not runner.state.armed and time.monotonic() < deadline and runner.running:
            time.sleep(0.01)
        assert runner.state.armed, "the simulator did not auto-activate"
        time.sleep(0.1)  # floating under control
        assert _safety_mode(server) == SafetyMode.ACTIVE
        assert all(m == MotorMode.TORQUE for m in _arm_modes(server))
        hang.trigger.set()
        assert hang.hung.wait(2.0)
        t_hung = time.monotonic()
        while _safety_mode(server) == SafetyMode.ACTIVE and time.monotonic() - t_hung < 2.0:
            time.sleep(0.005)
        latency = time.monotonic() - t_hung
        assert _safety_mode(server) == SafetyMode.IDLE
        assert all(m == MotorMode.IDLE for m in _arm_modes(server))
        assert latency < 1.0  # 50 ms simulated timeout, + wall-clock slack on a busy VM
        assert any(kind == "fault" or "heartbeat" in detail for _, kind, detail in server.events)
    finally:
        hang.release.set()
    with pytest.raises(SafetyFault) as ei:
        runner.join(10.0)
    assert ei.value.code == "heartbeat"
    assert runner.stopped_safely


def test_silent_puck_trips_the_watchdog(robot_on, dyn):
    server, robot = robot_on(seed=1)
    wam = robot.wam
    at = {}

    def on_tick(st):
        if st.tick == 100:
            server.faults.silent.add(5)
            at["tick"] = st.tick

    runner = LoopRunner(wam, [GravityCompensation(dyn), arm_torque_limits(wam)],
                        LockstepClock(reply_timeout=0.02), estimator=arm_estimator(wam, 0.002),
                        watchdog=Watchdog(max_missed=5), on_tick=on_tick)
    with pytest.raises(WatchdogError, match="missing position replies"):
        runner.run(seconds=5.0, timeout=60)
    assert runner.stats.ticks == 105  # five ticks after the puck went silent
    assert runner.stats.missed_replies == 5 and runner.stopped_safely
    modes = _arm_modes(server)
    assert all(m == MotorMode.IDLE for i, m in enumerate(modes) if i != 4)  # the silent one ignores us


def test_drop_rate_trips_the_watchdog_and_isolated_drops_do_not(robot_on, dyn):
    server, robot = robot_on(seed=2)
    wam = robot.wam
    server.faults.drop_rate = 0.003  # ~2 % of ticks lose a reply: isolated, tolerated
    # a dropped reply costs the whole wait (wall time, ~20 of them here), but a wait of 20 ms
    # turns slow replies on a busy machine into misses that are not isolated: 0.25 s
    runner = LoopRunner(wam, [GravityCompensation(dyn), arm_torque_limits(wam)],
                        LockstepClock(reply_timeout=0.25), estimator=arm_estimator(wam, 0.002),
                        watchdog=Watchdog(max_missed=5))
    s = runner.run(seconds=2.0, timeout=60)
    assert s["ticks"] == 1000 and s["missed_replies"] > 0
    # heavy loss: five ticks in a row with a missing reply come quickly
    server2, robot2 = robot_on(seed=3)
    wam2 = robot2.wam
    server2.faults.drop_rate = 0.4
    runner2 = LoopRunner(wam2, [GravityCompensation(dyn), arm_torque_limits(wam2)],
                         LockstepClock(reply_timeout=0.02), estimator=arm_estimator(wam2, 0.002),
                         watchdog=Watchdog(max_missed=5))
    with pytest.raises(WatchdogError):
        runner2.run(seconds=5.0, timeout=60)
    assert runner2.stats.ticks < 200 and runner2.stopped_safely


def test_torque_over_tl2_raises_safety_fault_within_two_ticks(robot_on, dyn):
    server, robot = robot_on(seed=4)
    wam = robot.wam
    tl2 = robot.safety.puck.get("TL2")
    pt = np.zeros(7)
    pt[1] = tl2 + 500  # puck 2 over the torque fault level
    kick = Kick(wam.transmission.pt2jt @ pt, at=200)
    runner = LoopRunner(wam, [GravityCompensation(dyn), kick], LockstepClock(),
                        estimator=arm_estimator(wam, 0.002))
    with pytest.raises(SafetyFault) as ei:
        runner.run(seconds=5.0, timeout=60)
    assert ei.value.code == "torque"
    assert kick.sent_tick == 200
    assert runner.state.tick - kick.sent_tick <= 2  # the tick that raised
    assert _safety_mode(server) == SafetyMode.IDLE
    assert all(m == MotorMode.IDLE for m in _arm_modes(server))


def test_estop_during_the_loop_raises_safety_fault(robot_on, dyn):
    server, robot = robot_on(seed=6)
    wam = robot.wam
    runner = LoopRunner(wam, [GravityCompensation(dyn), Press(server, "estop", at=50)],
                        LockstepClock(reply_timeout=0.02), estimator=arm_estimator(wam, 0.002))
    with pytest.raises(SafetyFault) as ei:
        runner.run(seconds=5.0, timeout=60)
    assert ei.value.code == "estop"
    assert runner.state.tick <= 52

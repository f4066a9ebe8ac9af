"""LoopRunner / ManualRunner / clocks / stats / watchdog against a fake robot io (no bus)."""

from __future__ import annotations

import gc
import threading
import time

import numpy as np
import pytest

from wamctl.control import (
    SAFETY_ACTIVE,
    SAFETY_ESTOP,
    SAFETY_IDLE,
    GravityCompensation,
    LockstepClock,
    LoopRunner,
    ManualRunner,
    RealTimeClock,
    TickStats,
    TorqueLimits,
    Watchdog,
)
from wamctl.control.testing import FakeArm, PendulumModel
from wamctl.errors import ConfigurationError, ControlError, SafetyFault, WatchdogError

#: These tests check the runner's thread handling and accounting, not the machine: a busy core
#: (other processes, the suite under load) stalls the thread for tens of ms, which the default
#: watchdog rightly treats as a fault. So they run with a watchdog that only counts.
PATIENT = {"max_late": 10**9, "max_missed": 10**9}


class NaNBlock:
    def __init__(self, at: int) -> None:
        self.at = at

    def update(self, state):
        if state.tick >= self.at:
            return np.full(state.n, np.nan)
        return state.command


class ConstantTorque:
    def __init__(self, tau) -> None:
        self.tau = np.asarray(tau, dtype=float)

    def update(self, state):
        return state.command + self.tau


def _arm(**kw):
    kw.setdefault("damping", 0.5)
    return FakeArm(7, **kw)


def test_manual_gravity_comp_holds_pendulums():
    arm = _arm(q0=np.linspace(-1, 1, 7))
    r = ManualRunner(arm, [GravityCompensation(arm.model), TorqueLimits(np.full(7, 50.0))])
    r.step(1000)
    assert np.max(np.abs(arm.q - np.linspace(-1, 1, 7))) < 0.03  # the first tick is unpowered
    s = r.summary()
    assert s["ticks"] == 1000 and s["missed_replies"] == 0 and s["late_ticks"] == 0
    assert arm.commands == 1000


def test_without_compensation_it_falls():
    arm = _arm(q0=np.full(7, 0.5))
    r = ManualRunner(arm, [])
    r.step(200)
    assert np.all(arm.q < 0.4)


def test_missed_replies_trip_the_watchdog_and_stop_safely():
    arm = _arm()
    r = ManualRunner(arm, [GravityCompensation(arm.model)], watchdog=Watchdog(max_missed=3))
    r.step(10)
    arm.drop = 1
    r.step(2)  # two in a row: not yet
    assert arm.safe_stops == 0
    with pytest.raises(WatchdogError, match="missing position replies"):
        r.step(1)
    assert arm.safe_stops >= 1 and arm.mode == "idle" and r.stopped_safely
    assert r.stats.missed_replies == 3 and r.stats.missed_reply_ticks == 3
    with pytest.raises(ConfigurationError):
        r.step(1)  # a dead runner refuses to go on


def test_an_isolated_missed_reply_resets_the_streak():
    arm = _arm()
    r = ManualRunner(arm, [GravityCompensation(arm.model)], watchdog=Watchdog(max_missed=3))
    for _ in range(10):
        arm.drop = 1
        r.step(2)
        arm.drop = 0
        r.step(1)
    assert r.stats.missed_reply_ticks == 20 and arm.safe_stops == 0


def test_late_ticks_trip_the_watchdog():
    arm = _arm()
    r = ManualRunner(arm, [GravityCompensation(arm.model)], watchdog=Watchdog(max_late=5))
    r.lateness = 0.0015  # > half a period: late, no release point skipped
    r.step(4)
    assert r.stats.late_ticks == 4
    with pytest.raises(WatchdogError, match="late ticks in a row"):
        r.step(1)
    assert arm.mode == "idle"


def test_a_stall_counts_its_skipped_deadlines():
    arm = _arm()
    r = ManualRunner(arm, [], watchdog=Watchdog(max_late=10))
    r.step(3)
    r.lateness = 0.0125  # one tick waking 12.5 ms late: 6 release points skipped
    r.step(1)
    assert r.stats.skipped == 6 and r.watchdog.late_streak == 7
    r.lateness = 0.0
    r.step(1)
    assert r.watchdog.late_streak == 0
    r.lateness = 0.025  # 12 skipped + 1 -> over 10
    with pytest.raises(WatchdogError):
        r.step(1)


@pytest.mark.parametrize(("mode", "code"), [(SAFETY_IDLE, "idle"), (SAFETY_ESTOP, "estop")])
def test_safety_drop_raises_safety_fault(mode, code):
    arm = _arm()
    r = ManualRunner(arm, [GravityCompensation(arm.model)])
    r.step(5)
    arm.safety_mode = mode
    with pytest.raises(SafetyFault) as ei:
        r.step(1)
    assert ei.value.code == code
    assert arm.safe_stops >= 1


def test_fault_reason_callback_names_the_cause():
    arm = _arm()
    r = ManualRunner(arm, [], fault_reason=lambda: ("torque fault (test)", "torque"))
    r.step(2)
    arm.safety_mode = SAFETY_IDLE
    with pytest.raises(SafetyFault, match="torque fault") as ei:
        r.step(1)
    assert ei.value.code == "torque"


def test_torque_over_the_fault_level_is_caught_within_two_ticks():
    arm = _arm()
    arm.torque_fault = 30.0
    blocks = [GravityCompensation(arm.model), ConstantTorque(np.zeros(7))]
    r = ManualRunner(arm, blocks)
    r.step(5)
    blocks[1].tau[1] = 40.0  # over the fault level from the next tick on
    sent_before = arm.commands
    with pytest.raises(SafetyFault):
        r.step(2)
    assert arm.commands - sent_before == 1  # the offending tick sent it; the next one faulted


def test_not_active_at_start_is_refused():
    arm = _arm()
    arm.safety_mode = SAFETY_IDLE
    r = ManualRunner(arm, [GravityCompensation(arm.model)])
    with pytest.raises(SafetyFault, match="not ACTIVE"):
        r.step(1)
    assert arm.commands == 0


def test_not_active_allowed_when_not_required():
    arm = _arm()
    arm.safety_mode = SAFETY_IDLE
    r = ManualRunner(arm, [], require_active=False)
    r.step(3)
    assert arm.commands == 3


def test_nan_command_is_refused_and_never_sent():
    arm = _arm()
    r = ManualRunner(arm, [GravityCompensation(arm.model), NaNBlock(at=3)])
    r.step(3)
    with pytest.raises(ControlError, match="non-finite"):
        r.step(1)
    assert np.isfinite(arm.last_command).all() and arm.mode == "idle"


def test_torque_limits_refuse_nan_before_the_runner():
    arm = _arm()
    r = ManualRunner(arm, [NaNBlock(at=0), TorqueLimits()])
    with pytest.raises(ControlError):
        r.step(1)


def test_bad_block_and_settings():
    arm = _arm()
    with pytest.raises(ConfigurationError):
        ManualRunner(arm, [object()])
    with pytest.raises(ConfigurationError):
        ManualRunner(arm, [], period=0.0)
    with pytest.raises(ConfigurationError):
        ManualRunner(arm, [], on_stop="explode")


def test_clean_stop_puts_the_arm_idle():
    arm = _arm()
    r = ManualRunner(arm, [GravityCompensation(arm.model)])
    r.step(3)
    r.stop()
    assert arm.safe_stops == 1 and arm.mode == "idle"


def test_state_has_time_and_velocity_from_reading_without_estimator():
    arm = _arm(q0=np.full(7, 0.3))
    r = ManualRunner(arm, [])
    st = r.step(10)
    assert st.tick == 10 and st.t == pytest.approx(9 * 0.002)
    assert np.all(st.dq == arm.reading.dq)


# ---------------------------------------------------------------------- threaded runner
def test_lockstep_runner_runs_exactly_n_ticks():
    arm = _arm(q0=np.full(7, 0.2))
    runner = LoopRunner(arm, [GravityCompensation(arm.model)], LockstepClock())
    s = runner.run(seconds=1.0, timeout=30)
    assert s["ticks"] == 500 and s["late_ticks"] == 0 and s["missed_replies"] == 0
    assert s["clock"]["clock"] == "lockstep" and s["sched_fifo"] is False
    assert arm.safe_stops == 1  # on_stop="idle"
    assert np.max(np.abs(arm.q - 0.2)) < 1e-2
    assert runner.state.t == pytest.approx(499 * 0.002)


def test_lockstep_runner_raises_watchdog_error_in_join():
    arm = _arm()
    arm.drop = 2
    runner = LoopRunner(arm, [GravityCompensation(arm.model)], LockstepClock(reply_timeout=0.0))
    with pytest.raises(WatchdogError):
        runner.run(seconds=1.0, timeout=30)
    # the watchdog checks after recording, so the tick that trips it is counted
    assert arm.mode == "idle" and runner.stats.ticks == 5


def test_on_stop_none_leaves_the_arm():
    arm = _arm()
    runner = LoopRunner(arm, [], LockstepClock(), on_stop="none")
    runner.run(ticks=10, timeout=30)
    assert arm.safe_stops == 0 and arm.mode == "torque"


def test_realtime_runner_short_run_and_restores_gc():
    arm = _arm()
    gc_was = gc.isenabled()
    clock = RealTimeClock(sched_fifo=True, cpu=0)
    runner = LoopRunner(arm, [GravityCompensation(arm.model)], clock, watchdog=Watchdog(**PATIENT))
    s = runner.run(seconds=0.2, timeout=10)
    # 100 release points in 0.2 s; under a busy core some are skipped (never run late), so
    # the ticks run plus the deadlines skipped is 100
    assert s["ticks"] + s["skipped_deadlines"] == 100 and s["ticks"] > 0
    g = s["clock"]
    assert g["clock"] == "realtime" and g["gc_frozen"] is True
    assert isinstance(g["sched_fifo"], bool) and "sched_fifo_requested" in g
    assert gc.isenabled() == gc_was and gc.get_freeze_count() == 0
    assert 0.15 < s["wall_s"] < 2.0  # loose: a noisy VM; the benchmark measures timing
    assert s["lateness_us"]["p50"] >= 0
    # reply deadline inside the period; 0 when the thread was preempted past it (a busy core)
    assert all(0.0 <= t <= 0.002 for t in arm.timeouts)


def test_realtime_reply_timeout_is_what_is_left_of_the_fraction_never_negative():
    c = RealTimeClock(freeze_gc=False, timer_slack_ns=None)
    c.enter_thread(0.002)
    try:
        now = time.perf_counter()
        assert c.reply_timeout(now - 1.0, 0.5) == 0.0  # preempted past the deadline
        left = c.reply_timeout(now + 10.0, 0.5)  # a wake point in the future: all of it left
        assert 10.0 < left <= 10.0 + 0.5 * 0.002
    finally:
        c.exit_thread()


def test_realtime_runner_stop_and_error_from_thread():
    arm = _arm()
    runner = LoopRunner(arm, [GravityCompensation(arm.model)], RealTimeClock(freeze_gc=False),
                        watchdog=Watchdog(**PATIENT))
    runner.start()
    deadline = time.monotonic() + 5.0  # wait for ticks, not for a fixed time (busy cores)
    while runner.stats.ticks <= 5 and time.monotonic() < deadline:
        time.sleep(0.005)
    assert runner.running
    runner.stop()
    s = runner.join(5)
    assert s["ticks"] > 5 and arm.safe_stops == 1
    # error path
    arm2 = _arm()
    runner2 = LoopRunner(arm2, [GravityCompensation(arm2.model), NaNBlock(at=20)],
                         RealTimeClock(freeze_gc=False), watchdog=Watchdog(**PATIENT))
    with pytest.raises(ControlError):
        runner2.run(seconds=5.0, timeout=5)
    assert arm2.mode == "idle" and runner2.stats.ticks == 20


def test_hung_tick_join_times_out_then_finishes():
    arm = _arm()
    runner = LoopRunner(arm, [], RealTimeClock(freeze_gc=False), watchdog=Watchdog(**PATIENT))
    runner.start()
    time.sleep(0.02)
    arm.hang = threading.Event()
    time.sleep(0.02)
    runner.stop()
    with pytest.raises(TimeoutError):
        runner.join(0.05)
    arm.hang.set()
    runner.join(5)
    assert arm.safe_stops == 1


def test_context_manager_stops():
    arm = _arm()
    with LoopRunner(arm, [], LockstepClock()) as runner:
        runner.start()
        time.sleep(0.02)
    assert not runner.running


def test_bad_clock_settings():
    with pytest.raises(ConfigurationError):
        RealTimeClock(spin=-1)
    arm = _arm()
    runner = LoopRunner(arm, [], RealTimeClock(spin=0.003), period=0.002)
    with pytest.raises(ConfigurationError):
        runner.run(ticks=3, timeout=5)
    with pytest.raises(ConfigurationError):
        LoopRunner(arm, [], LockstepClock()).start(seconds=1, ticks=3)


def test_realtime_clock_skips_release_points_after_a_stall():
    c = RealTimeClock(freeze_gc=False, timer_slack_ns=None)
    c.enter_thread(0.002)
    try:
        d0, w0, s0 = c.wait()
        assert s0 == 0
        time.sleep(0.0075)
        d1, w1, s1 = c.wait()
        assert s1 >= 2 and w1 - d1 >= 0.0035
        d2, w2, s2 = c.wait()
        # the next deadline is the first release point after the stall, whatever happens next;
        # how many of those a busy core makes the thread miss is the wake's business
        assert d2 == pytest.approx(d1 + (s1 + 1) * 0.002)
        assert s2 == int((w2 - d2) // 0.002) and s2 >= 0
    finally:
        c.exit_thread()


# ---------------------------------------------------------------------- statistics
def test_tick_stats_ring_and_summary():
    s = TickStats(capacity=16)
    s.reset(0.002)
    for k in range(40):
        s.record(lateness=k * 1e-6, wake=k * 0.002, work=1e-5, n_missing=k % 10 == 0, late=False, skipped=0)
    out = s.summary()
    assert out["ticks"] == 40 and out["window_ticks"] == 16
    assert out["missed_replies"] == 4 and out["missed_reply_ticks"] == 4
    assert out["lateness_us"]["max"] == pytest.approx(39.0)
    assert out["period_measured_s"]["mean"] == pytest.approx(0.002)
    with pytest.raises(ConfigurationError):
        TickStats(0)


def test_tick_stats_record_does_not_grow_memory():
    s = TickStats(capacity=1024)
    s.reset(0.002)
    for k in range(2000):  # warm up (wrap once)
        s.record(1e-6, k * 0.002, 1e-5, 0, False, 0)
    gc.collect()
    before = len(gc.get_objects())
    for k in range(2000, 12000):
        s.record(1e-6, k * 0.002, 1e-5, 0, False, 0)
    assert len(gc.get_objects()) - before < 50


def test_watchdog_limits():
    with pytest.raises(ConfigurationError):
        Watchdog(max_missed=0)
    w = Watchdog(max_missed=2, max_late=3, late_threshold=1e-4)
    w.reset(0.002)
    assert w.is_late(2e-4) and not w.is_late(5e-5)
    w.check(1, False, 0)
    w.check(0, True, 0)
    w.check(0, True, 0)
    with pytest.raises(WatchdogError):
        w.check(0, True, 0)


def test_pendulum_model_shapes():
    m = PendulumModel(4)
    q = np.zeros(4)
    assert m.gravity(q).shape == (4,) and m.tool_pose(q).shape == (4, 4) and m.jacobian(q).shape == (6, 4)
    assert SAFETY_ACTIVE == 2


# ---------------------------------------------------------------------- activation
def test_loop_waits_for_activation_when_not_required():
    arm = _arm()
    arm.safety_mode = SAFETY_IDLE
    r = ManualRunner(arm, [GravityCompensation(arm.model)], require_active=False, activate_timeout=0.1)
    r.step(10)
    assert not r.state.armed and arm.commands == 10  # torques go out (the pucks ignore them)
    arm.safety_mode = SAFETY_ACTIVE
    r.step(5)
    assert r.state.armed and r.state.armed_tick == 10 and r.state.armed_t == pytest.approx(0.02)
    arm.safety_mode = SAFETY_IDLE  # a drop after activation is a fault
    with pytest.raises(SafetyFault):
        r.step(1)


def test_activation_timeout():
    arm = _arm()
    arm.safety_mode = SAFETY_IDLE
    r = ManualRunner(arm, [], require_active=False, activate_timeout=0.01)
    with pytest.raises(SafetyFault, match="not ACTIVE after"):
        r.step(10)
    assert arm.safe_stops >= 1


def test_estop_faults_even_before_activation():
    arm = _arm()
    arm.safety_mode = SAFETY_ESTOP
    r = ManualRunner(arm, [], require_active=False)
    with pytest.raises(SafetyFault) as ei:
        r.step(1)
    assert ei.value.code == "estop"


def test_lost_mode_reply_is_not_activation():
    arm = _arm()
    arm.safety_mode = SAFETY_IDLE
    r = ManualRunner(arm, [], require_active=False)
    arm.safety_mode = None  # the MODE reply was lost (the io polls safety)
    r.step(1)
    assert not r.state.armed
    arm.safety_mode = SAFETY_IDLE
    r.step(3)  # still waiting, no fault
    assert not r.state.armed
    no_poll = FakeArm(7, poll_safety=False)
    r2 = ManualRunner(no_poll, [])
    r2.step(1)
    assert r2.state.armed  # nobody polls: powered as far as the loop can tell


def test_inline_reader_is_taken_before_the_clock_starts():
    """Taking the bus from the reader thread may wait one poll interval (50 ms): that wait
    must come before the first deadline, or the first ticks are late and trip the watchdog
    (seen as "25 late ticks in a row" in real time before this was fixed)."""
    import can

    from wamctl.bus import Dispatcher
    from wamctl.control import LockstepClock, LoopRunner
    from wamctl.control.testing import FakeArm

    bus = can.Bus(interface="virtual", channel="inline-before-clock", receive_own_messages=False)
    dispatcher = Dispatcher(bus, poll=0.2)
    arm = FakeArm()
    arm.dispatcher = dispatcher
    seen = {}

    class RecordingClock(LockstepClock):
        def enter_thread(self, period):
            seen["inline_owner_at_start"] = dispatcher._inline_owner
            return super().enter_thread(period)

    runner = LoopRunner(arm, [], RecordingClock(), require_active=False)
    runner.run(ticks=3)
    assert seen["inline_owner_at_start"] is not None
    assert dispatcher._inline_owner is None  # given back after the run
    dispatcher.close()
    bus.shutdown()

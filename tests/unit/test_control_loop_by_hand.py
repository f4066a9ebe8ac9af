"""The loop's tick against a scripted robot io and a scripted clock: what reaches the state
(positions, velocities from the estimator or the reading, time, arming), which hooks run when,
what a clean stop does per ``on_stop``, the threaded runner's wiring (its parameters, thread,
inline reader, clock grant) and the exact configuration messages. No bus, no physics."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from wamctl.control import SAFETY_ACTIVE, SAFETY_IDLE, LoopRunner, ManualRunner, Watchdog
from wamctl.control.clock import Clock
from wamctl.control.testing import FakeArm
from wamctl.errors import ConfigurationError, ControlError, SafetyFault


class Reading:
    def __init__(self, n):
        self.q = np.zeros(n)
        self.dq = None
        self.n_missing = 0
        self.safety_mode = SAFETY_ACTIVE


class Bot:
    """A robot io whose readings are scripted: ``q`` rises by 0.1 per update."""

    def __init__(self, n=2, *, dq=None, mode=SAFETY_ACTIVE, poll=True):
        self.n_dof = n
        self.reading = Reading(n)
        self.reading.dq = None if dq is None else np.asarray(dq, dtype=float)
        self.reading.safety_mode = mode
        if poll is not None:
            self.poll_safety = poll
        self.timeouts = []
        self.commands = []
        self.safe_stops = 0

    def update(self, timeout):
        self.timeouts.append(timeout)
        self.reading.q = self.reading.q + 0.1
        return self.reading

    def command_torques(self, jt):
        self.commands.append(np.array(jt, dtype=float))

    def safe_stop(self):
        self.safe_stops += 1


class Recorder:
    """A block that records the states it saw and the resets it got."""

    def __init__(self):
        self.resets = []
        self.seen = []

    def reset(self, state):
        self.resets.append((state.tick, state.q.copy()))

    def update(self, state):
        self.seen.append((state.tick, state.t, state.q.copy(), state.q_filtered.copy(),
                          state.dq.copy(), state.safety_mode, state.reading))
        return state.command


class Estimator:
    def __init__(self):
        self.resets = []
        self.updates = []

    def reset(self, q):
        self.resets.append(q.copy())

    def update(self, q):
        self.updates.append(q.copy())
        return q * 2.0, q * 10.0


class Script(Clock):
    """A clock whose release points are ``t0 + k·period`` and whose ``now`` is scripted."""

    def __init__(self, *, lockstep=False, t0=5.0, work=0.0003, skip_at=None, grant=None):
        super().__init__()
        self.lockstep = lockstep
        self.t0 = t0
        self.k = 0
        self.work = work
        self.skip_at = skip_at
        self.grant = grant or {"clock": "script"}
        self.last_wake = 0.0
        self.exits = 0

    def enter_thread(self, period):
        super().enter_thread(period)
        self.granted = dict(self.grant)
        return self.granted

    def exit_thread(self):
        self.exits += 1

    def wait(self):
        skipped = 2 if self.k == self.skip_at else 0
        self.k += skipped
        t = self.t0 + self.k * self.period
        self.k += 1
        self.last_wake = t + 0.0001
        return t, self.last_wake, skipped

    def now(self):
        return self.last_wake + self.work

    def reply_timeout(self, wake, fraction):
        return fraction


# -- the tick ------------------------------------------------------------------------------

def test_the_estimator_is_reset_on_the_first_tick_and_gives_velocities_after():
    bot, est, rec = Bot(), Estimator(), Recorder()
    r = ManualRunner(bot, [rec], estimator=est)
    r.step(3)
    assert [q.tolist() for q in est.resets] == [[0.1, 0.1]]
    assert [q.tolist() for q in est.updates] == [[0.2, 0.2], [pytest.approx(0.3)] * 2]
    (_, _, q0, qf0, dq0, _, _), (_, _, q1, qf1, dq1, _, _) = rec.seen[:2]
    assert qf0.tolist() == q0.tolist() and dq0.tolist() == [0.0, 0.0]  # first tick: raw q
    assert qf1 == pytest.approx(2 * q1) and dq1 == pytest.approx(10 * q1)


def test_without_an_estimator_the_reading_gives_the_velocities():
    bot, rec = Bot(dq=[0.5, -0.5]), Recorder()
    ManualRunner(bot, [rec]).step(2)
    for _, _, q, qf, dq, _, _ in rec.seen:
        assert qf.tolist() == q.tolist() and dq.tolist() == [0.5, -0.5]
    bot, rec = Bot(dq=None), Recorder()  # a reading without velocities leaves dq at zero
    ManualRunner(bot, [rec]).step(2)
    assert rec.seen[-1][4].tolist() == [0.0, 0.0]


def test_blocks_are_reset_once_with_the_first_state():
    bot, rec = Bot(), Recorder()
    r = ManualRunner(bot, [rec])
    r.step(3)
    assert [(t, q.tolist()) for t, q in rec.resets] == [(0, [0.1, 0.1])]


def test_the_state_carries_time_reading_and_mode():
    bot, rec = Bot(), Recorder()
    r = ManualRunner(bot, [rec], period=0.5)
    r.step(3)
    assert [s[1] for s in rec.seen] == [0.0, 0.5, 1.0]  # time since the first release point
    assert all(s[6] is bot.reading for s in rec.seen) and r.state.reading is bot.reading
    assert all(s[5] == SAFETY_ACTIVE for s in rec.seen)
    assert r.state.armed and r.state.armed_tick == 0 and r.state.armed_t == 0.0


def test_time_counts_from_the_first_release_point_of_the_clock():
    bot, rec = Bot(mode=SAFETY_IDLE), Recorder()
    clock = Script(t0=5.0)
    runner = LoopRunner(bot, [rec], clock, period=0.5, require_active=False,
                        watchdog=Watchdog(max_late=10**9, max_missed=10**9))
    bot_states = []

    def activate(state):
        bot_states.append(state.armed)
        if state.tick == 2:
            bot.reading.safety_mode = SAFETY_ACTIVE

    runner.on_tick = activate
    runner.run(ticks=4, timeout=30)
    assert [s[1] for s in rec.seen] == [0.0, 0.5, 1.0, 1.5]
    assert bot_states == [False, False, True, True]  # on_tick runs after the tick's count
    assert runner.state.armed_tick == 2 and runner.state.armed_t == 1.0


def test_work_is_measured_in_real_time_and_zero_in_lockstep():
    for lockstep, work in ((False, 0.0003), (True, 0.0)):
        clock = Script(lockstep=lockstep, work=0.0003)
        runner = LoopRunner(Bot(), [Recorder()], clock, period=0.5,
                            watchdog=Watchdog(max_late=10**9, max_missed=10**9))
        runner.run(ticks=3, timeout=30)
        assert runner.stats.work[:3] == pytest.approx([work] * 3, abs=1e-12)
        assert runner.stats.interval[1:3] == pytest.approx([0.5, 0.5])  # wake times recorded


def test_skipped_release_points_reach_the_statistics():
    clock = Script(skip_at=1)
    runner = LoopRunner(Bot(), [Recorder()], clock, period=0.5,
                        watchdog=Watchdog(max_late=10**9, max_missed=10**9))
    s = runner.run(ticks=3, timeout=30)
    assert s["skipped_deadlines"] == 2


def test_a_misshapen_command_is_named():
    class Short:
        def update(self, state):
            return np.zeros(3)

    with pytest.raises(ControlError, match=r"^command has shape \(3,\), expected \(2,\)$"):
        ManualRunner(Bot(), [Short()]).step()


def test_activation_timeout_counts_control_time_and_is_exclusive():
    bot = Bot(mode=SAFETY_IDLE)
    r = ManualRunner(bot, [Recorder()], period=0.5, require_active=False, activate_timeout=1.0)
    r.step(3)  # t = 0, 0.5, 1.0: not yet more than 1 s
    with pytest.raises(SafetyFault, match=r"^safety module not ACTIVE after 1\.0 s of control: press Shift\+Activate on the pendant$") as ei:
        r.step()
    assert ei.value.code == "idle" and bot.safe_stops >= 1


def test_a_robot_that_does_not_poll_the_safety_module_is_armed_at_once():
    bot = Bot(mode=None, poll=None)  # no poll_safety attribute, readings without a MODE
    r = ManualRunner(bot, [Recorder()])
    r.step()
    assert r.state.armed and r.state.safety_mode is None
    polling = Bot(mode=None, poll=True)  # a lost MODE reply: judged on the next tick
    r = ManualRunner(polling, [Recorder()])
    r.step(2)
    assert not r.state.armed


def test_a_safety_object_without_fault_gives_the_generic_reason():
    bot = Bot()
    bot.safety = object()
    r = ManualRunner(bot, [Recorder()])
    r.step()
    bot.reading.safety_mode = SAFETY_IDLE
    with pytest.raises(SafetyFault, match=r"^safety module dropped to IDLE \(MODE 1\) during"):
        r.step()


def test_engine_messages():
    with pytest.raises(ConfigurationError, match=r"^control period must be positive, got 0\.0$"):
        ManualRunner(Bot(), [], period=0.0)
    with pytest.raises(ConfigurationError, match=r"^on_stop must be one of \('idle', 'zero', 'none'\), got 'off'$"):
        ManualRunner(Bot(), [], on_stop="off")
    for bad in (0.0, 1.5):
        with pytest.raises(ConfigurationError, match=rf"^reply_fraction must be in \(0, 1\], got {bad}$"):
            LoopRunner(Bot(), [], reply_fraction=bad)
    LoopRunner(Bot(), [], reply_fraction=1.0)
    with pytest.raises(ConfigurationError, match=r"^block 'text' has no update\(state\)$"):
        ManualRunner(Bot(), ["text"])


def test_manual_runner_defaults():
    bot = Bot()
    r = ManualRunner(bot, [])
    assert r.stopped_safely is False
    r.step()
    assert bot.timeouts == [0.05]
    assert r.stats.capacity == 4096
    assert LoopRunner(Bot(), []).stats.capacity == 65536


# -- a clean stop --------------------------------------------------------------------------

class Idler(Bot):
    def __init__(self, fail=None):
        super().__init__()
        self.idles = 0
        self.fail = fail

    def idle_arm(self):
        self.idles += 1
        if self.fail is not None:
            raise self.fail


def test_on_stop_idle_uses_the_robots_idle_arm():
    bot = Idler()
    r = ManualRunner(bot, [])
    r.step()
    r.stop()
    assert bot.idles == 1 and bot.safe_stops == 0 and r.stopped_safely is True
    failing = Idler(fail=OSError("bus gone"))
    r = ManualRunner(failing, [])
    r.step()
    with pytest.raises(OSError, match=r"^bus gone$"):
        r.stop()
    assert r.stopped_safely is False


def test_on_stop_zero_sends_one_zero_frame_and_none_sends_nothing():
    bot = Bot()
    r = ManualRunner(bot, [], on_stop="zero")
    r.step()
    r.stop()
    assert len(bot.commands) == 2 and bot.commands[-1].tolist() == [0.0, 0.0]
    assert bot.safe_stops == 0
    bot = Idler()
    r = ManualRunner(bot, [], on_stop="none")
    r.step()
    r.stop()
    assert len(bot.commands) == 1 and bot.safe_stops == 0 and bot.idles == 0


# -- the threaded runner's wiring ----------------------------------------------------------

def test_loop_runner_passes_its_parameters_to_the_tick():
    bot, est = Bot(mode=SAFETY_IDLE), Estimator()
    wd = Watchdog(max_late=10**9, max_missed=10**9)
    runner = LoopRunner(bot, [Recorder()], Script(), watchdog=wd, estimator=est,
                        require_active=False, activate_timeout=0.004)
    assert runner.watchdog is wd and runner.error is None and runner.granted == {}
    assert runner.stopped_safely is False
    with pytest.raises(SafetyFault, match=r"^safety module not ACTIVE after 0\.0 s"):
        runner.run(ticks=10, timeout=30)
    assert len(est.resets) == 1 and len(bot.commands) == 3  # ticks at t = 0, 2, 4 ms
    assert runner.running is False and runner._thread is None


def test_loop_runner_requires_active_by_default_and_asks_fault_reason():
    bot = Bot()
    runner = LoopRunner(bot, [Recorder()], Script(),
                        fault_reason=lambda: ("the callback's reason", "velocity"))

    def drop(state):
        bot.reading.safety_mode = SAFETY_IDLE

    runner.on_tick = drop
    with pytest.raises(SafetyFault, match=r"^the callback's reason$"):
        runner.run(ticks=5, timeout=30)
    idle = Bot(mode=SAFETY_IDLE)
    with pytest.raises(SafetyFault, match=r"^safety module is not ACTIVE at the start"):
        LoopRunner(idle, [Recorder()], Script()).run(ticks=5, timeout=30)


def test_loop_runner_thread_and_on_tick():
    seen = []

    def on_tick(state):
        t = threading.current_thread()
        seen.append((state.tick, t.name, t.daemon))

    runner = LoopRunner(Bot(), [Recorder()], Script(), on_tick=on_tick)
    runner.run(ticks=2, timeout=30)
    assert seen == [(1, "wamctl-control", True), (2, "wamctl-control", True)]
    named = LoopRunner(Bot(), [], Script(), name="arm-7", on_tick=on_tick)
    named.run(ticks=1, timeout=30)
    assert seen[-1][1] == "arm-7"


def test_seconds_become_at_least_one_tick_and_not_both_limits():
    runner = LoopRunner(Bot(), [], Script(), period=0.5)
    assert runner.run(seconds=0.01, timeout=30)["ticks"] == 1
    assert runner.run(seconds=1.0, timeout=30)["ticks"] == 2
    with pytest.raises(ConfigurationError, match=r"^give seconds or ticks, not both$"):
        runner.start(seconds=1.0, ticks=2)


def test_start_twice_and_join_timeout_are_named():
    arm = FakeArm(2)
    arm.hang = threading.Event()
    runner = LoopRunner(arm, [], Script(), period=0.5)
    runner.start(ticks=5)
    try:
        with pytest.raises(ConfigurationError, match=r"^the loop is already running$"):
            runner.start(ticks=1)
        with pytest.raises(TimeoutError, match=r"^control thread still running after 0\.05 s$"):
            runner.join(0.05)
    finally:
        arm.hang.set()
        runner.stop()
        runner.join(30)
    arm.hang = threading.Event()
    try:
        with pytest.raises(TimeoutError, match=r"^control thread still running after 0\.05 s$"):
            runner.run(ticks=5, timeout=0.05)
    finally:
        arm.hang.set()
        runner.join(30)


def test_summary_reports_the_clock_grant():
    runner = LoopRunner(Bot(), [], Script(grant={"clock": "script", "sched_fifo": True}))
    s = runner.run(ticks=1, timeout=30)
    assert s["sched_fifo"] is True and s["clock"]["sched_fifo"] is True
    plain = LoopRunner(Bot(), [], Script())
    s = plain.run(ticks=1, timeout=30)
    assert s["sched_fifo"] is False and s["clock"] == {"clock": "script"}


class Inline:
    def __init__(self, fail_enter=None):
        self.entered = 0
        self.exited = []
        self.fail_enter = fail_enter

    def inline(self):
        outer = self

        class _Ctx:
            def __enter__(self):
                outer.entered += 1
                if outer.fail_enter is not None:
                    raise outer.fail_enter
                return self

            def __exit__(self, a, b, c):
                outer.exited.append((a, b, c))

        return _Ctx()


def test_the_inline_reader_is_taken_only_when_asked_and_released():
    bot = Bot()
    bot.dispatcher = Inline()
    LoopRunner(bot, [], Script()).run(ticks=2, timeout=30)
    assert bot.dispatcher.entered == 1 and bot.dispatcher.exited == [(None, None, None)]
    off = Bot()
    off.dispatcher = Inline()
    LoopRunner(off, [], Script(), inline_reader=False).run(ticks=2, timeout=30)
    assert off.dispatcher.entered == 0
    plain = Bot()
    plain.dispatcher = object()  # a dispatcher without inline(): read by its own thread
    assert LoopRunner(plain, [], Script()).run(ticks=2, timeout=30)["ticks"] == 2


def test_errors_before_the_first_tick_are_raised_by_join():
    bot = Bot()
    bot.dispatcher = Inline(fail_enter=OSError("socket closed"))
    with pytest.raises(OSError, match=r"^socket closed$"):
        LoopRunner(bot, [], Script()).run(ticks=2, timeout=30)

    class NoThread(Script):
        def enter_thread(self, period):
            raise PermissionError("no RT for you")

    bot = Bot()
    bot.dispatcher = Inline()
    with pytest.raises(PermissionError, match=r"^no RT for you$"):
        LoopRunner(bot, [], NoThread()).run(ticks=2, timeout=30)
    assert bot.dispatcher.exited == [(None, None, None)] and bot.commands == []


def test_a_skipped_stretch_shows_in_the_wake_intervals():
    clock = Script(skip_at=1)
    runner = LoopRunner(Bot(), [Recorder()], clock, period=0.5,
                        watchdog=Watchdog(max_late=10**9, max_missed=10**9))
    runner.run(ticks=3, timeout=30)
    assert runner.stats.interval[:3] == pytest.approx([0.5, 1.5, 0.5])  # 2 release points skipped


def test_missing_replies_reach_the_state():
    bot = Bot()
    bot.reading.n_missing = 2
    r = ManualRunner(bot, [Recorder()], watchdog=Watchdog(max_late=10**9, max_missed=10**9))
    r.step()
    assert r.state.n_missing == 2


def test_a_reading_without_mode_or_velocity_attributes():
    class Bare:
        def __init__(self):
            self.q = np.zeros(2)
            self.n_missing = 0

    bot = Bot(poll=None)
    bot.update = lambda timeout: Bare()
    rec = Recorder()
    r = ManualRunner(bot, [rec])
    r.step(2)
    assert r.state.armed and r.state.safety_mode is None and rec.seen[-1][4].tolist() == [0.0, 0.0]


def test_loop_runner_checks_its_period_and_has_a_state_and_clock_before_running():
    with pytest.raises(ConfigurationError, match=r"^control period must be positive, got 0\.0$"):
        LoopRunner(Bot(), [], period=0.0)
    from wamctl.control import RealTimeClock

    runner = LoopRunner(Bot(), [])
    assert isinstance(runner.clock, RealTimeClock) and runner.state.tick == 0


def test_an_error_of_the_clean_stop_is_raised_by_join():
    bot = Idler(fail=OSError("idle failed"))
    with pytest.raises(OSError, match=r"^idle failed$"):
        LoopRunner(bot, [], Script()).run(ticks=2, timeout=30)


class _SlowThread:
    """A stand-in thread alive for ``n`` joins; records each join's timeout."""

    def __init__(self, n: int):
        self.n, self.timeouts = n, []

    def is_alive(self) -> bool:
        return len(self.timeouts) < self.n

    def join(self, timeout=None):
        self.timeouts.append(timeout)


def test_joining_the_control_thread_wakes_every_slice_so_signals_are_handled(monkeypatch):
    """The main thread never sleeps longer than SIGNAL_SLICE in one join (a signal whose
    wake-up was lost is then handled within a slice), and a finite timeout is kept."""
    from wamctl.control import loop

    t = _SlowThread(25)
    loop._join_waking(t, None)
    assert len(t.timeouts) == 25 and set(t.timeouts) == {loop.SIGNAL_SLICE}
    clock = iter(np.arange(0.0, 10.0, 0.04))  # each read 40 ms later
    t = _SlowThread(1000)
    monkeypatch.setattr(loop.time, "monotonic", lambda: float(next(clock)))
    loop._join_waking(t, 0.25)
    assert t.is_alive() and 0 < len(t.timeouts) < 10  # returned at its deadline, thread alive
    assert all(0 < x <= loop.SIGNAL_SLICE for x in t.timeouts)

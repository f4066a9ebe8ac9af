"""The fixed-rate control loop: :class:`LoopRunner` (its own thread) and :class:`ManualRunner`.

One tick (ARCHITECTURE.md, "One control tick")::

    deadline, wake, skipped = clock.wait()
    reading = robot.update(timeout)          # GET P to group 4 (+ safety MODE poll)
    safety MODE not ACTIVE?  -> SafetyFault
    estimator.update(reading.q)              # velocities
    command = blocks in order (controller -> limits)
    non-finite command?      -> ControlError
    robot.command_torques(command)           # two packed frames, groups 1 and 2
    stats.record(...); watchdog.check(...)   # -> WatchdogError

Any error in a tick puts the arm in a safe state first (:meth:`RobotIO.safe_stop`: zero
torques, MODE IDLE, the safety module lowered to IDLE) and is then raised to the caller: from :meth:`ManualRunner.step` at once,
from :meth:`LoopRunner.join` / :meth:`LoopRunner.run` when the thread has ended. A clean
:meth:`LoopRunner.stop` ends the run after the current tick and, with ``on_stop="idle"`` (the
default), also puts the arm to IDLE (resistive braking): a stopped loop never leaves the arm
in torque mode with nobody commanding it.

The loop never prints; nothing is allocated per tick apart from what the robot io and the
blocks do (the statistics are preallocated ring buffers).
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from wamctl.control.clock import Clock, ManualClock, RealTimeClock
from wamctl.control.state import SAFETY_ACTIVE, SAFETY_ESTOP, ControlState, RobotIO
from wamctl.control.stats import TickStats, Watchdog
from wamctl.errors import ConfigurationError, ControlError, SafetyFault

__all__ = ["LoopRunner", "ManualRunner"]

_ON_STOP = ("idle", "zero", "none")


class _Engine:
    """The tick itself, shared by the threaded and the manual runner."""

    def __init__(
        self,
        robot: RobotIO,
        blocks: Sequence[Any],
        *,
        period: float,
        watchdog: Watchdog | None,
        estimator: Any,
        reply_fraction: float,
        stats_capacity: int,
        on_stop: str,
        require_active: bool,
        fault_reason: Callable[[], tuple[str, str | None]] | None,
        activate_timeout: float | None = None,
    ) -> None:
        if not period > 0:
            raise ConfigurationError(f"control period must be positive, got {period!r}")
        if on_stop not in _ON_STOP:
            raise ConfigurationError(f"on_stop must be one of {_ON_STOP}, got {on_stop!r}")
        if not 0 < reply_fraction <= 1:
            raise ConfigurationError(f"reply_fraction must be in (0, 1], got {reply_fraction!r}")
        for b in blocks:
            if not callable(getattr(b, "update", None)):
                raise ConfigurationError(f"block {b!r} has no update(state)")
        self.robot = robot
        self.blocks = tuple(blocks)
        self.period = float(period)
        self.watchdog = watchdog if watchdog is not None else Watchdog()
        self.estimator = estimator
        self.reply_fraction = float(reply_fraction)
        self.on_stop = on_stop
        self.require_active = require_active
        self.activate_timeout = activate_timeout
        self.fault_reason = fault_reason
        self.n = int(robot.n_dof)
        # a robot io that polls the safety MODE reports None when the reply was lost
        self._polls_safety = bool(getattr(robot, "poll_safety", False))
        self.state = ControlState(self.n, self.period)
        self.stats = TickStats(stats_capacity)
        self._cmd0 = np.zeros(self.n)
        self._t0 = 0.0
        self.stopped_safely = False

    def begin(self) -> None:
        self.state = ControlState(self.n, self.period)
        self.stats.reset(self.period)
        self.watchdog.reset(self.period)
        self.stopped_safely = False

    def tick(self, clock: Clock, deadline: float, wake: float, skipped: int) -> None:
        st = self.state
        first = st.tick == 0 and st.reading is None
        if first:
            self._t0 = deadline
        reading = self.robot.update(clock.reply_timeout(wake, self.reply_fraction))
        st.reading = reading
        st.t = deadline - self._t0
        st.lateness = wake - deadline
        n_missing = int(reading.n_missing)
        st.n_missing = n_missing
        np.copyto(st.q, reading.q)
        mode = getattr(reading, "safety_mode", None)
        st.safety_mode = mode
        if mode == SAFETY_ACTIVE or (mode is None and not self._polls_safety):
            if not st.armed:
                st.armed = True
                st.armed_tick = st.tick
                st.armed_t = deadline - self._t0
        elif mode is None:
            pass  # the MODE reply of this tick was lost: judged on the next one
        elif mode == SAFETY_ESTOP or st.armed or self.require_active:
            self._raise_safety(mode)
        elif self.activate_timeout is not None and deadline - self._t0 > self.activate_timeout:
            self.safe_stop()
            raise SafetyFault(
                f"safety module not ACTIVE after {self.activate_timeout:.1f} s of control: press "
                "Shift+Activate on the pendant", code="idle")
        est = self.estimator
        if est is not None:
            if first:
                est.reset(st.q)
                np.copyto(st.q_filtered, st.q)
            else:
                qf, dq = est.update(st.q)
                np.copyto(st.q_filtered, qf)
                np.copyto(st.dq, dq)
        else:
            np.copyto(st.q_filtered, st.q)
            dq = getattr(reading, "dq", None)
            if dq is not None:
                np.copyto(st.dq, dq)
        cmd = self._cmd0
        cmd[:] = 0.0
        st.command = cmd
        for b in self.blocks:
            if first:
                reset = getattr(b, "reset", None)
                if reset is not None:
                    reset(st)
            cmd = b.update(st)
            st.command = cmd
        if cmd.shape != (self.n,):
            raise ControlError(f"command has shape {np.shape(cmd)}, expected ({self.n},)")
        if not np.isfinite(cmd).all():
            raise ControlError(f"non-finite torque command {cmd!r}; arm stopped")
        self.robot.command_torques(cmd)
        work = clock.now() - wake if not clock.lockstep else 0.0
        late = self.watchdog.is_late(st.lateness)
        self.stats.record(st.lateness, wake, work, n_missing, late, skipped)
        st.tick += 1
        self.watchdog.check(n_missing, late, skipped)

    def _raise_safety(self, mode: int) -> None:
        # stop first, ask why afterwards (reading PEN takes a few bus round trips)
        self.safe_stop()
        fault: SafetyFault | None = None
        safety = getattr(self.robot, "safety", None)
        if safety is not None and callable(getattr(safety, "fault", None)):
            try:
                f = safety.fault(mode)
                if isinstance(f, SafetyFault):
                    fault = f
            except Exception:  # the reason is a courtesy; the fault is what matters
                fault = None
        if fault is None and self.fault_reason is not None:
            try:
                reason, code = self.fault_reason()
                fault = SafetyFault(reason, code=code)
            except Exception:
                fault = None
        if fault is None:
            what = "E-STOP" if mode == SAFETY_ESTOP else "IDLE"
            fault = SafetyFault(
                f"safety module dropped to {what} (MODE {mode}) during the control loop",
                code="estop" if mode == SAFETY_ESTOP else "idle",
            )
        if self.state.tick == 0 and fault.code == "idle":
            fault = SafetyFault(
                "safety module is not ACTIVE at the start of the control loop: press "
                "Shift+Activate on the pendant (or Robot.activate()) first",
                code="idle",
            )
        raise fault

    def safe_stop(self) -> BaseException | None:
        """Zero torques + IDLE; returns the error it met, if any (never raises)."""
        try:
            self.robot.safe_stop()
            self.stopped_safely = True
            return None
        except BaseException as exc:
            return exc

    def finish(self) -> None:
        """Clean end of a run, according to ``on_stop``.

        ``"idle"`` puts the arm pucks in IDLE (``robot.idle_arm()`` when the robot io has it:
        the safety module stays as it is, so the next run can follow at once) — a stop after
        an error goes through :meth:`safe_stop`, which also lowers the safety module.
        """
        if self.on_stop == "idle":
            idle = getattr(self.robot, "idle_arm", None)
            if idle is None:
                err = self.safe_stop()
            else:
                try:
                    idle()
                    self.stopped_safely = True
                    err = None
                except BaseException as exc:
                    err = exc
            if err is not None:
                raise err
        elif self.on_stop == "zero":
            self.robot.command_torques(np.zeros(self.n))


def _fail(engine: _Engine, exc: BaseException) -> BaseException:
    """Safe-stop after ``exc``; return the exception to raise (with the stop's error chained)."""
    err = engine.safe_stop()
    if err is not None and exc.__context__ is None:
        exc.__context__ = err
    return exc


class _EngineView:
    """What both runners show of their engine: the live state, statistics and watchdog."""

    _engine: _Engine

    @property
    def state(self) -> ControlState:
        return self._engine.state

    @property
    def stats(self) -> TickStats:
        return self._engine.stats

    @property
    def watchdog(self) -> Watchdog:
        return self._engine.watchdog

    @property
    def stopped_safely(self) -> bool:
        """True once ``safe_stop()`` went out after an error or a clean ``on_stop="idle"``."""
        return self._engine.stopped_safely


#: The longest the main thread sleeps in one piece while it waits for the control thread.
SIGNAL_SLICE = 0.1


def _join_waking(t: threading.Thread, timeout: float | None) -> None:
    """``t.join(timeout)`` in slices of :data:`SIGNAL_SLICE`, so the waiting (main) thread runs
    Python's pending signal handlers at least that often. One unbroken ``join`` can sleep
    through a signal: Python handles signals only in the main thread, between bytecodes, and a
    signal that arrives while another handler runs (``kill -USR1``'s stack dump, whose handler
    restarts the interrupted wait) never interrupts the wait itself, so Ctrl-C or SIGTERM would
    go unhandled until the loop ended on its own."""
    deadline = None if timeout is None else time.monotonic() + timeout
    while t.is_alive():
        if deadline is None:
            t.join(SIGNAL_SLICE)
            continue
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return
        t.join(min(SIGNAL_SLICE, remaining))


class LoopRunner(_EngineView):
    """Runs the blocks at a fixed rate in a dedicated thread.

    Parameters
    ----------
    robot : RobotIO
        ``wamctl.robot.LowLevelWam`` or anything with ``n_dof``, ``update(timeout)``,
        ``command_torques(jt)`` and ``safe_stop()``.
    blocks : sequence of blocks
        Run in order each tick (see :mod:`wamctl.control.state`).
    clock : Clock, optional
        :class:`RealTimeClock` (default) or :class:`LockstepClock`.
    period : float
        Control period (s); 0.002 = 500 Hz.
    watchdog : Watchdog, optional
        Default ``Watchdog()`` (5 missed in a row, 25 late in a row).
    estimator : object, optional
        ``reset(q0)`` / ``update(q) -> (q, dq)``; without one ``state.dq`` stays zero.
    reply_fraction : float
        In real time the replies must arrive within this fraction of the period after the
        wake-up; later ones count as missing.
    stats_capacity : int
        Ring buffer size of :class:`TickStats`.
    on_stop : {"idle", "zero", "none"}
        What a clean stop does: MODE IDLE (default), one zero-torque frame, or nothing.
    require_active : bool
        Refuse to start unless the safety module reports ACTIVE (when the reading has a
        safety MODE). If False the loop also runs while the module is IDLE (the pucks ignore
        torques then), waiting for Shift+Activate as libbarrett does: the controller is
        already running when the arm is powered, so it never drops. Once ACTIVE was seen
        (``state.armed``), any drop faults; ESTOP always faults.
    activate_timeout : float, optional
        With ``require_active=False``: SafetyFault if not ACTIVE after this many seconds of
        control time.
    fault_reason : callable, optional
        ``() -> (reason, code)`` asked after a safety drop (e.g. reading the safety PEN
        outside the tick), for the :class:`SafetyFault` message.
    on_tick : callable, optional
        ``on_tick(state)`` after each tick's torques went out (logging; keep it cheap).
    name : str
        Thread name.
    inline_reader : bool
        Let the control thread read the bus itself while it runs
        (:meth:`wamctl.bus.Dispatcher.inline`), instead of being woken by the dispatcher's
        reader thread: one thread hand-off (and GIL switch) less per tick.

    Examples
    --------
    >>> runner = LoopRunner(robot.wam, [GravityCompensation(dyn), TorqueLimits()],
    ...                     LockstepClock(), estimator=est)          # doctest: +SKIP
    >>> summary = runner.run(seconds=10.0)                            # doctest: +SKIP
    """

    def __init__(
        self,
        robot: RobotIO,
        blocks: Sequence[Any],
        clock: Clock | None = None,
        *,
        period: float = 0.002,
        watchdog: Watchdog | None = None,
        estimator: Any = None,
        reply_fraction: float = 0.75,
        stats_capacity: int = 65536,
        on_stop: str = "idle",
        require_active: bool = True,
        fault_reason: Callable[[], tuple[str, str | None]] | None = None,
        activate_timeout: float | None = None,
        on_tick: Callable[[ControlState], None] | None = None,
        name: str = "wamctl-control",
        inline_reader: bool = True,
    ) -> None:
        self.inline_reader = inline_reader
        self.clock = clock if clock is not None else RealTimeClock()
        self._engine = _Engine(
            robot, blocks, period=period, watchdog=watchdog, estimator=estimator,
            reply_fraction=reply_fraction, stats_capacity=stats_capacity, on_stop=on_stop,
            require_active=require_active, fault_reason=fault_reason,
            activate_timeout=activate_timeout,
        )
        self.on_tick = on_tick
        self.name = name
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._started = threading.Event()
        self._error: BaseException | None = None
        self._max_ticks: int | None = None
        self.granted: dict[str, Any] = {}

    # -- properties ----------------------------------------------------------------------
    @property
    def period(self) -> float:
        return self._engine.period

    @property
    def error(self) -> BaseException | None:
        """The error that ended the run (also raised by :meth:`join`)."""
        return self._error

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    # -- control -------------------------------------------------------------------------
    def start(self, *, seconds: float | None = None, ticks: int | None = None) -> LoopRunner:
        """Start the control thread; it runs until :meth:`stop`, an error, or the limit."""
        if self.running:
            raise ConfigurationError("the loop is already running")
        if seconds is not None and ticks is not None:
            raise ConfigurationError("give seconds or ticks, not both")
        if seconds is not None:
            ticks = max(1, int(round(seconds / self.period)))
        self._max_ticks = ticks
        self._stop.clear()
        self._started.clear()
        self._error = None
        self._thread = threading.Thread(target=self._main, name=self.name, daemon=True)
        self._thread.start()
        self._started.wait(5.0)
        return self

    def stop(self) -> None:
        """Ask the loop to end after the current tick (returns at once; :meth:`join` waits)."""
        self._stop.set()

    def join(self, timeout: float | None = None) -> dict[str, Any]:
        """Wait for the thread; raise the error that ended the run, else return the summary.

        Raises
        ------
        TimeoutError
            The thread did not end within ``timeout`` (it keeps running).
        WatchdogError, SafetyFault, ControlError, BusError, ...
            Whatever stopped the loop, after the arm was stopped safely.
        """
        t = self._thread
        if t is not None:
            try:
                _join_waking(t, timeout)
            except KeyboardInterrupt:
                self.stop()
                t.join(2.0)
                raise
            if t.is_alive():
                raise TimeoutError(f"control thread still running after {timeout} s")
        if self._error is not None:
            err, self._error = self._error, None
            self._thread = None
            raise err
        self._thread = None
        return self.summary()

    def run(self, *, seconds: float | None = None, ticks: int | None = None,
            timeout: float | None = None) -> dict[str, Any]:
        """:meth:`start`, then :meth:`join`; Ctrl-C stops the loop cleanly and re-raises."""
        self.start(seconds=seconds, ticks=ticks)
        return self.join(timeout)

    def summary(self) -> dict[str, Any]:
        """Tick statistics + what the clock was granted, as a plain dict."""
        out = self.stats.summary()
        out["clock"] = dict(self.granted)
        out["sched_fifo"] = bool(self.granted.get("sched_fifo", False))
        return out

    def __enter__(self) -> LoopRunner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
        if self._thread is not None:
            self._thread.join(5.0)

    # -- the thread ----------------------------------------------------------------------
    def _main(self) -> None:
        eng = self._engine
        clock = self.clock
        eng.begin()
        stop = self._stop
        on_tick = self.on_tick
        max_ticks = self._max_ticks
        reader: contextlib.AbstractContextManager[Any] = contextlib.nullcontext()
        dispatcher = getattr(eng.robot, "dispatcher", None) if self.inline_reader else None
        if dispatcher is not None and hasattr(dispatcher, "inline"):
            # The control thread reads the bus itself: no hand-off from the reader thread.
            # Taken before the clock starts: taking it waits for the reader thread's current
            # receive to time out (up to its poll interval), which must not be a late tick.
            reader = dispatcher.inline()
        try:
            reader.__enter__()
        except BaseException as exc:
            self._error = exc
            self._started.set()
            return
        cpu0 = time.thread_time()
        wall0 = time.perf_counter()
        try:
            self.granted = clock.enter_thread(eng.period)
        except BaseException as exc:
            reader.__exit__(None, None, None)
            self._error = exc
            self._started.set()
            return
        self._started.set()
        try:
            try:
                tick = eng.tick
                while not stop.is_set():
                    deadline, wake, skipped = clock.wait()
                    tick(clock, deadline, wake, skipped)
                    if on_tick is not None:
                        on_tick(eng.state)
                    if max_ticks is not None and eng.state.tick >= max_ticks:
                        break
            except BaseException as exc:
                self._error = _fail(eng, exc)
                return
            try:
                eng.finish()
            except BaseException as exc:
                self._error = exc
        finally:
            reader.__exit__(None, None, None)
            eng.stats.cpu_s = time.thread_time() - cpu0
            eng.stats.wall_s = time.perf_counter() - wall0
            clock.exit_thread()


class ManualRunner(_EngineView):
    """Steps ticks by hand in the calling thread (tests, debugging).

    Same tick as :class:`LoopRunner` (same blocks, estimator, watchdog, statistics, safe stop
    on error), with a :class:`~wamctl.control.clock.ManualClock`: no waiting; set
    :attr:`lateness` to make ticks late.

    Parameters
    ----------
    robot, blocks, period, watchdog, estimator, stats_capacity, on_stop, require_active
        As for :class:`LoopRunner`.
    fault_reason, activate_timeout
        As for :class:`LoopRunner`.
    reply_timeout : float
        Timeout handed to ``robot.update`` (wall s).
    """

    def __init__(
        self,
        robot: RobotIO,
        blocks: Sequence[Any],
        *,
        period: float = 0.002,
        watchdog: Watchdog | None = None,
        estimator: Any = None,
        reply_timeout: float = 0.05,
        stats_capacity: int = 4096,
        on_stop: str = "idle",
        require_active: bool = True,
        fault_reason: Callable[[], tuple[str, str | None]] | None = None,
        activate_timeout: float | None = None,
    ) -> None:
        self.clock = ManualClock(reply_timeout=reply_timeout)
        self._engine = _Engine(
            robot, blocks, period=period, watchdog=watchdog, estimator=estimator,
            reply_fraction=1.0, stats_capacity=stats_capacity, on_stop=on_stop,
            require_active=require_active, fault_reason=fault_reason,
            activate_timeout=activate_timeout,
        )
        self.clock.enter_thread(period)
        self._engine.begin()
        self._dead: BaseException | None = None

    @property
    def lateness(self) -> float:
        return self.clock.lateness

    @lateness.setter
    def lateness(self, value: float) -> None:
        self.clock.lateness = float(value)

    def step(self, n: int = 1) -> ControlState:
        """Run ``n`` ticks; on error the arm is stopped safely and the error raised."""
        if self._dead is not None:
            raise ConfigurationError(
                f"the runner stopped after {type(self._dead).__name__}; build a new one")
        eng = self._engine
        for _ in range(n):
            deadline, wake, skipped = self.clock.wait()
            try:
                eng.tick(self.clock, deadline, wake, skipped)
            except BaseException as exc:
                self._dead = exc
                raise _fail(eng, exc)  # noqa: B904 - the same exception, re-raised
        return eng.state

    def stop(self) -> None:
        """Clean end (``on_stop``)."""
        if self._dead is None:
            self._dead = ConfigurationError("stopped")
            self._engine.finish()

    def summary(self) -> dict[str, Any]:
        return self._engine.stats.summary()


"""Clocks for the control loop: real time (absolute deadlines) and lockstep (simulator-driven).

A clock decides *when* a tick starts. The :class:`~wamctl.control.loop.LoopRunner` calls, in
its own thread::

    clock.enter_thread(period)      # once: scheduler, affinity, timer slack, garbage collector
    while running:
        deadline, wake, skipped = clock.wait()
        ...one tick...
    clock.exit_thread()             # once, also after an error: everything restored

Times are in seconds on the clock's own time base (``perf_counter`` for real time, simulated
seconds for lockstep). ``wake - deadline`` is the tick's *lateness*; ``skipped`` counts the
release points passed over because the loop was more than one whole period behind (a stall),
so that a stall never becomes a burst of catch-up ticks.

Real time (:class:`RealTimeClock`) follows ``shared/notes/transport_and_timing.md``: sleep to
the absolute deadline minus a spin margin (300-400 µs), then spin on ``perf_counter_ns`` (p99
lateness tens of µs, ~13 % CPU at 500 Hz); optional SCHED_FIFO, CPU affinity and 1 ns timer
slack, each *reported* as granted or not, never required; the garbage collector is kept out of
the tick (``gc.collect(); gc.freeze(); gc.disable()`` for the run, restored afterwards).

Lockstep (:class:`LockstepClock`) never sleeps: the emulator advances physics by exactly one
control period on each GET P to group 4, so the bus traffic of the tick *is* the clock.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
import time
from typing import Any

from wamctl.errors import ConfigurationError

__all__ = ["Clock", "LockstepClock", "ManualClock", "RealTimeClock"]

_PR_SET_TIMERSLACK = 29
_PR_GET_TIMERSLACK = 30


def _libc() -> Any:
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    except OSError:  # pragma: no cover - not Linux
        return None


class Clock:
    """Base class: the interface the loop runner uses.

    Attributes
    ----------
    lockstep : bool
        True when simulated time is driven by the tick itself (no sleeping).
    period : float
        Control period in seconds, set by :meth:`enter_thread`.
    granted : dict
        What the clock asked of the OS and whether it got it (filled by :meth:`enter_thread`).
    """

    lockstep = False

    def __init__(self) -> None:
        self.period = 0.0
        self.granted: dict[str, Any] = {}

    def enter_thread(self, period: float) -> dict[str, Any]:
        """Prepare the calling (control) thread; the first :meth:`wait` returns at once."""
        if not period > 0:
            raise ConfigurationError(f"control period must be positive, got {period!r}")
        self.period = float(period)
        return self.granted

    def exit_thread(self) -> None:
        """Undo what :meth:`enter_thread` changed."""

    def wait(self) -> tuple[float, float, int]:
        """Wait for the next release point; return ``(deadline, wake, skipped)``."""
        raise NotImplementedError

    def now(self) -> float:
        """Current time on this clock's time base (s)."""
        raise NotImplementedError

    def reply_timeout(self, wake: float, fraction: float) -> float:
        """How long (wall seconds) the tick may wait for puck replies after ``wake``."""
        raise NotImplementedError


class RealTimeClock(Clock):
    """Absolute deadlines on ``perf_counter_ns`` with the hybrid sleep + spin strategy.

    Parameters
    ----------
    spin : float
        Spin margin in seconds: sleep until ``deadline - spin``, then busy-wait. 0 gives a
        pure absolute sleep (50 µs timer slack + wake-up, see the timing notes).
    sched_fifo : bool
        Ask for SCHED_FIFO at ``priority`` for the control thread (needs root or
        CAP_SYS_NICE); whether it was granted is in :attr:`granted`.
    priority : int
        SCHED_FIFO priority (libbarrett uses 50).
    cpu : int or None
        Pin the control thread to this CPU.
    timer_slack_ns : int or None
        Set the thread's timer slack (prctl PR_SET_TIMERSLACK); ``None`` leaves it.
    freeze_gc : bool
        Keep the garbage collector out of the run: collect once, ``gc.freeze()``,
        ``gc.disable()``; restored in :meth:`exit_thread`.
    """

    def __init__(
        self,
        *,
        spin: float = 350e-6,
        sched_fifo: bool = False,
        priority: int = 50,
        cpu: int | None = None,
        timer_slack_ns: int | None = 1,
        freeze_gc: bool = True,
    ) -> None:
        super().__init__()
        if spin < 0:
            raise ConfigurationError(f"spin margin must be >= 0, got {spin!r}")
        self.spin = float(spin)
        self.sched_fifo = bool(sched_fifo)
        self.priority = int(priority)
        self.cpu = cpu
        self.timer_slack_ns = timer_slack_ns
        self.freeze_gc = bool(freeze_gc)
        self._period_ns = 0
        self._spin_ns = int(round(self.spin * 1e9))
        self._next_ns = 0
        self._restore: dict[str, Any] = {}

    # -- thread set-up -------------------------------------------------------------------
    def enter_thread(self, period: float) -> dict[str, Any]:
        super().enter_thread(period)
        self._period_ns = int(round(self.period * 1e9))
        if self._period_ns <= self._spin_ns:
            raise ConfigurationError(
                f"spin margin {self.spin * 1e6:.0f} µs must be shorter than the period "
                f"{self.period * 1e6:.0f} µs"
            )
        g: dict[str, Any] = {"clock": "realtime", "period_s": self.period, "spin_s": self.spin}
        restore: dict[str, Any] = {}
        # scheduler (per thread on Linux: pid 0 is the calling thread)
        g["sched_fifo_requested"] = self.sched_fifo
        g["sched_fifo"] = False
        if self.sched_fifo and hasattr(os, "sched_setscheduler"):
            try:
                restore["sched"] = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.priority))
                g["sched_fifo"] = True
                g["priority"] = self.priority
            except (OSError, PermissionError) as exc:
                restore.pop("sched", None)
                g["sched_fifo_error"] = str(exc)
        # affinity (per thread)
        g["cpu_requested"] = self.cpu
        g["cpu"] = None
        if self.cpu is not None and hasattr(os, "sched_setaffinity"):
            try:
                restore["affinity"] = os.sched_getaffinity(0)
                os.sched_setaffinity(0, {int(self.cpu)})
                g["cpu"] = int(self.cpu)
            except (OSError, ValueError) as exc:
                restore.pop("affinity", None)
                g["cpu_error"] = str(exc)
        # timer slack (per thread)
        g["timer_slack_ns"] = None
        if self.timer_slack_ns is not None:
            libc = _libc()
            if libc is not None:
                old = libc.prctl(_PR_GET_TIMERSLACK, 0, 0, 0, 0)
                if libc.prctl(_PR_SET_TIMERSLACK, int(self.timer_slack_ns), 0, 0, 0) == 0:
                    restore["slack"] = (libc, old)
                    g["timer_slack_ns"] = int(self.timer_slack_ns)
        # garbage collector (process wide)
        g["gc_frozen"] = False
        if self.freeze_gc:
            restore["gc_enabled"] = gc.isenabled()
            gc.collect()
            gc.freeze()
            gc.disable()
            g["gc_frozen"] = True
        self._restore = restore
        self.granted = g
        self._next_ns = time.perf_counter_ns()  # the first tick starts at once
        return g

    def exit_thread(self) -> None:
        r, self._restore = self._restore, {}
        if "gc_enabled" in r:
            gc.unfreeze()
            if r["gc_enabled"]:
                gc.enable()
        if "slack" in r:
            libc, old = r["slack"]
            if old > 0:
                libc.prctl(_PR_SET_TIMERSLACK, int(old), 0, 0, 0)
        if "affinity" in r:
            try:
                os.sched_setaffinity(0, r["affinity"])
            except OSError:  # pragma: no cover
                pass
        if "sched" in r:
            policy, prio = r["sched"]
            try:
                os.sched_setscheduler(0, policy, os.sched_param(prio))
            except OSError:  # pragma: no cover
                pass

    # -- the wait ------------------------------------------------------------------------
    def wait(self) -> tuple[float, float, int]:
        deadline = self._next_ns
        pc = time.perf_counter_ns
        remaining = deadline - pc() - self._spin_ns
        if remaining > 0:
            time.sleep(remaining * 1e-9)
        while pc() < deadline:
            pass
        wake = pc()
        behind = wake - deadline
        skipped = 0
        if behind >= self._period_ns:
            skipped = behind // self._period_ns
        self._next_ns = deadline + (skipped + 1) * self._period_ns
        return deadline * 1e-9, wake * 1e-9, int(skipped)

    def now(self) -> float:
        return time.perf_counter()

    def reply_timeout(self, wake: float, fraction: float) -> float:
        return max(0.0, wake + fraction * self.period - time.perf_counter())


class LockstepClock(Clock):
    """Simulated time: tick ``k`` starts at ``k * period``; nothing ever sleeps.

    The emulator advances its physics by one control period on each GET P to group 4, so a
    tick that reads the positions is the step of time. Lateness is zero by construction.

    Parameters
    ----------
    reply_timeout : float
        Wall seconds a tick may wait for the replies (the emulator has to step physics first;
        a dropped reply costs this much wall time, never simulated time).
    freeze_gc : bool
        Same as for :class:`RealTimeClock`; off by default (batch runs create garbage in the
        same process, and no deadline is at stake).
    """

    lockstep = True

    def __init__(self, *, reply_timeout: float = 0.1, freeze_gc: bool = False) -> None:
        super().__init__()
        self._reply_timeout = float(reply_timeout)
        self.freeze_gc = bool(freeze_gc)
        self._k = 0
        self._gc_enabled: bool | None = None

    def enter_thread(self, period: float) -> dict[str, Any]:
        super().enter_thread(period)
        self._k = 0
        self.granted = {"clock": "lockstep", "period_s": self.period, "sched_fifo": False,
                        "sched_fifo_requested": False, "cpu": None, "gc_frozen": self.freeze_gc}
        if self.freeze_gc:
            self._gc_enabled = gc.isenabled()
            gc.collect()
            gc.freeze()
            gc.disable()
        return self.granted

    def exit_thread(self) -> None:
        if self._gc_enabled is not None:
            gc.unfreeze()
            if self._gc_enabled:
                gc.enable()
            self._gc_enabled = None

    def wait(self) -> tuple[float, float, int]:
        t = self._k * self.period
        self._k += 1
        return t, t, 0

    def now(self) -> float:
        return self._k * self.period

    def reply_timeout(self, wake: float, fraction: float) -> float:
        return self._reply_timeout


class ManualClock(Clock):
    """A clock stepped by hand (:class:`~wamctl.control.loop.ManualRunner`).

    :meth:`wait` returns the next release point at once; :attr:`lateness` is added to the wake
    time so that tests can make ticks late on purpose.
    """

    lockstep = True

    def __init__(self, *, reply_timeout: float = 0.0) -> None:
        super().__init__()
        self._k = 0
        self.lateness = 0.0
        self._reply_timeout = float(reply_timeout)

    def enter_thread(self, period: float) -> dict[str, Any]:
        super().enter_thread(period)
        self._k = 0
        self.granted = {"clock": "manual", "period_s": self.period, "sched_fifo": False,
                        "sched_fifo_requested": False, "cpu": None, "gc_frozen": False}
        return self.granted

    def wait(self) -> tuple[float, float, int]:
        t = self._k * self.period
        late = self.lateness
        skipped = int(late // self.period) if late >= self.period else 0
        self._k += 1 + skipped
        return t, t + late, skipped

    def now(self) -> float:
        return self._k * self.period

    def reply_timeout(self, wake: float, fraction: float) -> float:
        return self._reply_timeout

"""Tick statistics in preallocated numpy ring buffers, and the watchdog that reads them.

Per tick the loop writes four numbers into fixed arrays (no list, dict or array is created in
the tick); percentiles are computed only when someone asks for :meth:`TickStats.summary`,
outside the loop. Counters cover the whole run; percentiles cover the last ``capacity`` ticks.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from wamctl.errors import ConfigurationError, WatchdogError

__all__ = ["TickStats", "Watchdog"]


class TickStats:
    """Timing of every tick, in ring buffers of ``capacity`` entries.

    Parameters
    ----------
    capacity : int
        Ring size (ticks). 65536 holds 131 s at 500 Hz, 65 s at 1 kHz.

    Attributes
    ----------
    lateness : ndarray, shape (capacity,)
        Wake time minus deadline (s).
    interval : ndarray, shape (capacity,)
        Wake-to-wake time (s): the measured period.
    work : ndarray, shape (capacity,)
        Wall time from wake to torques sent (s).
    missing : ndarray of int16, shape (capacity,)
        Position replies missing in the tick.
    ticks, late_ticks, missed_replies, missed_reply_ticks, skipped : int
        Counters over the whole run (``missed_replies`` counts frames; ``missed_reply_ticks``
        ticks with at least one missing; ``skipped`` release points passed over in stalls).
    """

    def __init__(self, capacity: int = 65536) -> None:
        if capacity < 1:
            raise ConfigurationError(f"stats capacity must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        self.lateness = np.zeros(self.capacity)
        self.interval = np.zeros(self.capacity)
        self.work = np.zeros(self.capacity)
        self.missing = np.zeros(self.capacity, dtype=np.int16)
        self.period = 0.0
        self.reset()

    def reset(self, period: float = 0.0) -> None:
        """Forget everything (the buffers are kept)."""
        self.period = float(period)
        self.ticks = 0
        self.late_ticks = 0
        self.missed_replies = 0
        self.missed_reply_ticks = 0
        self.skipped = 0
        self.max_lateness = 0.0
        self._last_wake: float | None = None
        self.cpu_s = 0.0  # control-thread CPU time over the run (set by the runner)
        self.wall_s = 0.0  # wall time of the run (set by the runner)

    def record(self, lateness: float, wake: float, work: float, n_missing: int,
               late: bool, skipped: int) -> None:
        """Store one tick (called in the tick; allocation-free apart from Python floats)."""
        i = self.ticks % self.capacity
        self.lateness[i] = lateness
        self.interval[i] = (wake - self._last_wake) if self._last_wake is not None else self.period
        self._last_wake = wake
        self.work[i] = work
        self.missing[i] = n_missing
        self.ticks += 1
        if late:
            self.late_ticks += 1
        if n_missing:
            self.missed_replies += n_missing
            self.missed_reply_ticks += 1
        if skipped:
            self.skipped += skipped
        if lateness > self.max_lateness:
            self.max_lateness = lateness

    def window(self) -> slice:
        """The filled part of the ring buffers."""
        return slice(0, min(self.ticks, self.capacity))

    def summary(self) -> dict[str, Any]:
        """Counters and percentiles (µs) as a plain dict (JSON-ready)."""
        w = self.window()
        n = w.stop
        out: dict[str, Any] = {
            "ticks": self.ticks,
            "late_ticks": self.late_ticks,
            "missed_replies": self.missed_replies,
            "missed_reply_ticks": self.missed_reply_ticks,
            "skipped_deadlines": self.skipped,
            "period_s": self.period,
            "window_ticks": n,
        }
        if n:
            lat = self.lateness[w] * 1e6
            wk = self.work[w] * 1e6
            iv = self.interval[w]
            p = np.percentile(lat, [50, 90, 99, 99.9])
            out["lateness_us"] = {"p50": float(p[0]), "p90": float(p[1]), "p99": float(p[2]),
                                  "p999": float(p[3]), "max": float(self.max_lateness * 1e6)}
            q = np.percentile(wk, [50, 99])
            out["work_us"] = {"p50": float(q[0]), "p99": float(q[1]), "max": float(wk.max())}
            out["period_measured_s"] = {"mean": float(iv.mean()), "std": float(iv.std())}
        if self.ticks and self.wall_s > 0:
            out["wall_s"] = self.wall_s
            out["cpu_us_per_tick"] = self.cpu_s / self.ticks * 1e6
            out["rate_hz"] = self.ticks / self.wall_s
        return out


class Watchdog:
    """Stops the arm after too many missed replies or late ticks *in a row*.

    Parameters
    ----------
    max_missed : int
        Consecutive ticks with at least one missing position reply that trip the watchdog.
    max_late : int
        Consecutive late ticks that trip it. A tick that wakes after skipping ``k`` release
        points counts as ``k + 1`` late ticks: a 30 ms stall at 500 Hz is 15 lost ticks.
    late_threshold : float or None
        A tick is late when it wakes more than this after its deadline (s); ``None`` means half
        a period.

    Raises
    ------
    WatchdogError
        From :meth:`check`, once a limit is reached.
    """

    def __init__(self, *, max_missed: int = 5, max_late: int = 25,
                 late_threshold: float | None = None) -> None:
        if max_missed < 1 or max_late < 1:
            raise ConfigurationError("watchdog limits must be >= 1")
        self.max_missed = int(max_missed)
        self.max_late = int(max_late)
        self.late_threshold = late_threshold
        self.threshold = 0.0
        self.missed_streak = 0
        self.late_streak = 0

    def reset(self, period: float) -> None:
        """Arm for a run at ``period``."""
        self.threshold = self.late_threshold if self.late_threshold is not None else 0.5 * period
        self.missed_streak = 0
        self.late_streak = 0

    def is_late(self, lateness: float) -> bool:
        return lateness > self.threshold

    def check(self, n_missing: int, late: bool, skipped: int) -> None:
        """Update the streaks with one tick; raise :class:`WatchdogError` at a limit."""
        if n_missing:
            self.missed_streak += 1
            if self.missed_streak >= self.max_missed:
                raise WatchdogError(
                    f"{self.missed_streak} ticks in a row with missing position replies "
                    f"({n_missing} missing in the last); arm stopped"
                )
        else:
            self.missed_streak = 0
        if late or skipped:
            self.late_streak += 1 + skipped
            if self.late_streak >= self.max_late:
                raise WatchdogError(
                    f"{self.late_streak} late ticks in a row (threshold "
                    f"{self.threshold * 1e6:.0f} µs, {skipped} deadlines skipped in the last); "
                    "arm stopped"
                )
        else:
            self.late_streak = 0

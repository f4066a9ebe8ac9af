"""Injectable bus and device faults for the emulator, seeded and settable at run time.

A :class:`FaultInjector` belongs to one :class:`~sim_bus.server.SimServer` (``server.faults``);
tests toggle its attributes while the server runs:

=========================  ====================================================================
``drop_rate``              probability that a puck frame is never sent (per frame)
``latency``, ``jitter``    extra delay [s] of every puck frame: ``latency + U(0, jitter)``
                           (frames keep their order; a sender thread does the waiting)
``silent``                 set of puck ids that stop answering (and stop acting on frames)
``stuck``                  set of puck ids whose encoder freezes at its current count
``garbage_rate``           probability, per host frame received, of also putting one random
                           frame on the bus (random id 0..0x7FF, DLC 0..8, random bytes)
``inject_garbage(n)``      put ``n`` random frames on the bus now
``error_frame(kind)``      put a SocketCAN error frame on the bus now
                           (``"bus_off"``, ``"error_passive"``, ``"restarted"``,
                           ``"error_warning"``, ``"error_active"``, or a ``BusEventKind``)
``slip(factor, body)``     scenes: scale the friction of an object's geoms by ``factor``
                           (< 1 makes a grasped object slip); ``slip(1.0)`` restores it
=========================  ====================================================================

Every random draw comes from one ``numpy.random.Generator`` seeded from the server's seed, so a
lockstep run with faults is reproducible. What is *not* modelled: arbitration, bit timing, CRC
errors inside a frame, error counters (error frames are injected, not caused).
"""

from __future__ import annotations

import heapq
import itertools
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import can
import numpy as np

from wamctl.bus import BusEventKind, make_error_frame

if TYPE_CHECKING:  # pragma: no cover
    from sim_bus.server import SimServer

__all__ = ["FaultInjector"]

_KINDS = {
    "bus_off": BusEventKind.BUS_OFF,
    "error_passive": BusEventKind.ERROR_PASSIVE,
    "restarted": BusEventKind.RESTARTED,
    "error_warning": BusEventKind.ERROR_WARNING,
    "error_active": BusEventKind.ERROR_ACTIVE,
}


class FaultInjector:
    """Faults of one simulated bus (see the module docstring).

    Parameters
    ----------
    seed : int
        Seed of the injector's own generator.
    drop_rate, latency, jitter, garbage_rate : float
        Initial settings (all 0: no faults).
    silent, stuck : iterable of int
        Initial silent / stuck-encoder pucks.
    """

    def __init__(
        self,
        seed: int = 0,
        *,
        drop_rate: float = 0.0,
        latency: float = 0.0,
        jitter: float = 0.0,
        garbage_rate: float = 0.0,
        silent=(),
        stuck=(),
    ):
        self.rng = np.random.default_rng(seed)
        self.drop_rate = float(drop_rate)
        self.latency = float(latency)
        self.jitter = float(jitter)
        self.garbage_rate = float(garbage_rate)
        self.silent: set[int] = set(silent)
        self.stuck: _StuckSet = _StuckSet(stuck)
        self.dropped = 0
        self.garbage_sent = 0
        self.delayed = 0
        self._server: SimServer | None = None

    # ------------------------------------------------------------------ wiring

    def attach(self, server: SimServer) -> None:
        """Bind to a server (done by the server)."""
        self._server = server
        self.stuck._on_discard = server.release_encoder

    @property
    def active(self) -> bool:
        """Whether any per-frame fault is on."""
        return bool(self.drop_rate or self.latency or self.jitter or self.garbage_rate)

    def clear(self) -> None:
        """Turn every fault off (stuck encoders are released)."""
        self.drop_rate = self.latency = self.jitter = self.garbage_rate = 0.0
        self.silent.clear()
        self.stuck.clear()
        if self._server is not None and getattr(self._server.world, "friction_scaled", False):
            self.slip(1.0)

    # ------------------------------------------------------------------ per-frame decisions

    def drop(self) -> bool:
        """Draw whether the next puck frame is lost."""
        if self.drop_rate and self.rng.random() < self.drop_rate:
            self.dropped += 1
            return True
        return False

    def delay(self) -> float:
        """Draw the extra delay [s] of the next puck frame."""
        d = self.latency
        if self.jitter:
            d += float(self.rng.random()) * self.jitter
        return d

    def garbage_frame(self) -> can.Message:
        """One random frame (random 11-bit id, DLC 0..8, random data)."""
        rng = self.rng
        dlc = int(rng.integers(0, 9))
        return can.Message(
            arbitration_id=int(rng.integers(0, 0x800)),
            data=bytes(rng.integers(0, 256, size=dlc, dtype=np.uint8)),
            is_extended_id=False,
        )

    def maybe_garbage(self) -> bool:
        """Draw whether a garbage frame follows the host frame just received."""
        return bool(self.garbage_rate) and self.rng.random() < self.garbage_rate

    # ------------------------------------------------------------------ immediate injections

    def inject_garbage(self, n: int = 1) -> None:
        """Put ``n`` random frames on the bus now."""
        server = self._require()
        for _ in range(n):
            server.put_frame(self.garbage_frame())
            self.garbage_sent += 1

    def error_frame(self, kind: str | BusEventKind) -> None:
        """Put a SocketCAN-style error frame on the bus (bus-off, error-passive, restarted, ...)."""
        if isinstance(kind, str):
            try:
                kind = _KINDS[kind]
            except KeyError:
                raise ValueError(
                    f"unknown error frame kind {kind!r}; use one of {sorted(_KINDS)}"
                ) from None
        self._require().put_frame(make_error_frame(kind, timestamp=time.time()))

    def slip(self, factor: float, body: str | None = None) -> list[str]:
        """Scale the sliding friction of a scene object's geoms (``factor`` < 1: it slips).

        Parameters
        ----------
        factor : float
            Multiplier on the original friction; 1.0 restores it.
        body : str, optional
            Body whose geoms change; default: every geom not on the robot (``wam_``/``bhand_``).

        Returns
        -------
        list of str
            Names of the bodies changed.
        """
        server = self._require()
        with server.lock:
            return server.world.scale_friction(factor, body)

    def _require(self) -> SimServer:
        if self._server is None:
            raise RuntimeError("this FaultInjector is not attached to a running SimServer")
        return self._server


class _StuckSet(set):
    """A set of puck ids whose encoders are frozen; discarding one releases it."""

    _on_discard: Callable[[int], None] | None = None

    def discard(self, pid: int) -> None:  # type: ignore[override]
        super().discard(pid)
        if self._on_discard is not None:
            self._on_discard(pid)

    def remove(self, pid: int) -> None:  # type: ignore[override]
        super().remove(pid)
        if self._on_discard is not None:
            self._on_discard(pid)

    def clear(self) -> None:
        ids = list(self)
        super().clear()
        if self._on_discard is not None:
            for pid in ids:
                self._on_discard(pid)


class DelayedSender:
    """Sends frames after a delay, in order, on its own thread (latency/jitter faults)."""

    def __init__(self, send: Callable[[can.Message], None]):
        self._send = send
        self._heap: list[tuple[float, int, can.Message]] = []
        self._seq = itertools.count()
        self._cv = threading.Condition()
        self._stop = False
        self._last_due = 0.0
        self._thread = threading.Thread(target=self._run, name="sim-delayed-tx", daemon=True)
        self._thread.start()

    def submit(self, msg: can.Message, delay: float) -> None:
        due = time.monotonic() + delay
        with self._cv:
            due = max(due, self._last_due)  # keep the order frames were produced in
            self._last_due = due
            heapq.heappush(self._heap, (due, next(self._seq), msg))
            self._cv.notify()

    def _run(self) -> None:
        while True:
            with self._cv:
                while not self._stop and (not self._heap or self._heap[0][0] > time.monotonic()):
                    timeout = (
                        None if not self._heap else max(0.0, self._heap[0][0] - time.monotonic())
                    )
                    self._cv.wait(timeout)
                if self._stop:
                    return
                _, _, msg = heapq.heappop(self._heap)
            try:
                self._send(msg)
            except Exception:  # the bus closed under us: nothing left to deliver to
                return

    def close(self) -> None:
        with self._cv:
            self._stop = True
            self._cv.notify()
        self._thread.join(timeout=1.0)

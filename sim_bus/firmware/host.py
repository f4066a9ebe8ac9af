"""What an emulated puck may ask of the server it runs in: a narrow, typed host interface.

The firmware (:mod:`sim_bus.firmware`) never sees the whole :class:`~sim_bus.server.SimServer`;
it is written against :class:`PuckHost`, the few members it uses: the clocks, seeded
randomness, the event log, the two invalidations of the server's precomputed tables, the
encoder fault and the arm pucks (the safety puck watches them). ``SimServer`` implements it;
a unit test of a single puck may pass ``None`` (no host: no delays, no randomness) or a small
stand-in.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from sim_bus.firmware.base import PuckFirmware

__all__ = ["PuckHost"]


@runtime_checkable
class PuckHost(Protocol):
    """The server, as the firmware sees it."""

    #: Lockstep clock (simulated time moves with the driver's ticks) instead of real time.
    lockstep: bool
    #: Drop-off after SET STAT := 2 [s], on :meth:`delay_clock`.
    wake_delay: float

    @property
    def sim_time(self) -> float:
        """Simulated time [s]: the safety timers (velocity, heartbeat, auto-activate)."""
        ...

    def delay_clock(self) -> float:
        """The clock the firmware's delays run on [s] (wake drop-off, pendant lights)."""
        ...

    def rng_for(self, puck_id: int) -> np.random.Generator:
        """A seeded generator for puck ``puck_id``'s next power-up."""
        ...

    def log_event(self, kind: str, detail: str = "") -> None:
        """Record an event (E-stop, fault, pendant press) in the server's log."""
        ...

    def invalidate_routes(self) -> None:
        """A puck's groups changed (GRPA/B/C)."""
        ...

    def invalidate_control(self) -> None:
        """A puck's need for per-step control (or its braking) changed."""
        ...

    def encoder_stuck(self, puck_id: int) -> bool:
        """The stuck-encoder fault holds puck ``puck_id``'s count."""
        ...

    @property
    def arm_pucks(self) -> Sequence[PuckFirmware]:
        """The WAM motor pucks 1-7, in id order."""
        ...

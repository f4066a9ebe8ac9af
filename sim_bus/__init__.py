"""``sim_bus``: the simulated Barrett WAM + BarrettHand on a CAN bus (the other side of the bus).

* :class:`sim_bus.server.SimServer` binds emulated pucks (:mod:`sim_bus.firmware`) to a bus,
  in real time or lockstep; ``wamctl sim serve`` runs it as its own process.
* :class:`sim_bus.faults.FaultInjector` injects bus and device faults.
* :mod:`sim_bus.physics` is the MuJoCo world the pucks drive.

The names below are imported lazily, so ``import sim_bus`` does not load MuJoCo.
"""

from __future__ import annotations

from typing import Any

__all__ = ["FaultInjector", "SimServer"]


def __getattr__(name: str) -> Any:
    if name == "SimServer":
        from sim_bus.server import SimServer

        return SimServer
    if name == "FaultInjector":
        from sim_bus.faults import FaultInjector

        return FaultInjector
    raise AttributeError(f"module 'sim_bus' has no attribute {name!r}")

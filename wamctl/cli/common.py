"""What every subcommand shares: the bus arguments, the bus session, and output.

Every command takes ``--bus SPEC`` (``virtual:NAME``, ``socketcan:IFACE``,
``remote:ws://127.0.0.1:PORT/``; default ``socketcan:wamcan0``, the name the udev rules give
the adapter), ``--sim`` to start the emulator in this process on a private in-process ``wamsim`` channel
(``sim:NAME``: the emulated pucks answer in the sender's thread; ``--bus virtual:NAME`` puts
them on a python-can virtual channel instead) (with
``--lockstep``, ``--scene`` and ``--seed``), and ``--json`` for machine-readable output.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import can

from wamctl.bus import Dispatcher, close_bus, open_bus

__all__ = ["BusSession", "add_bus_arguments", "bus_session", "emit"]

DEFAULT_BUS = "socketcan:wamcan0"
_session_counter = 0


def add_bus_arguments(
    parser: argparse.ArgumentParser, *, sim_default_lockstep: bool = False
) -> None:
    """Add ``--bus``, ``--sim``, ``--lockstep``, ``--scene``, ``--seed`` and ``--json``."""
    group = parser.add_argument_group("bus")
    group.add_argument(
        "--bus",
        metavar="SPEC",
        default=None,
        help=f"virtual:NAME | socketcan:IFACE | remote:ws://127.0.0.1:PORT/ | sim:NAME "
        f"(default {DEFAULT_BUS}; with --sim a private in-process sim: channel)",
    )
    group.add_argument("--sim", action="store_true", help="start the simulated WAM in this process")
    group.add_argument(
        "--lockstep",
        action="store_true",
        default=sim_default_lockstep,
        help="with --sim: simulated time advances one control period per tick (deterministic, fast)",
    )
    group.add_argument("--scene", default="empty", help="with --sim: scene name (default: empty)")
    group.add_argument("--seed", type=int, default=0, help="with --sim: random seed (default: 0)")
    group.add_argument("--no-hand", action="store_true", help="with --sim: no BarrettHand")
    group.add_argument("--ft", action="store_true", help="with --sim: add the F/T sensor (puck 8)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


@dataclass
class BusSession:
    """An open bus, its dispatcher, and the in-process simulator when ``--sim`` was given."""

    bus: can.BusABC
    dispatcher: Dispatcher
    server: Any = None  # sim_bus.server.SimServer when --sim
    spec: str = ""

    @property
    def lockstep(self) -> bool:
        return bool(self.server is not None and getattr(self.server, "lockstep", False))


@contextmanager
def bus_session(args: argparse.Namespace, **server_options: Any) -> Iterator[BusSession]:
    """Open the bus named by ``args`` (starting the simulator first with ``--sim``).

    The simulator, the dispatcher and the bus are closed on exit, in that order reversed.
    """
    global _session_counter
    server = None
    spec = args.bus
    if args.sim:
        from wamctl.simulation import SimServer  # the simulator is optional at run time

        _session_counter += 1
        spec = spec or f"sim:wamctl-sim-{os.getpid()}-{_session_counter}"
        server = SimServer(
            spec,
            scene=args.scene,
            lockstep=args.lockstep,
            seed=args.seed,
            hand=not getattr(args, "no_hand", False),
            ft=getattr(args, "ft", False),
            **server_options,
        )
        server.start()
    spec = spec or DEFAULT_BUS
    try:
        bus = open_bus(spec)
    except BaseException:
        if server is not None:
            server.stop()
        raise
    dispatcher = Dispatcher(bus)
    try:
        yield BusSession(bus=bus, dispatcher=dispatcher, server=server, spec=spec)
    finally:
        dispatcher.close()
        close_bus(bus)
        if server is not None:
            server.stop()


def emit(args: argparse.Namespace, payload: dict[str, Any], text: str | None = None) -> None:
    """Print ``payload`` as one JSON object with ``--json``, else ``text`` (or a plain rendering)."""
    if getattr(args, "json", False):
        json.dump(payload, sys.stdout, default=_jsonable)
        sys.stdout.write("\n")
    else:
        sys.stdout.write((text if text is not None else _plain(payload)) + "\n")
    sys.stdout.flush()


def _jsonable(obj: Any) -> Any:
    try:
        import numpy as np

        if isinstance(obj, np.ndarray):
            return obj.tolist()
        if isinstance(obj, np.generic):
            return obj.item()
    except ImportError:  # pragma: no cover
        pass
    if hasattr(obj, "_asdict"):
        return obj._asdict()
    return str(obj)


def _plain(payload: dict[str, Any]) -> str:
    return "\n".join(f"{k}: {v}" for k, v in payload.items())

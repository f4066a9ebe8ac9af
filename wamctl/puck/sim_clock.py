"""How the emulated safety puck tells a driver that it is a simulator, and which clock it runs.

The emulator's safety puck (node 10) answers two of the general-purpose registers of the
safety table (spec §3.1, ids 34-41 ``X0``-``X7``) with fixed, read-only values:

* ``X6`` = :data:`SIGNATURE` (``0x5753``, "WS"): "this is the wamctl simulator";
* ``X7`` = :data:`CLOCK_REALTIME` (1) or :data:`CLOCK_LOCKSTEP` (2).

A real safety board stores whatever was last written there (0 after power-up), so a driver
that reads a different ``X6`` knows it talks to hardware (or an old simulator) and runs in real
time. Both sides import these numbers from here: the driver never imports ``sim_bus``.
"""

from __future__ import annotations

from collections.abc import Callable

__all__ = [
    "CLOCK_LOCKSTEP",
    "CLOCK_NAMES",
    "CLOCK_PROP",
    "CLOCK_REALTIME",
    "SIGNATURE",
    "SIGNATURE_PROP",
    "clock_name",
    "peer_clock",
]

#: Safety-table property holding :data:`SIGNATURE` on the emulated board.
SIGNATURE_PROP = "X6"
#: Safety-table property holding the clock code on the emulated board.
CLOCK_PROP = "X7"
SIGNATURE = 0x5753
CLOCK_REALTIME = 1
CLOCK_LOCKSTEP = 2
CLOCK_NAMES = {CLOCK_REALTIME: "realtime", CLOCK_LOCKSTEP: "lockstep"}


def clock_name(signature: int, code: int) -> str | None:
    """``"realtime"`` / ``"lockstep"`` for a simulator's (X6, X7), ``None`` for anything else."""
    if signature != SIGNATURE:
        return None
    return CLOCK_NAMES.get(code)


def peer_clock(get: Callable[[str], int]) -> str | None:
    """The clock of the simulator behind a safety puck, or ``None`` for hardware.

    Parameters
    ----------
    get : callable
        ``get(name) -> int`` reads a safety-puck property (e.g. ``robot.safety.puck.get``);
        any exception (no reply, property unknown to the table) counts as "not a simulator".

    Returns
    -------
    str or None
        ``"realtime"``, ``"lockstep"``, or ``None`` (a real board, or no answer).
    """
    try:
        return clock_name(int(get(SIGNATURE_PROP)), int(get(CLOCK_PROP)))
    except Exception:  # a real board may not answer X6/X7 the same way: it is not a simulator
        return None

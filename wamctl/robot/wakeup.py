"""Wake pucks from their monitor firmware, one at a time (spec §4.4 step 4).

For each sleeping puck: SET STAT := 2 to its node id, then pause ``spacing`` seconds before
the next (its transceiver drops off the bus while it reboots; talking while transceivers drop
off or come back can push the host into bus-off: never a broadcast). Then wait ``settle``
seconds, and ask each puck STAT with a ``check_window`` reply window: it must say READY.
Finally VERS and STAT are re-read and the puck switches to its main-firmware table.
"""

from __future__ import annotations

import time
from collections.abc import Iterable

from wamctl.devices.puck import Puck
from wamctl.errors import PuckTimeoutError, WakeError
from wamctl.puck.properties import Status

__all__ = ["CHECK_WINDOW", "SETTLE", "SPACING", "wake"]

#: libbarrett TURN_OFF_TIME: seconds between two wake commands.
SPACING = 0.010
#: libbarrett WAKE_UP_TIME: seconds to wait after the last wake command.
SETTLE = 1.0
#: Seconds each post-wake STAT check waits for its reply.
CHECK_WINDOW = 0.050
_STAT = 5


def wake(
    pucks: Iterable[Puck],
    *,
    spacing: float = SPACING,
    settle: float = SETTLE,
    check_window: float = CHECK_WINDOW,
    check_retries: int = 1,
) -> list[Puck]:
    """Wake every puck still in STAT RESET; return the ones that were woken.

    Pucks already READY are left alone (but their table is kept current).

    Raises
    ------
    WakeError
        If a puck did not answer STAT, or answered something other than READY; the message
        lists every such puck and what it said.
    """
    todo = [p for p in pucks if not p.awake]
    if not todo:
        return []
    dispatcher = todo[0].dispatcher
    for p in todo:
        p.set("STAT", int(Status.READY))  # monitor and main tables agree on STAT = 5
        time.sleep(spacing)
    if settle > 0:
        dispatcher.wait_idle(settle)
    failed: list[str] = []
    for p in todo:
        try:
            stat = p.get_id(_STAT, "STAT", 16, check_window, check_retries)
        except PuckTimeoutError:
            failed.append(f"puck {p.id}: no reply to STAT within {check_window * 1e3:.0f} ms")
            continue
        if stat != Status.READY:
            failed.append(f"puck {p.id}: STAT = {stat}, not READY (2)")
            p.status = stat
            continue
        p.refresh()
    if failed:
        raise WakeError("failed to wake puck(s): " + "; ".join(failed))
    return todo

"""Find the pucks on the bus, one known id at a time, safety puck first (spec §1.4, §4.4).

Never a broadcast: each candidate id gets its own GET STAT with a short reply window (a
group GET to sleeping pucks is the kind of traffic that wedges devices). A puck that answers
is then asked ROLE, VERS and STAT (universal ids) and gets its property table.

Which robot the pucks make (libbarrett ``ProductManager``):

* pucks 1-7 → a 7-DOF WAM; puck 7 is woken alone and its POLES read: 6 = wrist (wam7w),
  8 = gimbals (wam7g);
* pucks 1-4 and none of 5-7 → wam4; pucks 1-3 and none of 4-7 → wam3;
* pucks 11-14 → BarrettHand; puck 8 → force/torque sensor; puck 10 → safety module.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from wamctl.bus import Dispatcher
from wamctl.devices.puck import Puck, reply_matcher
from wamctl.errors import DiscoveryError, PuckTimeoutError
from wamctl.puck import codec
from wamctl.puck.ids import ARM_IDS, FT_ID, HAND_IDS, SAFETY_ID, Group

__all__ = ["KNOWN_IDS", "Inventory", "arm_kind", "discover", "probe"]

#: Ids a WAM system uses, in the order they are probed: safety first.
KNOWN_IDS: tuple[int, ...] = (SAFETY_ID, *ARM_IDS, FT_ID, *HAND_IDS)
#: Reply window for the presence probe, seconds (libbarrett: 1 ms; a loaded host or a
#: cross-process simulator needs more).
PROBE_WINDOW = 0.01
_STAT = 5


@dataclass
class Inventory:
    """What discovery found.

    Attributes
    ----------
    pucks : dict
        id → :class:`Puck` (ROLE, VERS, STAT read), in probe order.
    kind : str or None
        "wam7w", "wam7g", "wam4", "wam3", or None without an arm (set by :func:`arm_kind`).
    seconds : float
        Wall time the probe took.
    """

    pucks: dict[int, Puck] = field(default_factory=dict)
    kind: str | None = None
    seconds: float = 0.0

    @property
    def safety(self) -> bool:
        return SAFETY_ID in self.pucks

    @property
    def hand(self) -> bool:
        return all(i in self.pucks for i in HAND_IDS)

    @property
    def ft(self) -> bool:
        return FT_ID in self.pucks

    @property
    def arm_ids(self) -> tuple[int, ...]:
        return tuple(i for i in ARM_IDS if i in self.pucks)

    def as_dict(self) -> dict[str, object]:
        """The JSON shape of ``wamctl discover``."""
        return {
            "pucks": [
                {
                    "id": p.id,
                    "role": p.role_name,
                    "role_word": p.role,
                    "status": p.status_name,
                    "version": p.version,
                }
                for p in self.pucks.values()
            ],
            "robot": self.kind,
            "hand": self.hand,
            "ft": self.ft,
            "safety": self.safety,
            "seconds": round(self.seconds, 4),
        }


def probe(dispatcher: Dispatcher, node_id: int, *, window: float = PROBE_WINDOW, retries: int = 1) -> bool:
    """GET STAT to one node id; True if it answers within ``window`` seconds (per attempt)."""
    msg = codec.make_get(node_id, _STAT)
    key = (node_id, int(Group.OTHER))
    for _ in range(max(0, retries) + 1):
        try:
            dispatcher.request(msg, [key], window, match=reply_matcher(_STAT))
            return True
        except PuckTimeoutError:
            continue
    return False


def discover(
    dispatcher: Dispatcher,
    *,
    ids: Iterable[int] = KNOWN_IDS,
    window: float = PROBE_WINDOW,
    retries: int = 1,
    timeout: float = 0.05,
) -> Inventory:
    """Probe ``ids`` one at a time and identify the pucks that answer.

    Parameters
    ----------
    ids : iterable of int
        Node ids to probe, in order (default: safety, arm, F/T, hand). Pass ``range(1, 32)``
        for libbarrett's full scan.
    window : float
        Seconds each presence probe waits.
    retries : int
        Further probes of a silent id.
    timeout : float
        Seconds each ROLE/VERS/STAT read waits once a puck answered.

    Returns
    -------
    Inventory
        Without :attr:`Inventory.kind` (see :func:`arm_kind`, which may wake puck 7).
    """
    t0 = time.monotonic()
    inv = Inventory()
    for node_id in ids:
        if not probe(dispatcher, node_id, window=window, retries=retries):
            continue
        puck = Puck(dispatcher, node_id)
        puck.refresh(role=True, timeout=timeout)
        inv.pucks[node_id] = puck
    inv.seconds = time.monotonic() - t0
    return inv


def arm_kind(inv: Inventory, wake_one: Callable[[Puck], None] | None = None) -> str | None:
    """Name the arm the inventory holds, waking puck 7 to read POLES for a 7-DOF arm.

    Parameters
    ----------
    inv : Inventory
        Updated in place (``kind``).
    wake_one : callable, optional
        Wakes one puck (``lambda p: wake([p])``); needed when puck 7 is asleep.

    Raises
    ------
    DiscoveryError
        For a set of arm pucks that makes no known WAM, or a POLES value that is neither 6 nor 8.
    """
    present = set(inv.arm_ids)
    if not present:
        inv.kind = None
        return None
    if present == set(ARM_IDS):
        p7 = inv.pucks[7]
        if not p7.awake:
            if wake_one is None:
                raise DiscoveryError("puck 7 is asleep; cannot tell a wrist from gimbals without waking it")
            wake_one(p7)
        poles = p7.get("POLES")
        if poles == 6:
            inv.kind = "wam7w"
        elif poles == 8:
            inv.kind = "wam7g"
        else:
            raise DiscoveryError(f"puck 7 reports POLES = {poles}; expected 6 (wrist) or 8 (gimbals)")
    elif present == {1, 2, 3, 4}:
        inv.kind = "wam4"
    elif present == {1, 2, 3}:
        inv.kind = "wam3"
    else:
        raise DiscoveryError(
            f"arm pucks {sorted(present)} make no known WAM (need 1-7, 1-4 or 1-3); "
            "check cabling and puck ids"
        )
    return inv.kind

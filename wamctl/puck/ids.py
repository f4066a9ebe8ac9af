"""Node ids, groups and the 11-bit CAN identifier of the puck protocol (spec §1.2–1.5).

::

    bit: 10 | 9  8  7  6  5 | 4  3  2  1  0
          G |   FROM (5)    |   TO (5)

``G`` set means TO is a group number. The host is node 0; pucks are 1..31. Pucks never send
to a node id: every puck frame goes to a feedback group, and the host tells replies apart by
the pair (FROM, group).
"""

from __future__ import annotations

from enum import IntEnum

from wamctl.errors import ProtocolError

__all__ = [
    "ARM_IDS",
    "FROM_MASK",
    "FT_ID",
    "GROUP_FLAG",
    "HAND_IDS",
    "HOST_ID",
    "MAX_ID",
    "MIN_ID",
    "NODE_ID_MASK",
    "SAFETY_ID",
    "TO_MASK",
    "Group",
    "can_id",
    "reply_id",
    "split_id",
]

HOST_ID = 0
MIN_ID = 1
MAX_ID = 31
FT_ID = 8
SAFETY_ID = 10
ARM_IDS: tuple[int, ...] = (1, 2, 3, 4, 5, 6, 7)
HAND_IDS: tuple[int, ...] = (11, 12, 13, 14)

GROUP_FLAG = 0x400
FROM_MASK = 0x3E0
TO_MASK = 0x41F
NODE_ID_MASK = 0x1F
NODE_ID_WIDTH = 5


class Group(IntEnum):
    """Groups libbarrett uses (spec §1.3). Broadcast groups 0-5, feedback groups 3 and 6-12."""

    WHOLE_BUS = 0
    LOWER_WAM = 1
    UPPER_WAM = 2
    MOTOR_POSITION = 3
    WAM = 4
    HAND = 5
    OTHER = 6
    SECONDARY_POSITION = 7
    TACT_TOP10 = 8
    TACT_FULL = 9
    FT_FORCE = 10
    FT_TORQUE = 11
    FT_ACCEL = 12


def _check_node(value: int, what: str, low: int = 0) -> int:
    if not isinstance(value, int) or isinstance(value, bool):
        raise ProtocolError(f"{what} must be an int, got {type(value).__name__}")
    if not low <= value <= MAX_ID:
        raise ProtocolError(f"{what} must be in {low}..{MAX_ID}, got {value}")
    return value


def can_id(src: int, dst: int, *, group: bool = False) -> int:
    """Compose an 11-bit CAN id.

    Parameters
    ----------
    src : int
        Sender node id, 0 (host) to 31.
    dst : int
        Destination node id (1..31) or, with ``group=True``, group number (0..31).
    group : bool
        Whether ``dst`` is a group.

    Returns
    -------
    int
        ``(G << 10) | (src << 5) | dst``.

    Raises
    ------
    ProtocolError
        If a field is out of range (a node destination of 0 is refused: nothing listens there).
    """
    _check_node(src, "source node id")
    _check_node(dst, "destination group" if group else "destination node id", 0 if group else 1)
    return (GROUP_FLAG if group else 0) | (src << NODE_ID_WIDTH) | dst


def split_id(arbitration_id: int) -> tuple[int, int, bool]:
    """Split an 11-bit CAN id into ``(src, dst, is_group)``.

    Raises
    ------
    ProtocolError
        If the id does not fit in 11 bits.
    """
    if not isinstance(arbitration_id, int) or not 0 <= arbitration_id <= 0x7FF:
        raise ProtocolError(f"not an 11-bit CAN id: {arbitration_id!r}")
    return (
        (arbitration_id & FROM_MASK) >> NODE_ID_WIDTH,
        arbitration_id & NODE_ID_MASK,
        bool(arbitration_id & GROUP_FLAG),
    )


def reply_id(puck: int, group: int) -> int:
    """The CAN id on which ``puck`` answers into feedback ``group`` (e.g. 0x466 = puck 3, group 6)."""
    return can_id(puck, group, group=True)

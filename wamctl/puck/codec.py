"""Bytes of the puck protocol, both directions, pure (spec §2).

No I/O, no threads, no state: every function maps values to ``bytes`` or ``bytes`` to values
and raises :class:`~wamctl.errors.ProtocolError` on anything the spec does not allow. The
driver uses the ``encode_get``/``encode_set``/``decode_*`` side, the emulator the
``decode_set``/``encode_reply``/``encode_position`` side; the ``make_*`` helpers wrap the bytes
in :class:`can.Message` with the right id.

Layouts (spec §2.2-2.8):

* GET: ``[prop]`` (DLC 1).  SET: ``[0x80|prop, 0, v0, v1, v2, v3]`` (DLC 6) or ``[0x80|prop, 0, lo, hi]``
  (DLC 4, 16-bit). Standard reply: same shape as a SET, from the puck, on group 6.
* Packed position: 22-bit two's complement per 3-byte field, bit 7 of each field's first byte set
  by pucks; bits 7 and 6 are masked on decoding.
* Packed torques: ``0xAA`` then four 14-bit two's complement values, MSB first, no gaps.
* F/T: three little-endian int16 per frame (force/256 N, torque/4096 N·m, accel/1024).
* Tactile FULL: 5 frames per pad, sequence number in the high nibble of byte 0, 12-bit cells.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import can

from wamctl.errors import ProtocolError
from wamctl.puck.ids import HOST_ID, Group, can_id

__all__ = [
    "CELLS_PER_PAD",
    "MAX_PUCK_TORQUE",
    "POSITION_MAX",
    "POSITION_MIN",
    "PROP_FT",
    "PROP_P",
    "PROP_T",
    "SET_FLAG",
    "TORQUE_HEADER",
    "data_frame",
    "decode_ft_accel",
    "decode_ft_force",
    "decode_ft_torque",
    "decode_get",
    "decode_position",
    "decode_reply",
    "decode_set",
    "decode_tactile_frame",
    "decode_tactile_full",
    "encode_ft_accel",
    "encode_ft_force",
    "encode_ft_torque",
    "encode_get",
    "encode_position",
    "encode_reply",
    "encode_set",
    "encode_tactile_full",
    "make_get",
    "make_packed_torques",
    "make_set",
    "pack_torques",
    "saturate_torque",
    "unpack_torques",
]

SET_FLAG = 0x80
PROPERTY_MASK = 0x7F
PROP_T = 42  # T / TORQ on modern motor firmware
PROP_P = 48  # P / AP
PROP_FT = 54  # F/T table: FT
TORQUE_HEADER = SET_FLAG | PROP_T  # 0xAA
MAX_PUCK_TORQUE = 8191
POSITION_MIN = -(1 << 21)
POSITION_MAX = (1 << 21) - 1
CELLS_PER_PAD = 24
_POSITION_FLAG = 0x80
_TORQUE_PREFIX = bytes((TORQUE_HEADER,))

_INT_LIMITS = {16: (-(1 << 15), (1 << 16) - 1), 32: (-(1 << 31), (1 << 32) - 1)}


def _as_bytes(data: object, what: str) -> bytes:
    if isinstance(data, bytes):
        return data
    if isinstance(data, (bytearray, memoryview)):
        return bytes(data)
    raise ProtocolError(f"{what}: expected bytes, got {type(data).__name__}")


def _check_prop(prop_id: object) -> int:
    if not isinstance(prop_id, int) or isinstance(prop_id, bool) or not 0 <= prop_id <= 0x7F:
        raise ProtocolError(f"property id must be an int in 0..127, got {prop_id!r}")
    return prop_id


# --------------------------------------------------------------------------- GET / SET / reply


def encode_get(prop_id: int) -> bytes:
    """GET request: one byte, the property id with bit 7 clear (spec §2.1)."""
    return bytes((_check_prop(prop_id),))


def decode_get(data: bytes) -> int:
    """The property id of a GET request (emulator side)."""
    data = _as_bytes(data, "GET")
    if len(data) != 1:
        raise ProtocolError(f"a GET has 1 data byte, got {len(data)}")
    if data[0] & SET_FLAG:
        raise ProtocolError(f"a GET has bit 7 clear, got {data[0]:#04x}")
    return data[0]


def _encode_value(prop_id: int, value: int, width: int, what: str) -> bytes:
    _check_prop(prop_id)
    if width not in _INT_LIMITS:
        raise ProtocolError(f"{what}: width must be 16 or 32, got {width!r}")
    if not isinstance(value, int) or isinstance(value, bool):
        raise ProtocolError(f"{what} of property {prop_id}: value must be an int, got {value!r}")
    low, high = _INT_LIMITS[width]
    if not low <= value <= high:
        raise ProtocolError(f"{what} of property {prop_id}: {value} does not fit in {width} bits")
    nbytes = width // 8
    return bytes((SET_FLAG | prop_id, 0)) + (value & ((1 << width) - 1)).to_bytes(nbytes, "little")


def encode_set(prop_id: int, value: int, *, width: int = 32) -> bytes:
    """SET request ``[0x80|prop, 0, value LE]``: 6 bytes (width 32) or 4 bytes (width 16).

    libbarrett always sends 6 bytes; Barrett's own examples use 4 for 16-bit properties
    (spec §2.2). Values may be given signed or as their unsigned bit pattern.

    Raises
    ------
    ProtocolError
        If the id, the width or the value is out of range.
    """
    return _encode_value(prop_id, value, width, "SET")


def _decode_value(data: bytes, what: str) -> tuple[int, int]:
    if len(data) not in (4, 6):
        raise ProtocolError(f"{what}: DLC must be 4 or 6, got {len(data)}")
    if not data[0] & SET_FLAG:
        raise ProtocolError(f"{what}: bit 7 of byte 0 must be set, got {data[0]:#04x}")
    if data[1] != 0:
        raise ProtocolError(f"{what}: byte 1 must be 0, got {data[1]:#04x}")
    return data[0] & PROPERTY_MASK, int.from_bytes(data[2:], "little", signed=True)


def decode_reply(data: bytes, prop_id: int) -> int:
    """Value of a standard property reply, with every check of spec §2.3.

    Parameters
    ----------
    data : bytes
        The reply's data field (DLC 4 or 6).
    prop_id : int
        The property that was asked for.

    Returns
    -------
    int
        The value, sign-extended from 16 (DLC 4) or 32 (DLC 6) bits.

    Raises
    ------
    ProtocolError
        If the DLC is not 4 or 6, bit 7 of byte 0 is clear, byte 0 names another property,
        or byte 1 is not 0.
    """
    data = _as_bytes(data, "reply")
    _check_prop(prop_id)
    got, value = _decode_value(data, "reply")
    if got != prop_id:
        raise ProtocolError(f"reply is for property {got}, expected {prop_id}")
    return value


def decode_set(data: bytes) -> tuple[int, int]:
    """``(prop_id, value)`` of a host SET, DLC 4 or 6 (the emulator accepts both, spec §2.2)."""
    return _decode_value(_as_bytes(data, "SET"), "SET")


def encode_reply(prop_id: int, value: int, *, width: int = 16) -> bytes:
    """Standard reply from a puck: DLC 4 for a 16-bit property, DLC 6 for a 32-bit one.

    A stored value wider than 16 bits in a 16-bit property is truncated to its low 16 bits,
    as a 16-bit register would hold it.
    """
    _check_prop(prop_id)
    if width == 16:
        value = ((int(value) + (1 << 15)) & 0xFFFF) - (1 << 15)
    elif width == 32:
        value = ((int(value) + (1 << 31)) & 0xFFFFFFFF) - (1 << 31)
    return _encode_value(prop_id, value, width, "reply")


# --------------------------------------------------------------------------- packed positions


def _pos_field(count: int) -> bytes:
    if not isinstance(count, int) or isinstance(count, bool):
        raise ProtocolError(f"position count must be an int, got {count!r}")
    if not POSITION_MIN <= count <= POSITION_MAX:
        raise ProtocolError(f"position {count} outside the 22-bit range ±2^21")
    raw = count & 0x3FFFFF
    return bytes((_POSITION_FLAG | (raw >> 16), (raw >> 8) & 0xFF, raw & 0xFF))


def encode_position(count: int, secondary: int | None = None) -> bytes:
    """Packed position reply: 3 bytes, or 6 with a secondary encoder (spec §2.4).

    Bit 7 of each field's first byte is set, as real pucks send it; bit 6 is 0. A puck
    reports the low 22 bits of its 32-bit count: wrap with :func:`wrap_position` first.
    """
    out = _pos_field(count)
    if secondary is not None:
        out += _pos_field(secondary)
    return out


def wrap_position(count: int) -> int:
    """The 22-bit two's-complement value a puck reports for its 32-bit count."""
    return ((int(count) + (1 << 21)) & 0x3FFFFF) - (1 << 21)


def _pos_decode(b0: int, b1: int, b2: int) -> int:
    value = ((b0 & 0x3F) << 16) | (b1 << 8) | b2
    return value - (1 << 22) if value & 0x200000 else value


def decode_position(data: bytes) -> int | tuple[int, int]:
    """Count(s) of a packed position reply; flag bits 7 and 6 are masked (spec §2.4).

    Returns
    -------
    int or tuple of int
        The motor count for DLC 3, ``(primary, secondary)`` for DLC 6.

    Raises
    ------
    ProtocolError
        If the DLC is not 3 or 6.
    """
    if data.__class__ is not bytes and data.__class__ is not bytearray:
        data = _as_bytes(data, "position")
    if len(data) == 3:
        return _pos_decode(data[0], data[1], data[2])
    if len(data) == 6:
        return _pos_decode(data[0], data[1], data[2]), _pos_decode(data[3], data[4], data[5])
    raise ProtocolError(f"position reply: DLC must be 3 or 6, got {len(data)}")


# --------------------------------------------------------------------------- packed torques


def saturate_torque(value: float) -> int:
    """Saturate to ±8191, then floor (spec §2.5). NaN is refused."""
    if value != value:  # NaN
        raise ProtocolError("torque value is NaN")
    if value >= MAX_PUCK_TORQUE:
        return MAX_PUCK_TORQUE
    if value <= -MAX_PUCK_TORQUE:
        return -MAX_PUCK_TORQUE
    return math.floor(value)


def pack_torques(values: Sequence[float]) -> bytes:
    """Packed torque frame: ``0xAA`` + four 14-bit values, MSB first (spec §2.5).

    Parameters
    ----------
    values : sequence of float, length 0..4
        Puck torque units for slots 1..4 (slot i goes to the puck whose PIDX = i). Missing
        slots are 0. Each value is saturated to ±8191, then floored.

    Returns
    -------
    bytes
        8 bytes.
    """
    n = len(values)
    if n > 4:
        raise ProtocolError(f"a packed torque frame holds at most 4 values, got {n}")
    word = 0
    for v in values:
        word = (word << 14) | (saturate_torque(v) & 0x3FFF)
    word <<= 14 * (4 - n)
    return _TORQUE_PREFIX + word.to_bytes(7, "big")


def unpack_torques(data: bytes) -> tuple[int, int, int, int]:
    """The four signed 14-bit values of a packed torque frame (puck side, spec §2.5).

    Raises
    ------
    ProtocolError
        If the frame is not 8 bytes or does not start with 0xAA.
    """
    if data.__class__ is not bytes and data.__class__ is not bytearray:
        data = _as_bytes(data, "packed torques")
    if len(data) != 8:
        raise ProtocolError(f"packed torques: DLC must be 8, got {len(data)}")
    if data[0] != TORQUE_HEADER:
        raise ProtocolError(f"packed torques: byte 0 must be 0xAA, got {data[0]:#04x}")
    word = int.from_bytes(data[1:], "big")
    # sign-extend each 14-bit field: (v ^ 0x2000) - 0x2000
    return (
        (((word >> 42) & 0x3FFF) ^ 0x2000) - 0x2000,
        (((word >> 28) & 0x3FFF) ^ 0x2000) - 0x2000,
        (((word >> 14) & 0x3FFF) ^ 0x2000) - 0x2000,
        ((word & 0x3FFF) ^ 0x2000) - 0x2000,
    )


# --------------------------------------------------------------------------- F/T sensor


def _encode_xyz(values: Sequence[float], scale: float, what: str) -> bytes:
    if len(values) != 3:
        raise ProtocolError(f"{what}: expected 3 values, got {len(values)}")
    out = bytearray()
    for v in values:
        if v != v:
            raise ProtocolError(f"{what}: NaN")
        raw = round(v * scale)
        raw = max(-32768, min(32767, raw))
        out += raw.to_bytes(2, "little", signed=True)
    return bytes(out)


def _decode_xyz(data: bytes, scale: float, what: str) -> tuple[float, float, float]:
    data = _as_bytes(data, what)
    if len(data) not in (6, 7):
        raise ProtocolError(f"{what}: DLC must be 6 or 7, got {len(data)}")
    x = int.from_bytes(data[0:2], "little", signed=True)
    y = int.from_bytes(data[2:4], "little", signed=True)
    z = int.from_bytes(data[4:6], "little", signed=True)
    return x / scale, y / scale, z / scale


def encode_ft_force(force: Sequence[float]) -> bytes:
    """Force frame (group 10): three int16 LE, newtons × 256, saturated to int16 (spec §2.7)."""
    return _encode_xyz(force, 256.0, "F/T force")


def decode_ft_force(data: bytes) -> tuple[float, float, float]:
    """Force [N] from a force frame (DLC 6 or 7; a 7th byte is ignored)."""
    return _decode_xyz(data, 256.0, "F/T force")


def encode_ft_torque(torque: Sequence[float]) -> bytes:
    """Torque frame (group 11): three int16 LE, N·m × 4096."""
    return _encode_xyz(torque, 4096.0, "F/T torque")


def decode_ft_torque(data: bytes) -> tuple[float, float, float]:
    """Torque [N·m] from a torque frame."""
    return _decode_xyz(data, 4096.0, "F/T torque")


def encode_ft_accel(accel: Sequence[float]) -> bytes:
    """Accelerometer frame (group 12): three int16 LE, value × 1024 (unit UNCONFIRMED, spec §2.7)."""
    return _encode_xyz(accel, 1024.0, "F/T accel")


def decode_ft_accel(data: bytes) -> tuple[float, float, float]:
    """Acceleration from an accelerometer frame (raw / 1024)."""
    return _decode_xyz(data, 1024.0, "F/T accel")


# --------------------------------------------------------------------------- tactile FULL


def encode_tactile_full(cells: Sequence[int]) -> list[bytes]:
    """The five FULL frames of one pad (spec §2.8).

    Parameters
    ----------
    cells : sequence of int, length 24
        Raw 12-bit cell values (value = raw / 256).

    Returns
    -------
    list of bytes
        Five 8-byte frames, sequence numbers 0..4; frame 4's last field is 0.
    """
    if len(cells) != CELLS_PER_PAD:
        raise ProtocolError(f"tactile pad has {CELLS_PER_PAD} cells, got {len(cells)}")
    frames = []
    for s in range(5):
        c = [int(x) for x in cells[s * 5 : s * 5 + 5]]
        c.extend([0] * (5 - len(c)))
        for x in c:
            if not 0 <= x <= 0xFFF:
                raise ProtocolError(f"tactile cell {x} outside 12 bits")
        frames.append(
            bytes(
                (
                    (s << 4) | (c[0] >> 8),
                    c[0] & 0xFF,
                    c[1] >> 4,
                    ((c[1] & 0xF) << 4) | (c[2] >> 8),
                    c[2] & 0xFF,
                    c[3] >> 4,
                    ((c[3] & 0xF) << 4) | (c[4] >> 8),
                    c[4] & 0xFF,
                )
            )
        )
    return frames


def decode_tactile_frame(data: bytes) -> tuple[int, tuple[int, int, int, int, int]]:
    """``(sequence, five raw 12-bit cells)`` of one FULL frame."""
    data = _as_bytes(data, "tactile")
    if len(data) != 8:
        raise ProtocolError(f"tactile FULL frame: DLC must be 8, got {len(data)}")
    seq = data[0] >> 4
    if seq > 4:
        raise ProtocolError(f"tactile FULL frame: sequence number {seq} > 4")
    b = data
    return seq, (
        ((b[0] & 0x0F) << 8) | b[1],
        (b[2] << 4) | (b[3] >> 4),
        ((b[3] & 0x0F) << 8) | b[4],
        (b[5] << 4) | (b[6] >> 4),
        ((b[6] & 0x0F) << 8) | b[7],
    )


def decode_tactile_full(frames: Sequence[bytes]) -> list[float]:
    """The 24 cell values (raw / 256) of a pad from its five frames, in any order."""
    cells: list[float | None] = [None] * CELLS_PER_PAD
    seen = set()
    for frame in frames:
        seq, raw = decode_tactile_frame(frame)
        if seq in seen:
            raise ProtocolError(f"tactile FULL: sequence number {seq} twice")
        seen.add(seq)
        for k, v in enumerate(raw):
            idx = seq * 5 + k
            if idx < CELLS_PER_PAD:
                cells[idx] = v / 256.0
    if len(seen) != 5:
        raise ProtocolError(f"tactile FULL: got sequence numbers {sorted(seen)}, need 0..4")
    return [c for c in cells if c is not None]


# --------------------------------------------------------------------------- can.Message helpers


def make_get(dst: int, prop_id: int, *, group: bool = False) -> can.Message:
    """A host GET to node ``dst`` (or group ``dst``)."""
    return can.Message(
        arbitration_id=can_id(HOST_ID, dst, group=group),
        data=encode_get(prop_id),
        is_extended_id=False,
    )


def make_set(
    dst: int, prop_id: int, value: int, *, group: bool = False, width: int = 32
) -> can.Message:
    """A host SET to node ``dst`` (or group ``dst``); 6 bytes by default as libbarrett sends."""
    return can.Message(
        arbitration_id=can_id(HOST_ID, dst, group=group),
        data=encode_set(prop_id, value, width=width),
        is_extended_id=False,
    )


def data_frame(
    arbitration_id: int,
    data: bytes | bytearray,
    *,
    timestamp: float = 0.0,
    channel: str | None = None,
    is_rx: bool = True,
) -> can.Message:
    """A standard (11-bit) data frame, built without ``can.Message.__init__``.

    The same attributes as ``can.Message(timestamp=timestamp, arbitration_id=...,
    is_extended_id=False, data=data, channel=channel, is_rx=is_rx, check=False)`` (data as a
    ``bytearray``, DLC its length), at a third of the constructor's cost: the per-tick frames
    (packed torques here, the emulator's replies on the wamsim channel) are built with it.
    No checks: the caller gives an 11-bit id and at most 8 bytes.
    """
    m = _new_message(can.Message)
    m.timestamp = timestamp
    m.arbitration_id = arbitration_id
    m.is_extended_id = False
    m.is_remote_frame = False
    m.is_error_frame = False
    m.channel = channel
    m.dlc = len(data)
    m.data = bytearray(data)
    m.is_fd = False
    m.is_rx = is_rx
    m.bitrate_switch = False
    m.error_state_indicator = False
    return m


_new_message = can.Message.__new__
_HOST_GROUP_IDS = {g: can_id(HOST_ID, g, group=True) for g in range(32)}


def make_packed_torques(group: int, values: Sequence[float]) -> can.Message:
    """A packed torque frame to ``group`` (1: pucks 1-4, 2: pucks 5-7, 5: hand)."""
    ok = isinstance(group, int) and group.__class__ is not bool
    aid = _HOST_GROUP_IDS.get(group) if ok else None
    if aid is None:
        aid = can_id(HOST_ID, group, group=True)  # validates (raises for a bad group)
    return data_frame(aid, pack_torques(values))


def make_get_positions(group: int = Group.WAM) -> can.Message:
    """GET P to a group: the request that opens every control tick (0x404, ``30``)."""
    return make_get(group, PROP_P, group=True)

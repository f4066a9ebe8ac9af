"""The codec's per-tick fast paths give exactly what the plain versions give."""

from __future__ import annotations

import math
import random

import can
import pytest

from wamctl.errors import ProtocolError
from wamctl.puck import codec
from wamctl.puck.ids import Group

SLOTS = [s for s in can.Message.__slots__ if s != "__weakref__"]


def _same(a: can.Message, b: can.Message) -> None:
    for s in SLOTS:
        assert getattr(a, s) == getattr(b, s), s
        assert type(getattr(a, s)) is type(getattr(b, s)), s


def test_data_frame_is_the_constructors_message():
    data = bytes((0x80, 1, 2))
    _same(codec.data_frame(0x423, data, timestamp=3.5, channel="c", is_rx=False),
          can.Message(timestamp=3.5, arbitration_id=0x423, is_extended_id=False, data=data,
                      channel="c", is_rx=False, check=False))
    _same(codec.data_frame(0x401, data),
          can.Message(arbitration_id=0x401, data=data, is_extended_id=False))


def _pack_reference(values):
    t = [codec.saturate_torque(v) & 0x3FFF for v in values]
    t.extend([0] * (4 - len(values)))
    word = (t[0] << 42) | (t[1] << 28) | (t[2] << 14) | t[3]
    return bytes((0xAA,)) + word.to_bytes(7, "big")


def test_pack_torques_matches_the_slot_by_slot_reference():
    rng = random.Random(7)
    edge = [8191, -8191, 8191.5, -8192.2, 0.0, -0.5, 0.5, -1e9, 1e9]
    for _ in range(5000):
        n = rng.randint(0, 4)
        v = [rng.choice([rng.uniform(-9000, 9000), rng.randint(-9000, 9000), *edge])
             for _ in range(n)]
        assert codec.pack_torques(v) == _pack_reference(v), v
    with pytest.raises(ProtocolError, match="NaN"):
        codec.pack_torques([1.0, math.nan])


def test_unpack_inverts_pack_for_every_slot_value_sign():
    for v in ([-8191, 8191, -1, 0], [1, -2, 3, -4], [-8192 + 1, 0, 8191, -8191]):
        assert codec.unpack_torques(codec.pack_torques(v)) == tuple(v)
        assert codec.unpack_torques(bytearray(codec.pack_torques(v))) == tuple(v)


def test_make_packed_torques_ids_and_refusals():
    m = codec.make_packed_torques(Group.UPPER_WAM, [1, 2, 3])
    assert m.arbitration_id == 0x402 and bytes(m.data) == codec.pack_torques([1, 2, 3])
    for bad in (True, 1.0, -1, 32, "1"):
        with pytest.raises(ProtocolError):
            codec.make_packed_torques(bad, [1])


def test_decode_position_accepts_bytes_bytearray_memoryview_only():
    d = codec.encode_position(-12345)
    for x in (d, bytearray(d), memoryview(d)):
        assert codec.decode_position(x) == -12345
    with pytest.raises(ProtocolError):
        codec.decode_position([0x80, 0, 0])

"""Hypothesis round trips over the full ranges."""

from hypothesis import given
from hypothesis import strategies as st

from wamctl.puck import codec, ids

POS = st.integers(codec.POSITION_MIN, codec.POSITION_MAX)
TORQUE = st.integers(-codec.MAX_PUCK_TORQUE, codec.MAX_PUCK_TORQUE)
PROP = st.integers(0, 127)


@given(POS)
def test_position_round_trip(count):
    data = codec.encode_position(count)
    assert len(data) == 3 and data[0] & 0xC0 == 0x80
    assert codec.decode_position(data) == count


@given(POS, POS)
def test_position_with_secondary_round_trip(a, b):
    data = codec.encode_position(a, b)
    assert len(data) == 6 and data[3] & 0xC0 == 0x80
    assert codec.decode_position(data) == (a, b)


@given(st.integers(-(1 << 31), (1 << 31) - 1))
def test_position_wraps_to_22_bits(count):
    wrapped = codec.wrap_position(count)
    assert codec.POSITION_MIN <= wrapped <= codec.POSITION_MAX
    assert (wrapped - count) % (1 << 22) == 0


@given(st.lists(TORQUE, min_size=0, max_size=4))
def test_torque_round_trip(values):
    data = codec.pack_torques(values)
    assert len(data) == 8 and data[0] == 0xAA
    assert codec.unpack_torques(data) == tuple(values) + (0,) * (4 - len(values))


@given(st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=4, max_size=4))
def test_torque_saturates_then_floors(values):
    import math

    expected = tuple(
        max(-8191, min(8191, math.floor(v))) if abs(v) < 8191 else (8191 if v > 0 else -8191)
        for v in values
    )
    assert codec.unpack_torques(codec.pack_torques(values)) == expected


@given(PROP, st.integers(-(1 << 31), (1 << 31) - 1))
def test_set_32_round_trip(prop, value):
    data = codec.encode_set(prop, value)
    assert len(data) == 6
    assert codec.decode_set(data) == (prop, value)
    assert codec.decode_reply(data, prop) == value


@given(PROP, st.integers(-(1 << 15), (1 << 15) - 1))
def test_set_16_round_trip(prop, value):
    data = codec.encode_set(prop, value, width=16)
    assert len(data) == 4
    assert codec.decode_set(data) == (prop, value)
    assert codec.decode_reply(codec.encode_reply(prop, value, width=16), prop) == value


@given(PROP, st.integers(0, (1 << 16) - 1))
def test_unsigned_16_bit_pattern_reads_back_signed(prop, value):
    signed = value - (1 << 16) if value >= 1 << 15 else value
    assert codec.decode_reply(codec.encode_set(prop, value, width=16), prop) == signed


@given(st.integers(0, 31), st.integers(0, 31), st.booleans())
def test_can_id_round_trip(src, dst, group):
    if not group and dst == 0:
        return
    cid = ids.can_id(src, dst, group=group)
    assert 0 <= cid <= 0x7FF
    assert ids.split_id(cid) == (src, dst, group)


@given(st.lists(st.integers(0, 4095), min_size=24, max_size=24))
def test_tactile_round_trip(cells):
    assert codec.decode_tactile_full(codec.encode_tactile_full(cells)) == [c / 256 for c in cells]


@given(st.tuples(*[st.floats(-127, 127, allow_nan=False)] * 3))
def test_ft_force_round_trip(f):
    back = codec.decode_ft_force(codec.encode_ft_force(f))
    assert all(abs(a - b) <= 0.5 / 256 + 1e-12 for a, b in zip(f, back, strict=True))

"""Golden bytes: every worked hex example of spec §2.2-2.5, §2.7, §4.5 and §5.5-5.6."""

import pytest

from wamctl.puck import codec
from wamctl.puck.ids import can_id


def h(s: str) -> bytes:
    return bytes.fromhex(s)


@pytest.mark.parametrize(
    ("dst", "group", "prop", "value", "expected_id", "expected"),
    [
        (1, False, 5, 2, 0x001, "85 00 02 00 00 00"),  # wake puck 1
        (4, True, 8, 0, 0x404, "88 00 00 00 00 00"),  # all WAM pucks IDLE
        (11, False, 29, 13, 0x00B, "9D 00 0D 00 00 00"),  # hand HI
        (2, False, 48, -36833, 0x002, "B0 00 1F 70 FF FF"),  # define puck 2's position
        (10, False, 55, 5, 0x00A, "B7 00 05 00 00 00"),  # IFAULT := 5
        (10, False, 42, 1, 0x00A, "AA 00 01 00 00 00"),  # ZERO := 1
        (10, False, 46, 6144, 0x00A, "AE 00 00 18 00 00"),  # setVelocityLimit(1.5): VL2
        (10, False, 45, 5529, 0x00A, "AD 00 99 15 00 00"),  # VL1
        (10, False, 48, 8100, 0x00A, "B0 00 A4 1F 00 00"),  # setTorqueLimit(3.0): TL2
        (10, False, 47, 7290, 0x00A, "AF 00 7A 1C 00 00"),  # TL1
        (8, False, 54, 0, 0x008, "B6 00 00 00 00 00"),  # F/T tare
        (
            11,
            True,
            106,
            2,
            0x40B,
            "EA 00 02 00 00 00",
        ),  # TACT := FULL (to group 11 only as an id check)
    ],
)
def test_set_frames_match_spec_examples(dst, group, prop, value, expected_id, expected):
    msg = codec.make_set(dst, prop, value, group=group)
    assert msg.arbitration_id == expected_id
    assert bytes(msg.data) == h(expected)


def test_save_all_is_minus_one():
    assert codec.encode_set(30, -1) == h("9E 00 FF FF FF FF")


def test_sixteen_bit_set_is_four_bytes():
    assert codec.encode_set(5, 2, width=16) == h("85 00 02 00")
    assert codec.decode_set(h("85 00 02 00")) == (5, 2)
    assert codec.decode_set(h("85 00 02 00 00 00")) == (5, 2)


def test_get_frames():
    assert codec.make_get(3, 5).arbitration_id == 0x003
    assert bytes(codec.make_get(3, 5).data) == h("05")
    m = codec.make_get_positions()
    assert (m.arbitration_id, bytes(m.data)) == (0x404, h("30"))
    assert bytes(codec.make_get(8, 54).data) == h("36")
    assert bytes(codec.make_get(8, 64).data) == h("40")


@pytest.mark.parametrize(
    ("puck", "data", "prop", "value"),
    [
        (3, "85 00 02 00", 5, 2),
        (1, "80 00 AF 00", 0, 175),
        (1, "C4 00 00 10 00 00", 68, 4096),
        (1, "D6 00 8C 0A", 86, 2700),
        (11, "99 00 D0 07", 25, 2000),
        (10, "88 00 02 00", 8, 2),
        (10, "AB 00 49 12 3F 0D", 43, 0x0D3F1249),
    ],
)
def test_standard_replies_decode(puck, data, prop, value):
    assert codec.decode_reply(h(data), prop) == value
    width = 32 if len(h(data)) == 6 else 16
    assert codec.encode_reply(prop, value, width=width) == h(data)


def test_reply_ids_are_group_six():
    expected = [
        0x426,
        0x446,
        0x466,
        0x486,
        0x4A6,
        0x4C6,
        0x4E6,
        0x506,
        0x526,
        0x546,
        0x566,
        0x586,
        0x5A6,
        0x5C6,
    ]
    assert [can_id(n, 6, group=True) for n in range(1, 15)] == expected


def test_negative_sixteen_bit_reply():
    assert codec.decode_reply(h("99 00 FB FF"), 25) == -5


@pytest.mark.parametrize(
    ("count", "data"),
    [
        (0, "80 00 00"),
        (2, "80 00 02"),
        (7, "80 00 07"),
        (-2, "BF FF FE"),
        (100000, "81 86 A0"),
        (-100000, "BE 79 60"),
        (2097151, "9F FF FF"),
        (-2097152, "A0 00 00"),
        (-36833, "BF 70 1F"),
    ],
)
def test_position_fields(count, data):
    assert codec.encode_position(count) == h(data)
    assert codec.decode_position(h(data)) == count


def test_position_six_byte_hand_example():
    assert codec.encode_position(100000, 40000) == h("81 86 A0 80 9C 40")
    assert codec.decode_position(h("81 86 A0 80 9C 40")) == (100000, 40000)


def test_position_flag_bits_are_masked():
    # the 2008 manual's drawing has both flags clear; bit 6 has no known meaning
    assert codec.decode_position(h("00 00 07")) == 7
    assert codec.decode_position(h("C0 00 07")) == 7
    assert codec.decode_position(h("7F FF FE")) == -2


def test_position_ids_after_zeroing_example():
    # spec §5.6: replies after defining the home pose
    assert [
        codec.decode_position(h(x)) for x in ("80 00 00", "BF 70 1F", "80 8F E0", "BF 70 88")
    ] == [
        0,
        -36833,
        36832,
        -36728,
    ]


@pytest.mark.parametrize(
    ("values", "data"),
    [
        ((0, 0, 0, 0), "AA 00 00 00 00 00 00 00"),
        ((1, 2, 3, 4), "AA 00 04 00 20 00 C0 04"),
        ((-1, -1, -1, -1), "AA FF FF FF FF FF FF FF"),
        ((100, -100, 8191, -8191), "AA 01 93 F9 C7 FF E0 01"),
        ((1000, -2000, 3000), "AA 0F A3 83 02 EE 00 00"),
    ],
)
def test_packed_torques(values, data):
    assert codec.pack_torques(values) == h(data)
    assert codec.unpack_torques(h(data)) == tuple(values) + (0,) * (4 - len(values))


def test_packed_torques_spec_5_5_worked_example():
    # jt = (0, 5, 0, 2, 0, 0, 0.5) N·m on wam7w → puck units (0, 238.94, -238.94, -300 | 0, 0, -585.2)
    assert codec.pack_torques((0, 238.94, -238.94, -300)) == h("AA 00 00 0E EF C4 7E D4")
    assert codec.unpack_torques(h("AA 00 00 0E EF C4 7E D4")) == (0, 238, -239, -300)
    assert codec.pack_torques((0, 0, -585.2)) == h("AA 00 00 00 0F 6D 80 00")
    assert codec.unpack_torques(h("AA 00 00 00 0F 6D 80 00")) == (0, 0, -586, 0)


def test_torque_saturation_then_floor():
    assert codec.unpack_torques(codec.pack_torques((1e9, -1e9, 8191.9, -8191.5))) == (
        8191,
        -8191,
        8191,
        -8191,
    )
    assert codec.unpack_torques(codec.pack_torques((0.5, -0.5, 2.999, -2.001))) == (0, -1, 2, -3)


def test_torque_nan_refused():
    with pytest.raises(codec.ProtocolError, match="NaN"):
        codec.pack_torques((float("nan"),))


def test_ft_frames():
    assert codec.encode_ft_force((1.0, -2.0, 10.0)) == h("00 01 00 FE 00 0A")
    assert codec.decode_ft_force(h("00 01 00 FE 00 0A")) == (1.0, -2.0, 10.0)
    assert codec.encode_ft_torque((0.1, -0.2, 0.5)) == h("9A 01 CD FC 00 08")
    t = codec.decode_ft_torque(h("9A 01 CD FC 00 08"))
    assert t == pytest.approx((0.1, -0.2, 0.5), abs=1 / 4096)
    assert codec.decode_ft_force(h("00 01 00 FE 00 0A 55")) == (1.0, -2.0, 10.0)  # 7th byte ignored
    assert codec.decode_ft_accel(codec.encode_ft_accel((1.0, 0.0, -9.81))) == pytest.approx(
        (1.0, 0.0, -9.81), abs=1e-3
    )


def test_tactile_full_round_trip():
    cells = [(i * 171) % 4096 for i in range(24)]
    frames = codec.encode_tactile_full(cells)
    assert len(frames) == 5 and all(len(f) == 8 for f in frames)
    assert [f[0] >> 4 for f in frames] == [0, 1, 2, 3, 4]
    decoded = codec.decode_tactile_full(list(reversed(frames)))  # any order
    assert decoded == [c / 256 for c in cells]


def test_tactile_frame_layout():
    # cell0 = (b0&0x0F)<<8|b1 ; cell1 = b2<<4|b3>>4 ; ...
    seq, cells = codec.decode_tactile_frame(h("21 23 45 67 89 AB CD EF"))
    assert seq == 2
    assert cells == (0x123, 0x456, 0x789, 0xABC, 0xDEF)

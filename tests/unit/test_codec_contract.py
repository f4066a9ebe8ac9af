"""The codec's edges, by hand from spec §2: every refusal names what was wrong (anchored
messages), boundary values of each field, and the byte layouts of the tactile frames."""

from __future__ import annotations

import pytest

from wamctl.errors import ProtocolError
from wamctl.puck import codec


def h(s: str) -> bytes:
    return bytes.fromhex(s)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: codec.encode_get(128), r"^property id must be an int in 0\.\.127, got 128$"),
        (lambda: codec.encode_get(-1), r"^property id must be an int in 0\.\.127, got -1$"),
        (lambda: codec.encode_get(True), r"^property id must be an int in 0\.\.127, got True$"),
        (lambda: codec.encode_get(5.0), r"^property id must be an int in 0\.\.127, got 5\.0$"),
        (lambda: codec.decode_get(h("05 00")), r"^a GET has 1 data byte, got 2$"),
        (lambda: codec.decode_get(h("85")), r"^a GET has bit 7 clear, got 0x85$"),
        (lambda: codec.decode_get("05"), r"^GET: expected bytes, got str$"),
        (lambda: codec.encode_set(5, 2, width=8), r"^SET: width must be 16 or 32, got 8$"),
        (lambda: codec.encode_set(5, 2.0), r"^SET of property 5: value must be an int, got 2\.0$"),
        (lambda: codec.encode_set(5, False), r"^SET of property 5: value must be an int, got False$"),
        (lambda: codec.encode_set(5, 1 << 32), r"^SET of property 5: 4294967296 does not fit in 32 bits$"),
        (lambda: codec.encode_set(5, 1 << 16, width=16), r"^SET of property 5: 65536 does not fit in 16 bits$"),
        (lambda: codec.encode_set(5, -(1 << 15) - 1, width=16), r"^SET of property 5: -32769 does not fit in 16 bits$"),
        (lambda: codec.decode_reply(h("85 00 02"), 5), r"^reply: DLC must be 4 or 6, got 3$"),
        (lambda: codec.decode_reply(h("05 00 02 00"), 5), r"^reply: bit 7 of byte 0 must be set, got 0x05$"),
        (lambda: codec.decode_reply(h("85 01 02 00"), 5), r"^reply: byte 1 must be 0, got 0x01$"),
        (lambda: codec.decode_reply(h("86 00 02 00"), 5), r"^reply is for property 6, expected 5$"),
        (lambda: codec.decode_reply(h("85 00 02 00"), 200), r"^property id must be an int in 0\.\.127, got 200$"),
        (lambda: codec.decode_reply([0x85, 0, 2, 0], 5), r"^reply: expected bytes, got list$"),
        (lambda: codec.decode_set(h("85 00 02 00 00")), r"^SET: DLC must be 4 or 6, got 5$"),
        (lambda: codec.encode_position(1 << 21), r"^position 2097152 outside the 22-bit range ±2\^21$"),
        (lambda: codec.encode_position(-(1 << 21) - 1), r"^position -2097153 outside the 22-bit range ±2\^21$"),
        (lambda: codec.encode_position(1.0), r"^position count must be an int, got 1\.0$"),
        (lambda: codec.encode_position(0, True), r"^position count must be an int, got True$"),
        (lambda: codec.decode_position(h("80 00")), r"^position reply: DLC must be 3 or 6, got 2$"),
        (lambda: codec.decode_position(None), r"^position: expected bytes, got NoneType$"),
        (lambda: codec.saturate_torque(float("nan")), r"^torque value is NaN$"),
        (lambda: codec.pack_torques([0] * 5), r"^a packed torque frame holds at most 4 values, got 5$"),
        (lambda: codec.unpack_torques(h("AA 00")), r"^packed torques: DLC must be 8, got 2$"),
        (lambda: codec.unpack_torques(h("AB 00 00 00 00 00 00 00")), r"^packed torques: byte 0 must be 0xAA, got 0xab$"),
        (lambda: codec.encode_ft_force([1.0, 2.0]), r"^F/T force: expected 3 values, got 2$"),
        (lambda: codec.encode_ft_torque([1.0, float("nan"), 0.0]), r"^F/T torque: NaN$"),
        (lambda: codec.decode_ft_accel(h("00 00 00 00 00")), r"^F/T accel: DLC must be 6 or 7, got 5$"),
        (lambda: codec.decode_ft_force(1), r"^F/T force: expected bytes, got int$"),
        (lambda: codec.decode_ft_torque(h("00")), r"^F/T torque: DLC must be 6 or 7, got 1$"),
        (lambda: codec.encode_ft_accel([0.0]), r"^F/T accel: expected 3 values, got 1$"),
        (lambda: codec.decode_set("85"), r"^SET: expected bytes, got str$"),
        (lambda: codec.decode_tactile_frame(0), r"^tactile: expected bytes, got int$"),
        (lambda: codec.unpack_torques(()), r"^packed torques: expected bytes, got tuple$"),
        (lambda: codec.encode_tactile_full([0] * 23), r"^tactile pad has 24 cells, got 23$"),
        (lambda: codec.encode_tactile_full([0] * 23 + [4096]), r"^tactile cell 4096 outside 12 bits$"),
        (lambda: codec.encode_tactile_full([-1] + [0] * 23), r"^tactile cell -1 outside 12 bits$"),
        (lambda: codec.decode_tactile_frame(h("00 00")), r"^tactile FULL frame: DLC must be 8, got 2$"),
        (lambda: codec.decode_tactile_frame(h("50 00 00 00 00 00 00 00")), r"^tactile FULL frame: sequence number 5 > 4$"),
        (lambda: codec.decode_tactile_full(codec.encode_tactile_full([0] * 24)[:4]), r"^tactile FULL: got sequence numbers \[0, 1, 2, 3\], need 0\.\.4$"),
        (lambda: codec.decode_tactile_full([h("00" * 8)] * 2), r"^tactile FULL: sequence number 0 twice$"),
    ],
)
def test_refusals_name_what_was_wrong(call, message):
    with pytest.raises(ProtocolError, match=message):
        call()


def test_get_and_set_boundaries():
    assert codec.encode_get(0) == h("00") and codec.encode_get(127) == h("7F")
    assert codec.decode_get(bytearray(h("7F"))) == 127 and codec.decode_get(memoryview(h("00"))) == 0
    assert codec.encode_set(127, (1 << 31) - 1) == h("FF 00 FF FF FF 7F")
    assert codec.encode_set(0, -(1 << 31)) == h("80 00 00 00 00 80")
    assert codec.encode_set(5, (1 << 32) - 1) == h("85 00 FF FF FF FF")  # unsigned pattern allowed
    assert codec.encode_set(5, 32767, width=16) == h("85 00 FF 7F")
    assert codec.encode_set(5, -32768, width=16) == h("85 00 00 80")
    assert codec.encode_set(5, 65535, width=16) == h("85 00 FF FF")
    assert codec.decode_set(h("85 00 FF FF")) == (5, -1)
    assert codec.decode_set(h("B0 00 00 00 00 80")) == (48, -(1 << 31))


def test_reply_truncates_to_the_register_width():
    assert codec.encode_reply(5, 2) == h("85 00 02 00")  # default 16-bit
    assert codec.encode_reply(5, 0x12345) == h("85 00 45 23")  # low 16 bits kept
    assert codec.encode_reply(5, 0x8000) == h("85 00 00 80")  # -> -32768
    assert codec.decode_reply(h("85 00 00 80"), 5) == -32768
    assert codec.encode_reply(48, (1 << 32) + 7, width=32) == h("B0 00 07 00 00 00")
    assert codec.encode_reply(48, 1 << 31, width=32) == h("B0 00 00 00 00 80")
    assert codec.decode_reply(h("B0 00 00 00 00 80"), 48) == -(1 << 31)
    with pytest.raises(ProtocolError, match=r"^reply: width must be 16 or 32, got 24$"):
        codec.encode_reply(5, 1, width=24)


def test_position_wrap_and_flags():
    assert codec.wrap_position((1 << 21) - 1) == (1 << 21) - 1
    assert codec.wrap_position(1 << 21) == -(1 << 21)  # wraps past the top
    assert codec.wrap_position(-(1 << 21) - 1) == (1 << 21) - 1
    assert codec.wrap_position((1 << 22) + 5) == 5
    assert codec.decode_position(h("C0 00 07")) == 7  # both flag bits masked
    assert codec.decode_position(h("A0 00 00")) == -(1 << 21)
    assert codec.decode_position(h("9F FF FF 80 00 01")) == ((1 << 21) - 1, 1)
    assert codec.encode_position(5, None) == h("80 00 05")


def test_torque_saturation_and_floor():
    assert codec.saturate_torque(8191.0) == 8191 and codec.saturate_torque(8190.5) == 8190
    assert codec.saturate_torque(9000.0) == 8191 and codec.saturate_torque(-9000.0) == -8191
    assert codec.saturate_torque(-8191.0) == -8191 and codec.saturate_torque(-8190.5) == -8191
    assert codec.saturate_torque(-0.5) == -1 and codec.saturate_torque(0.999) == 0
    assert codec.saturate_torque(float("inf")) == 8191
    assert codec.pack_torques([]) == h("AA 00 00 00 00 00 00 00")
    assert codec.pack_torques([-8192.0]) == codec.pack_torques([-8191])  # -8192 never sent
    assert codec.unpack_torques(h("AA 80 00 00 00 00 00 00")) == (-8192, 0, 0, 0)
    assert codec.unpack_torques(bytearray(h("AA 7F FC 00 00 00 00 00"))) == (8191, 0, 0, 0)
    msg = codec.make_packed_torques(2, [1000, -2000, 3000])
    assert (msg.arbitration_id, bytes(msg.data)) == (0x402, h("AA 0F A3 83 02 EE 00 00"))
    assert msg.is_extended_id is False


def test_ft_scaling_saturation_and_seventh_byte():
    assert codec.encode_ft_force([1000.0, -1000.0, 0.0]) == h("FF 7F 00 80 00 00")  # int16 clamp
    assert codec.decode_ft_force(h("00 01 00 FE 00 0A 99")) == (1.0, -2.0, 10.0)  # 7th ignored
    assert codec.encode_ft_accel([1.0, -1.0, 9.81]) == bytes.fromhex("0004 00FC") + round(9.81 * 1024).to_bytes(2, "little")
    assert codec.decode_ft_accel(h("00 04 00 FC 00 00")) == (1.0, -1.0, 0.0)
    assert codec.decode_ft_torque(h("00 10 00 F0 00 00")) == (1.0, -1.0, 0.0)
    assert codec.encode_ft_torque([1.0, -1.0, 0.0]) == h("00 10 00 F0 00 00")  # × 4096


def test_tactile_layout_by_hand():
    cells = list(range(0x100, 0x100 + 24))  # 0x100, 0x101, ...
    frames = codec.encode_tactile_full(cells)
    assert len(frames) == 5
    # frame 0: seq 0, cells 0x100..0x104 packed as (b0&F)<<8|b1, b2<<4|b3>>4, ...
    assert frames[0] == h("01 00 10 11 02 10 31 04")
    assert frames[4][0] >> 4 == 4 and frames[4][6] & 0x0F == 0 and frames[4][7] == 0  # 5th field 0
    assert codec.decode_tactile_frame(frames[4]) == (4, (0x114, 0x115, 0x116, 0x117, 0))
    assert codec.decode_tactile_full(frames[::-1]) == [c / 256 for c in cells]  # any order
    assert codec.decode_tactile_frame(h("01 00 10 11 02 10 31 04")) == (0, (0x100, 0x101, 0x102, 0x103, 0x104))
    big = codec.encode_tactile_full([0xFFF] * 24)
    assert codec.decode_tactile_full(big) == [0xFFF / 256] * 24


def test_message_helpers():
    m = codec.make_get(3, 5)
    assert (m.arbitration_id, bytes(m.data), m.is_extended_id) == (0x003, h("05"), False)
    m = codec.make_get(4, 48, group=True)
    assert m.arbitration_id == 0x404
    m = codec.make_set(4, 8, 2, group=True, width=16)
    assert (m.arbitration_id, bytes(m.data), m.is_extended_id) == (0x404, h("88 00 02 00"), False)
    m = codec.make_get_positions()
    assert (m.arbitration_id, bytes(m.data)) == (0x404, h("30"))
    assert codec.make_get_positions(5).arbitration_id == 0x405

"""Frames in words (wamctl.devices.describe), on the spec's own example frames (spec §2-4)."""

from __future__ import annotations

import can

from wamctl.devices.describe import FrameDecoder, access, puck_name
from wamctl.puck import codec


def _msg(arb: int, data: bytes, **kw) -> can.Message:
    return can.Message(arbitration_id=arb, data=data, is_extended_id=False, **kw)


def test_spec_examples():
    d = FrameDecoder()
    i = d.decode(_msg(0x003, bytes([0x05])))  # read STAT from puck 3
    assert (i.kind, i.src_name, i.dst_name, i.prop) == ("get", "host", "J3", "STAT")
    i = d.decode(_msg(0x466, bytes.fromhex("85000200")))  # puck 3 STAT = READY
    assert (i.kind, i.src_name, i.prop, i.value, i.meaning) == ("reply", "J3", "STAT", 2, "READY")
    i = d.decode(_msg(0x001, bytes.fromhex("850002000000")))  # wake puck 1
    assert (i.kind, i.prop, i.value, i.meaning) == ("set", "STAT", 2, "READY")
    i = d.decode(_msg(0x546, bytes.fromhex("AB0049123F0D")))  # PEN 0x0D3F1249
    assert i.prop == "PEN" and i.value == 0x0D3F1249
    assert i.meaning["display"] == "0" and i.meaning["idle_light"] and i.meaning["button"] == "NONE"
    assert {i.meaning[c] for c in ("velocity", "torque", "voltage", "heartbeat", "other")} == {"SAFE"}
    i = d.decode(_msg(0x00A, bytes.fromhex("AE0000180000")))  # setVelocityLimit(1.5): VL2 6144
    assert (i.prop, i.value) == ("VL2", 6144)
    i = d.decode(_msg(0x404, bytes([0x30])))  # GET P to group 4: every tick
    assert (i.kind, i.dst_name, i.prop) == ("get", "group 4 WAM", "P")
    i = d.decode(_msg(0x401, codec.pack_torques([100, -200, 0, 8191])))
    assert (i.kind, i.value) == ("torques", [100, -200, 0, 8191])
    i = d.decode(_msg(0x463, codec.encode_position(-1234)))  # J3's packed position
    assert (i.kind, i.src_name, i.value) == ("position", "J3", -1234)


def test_mode_depends_on_the_puck():
    d = FrameDecoder()
    assert d.decode(_msg(0x546, codec.encode_reply(8, 2))).meaning == "ACTIVE"  # safety MODE
    assert d.decode(_msg(0x426, codec.encode_reply(8, 2))).meaning == "TORQUE"  # motor MODE
    # a sleeping puck answers the monitor table: id 8 is LOCK there
    d.decode(_msg(0x426, codec.encode_reply(5, 0)))  # J1 STAT = RESET
    assert d.decode(_msg(0x426, codec.encode_reply(8, 1))).prop == "LOCK"


def test_bad_bytes_never_raise():
    d = FrameDecoder()
    for data in (b"", b"\x85", b"\x85\x01\x02\x00", b"\x05\x00\x00", bytes(8), b"\xff" * 7):
        for arb in (0x000, 0x00A, 0x404, 0x426, 0x463, 0x5FF, 0x7FF):
            i = d.decode(_msg(arb, data))
            assert i.kind in ("get", "set", "reply", "position", "torques", "ft", "tactile",
                              "invalid", "unknown")
            assert isinstance(i.text(), str) and isinstance(i.as_dict(), dict)
    err = d.decode(can.Message(arbitration_id=0x040, is_error_frame=True, data=bytes(8)))
    assert err.kind == "error" and "BUS_OFF" in err.meaning


def test_access_classes():
    assert access("VERS") == "ro" and access("PEN") == "ro" and access("SG") == "ro"
    assert access("MODE") == "action" and access("P") == "action" and access("BAUD") == "action"
    assert access("CTS") == "config" and access("TL2") == "config" and access("GRPA") == "config"
    assert puck_name(10) == "safety" and puck_name(14) == "spread" and puck_name(20) == "puck 20"

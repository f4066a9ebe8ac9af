"""Every property of every table is readable with the right width and writable (spec §2-3)."""

from __future__ import annotations

import pytest

from wamctl.puck import codec
from wamctl.puck.ids import ARM_IDS, Group
from wamctl.puck.properties import FT_TABLE, MONITOR_TABLE, MOTOR_TABLE, SAFETY_TABLE

pytestmark = pytest.mark.timeout(90)

#: Properties whose write has behaviour (or which are computed) and so do not read back what
#: was written; each has its own test elsewhere.
MOTOR_BEHAVIOUR = {
    "STAT",
    "MODE",
    "P",
    "T",
    "CMD",
    "SAVE",
    "LOAD",
    "DEF",
    "ROLE",
    "VERS",
    "MECH",
    "V",
    "IMOTOR",
    "SG",
    "E",
    "M",
    "HSG",
    "CTS",
    "IPNM",
}
# X6/X7: the simulator signature and clock (read-only, wamctl/puck/sim_clock.py)
SAFETY_BEHAVIOUR = {
    "STAT", "MODE", "SAVE", "LOAD", "DEF", "ROLE", "VERS", "PEN", "IFAULT", "X6", "X7",
}
SPECIAL_GET = {"P", "FT", "A"}
FT_BEHAVIOUR = {
    "STAT",
    "SAVE",
    "LOAD",
    "DEF",
    "ROLE",
    "VERS",
    "FT",
    "A",
    "FX",
    "FY",
    "FZ",
    "TX",
    "TY",
    "TZ",
    "AX",
    "AY",
    "AZ",
}


def _bump(value: int, width: int) -> int:
    top = (1 << (width - 1)) - 1
    return value + 1 if value < top else value - 1


def _check_table(h, node, table, behaviour):
    for prop in table:
        if prop.name in SPECIAL_GET:  # answered on other groups (test_peer_control, test_peer_hand)
            continue
        msg = h.get_raw(node, prop.id)
        assert len(msg.data) == (6 if prop.width == 32 else 4), (node, prop.name)
        assert msg.data[0] == 0x80 | prop.id and msg.data[1] == 0
        if prop.name in behaviour:
            continue
        old = codec.decode_reply(msg.data, prop.id)
        new = _bump(old, prop.width)
        h.set(node, prop.name, new, table=table)
        assert h.get(node, prop.name, table=table) == new, (node, prop.name)
        h.set(node, prop.name, old, table=table)
        assert h.get(node, prop.name, table=table) == old


def test_monitor_table(peer):
    h = peer().host
    for prop in MONITOR_TABLE:
        msg = h.get_raw(5, prop.id)
        assert len(msg.data) == 4 and msg.data[0] == 0x80 | prop.id


def test_motor_table_arm_puck(peer):
    h = peer().host
    h.wake([2])
    _check_table(h, 2, MOTOR_TABLE, MOTOR_BEHAVIOUR)


def test_motor_table_hand_puck(peer):
    h = peer().host
    h.wake([12])
    _check_table(h, 12, MOTOR_TABLE, MOTOR_BEHAVIOUR)


def test_safety_table(peer):
    h = peer(auto_activate=False).host
    _check_table(h, 10, SAFETY_TABLE, SAFETY_BEHAVIOUR)
    assert len(h.get_raw(10, SAFETY_TABLE["PEN"].id).data) == 6  # PEN is 32-bit


def test_ft_table(peer):
    h = peer(ft=True).host
    h.wake([8])
    _check_table(h, 8, FT_TABLE, FT_BEHAVIOUR)


def test_set_with_four_bytes_and_32bit_values(peer):
    h = peer().host
    h.wake([1])
    # a 16-bit property written with a DLC-4 SET (Barrett's own examples), negative value
    h.dispatcher.send(codec.make_set(1, MOTOR_TABLE["KP"].id, -5, width=16))
    assert h.get(1, "KP") == -5
    # a 32-bit property keeps all 32 bits; a 16-bit one keeps its low 16
    h.set(1, "DP", -123456789)
    assert h.get(1, "DP") == -123456789
    h.set(1, "KD", 0x12345)
    assert h.get(1, "KD") == 0x2345
    # the upper-half id of a 32-bit property is not a property: no answer
    with pytest.raises(TimeoutError):
        h.get_raw(1, MOTOR_TABLE["DP"].id + 1, timeout=0.1)


def test_save_load_def(peer):
    h = peer(auto_activate=False).host
    # libbarrett's SafetyModule start-up: DEF then LOAD per limit restores the saved limits
    h.set(10, "VL2", 6144)
    h.set(10, "SAVE", SAFETY_TABLE["VL2"].id)
    h.set(10, "VL2", 100)
    h.set(10, "LOAD", SAFETY_TABLE["VL2"].id)
    assert h.get(10, "VL2") == 6144
    h.set(10, "DEF", SAFETY_TABLE["VL2"].id)
    assert h.get(10, "VL2") == 4096  # firmware default


def test_group_get_answers_once_per_member(peer):
    h = peer().host
    h.wake(list(ARM_IDS))
    vals = h.get_group(Group.WAM, "JIDX", ARM_IDS)
    assert vals == {n: n for n in ARM_IDS}
    # GRPC := 0 takes a puck out of group 4 (libbarrett sandbox/wrist.cpp)
    h.set(7, "GRPC", 0)
    h.get(7, "STAT")
    with pytest.raises(TimeoutError):
        h.get_group(Group.WAM, "JIDX", ARM_IDS, timeout=0.1)
    assert h.get_group(Group.WAM, "JIDX", ARM_IDS[:6]) == {n: n for n in ARM_IDS[:6]}

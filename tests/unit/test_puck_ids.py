"""CAN ids (spec §1.2), table selection from ROLE/STAT/VERS (spec §3.1 steps 1-3, §4.1) and
the simulator signature registers, checked against the spec's numbers typed in here."""

from __future__ import annotations

import pytest

from wamctl.errors import ProtocolError, UnsupportedPropertyError
from wamctl.puck import sim_clock
from wamctl.puck.ids import can_id, reply_id, split_id
from wamctl.puck.properties import (
    FT_TABLE,
    MONITOR_TABLE,
    MOTOR_TABLE,
    SAFETY_TABLE,
    UNIVERSAL_TABLE,
    PuckType,
    puck_type,
    table_for,
)

# ------------------------------------------------------------------ ids


@pytest.mark.parametrize(
    ("src", "dst", "group", "cid"),
    [
        (0, 1, False, 0x001),  # host -> puck 1
        (0, 31, False, 0x01F),
        (0, 4, True, 0x404),  # host -> WAM group
        (0, 0, True, 0x400),  # whole bus
        (3, 6, True, 0x466),  # puck 3 -> group 6 (a reply)
        (31, 31, True, 0x7FF),
        (10, 0, True, 0x540),  # the safety board's broadcasts (spec §2.9)
    ],
)
def test_can_id_layout(src, dst, group, cid):
    assert can_id(src, dst, group=group) == cid
    assert split_id(cid) == (src, dst, group)


@pytest.mark.parametrize(
    ("args", "kw", "message"),
    [
        ((0, 0), {}, r"^destination node id must be in 1\.\.31, got 0$"),
        ((0, 32), {}, r"^destination node id must be in 1\.\.31, got 32$"),
        ((0, 32), {"group": True}, r"^destination group must be in 0\.\.31, got 32$"),
        ((0, -1), {"group": True}, r"^destination group must be in 0\.\.31, got -1$"),
        ((32, 1), {}, r"^source node id must be in 0\.\.31, got 32$"),
        ((-1, 1), {}, r"^source node id must be in 0\.\.31, got -1$"),
        ((1.0, 1), {}, r"^source node id must be an int, got float$"),
        ((True, 1), {}, r"^source node id must be an int, got bool$"),
        ((0, "1"), {}, r"^destination node id must be an int, got str$"),
    ],
)
def test_can_id_refuses_fields_out_of_range(args, kw, message):
    with pytest.raises(ProtocolError, match=message):
        can_id(*args, **kw)


def test_split_id_of_the_lowest_and_highest_ids():
    assert split_id(0) == (0, 0, False) and split_id(0x7FF) == (31, 31, True)


def test_firmware_range_bounds_are_inclusive():
    from wamctl.puck.properties import FirmwareRange

    r = FirmwareRange(PuckType.MOTOR, 175, 200, MOTOR_TABLE)
    assert [r.covers(v) for v in (174, 175, 200, 201)] == [False, True, True, False]
    assert FirmwareRange(PuckType.MOTOR, 175, None, MOTOR_TABLE).covers(10**6)


@pytest.mark.parametrize("bad", [-1, 0x800, 1.5, "0x404", None])
def test_split_id_refuses_non_11_bit(bad):
    with pytest.raises(ProtocolError, match=r"^not an 11-bit CAN id: "):
        split_id(bad)


def test_reply_ids_of_the_spec():
    # §2.3: standard replies of pucks 1..14 on group 6; §2.4: positions on group 3
    assert [reply_id(p, 6) for p in (1, 2, 8, 9, 10, 11, 14)] == [
        0x426, 0x446, 0x506, 0x526, 0x546, 0x566, 0x5C6]
    assert [reply_id(p, 3) for p in (1, 7, 11, 14)] == [0x423, 0x4E3, 0x563, 0x5C3]
    assert reply_id(8, 10) == 0x50A and reply_id(8, 11) == 0x50B and reply_id(8, 12) == 0x50C


# ------------------------------------------------------------------ table selection


@pytest.mark.parametrize(
    ("role", "kind"),
    [
        (0x0000, PuckType.MOTOR),  # TATER
        (0x0100, PuckType.MOTOR),  # TATER + magnetic encoder: option bits ignored
        (0x0003, PuckType.MOTOR),  # WRAPTOR
        (0x0805, PuckType.MOTOR),  # BHAND + strain
        (0x0002, PuckType.SAFETY),
        (0x0006, PuckType.FORCE_TORQUE),
        (0x0001, PuckType.UNKNOWN),  # GIMBALS
        (0x0004, PuckType.UNKNOWN),  # TRIGGER
        (0x001F, PuckType.UNKNOWN),
        (0x0022, PuckType.SAFETY),  # 0x22 & 0x1F = 2: only bits 0-4 are the role
    ],
)
def test_puck_type_from_role_when_ready(role, kind):
    assert puck_type(role, 2) is kind


def test_reset_puck_is_monitor_whatever_the_role_and_bad_stat_is_refused():
    for role in (0x0000, 0x0002, 0x0006, 0x0001):
        assert puck_type(role, 0) is PuckType.MONITOR
        assert table_for(role, 0, 0) is MONITOR_TABLE
    with pytest.raises(UnsupportedPropertyError, match=r"^bad STAT value 1: no property table applies$"):
        puck_type(0, 1)


def test_table_for_versions():
    assert table_for(0x0100, 2, 175) is MOTOR_TABLE
    assert table_for(0x0100, 2, 200) is MOTOR_TABLE
    assert table_for(0x0002, 2, 61) is SAFETY_TABLE
    assert table_for(0x0006, 2, 0) is FT_TABLE
    assert table_for(0x0006, 2, 9999) is FT_TABLE  # VERS is ignored for the F/T sensor
    assert table_for(0x0001, 2, 5) is UNIVERSAL_TABLE
    with pytest.raises(UnsupportedPropertyError, match=r"^no property table for motor firmware VERS 174 \(known: >=175\)$"):
        table_for(0x0100, 2, 174)
    with pytest.raises(UnsupportedPropertyError, match=r"^no property table for safety firmware VERS 60 \(known: >=61\)$"):
        table_for(0x0002, 2, 60)


def test_universal_ids_are_in_every_table():
    # spec §3.1 step 1: IDs 0-7 are the same in every table
    names = ["VERS", "ROLE", "SN", "ID", "ERROR", "STAT", "ADDR", "VALUE"]
    for tab in (MONITOR_TABLE, MOTOR_TABLE, SAFETY_TABLE, FT_TABLE, UNIVERSAL_TABLE):
        assert [tab[n].id for n in names] == list(range(8)), tab.name
    assert len(UNIVERSAL_TABLE) == 8


def test_table_lookup_errors_name_the_table_and_property():
    with pytest.raises(UnsupportedPropertyError, match=r"^pucks with the monitor table do not have property 'MODE'$"):
        MONITOR_TABLE["MODE"]
    with pytest.raises(UnsupportedPropertyError, match=r"^pucks with the monitor table have no property with id 42$"):
        MONITOR_TABLE.by_id(42)
    assert MOTOR_TABLE["stat"] is MOTOR_TABLE["STAT"]  # names are case-insensitive
    assert MOTOR_TABLE["TORQ"] is MOTOR_TABLE["T"] and MOTOR_TABLE["AP"] is MOTOR_TABLE["P"]
    assert "TORQ" in MOTOR_TABLE and "torq" in MOTOR_TABLE and 42 not in MOTOR_TABLE
    assert MOTOR_TABLE.has_id(48) and not MOTOR_TABLE.has_id(49)  # the upper half of P
    assert MOTOR_TABLE.id("IPNM") == 86
    assert MOTOR_TABLE["P"].get_byte == 0x30 and MOTOR_TABLE["P"].set_byte == 0xB0
    assert MOTOR_TABLE.names[:3] == ("VERS", "ROLE", "SN")


# ------------------------------------------------------------------ simulator signature


def test_simulator_signature_and_clock_codes():
    assert (sim_clock.SIGNATURE_PROP, sim_clock.CLOCK_PROP) == ("X6", "X7")
    assert SAFETY_TABLE["X6"].id == 40 and SAFETY_TABLE["X7"].id == 41  # spec §3.3
    assert sim_clock.SIGNATURE == 0x5753  # "WS"
    assert sim_clock.clock_name(0x5753, 1) == "realtime"
    assert sim_clock.clock_name(0x5753, 2) == "lockstep"
    assert sim_clock.clock_name(0x5753, 3) is None
    assert sim_clock.clock_name(0, 2) is None  # a real board: X6 = 0 after power-up


def test_peer_clock_reads_x6_then_x7_and_treats_failure_as_hardware():
    regs = {"X6": 0x5753, "X7": 2}
    asked = []

    def get(name):
        asked.append(name)
        return regs[name]

    assert sim_clock.peer_clock(get) == "lockstep"
    assert asked == ["X6", "X7"]
    regs["X7"] = 1
    assert sim_clock.peer_clock(get) == "realtime"

    def silent(name):
        raise TimeoutError("no reply")

    assert sim_clock.peer_clock(silent) is None
    assert sim_clock.peer_clock(lambda name: "junk") is None


# ------------------------------------------------------------------ building the tables


def test_tables_rebuilt_from_their_rows_are_the_module_tables():
    """Building a table (done once at import, where mutation testing cannot see it) from the
    module's rows gives the same tables, with the rows' widths, synonyms and meanings."""
    from wamctl.puck import properties as P

    rows = {
        "monitor": P._UNIVERSAL + P._MONITOR_ONLY,
        "motor": P._UNIVERSAL + P._COMMON + P._MOTOR_ONLY,
        "safety": P._UNIVERSAL + P._COMMON + P._SAFETY_ONLY,
        "ft": P._UNIVERSAL + P._COMMON + P._FT_ONLY,
    }
    module = {"monitor": MONITOR_TABLE, "motor": MOTOR_TABLE, "safety": SAFETY_TABLE, "ft": FT_TABLE}
    for key, r in rows.items():
        rebuilt = P.PropertyTable(module[key].name, P._props(r))
        assert rebuilt.properties == module[key].properties, key
        assert len(rebuilt) == len(r)
    stat = P._props([(5, "STAT", 16, (), "status")])[0]
    assert (stat.id, stat.name, stat.width, stat.synonyms, stat.meaning) == (5, "STAT", 16, (), "status")
    t = P._props([(42, "T", 16, ("TORQ",))])[0]
    assert t.synonyms == ("TORQ",) and t.meaning == ""
    bare = P._props([(48, "P", 32)])[0]
    assert (bare.width, bare.synonyms, bare.meaning) == (32, (), "")
    assert MOTOR_TABLE["T"].synonyms == ("TORQ",)


@pytest.mark.parametrize(
    ("props", "message"),
    [
        ([(1, "A", 16), (1, "B", 16)], r"^t: id 1 used twice$"),
        ([(1, "A", 16), (2, "A", 16)], r"^t: name A used twice$"),
        ([(1, "A", 16, ("B",)), (2, "B", 16)], r"^t: name B used twice$"),
        ([(128, "A", 16)], r"^t: bad property "),
        ([(-1, "A", 16)], r"^t: bad property "),
        ([(1, "A", 24)], r"^t: bad property "),
    ],
)
def test_table_construction_refuses_clashes(props, message):
    from wamctl.puck import properties as P

    with pytest.raises(ValueError, match=message):
        P.PropertyTable("t", P._props(props))
    ok = P.PropertyTable("t", P._props([(0, "A", 16), (127, "B", 32)]))
    assert ok.by_id(127).name == "B" and ok["a"].id == 0

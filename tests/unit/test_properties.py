"""Property lookups per (role, status, version), spec §3."""

import pytest

from wamctl.errors import UnsupportedPropertyError
from wamctl.puck.properties import (
    FT_TABLE,
    MONITOR_TABLE,
    MOTOR_TABLE,
    SAFETY_TABLE,
    UNIVERSAL_TABLE,
    PuckType,
    Role,
    Status,
    puck_type,
    table_for,
)


def test_universal_ids_are_the_same_everywhere():
    for table in (MONITOR_TABLE, MOTOR_TABLE, SAFETY_TABLE, FT_TABLE):
        for name, pid in (
            ("VERS", 0),
            ("ROLE", 1),
            ("SN", 2),
            ("ID", 3),
            ("ERROR", 4),
            ("STAT", 5),
            ("ADDR", 6),
            ("VALUE", 7),
        ):
            assert table.id(name) == pid


@pytest.mark.parametrize(
    ("name", "pid", "width"),
    [
        ("MODE", 8, 16),
        ("SG", 25, 16),
        ("CMD", 29, 16),
        ("T", 42, 16),
        ("TORQ", 42, 16),
        ("MT", 43, 16),
        ("P", 48, 32),
        ("AP", 48, 32),
        ("DP", 50, 32),
        ("E", 52, 32),
        ("OT", 54, 32),
        ("CT", 56, 32),
        ("M", 58, 32),
        ("MECH", 66, 32),
        ("CTS", 68, 32),
        ("PIDX", 70, 16),
        ("HSG", 71, 16),
        ("IOFF", 74, 32),
        ("HOLD", 77, 16),
        ("TSTOP", 78, 16),
        ("JIDX", 85, 16),
        ("IPNM", 86, 16),
        ("HALLH", 88, 32),
        ("POLES", 90, 16),
        ("EN", 94, 32),
        ("JP", 96, 32),
        ("JOFST", 98, 32),
        ("TACT", 106, 16),
        ("IHIT", 108, 16),
        ("TENSION", 17, 16),
        ("B", 16, 16),
    ],
)
def test_motor_table(name, pid, width):
    prop = MOTOR_TABLE[name]
    assert (prop.id, prop.width) == (pid, width)
    assert MOTOR_TABLE.by_id(pid).id == pid


def test_upper_halves_are_not_addressable():
    for upper in (49, 51, 53, 55, 57, 59, 67, 69, 75, 89, 95, 97, 99):
        assert not MOTOR_TABLE.has_id(upper)


@pytest.mark.parametrize(
    ("name", "pid", "width"),
    [
        ("MODE", 8, 16),
        ("ZERO", 42, 16),
        ("PEN", 43, 32),
        ("VL1", 45, 16),
        ("VL2", 46, 16),
        ("TL1", 47, 16),
        ("TL2", 48, 16),
        ("IFAULT", 55, 16),
        ("VNOM", 56, 16),
        ("DEF", 32, 16),
        ("LOAD", 31, 16),
    ],
)
def test_safety_table(name, pid, width):
    assert (SAFETY_TABLE[name].id, SAFETY_TABLE[name].width) == (pid, width)


def test_monitor_table_moves_lock_save_load():
    assert (MONITOR_TABLE.id("LOCK"), MONITOR_TABLE.id("SAVE"), MONITOR_TABLE.id("LOAD")) == (
        8,
        9,
        10,
    )
    assert (MOTOR_TABLE.id("LOCK"), MOTOR_TABLE.id("SAVE"), MOTOR_TABLE.id("LOAD")) == (13, 30, 31)
    with pytest.raises(UnsupportedPropertyError, match="monitor"):
        MONITOR_TABLE["P"]


def test_ft_table():
    assert (
        FT_TABLE.id("FT") == 54
        and FT_TABLE.id("A") == 64
        and FT_TABLE.id("SG1") == 42
        and FT_TABLE.id("FZ") == 50
    )


@pytest.mark.parametrize(
    ("role", "status", "version", "expected"),
    [
        (0x0100, Status.RESET, 175, MONITOR_TABLE),  # WAM puck asleep: monitor whatever the role
        (0x0100, Status.READY, 175, MOTOR_TABLE),
        (0x0805, Status.READY, 180, MOTOR_TABLE),  # hand puck (BHAND + strain)
        (0x0003, Status.READY, 200, MOTOR_TABLE),  # WRAPTOR
        (0x0002, Status.READY, 61, SAFETY_TABLE),
        (0x0002, Status.READY, 150, SAFETY_TABLE),
        (0x0006, Status.READY, 0, FT_TABLE),  # F/T ignores VERS
        (0x0006, Status.READY, 999, FT_TABLE),
        (0x0001, Status.READY, 175, UNIVERSAL_TABLE),  # GIMBALS → unknown
        (0x0002, Status.RESET, 10, MONITOR_TABLE),
    ],
)
def test_table_for(role, status, version, expected):
    assert table_for(role, status, version) is expected


def test_old_firmware_is_a_clear_error():
    with pytest.raises(UnsupportedPropertyError, match="VERS 174"):
        table_for(0x0100, Status.READY, 174)
    with pytest.raises(UnsupportedPropertyError, match="VERS 60"):
        table_for(Role.SAFETY, Status.READY, 60)


def test_bad_stat():
    with pytest.raises(UnsupportedPropertyError, match="STAT"):
        puck_type(0, Status.ERR)
    assert puck_type(0x0806, Status.READY) is PuckType.FORCE_TORQUE


def test_unsupported_property_is_a_key_error_with_a_sentence():
    with pytest.raises(KeyError) as info:
        SAFETY_TABLE["CTS"]
    assert "CTS" in str(info.value) and "safety" in str(info.value)


def test_lookup_is_case_insensitive():
    assert MOTOR_TABLE["cts"].id == 68
    assert "cts" in MOTOR_TABLE and "nope" not in MOTOR_TABLE

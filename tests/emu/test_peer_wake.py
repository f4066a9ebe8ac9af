"""Power-up, discovery and wake-up as libbarrett does them (spec §4.4), over every transport."""

from __future__ import annotations

import time

import pytest

from wamctl.puck import codec
from wamctl.puck.ids import ARM_IDS, HAND_IDS, Group
from wamctl.puck.properties import (
    MONITOR_TABLE,
    MOTOR_TABLE,
    SAFETY_TABLE,
    Role,
    RoleOption,
    table_for,
)

pytestmark = pytest.mark.timeout(60)


def _enumerate(h) -> dict[int, int]:
    """GET STAT to every id 1..31 (libbarrett's enumeration); id -> STAT of those that answer."""
    found = {}
    for n in range(1, 32):
        try:
            r = h.dispatcher.request(codec.make_get(n, 5), [(n, Group.OTHER)], timeout=0.05)
        except TimeoutError:
            continue
        found[n] = codec.decode_reply(r[(n, Group.OTHER)].data, 5)
    return found


def test_power_up_state(peer):
    p = peer(ft=True)
    found = _enumerate(p.host)
    assert set(found) == {*ARM_IDS, 8, 10, *HAND_IDS}
    assert found[10] == 2  # safety READY at power-up
    assert all(found[n] == 0 for n in (*ARM_IDS, *HAND_IDS, 8))  # everyone else in RESET
    # the safety puck answers its own table straight away, MODE IDLE (as if shift-idled)
    h = p.host
    assert h.get(10, "VERS") >= 61
    assert h.get(10, "ROLE") & 0x1F == Role.SAFETY
    assert h.get(10, "MODE") == 1
    assert h.get(10, "ZERO") == 0
    assert [h.get(10, n) for n in ("VL1", "VL2", "TL1", "TL2")] == [2048, 4096, 4731, 5204]


def test_monitor_answers_only_the_monitor_table(peer):
    h = peer().host
    # ROLE is readable in the monitor (libbarrett reads it once, at enumeration)
    role = h.get(1, "ROLE", table=MONITOR_TABLE)
    assert role & 0x1F == Role.TATER and role & RoleOption.MAG_ENC_ON_SERIAL
    assert h.get(11, "ROLE", table=MONITOR_TABLE) & 0x1F == Role.BHAND
    assert table_for(role, 0, 0) is MONITOR_TABLE
    # a main-firmware property (CTS, 68) gets no answer while in RESET
    with pytest.raises(TimeoutError):
        h.get_raw(1, MOTOR_TABLE["CTS"].id, timeout=0.1)
    # GET P to group 4 gets no position replies from sleeping pucks
    with pytest.raises(TimeoutError):
        h.positions(timeout=0.1)


def test_libbarrett_wake(peer):
    """SET STAT := 2 one puck at a time, 10 ms apart, wait 1 s, then GET STAT within 50 ms."""
    h = peer().host
    for n in ARM_IDS:
        h.dispatcher.send(codec.make_set(n, 5, 2))
        time.sleep(0.010)
    time.sleep(1.0)
    for n in ARM_IDS:
        r = h.dispatcher.request(codec.make_get(n, 5), [(n, Group.OTHER)], timeout=0.050)
        assert codec.decode_reply(r[(n, Group.OTHER)].data, 5) == 2
    for n in ARM_IDS:
        vers = h.get(n, "VERS")
        assert vers >= 175
        assert table_for(h.get(n, "ROLE"), 2, vers) is MOTOR_TABLE
        assert h.get(n, "MODE") == 0
        assert h.get(n, "CTS") == 4096
    assert [h.get(n, "IPNM") for n in ARM_IDS] == [2700, 2700, 2700, 2700, 6500, 6500, 17474]
    assert h.get(7, "POLES") == 6  # wrist, not gimbals


def test_fast_wake_and_drop_off(peer):
    """A puck drops off the bus right after SET STAT := 2 and is READY well within 1 s."""
    h = peer().host
    h.dispatcher.send(codec.make_set(3, 5, 2))
    with pytest.raises(TimeoutError):  # rebooting: silent for a moment
        h.get(3, "STAT", table=MONITOR_TABLE, timeout=0.005)
    h.wake([3], spacing=0, settle=0, timeout=1.0)
    assert h.get(3, "STAT") == 2
    assert h.get(4, "STAT", table=MONITOR_TABLE) == 0  # the others still sleep


def test_hand_and_ft_wake(peer):
    h = peer(ft=True).host
    h.wake([*HAND_IDS, 8], spacing=0.01, settle=0.05)
    for n in HAND_IDS:
        role = h.get(n, "ROLE")
        assert role & 0x1F == Role.BHAND and role & RoleOption.STRAIN
        assert h.get(n, "GRPC") == 5 and h.get(n, "PIDX") == n - 10
    assert h.get(8, "ROLE") & 0x1F == Role.FORCE
    assert SAFETY_TABLE["ZERO"].id == 42  # sanity: the tables are the shared schema

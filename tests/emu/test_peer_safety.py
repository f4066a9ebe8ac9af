"""Safety puck: activation, torque/velocity/heartbeat faults, IFAULT, E-stop, PEN (§4.5-4.6)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from wamctl.models import config as C
from wamctl.puck.ids import ARM_IDS
from wamctl.puck.properties import MONITOR_TABLE

pytestmark = pytest.mark.timeout(60)

PEN_IDLE_ALL_SAFE = 0x0D3F1249  # spec §4.5 example


def _pen_status(pen: int, group: int) -> str:
    bits = (pen >> (3 * group)) & 0b111
    return {1: "safe", 2: "warning", 4: "fault"}[bits]


def _bring_up(h, *, ticks: int = 8):
    """Wake, zero at home and run the loop until the auto-activation (libbarrett's order)."""
    h.wake(list(ARM_IDS))
    h.set(4, "MODE", 0, group=True)
    h.set(10, "IFAULT", 5)
    counts = C.J2MP_WAM7W @ np.asarray(C.HOME_WAM7W) * 4096 / (2 * math.pi)
    for n, c in zip(ARM_IDS, counts, strict=True):
        h.set(n, "P", math.floor(c))
    h.set(10, "ZERO", 1)
    h.set(10, "IFAULT", 5)
    for _ in range(ticks):
        h.tick()


def test_pen_at_power_up(peer):
    h = peer().host
    assert h.get(10, "PEN") == PEN_IDLE_ALL_SAFE


def test_auto_activate_after_zeroing_and_the_loop(peer):
    h = peer().host
    _bring_up(h, ticks=3)
    assert h.get(10, "MODE") == 1  # not yet: 5 cycles after ZERO := 1
    for _ in range(3):
        h.tick()
    assert h.get(10, "MODE") == 2
    assert [h.get(n, "MODE") for n in ARM_IDS] == [2] * 7  # the board sets TORQUE on ACTIVE
    pen = h.get(10, "PEN")
    assert pen & (1 << 25) and not pen & (1 << 24)  # Activate light


def test_no_auto_activate_without_zero(peer):
    h = peer().host
    h.wake(list(ARM_IDS))
    for _ in range(20):
        h.tick()
    assert h.get(10, "MODE") == 1


def test_software_may_only_lower_the_mode(peer):
    h = peer(auto_activate=False).host
    h.set(10, "MODE", 2)
    assert h.get(10, "MODE") == 1
    h.set(10, "ZERO", 1)
    h.set(10, "MODE", 2)
    assert h.get(10, "MODE") == 1


def test_torque_fault_drops_to_idle(peer):
    h = peer().host
    _bring_up(h)
    assert h.get(10, "MODE") == 2
    h.tick([4000, 0, 0, 0, 0, 0, 0])  # below TL1 = 4731: fine
    assert h.get(10, "MODE") == 2
    h.tick([0, 0, 0, 0, 0, 5000, 0])  # above TL1: warning only
    assert _pen_status(h.get(10, "PEN"), 1) == "warning"
    h.tick([0, 0, 0, 6000, 0, 0, 0])  # above TL2 = 5204 on puck 4
    assert h.get(10, "MODE") == 1
    assert [h.get(n, "MODE") for n in ARM_IDS] == [0] * 7
    pen = h.get(10, "PEN")
    assert _pen_status(pen, 1) == "fault" and pen & (1 << 24)


def test_velocity_fault_drops_to_idle(peer):
    h = peer().host
    _bring_up(h)
    h.set(10, "VL1", 100)
    h.set(10, "VL2", 205)  # 0.05 m/s
    for _ in range(300):
        h.tick([2500, 0, 0, 0, 0, 0, 0])  # spin J1 (below TL1)
        if h.get(10, "MODE") != 2:
            break
    assert h.get(10, "MODE") == 1
    assert [h.get(n, "MODE") for n in ARM_IDS] == [0] * 7
    assert _pen_status(h.get(10, "PEN"), 0) == "fault"


def test_ifault_ignores_a_position_jump(peer):
    h = peer().host
    _bring_up(h)
    h.set(10, "IFAULT", 5)
    h.set(1, "P", 100000)  # a step in the count, as when zeroing
    for _ in range(8):
        h.tick()
    assert h.get(10, "MODE") == 2
    h.set(1, "P", 0)  # the same jump without IFAULT: velocity fault
    h.tick()
    h.tick()
    assert h.get(10, "MODE") == 1
    assert _pen_status(h.get(10, "PEN"), 0) == "fault"


def test_heartbeat_fault_when_the_loop_stops(peer):
    """Real-time mode: while ACTIVE, no position traffic for > 50 ms is a heartbeat fault."""
    h = peer(lockstep=False).host
    h.wake(list(ARM_IDS))
    h.set(10, "IFAULT", 5)
    counts = C.J2MP_WAM7W @ np.asarray(C.HOME_WAM7W) * 4096 / (2 * math.pi)
    for n, c in zip(ARM_IDS, counts, strict=True):
        h.set(n, "P", math.floor(c))
    h.set(10, "ZERO", 1)
    deadline = time.monotonic() + 5.0
    while h.get(10, "MODE") != 2 and time.monotonic() < deadline:
        for _ in range(10):
            h.tick()
            time.sleep(0.002)
    assert h.get(10, "MODE") == 2
    time.sleep(0.3)  # the host's loop stops
    assert h.get(10, "MODE") == 1
    pen = h.get(10, "PEN")
    assert _pen_status(pen, 3) == "fault"
    assert [h.get(n, "MODE") for n in ARM_IDS] == [0] * 7


def test_software_estop_silences_the_arm(peer):
    p = peer()
    h = p.host
    _bring_up(h)
    h.set(10, "MODE", 0)
    assert h.get(10, "MODE") == 0
    assert h.get(10, "ZERO") == 0  # the emulator clears ZERO on E-stop
    with pytest.raises(TimeoutError):
        h.positions(timeout=0.1)
    for n in ARM_IDS:
        with pytest.raises(TimeoutError):
            h.get(n, "STAT", timeout=0.02)
    assert (h.get(10, "PEN") >> 16) & 0xFF == 0x79  # 'E'
    assert h.get(11, "STAT", table=MONITOR_TABLE) == 0  # the hand keeps its power


def test_pendant_estop_and_shift_idle(peer):
    p = peer()
    server = p.require_server()
    h = p.host
    _bring_up(h)
    before = h.positions()
    server.pendant.press("estop")
    assert h.get(10, "MODE") == 0
    with pytest.raises(TimeoutError):
        h.get(1, "STAT", timeout=0.05)
    server.pendant.press("shift_activate")  # ignored from E-stop
    assert h.get(10, "MODE") == 0
    server.pendant.press("shift_idle")
    assert h.get(10, "MODE") == 1
    # the arm pucks are powered again, in the monitor, and must be woken and zeroed again
    assert [h.get(n, "STAT", table=MONITOR_TABLE) for n in ARM_IDS] == [0] * 7
    h.wake(list(ARM_IDS))
    after = h.positions()
    assert after != before  # encoders lost their count
    with pytest.raises(ValueError):
        server.pendant.press("jump")


def test_pendant_shift_idle_from_active(peer):
    p = peer()
    server = p.require_server()
    h = p.host
    _bring_up(h)
    server.pendant.press("shift_idle")
    assert h.get(10, "MODE") == 1
    assert [h.get(n, "MODE") for n in ARM_IDS] == [0] * 7
    server.pendant.press("shift_activate")
    assert h.get(10, "MODE") == 2
    assert [h.get(n, "MODE") for n in ARM_IDS] == [2] * 7
    assert [e[1] for e in server.events].count("auto_activate") == 1

"""Driver start-up against the emulator, in process on a private ``virtual`` channel, lockstep.

Discovery, wake, zeroing, activation, one read/torque cycle, and the safety puck tripping on a
torque above TL2 (seen by the driver within 2 ticks), with a hand-stepped tick loop.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from wamctl.bus import Dispatcher, open_bus
from wamctl.errors import SafetyFault
from wamctl.models import config
from wamctl.puck.properties import MotorMode, SafetyMode, Status
from wamctl.robot import connect, discover

sim_server = pytest.importorskip("sim_bus.server")
SimServer = sim_server.SimServer

_counter = itertools.count()
WAKE = 0.08  # > the emulator's 30 ms wake drop-off (sim_bus/server.py DEFAULT_WAKE_DELAY)


def _one_count(wam) -> np.ndarray:
    """Joint-space size of one motor count on each joint (rad), shape (n,)."""
    return np.abs(wam.transmission.p2jp).sum(axis=1)


@pytest.fixture
def sim(request):
    opts = getattr(request, "param", {})
    channel = f"driver-startup-{next(_counter)}"
    server = SimServer(f"virtual:{channel}", lockstep=True, seed=3, **opts)
    server.start()
    bus = open_bus(f"virtual:{channel}")
    d = Dispatcher(bus)
    yield server, d
    d.close()
    bus.shutdown()
    server.stop()


def test_discovery_finds_known_pucks(sim):
    server, d = sim
    inv = discover(d)
    assert sorted(inv.pucks) == [1, 2, 3, 4, 5, 6, 7, 10, 11, 12, 13, 14]
    assert list(inv.pucks)[0] == 10  # safety first
    assert inv.pucks[10].status == Status.READY
    assert all(inv.pucks[i].status == Status.RESET for i in range(1, 8))
    assert inv.hand and not inv.ft


@pytest.mark.parametrize("sim", [{"ft": True, "hand": False}], indirect=True)
def test_discovery_with_ft_and_no_hand(sim):
    server, d = sim
    inv = discover(d)
    assert sorted(inv.pucks) == [1, 2, 3, 4, 5, 6, 7, 8, 10]
    assert inv.ft and not inv.hand


def test_connect_wakes_zeroes_and_reads_home(sim):
    server, d = sim
    robot = connect(d, wake_settle=WAKE, hand=True, ft=False)
    assert robot.kind == "wam7w" and robot.zeroed_now
    assert all(p.awake for p in robot.pucks.values())
    assert robot.pucks[1].table.name.startswith("motor")
    assert robot.safety.is_zeroed()
    assert robot.hand is not None
    wam = robot.wam
    assert wam.transmission.cts.tolist() == [4096.0] * 7
    # lockstep: the GET P steps physics first, then the pucks answer from the new state, so
    # the reading matches the simulated joints after the update within one count
    r = wam.update(timeout=0.05)
    assert r.n_missing == 0
    with server.lock:
        truth = server.world.arm_joint_positions().copy()
    assert np.all(np.abs(r.q - truth) <= _one_count(wam)), (r.q - truth) / _one_count(wam)


def test_zeroing_then_reading_home_within_one_count(sim):
    server, d = sim
    robot = connect(d, wake_settle=WAKE, hand=False, ft=False, zero=False)
    wam = robot.wam
    home = np.array(config.HOME_WAM7W)
    with server.lock:  # put the arm at rest in its home pose, as the user would
        server.world.set_arm_joint_positions(home)
    counts = wam.define_position(home)
    assert counts.tolist() == [0, -36833, 36832, -36728, 0, 0, 0]
    r = wam.update(timeout=0.05)  # lockstep: one 2 ms step from rest
    assert r.n_missing == 0
    assert np.all(np.abs(r.q - home) <= _one_count(wam)), (r.q - home) / _one_count(wam)
    assert robot.safety.is_zeroed()


def test_activate_read_torque_cycle(sim):
    server, d = sim
    robot = connect(d, wake_settle=WAKE, hand=False, ft=False)
    robot.activate(timeout=5.0)
    assert robot.safety.mode() == SafetyMode.ACTIVE
    assert server.arm_modes() == [MotorMode.TORQUE] * 7
    wam = robot.wam
    jt = np.array([0.0, 5.0, 0.0, 2.0, 0.0, 0.0, 0.5])
    r = wam.update(timeout=0.05)
    wam.check_safety(r)
    wam.command_torques(jt)
    r = wam.update(timeout=0.05)
    wam.check_safety(r)
    # the pucks latched exactly the packed values of spec §5.5
    got = [robot.pucks[i].get("T") for i in range(1, 8)]
    assert got == [0, 238, -239, -300, 0, 0, -586]
    assert r.safety_mode == SafetyMode.ACTIVE
    wam.safe_stop()


def test_torque_over_tl2_raises_safety_fault_within_two_ticks(sim):
    server, d = sim
    robot = connect(d, wake_settle=WAKE, hand=False, ft=False)
    robot.activate(timeout=5.0)
    wam = robot.wam
    tl2 = robot.safety.limits().raw["TL2"]
    # joint 1 torque whose puck value exceeds TL2 (j2pt[0,0] ≈ -64.3 units per N·m)
    jt_bad = np.zeros(7)
    jt_bad[0] = -1.2 * tl2 / wam.transmission.j2pt[0, 0]
    assert abs(wam.transmission.joint_torque_to_puck(jt_bad)[0]) > tl2
    zeros = np.zeros(7)
    fault = None
    sent_at = None
    for tick in range(10):  # a hand-stepped control loop
        r = wam.update(timeout=0.05)
        try:
            wam.check_safety(r)
        except SafetyFault as exc:
            fault = (tick, exc)
            break
        if tick == 3:
            wam.command_torques(jt_bad)
            sent_at = tick
        else:
            wam.command_torques(zeros)
    assert fault is not None, "no SafetyFault after a torque above TL2"
    tick, exc = fault
    assert tick - sent_at <= 2
    assert exc.code == "torque" and "TL2" in exc.reason
    assert robot.safety.mode() == SafetyMode.IDLE
    assert wam.safe_stop()


def test_estop_is_a_safety_fault(sim):
    server, d = sim
    robot = connect(d, wake_settle=WAKE, hand=False, ft=False)
    robot.activate(timeout=5.0)
    wam = robot.wam
    server.pendant.press("estop")
    r = wam.update(timeout=0.01)
    assert r.safety_mode == SafetyMode.ESTOP and r.n_missing == 7
    with pytest.raises(SafetyFault) as ei:
        wam.check_safety(r)
    assert ei.value.code == "estop"

"""The driver over every transport the ``peer`` fixture offers (tests/emu/conftest.py).

``virtual`` in process, ``remote`` = python-can-remote against ``wamctl sim serve`` in a
subprocess, ``vcan`` = SocketCAN (skipped with the reason unless ``WAMCTL_VCAN=1`` and a CAN
socket opens). Discovery, start-up, activation and one read/torque cycle, lockstep.
"""

from __future__ import annotations

import numpy as np
import pytest

from wamctl.puck.properties import SafetyMode
from wamctl.robot import connect, discover

pytestmark = pytest.mark.remote


def test_discovery_and_one_read_torque_cycle(peer, dyn):
    p = peer(lockstep=True, seed=2, hand=True)
    d = p.host.dispatcher
    inv = discover(d, window=0.05)
    assert sorted(inv.pucks) == [1, 2, 3, 4, 5, 6, 7, 10, 11, 12, 13, 14]
    robot = connect(d, wake_settle=0.1, hand=False, ft=False, probe_window=0.05)
    assert robot.kind == "wam7w"
    robot.activate(timeout=10.0)
    wam = robot.wam
    r = wam.update(timeout=0.1)
    assert r.n_missing == 0 and r.safety_mode == SafetyMode.ACTIVE
    # Near home, the arm just activated. In lockstep each of the driver's ticks (GET P to
    # group 4) advances physics by one control period, so r.tick periods have passed since
    # power-on; the arm started at rest at home. Whatever braking, friction and the stops do,
    # it cannot have moved farther than gravity alone makes it fall from rest in that time,
    # 1/2 |M(home)^-1 g(home)| t^2 (rigid-body M without rotor inertia: more acceleration, a
    # looser but valid bound), plus the position's quantisation: the defined home is rounded
    # to a count and the reading is a count, one count of each motor each.
    one_count = np.abs(wam.transmission.p2jp).sum(axis=1)
    t = r.tick * 0.002
    fall = 0.5 * np.abs(np.linalg.solve(dyn.mass_matrix(wam.home), dyn.gravity(wam.home))) * t**2
    assert np.all(np.abs(r.q - wam.home) <= fall + 2 * one_count)
    wam.command_torques(np.array([0.0, 5.0, 0.0, 2.0, 0.0, 0.0, 0.5]))
    r = wam.update(timeout=0.1)
    wam.check_safety(r)
    assert [robot.pucks[i].get("T", timeout=0.1) for i in range(1, 8)] == [0, 238, -239, -300, 0, 0, -586]
    assert wam.safe_stop()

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


def test_discovery_and_one_read_torque_cycle(peer):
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
    one_count = np.abs(wam.transmission.p2jp).sum(axis=1)
    assert np.all(np.abs(r.q - wam.home) < 200 * one_count)  # near home, arm just activated
    wam.command_torques(np.array([0.0, 5.0, 0.0, 2.0, 0.0, 0.0, 0.5]))
    r = wam.update(timeout=0.1)
    wam.check_safety(r)
    assert [robot.pucks[i].get("T", timeout=0.1) for i in range(1, 8)] == [0, 238, -239, -300, 0, 0, -586]
    assert wam.safe_stop()

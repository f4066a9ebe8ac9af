"""LowLevelWam's reading: joint angles and the backward-difference velocity worked out by hand
from spec §5.4 / §7.2 (p2jp typed in here), against the fake pucks of test_devices."""

from __future__ import annotations

import numpy as np
import pytest

from tests.unit.test_devices import _arm, rig  # noqa: F401 - the rig fixture

# spec §7.2 p2jp entries [joint rad per count]
P2JP_J1 = -3.65234e-5
P2JP_J2_M2, P2JP_J3_M2 = 2.71501e-5, -4.56121e-5


def test_velocity_is_the_backward_difference_over_now(rig):  # noqa: F811
    fake, d = rig
    wam = _arm(d, fake, poll_safety=False)
    r = wam.update(timeout=0.05, now=10.0)
    assert r.tick == 1 and r.t == 10.0 and np.all(r.dq == 0.0)  # first tick: 0
    q0 = r.q.copy()
    fake.pucks[1].values["P"] = 100
    fake.pucks[2].values["P"] = 200
    r = wam.update(timeout=0.05, now=10.01)
    assert r.tick == 2 and r.t == 10.01
    assert r.q[0] - q0[0] == pytest.approx(100 * P2JP_J1, rel=1e-5)
    assert r.dq[0] == pytest.approx(100 * P2JP_J1 / 0.01, rel=1e-4)
    assert r.dq[1] == pytest.approx(200 * P2JP_J2_M2 / 0.01, rel=1e-4)
    assert r.dq[2] == pytest.approx(200 * P2JP_J3_M2 / 0.01, rel=1e-4)
    assert np.all(r.dq[3:] == 0.0)
    # a second reading at the same time has no velocity (no time passed), not a division by 0
    fake.pucks[1].values["P"] = 300
    r = wam.update(timeout=0.05, now=10.01)
    assert np.all(r.dq == 0.0) and r.tick == 3
    snap = r.copy()
    fake.pucks[1].values["P"] = 400
    r = wam.update(timeout=0.05, now=10.03)
    assert r.dq[0] == pytest.approx(100 * P2JP_J1 / 0.02, rel=1e-4)
    # the snapshot did not move with the reading
    assert snap.tick == 3 and snap.counts[0] == 300 and snap.q[0] != r.q[0]
    assert snap.as_dict()["counts"][0] == 300 and snap.as_dict()["tick"] == 3
    assert snap.as_dict()["dq"] == [0.0] * 7 and snap.as_dict()["t"] == 10.01
    assert "tick=3" in repr(snap)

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


def _frames(fake, cid):
    return [bytes(m.data).hex(" ").upper() for m in fake.host_frames(cid)]


def test_safe_stop_sends_the_stop_frames_and_confirms_them(rig):  # noqa: F811
    fake, d = rig
    wam = _arm(d, fake)
    wam.command_torques(np.array([0, 5, 0, 2, 0, 0, 0.5]))
    fake.settle()
    rep = wam.safe_stop(confirm_timeout=0.5)
    fake.settle()
    # zero torques to both torque groups (spec §2.5), MODE := IDLE to group 4 and to the safety
    # puck (spec §2.2 layout), then GET MODE (08) to group 4 and to puck 10
    assert _frames(fake, 0x401)[-1] == "AA 00 00 00 00 00 00 00"
    assert _frames(fake, 0x402)[-1] == "AA 00 00 00 00 00 00 00"
    assert "88 00 00 00 00 00" in _frames(fake, 0x404) and _frames(fake, 0x404)[-1] == "08"
    assert _frames(fake, 0x00A)[-2:] == ["88 00 01 00 00 00", "08"]
    assert wam.last_puck_torques.tolist() == [0.0] * 7
    assert rep and rep.ok and rep.sent
    assert rep.confirmed == [1, 2, 3, 4, 5, 6, 7] and rep.unconfirmed == [] and rep.problems == []
    assert rep.safety_mode == 1 and not wam.armed
    assert rep.summary() == "arm stopped: pucks [1, 2, 3, 4, 5, 6, 7] IDLE, safety module IDLE"


def test_safe_stop_names_what_it_could_not_confirm(rig):  # noqa: F811
    fake, d = rig
    wam = _arm(d, fake)
    fake.pucks[3].silent = True
    fake.pucks[10].silent = True
    rep = wam.safe_stop(confirm_timeout=0.1)
    assert rep.sent and not rep.ok  # the frames went out; not everything answered
    assert rep.confirmed == [1, 2, 4, 5, 6, 7] and rep.unconfirmed == [3]
    assert rep.safety_mode is None
    assert rep.problems == ["pucks [3] did not confirm MODE IDLE", "safety module did not confirm IDLE"]
    assert rep.summary() == (
        "arm stop not confirmed: pucks [3] did not confirm MODE IDLE; safety module did not confirm IDLE")
    fake.pucks[3].silent = False
    fake.pucks[10].silent = False
    fake.pucks[10].values["MODE"] = 2
    # a module still ACTIVE after the stop is reported with its mode
    orig = fake._handle

    def handle(p, data):
        if p.id == 10 and data[0] == 0x88:
            return  # the SET MODE is lost
        orig(p, data)

    fake._handle = handle
    rep = wam.safe_stop(confirm_timeout=0.3)
    assert rep.safety_mode == 2 and not rep.ok
    assert rep.problems == ["safety module is still MODE 2"]


def test_idle_arm_leaves_the_safety_module_alone(rig):  # noqa: F811
    fake, d = rig
    wam = _arm(d, fake)
    fake.pucks[10].values["MODE"] = 2
    wam.update(timeout=0.05)
    assert wam.armed
    n10 = len(_frames(fake, 0x00A))
    rep = wam.idle_arm(confirm_timeout=0.3)
    fake.settle()
    assert "88 00 01 00 00 00" not in _frames(fake, 0x00A)[n10:]  # no MODE := IDLE to puck 10
    assert rep.safety_mode == 2 and not rep.ok  # ACTIVE is not IDLE/ESTOP: not "ok" ...
    assert rep.problems == [] and rep.confirmed == [1, 2, 3, 4, 5, 6, 7]  # ... and no problem
    assert wam.armed  # the next run needs no new Shift+Activate


def test_stop_report_summary_without_problems_listed():
    from wamctl.robot.low_level import StopReport

    r = StopReport(sent=False)
    assert not r and not r.ok and r.summary() == "arm stop not confirmed: unknown"
    assert StopReport(confirmed=[1], safety_mode=0).summary() == "arm stopped: pucks [1] IDLE, safety module ESTOP"
    assert not StopReport(unconfirmed=[2], safety_mode=1).ok
    assert not StopReport(safety_mode=2).ok and StopReport(safety_mode=1).ok


def test_within_limits(rig):  # noqa: F811
    fake, d = rig
    wam = _arm(d, fake)
    assert wam.within_limits(np.full(7, 99.0)).all()  # no limits configured: all inside
    limits = [(-2.6, 2.6), (-2.0, 2.0), (-2.8, 2.8), (-0.9, 3.1), (-4.76, 1.24), (-1.6, 1.6),
              (-3.0, 3.0)]  # spec §7.1 stops
    wam.joint_limits = np.array(limits)
    lo, hi = wam.joint_limits[:, 0], wam.joint_limits[:, 1]
    mid = 0.5 * (lo + hi)
    assert wam.within_limits(mid).all()
    assert wam.within_limits(lo).all() and wam.within_limits(hi).all()  # the ends count as inside
    assert not wam.within_limits(lo, margin=0.01).any()
    q = mid.copy()
    q[2] = hi[2] + 1e-6
    assert wam.within_limits(q).tolist() == [True, True, False, True, True, True, True]

"""The integrity checks on their own (no bus): the jump bound's numbers, the stuck rule and
its exemptions, and how owed replies are settled from receive timestamps."""

from __future__ import annotations

import math

import can
import numpy as np
import pytest

from wamctl.errors import SensorFault
from wamctl.robot import ArmTransmission, default_j2mp
from wamctl.robot.integrity import ReadingIntegrity
from wamctl.robot.connect import joint_limits


@pytest.fixture
def ig():
    tr = ArmTransmission(default_j2mp("wam7w"), [4096] * 7, [2700] * 7)
    return ReadingIntegrity(tr, period=0.002, joint_limits=joint_limits("wam7w"), stuck_ticks=10)


def test_jump_bound_is_the_no_load_speed_per_tick(ig):
    # motor 1: 100.218 rad/s × 4096/2π counts/rad × 1.5 = 98 000 counts/s → 196 per 2 ms + 8
    assert ig.count_speed[0] * 0.002 + ig.count_margin == pytest.approx(204.0, abs=1.0)
    counts = np.zeros(7)
    missing = np.zeros(7, dtype=bool)
    assert ig.check_positions(counts, missing, 0.0, 1) == 0
    counts[0] = 200.0  # inside the bound after one tick
    assert ig.check_positions(counts, missing, 0.002, 2) == 0
    counts[0] = 200.0 + 963_523  # the jump
    assert ig.check_positions(counts, missing, 0.004, 3) == 1 and counts[0] == 200.0
    # lockstep: wall time barely moves, but a tick still stands for one period
    counts[0] = 380.0
    assert ig.check_positions(counts, missing, 0.004, 4) == 0


def test_three_rejected_ticks_in_a_row_raise(ig):
    counts = np.zeros(7)
    missing = np.zeros(7, dtype=bool)
    ig.check_positions(counts, missing, 0.0, 1)
    for k in range(2):
        counts[3] = 1e6
        ig.check_positions(counts, missing, 0.002 * (k + 2), k + 2)
    counts[3] = 1e6
    with pytest.raises(SensorFault, match=r"puck\(s\) \[4\]") as ei:
        ig.check_positions(counts, missing, 0.008, 4)
    assert ei.value.code == "jump" and ei.value.puck == 4


def test_stuck_needs_a_torque_change_and_no_stop(ig):
    counts = np.zeros(7)
    accepted = np.ones(7, dtype=bool)
    q = np.zeros(7)
    q[3] = 1.5  # J4 inside its range
    tau = np.zeros(7)
    ig.check_stuck(counts, counts, accepted, tau, q)  # (re)start
    held = np.full(7, 5000.0)  # a large but constant holding torque: held, not stuck
    ig.check_stuck(counts, counts, accepted, held, q)
    ig.rest_torque[:] = held
    for _ in range(20):
        ig.check_stuck(counts, counts, accepted, held, q)
    pushed = held.copy()
    pushed[0] += 2 * ig.torque_bound[0]
    for _ in range(9):
        ig.check_stuck(counts, counts, accepted, pushed, q)
    with pytest.raises(SensorFault, match="puck 1 is stuck"):
        ig.check_stuck(counts, counts, accepted, pushed, q)
    # at a joint stop the same push is no evidence
    q[0] = joint_limits("wam7w")[0, 1]
    for _ in range(30):
        ig.check_stuck(counts, counts, accepted, pushed, q)


def _msg(ts):
    return can.Message(arbitration_id=0x423, data=b"\0\0\0", is_extended_id=False, timestamp=ts)


def test_owed_replies_are_settled_by_fifo_order(ig):
    t = 1.0
    # slots 0-2 owe one reply each (slot 3 is the MODE slot of a 3-puck example)
    for s in range(3):
        ig.owed[s].append(t)
    frames = [
        [_msg(10.0), _msg(11.0)],  # late + own: certain, own at 11.0
        [_msg(10.1)],  # before slot 0's own: the late one; slot 2's own came, so 1's was lost
        [_msg(11.5)],  # one frame after slot 0's own: its own (the late one was lost)
        [_msg(11.6)],  # MODE: owed nothing, own
    ]
    chosen = ig.settle_frames(frames, t_send=2.0)
    assert chosen[0] is frames[0][1]
    assert chosen[1] is None and ig.owed[1] == []  # slot 2's own came after: 1's was lost
    assert chosen[2] is frames[2][0]
    assert chosen[3] is frames[3][0]
    assert ig.stats.late == 2 and not ig.has_debt()


def test_a_whole_missing_tick_is_owed_not_guessed(ig):
    ig.settle([0] * 8, t_send=1.0)
    assert ig.owed_counts() == [1] * 8
    chosen = ig.settle_frames([[_msg(5.0)] for _ in range(8)], t_send=2.0)
    assert chosen == [None] * 8  # each frame may be the late one: none is used
    assert ig.owed_counts() == [1] * 8 and ig.stats.late == 8
    assert not math.isnan(ig.owed[0][0])

"""Control blocks worked out by hand on tiny models: the trajectory's interpolation and
feed-forward, the hold's goal handling, the drift probe. No Pinocchio, no bus."""

from __future__ import annotations

import numpy as np
import pytest

from wamctl.control import ControlState, GravityCompensation, JointHold, JointTrajectory, ToolDrift
from wamctl.errors import ConfigurationError, ControlError


class Point:
    """A 1-link 'model': the tool is at (q0, 0, 0); gravity torque is 10·q."""

    nq = 2

    def gravity(self, q):
        return 10.0 * np.asarray(q, dtype=float)

    def tool_pose(self, q):
        T = np.eye(4)
        T[0, 3] = q[0]
        return T


def state(q, dq=(0.0, 0.0), t=0.0, tick=0, command=(0.0, 0.0), armed=None):
    st = ControlState(2, 0.002)
    st.q[:] = q
    st.dq[:] = dq
    st.t = t
    st.tick = tick
    st.command = np.asarray(command, dtype=float)
    if armed is not None:
        st.armed = armed
    return st


GAINS = {"kp": [10.0, 20.0], "ki": [0.0, 0.0], "kd": [1.0, 2.0], "limit": [100.0, 100.0]}


def test_trajectory_refuses_bad_input_by_name():
    with pytest.raises(ConfigurationError, match=r"^need times \(m,\) and positions \(m, n\), m >= 2; got \(1,\), \(1, 2\)$"):
        JointTrajectory([0.0], [[0.0, 0.0]])
    with pytest.raises(ConfigurationError, match=r"^need times \(m,\) and positions \(m, n\), m >= 2; got \(2,\), \(3, 2\)$"):
        JointTrajectory([0.0, 1.0], np.zeros((3, 2)))
    with pytest.raises(ConfigurationError, match=r"^need times \(m,\) and positions \(m, n\), m >= 2; got \(2,\), \(2,\)$"):
        JointTrajectory([0.0, 1.0], [0.0, 1.0])
    with pytest.raises(ConfigurationError, match=r"^need times \(m,\) and positions \(m, n\), m >= 2; got \(2, 1\), \(2, 2\)$"):
        JointTrajectory([[0.0], [1.0]], np.zeros((2, 2)))
    with pytest.raises(ConfigurationError, match=r"^trajectory times must be strictly increasing$"):
        JointTrajectory([0.0, 0.0], np.zeros((2, 2)))
    with pytest.raises(ConfigurationError, match=r"^trajectory must be finite$"):
        JointTrajectory([0.0, 1.0], [[0.0, np.nan], [0.0, 0.0]])
    with pytest.raises(ConfigurationError, match=r"^trajectory must be finite$"):
        JointTrajectory([0.0, np.inf], np.zeros((2, 2)))


def test_trajectory_interpolates_with_velocity_feed_forward():
    # times 5, 6, 8 (shifted to 0, 1, 3); J1 goes 0 -> 1 -> 2, J2 stays at 0.5 then drops
    traj = JointTrajectory([5, 6, 8], [[0, 0.5], [1, 0.5], [2, -0.5]], **GAINS)
    assert traj.times.tolist() == [0.0, 1.0, 3.0] and traj.duration == 3.0
    assert traj.velocities.tolist() == [[1.0, 0.0], [0.5, -0.5], [0.0, 0.0]]
    traj.reset(state([0.0, 0.5], t=100.0))
    traj.update(state([0.0, 0.5], t=100.5))  # tp 0.5, segment 0
    assert traj.goal.tolist() == [0.5, 0.5] and traj.goal_velocity.tolist() == [1.0, 0.0]
    traj.update(state([0.0, 0.5], t=101.0))  # exactly on sample 1: segment 1 starts
    assert traj.goal.tolist() == [1.0, 0.5] and traj.goal_velocity.tolist() == [0.5, -0.5]
    traj.update(state([0.0, 0.5], t=102.5))  # tp 2.5: 3/4 of segment 1
    assert traj.goal == pytest.approx([1.75, -0.25]) and not traj.done
    u = traj.update(state([1.0, 0.0], dq=[0.0, 0.0], t=102.5))
    # PD by hand: kp (goal - q) + kd (goal_velocity - dq)
    assert u == pytest.approx([10 * 0.75 + 1 * 0.5, 20 * -0.25 + 2 * -0.5])
    traj.update(state([0.0, 0.5], t=103.0))  # the end: hold the last sample
    assert traj.goal.tolist() == [2.0, -0.5] and traj.goal_velocity.tolist() == [0.0, 0.0] and traj.done


def test_trajectory_time_scale_plays_slower():
    traj = JointTrajectory([0, 1], [[0, 0], [1, 2]], time_scale=2.0, **GAINS)
    assert traj.duration == 2.0
    traj.reset(state([0.0, 0.0], t=3.0))
    traj.update(state([0.0, 0.0], t=4.0))  # half way in playback time
    assert traj.goal.tolist() == [0.5, 1.0]
    assert traj.goal_velocity.tolist() == [0.5, 1.0]  # recorded velocity / time_scale
    traj.update(state([0.0, 0.0], t=4.999))
    assert not traj.done
    traj.update(state([0.0, 0.0], t=5.0))
    assert traj.done


def test_trajectory_refuses_to_start_far_away_and_restarts_cleanly():
    traj = JointTrajectory([0, 1], [[0, 0], [1, 1]], max_start_error=0.1, **GAINS)
    with pytest.raises(ControlError, match=r"^arm is 0\.150 rad from the trajectory's first sample \(max_start_error 0\.1\); move there first$"):
        traj.reset(state([0.15, 0.0]))
    traj.reset(state([0.1, 0.0], t=0.0))  # exactly the limit is allowed
    traj.update(state([0.0, 0.0], t=2.0))
    assert traj.done
    traj.reset(state([0.0, 0.0], t=10.0))
    assert not traj.done and traj.goal.tolist() == [0.0, 0.0]


def test_hold_goal_handling():
    h = JointHold(None, **GAINS, n=2)
    assert h.n == 2
    h.reset(state([0.3, -0.2]))  # no goal given: holds the first tick's pose
    assert h.goal.tolist() == [0.3, -0.2]
    h.set_goal(np.array([1.0, 2.0]))
    assert h.goal_velocity.tolist() == [0.0, 0.0]
    h.reset(state([0.0, 0.0]))  # a set goal survives a reset
    assert h.goal.tolist() == [1.0, 2.0]
    h.set_goal(np.array([1.0, 2.0]), np.array([0.5, -0.5]))
    u = h.update(state([1.0, 2.0], dq=[0.0, 0.0]))
    assert u == pytest.approx([1 * 0.5, 2 * -0.5])  # only the velocity feed-forward acts
    h.integral[:] = 3.0
    h.hold_here(state([0.7, 0.8]))
    assert h.goal.tolist() == [0.7, 0.8] and h.goal_velocity.tolist() == [0.0, 0.0]
    assert h.integral.tolist() == [0.0, 0.0]
    h.reset(state([0.0, 0.0]))
    assert h.goal.tolist() == [0.7, 0.8]


def test_gravity_blocks_size_from_the_model():
    g = GravityCompensation(Point(), scale=0.5)
    assert g.n == 2 and g.out.shape == (2,)
    assert g.update(state([1.0, 2.0], command=[1.0, 1.0])).tolist() == [6.0, 11.0]
    h = JointHold(Point(), q_goal=[0.0, 0.0], **GAINS)
    assert h.update(state([0.0, 0.0])).tolist() == [0.0, 0.0]
    assert h.update(state([1.0, 0.0])).tolist() == [-10.0 + 10.0, 0.0]  # PID -kp·1 plus g = 10


def test_tool_drift_starts_when_armed_and_tracks_the_largest_distance():
    d = ToolDrift(Point())
    assert d.n == 2 and (d.max_drift, d.last_drift, d.started) == (0.0, 0.0, False)
    cmd = np.array([1.0, 2.0])
    assert d.update(state([5.0, 0.0], command=cmd, armed=False)) is not None
    assert not d.started  # not powered yet: no start
    d.update(state([1.0, 0.0], armed=True))
    assert d.started and d.start.tolist() == [1.0, 0.0, 0.0]
    out = d.update(state([1.5, 0.0], tick=1, command=cmd))
    assert out.tolist() == [1.0, 2.0]  # the command passes through
    assert (d.last_drift, d.max_drift) == (0.5, 0.5)
    d.update(state([1.2, 0.0], tick=2))
    assert d.last_drift == pytest.approx(0.2) and d.max_drift == 0.5
    d.reset(state([0.0, 0.0]))
    assert (d.max_drift, d.last_drift, d.started) == (0.0, 0.0, False)
    from types import SimpleNamespace

    bare = SimpleNamespace(q=np.array([2.0, 0.0]), tick=0, command=cmd)  # no `armed`: powered
    d.update(bare)
    assert d.started and d.start[0] == 2.0


def test_tool_drift_every_n_ticks():
    d = ToolDrift(Point(), every=3)
    d.update(state([0.0, 0.0], armed=True))
    d.update(state([1.0, 0.0], tick=1))
    d.update(state([2.0, 0.0], tick=2))
    assert d.max_drift == 0.0  # ticks 1 and 2 are not evaluated
    d.update(state([0.5, 0.0], tick=3))
    assert d.max_drift == 0.5
    assert ToolDrift(Point(), every=0).every == 1


def test_wam7w_gains_are_the_spec_table_and_read_only():
    from wamctl.control import blocks as B

    # spec §7.1: joint PID kp / ki / kd and control_signal_limit, typed in here
    assert B.KP_WAM7W.tolist() == [900, 2500, 600, 500, 50, 50, 8]
    assert B.KI_WAM7W.tolist() == [2.5, 5, 2, 0.5, 0.5, 0.5, 0.1]
    assert B.KD_WAM7W.tolist() == [10, 20, 5, 2, 0.5, 0.5, 0.05]
    assert B.CONTROL_SIGNAL_LIMIT_WAM7W.tolist() == [25, 20, 15, 15, 5, 5, 5]
    # the helper that froze them (run at import): float, read-only
    a = B._ro([1, 2])
    assert a.dtype == np.float64 and a.tolist() == [1.0, 2.0]
    with pytest.raises(ValueError):
        a[0] = 5.0


def test_an_explicit_size_wins_over_the_model():
    assert GravityCompensation(Point(), n=3).n == 3
    assert ToolDrift(Point(), n=3).out.shape == (3,)
    assert JointHold(Point(), n=3, kp=1.0, ki=0.0, kd=0.0, limit=5.0).goal.shape == (3,)
    assert JointHold(None).n == 7  # no model: the WAM's 7

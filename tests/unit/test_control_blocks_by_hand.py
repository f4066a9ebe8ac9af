"""Control blocks against answers worked out by hand on tiny kinematic models: the PID's
integral and clamps, the task-space attractor's defaults, speed limits and null-space term,
the torque limiter's accounting, which model calls get the block's own data, and the exact
configuration messages. No Pinocchio, no bus."""

from __future__ import annotations

import numpy as np
import pytest

from wamctl.control import (
    ControlState,
    GravityCompensation,
    JointHold,
    JointTrajectory,
    TaskSpaceAttractor,
    TorqueLimits,
)
from wamctl.control import blocks as B
from wamctl.errors import ConfigurationError, ControlError


def state(q, dq=None, t=0.0, command=None, period=0.002):
    q = np.asarray(q, dtype=float)
    st = ControlState(q.shape[0], period)
    st.q[:] = q
    if dq is not None:
        st.dq[:] = dq
    st.t = t
    if command is not None:
        st.command = np.asarray(command, dtype=float)
    return st


def Rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=float)


class Cartesian:
    """4 joints: the tool sits at (q0, q1, q2) with orientation Rx(q3); gravity 10·q.

    Its Jacobian is exact: rows 0-2 are [I | 0], row 3 (ωx) is [0 0 0 1], rows 4-5 zero.
    Every call records the data object it was given, so the blocks' data handling shows.
    """

    nq = 4

    def __init__(self):
        self.data_seen = []

    def new_data(self):
        return "DATA"

    def _see(self, data):
        self.data_seen.append(data)

    def gravity(self, q, data):
        self._see(data)
        return 10.0 * np.asarray(q, dtype=float)

    def tool_pose(self, q, data):
        self._see(data)
        T = np.eye(4)
        T[:3, :3] = Rx(q[3])
        T[:3, 3] = q[:3]
        return T

    def jacobian(self, q, data):
        self._see(data)
        J = np.zeros((6, 4))
        J[:3, :3] = np.eye(3)
        J[3, 3] = 1.0
        return J


class NoData:
    """The same kinematics without ``new_data`` or ``nq``: every call takes ``q`` alone."""

    def __init__(self):
        self.calls = 0

    def gravity(self, q):
        self.calls += 1
        return 10.0 * np.asarray(q, dtype=float)

    def tool_pose(self, q):
        self.calls += 1
        return Cartesian.tool_pose(Cartesian(), np.asarray(q, dtype=float), None)

    def jacobian(self, q):
        self.calls += 1
        np.asarray(q, dtype=float)  # a configuration, not None
        return Cartesian.jacobian(Cartesian(), q, None)


WIDE = np.array([[-10.0, 10.0]] * 4)  # joint limits far away: no avoidance torque


# -- _vec / the gains ----------------------------------------------------------------------

def test_gain_vectors_are_checked_by_name():
    for name in ("kp", "ki", "kd", "limit"):
        with pytest.raises(ConfigurationError, match=rf"^{name} must have shape \(2,\), got \(3, 2\)$"):
            JointHold(None, n=2, **{name: np.ones((3, 2))})
        with pytest.raises(ConfigurationError, match=rf"^{name} must be finite$"):
            JointHold(None, n=2, **{name: [1.0, np.inf]})
    with pytest.raises(ConfigurationError, match=r"^q_goal must have shape \(2,\), got \(1,\)$"):
        JointHold(None, q_goal=[0.0], n=2)
    with pytest.raises(ConfigurationError, match=r"^limits must have shape \(3,\), got \(2,\)$"):
        TorqueLimits([1.0, 2.0], n=3)


def test_wam7w_defaults_on_a_smaller_arm_are_its_first_joints():
    h = JointHold(None, n=4)
    assert h.kp.tolist() == [900, 2500, 600, 500] and h.limit.tolist() == [25, 20, 15, 15]
    assert h.kp.dtype == np.float64 and h.ki.dtype == np.float64
    # only a 1-D vector is cut; a longer 2-D one is refused with its own shape
    with pytest.raises(ConfigurationError, match=r"^kp must have shape \(4,\), got \(5, 1\)$"):
        JointHold(None, n=4, kp=np.ones((5, 1)))
    # integer gains become float gains (the block writes fractional products into them)
    assert JointHold(None, n=2, kp=[1, 2], ki=0, kd=0, limit=9).kp.dtype == np.float64


def test_the_goal_gives_the_size_when_no_size_is_given():
    h = JointHold(None, q_goal=[0.5, -0.5])
    assert h.n == 2 and h.goal.tolist() == [0.5, -0.5]


# -- JointHold's PID -----------------------------------------------------------------------

def test_pid_integral_accumulates_the_error_and_acts_through_ki():
    h = JointHold(None, q_goal=[1.0], kp=2.0, ki=10.0, kd=0.0, limit=100.0)
    st = state([0.0], period=0.5)
    assert h.update(st).tolist() == [2.0]  # kp·1, integral still 0
    assert h.integral.tolist() == [0.5]  # error · period
    assert h.update(st).tolist() == [2.0 + 10.0 * 0.5]
    assert h.integral.tolist() == [1.0]
    assert h.update(st).tolist() == [2.0 + 10.0 * 1.0]


def test_pid_clamps_both_ways_and_stops_integrating_at_the_clamp():
    h = JointHold(None, q_goal=[0.0, 0.0], kp=10.0, ki=1.0, kd=0.0, limit=[5.0, 10.0])
    st = state([-1.0, 1.0])  # errors +1 and -1: kp·e = +10 and -10
    assert h.update(st).tolist() == [5.0, -10.0]  # upper clamp on J1; J2 exactly at its limit
    # |u| == limit counts as clamped: neither joint integrates
    assert h.integral.tolist() == [0.0, 0.0]
    st2 = state([-0.1, 0.1])  # inside the clamp: now both integrate
    h.update(st2)
    assert h.integral == pytest.approx([0.1 * 0.002, -0.1 * 0.002])


# -- JointTrajectory -----------------------------------------------------------------------

def test_a_new_trajectory_holds_its_first_sample_from_time_zero():
    traj = JointTrajectory([0.0, 1.0], [[0.0, 1.0], [1.0, 3.0]], kp=1.0, ki=0.0, kd=0.0, limit=9.0)
    assert traj.goal.tolist() == [0.0, 1.0] and traj.done is False
    traj.update(state([0.0, 0.0], t=0.5))  # no reset: playback time is the state's time
    assert traj.goal.tolist() == [0.5, 2.0]
    traj.update(state([0.0, 0.0], t=2.0))
    assert traj.done is True
    traj.reset(state([0.0, 1.0], t=5.0))
    assert traj.done is False


# -- TaskSpaceAttractor --------------------------------------------------------------------

def test_attractor_task_rows_and_damping_per_row():
    m = Cartesian()
    p = TaskSpaceAttractor(m, position=[0, 0, 0], joint_limits=WIDE)
    assert p.m == 3 and p.D.tolist() == [150.0, 150.0, 150.0] and p.n == 4
    r = TaskSpaceAttractor(m, position=[0, 0, 0], orientation=np.eye(3), joint_limits=WIDE)
    assert r.m == 6 and r.D.tolist() == [150.0, 150.0, 150.0, 3.0, 3.0, 3.0]
    w = TaskSpaceAttractor(m, position=[0, 0, 0], wrist_angle=0.0, joint_limits=WIDE)
    assert w.m == 4 and w.D.tolist() == [150.0, 150.0, 150.0, 0.3]
    assert (p.gain, p.max_speed, p.max_angular_speed, p.null_damping) == (2.0, 0.3, 1.0, 0.5)
    assert (p.limit_gain, p.limit_margin, p.tolerance) == (20.0, 0.15, 0.005)
    col = TaskSpaceAttractor(m, position=[[0.1], [0.2], [0.3]], joint_limits=WIDE)
    assert col.goal_position.shape == (3,)
    with pytest.raises(ConfigurationError, match=r"^give orientation or wrist_angle, not both$"):
        TaskSpaceAttractor(m, position=[0, 0, 0], orientation=np.eye(3), wrist_angle=0.0)


def test_attractor_is_not_converged_before_its_first_update():
    m = Cartesian()
    p = TaskSpaceAttractor(m, position=[0, 0, 0], joint_limits=WIDE)
    assert p.position_error == np.inf and p.orientation_error == 0.0 and not p.converged
    r = TaskSpaceAttractor(m, position=[0, 0, 0], orientation=np.eye(3), joint_limits=WIDE)
    assert r.orientation_error == np.inf
    w = TaskSpaceAttractor(m, position=[0, 0, 0], wrist_angle=0.0, joint_limits=WIDE)
    assert w.orientation_error == np.inf
    p.update(state([0.001, 0.0, 0.0, 0.0]))
    assert p.converged  # 1 mm < 5 mm with no orientation task


def test_attractor_position_torque_with_the_default_gains():
    m = Cartesian()
    p = TaskSpaceAttractor(m, position=[0.01, -0.02, 0.0], joint_limits=WIDE, gravity=False)
    tau = p.update(state([0.0, 0.0, 0.0, 0.0]))
    # v* = 2 (x* - x); τ = Jᵀ D v* ; the fourth joint is outside the task
    assert tau == pytest.approx([150 * 2 * 0.01, 150 * 2 * -0.02, 0.0, 0.0], abs=1e-12)
    assert p.position_error == pytest.approx(np.hypot(0.01, 0.02))


def test_attractor_null_space_damping_and_its_regularisation():
    m = Cartesian()
    p = TaskSpaceAttractor(m, position=[0.0, 0.0, 0.0], joint_limits=WIDE, gravity=False,
                           damping=0.0)
    dq = np.array([1.0, 0.0, 0.0, 1.0])
    tau = p.update(state([0.0, 0.0, 0.0, 0.0], dq=dq))
    # J⁺ J dq with J Jᵀ = I: (1 / (1 + 1e-4)) dq_task; the null-space rest is damped by 0.5
    lam = 1e-4
    assert tau[3] == pytest.approx(-0.5 * 1.0, abs=1e-15)
    assert tau[0] == pytest.approx(-0.5 * (1.0 - 1.0 / (1.0 + lam)), rel=1e-9, abs=0)
    # with an orientation task, J Jᵀ is the 4×4 identity in the used rows: the same damping
    r = TaskSpaceAttractor(m, position=[0.0, 0.0, 0.0], orientation=np.eye(3), joint_limits=WIDE,
                           gravity=False, damping=0.0, angular_damping=0.0)
    tau = r.update(state([0.0, 0.0, 0.0, 0.0], dq=[0.0, 1.0, 0.0, 0.0]))
    assert tau[1] == pytest.approx(-0.5 * (1.0 - 1.0 / (1.0 + lam)), rel=1e-9, abs=0)
    assert tau[[0, 2, 3]] == pytest.approx([0.0, 0.0, 0.0], abs=1e-15)


def test_attractor_speed_limits_are_exact_and_separate():
    m = Cartesian()
    # position error 1 m along x: v* = 2 m/s, limited to 0.3; τ = D v* = 150 · 0.3
    p = TaskSpaceAttractor(m, position=[1.0, 0.0, 0.0], orientation=Rx(0.2), joint_limits=WIDE,
                           gravity=False)
    for _ in range(2):  # the second update too: nothing of the first leaks into the errors
        tau = p.update(state([0.0, 0.0, 0.0, 0.0]))
        assert tau[0] == pytest.approx(150 * 0.3)
        assert tau[3] == pytest.approx(3.0 * 2.0 * 0.2)  # angular 0.4 rad/s: inside its limit
        assert p.position_error == pytest.approx(1.0)
        assert p.orientation_error == pytest.approx(0.2)
    # orientation error 1 rad about x: ω* = 2 rad/s, limited to 1; position stays unlimited
    p = TaskSpaceAttractor(m, position=[0.01, 0.0, 0.0], orientation=Rx(1.0), joint_limits=WIDE,
                           gravity=False)
    tau = p.update(state([0.0, 0.0, 0.0, 0.0]))
    assert tau[3] == pytest.approx(3.0 * 1.0)
    assert tau[0] == pytest.approx(150 * 2 * 0.01)


def test_attractor_wrist_row():
    m = Cartesian()
    w = TaskSpaceAttractor(m, position=[0.0, 0.0, 0.0], wrist_angle=0.1, joint_limits=WIDE,
                           gravity=False, null_damping=0.0)
    q = np.array([0.0, 0.0, 0.7, 0.0])  # q[2] differs from the wrist joint q[3]
    tau = w.update(state(q, dq=[0.0, 0.0, 0.0, 0.2]))
    # the position error pulls joint 2 back; the wrist row: 0.3 (2·0.1 - 0.2)
    assert tau[3] == pytest.approx(0.3 * (2 * 0.1 - 0.2), abs=1e-12)
    assert w.orientation_error == pytest.approx(0.1)
    w2 = TaskSpaceAttractor(m, position=[0.0, 0.0, 0.0], wrist_angle=2.0, joint_limits=WIDE,
                            gravity=False, null_damping=0.0)
    tau = w2.update(state([0.0, 0.0, 0.0, 0.0]))
    assert tau[3] == pytest.approx(0.3 * 1.0)  # 2·2 rad/s limited to max_angular_speed 1


def test_attractor_goal_orientation_is_carried_by_the_frame():
    F = np.eye(4)
    F[:3, :3] = Rx(0.5)
    F[:3, 3] = [1.0, 0.0, 0.0]
    p = TaskSpaceAttractor(Cartesian(), position=[0.0, 1.0, 0.0], orientation=Rx(0.25),
                           frame=F, joint_limits=WIDE)
    pos, R = p.goal_in_world()
    assert pos == pytest.approx([1.0, np.cos(0.5), np.sin(0.5)])
    assert R.shape == (3, 3) and R == pytest.approx(Rx(0.75))
    ints = TaskSpaceAttractor(Cartesian(), position=[0, 1, 0], frame=np.eye(4, dtype=int),
                              joint_limits=WIDE)
    assert ints.goal_in_world()[1] is None


def test_attractor_default_joint_limit_push():
    m = Cartesian()
    lim = np.array([[-1.0, 1.0]] * 4)
    p = TaskSpaceAttractor(m, position=[0.0, 0.0, 0.95], joint_limits=lim, gravity=False)
    tau = p.update(state([0.0, 0.0, 0.95, 0.0]))
    assert tau[2] == pytest.approx(-20.0 * (0.15 - 0.05))  # defaults: gain 20 N·m/rad, 0.15 rad


def test_the_size_can_come_from_the_caller_when_the_model_has_none():
    m = NoData()
    p = TaskSpaceAttractor(m, position=[0.0, 0.0, 0.0], joint_limits=WIDE, n=4)
    assert p.n == 4 and p.data is None
    tau = p.update(state([0.0, 0.0, 0.0, 0.0]))
    assert tau == pytest.approx([0.0] * 4) and m.calls == 3  # pose, jacobian, gravity
    assert GravityCompensation(m).n == 7  # no nq and no n: the WAM's 7


def test_blocks_hand_their_own_data_to_the_model():
    m = Cartesian()
    p = TaskSpaceAttractor(m, position=[0.0, 0.0, 0.0], joint_limits=WIDE)
    assert p.data == "DATA"
    tau = p.update(state([0.0, 0.0, 0.0, 0.0]))
    assert tau == pytest.approx([0.0] * 4)
    assert m.data_seen == ["DATA", "DATA", "DATA"]
    g = GravityCompensation(m)
    assert g.update(state([1.0, 0.0, 0.0, 0.0])).tolist() == [10.0, 0.0, 0.0, 0.0]
    assert m.data_seen[-1] == "DATA"


# -- TorqueLimits --------------------------------------------------------------------------

def test_torque_limits_size_from_the_limits_or_the_caller():
    assert TorqueLimits([1.0, 2.0]).n == 2
    s = TorqueLimits(5.0)
    assert s.n == 7 and s.limits.tolist() == [5.0] * 7
    assert TorqueLimits(5.0, n=3).limits.tolist() == [5.0] * 3
    assert TorqueLimits([0.0, 0.5]).limits.tolist() == [0.0, 0.5]  # zero is a valid limit
    with pytest.raises(ConfigurationError, match=r"^torque limits must be >= 0$"):
        TorqueLimits([1.0, -0.5])
    with pytest.raises(ConfigurationError, match=r"^give j2pt and puck_limit together$"):
        TorqueLimits([1.0, 1.0], puck_limit=3.0)
    with pytest.raises(ConfigurationError, match=r"^give j2pt and puck_limit together$"):
        TorqueLimits([1.0, 1.0], j2pt=np.eye(2))


def test_torque_limits_count_the_ticks_that_changed_the_command():
    lim = TorqueLimits([1.0, 1.0])
    lim.update(state([0, 0], command=[0.5, -1.0]))  # at the limit exactly: unchanged
    assert lim.saturated == 0
    lim.update(state([0, 0], command=[2.0, 0.0]))
    lim.update(state([0, 0], command=[0.0, -3.0]))
    assert lim.saturated == 2
    pl = TorqueLimits([10.0, 10.0], j2pt=np.diag([100.0, 100.0]), puck_limit=500.0)
    out = pl.update(state([0, 0], command=[5.0, 1.0]))  # puck peak exactly 500: unchanged
    assert out.tolist() == [5.0, 1.0] and pl.saturated == 0
    out = pl.update(state([0, 0], command=[8.0, 2.0]))  # only the puck scaling acts
    assert out.tolist() == [5.0, 1.25] and pl.saturated == 1


def test_torque_limits_messages():
    lim = TorqueLimits([1.0, 1.0])
    with pytest.raises(ControlError, match=r"^torque command has shape \(3,\), expected \(2,\)$"):
        lim.update(state([0, 0, 0], command=[0.0, 0.0, 0.0]))
    with pytest.raises(ControlError, match=r"^non-finite torque command array\(\[nan,  0\.\]\)$"):
        lim.update(state([0, 0], command=[np.nan, 0.0]))


def test_frozen_tables_are_read_only():
    with pytest.raises(ValueError):
        B.KP_WAM7W[0] = 1.0
    assert B._ro([1, 2]).flags.writeable is False


def test_a_goal_longer_than_the_hold_is_refused_not_cut():
    from wamctl.control.blocks import JointHold
    from wamctl.errors import ConfigurationError

    with pytest.raises(ConfigurationError, match=r"^q_goal must have shape \(2,\), got \(3,\)$"):
        JointHold(None, q_goal=[0.1, 0.2, 0.3], n=2)
    # gains keep their first n values: the wam7w defaults on a smaller arm
    hold = JointHold(None, q_goal=[0.1, 0.2], n=2, kp=[1.0, 2.0, 3.0])
    np.testing.assert_array_equal(hold.kp, [1.0, 2.0])
    np.testing.assert_array_equal(hold.goal, [0.1, 0.2])

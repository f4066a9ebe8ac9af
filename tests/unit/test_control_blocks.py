"""Control blocks on a state object and on a Pinocchio forward-dynamics fake arm (no bus)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from wamctl.control import (
    CONTINUOUS_TORQUE_WAM7W,
    ControlState,
    GravityCompensation,
    JointHold,
    JointTrajectory,
    ManualRunner,
    SteadyStateVelocityFilter,
    TaskSpaceAttractor,
    ToolDrift,
    TorqueLimits,
    rotation_vector,
)
from wamctl.control.testing import FakeArm
from wamctl.errors import ConfigurationError, ControlError
from wamctl.models import config as C

ARMATURE = np.diag(C.armature_from_j2mp(C.J2MP_WAM7W, C.ARM_MOTOR_ROTOR_INERTIA))
#: reflected motor viscous friction + ~30 % (like the emulator's world, without Coulomb friction)
DAMPING = 1.3 * np.diag(C.armature_from_j2mp(C.J2MP_WAM7W, C.ARM_MOTOR_VISCOUS))
Q_START = np.array([0.0, -0.6, 0.0, 1.6, 0.0, 0.5, 0.0])


@pytest.fixture(scope="module")
def dyn():
    from wamctl.dynamics import WamDynamics

    return WamDynamics()


def _state(q, dq=None, command=None):
    st = ControlState(7, 0.002)
    st.q[:] = q
    if dq is not None:
        st.dq[:] = dq
    if command is not None:
        st.command = np.asarray(command, dtype=float)
    return st


def _fake(dyn, q0=Q_START, **kw):
    kw.setdefault("armature", ARMATURE)
    kw.setdefault("damping", DAMPING)
    return FakeArm(7, model=dyn, q0=np.array(q0, dtype=float), resolution=0.0, **kw)


def _estimator():
    return SteadyStateVelocityFilter.for_arm(0.002, C.J2MP_WAM7W, accel_std=50.0)


def test_gravity_compensation_adds_model_gravity(dyn):
    st = _state(Q_START, command=np.ones(7))
    out = GravityCompensation(dyn).update(st)
    np.testing.assert_allclose(out, dyn.gravity(Q_START) + 1.0, atol=1e-12)
    half = GravityCompensation(dyn, scale=0.5).update(_state(Q_START))
    np.testing.assert_allclose(half, 0.5 * dyn.gravity(Q_START), atol=1e-12)


def test_gravity_compensation_floats_the_fake_arm(dyn):
    arm = _fake(dyn)
    arm.tau[:] = dyn.gravity(Q_START)  # latched as if gravity comp already ran (no unpowered tick)
    r = ManualRunner(arm, [GravityCompensation(dyn), TorqueLimits()])
    r.step(1000)  # 2 s: the model is exact here, so the arm floats where it is
    assert np.max(np.abs(arm.q - Q_START)) < 1e-4
    falling = _fake(dyn)
    ManualRunner(falling, [TorqueLimits()]).step(250)
    assert np.max(np.abs(falling.q - Q_START)) > 0.05


def test_joint_hold_pid_clamp_and_goal(dyn):
    hold = JointHold(dyn)
    st = _state(Q_START)
    hold.reset(st)
    np.testing.assert_allclose(hold.update(st), dyn.gravity(Q_START), atol=1e-9)  # at the goal
    st.q[:] = Q_START + 0.5  # far: every joint clamps at control_signal_limit
    out = hold.update(st) - dyn.gravity(st.q)
    np.testing.assert_allclose(np.abs(out), [25, 20, 15, 15, 5, 5, 4.0], atol=1e-9)
    assert np.all(out < 0)
    pure = JointHold(None, q_goal=np.zeros(7))
    assert pure.update(_state(np.zeros(7))).shape == (7,)
    with pytest.raises(ConfigurationError):
        JointHold(dyn, kp=np.ones(3))


def test_joint_hold_converges_from_an_offset(dyn):
    arm = _fake(dyn, q0=Q_START + np.array([0.1, -0.1, 0.1, -0.1, 0.2, -0.2, 0.3]))
    hold = JointHold(dyn, q_goal=Q_START)
    r = ManualRunner(arm, [hold, TorqueLimits()], estimator=_estimator())
    r.step(1500)  # 3 s
    assert np.max(np.abs(arm.q - Q_START)) < 0.01
    assert np.max(np.abs(arm.dq)) < 0.05


def test_joint_trajectory_tracks_and_holds_the_end(dyn):
    t = np.linspace(0, 2.0, 201)
    amp = np.array([0.3, 0.2, 0.3, 0.3, 0.5, 0.4, 0.5])
    pos = Q_START + amp * (0.5 - 0.5 * np.cos(np.pi * t / 2.0))[:, None]
    arm = _fake(dyn)
    traj = JointTrajectory(t, pos, dyn)
    r = ManualRunner(arm, [traj, TorqueLimits()], estimator=_estimator())
    errs = []
    for _ in range(1001):
        r.step(1)
        errs.append(np.max(np.abs(arm.q - traj.goal)))
    assert max(errs[100:]) < 0.05
    assert traj.done
    r.step(500)
    assert np.max(np.abs(arm.q - pos[-1])) < 0.01
    assert traj.duration == pytest.approx(2.0)


def test_joint_trajectory_refuses_a_jump_and_bad_input(dyn):
    t = np.array([0.0, 1.0])
    far = np.vstack([Q_START + 0.5, Q_START])
    arm = _fake(dyn)
    r = ManualRunner(arm, [JointTrajectory(t, far, dyn)])
    with pytest.raises(ControlError, match="first sample"):
        r.step(1)
    with pytest.raises(ConfigurationError):
        JointTrajectory(np.array([0.0, 0.0]), far, dyn)
    with pytest.raises(ConfigurationError):
        JointTrajectory(t, far[:, :3].ravel(), dyn)


def test_rotation_vector_matches_scipy():
    rng = np.random.default_rng(3)
    for _ in range(200):
        rv = Rotation.random(random_state=rng).as_rotvec()
        R = Rotation.from_rotvec(rv).as_matrix()
        np.testing.assert_allclose(rotation_vector(R), rv, atol=1e-7)
    for angle in (np.pi - 1e-6, np.pi, 1e-9, 0.0):
        axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
        R = Rotation.from_rotvec(axis * angle).as_matrix()
        got = rotation_vector(R)
        assert np.linalg.norm(got) == pytest.approx(angle, abs=1e-6)
        if angle > 1:
            assert abs(abs(got @ axis) - angle) < 1e-5


def test_task_space_attractor_reaches_position_and_orientation(dyn):
    T0 = dyn.tool_pose(Q_START)
    goal = T0[:3, 3] + np.array([0.08, -0.06, 0.05])
    R_goal = Rotation.from_rotvec([0.0, 0.0, 0.3]).as_matrix() @ T0[:3, :3]
    arm = _fake(dyn)
    mp = TaskSpaceAttractor(dyn, position=goal, orientation=R_goal)
    r = ManualRunner(arm, [mp, TorqueLimits()], estimator=_estimator())
    r.step(2000)  # 4 s
    T = dyn.tool_pose(arm.q)
    assert np.linalg.norm(T[:3, 3] - goal) < 0.01
    assert np.linalg.norm(rotation_vector(R_goal @ T[:3, :3].T)) < 0.05
    assert mp.position_error < 0.01


def test_task_space_attractor_speed_is_limited(dyn):
    T0 = dyn.tool_pose(Q_START)
    goal = T0[:3, 3] + np.array([0.0, 0.25, 0.0])
    arm = _fake(dyn)
    mp = TaskSpaceAttractor(dyn, position=goal, max_speed=0.1)
    r = ManualRunner(arm, [mp, TorqueLimits()], estimator=_estimator())
    speeds = []
    for _ in range(600):
        r.step(1)
        speeds.append(np.linalg.norm(dyn.jacobian(arm.q)[:3] @ arm.dq))
    assert max(speeds) < 0.15  # tracks v* with a small overshoot


def test_task_space_attractor_wrist_angle_and_frame(dyn):
    T0 = dyn.tool_pose(Q_START)
    frame = np.eye(4)
    frame[:3, 3] = [0.1, 0.0, 0.0]
    goal_world = T0[:3, 3] + np.array([0.05, 0.03, -0.04])
    arm = _fake(dyn)
    mp = TaskSpaceAttractor(dyn, position=goal_world - frame[:3, 3], wrist_angle=0.6, frame=lambda: frame)
    r = ManualRunner(arm, [mp, TorqueLimits()], estimator=_estimator())
    r.step(2000)
    assert np.linalg.norm(dyn.tool_pose(arm.q)[:3, 3] - goal_world) < 0.01
    assert abs(arm.q[6] - 0.6) < 0.03
    assert mp.converged or mp.position_error < 0.01
    with pytest.raises(ConfigurationError):
        TaskSpaceAttractor(dyn, position=goal_world, orientation=np.eye(3), wrist_angle=0.0)


def test_task_space_attractor_pushes_away_from_joint_limits(dyn):
    q = Q_START.copy()
    q[3] = C.JOINT_LIMITS[3][1] - 0.05  # elbow near its upper stop
    T = dyn.tool_pose(q)
    mp = TaskSpaceAttractor(dyn, position=T[:3, 3], gravity=False, limit_gain=20.0, limit_margin=0.15)
    out = mp.update(_state(q))
    assert out[3] == pytest.approx(-20.0 * 0.10, abs=0.2)  # at the goal: only the limit term
    assert np.all(np.abs(np.delete(out, 3)) < 0.5)


def test_task_space_null_space_damping_does_not_move_the_tool(dyn):
    q = Q_START
    T = dyn.tool_pose(q)
    mp = TaskSpaceAttractor(dyn, position=T[:3, 3], orientation=T[:3, :3], gravity=False,
                            damping=0.0, angular_damping=0.0, null_damping=1.0, limit_gain=0.0)
    J = dyn.jacobian(q)
    dq = np.random.default_rng(0).normal(size=7)
    tau = mp.update(_state(q, dq=dq))
    # the torque lies in the null space of the task: J M^-1 tau ≈ 0 is not guaranteed
    # (kinematic projector), but J⁺ᵀ-component vanishes: (J J^T)^-1 J tau ≈ 0
    assert np.linalg.norm(np.linalg.solve(J @ J.T, J @ tau)) < 1e-2 * np.linalg.norm(tau)


def test_torque_limits_clip_refuse_and_scale_puck_units():
    lim = TorqueLimits()
    st = _state(np.zeros(7), command=np.array([100.0, -100.0, 0, 0, 0, 0, 0.5]))
    out = lim.update(st)
    np.testing.assert_allclose(out[:2], [CONTINUOUS_TORQUE_WAM7W[0], -CONTINUOUS_TORQUE_WAM7W[1]])
    assert lim.saturated == 1
    with pytest.raises(ControlError):
        lim.update(_state(np.zeros(7), command=np.full(7, np.nan)))
    with pytest.raises(ControlError):
        lim.update(_state(np.zeros(7), command=np.zeros(3)))
    j2pt = np.diag(np.full(7, 100.0))
    pl = TorqueLimits(np.full(7, 1e3), j2pt=j2pt, puck_limit=1000.0)
    out = pl.update(_state(np.zeros(7), command=np.array([20.0, 5.0, 0, 0, 0, 0, 0])))
    np.testing.assert_allclose(out[:2], [10.0, 2.5])  # scaled together: direction kept
    with pytest.raises(ConfigurationError):
        TorqueLimits(j2pt=j2pt)


def test_tool_drift_probe(dyn):
    probe = ToolDrift(dyn)
    st = _state(Q_START, command=np.ones(7))
    probe.reset(st)
    st.armed = True
    assert probe.update(st) is st.command and probe.max_drift == 0.0 and probe.started
    st.q[0] += 0.01
    st.tick = 1
    probe.update(st)
    assert 0.0 < probe.max_drift < 0.02

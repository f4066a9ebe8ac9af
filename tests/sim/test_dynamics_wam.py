"""WamDynamics (Pinocchio) against MuJoCo on the same URDF, payload, Jacobian, data."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from sim_bus.physics import World
from wamctl.dynamics import WamDynamics
from wamctl.errors import ConfigurationError
from wamctl.models import config as C

LIM = np.asarray(C.JOINT_LIMITS)


@pytest.fixture(scope="module")
def dyn():
    return WamDynamics()


def test_gravity_equals_mujoco_bias_at_zero_velocity(dyn):
    w = World()
    data = dyn.new_data()
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(30):
        q = rng.uniform(LIM[:, 0], LIM[:, 1])
        w.set_arm_joint_positions(q)  # zero velocity, hand open = Pinocchio's lock pose
        worst = max(worst, np.abs(w.data.qfrc_bias[:7] - dyn.gravity(q, data)).max())
    assert worst < 1e-10
    # armature / damping / friction exist in MuJoCo and do not enter the bias force
    assert w.model.tendon_armature[:7].min() > 0 and w.model.dof_frictionloss[:7].min() > 0


def test_gravity_with_hand_locked_elsewhere_matches_mujoco():
    hand_q = np.array([0.5, 1.2, 0.4, 0.5, 1.0, 1 / 3, 0.8, 0.8 / 3])
    dyn = WamDynamics(hand_q=hand_q)
    w = World()
    w.data.qpos[7:15] = hand_q
    q = np.array([0.3, 1.0, -0.4, 1.2, 0.5, -0.6, 0.9])
    w.set_arm_joint_positions(q)
    np.testing.assert_allclose(w.data.qfrc_bias[:7], dyn.gravity(q), atol=1e-10)


def test_bare_arm_matches_world_without_hand():
    dyn = WamDynamics(hand=False)
    w = World(hand=False)
    q = np.array([0.3, 1.0, -0.4, 1.2, 0.5, -0.6, 0.9])
    w.set_arm_joint_positions(q)
    np.testing.assert_allclose(w.data.qfrc_bias[:7], dyn.gravity(q), atol=1e-10)
    with pytest.raises(ConfigurationError):
        w.hand_motor_positions()


def test_payload_adds_jacobian_transpose_weight(dyn):
    q = np.array([0.2, 0.9, 0.1, 1.4, -0.3, 0.7, 0.4])
    g0 = dyn.gravity(q)
    dyn2 = WamDynamics(payload_mass=2.0)
    J = dyn2.jacobian(q)
    np.testing.assert_allclose(dyn2.gravity(q) - g0, J[:3].T @ np.array([0, 0, 2.0 * 9.81]),
                               atol=1e-10)
    # COM offset in the tool frame: compare with MuJoCo with the same point mass added
    com = np.array([0.0, 0.02, 0.1])
    dyn2.set_payload(1.5, com)

    def edit(spec):
        g = spec.body(C.TOOL_FRAME).add_geom(name="payload", pos=list(com),
                                             size=[1e-4, 0, 0], mass=1.5)
        g.contype, g.conaffinity = 0, 0

    w = World(spec_edit=edit)
    w.set_arm_joint_positions(q)
    np.testing.assert_allclose(w.data.qfrc_bias[:7], dyn2.gravity(q), atol=1e-9)
    assert dyn2.payload[0] == 1.5
    with pytest.raises(ConfigurationError):
        dyn2.set_payload(-1.0)


def test_jacobian_matches_finite_differences(dyn):
    rng = np.random.default_rng(3)
    data = dyn.new_data()
    q = rng.uniform(LIM[:, 0], LIM[:, 1])
    J = dyn.jacobian(q, data)
    assert J.shape == (6, 7)
    eps = 1e-6
    T0 = dyn.tool_pose(q, data)
    for i in range(7):
        dq = np.zeros(7)
        dq[i] = eps
        T1 = dyn.tool_pose(q + dq, data)
        np.testing.assert_allclose((T1[:3, 3] - T0[:3, 3]) / eps, J[:3, i], atol=1e-5)
        dR = (T1[:3, :3] @ T0[:3, :3].T - np.eye(3)) / eps
        np.testing.assert_allclose([dR[2, 1], dR[0, 2], dR[1, 0]], J[3:, i], atol=1e-5)


def test_datas_are_independent_and_inputs_checked(dyn):
    d1, d2 = dyn.new_data(), dyn.new_data()
    qa, qb = np.zeros(7), np.full(7, 0.3)
    ga = dyn.gravity(qa, d1)
    dyn.gravity(qb, d2)
    np.testing.assert_array_equal(dyn.gravity(qa, d1), ga)
    out = np.empty(7)
    assert dyn.gravity(qa, d1, out=out) is out
    assert dyn.nq == 7
    with pytest.raises(ConfigurationError):
        dyn.gravity(np.zeros(6))


def test_mass_matrix_is_mujoco_without_armature(dyn):
    w = World()
    q = np.array([0.3, 1.0, -0.4, 1.2, 0.5, -0.6, 0.9])
    w.set_arm_joint_positions(q)
    M = np.zeros((w.model.nv, w.model.nv))
    mujoco.mj_fullM(w.model, w.data, M)
    arm = C.armature_from_j2mp(C.J2MP_WAM7W, C.ARM_MOTOR_ROTOR_INERTIA)
    np.testing.assert_allclose(M[:7, :7] - arm, dyn.mass_matrix(q), atol=1e-10)

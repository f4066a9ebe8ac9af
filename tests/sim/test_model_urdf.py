"""The shared URDF and config: generator, loading, DH forward kinematics, constants."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from wamctl.dynamics import WamDynamics
from wamctl.models import _generate_urdf, urdf_path
from wamctl.models import config as C


def dh_fk(q: np.ndarray) -> np.ndarray:
    """Tool pose from the §1.1 DH table (Spong), base frame at the mounting plane."""
    T = np.eye(4)
    T[2, 3] = C.J1_HEIGHT
    for (a, alpha, d, off), th in zip(C.DH_WAM7W, q, strict=True):
        th = th + off
        ct, st, ca, sa = math.cos(th), math.sin(th), math.cos(alpha), math.sin(alpha)
        A = np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st],
                      [0, sa, ca, d], [0, 0, 0, 1]])
        T = T @ A
    return T


def test_urdf_file_is_generator_output():
    assert urdf_path().read_text() == _generate_urdf.build_urdf()


def test_urdf_loads_in_both_engines_with_same_tree():
    m = mujoco.MjModel.from_xml_path(str(urdf_path()))
    pm = pin.buildModelFromUrdf(str(urdf_path()))
    assert m.njnt == pm.njoints - 1 == 15
    names = [m.joint(i).name for i in range(m.njnt)]
    assert names[:7] == list(C.ARM_JOINT_NAMES)
    assert names[7:] == list(C.HAND_JOINT_NAMES)
    # mimic -> MuJoCo joint equalities: 3 finger couplings (1/3) + spread (1:1)
    coefs = sorted(round(float(m.eq_data[i, 1]), 6) for i in range(m.neq))
    assert coefs == [round(1 / 3, 6)] * 3 + [1.0]
    for i, (lo, hi) in enumerate(C.JOINT_LIMITS):
        assert m.jnt_range[i].tolist() == pytest.approx([lo, hi])
    # joint 7 carries link 7 + the palm (fixed joints are merged by Pinocchio)
    arm_mass = sum(pm.inertias[j].mass for j in range(1, 8)) - 0.60858
    assert arm_mass == pytest.approx(19.455, abs=2e-3)


def test_tool_fk_matches_dh_table_at_random_poses():
    dyn = WamDynamics()
    data = dyn.new_data()
    rng = np.random.default_rng(11)
    lim = np.asarray(C.JOINT_LIMITS)
    for _ in range(25):
        q = rng.uniform(lim[:, 0], lim[:, 1])
        np.testing.assert_allclose(dyn.tool_pose(q, data), dh_fk(q), atol=1e-9)
    # zero pose: straight up, flange 0.9109 m above J1 (wam_model §1.1)
    assert dyn.tool_pose(np.zeros(7), data)[2, 3] == pytest.approx(C.J1_HEIGHT + 0.9109)


def test_mujoco_tool_site_matches_dh():
    from sim_bus.physics import World

    w = World()
    rng = np.random.default_rng(12)
    lim = np.asarray(C.JOINT_LIMITS)
    sid = w.model.site("tool_site").id
    for _ in range(10):
        q = rng.uniform(lim[:, 0], lim[:, 1])
        w.set_arm_joint_positions(q)
        T = dh_fk(q)
        np.testing.assert_allclose(w.data.site_xpos[sid], T[:3, 3], atol=1e-9)
        np.testing.assert_allclose(w.data.site_xmat[sid].reshape(3, 3), T[:3, :3], atol=1e-9)


def test_config_constants():
    j = np.asarray(C.J2MP_WAM7W)
    np.testing.assert_allclose(np.asarray(C.M2JP_WAM7W) @ j, np.eye(7), atol=1e-12)
    np.testing.assert_array_equal(C.J2MP_WAM4, j[:4, :4])
    assert C.j2mp("wam7g")[6, 6] == 10.7
    with pytest.raises(KeyError):
        C.j2mp("wam9")
    # wam_model §3.5 reflected armature and viscous damping
    arm = np.diag(C.armature_from_j2mp(j, C.ARM_MOTOR_ROTOR_INERTIA))
    np.testing.assert_allclose(arm, [0.1639, 0.1483, 0.0526, 0.0301, 0.00277, 0.00277,
                                     0.000301], rtol=3e-3)
    visc = np.diag(C.armature_from_j2mp(j, C.ARM_MOTOR_VISCOUS))
    np.testing.assert_allclose(visc, [1.272, 1.151, 0.408, 0.234, 0.0160, 0.0160, 0.00268],
                               rtol=5e-3)
    off = C.armature_from_j2mp(j, C.ARM_MOTOR_ROTOR_INERTIA) - np.diag(arm)
    assert np.abs(off).max() < 1e-15
    assert C.FINGER_MOTOR_RATIO == pytest.approx(93.75)
    assert C.FINGER_MOTOR_RATIO * (1 + 1 / 3) == pytest.approx(C.FINGER_INNER_RATIO)
    # barrett_protocol §5.6 worked example: home -> motor angles
    np.testing.assert_allclose(j @ C.HOME_WAM7W, [0, -56.5, 56.5, -56.34, 0, 0, 0], atol=1e-9)
    assert C.ARM_PUCK_DEFAULTS[7]["IPNM"] == 17474 and C.HAND_PUCK_DEFAULTS[14]["HOLD"] == 1
    with pytest.raises(ValueError):
        C.J2MP_WAM7W[0, 0] = 1.0  # read-only shared copy

"""World motor-side interface: J2MP positions, J2MP.T torques, reflected armature, hand maps."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from sim_bus.physics import PhysicsDivergence, World
from wamctl.errors import ConfigurationError
from wamctl.models import config as C

J2MP = np.asarray(C.J2MP_WAM7W)


@pytest.fixture
def world():
    return World()


def test_motor_positions_and_velocities(world):
    rng = np.random.default_rng(2)
    q = rng.uniform(-0.5, 0.5, 7)
    world.set_arm_joint_positions(q)
    np.testing.assert_allclose(world.arm_motor_positions(), J2MP @ q, atol=1e-12)
    world.set_arm_motor_torques(rng.normal(0, 0.3, 7))
    world.step(5)
    np.testing.assert_allclose(world.arm_motor_velocities(),
                               J2MP @ world.arm_joint_velocities(), atol=1e-12)
    out = np.empty(7)
    assert world.arm_motor_positions(out) is out
    # initial state: HOME, matching barrett_protocol §5.6
    w2 = World()
    np.testing.assert_allclose(w2.arm_motor_positions(), [0, -56.5, 56.5, -56.34, 0, 0, 0],
                               atol=1e-9)


def test_motor_torque_gives_j2mp_transpose_joint_torque(world):
    rng = np.random.default_rng(3)
    tau_m = rng.uniform(-1.0, 1.0, 7) * np.asarray(C.ARM_MOTOR_CONTINUOUS_TORQUE)
    world.set_arm_motor_torques(tau_m)
    mujoco.mj_forward(world.model, world.data)
    np.testing.assert_allclose(world.data.qfrc_actuator[:7], J2MP.T @ tau_m, atol=1e-12)
    # the actuator "length" is the motor angle
    np.testing.assert_allclose(world.data.actuator_length[:7], world.arm_motor_positions(),
                               atol=1e-12)


def test_reflected_armature_in_mass_matrix(world):
    m, d = world.model, world.data
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    saved = m.tendon_armature[:7].copy()
    m.tendon_armature[:7] = 0.0
    mujoco.mj_forward(m, d)
    M0 = np.zeros_like(M)
    mujoco.mj_fullM(m, d, M0)
    m.tendon_armature[:7] = saved
    np.testing.assert_allclose((M - M0)[:7, :7],
                               C.armature_from_j2mp(J2MP, C.ARM_MOTOR_ROTOR_INERTIA), atol=1e-15)


def test_hand_motor_maps(world):
    world.set_hand_joint_positions([0.3, 0.9, 1.5], spread=0.7)
    inner = np.array([0.3, 0.9, 1.5])
    mp = world.hand_motor_positions()
    np.testing.assert_allclose(mp[:3], 93.75 * (inner + inner / 3))
    np.testing.assert_allclose(mp[:3], 125 * inner)
    assert mp[3] == pytest.approx(17.5 * 0.7)
    np.testing.assert_allclose(world.hand_secondary_positions(), 50 * inner)
    # spec decoding: inner = secondary/50 ; outer = primary (1/125 + 1/375) - inner
    sec = world.hand_secondary_positions()
    outer = mp[:3] * (1 / 125 + 1 / 375) - sec / 50
    np.testing.assert_allclose(outer, inner / 3, atol=1e-12)
    tau = np.array([0.01, -0.01, 0.02, 0.005])
    world.set_hand_motor_torques(tau)
    mujoco.mj_forward(world.model, world.data)
    qf = world.data.qfrc_actuator[7:15]  # HAND_JOINT_NAMES order
    np.testing.assert_allclose(qf[[1, 4, 6]], 93.75 * tau[:3], atol=1e-12)  # inner
    np.testing.assert_allclose(qf[[2, 5, 7]], 93.75 * tau[:3], atol=1e-12)  # outer
    assert qf[0] == pytest.approx(17.5 * tau[3]) and qf[3] == 0.0


def test_spread_moves_both_fingers(world):
    for _ in range(300):
        mp = world.hand_motor_positions()
        world.set_hand_motor_torques([0, 0, 0, np.clip(0.05 * (17.5 * 1.0 - mp[3]), -.05, .05)])
        world.step(2)
    h = world.hand_joint_positions()
    assert h[0] > 0.3
    assert h[3] == pytest.approx(h[0], abs=5e-3)


def test_bad_inputs_and_divergence(world, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo appends its warnings to ./MUJOCO_LOG.TXT
    with pytest.raises(ConfigurationError):
        world.set_arm_motor_torques(np.zeros(6))
    with pytest.raises(ConfigurationError):
        world.set_arm_motor_torques([np.nan] + [0.0] * 6)
    with pytest.raises(ConfigurationError):
        world.step(0)
    with pytest.raises(ConfigurationError):
        world.ft_wrench()
    world.data.qvel[0] = 1e30
    with pytest.raises(PhysicsDivergence) as ei:
        world.step()
    assert ei.value.warnings


def test_thread_ownership():
    import threading

    w = World()
    w.step()
    err = []
    t = threading.Thread(target=lambda: err.append(_catch(w.step)))
    t.start()
    t.join()
    assert isinstance(err[0], ConfigurationError)


def _catch(f):
    try:
        f()
    except Exception as e:
        return e
    return None


def test_ft_sensor_reads_hand_weight():
    from wamctl.dynamics import WamDynamics

    w = World(ft=True)
    dyn = WamDynamics()
    m2jp_t = np.linalg.inv(J2MP).T
    w.set_arm_joint_positions(np.zeros(7))  # arm straight up, hand on top
    for _ in range(200):  # hold still with gravity compensation; fingers settle on stops
        q, v = w.arm_joint_positions(), w.arm_joint_velocities()
        w.set_arm_motor_torques(m2jp_t @ (dyn.gravity(q) + 50 * (0 - q) - 2 * v))
        w.step(2)
    f = w.ft_wrench()
    assert f.shape == (6,)
    # hand mass 1.202 kg: |F| = m g (MuJoCo convention: parent on child subtree)
    assert np.linalg.norm(f[:3]) == pytest.approx(1.202 * 9.81, rel=2e-2)
    assert np.linalg.norm(w.ft_accel()) == pytest.approx(9.81, rel=1e-2)

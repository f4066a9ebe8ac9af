"""BH8-280 in the world: TorqueSwitch breakaway and fingertip (strain-gauge) torque."""

from __future__ import annotations

import mujoco
import numpy as np

from sim_bus.physics import World
from wamctl.dynamics import WamDynamics
from wamctl.models import config as C

Q_TEST = np.array([0.0, 0.6, 0.0, 1.8, 0.0, 0.4, 0.0])
KP = np.array([300, 300, 100, 100, 20, 20, 5.0])
KD = np.array([10, 10, 3, 3, 0.3, 0.3, 0.05])
M2JP_T = np.linalg.inv(C.J2MP_WAM7W).T


class ArmHold:
    """Gravity compensation + joint PD at Q_TEST through the motor interface."""

    def __init__(self, q0=Q_TEST):
        self.dyn = WamDynamics()
        self.data = self.dyn.new_data()
        self.q0 = np.asarray(q0, dtype=float)

    def __call__(self, w: World) -> None:
        q, v = w.arm_joint_positions(), w.arm_joint_velocities()
        tau = self.dyn.gravity(q, self.data) + KP * (self.q0 - q) - KD * v
        w.set_arm_motor_torques(M2JP_T @ tau)


def palm_obstacle_world(link: str, finger: int, angle: float, local, r: float = 0.012,
                        **kw) -> World:
    """World with a sphere fixed to the palm where ``link`` face is at ``angle`` inner."""
    probe = World(**kw)
    probe.set_arm_joint_positions(Q_TEST)
    a = np.zeros(3)
    a[finger] = angle
    probe.set_hand_joint_positions(a)
    T = probe.body_pose(link)
    p = T[:3, :3] @ np.asarray(local, dtype=float) + T[:3, 3]
    P = probe.body_pose("bhand_palm")
    pl = P[:3, :3].T @ (p - P[:3, 3])

    def edit(spec):
        g = spec.body("bhand_palm").add_geom(name="obstacle", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                                             size=[r, 0, 0], pos=list(pl), mass=0)
        g.contype, g.conaffinity = 1, 3

    w = World(spec_edit=edit, **kw)
    w.set_arm_joint_positions(Q_TEST)
    return w


def close_finger(w: World, k: int, tmax: float, ticks: int, hold: ArmHold,
                 vmax: float = 2.45 * 125) -> None:
    """Firmware-like velocity-limited close of finger k, spread held at 0 (2 ms ticks)."""
    tau = np.zeros(4)
    for _ in range(ticks):
        hold(w)
        mv, mp = w.hand_motor_velocities(), w.hand_motor_positions()
        tau[:] = 0.0
        tau[k] = np.clip(0.002 * (vmax - mv[k]), -tmax, tmax)
        tau[3] = np.clip(-0.05 * mp[3] - 0.0005 * mv[3], -0.05, 0.05)
        w.set_hand_motor_torques(tau)
        w.step(2)


def test_breakaway_inner_blocked_outer_keeps_closing():
    # obstacle in front of F1's inner link, reached at inner ≈ 0.8 rad
    w = palm_obstacle_world("bhand_f1_inner", 0, 0.8, [0.05, 0.0125 + 0.012, 0])
    hold = ArmHold()
    close_finger(w, 0, 0.03, 300, hold)  # 0.03 N·m motor = 3.75 N·m at inner > 1.5
    assert w.finger_broken_away()[0]
    h0 = w.hand_joint_positions()
    inner0, outer0 = h0[1], h0[2]
    assert 0.7 < inner0 < 0.85
    assert outer0 > inner0 / 3 + 0.05  # left the 1/3 manifold
    close_finger(w, 0, 0.03, 100, hold)
    h1 = w.hand_joint_positions()
    assert abs(h1[1] - inner0) < 0.01  # inner held by the worm
    assert h1[2] >= outer0 - 1e-3 and h1[2] > 0.7  # outer closed towards its 48° stop
    # encoders tell it apart: secondary = 50 inner; primary = 93.75 (inner + outer)
    np.testing.assert_allclose(w.hand_secondary_positions()[0], 50 * h1[1])
    np.testing.assert_allclose(w.hand_motor_positions()[0], 93.75 * (h1[1] + h1[2]))
    # opening re-seats the clutch on the 1/3 manifold and the finger opens coupled
    for _ in range(400):
        hold(w)
        w.set_hand_motor_torques([-0.02, 0, 0, 0])
        w.step(2)
    assert not w.finger_broken_away()[0]
    h2 = w.hand_joint_positions()
    assert h2[1] < inner0 - 0.2
    assert abs(h2[2] - h2[1] / 3) < 0.02


def test_no_breakaway_below_threshold_in_free_space():
    w = palm_obstacle_world("bhand_f1_inner", 0, 2.6, [0.05, 0.0125 + 0.012, 0])  # far away
    hold = ArmHold()
    close_finger(w, 1, 0.03, 250, hold)  # F2 closes freely
    h = w.hand_joint_positions()
    assert not w.finger_broken_away().any()
    assert h[4] > 0.6 and abs(h[5] - h[4] / 3) < 0.01


def test_fingertip_torque_rises_when_closing_on_object():
    w = palm_obstacle_world("bhand_f3_outer", 2, 0.9, [0.03, 0.009 + 0.012, 0])
    hold = ArmHold()
    close_finger(w, 2, 0.006, 50, hold)
    before = w.fingertip_torques()
    np.testing.assert_allclose(before, 0.0, atol=1e-9)
    close_finger(w, 2, 0.006, 250, hold)  # 0.75 N·m at inner: below breakaway
    t_low = w.fingertip_torques()
    assert not w.finger_broken_away()[2]
    assert t_low[2] > 0.05 and abs(t_low[0]) < 1e-9 and abs(t_low[1]) < 1e-9
    close_finger(w, 2, 0.0115, 150, hold)  # 1.44 N·m < 1.5
    t_high = w.fingertip_torques()
    assert t_high[2] > t_low[2] + 0.02  # more motor torque, more tip load (worm friction caps it)
    assert w.fingertip_contact_forces()[2] >= 0.0

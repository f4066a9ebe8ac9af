"""The BH8-280 grasps the pick_place cube in the world: lifted with the hand, dropped on open.

World level, no driver: the arm is posed palm-down above the cube (``tool_ik``) and held by a
test-only PD + gravity in MuJoCo motor torques; the fingers close with a constant motor torque
until they stall (then zero torque, as the firmware's IDLE after TSTOP) -- the self-locking
worm drives keep the squeeze; the palm is lifted 10 cm along a ramp, held, then the fingers
open.
"""

from __future__ import annotations

import numpy as np
import pytest

from sim_bus.human import GRASP_HEIGHT, PALM_DOWN, tool_ik
from sim_bus.physics import World, make_world
from sim_bus.physics import params as P
from wamctl.dynamics import WamDynamics
from wamctl.models import config as C

M2JP_T = np.linalg.inv(C.J2MP_WAM7W).T
KP = np.array([900, 900, 300, 300, 60, 60, 15.0])
KD = np.array([20, 20, 6, 6, 0.6, 0.6, 0.1])
CLOSE_TORQUE = 0.02  # N·m at the finger motor (2.5 N·m at the inner joint)
STALL_SPEED = 3.0  # motor rad/s
STALL_TIME = 0.05  # s (the firmware's TSTOP)


class Rig:
    """The arm held by a PD on a palm height, the fingers driven by torques (2 ms ticks)."""

    def __init__(self, world: World, offset=(0.0, 0.0)):
        self.w = world
        self.dyn = WamDynamics()
        self.data = self.dyn.new_data()
        c = world.scene.start
        self.xy = (c[0] + offset[0], c[1] + offset[1])
        self.zc = float(c[2])
        self._q: dict[float, np.ndarray] = {}
        self.tau = np.zeros(4)
        self.stall = np.zeros(3)
        self.mode = "idle"

    def q_at(self, z: float) -> np.ndarray:
        k = round(z, 4)
        if k not in self._q:
            self._q[k] = tool_ik(self.w, [self.xy[0], self.xy[1], k], PALM_DOWN,
                                 q0=next(iter(self._q.values()), None))
        return self._q[k]

    def tick(self, z: float) -> None:
        w = self.w
        q, v = w.arm_joint_positions(), w.arm_joint_velocities()
        tau = self.dyn.gravity(q, self.data) + KP * (self.q_at(z) - q) - KD * v
        w.set_arm_motor_torques(M2JP_T @ tau)
        mv = w.hand_motor_velocities()
        for k in range(3):
            if self.mode == "close":
                moving = abs(mv[k]) >= STALL_SPEED
                self.stall[k] = 0.0 if moving else self.stall[k] + 0.002
                self.tau[k] = 0.0 if self.stall[k] >= STALL_TIME else CLOSE_TORQUE
            elif self.mode == "open":
                self.tau[k] = -CLOSE_TORQUE
            else:
                self.tau[k] = 0.0
        w.set_hand_motor_torques(self.tau)
        w.step(2)

    def cube_z(self) -> float:
        return float(self.w.body_pose("object")[2, 3])

    def palm_z(self) -> float:
        return float(self.w.tool_pose()[2, 3])


def _grasp_and_lift(offset=(0.0, 0.0)):
    w = make_world("pick_place", seed=0)
    rig = Rig(w, offset)
    z0 = rig.zc + GRASP_HEIGHT
    w.set_arm_joint_positions(rig.q_at(z0))
    for _ in range(100):
        rig.tick(z0)
    rig.mode = "close"
    for _ in range(1000):
        rig.tick(z0)
        if np.all(rig.tau[:3] == 0.0):
            break
    assert np.all(rig.tau[:3] == 0.0), f"the fingers did not stall: {w.finger_inner_angles()}"
    cube0, palm0 = rig.cube_z(), rig.palm_z()
    lift = []
    for i in range(750):  # 10 cm in 1 s, then 0.5 s still
        rig.tick(z0 + 0.10 * min(1.0, i / 500))
        if i % 50 == 0:
            lift.append((rig.palm_z() - palm0, rig.cube_z() - cube0))
    return rig, cube0, palm0, np.array(lift)


@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.005, 0.0), (-0.004, 0.004)])
def test_closed_hand_lifts_the_cube_and_drops_it_on_open(offset):
    rig, cube0, palm0, lift = _grasp_and_lift(offset)
    w = rig.w
    dpalm, dcube = rig.palm_z() - palm0, rig.cube_z() - cube0
    assert dpalm > 0.09  # (the test PD lags its ramp by a few mm)
    # the cube rose with the hand (a few mm of settling in the fingers at the start)
    assert dcube > dpalm - 0.01, lift
    assert np.all(np.abs(lift[:, 1] - lift[:, 0]) < 0.015), lift
    # no creep while held
    rel = rig.cube_z() - rig.palm_z()
    for _ in range(500):
        rig.tick(rig.zc + GRASP_HEIGHT + 0.10)
    assert abs((rig.cube_z() - rig.palm_z()) - rel) < 0.001
    # open: it drops onto the table
    rig.mode = "open"
    for _ in range(500):
        rig.tick(rig.zc + GRASP_HEIGHT + 0.10)
    assert np.all(w.finger_inner_angles() < 0.05)
    assert rig.cube_z() == pytest.approx(rig.zc, abs=0.003)


def test_an_undriven_finger_is_not_backdriven():
    """The self-locking worm: an idle finger holds 2 N·m at the inner joint (MuJoCo's soft
    friction lets it creep < 0.03 rad/s without noslip); a driven finger gives way."""
    w = make_world("empty", seed=0)
    w.set_arm_joint_positions([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    w.set_hand_joint_positions([1.0, 1.0, 1.0])
    w.model.opt.gravity[:] = 0
    m = w.model
    inner = [m.jnt_dofadr[m.joint(n).id] for n in C.FINGER_INNER_JOINTS]
    w.set_hand_motor_torques([0.0, 0.0, 0.0, 0.0])  # idle
    w.data.qfrc_applied[inner] = -2.0  # pushes the fingers open
    w.step(500)
    np.testing.assert_allclose(w.finger_inner_angles(), 1.0, atol=0.02)
    tf = m.tendon_frictionloss[m.tendon("bhand_f1_tendon").id]
    assert tf == pytest.approx(P.WORM_HOLD_FRICTIONLOSS)
    w.set_hand_motor_torques([0.001, 0.001, 0.001, 0.0])  # driven (weakly): backdrivable
    assert m.tendon_frictionloss[m.tendon("bhand_f1_tendon").id] == pytest.approx(
        P.FINGER_MOTOR_FRICTIONLOSS)
    w.step(500)
    assert np.all(w.finger_inner_angles() < 0.9)

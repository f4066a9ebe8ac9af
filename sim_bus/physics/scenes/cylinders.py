"""Scene "cylinders": a cylinder of 8, 16 or 24 cm, standing, upside down or lying, with a
magnetic tracker (paper experiment 3)."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from sim_bus.physics import params as P
from sim_bus.physics.scenes._base import Scene, add_table
from wamctl.errors import ConfigurationError

__all__ = ["CylinderScene", "rotation_from_vector"]

LENGTHS = (0.08, 0.16, 0.24)
POSES = ("standing", "upside_down", "lying")


def rotation_from_vector(v: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector (axis * angle), shape (3,) -> (3, 3)."""
    th = float(np.linalg.norm(v))
    if th < 1e-15:
        return np.eye(3)
    k = v / th
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(th) * K + (1 - math.cos(th)) * (K @ K)


class CylinderScene(Scene):
    """One free cylinder (radius option, default 3 cm) with a marked top cap, tracked with noise.

    The object frame ``cylinder`` is at the centre of the main cylinder, z along its axis
    towards the marked cap ("top"). The tracker (:meth:`tracker_pose`) returns that frame
    with seeded Gaussian noise: position per-axis sigma = ``tracker_pos_noise / sqrt(3)``
    (RMS ≈ 1 cm) and a random rotation vector with per-axis sigma =
    ``tracker_rot_noise_deg / sqrt(3)`` degrees (RMS ≈ 0.15°), the paper's figures.

    Options
    -------
    length : {0.08, 0.16, 0.24}, or None for a seeded random choice
    pose : {"standing", "upside_down", "lying"}, or None for a seeded random choice
    rotation : float or None
        Rotation about the world z axis [rad] (for "lying", the axis direction); None =
        seeded uniform in [-pi/2, pi/2].
    position : (x, y) [m]
    radius : float [m]
        The cylinder's radius (the paper does not give it).
    density : float [kg/m³]
    tracker_pos_noise : float [m]
    tracker_rot_noise_deg : float [deg]
    """

    name = "cylinders"
    models = ("a rigid free cylinder (r 3 cm, length 8/16/24 cm, a 5 mm top cap marks "
              "'up' so standing and upside-down differ) on the table; a magnetic tracker "
              "reporting its pose with Gaussian noise (≈1 cm, 0.15°), seeded.")
    does_not_model = ("tracker latency, drift or field distortion near the metal arm; "
                      "rolling resistance beyond MuJoCo's; the human re-placing the "
                      "cylinder after a slip.")
    default_options = {"length": 0.16, "pose": "standing", "rotation": 0.0,
                       "position": (0.6, 0.0), "radius": 0.03, "density": 400.0,
                       "tracker_pos_noise": 0.01, "tracker_rot_noise_deg": 0.15}

    def build(self, spec: mujoco.MjSpec) -> None:
        add_table(spec)
        o = self.options
        length = o["length"]
        if length is None:
            length = float(self.rng.choice(LENGTHS))
        pose = o["pose"] if o["pose"] is not None else str(self.rng.choice(POSES))
        rot = o["rotation"]
        if rot is None:
            rot = float(self.rng.uniform(-math.pi / 2, math.pi / 2))
        if not any(abs(length - L) < 1e-9 for L in LENGTHS):
            raise ConfigurationError(f"cylinder length must be one of {LENGTHS}, got {length}")
        if pose not in POSES:
            raise ConfigurationError(f"cylinder pose must be one of {POSES}, got {pose!r}")
        self.length, self.pose, self.rotation = float(length), pose, float(rot)
        r, cap = float(o["radius"]), 0.005
        if not 0.01 <= r <= 0.08:
            raise ConfigurationError(f"cylinder radius must be in [0.01, 0.08] m, got {r}")
        self.radius = r
        x, y = o["position"]
        cz, sz = math.cos(rot / 2), math.sin(rot / 2)
        q_yaw = np.array([cz, 0, 0, sz])
        if pose == "standing":
            pos, quat = [x, y, length / 2], q_yaw
        elif pose == "upside_down":
            # rotate pi about x, then yaw
            q_flip = np.array([0.0, 1.0, 0.0, 0.0])
            quat = np.empty(4)
            mujoco.mju_mulQuat(quat, q_yaw, q_flip)
            pos = [x, y, length / 2 + cap]
        else:
            # axis horizontal along (cos rot, sin rot, 0): yaw, then pitch +pi/2 about y
            q_pitch = np.array([math.cos(math.pi / 4), 0, math.sin(math.pi / 4), 0])
            quat = np.empty(4)
            mujoco.mju_mulQuat(quat, q_yaw, q_pitch)
            pos = [x, y, r]
        self.start_pos, self.start_quat = np.array(pos, float), np.array(quat, float)
        body = spec.worldbody.add_body(name="cylinder", pos=list(pos), quat=list(quat))
        body.add_freejoint(name="cylinder_free")
        g = body.add_geom(name="cylinder_geom", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                          size=[r, length / 2, 0], density=o["density"],
                          rgba=[0.7, 0.7, 0.2, 1])
        c = body.add_geom(name="cylinder_cap", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                          size=[r, cap / 2, 0], pos=[0, 0, length / 2 + cap / 2],
                          density=o["density"], rgba=[0.8, 0.1, 0.1, 1])
        for gg in (g, c):
            gg.contype, gg.conaffinity = P.OBJECT_CONTYPE, P.OBJECT_CONAFFINITY
            gg.friction = [0.9, 0.005, 0.0001]

    def bind(self, world) -> None:
        self._bid = world.model.body("cylinder").id

    def true_pose(self, world) -> np.ndarray:
        """True pose of the cylinder frame (world <- cylinder), shape (4, 4)."""
        d = world.data
        T = np.eye(4)
        T[:3, :3] = d.xmat[self._bid].reshape(3, 3)
        T[:3, 3] = d.xpos[self._bid]
        return T

    def put_back(self, world) -> None:
        """The cylinder back at its initial pose, at rest (ground truth; the person re-placing
        it after a slip)."""
        world.set_body_pose("cylinder", self.start_pos, self.start_quat)

    def lifted(self, world) -> float:
        """How far the cylinder's centre is above its initial height [m] (ground truth)."""
        return float(world.data.xpos[self._bid][2] - self.start_pos[2])

    def tracker_ends(self, world) -> dict[str, np.ndarray]:
        """Two tracker sensors, at the centres of the main cylinder's end faces.

        Returns
        -------
        dict
            ``{"cylinder_top": T, "cylinder_bottom": T}``, each (4, 4) world <- sensor, the
            sensor's axes those of the cylinder frame; ``cylinder_top`` on the marked end
            (under its cap). Each gets its own noise draw, as :meth:`tracker_pose`.
        """
        out = {}
        for name, sign in (("cylinder_top", 1.0), ("cylinder_bottom", -1.0)):
            T = self.tracker_pose(world)
            T[:3, 3] += sign * 0.5 * self.length * T[:3, 2]
            out[name] = T
        return out

    def tracker_pose(self, world) -> np.ndarray:
        """Noisy tracked pose (world <- cylinder), shape (4, 4); see class notes."""
        T = self.true_pose(world)
        o = self.options
        sp = o["tracker_pos_noise"] / math.sqrt(3)
        sr = math.radians(o["tracker_rot_noise_deg"]) / math.sqrt(3)
        T[:3, 3] += self.rng.normal(0.0, sp, 3)
        T[:3, :3] = rotation_from_vector(self.rng.normal(0.0, sr, 3)) @ T[:3, :3]
        return T

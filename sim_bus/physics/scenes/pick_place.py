"""Scene "pick_place": one object to move between two places (paper experiment 1)."""

from __future__ import annotations

import mujoco
import numpy as np

from sim_bus.physics import params as P
from sim_bus.physics.scenes._base import Scene, add_table

__all__ = ["NOSLIP_ITERATIONS", "PickPlaceScene"]

#: Noslip post-solver iterations of the pick_place world (grasps that do not creep).
NOSLIP_ITERATIONS = 10


class PickPlaceScene(Scene):
    """A free box on the table at place A and a target marker (site) at place B.

    Graspable: the BH8-280 closed by its firmware (CMD CLOSE to F1-F3: the fingers stall on
    the cube, the pucks go IDLE after TSTOP, the self-locking worm drives keep squeezing --
    :data:`sim_bus.physics.params.WORM_HOLD_FRICTIONLOSS`) lifts and carries the 6 cm,
    0.15 kg cube with the palm, pointing down, about 0.175 m above the cube's centre
    (palm offsets up to 8 mm measured). Why 6 cm (it was 5): F1 and F2 close 5 cm apart
    (centre to centre, 2.1 cm wide) and a 5 cm cube, met at its edges, was hooked by the
    fingertips from below; opening the hand then dragged it 10-15 cm across the table in 2 of
    4 seeded pick-and-place runs (6 cm: 4 of 4 released within 1.5 cm of B). Contact
    settings, and why:

    * ``option.noslip_iterations = NOSLIP_ITERATIONS`` (this scene only): MuJoCo's soft
      friction lets a pinched cube creep out of the fingers (3-5 mm/s measured with a light
      grip); the noslip post-pass removes the creep (0.0 mm over 2 s of holding) for about
      +10 µs per 1 ms step (19.5 -> 29 µs);
    * ``condim`` 3 and friction 0.8 on the cube: MuJoCo uses the larger coefficient of a
      pair, 1.0 of the fingers; default ``solref``/``solimp``: stiffer contacts made the
      grasp *less* robust (the cube was squeezed out of the pinch).

    Options
    -------
    place_a, place_b : (x, y) [m]
        Start and goal positions on the table.
    size : float
        Edge of the cube [m] (the BH8-280 spans about 0.2 m; 5-6 cm is graspable).
    mass : float
        [kg].
    jitter : float
        Std of a seeded Gaussian offset added to place A (x, y) [m]; 0 = exact.
    """

    name = "pick_place"
    models = ("a rigid free cube (6 cm, 0.15 kg, friction 0.8) on the table at place A, "
              "graspable by the BH8-280 (noslip contacts); place B is a visual marker site "
              "'place_b' (no geometry) on the table.")
    does_not_model = ("object deformation, rolling friction details, a human moving the "
                      "object; success at B is for the caller to judge (object_pose).")
    default_options = {"place_a": (0.55, -0.25), "place_b": (0.55, 0.25), "size": 0.06,
                       "mass": 0.15, "jitter": 0.0}

    def build(self, spec: mujoco.MjSpec) -> None:
        add_table(spec)
        spec.option.noslip_iterations = NOSLIP_ITERATIONS
        o = self.options
        a = np.array(o["place_a"], dtype=float)
        if o["jitter"] > 0:
            a = a + self.rng.normal(0.0, o["jitter"], 2)
        h = o["size"] / 2
        self.start = np.array([a[0], a[1], h])
        body = spec.worldbody.add_body(name="object", pos=self.start.tolist())
        body.add_freejoint(name="object_free")
        g = body.add_geom(name="object_geom", type=mujoco.mjtGeom.mjGEOM_BOX,
                          size=[h, h, h], mass=o["mass"], rgba=[0.8, 0.2, 0.2, 1])
        g.contype, g.conaffinity = P.OBJECT_CONTYPE, P.OBJECT_CONAFFINITY
        g.friction = [0.8, 0.005, 0.0001]
        b = o["place_b"]
        spec.worldbody.add_site(name="place_a", pos=[a[0], a[1], 0.001], size=[0.02, 0, 0],
                                rgba=[0, 0.8, 0, 0.5])
        spec.worldbody.add_site(name="place_b", pos=[b[0], b[1], 0.001], size=[0.02, 0, 0],
                                rgba=[0, 0, 0.8, 0.5])

    def put_back(self, world) -> None:
        """Put the cube back at its start pose (place A), at rest (ground truth)."""
        world.set_body_pose("object", self.start)

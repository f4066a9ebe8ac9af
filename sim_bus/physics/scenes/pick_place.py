"""Scene "pick_place": one object to move between two places (paper experiment 1)."""

from __future__ import annotations

import mujoco
import numpy as np

from sim_bus.physics import params as P
from sim_bus.physics.scenes._base import Scene, add_table

__all__ = ["PickPlaceScene"]


class PickPlaceScene(Scene):
    """A free box on the table at place A and a target marker (site) at place B.

    Options
    -------
    place_a, place_b : (x, y) [m]
        Start and goal positions on the table.
    size : float
        Edge of the cube [m] (the BH8-280 spans about 0.2 m).
    mass : float
        [kg].
    jitter : float
        Std of a seeded Gaussian offset added to place A (x, y) [m]; 0 = exact.
    """

    name = "pick_place"
    models = ("a rigid free cube (friction 0.8) on the table at place A; place B is a "
              "visual marker site 'place_b' (no geometry) on the table.")
    does_not_model = ("object deformation, rolling friction details, a human moving the "
                      "object; success at B is for the caller to judge (object_pose).")
    default_options = {"place_a": (0.55, -0.25), "place_b": (0.55, 0.25), "size": 0.05,
                       "mass": 0.2, "jitter": 0.0}

    def build(self, spec: mujoco.MjSpec) -> None:
        add_table(spec)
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

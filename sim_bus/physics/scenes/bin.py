"""Scene "bin": an open bin on the table (drop target), with a small ball to drop in it."""

from __future__ import annotations

import mujoco

from sim_bus.physics import params as P
from sim_bus.physics.scenes._base import Scene, add_bin, add_table

__all__ = ["BinScene"]


class BinScene(Scene):
    """A static open bin and, optionally, a ball resting on the table.

    Options
    -------
    bin_pos : (x, y) [m]
    ball : bool
        Add a free ball (r 3 cm, 0.1 kg) at ``ball_pos``.
    ball_pos : (x, y) [m]
    """

    name = "bin"
    models = ("a rigid static bin (25 x 20 cm inside, 12 cm walls) and a rigid free ball.")
    does_not_model = ("bin compliance or sliding, sound/impact detection; whether an object "
                      "is 'in the bin' is for the caller to judge from poses.")
    default_options = {"bin_pos": (0.35, 0.55), "ball": True, "ball_pos": (0.6, 0.0)}

    def build(self, spec: mujoco.MjSpec) -> None:
        add_table(spec)
        o = self.options
        add_bin(spec, o["bin_pos"])
        if o["ball"]:
            r = 0.03
            body = spec.worldbody.add_body(name="ball", pos=[*o["ball_pos"], r])
            body.add_freejoint(name="ball_free")
            g = body.add_geom(name="ball_geom", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                              size=[r, 0, 0], mass=0.1, rgba=[0.9, 0.6, 0.1, 1])
            g.contype, g.conaffinity = P.OBJECT_CONTYPE, P.OBJECT_CONAFFINITY
            g.friction = [0.8, 0.005, 0.001]

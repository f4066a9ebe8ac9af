"""Scene "empty": the robot on its table, nothing else."""

from __future__ import annotations

from sim_bus.physics.scenes._base import Scene

__all__ = ["EmptyScene"]


class EmptyScene(Scene):
    """The WAM + hand bolted on a 2 m x 2 m table (top at z = 0), no objects."""

    name = "empty"
    models = ("a rigid table top at z = 0 the arm and hand can touch; a light.")
    does_not_model = ("the floor, the robot's pedestal compliance, cable routing, the "
                      "operator; the robot base does not collide with the table (both static).")

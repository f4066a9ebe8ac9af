"""MuJoCo physics of the emulator: the robot world seen from the motors.

Public API: :class:`World` (built from a scene object), :class:`PhysicsDivergence`,
:mod:`sim_bus.physics.scenes` (the scene classes) and :mod:`sim_bus.physics.registry`
(``SCENES`` by name, :func:`make_world`). The robot comes from ``wamctl/models`` (URDF) plus
what only the simulator knows (:mod:`sim_bus.physics.params`: armature, friction, damping,
TorqueSwitch).
"""

from __future__ import annotations

from sim_bus.physics.registry import SCENES, make_scene, make_world
from sim_bus.physics.world import PhysicsDivergence, World

__all__ = ["SCENES", "PhysicsDivergence", "World", "make_scene", "make_world"]

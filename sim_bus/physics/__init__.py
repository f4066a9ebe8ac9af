"""MuJoCo physics of the emulator: the robot world seen from the motors.

Public API: :class:`World`, :class:`PhysicsDivergence`, :mod:`sim_bus.physics.scenes`
(``SCENES``). The robot comes from ``wamctl/models`` (URDF) plus what only the simulator
knows (:mod:`sim_bus.physics.params`: armature, friction, damping, TorqueSwitch).
"""

from __future__ import annotations

from sim_bus.physics.world import PhysicsDivergence, World

__all__ = ["PhysicsDivergence", "World"]

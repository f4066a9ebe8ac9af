"""Scenes: what is on the table around the robot.

Each scene is a :class:`~sim_bus.physics.scenes._base.Scene` subclass, built with the world's
generator and its options and handed to :class:`~sim_bus.physics.world.World`. Scenes are
looked up by name in :mod:`sim_bus.physics.registry` (``SCENES``, ``make_world``). Every scene
documents what it models and what it does not (``describe()``).
"""

from __future__ import annotations

from sim_bus.physics.scenes._base import Scene
from sim_bus.physics.scenes.bin import BinScene
from sim_bus.physics.scenes.bulb import BulbScene
from sim_bus.physics.scenes.cylinders import CylinderScene
from sim_bus.physics.scenes.empty import EmptyScene
from sim_bus.physics.scenes.pick_place import PickPlaceScene

__all__ = ["BinScene", "BulbScene", "CylinderScene", "EmptyScene", "PickPlaceScene", "Scene"]

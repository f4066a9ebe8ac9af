"""Scenes: what is on the table around the robot.

``SCENES`` maps a scene name to its :class:`~sim_bus.physics.scenes._base.Scene` class;
``World(scene=name, seed=..., scene_options={...})`` builds one. Every scene documents what it
models and what it does not (``SCENES[name].describe()``).
"""

from __future__ import annotations

from sim_bus.physics.scenes._base import Scene
from sim_bus.physics.scenes.bin import BinScene
from sim_bus.physics.scenes.bulb import BulbScene
from sim_bus.physics.scenes.cylinders import CylinderScene
from sim_bus.physics.scenes.empty import EmptyScene
from sim_bus.physics.scenes.pick_place import PickPlaceScene

SCENES: dict[str, type[Scene]] = {
    cls.name: cls
    for cls in (EmptyScene, PickPlaceScene, BulbScene, CylinderScene, BinScene)
}

__all__ = ["SCENES", "Scene"]

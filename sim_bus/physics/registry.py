"""Scenes by name, and worlds built from a scene name: the one registry above both.

:class:`~sim_bus.physics.world.World` takes a :class:`~sim_bus.physics.scenes.Scene` object
and knows no scene by name; the scene classes know no world at run time. This module, above
both, is where a name ("pick_place", "bulb", ...) becomes a scene and a world: the command line,
the server and the experiments build their worlds here.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sim_bus.physics.scenes import (
    BinScene,
    BulbScene,
    CylinderScene,
    EmptyScene,
    PickPlaceScene,
    Scene,
)
from sim_bus.physics.world import World
from wamctl.errors import ConfigurationError

#: Scene name -> scene class.
SCENES: dict[str, type[Scene]] = {
    cls.name: cls
    for cls in (EmptyScene, PickPlaceScene, BulbScene, CylinderScene, BinScene)
}


def make_scene(name: str, *, seed: int = 0, options: dict[str, Any] | None = None) -> Scene:
    """Build the scene called ``name`` with a generator seeded by ``seed``.

    Raises
    ------
    ConfigurationError
        Unknown name, or an option the scene does not have.
    """
    if name not in SCENES:
        raise ConfigurationError(f"unknown scene {name!r}; known: {sorted(SCENES)}")
    return SCENES[name](np.random.default_rng(int(seed)), **(options or {}))


def make_world(scene: str = "empty", *, seed: int = 0,
               scene_options: dict[str, Any] | None = None, **world_options: Any) -> World:
    """``World(make_scene(scene, seed=seed, options=scene_options), **world_options)``.

    The world's generator is the scene's (scene randomisation, tracker noise), seeded by
    ``seed``; ``world_options`` are :class:`World`'s keywords (``timestep``, ``hand``, ``ft``,
    ``breakaway_torque``, ``spec_edit``).
    """
    return World(make_scene(scene, seed=seed, options=scene_options), **world_options)


__all__ = ["SCENES", "make_scene", "make_world"]

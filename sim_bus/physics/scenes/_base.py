"""Scene base class and shared builders (table, bin, lights).

World frame = robot base frame (the WAM mounting plane) = the table top plane (z = 0):
the robot is bolted onto a 2 m x 2 m table, x pointing away from the robot.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar

import mujoco
import numpy as np

from sim_bus.physics import params as P
from wamctl.errors import ConfigurationError

if TYPE_CHECKING:  # pragma: no cover
    from sim_bus.physics.world import World

__all__ = ["Scene", "add_bin", "add_table"]

TABLE_HALF = (1.0, 1.0, 0.02)
TABLE_CENTER = (0.4, 0.0, -0.02)


def add_table(spec: mujoco.MjSpec) -> None:
    """Add the table (top surface at z = 0), a light and a floor-free sky.

    Parameters
    ----------
    spec : mujoco.MjSpec
    """
    wb = spec.worldbody
    g = wb.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_BOX, size=list(TABLE_HALF),
                    pos=list(TABLE_CENTER), rgba=[0.55, 0.45, 0.35, 1.0])
    g.contype, g.conaffinity = P.OBJECT_CONTYPE, P.OBJECT_CONAFFINITY
    g.friction = [0.8, 0.005, 0.0001]
    wb.add_light(name="top_light", pos=[0.4, 0, 2.0], dir=[0, 0, -1])


def add_bin(spec: mujoco.MjSpec, pos, *, inner=(0.25, 0.2), height=0.12, wall=0.01,
            name="bin") -> None:
    """Add an open static bin (bottom + 4 walls) standing on the table.

    Parameters
    ----------
    spec : mujoco.MjSpec
    pos : array_like, shape (2,) or (3,)
        Centre of the bin bottom on the table [m].
    inner : (float, float)
        Inner size x, y [m].
    height : float
        Wall height [m].
    wall : float
        Wall thickness [m].
    name : str
        Body name (geoms ``{name}_bottom``, ``{name}_wall{0..3}``).
    """
    p = np.zeros(3)
    p[: len(pos)] = pos
    body = spec.worldbody.add_body(name=name, pos=p.tolist())
    ix, iy = inner[0] / 2, inner[1] / 2
    boxes = [
        ("bottom", (0, 0, wall / 2), (ix + wall, iy + wall, wall / 2)),
        ("wall0", (ix + wall / 2, 0, height / 2), (wall / 2, iy + wall, height / 2)),
        ("wall1", (-ix - wall / 2, 0, height / 2), (wall / 2, iy + wall, height / 2)),
        ("wall2", (0, iy + wall / 2, height / 2), (ix, wall / 2, height / 2)),
        ("wall3", (0, -iy - wall / 2, height / 2), (ix, wall / 2, height / 2)),
    ]
    for gname, gpos, size in boxes:
        g = body.add_geom(name=f"{name}_{gname}", type=mujoco.mjtGeom.mjGEOM_BOX,
                          pos=list(gpos), size=list(size), rgba=[0.2, 0.35, 0.6, 1.0])
        g.contype, g.conaffinity = P.OBJECT_CONTYPE, P.OBJECT_CONAFFINITY
    body.add_site(name=f"{name}_site", pos=[0, 0, height], size=[0.01, 0, 0])


class Scene:
    """One scene: what it adds to the robot world, and its run-time behaviour.

    Subclasses set :attr:`name`, :attr:`models`, :attr:`does_not_model`,
    :attr:`default_options` and implement :meth:`build`. Options are validated against
    ``default_options`` (unknown keys raise :class:`ConfigurationError`).

    Parameters
    ----------
    rng : numpy.random.Generator
        The world's seeded generator (scene randomisation, tracker noise).
    **options
        Scene options (see each scene's ``default_options``).
    """

    name: ClassVar[str] = ""
    models: ClassVar[str] = ""
    does_not_model: ClassVar[str] = ""
    default_options: ClassVar[dict[str, Any]] = {}
    #: True if :meth:`after_step` must run after every physics step.
    needs_step_hook: bool = False

    def __init__(self, rng: np.random.Generator, **options: Any) -> None:
        unknown = set(options) - set(self.default_options)
        if unknown:
            raise ConfigurationError(
                f"scene {self.name!r}: unknown option(s) {sorted(unknown)}; "
                f"known: {sorted(self.default_options)}")
        self.rng = rng
        self.options: dict[str, Any] = {**self.default_options, **options}

    @classmethod
    def describe(cls) -> str:
        """Return what the scene models and what it does not."""
        return f"{cls.name}: models {cls.models} Does not model: {cls.does_not_model}"

    def build(self, spec: mujoco.MjSpec) -> None:
        """Add the scene's bodies to ``spec`` (before compilation)."""
        add_table(spec)

    def bind(self, world: World) -> None:
        """Resolve ids after compilation (called once by :class:`World`)."""

    def reset(self, world: World) -> None:
        """Put scene objects into their initial state (after :meth:`bind`)."""

    def after_step(self, world: World) -> None:
        """Per-physics-step behaviour (only called while ``needs_step_hook``)."""

    def tracker_pose(self, world: World) -> np.ndarray:
        """Noisy pose of the tracked object; scenes without a tracker raise.

        Raises
        ------
        ConfigurationError
            This scene has no tracked object.
        """
        raise ConfigurationError(f"scene {self.name!r} has no magnetic tracker")

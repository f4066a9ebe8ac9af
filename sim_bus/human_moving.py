"""The virtual human of the moving-object experiment (paper exp. 1): a state-machine teacher.

The paper's simulated teacher scripts the six MPs of moving an object as a state machine:
every MP runs toward its goal, and the switch to the next MP is triggered by a threshold
with Gaussian noise redrawn at every activation; each MP's goal is perturbed by
``N(0, σ² I)`` per demonstration. Here the same teacher pushes the gravity-compensated arm
(:class:`sim_bus.human.VirtualHuman`, inside the physics) and really moves the cube of the
``pick_place`` scene:

====== ======================================= ===== ===== ===============================
MP     goal (tool position)                    hand  wait  switch
====== ======================================= ===== ===== ===============================
initial above A: (ax, ay, zc + 0.175 + 0.12)   -     -     threshold f ~ N(μ, s²) of the way
to_A   at A:    (ax, ay, zc + 0.175)           -     -     reached (grasp)
grasp  hold at A (this demonstration's A)      close closed closed (fingers stalled, still)
to_B   at B:    (bx, by, zc + 0.175 - 0.01)    -     -     reached (touch-down, ≤ 10 N)
release hold at B (this demonstration's B)     open  open  threshold f of the fingers' opening
final  above B: (bx, by, zc + 0.175 + 0.12)    -     -     last (held)
====== ======================================= ===== ===== ===============================

The threshold: the human presses the next MP once the tool has covered the fraction ``f``
of the way from where the MP began to its goal (for ``release``: once the fingers have
opened the fraction ``f`` of their angle), ``f ~ N(threshold_mean, threshold_std²)`` clipped
to ``threshold_clip`` and redrawn at every activation (the base human draws
``U(switch_range)``). The grasp-critical MPs (to_A, to_B) are reached, not switched early: a
person does not close the hand before it is around the cube. A hold's goal is where its
demonstration's previous MP aimed (the perturbed A or B): the human holds still there while
the hand moves; its true goal is the unperturbed A or B. A hold ends when its hand has done
its part (the next key at once, no still pause after it).

Why the holds switch so (measured in playback, round 2): a switch taught only *after* the
arm and hand have come to rest puts the classifier's boundary at the equilibrium the
playback's attractor settles in, and the skill then stays in the hold by chance (release →
final never came in 1 of 1 seeded trials: the resting "hand open at B" was classed as
``release``). Lifting the hand as the fingers clear the cube (the paper's threshold switch)
puts the boundary on the way, where the playback passes through it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sim_bus.human import (
    APPROACH_HEIGHT,
    GRASP_HEIGHT,
    PLACE_DEPTH,
    PLACE_FORCE,
    HumanStep,
    HumanTask,
    VirtualHuman,
)
from wamctl.errors import ConfigurationError

__all__ = ["HAND_DELAY", "HOLDS", "MovingObjectHuman", "moving_object_task"]

#: Seconds between the MP key and the hand key of a hold (two presses, one after the other).
HAND_DELAY = 0.8
#: Hold MP -> the MP whose (perturbed) goal it holds.
HOLDS = {"grasp": "to_A", "release": "to_B"}
#: The human presses the key of a reached MP as the tool arrives (this fraction of its time).
PRESS_AT = 0.85


def moving_object_task(scene: Any, *, sigma: float, demonstrations: int = 8,
                       start=(0.45, 0.0, 0.45), speed: float = 0.15,
                       grasp_height: float = GRASP_HEIGHT, approach: float = APPROACH_HEIGHT,
                       place_depth: float = PLACE_DEPTH,
                       place_force: float = PLACE_FORCE) -> HumanTask:
    """The six-MP task of the ``pick_place`` scene, every goal perturbed by ``N(0, σ² I)``.

    Parameters
    ----------
    scene : sim_bus.physics.scenes.pick_place.PickPlaceScene
        ``world.scene`` (the cube's start A, its size, place B).
    sigma : float
        Goal perturbation std per demonstration [m] (all four moving MPs; the holds hold
        their predecessor's perturbed goal).
    demonstrations : int
    start : array_like, shape (3,)
        Tool position each demonstration starts from [m].
    speed : float
        Mean tool speed [m/s].
    grasp_height, approach, place_depth : float
        Palm above the cube's centre at A; clearance of the initial and final positions above
        that; how far below the grasp height B aims [m].
    place_force : float
        Force limit of the carry [N]: the cube is set down gently and the MP is reached when
        the tool stops on the table.

    Returns
    -------
    sim_bus.human.HumanTask
    """
    if not (sigma >= 0 and math.isfinite(sigma)):
        raise ConfigurationError(f"sigma must be finite and >= 0, got {sigma}")
    a = np.asarray(scene.start, dtype=float)
    zc = float(scene.options["size"]) / 2
    bx, by = (float(v) for v in scene.options["place_b"])
    zg = zc + grasp_height
    zu = zg + approach
    at_a, at_b = (a[0], a[1], zg), (bx, by, zg - place_depth)
    steps = (
        HumanStep("initial", (a[0], a[1], zu)),
        HumanStep("to_A", at_a, early=False),
        HumanStep("grasp", at_a, hand="close", wait="closed", early=False, noise=0.0,
                  hand_delay=HAND_DELAY),
        HumanStep("to_B", at_b, early=False, max_force=place_force),
        HumanStep("release", at_b, hand="open", wait="open", early=False, noise=0.0,
                  hand_delay=HAND_DELAY),
        HumanStep("final", (bx, by, zu)),
    )
    return HumanTask(steps, start=start, demonstrations=demonstrations, goal_noise=float(sigma),
                     speed=speed, put_back=scene.put_back, press_at=PRESS_AT)


class MovingObjectHuman(VirtualHuman):
    """:class:`~sim_bus.human.VirtualHuman` with Gaussian switch thresholds and holds.

    Parameters
    ----------
    world, task, press, seed
        As :class:`~sim_bus.human.VirtualHuman` (``task`` from :func:`moving_object_task`).
    threshold_mean, threshold_std : float
        The switch threshold ``f ~ N(mean, std²)`` (fraction of the way covered), redrawn at
        every activation of an early-switching MP.
    threshold_clip : (float, float)
        ``f`` is clipped to this range (a person neither switches before moving nor after
        arriving).
    **kwargs
        Passed to :class:`~sim_bus.human.VirtualHuman`.

    Attributes
    ----------
    thresholds : list of (int, str, float)
        ``(demonstration, MP, f)`` of every threshold drawn.
    """

    def __init__(self, world: Any, task: HumanTask, *, press: Any, seed: int = 0,
                 threshold_mean: float = 0.8, threshold_std: float = 0.08,
                 threshold_clip: tuple[float, float] = (0.5, 0.97), **kwargs: Any) -> None:
        lo, hi = threshold_clip
        if not 0.0 < lo <= hi < 1.0:
            raise ConfigurationError(f"threshold_clip must satisfy 0 < lo <= hi < 1, got "
                                     f"{threshold_clip}")
        if not (threshold_std >= 0 and lo <= threshold_mean <= hi):
            raise ConfigurationError(
                f"threshold N({threshold_mean}, {threshold_std}²) must have std >= 0 and its "
                f"mean in {threshold_clip}")
        names = task.names
        for hold, of in HOLDS.items():
            if hold in names and (of not in names or names.index(of) > names.index(hold)):
                raise ConfigurationError(f"hold {hold!r} needs {of!r} before it in the task")
        super().__init__(world, task, press=press, seed=seed, **kwargs)
        self.threshold_mean, self.threshold_std = float(threshold_mean), float(threshold_std)
        self.threshold_clip = (float(lo), float(hi))
        self.thresholds: list[tuple[int, str, float]] = []
        self._open_from = math.nan
        self._open_f = math.nan

    def _begin_demo(self, t: float) -> None:
        super()._begin_demo(t)  # draws this demonstration's goals, presses start
        names = self.task.names
        log = self._logs[-1]
        for hold, of in HOLDS.items():
            if hold in names:
                g = self._goals[names.index(of)].copy()
                self._goals[names.index(hold)] = g
                log.goals[hold] = g.copy()

    def _draw(self, k: int) -> float:
        lo, hi = self.threshold_clip
        f = float(np.clip(self.rng.normal(self.threshold_mean, self.threshold_std), lo, hi))
        self.thresholds.append((self.demonstrations_done, self.task.steps[k].name, f))
        return f

    def _enter_step(self, k: int, t: float) -> None:
        self._open_from = math.nan
        self._open_f = math.nan
        super()._enter_step(k, t)
        if self._f < 1.0:  # an early-switching MP: the Gaussian threshold replaces U(range)
            self._f = self._draw(k)
        s = self.task.steps[k]
        if s.name in HOLDS and s.wait == "open":  # the opening hold: a threshold too
            self._open_f = self._draw(k)

    def _wait_ok(self, t: float, cond: Any) -> bool:
        k = self._k
        if not (self.phase == "wait" and cond == "open" and 0 <= k < len(self.task.steps)
                and self._open_f == self._open_f):
            return super()._wait_ok(t, cond)
        a = self.world.finger_inner_angles(out=self._fingers)
        widest = float(max(a[0], a[1], a[2]))
        if self._open_from != self._open_from:  # the first tick after the hand key
            self._open_from = max(widest, 1e-6)
            return False
        return 1.0 - widest / self._open_from >= self._open_f

    def _begin_move(self, t: float) -> None:
        # a hold whose hand has done its part is over: the next MP's key at once (its goal
        # is where the hand already is; a still pause after it would make the playback's
        # equilibrium at the hold's goal look like the hold, not like the switch)
        k = self._k
        if self.phase == "wait" and self.task.steps[k].name in HOLDS \
                and k + 1 < len(self.task.steps):
            self._enter_step(k + 1, t)
            return
        super()._begin_move(t)

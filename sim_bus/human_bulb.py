"""The virtual human's light-bulb script (paper experiment 2): unscrew, carry, drop in the bin.

Seven MPs, taught in this order (a demonstration's activations, from the initial position)::

    approach → close → unscrew → open → rotate_back → close → unscrew → … → unscrew → carry
             → home

The unscrew cycle (close → unscrew → open → rotate_back) repeats until the bulb comes loose
(:class:`sim_bus.physics.scenes.bulb.BulbScene`: a seeded number of turns). The human pushes the
floating arm inside the physics, as in :mod:`sim_bus.human`:

* ``home``: back to the initial position, where the demonstration began (its hand key is
  ``open``: over the bin the bulb drops; the human waits for the fingers, then goes home). It is
  not demonstrated first: a first ``home`` would start at its goal and stand still, and its
  transition classifier would have nothing to learn from (measured: the reproduction stayed in
  it);
* ``approach``: the fingers spread (hand key ``spread``), the palm down over the bulb at the
  cage height, the wrist pre-turned by ``start_twist``;
* ``close``: the hand key ``close``, the human holds still until the fingers stall on the
  glass (the cage below its widest point);
* ``unscrew``: the human's wrench turns the wrist counter-clockwise seen from above (a torque
  about the tool axis: the twist goes from ``start_twist`` to ``start_twist - turn``) and pulls
  up gently (at most ``lift_force`` N toward a target ``lift`` m above the cage). While the
  bulb is screwed in, the thread holds the hand down: the step is reached when the turn is done
  and the tool is still (the hand felt the thread). Once the bulb comes loose the hand rises to
  the lift target with it; the human then goes on to ``carry`` instead of ``open``;
* ``open``: the hand key ``open``, wait until open;
* ``rotate_back``: the open hand turns back to ``start_twist`` over the bulb;
* ``carry``: the closed hand carries the bulb over the bin, low enough that it drops inside,
  the wrist still turned as the last unscrew left it (the library's carry owns the position
  only).

Every step is *reached* (no early switch): the cage, the turn and the bin need the goal.
Goals are perturbed per demonstration by ``N(0, σ² I)`` (σ = ``goal_noise``, the cage and
the turn by the smaller ``grasp_noise``); the twist by ``twist_noise``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sim_bus.human import PALM_DOWN, HumanStep, HumanTask, VirtualHuman
from wamctl.errors import ConfigurationError

__all__ = ["MP_NAMES", "BulbHuman", "Dwell", "bulb_task", "release_range_for"]

#: The library's MPs, in teaching order.
MP_NAMES = ("approach", "close", "unscrew", "open", "rotate_back", "carry", "home")
_APPROACH, _CLOSE, _UNSCREW, _OPEN, _BACK, _CARRY, _HOME = range(7)

#: Tool (palm base) height above the socket top for the cage: the fingertips close on the
#: glass below its widest point (measured: see ``bulb_task``).
CAGE_HEIGHT = 0.215
#: Wrist pre-turn of the approach and turn of one unscrew [rad] (J7 spans ±3 rad).
START_TWIST = 1.25
TURN = 2.5
#: The human's upward pull while unscrewing: toward a target this high above the cage, with at
#: most this force [m, N].
LIFT = 0.025
LIFT_FORCE = 10.0
#: Carry: the tool this high above the bin bottom (the bulb hangs about 0.2 m below it).
CARRY_HEIGHT = 0.33
#: Seconds between the human's MP key and hand key. Long on purpose: the samples between the
#: two keys (the arm at the previous MP's goal, the hand not yet moving) are what teaches the
#: previous MP's classifier "at the goal: switch" -- with 0.5 s the classifiers learned to
#: switch only once the fingers moved (the effect of the next MP), and the reproduction stayed
#: in unscrew at its goal (measured, SVM and LR).
HAND_DELAY = 1.2
#: Seconds the human holds still after marking ``unscrew`` or ``carry`` before moving: the
#: same lesson as ``HAND_DELAY`` for the step before. Without it the previous MP's classifier
#: learned to switch only once the next motion had begun (close -> unscrew: the wrist already
#: turning), and the reproduction stayed in close with the bulb caged (measured, SVM, global
#: graph). Not for ``rotate_back``: the still start there became the convergence point of its
#: learned orientation goal (a quaternion 0.07 off the turned-back wrist in one component,
#: measured), and the open hand alone already tells ``open`` to switch.
MOVE_DELAY = 1.0


class Dwell:
    """A ``HumanStep.wait`` condition: true once ``seconds`` have passed since the step began
    (a call after a gap of more than 10 ms starts a new activation's clock)."""

    def __init__(self, seconds: float) -> None:
        self.seconds = float(seconds)
        self._t0 = 0.0
        self._last = -math.inf

    def __call__(self, world: Any) -> bool:
        t = float(world.data.time)
        if t - self._last > 0.01:
            self._t0 = t
        self._last = t
        return t - self._t0 >= self.seconds


def bulb_task(scene: Any, *, demonstrations: int = 1, start=(0.45, 0.0, 0.6),
              goal_noise: float = 0.008, grasp_noise: float = 0.002,
              twist_noise: float = 0.03, cage_height: float = CAGE_HEIGHT,
              start_twist: float = START_TWIST, turn: float = TURN, lift: float = LIFT,
              lift_force: float = LIFT_FORCE, carry_height: float = CARRY_HEIGHT,
              speed: float = 0.15, turn_speed: float = 1.2,
              move_delay: float = MOVE_DELAY) -> HumanTask:
    """The bulb task on a ``bulb`` scene (its socket and bin positions).

    Parameters
    ----------
    scene : sim_bus.physics.scenes.bulb.BulbScene
    demonstrations : int
    start : array_like, shape (3,)
        Tool position of ``home`` [m].
    goal_noise, grasp_noise, twist_noise : float
        [m], [m], [rad].
    cage_height, start_twist, turn, lift, lift_force, carry_height : float
        See the module constants.
    speed, turn_speed : float
        Mean tool speed [m/s] and twist rate [rad/s].
    move_delay : float
        [s]; see :data:`MOVE_DELAY` (0: move at once).

    Returns
    -------
    HumanTask
        Its steps are the library's MPs in order; :class:`BulbHuman` repeats the cycle.
    """
    top = np.asarray(scene.socket_top, dtype=float)
    cage = top + np.array([0.0, 0.0, cage_height])
    bx, by = (float(v) for v in scene.options["bin_pos"])
    carry = (bx, by, carry_height)
    down = start_twist - turn

    def dwell():
        return Dwell(move_delay) if move_delay > 0 else None

    steps = (
        HumanStep("approach", cage, twist=start_twist, hand="spread", early=False,
                  noise=grasp_noise),
        HumanStep("close", cage, twist=start_twist, hand="close", wait="closed", early=False,
                  noise=grasp_noise, hand_delay=HAND_DELAY),
        HumanStep("unscrew", cage + np.array([0.0, 0.0, lift]), twist=down, early=False,
                  noise=0.0, max_force=lift_force, wait=dwell()),
        HumanStep("open", cage, twist=down, hand="open", wait="open", early=False,
                  noise=grasp_noise, hand_delay=HAND_DELAY),
        HumanStep("rotate_back", cage, twist=start_twist, early=False, noise=grasp_noise),
        HumanStep("carry", carry, twist=down, early=False, wait=dwell()),
        HumanStep("home", start, twist=0.0, hand="open", wait="open", early=False,
                  hand_delay=HAND_DELAY),
    )
    return HumanTask(steps, start=start, orientation=PALM_DOWN, demonstrations=demonstrations,
                    goal_noise=goal_noise, twist_noise=twist_noise, speed=speed,
                    turn_speed=turn_speed,
                    open_between=False, press_at=0.9)


class BulbHuman(VirtualHuman):
    """A :class:`VirtualHuman` that repeats the unscrew cycle until the bulb is loose.

    Successor of each step (ground truth from the scene)::

        unscrew → open while the bulb is screwed in, → carry once it is loose
        rotate_back → close;  carry → home (the demonstration ends there)

    Between demonstrations the scene must be reset by the caller (one demonstration per
    scene instance is what the experiment does: a new holder position each time).

    Attributes
    ----------
    cycles : list of int
        Per demonstration, the number of unscrew activations.
    """

    def __init__(self, world: Any, task: HumanTask, **kw: Any) -> None:
        if task.names != list(MP_NAMES):
            raise ConfigurationError(f"BulbHuman needs the bulb task's steps {MP_NAMES} "
                                     f"(bulb_task(...)), got {task.names}")
        super().__init__(world, task, **kw)
        self.cycles: list[int] = []

    def next_step(self, current: int, proposed: int) -> int:
        """Unscrew → carry once the bulb is loose (else open); rotate_back → close; count the
        unscrews of each demonstration (``proposed == 0``: one begins)."""
        k = proposed
        if k == _APPROACH:
            self.cycles.append(0)
        elif current == _UNSCREW and k == _OPEN and not self.world.scene.engaged:
            k = _CARRY
        elif current == _BACK and k == _CARRY:
            k = _CLOSE
        if k == _UNSCREW:
            self.cycles[-1] += 1
        return k


def release_range_for(cycles: tuple[int, int], turn: float = TURN) -> tuple[float, float]:
    """Release turns that give between ``cycles[0]`` and ``cycles[1]`` unscrew activations
    (with a 10 % margin of a turn's share at both ends)."""
    lo, hi = cycles
    if not 1 <= lo <= hi:
        raise ConfigurationError(f"cycles must satisfy 1 <= lo <= hi, got {cycles}")
    per = turn / (2 * math.pi)
    return ((lo - 1 + 0.15) * per, (hi - 0.15) * per)

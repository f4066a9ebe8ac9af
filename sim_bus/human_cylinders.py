"""The virtual human of the cylinder experiment (paper exp. 3): grasp the cylinder the way its
pose and length ask for, lift it, and — when it slips — stop, go back and start again.

One demonstration per :class:`CylinderTask` (one cylinder configuration each; the experiment
builds a new scene per demonstration). The MPs (library ``wamctl/libraries/cylinders.toml``):

============ =========================================== ======== =====================
MP           tool goal                                    hand     when
============ =========================================== ======== =====================
``home``     :data:`HOME`, palm down                      open     every start / retry
``top``      above the cylinder, palm at :data:`TOP_Z`     -        standing
``bottom``   the same, wrist turned by π/2                 -        upside down
``power_a``  palm at :data:`POWER_Z`, twist for rot < 0    -        lying, 8 or 24 cm
``power_b``  the same, twist for rot > 0                   -        lying, 8 or 24 cm
``pinch_a``  palm at :data:`PINCH_Z`, twist for rot < 0    -        lying, 16 cm
``pinch_b``  the same, twist for rot > 0                   -        lying, 16 cm
``close``    (hand only) close the fingers                 close    after the approach
``lift``     :data:`LIFT`                                  -        last (or until a slip)
============ =========================================== ======== =====================

The top grasp's goal is below the top of every standing cylinder's grasp height: the person,
having stopped at ``home`` over the cylinder (reached, not left early), lowers the hand
straight down from rest, pushes gently (at most :data:`TOP_FORCE`) once just above the top,
and the step is reached where the palm meets the cylinder's top (the hand feels it stop) or
at the goal (the 8 cm one). (Swinging on from ``home`` at speed, the palm landed 1.6 cm off
the top's centre; lowered from rest, within 1 mm.)

A slip (the experiment lowers the cylinder's friction while it is lifted) is seen by the
person as the cylinder sinking in the hand (:func:`slipping`): the lift is left at once, the
next step is ``home`` (hand opens, back to the start) and the task starts again — no error
MP, the same MPs again. If nothing slips (the lift brings the cylinder up), the
demonstration ends with that lift. Step names are unique in a
:class:`~sim_bus.human.HumanTask`, so a repeated MP is a step ``name#k``;
:class:`CylinderHuman` marks it as ``name``.

Twists (wrist angle about the tool axis): lying cylinders get the wrist angle of their half
of rotations (``rotation < 0``: :data:`TWIST_A`, else :data:`TWIST_B`): the fingers close
across the cylinder's axis within ±:data:`ROT_HALF_WIDTH` of it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from sim_bus.human import HumanStep, HumanTask, VirtualHuman
from wamctl.errors import ConfigurationError

__all__ = ["APPROACH_MPS", "CylinderHuman", "CylinderTask", "approach_mp", "cylinder_task",
           "slipping"]

#: Where each demonstration starts, and the ``home`` goal [m].
START = (0.45, 0.0, 0.45)
HOME = (0.60, 0.0, 0.42)
#: Palm heights of the approaches [m] (the cylinder lies/stands at the scene's position).
TOP_Z = 0.20
POWER_Z = 0.145
PINCH_Z = 0.165
#: Lift goal height [m].
LIFT_Z = 0.42
#: Tool frame above the palm's contact face [m] (measured: blocked at 0.255 on a 16 cm top).
PALM_DEPTH = 0.09
#: The gentle push of the top grasp [N], once the tool is this far above where the palm
#: meets the cylinder's top [m] (above it the person steers with full force).
TOP_FORCE = 12.0
GENTLE_ABOVE = 0.03
#: Wrist angles of the lying grasps (about the tool axis) and the offset that puts the
#: fingers' closing plane across the cylinder's axis.
TWIST_A = math.pi / 4
TWIST_B = -math.pi / 4
ACROSS = 0.0
ROT_HALF_WIDTH = math.radians(20.0)
#: The six MPs out of ``home``.
APPROACH_MPS = ("top", "bottom", "power_a", "power_b", "pinch_a", "pinch_b")
#: The cylinder has sunk this far in the hand [m]: the person feels the slip.
SLIP_FELT = 0.015


def approach_mp(length: float, pose: str, rotation: float) -> str:
    """The MP a person chooses for a cylinder (the paper's task rule)."""
    if pose == "standing":
        return "top"
    if pose == "upside_down":
        return "bottom"
    side = "a" if rotation < 0.0 else "b"
    kind = "pinch" if abs(length - 0.16) < 1e-6 else "power"
    return f"{kind}_{side}"


def slipping(world: Any, ref: list[float]) -> bool:
    """Whether the cylinder sinks in the hand: its height below the tool's grew by more than
    :data:`SLIP_FELT` since the first call (``ref`` holds that first offset; pass ``[]``)."""
    scene = world.scene
    tool = world.tool_pose()[:3, 3]
    off = float(tool[2] - world.data.xpos[scene._bid][2])
    if not ref:
        ref.append(off)
        return False
    return off - ref[0] > SLIP_FELT


@dataclass(frozen=True)
class CylinderTask(HumanTask):
    """A :class:`HumanTask` whose steps may repeat an MP (step ``name#k`` marks MP ``name``).

    ``names`` are the distinct MPs in their first order (what the teach library must list);
    ``leave_if`` maps a step name to ``f(world) -> bool``: the step is left at once when it
    holds (the person feels a slip); a step in ``until_contact`` is reached where the tool
    stops (< 5 mm/s for 0.3 s, after half its path: the hand rests on the cylinder), and
    is pushed gently (at most :data:`TOP_FORCE`) only once the tool is below
    ``gentle_below`` [m] (just above the cylinder's top): above it the person steers with
    full force, so the palm arrives centred over the cylinder. ``approach`` is the MP
    chosen for the cylinder.
    """

    leave_if: tuple[tuple[str, Callable[[Any], bool]], ...] = ()
    until_contact: tuple[str, ...] = ()
    approach: str = ""
    gentle_below: float = math.inf

    @property
    def names(self) -> list[str]:
        out: list[str] = []
        for s in self.steps:
            m = mp_of(s.name)
            if m not in out:
                out.append(m)
        return out

    @property
    def marks(self) -> list[str]:
        """The MP of every step, in order (repeats included)."""
        return [mp_of(s.name) for s in self.steps]


def mp_of(step_name: str) -> str:
    """``"lift#2"`` -> ``"lift"``."""
    return step_name.split("#", 1)[0]


class CylinderHuman(VirtualHuman):
    """:class:`VirtualHuman` that marks ``name#k`` steps as MP ``name`` and leaves a step at
    once when its ``leave_if`` condition holds (the slip)."""

    def __init__(self, world: Any, task: CylinderTask, **kw: Any) -> None:
        super().__init__(world, task, **kw)
        self._leave = dict(task.leave_if)
        self._contact = set(task.until_contact)
        self._still_since = math.nan
        self._slip_now = False
        self.slips_felt = 0

    def _enter_step(self, k: int, t: float) -> None:
        # a retry (``home#k``) follows only a felt slip; a lift that went up with the
        # cylinder ends the demonstration
        if "#" in self.task.steps[k].name and mp_of(self.task.steps[k].name) == "home" \
                and not self._slip_now:
            self._end_demo(t)
            return
        self._slip_now = False
        super()._enter_step(k, t)

    def _begin_move(self, t: float) -> None:
        super()._begin_move(t)
        k = self._k
        if self.task.steps[k].name in self._contact:
            # lowering onto the cylinder starts at rest over it (a straight line down), not
            # swinging on from the previous move: the palm lands centred on the top
            self._plan(t, self._goals[k], self._twists[k], from_here=True, first=True)

    def _press(self, t: float, cmd: dict) -> bool:
        if cmd.get("cmd") == "mark":
            cmd = {**cmd, "mp": mp_of(str(cmd["mp"]))}
        return super()._press(t, cmd)

    def _move_logic(self, t: float, x0: float, x1: float, x2: float, tau: float) -> None:
        k = self._k
        cond = self._leave.get(self.task.steps[k].name)
        if cond is not None and k + 1 < len(self.task.steps) and cond(self.world):
            self.slips_felt += 1
            self._slip_now = True
            self._logs[-1].timeouts.append(f"{self.task.steps[k].name}:slip")
            self._enter_step(k + 1, t)
            return
        if self.task.steps[k].name in self._contact:
            # full force to steer over the cylinder, a gentle push once just above its top
            gentle = x2 < self.task.gentle_below
            self._fmax_now = min(self.fmax, TOP_FORCE) if gentle else self.fmax
        if self.task.steps[k].name in self._contact and tau >= 0.5:
            # pushing down onto the cylinder: reached where the hand stops on it
            if self._speed < 0.005:
                if self._still_since != self._still_since:
                    self._still_since = t
                elif t - self._still_since >= 0.3:
                    self._still_since = math.nan
                    self._enter_step(k + 1, t)
                    return
            else:
                self._still_since = math.nan
        super()._move_logic(t, x0, x1, x2, tau)


def _approach_step(name: str, position: tuple[float, float], length: float, rotation: float,
                   noise: float) -> HumanStep:
    x, y = position
    if name == "top":
        return HumanStep(name, (x, y, TOP_Z), twist=0.0, early=False, noise=noise)
    if name == "bottom":
        return HumanStep(name, (x, y, TOP_Z), twist=math.pi / 2, early=False, noise=noise)
    z = PINCH_Z if name.startswith("pinch") else POWER_Z
    tw = (TWIST_A if name.endswith("_a") else TWIST_B) + ACROSS
    return HumanStep(name, (x, y, z), twist=tw, early=False, noise=noise)


def cylinder_task(scene: Any, *, slip: bool = False, goal_noise: float = 0.01,
                  grasp_noise: float = 0.003, hand_delay: float = 0.8,
                  speed: float = 0.15) -> CylinderTask:
    """The person's demonstration for the scene's cylinder (``scene.length``, ``pose``,
    ``rotation`` after the world is built).

    Parameters
    ----------
    scene : sim_bus.physics.scenes.cylinders.CylinderScene
    slip : bool
        The experiment makes the cylinder slip during the first lift: the person feels it,
        goes ``home`` and demonstrates the grasp again (``home, A, close, lift, home#2, A#2,
        close#2, lift#2``).
    goal_noise, grasp_noise : float
        Goal perturbation std of the free moves / the grasp approaches [m].
    hand_delay : float
        Seconds between the ``close`` mark and the hand key.
    speed : float
        Mean tool speed [m/s].
    """
    length, pose, rot = float(scene.length), str(scene.pose), float(scene.rotation)
    if pose == "lying" and abs(abs(rot) - math.pi / 4) > ROT_HALF_WIDTH + 1e-9:
        raise ConfigurationError(
            f"a lying cylinder's rotation must be within {math.degrees(ROT_HALF_WIDTH):.0f}° "
            f"of ±45° (one of the two wrist angles), got {math.degrees(rot):.1f}°")
    pos = tuple(float(v) for v in scene.options["position"])
    name = approach_mp(length, pose, rot)
    ap = _approach_step(name, pos, length, rot, grasp_noise)

    def round_(suffix: str) -> list[HumanStep]:
        a = HumanStep(ap.name + suffix, ap.goal, twist=ap.twist, early=False, noise=ap.noise,
                      max_force=ap.max_force)
        hold = ap.goal
        if name in ("top", "bottom"):  # where the palm rests on its upper end
            hold = (ap.goal[0], ap.goal[1], max(TOP_Z, length + 0.005 + PALM_DEPTH))
        close = HumanStep("close" + suffix, hold, twist=ap.twist, hand="close",
                          wait="closed", early=False, noise=0.0, hand_delay=hand_delay,
                          max_force=TOP_FORCE)
        lift = HumanStep("lift" + suffix, (pos[0], pos[1], LIFT_Z), twist=ap.twist,
                         early=False)
        return [a, close, lift]

    home = HumanStep("home", HOME, hand="open", wait="open", early=False, noise=grasp_noise)
    steps = [home, *round_("")]
    leave: list[tuple[str, Callable[[Any], bool]]] = []
    if slip:
        ref: list[float] = []
        leave.append(("lift", lambda w: slipping(w, ref)))
        steps += [HumanStep("home#2", HOME, hand="open", wait="open", early=False,
                            noise=grasp_noise), *round_("#2")]
    contact = tuple(s.name for s in steps if mp_of(s.name) in ("top", "bottom"))
    return CylinderTask(tuple(steps), start=START, demonstrations=1, goal_noise=goal_noise,
                        speed=speed, press_at=0.85, leave_if=tuple(leave), approach=name,
                        until_contact=contact,
                        gentle_below=length + 0.005 + PALM_DEPTH + GENTLE_ABOVE)


def true_goals(task: CylinderTask) -> dict[str, np.ndarray]:
    """MP -> its unperturbed tool goal (first occurrence)."""
    out: dict[str, np.ndarray] = {}
    for s in task.steps:
        out.setdefault(mp_of(s.name), np.array(s.goal))
    return out

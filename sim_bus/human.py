"""The virtual human who teaches by pushing the arm: a hand on the tool, inside the physics.

On the real robot a person pushes the gravity-compensated arm and presses keys at every MP
switch (paper §"Setting"). Here the person is part of the world: a :class:`VirtualHuman`
is a step hook of the :class:`~sim_bus.physics.World` (:meth:`World.add_step_hook`) that,
after every physics step,

* pulls the tool frame (``config.TOOL_FRAME``, the palm's base) with a **spring-damper
  wrench** (MuJoCo ``xfrc_applied``) toward a target that follows a scripted path: a
  quintic (minimum-jerk) path from where the target was — position *and* velocity, so an
  early switch does not jerk — to the (perturbed) goal of the active step, at a human speed
  (``speed``, mean 0.15 m/s by default: peak ≈ 0.28 m/s);
* turns it with a **rotational spring-damper** toward a target orientation: the task's
  reference orientation twisted about the tool axis (z) by the step's ``twist``; the tool
  axis itself is held (a person keeps the hand upright);
* steadies the **elbow** with a second, light hand, as people steady a 7-DOF arm: pushed
  only at the tool, the arm drifts in its null space (the elbow swivels about the
  shoulder-wrist line) until a wrist joint hits its stop (J5 at 1.24 rad was measured) and
  the tool can no longer be turned. The elbow hand pushes the elbow along its swivel circle
  only (tangent to it, so it does not fight the tool hand) toward the swivel angle the arm
  had when the human took hold of it (:meth:`attach`): ``elbow_stiffness`` [N/rad of swivel],
  ``elbow_damping`` [N·s/m along the tangent]; ``elbow_stiffness = 0`` turns it off;
* presses the teach session's keys through ``press(cmd) -> reply`` (the teach socket's
  JSON objects: ``start``, ``mark``, ``hand``, ``stop``).

Force limits like a person's: at most ``max_force`` (40 N) and ``max_torque`` (5 N·m) on the
tool, ``elbow_max_force`` (10 N) on the elbow. Gains: 4000 N/m and 120 N·s/m (relative to
the target's velocity), 60 N·m/rad and 2 N·m·s/rad: against the arm's viscous friction in
gravity compensation (≈ 12 N at 0.2 m/s) the tool tracks its target within 1.1 mm (median)
/ 2.5 mm (max) and tilts < 0.03 rad in the pick_place task (a softer 1500 N/m lagged 11 mm).
Without the elbow hand J5 drifted to -1.61 rad in a turning task (limit -4.76 .. 1.24;
with it -0.97).

The human sees the world's ground truth (it *is* the world): the tool pose, the fingers,
the object. It never imports the driver's control code; it knows nothing of the driver.

Threading and cost: the hook runs in the thread that steps the world — in lockstep with the
in-process ``sim:`` channel that is the driver's control thread, inside a GET P — so
``press`` is called there too and must not wait for the control loop (queue the command and
reply at once), or construct with ``deferred_press=True`` and call :meth:`pump` from the
control loop (e.g. its ``on_tick``). Per step the human costs ≈ 13 µs (scalar Python on
views of the world's MjData rows and preallocated buffers; ``tools/bench/human.py``); it
allocates only at phase changes (a press, a new segment).

Randomness: one ``numpy.random.Generator(seed)``; per demonstration each step's goal is
perturbed by ``N(0, σ² I)`` (σ = the step's ``noise`` or the task's ``goal_noise``) and
every activation of a step that may switch early draws ``f ~ U(switch_range)``: the human
presses the next mark once the tool has covered the fraction ``f`` of the way from where the
step began to its goal. Deterministic in lockstep for a seed.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from wamctl.errors import ConfigurationError
from wamctl.models import config as C

__all__ = [
    "PALM_DOWN",
    "REST_POSTURE",
    "HumanStep",
    "HumanTask",
    "VirtualHuman",
    "pick_place_task",
    "tool_ik",
]

#: Tool orientation "palm down": tool z along world -z, tool x along world -x (what the arm
#: has with J1 = J3 = J5 = J7 = 0 and the pitch joints summing to π: mid-range wrist joints).
PALM_DOWN = ((-1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, -1.0))
#: A rest posture for :func:`tool_ik` (elbow up, wrist mid-range, palm down).
REST_POSTURE = (0.0, 0.6, 0.0, 2.0, 0.0, 0.54, 0.0)

_HAND_ACTIONS = ("close", "open", "spread")
_WAITS = ("closed", "open")
#: Elbow, shoulder centre (J1-J3 axes meet) and wrist centre (J5-J7 axes meet) bodies.
ELBOW_BODY = "wam_link4"
SHOULDER_BODY = "wam_link1"
WRIST_BODY = "wam_link6"


def _rot(R: Any) -> np.ndarray:
    R = np.array(R, dtype=float).reshape(3, 3)
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise ConfigurationError("orientation must be a rotation matrix (3, 3)")
    return R


def _quat(R: np.ndarray) -> np.ndarray:
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
    return q


def _twisted(q_ref: np.ndarray, angle: float) -> np.ndarray:
    """``q_ref`` turned by ``angle`` about its own z axis."""
    qz = np.array([math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2)])
    out = np.empty(4)
    mujoco.mju_mulQuat(out, q_ref, qz)
    return out


@dataclass(frozen=True)
class HumanStep:
    """One movement primitive as the human demonstrates it.

    Parameters
    ----------
    name : str
        The MP name pressed with ``{"cmd": "mark", "mp": name}``.
    goal : array_like, shape (3,)
        True tool-position goal, world (= robot base) frame [m].
    twist : float
        Tool orientation at the goal: the task's reference orientation turned by this angle
        about the tool axis [rad].
    hand : {"close", "open", "spread"} or None
        Hand key pressed after the mark (``hand_delay`` seconds later).
        Hand key pressed right after the mark.
    wait : {"closed", "open"} or callable or None
        Hold still after the presses until this holds (ground truth): ``"closed"`` = the
        fingers have stopped closing (stalled on the object or at the stop), ``"open"`` =
        all inner joints below 0.1 rad; a callable is ``f(world) -> bool``.
    noise : float, optional
        Goal perturbation std [m] (default: the task's ``goal_noise``).
    early : bool
        May switch to the next step early (at ``f ~ U(switch_range)`` of the way). False:
        the human reaches the goal (``tolerance``) first (e.g. before a grasp). The last
        step never switches early (it is held ``final_hold`` s within ``tolerance``).
    switch_range : (float, float), optional
        Default: the task's.
    max_force : float, optional
        Force limit of the tool hand during this step [N] (default: the human's
        ``max_force``): a gentle push, e.g. to set an object down on the table. A step that is
        reached (not switched early) also counts as reached when the tool has stopped
        (< 5 mm/s for 0.2 s) within ``3 * tolerance`` of the goal once the path is done -- the
        hand felt the object touch down.
    """

    name: str
    goal: Any
    twist: float = 0.0
    hand: str | None = None
    wait: str | Callable[[Any], bool] | None = None
    noise: float | None = None
    early: bool = True
    hand_delay: float = 0.0
    switch_range: tuple[float, float] | None = None
    max_force: float | None = None

    def __post_init__(self) -> None:
        if self.max_force is not None and not self.max_force > 0:
            raise ConfigurationError(f"step {self.name!r}: max_force must be > 0")
        g = np.array(self.goal, dtype=float).reshape(3)
        g.setflags(write=False)
        object.__setattr__(self, "goal", g)
        if not self.name:
            raise ConfigurationError("a human step needs a name")
        if self.hand not in (None, *_HAND_ACTIONS):
            raise ConfigurationError(
                f"step {self.name!r}: hand must be one of {_HAND_ACTIONS} or None")
        if not (self.wait is None or callable(self.wait) or self.wait in _WAITS):
            raise ConfigurationError(
                f"step {self.name!r}: wait must be one of {_WAITS}, a callable or None")
        if self.noise is not None and self.noise < 0:
            raise ConfigurationError(f"step {self.name!r}: noise must be >= 0")
        if self.switch_range is not None:
            _check_range(self.switch_range)


def _check_range(r: tuple[float, float]) -> None:
    lo, hi = r
    if not 0.0 < lo <= hi < 1.0:
        raise ConfigurationError(f"switch_range must satisfy 0 < lo <= hi < 1, got {r}")


@dataclass(frozen=True)
class HumanTask:
    """What the human demonstrates, and how many times.

    Parameters
    ----------
    steps : sequence of HumanStep
    start : array_like, shape (3,)
        Tool position every demonstration starts from [m].
    orientation : array_like, shape (3, 3)
        Reference tool orientation (world <- tool); steps twist it about the tool axis.
    demonstrations : int
    goal_noise : float
        Default per-step goal std [m].
    twist_noise : float
        Std of the per-demonstration twist perturbation [rad].
    switch_range : (float, float)
        Default fraction range of the early switches (paper: 60-95 %).
    speed : float
        Mean tool speed of a segment [m/s] (min-jerk peak = 1.875x).
    turn_speed : float
        Mean twist rate [rad/s].
    tolerance : float
        Goal reached [m] (last step, non-early steps, the start).
    angle_tolerance : float
        ... and the orientation within this [rad].
    final_hold : float
        Seconds the last step is held within ``tolerance`` before ``stop``.
    settle : float
        Seconds at the start (within ``tolerance``) before ``start`` is pressed.
    step_timeout : float
        Seconds a step may take beyond its path's duration (then it is left, and logged).
    put_back : callable, optional
        ``f(world)``: put the object back between demonstrations (ground truth).
    open_between : bool
        Press hand ``open`` between demonstrations (after putting the object back).
    press_at : float
        A step that is reached (not switched early) is left once the tool is within
        ``tolerance`` and this fraction of its path's time has passed: 1.0 waits for the
        path to end; a person presses the next key as the hand arrives (e.g. 0.85), not
        after it has stopped, so the key does not come after a still pause.
    """

    steps: tuple[HumanStep, ...]
    start: Any
    orientation: Any = PALM_DOWN
    demonstrations: int = 1
    goal_noise: float = 0.01
    twist_noise: float = 0.0
    switch_range: tuple[float, float] = (0.60, 0.95)
    speed: float = 0.15
    turn_speed: float = 0.6
    tolerance: float = 0.01
    angle_tolerance: float = 0.05
    final_hold: float = 0.3
    settle: float = 0.3
    step_timeout: float = 6.0
    put_back: Callable[[Any], None] | None = None
    open_between: bool = True
    press_at: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "steps", tuple(self.steps))
        if not self.steps:
            raise ConfigurationError("a human task needs at least one step")
        names = [s.name for s in self.steps]
        if len(set(names)) != len(names):
            raise ConfigurationError(f"step names must be unique, got {names}")
        s = np.array(self.start, dtype=float).reshape(3)
        s.setflags(write=False)
        object.__setattr__(self, "start", s)
        R = _rot(self.orientation)
        R.setflags(write=False)
        object.__setattr__(self, "orientation", R)
        _check_range(self.switch_range)
        if self.demonstrations < 1:
            raise ConfigurationError("demonstrations must be >= 1")
        for name in ("goal_noise", "twist_noise"):
            if getattr(self, name) < 0:
                raise ConfigurationError(f"{name} must be >= 0")
        for name in ("speed", "turn_speed", "tolerance", "angle_tolerance"):
            if not getattr(self, name) > 0:
                raise ConfigurationError(f"{name} must be > 0")

    @property
    def names(self) -> list[str]:
        """The MP names, in order."""
        return [s.name for s in self.steps]

    def true_goals(self) -> dict[str, np.ndarray]:
        """name -> the unperturbed goal, shape (3,)."""
        return {s.name: np.array(s.goal) for s in self.steps}


# --------------------------------------------------------------------------- the task


#: Palm height above the cube's centre for the BH8-280 pinch (fingertips at mid-height).
GRASP_HEIGHT = 0.175
#: Clearance of the approach and carry heights above the grasp height [m].
APPROACH_HEIGHT = 0.12
#: ``place_B`` aims this far below the grasp height [m], pushing with at most PLACE_FORCE [N]:
#: the cube is set down on the table before the hand opens. (Opened in the air, the fingertip
#: hooks under the cube drag it 10-15 cm across the table; pressed down with the full 40 N, the
#: opening fingers fling it.)
PLACE_DEPTH = 0.01
PLACE_FORCE = 10.0


def pick_place_task(scene: Any, *, demonstrations: int = 5, start=(0.45, 0.0, 0.45),
                    goal_noise: float = 0.01, grasp_noise: float = 0.004,
                    switch_range=(0.60, 0.95), speed: float = 0.15,
                    grasp_height: float = GRASP_HEIGHT, place_depth: float = PLACE_DEPTH,
                    place_force: float = PLACE_FORCE) -> HumanTask:
    """The pick and place of the ``pick_place`` scene, in five MPs, palm down.

    ========== ======================================= ======= ======= =====
    MP         goal (tool position)                    hand    wait    early
    ========== ======================================= ======= ======= =====
    reach_A    above A: (ax, ay, zc + 0.175 + 0.12)    -       -       yes
    descend_A  at A:    (ax, ay, zc + 0.175)           -       -       no
    carry_B    above B: (bx, by, zc + 0.175 + 0.12)    close   closed  yes
    place_B    at B:    (bx, by, zc + 0.175 - 0.01)    -       -       no (*)
    retreat    above B: (bx, by, zc + 0.175 + 0.12)    open    open    last
    ========== ======================================= ======= ======= =====

    ``zc`` = the cube's centre height (half its edge). (*) ``place_B`` is pushed with at most
    10 N and is reached when the cube touches down (the tool stops). The grasp-critical steps
    (``descend_A``, ``place_B``) are reached, not switched early, and perturbed by the
    smaller ``grasp_noise`` (a person aligns the hand on the object); the others by
    ``goal_noise``. Between demonstrations the cube is put back at A and the hand opened.

    Parameters
    ----------
    scene : sim_bus.physics.scenes.pick_place.PickPlaceScene
        ``world.scene`` of a ``pick_place`` world (its cube start, size and place B).
    demonstrations : int
    start : array_like, shape (3,)
    goal_noise, grasp_noise : float
        [m]
    switch_range : (float, float)
    speed : float
        Mean tool speed [m/s].
    grasp_height : float
        Palm above the cube's centre at the grasp [m].
    place_depth, place_force : float
        ``place_B`` aims this far below the grasp height [m] with at most this force [N]: the
        human sets the cube down on the table (it sits ~2 cm higher in the closed hand than
        where it was picked) and feels it touch down (the step is reached when the tool
        stops), then holds still and opens the hand.

    Returns
    -------
    HumanTask
    """
    a = np.asarray(scene.start, dtype=float)
    zc = float(scene.options["size"]) / 2
    bx, by = (float(v) for v in scene.options["place_b"])
    zg = zc + grasp_height
    zu = zg + APPROACH_HEIGHT
    steps = (
        HumanStep("reach_A", (a[0], a[1], zu)),
        HumanStep("descend_A", (a[0], a[1], zg), noise=grasp_noise, early=False),
        HumanStep("carry_B", (bx, by, zu), hand="close", wait="closed"),
        HumanStep("place_B", (bx, by, zg - place_depth), noise=grasp_noise, early=False,
                  max_force=place_force),
        HumanStep("retreat", (bx, by, zu), hand="open", wait="open"),
    )
    return HumanTask(steps, start=start, demonstrations=demonstrations, goal_noise=goal_noise,
                     switch_range=switch_range, speed=speed, put_back=scene.put_back)


# --------------------------------------------------------------------------- IK helper


def tool_ik(world: Any, position: Any, orientation: Any = PALM_DOWN, q0: Any = None, *,
            iterations: int = 300, tol: float = 1e-8) -> np.ndarray:
    """Joint angles that put the tool frame at a pose (damped least squares, MuJoCo model).

    Works on a scratch ``MjData``: the world is not changed. For placing the arm at a task's
    start before a run (``world.set_arm_joint_positions(tool_ik(...))``).

    Parameters
    ----------
    world : World
    position : array_like, shape (3,)
    orientation : array_like, shape (3, 3)
    q0 : array_like, shape (7,), optional
        Initial guess and rest posture: the null-space of the 6-D task is pulled toward it
        (default :data:`REST_POSTURE`), so the solution stays near it (mid-range joints).
    iterations : int
    tol : float
        On the 6-D error norm.

    Returns
    -------
    ndarray, shape (7,)

    Raises
    ------
    ConfigurationError
        The pose was not reached (out of reach or joint limits): error > 1 mm / 1 mrad.
    """
    m = world.model
    d = mujoco.MjData(m)
    d.qpos[:] = world.data.qpos
    qadr = np.asarray(m.jnt_qposadr[[m.joint(n).id for n in C.ARM_JOINT_NAMES]])
    vadr = np.asarray(m.jnt_dofadr[[m.joint(n).id for n in C.ARM_JOINT_NAMES]])
    bid = m.body(C.TOOL_FRAME).id
    lim = np.asarray(C.JOINT_LIMITS)
    p_goal = np.asarray(position, dtype=float).reshape(3)
    q_goal = _quat(_rot(orientation))
    q = np.array(REST_POSTURE if q0 is None else q0, dtype=float)
    q_rest = q.copy()
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    e = np.zeros(6)
    cur, er = np.empty(4), np.empty(3)
    for it in range(iterations):
        d.qpos[qadr] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        e[:3] = p_goal - d.xpos[bid]
        cur[:] = d.xquat[bid]
        mujoco.mju_subQuat(er, q_goal, cur)  # cur * quat(er) = goal, er in the tool frame
        e[3:] = d.xmat[bid].reshape(3, 3) @ er
        if float(e @ e) < tol * tol and it > 20:
            break
        mujoco.mj_jacBody(m, d, jp, jr, bid)
        J = np.vstack([jp[:, vadr], jr[:, vadr]])
        Jp = J.T @ np.linalg.inv(J @ J.T + 1e-4 * np.eye(6))
        dq = Jp @ e + 0.2 * (np.eye(7) - Jp @ J) @ (q_rest - q)
        q = np.clip(q + dq, lim[:, 0] + 1e-3, lim[:, 1] - 1e-3)
    if np.linalg.norm(e[:3]) > 1e-3 or np.linalg.norm(e[3:]) > 1e-3:
        raise ConfigurationError(
            f"tool_ik: pose not reached (position error {np.linalg.norm(e[:3]):.4f} m, "
            f"orientation error {np.linalg.norm(e[3:]):.4f} rad)")
    return q


# --------------------------------------------------------------------------- the human


@dataclass
class _Segment:
    """A quintic path of the target from (p0, v0) to p1 over T seconds, and a min-jerk
    turn from q0 to q1."""

    t0: float
    T: float
    p0: tuple[float, float, float]
    c1: tuple[float, float, float]
    c3: tuple[float, float, float]
    c4: tuple[float, float, float]
    c5: tuple[float, float, float]
    q0: np.ndarray
    w_local: np.ndarray  # rotation vector q0 -> q1 in q0's frame
    w_world: tuple[float, float, float]  # the same axis*angle in the world frame
    p1: tuple[float, float, float]


@dataclass
class _DemoLog:
    goals: dict[str, np.ndarray] = field(default_factory=dict)
    twists: dict[str, float] = field(default_factory=dict)
    switch_fractions: list[float] = field(default_factory=list)
    reached_fractions: list[float] = field(default_factory=list)
    t_start: float = math.nan
    t_stop: float = math.nan
    timeouts: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return {"goals": {k: v.copy() for k, v in self.goals.items()},
                "twists": dict(self.twists),
                "switch_fractions": list(self.switch_fractions),
                "reached_fractions": list(self.reached_fractions),
                "t_start": self.t_start, "t_stop": self.t_stop,
                "timeouts": list(self.timeouts)}


class VirtualHuman:
    """A person who pushes the tool along a :class:`HumanTask` and presses the teach keys.

    Parameters
    ----------
    world : sim_bus.physics.World
        The world (e.g. ``SimServer.world``); attach while nothing steps it, or hold the
        server's lock.
    task : HumanTask
    press : callable
        ``press(cmd: dict) -> dict`` with the teach socket's commands; the reply's ``"ok"``
        says whether it was accepted. Called from the stepping thread (see the module
        docstring) unless ``deferred_press``.
    seed : int
        Seeds every random draw of the human.
    stiffness, damping : float
        Tool spring [N/m] and damper [N·s/m] (relative to the target's velocity).
    max_force : float
        Force limit on the tool [N].
    rot_stiffness, rot_damping, max_torque : float
        Rotational spring [N·m/rad], damper [N·m·s/rad], torque limit [N·m].
    elbow_stiffness, elbow_damping, elbow_max_force : float
        The steadying hand on the elbow: [N/rad of swivel], [N·s/m], [N]; stiffness 0 = no
        elbow hand.
    elbow_swivel : float, optional
        Swivel angle the elbow hand holds [rad] (0 = the elbow in the vertical plane through
        the shoulder-wrist line, above it); default: the arm's at :meth:`attach`.
    start_retries : int
        Times a refused ``start`` is pressed again (0.5 s apart) before going on.
    deferred_press : bool
        Queue the presses; :meth:`pump` delivers them (call it from the control loop).
    release_when_done : bool
        Let go of the arm (zero wrench) after the last demonstration; else keep holding it
        at the last goal.

    Attributes
    ----------
    done : bool
    demonstrations_done : int
    phase : str
        ``"idle"`` (not attached), ``"to_start"``, ``"starting"``, ``"wait"``, ``"move"``,
        ``"hold"``, ``"put_back"``, ``"done"``.
    step_name : str or None
        The active step.
    presses : list of (float, dict, dict)
        ``(sim_time, cmd, reply)`` for every press (reply ``{}`` while deferred).
    refusals : list of (float, dict, dict)
        The presses whose reply was not ``ok``.
    """

    def __init__(self, world: Any, task: HumanTask, *, press: Callable[[dict], dict],
                 seed: int = 0, stiffness: float = 4000.0, damping: float = 120.0,
                 max_force: float = 40.0, rot_stiffness: float = 60.0,
                 rot_damping: float = 2.0, max_torque: float = 5.0,
                 elbow_stiffness: float = 40.0, elbow_damping: float = 10.0,
                 elbow_max_force: float = 10.0, elbow_swivel: float | None = None,
                 start_retries: int = 20,
                 deferred_press: bool = False, release_when_done: bool = False) -> None:
        if not callable(press):
            raise ConfigurationError("press must be callable: press(cmd) -> reply")
        for name, v in (("stiffness", stiffness), ("damping", damping),
                        ("max_force", max_force), ("rot_stiffness", rot_stiffness),
                        ("rot_damping", rot_damping), ("max_torque", max_torque),
                        ("elbow_stiffness", elbow_stiffness), ("elbow_damping", elbow_damping),
                        ("elbow_max_force", elbow_max_force)):
            if not (v >= 0 and math.isfinite(v)):
                raise ConfigurationError(f"{name} must be finite and >= 0, got {v}")
        self.world = world
        self.task = task
        self.press_fn = press
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self.k, self.d, self.fmax = float(stiffness), float(damping), float(max_force)
        self.kr, self.dr, self.tmax = float(rot_stiffness), float(rot_damping), float(max_torque)
        self.ke, self.de = float(elbow_stiffness), float(elbow_damping)
        self.femax = float(elbow_max_force)
        self.start_retries = int(start_retries)
        self.deferred_press = bool(deferred_press)
        self.release_when_done = bool(release_when_done)

        self._tool = world.body_id(C.TOOL_FRAME)
        self._elbow = world.body_id(ELBOW_BODY)
        self._shoulder = world.body_id(SHOULDER_BODY)
        self._wrist = world.body_id(WRIST_BODY)
        self.elbow_swivel = None if elbow_swivel is None else float(elbow_swivel)
        # per-step reads/writes go through views of the world's MjData rows (taken once;
        # the public getters cost µs each): positions, orientations, COMs, applied wrenches
        d = world.data
        self._m, self._d = world.model, d
        self._xp_tool, self._xm_tool = d.xpos[self._tool], d.xmat[self._tool]
        self._xq_tool, self._xi_tool = d.xquat[self._tool], d.xipos[self._tool]
        self._xp_sh, self._xp_wr = d.xpos[self._shoulder], d.xpos[self._wrist]
        self._xp_el, self._xi_el = d.xpos[self._elbow], d.xipos[self._elbow]
        self._xf_tool, self._xf_el = d.xfrc_applied[self._tool], d.xfrc_applied[self._elbow]
        self._objvel = mujoco.mj_objectVelocity
        self._body = mujoco.mjtObj.mjOBJ_BODY
        self._q_ref = _quat(task.orientation)
        self._T = np.eye(4)
        self._v = np.zeros(6)
        self._ve = np.zeros(6)
        self._w = np.zeros(6)
        self._we = np.zeros(6)
        self._zero6 = np.zeros(6)
        self._quat = np.empty(4)
        self._qt = np.empty(4)
        self._err = np.empty(3)
        self._fingers = np.zeros(3)
        self._fingers_v = np.zeros(3)

        self.done = False
        self.demonstrations_done = 0
        self.phase = "idle"
        self.step_name: str | None = None
        self.presses: list[tuple[float, dict, dict]] = []
        self.refusals: list[tuple[float, dict, dict]] = []
        self._pending: list[tuple[float, dict]] = []
        self._logs: list[_DemoLog] = []
        self._attached = False
        self._seg: _Segment | None = None
        self._k = -1
        self._goals: list[np.ndarray] = []
        self._twists: list[float] = []
        self._twist_now = 0.0
        self._tp = [0.0, 0.0, 0.0]  # target position / velocity (last evaluation)
        self._tv = [0.0, 0.0, 0.0]
        self._timer = math.nan  # phase-specific time mark
        self._hand_due = math.nan  # a hand key to press later in this step (hand_delay)
        self._since = math.nan  # "condition holds since"
        self._x0 = np.zeros(3)
        self._e0 = 1.0
        self._f = 1.0
        self._t_step = 0.0
        self._tries = 0
        self._ang_err = 0.0
        self._fmax_now = self.fmax
        self._speed = 0.0
        self._still = math.nan

    # ------------------------------------------------------------------ public API
    def attach(self) -> VirtualHuman:
        """Start: add the step hook; the first thing the human does is go to the start."""
        if self._attached:
            raise ConfigurationError("this VirtualHuman is already attached")
        if self.elbow_swivel is None:
            self.elbow_swivel = self.swivel()
        self.world.add_step_hook(self._on_step)
        self._attached = True
        if self.phase == "idle":
            self._begin_to_start(self.world.time, first=True)
        return self

    def detach(self) -> None:
        """Let go of the arm (zero wrenches) and remove the step hook."""
        if not self._attached:
            return
        self.world.remove_step_hook(self._on_step)
        self._attached = False
        self.world.apply_external_wrench(self._tool, self._zero6)
        self.world.apply_external_wrench(self._elbow, self._zero6)

    def swivel(self) -> float:
        """The elbow's swivel angle now [rad] (see ``elbow_swivel``)."""
        return self._swivel_geometry()[0]

    def _swivel_geometry(self) -> tuple[float, float, float, float]:
        """(swivel angle, tangent x, y, z at the elbow) from the last forward pass."""
        sx, sy, sz = self._xp_sh.tolist()
        wx, wy, wz = self._xp_wr.tolist()
        ex, ey, ez = self._xp_el.tolist()
        ux, uy, uz = wx - sx, wy - sy, wz - sz
        n = math.sqrt(ux * ux + uy * uy + uz * uz) or 1.0
        ux, uy, uz = ux / n, uy / n, uz / n
        ex, ey, ez = ex - sx, ey - sy, ez - sz
        d = ex * ux + ey * uy + ez * uz
        rx, ry, rz = ex - d * ux, ey - d * uy, ez - d * uz  # elbow off the line
        # reference: world up, projected off the line
        ax, ay, az = -uz * ux, -uz * uy, 1.0 - uz * uz
        # tangent of increasing swivel: u x r
        tx, ty, tz = uy * rz - uz * ry, uz * rx - ux * rz, ux * ry - uy * rx
        cos_ = rx * ax + ry * ay + rz * az
        sin_ = tx * ax + ty * ay + tz * az
        phi = -math.atan2(sin_, cos_)  # angle from the reference to r about u
        tn = math.sqrt(tx * tx + ty * ty + tz * tz) or 1.0
        return phi, tx / tn, ty / tn, tz / tn

    @property
    def attached(self) -> bool:
        return self._attached

    def true_goals(self) -> dict[str, np.ndarray]:
        """name -> the unperturbed goal of each step, shape (3,)."""
        return self.task.true_goals()

    @property
    def log(self) -> list[dict[str, Any]]:
        """Per demonstration (started so far): ``goals`` (name -> perturbed goal (3,)),
        ``twists``, ``switch_fractions`` (the drawn f of each early switch, in order),
        ``reached_fractions`` (the fraction of the way actually covered at each switch),
        ``t_start`` / ``t_stop`` (sim time of the start / stop presses), ``timeouts``."""
        return [g.as_dict() for g in self._logs]

    def target(self) -> np.ndarray:
        """The hand's current target position [m], shape (3,)."""
        return np.array(self._tp)

    def pump(self) -> int:
        """Deliver queued presses (``deferred_press``); returns how many. Call it from the
        thread that owns the teach session (e.g. the control loop's ``on_tick``)."""
        n = 0
        while self._pending:
            t, cmd = self._pending.pop(0)
            self._deliver(t, cmd)
            n += 1
        return n

    # ------------------------------------------------------------------ presses
    def _press(self, t: float, cmd: dict) -> bool:
        if self.deferred_press:
            self._pending.append((t, cmd))
            return True
        return self._deliver(t, cmd)

    def _deliver(self, t: float, cmd: dict) -> bool:
        reply = self.press_fn(dict(cmd))
        if not isinstance(reply, dict):
            reply = {"ok": False, "error": f"press returned {type(reply).__name__}"}
        self.presses.append((t, dict(cmd), dict(reply)))
        ok = bool(reply.get("ok", False))
        if not ok:
            self.refusals.append((t, dict(cmd), dict(reply)))
        return ok

    # ------------------------------------------------------------------ segments
    def _plan(self, t: float, p1: Any, twist: float, *, from_here: bool = False,
              first: bool = False) -> None:
        """A new target segment from the target's (or, ``from_here``, the tool's) state."""
        w = self.world
        if from_here:
            w.tool_pose(out=self._T)
            p0 = self._T[:3, 3].copy()
            v0 = np.zeros(3)
            q0 = np.array(w.data.xquat[self._tool])
        else:
            p0, v0 = np.array(self._tp), np.array(self._tv)
            q0 = self._seg_quat(t) if self._seg is not None else np.array(
                w.data.xquat[self._tool])
        p1 = np.asarray(p1, dtype=float)
        h = p1 - p0
        q1 = _twisted(self._q_ref, twist)
        w_local = np.empty(3)
        mujoco.mju_subQuat(w_local, q1, q0)
        dist = float(np.linalg.norm(h))
        ang = float(np.linalg.norm(w_local))
        T = max(0.6, dist / self.task.speed, ang / self.task.turn_speed)
        v = v0 * T
        c3, c4, c5 = 10 * h - 6 * v, -15 * h + 8 * v, 6 * h - 3 * v
        R0 = np.empty(9)
        mujoco.mju_quat2Mat(R0, q0)
        w_world = R0.reshape(3, 3) @ w_local
        self._seg = _Segment(t, T, tuple(p0), tuple(v), tuple(c3), tuple(c4), tuple(c5),
                             q0, w_local, tuple(w_world), tuple(p1))
        self._twist_now = twist
        if first:
            self._tp[:] = [float(c) for c in p0]
            self._tv[:] = [0.0, 0.0, 0.0]

    def _seg_quat(self, t: float) -> np.ndarray:
        s = self._seg
        assert s is not None
        tau = min(max((t - s.t0) / s.T, 0.0), 1.0)
        sig = tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau))
        q = np.array(s.q0)
        mujoco.mju_quatIntegrate(q, s.w_local, sig)
        return q

    # ------------------------------------------------------------------ phases
    def _begin_to_start(self, t: float, first: bool = False) -> None:
        self.phase = "to_start"
        self._fmax_now = self.fmax
        self.step_name = None
        self._plan(t, self.task.start, 0.0, from_here=first, first=first)
        self._since = math.nan
        self._timer = t

    def _begin_demo(self, t: float) -> None:
        rng = self.rng
        task = self.task
        log = _DemoLog()
        self._goals, self._twists = [], []
        for s in task.steps:
            sig = task.goal_noise if s.noise is None else s.noise
            g = s.goal + rng.normal(0.0, sig, 3) if sig > 0 else np.array(s.goal)
            tw = s.twist + (float(rng.normal(0.0, task.twist_noise))
                            if task.twist_noise > 0 else 0.0)
            self._goals.append(g)
            self._twists.append(tw)
            log.goals[s.name] = g.copy()
            log.twists[s.name] = tw
        self._logs.append(log)
        self.phase = "starting"
        self._tries = 0
        self._timer = -math.inf
        self._start_pressed(t)

    def _start_pressed(self, t: float) -> None:
        if t - self._timer < 0.5:
            return
        self._timer = t
        ok = self._press(t, {"cmd": "start"})
        self._tries += 1
        if ok or self._tries > self.start_retries:
            self._logs[-1].t_start = t
            self._enter_step(0, t)

    def next_step(self, current: int, proposed: int) -> int:
        """The index of the step to enter: a hook for a task whose order depends on the
        world (e.g. :class:`sim_bus.human_bulb.BulbHuman`: unscrew again until the bulb is
        loose). ``current`` is the step being left (-1 before the first one, and the last
        step of the previous demonstration when ``proposed`` is 0: a demonstration begins);
        ``proposed`` is the next in the task's order. The default keeps the order."""
        return proposed

    def _enter_step(self, k: int, t: float) -> None:
        k = self.next_step(self._k, k)
        task = self.task
        s = task.steps[k]
        self._k = k
        self.step_name = s.name
        self._press(t, {"cmd": "mark", "mp": s.name})
        self._hand_due = math.nan
        if s.hand is not None:
            if s.hand_delay > 0:
                self._hand_due = t + float(s.hand_delay)
            else:
                self._press(t, {"cmd": "hand", "action": s.hand})
        last = k + 1 == len(task.steps)
        if s.early and not last:
            lo, hi = s.switch_range or task.switch_range
            self._f = float(self.rng.uniform(lo, hi))
        else:
            self._f = 1.0
        self._t_step = t
        self._since = math.nan
        if s.wait is not None:
            self.phase = "wait"
            self._timer = t
            # hold still where the hand is (a step that pressed on something lets go of it)
            self._fmax_now = self.fmax
            self._plan(t, np.array(self._xp_tool), self._twist_now, from_here=True, first=True)
        else:
            self._begin_move(t)

    def _begin_move(self, t: float) -> None:
        k = self._k
        self.phase = "move"
        mf = self.task.steps[k].max_force
        self._fmax_now = self.fmax if mf is None else min(self.fmax, float(mf))
        self._still = math.nan
        w = self.world
        w.tool_pose(out=self._T)
        self._x0[:] = self._T[:3, 3]
        self._e0 = max(float(np.linalg.norm(self._goals[k] - self._x0)), 1e-6)
        self._plan(t, self._goals[k], self._twists[k])
        self._t_step = t
        self._since = math.nan

    def _end_demo(self, t: float) -> None:
        self._press(t, {"cmd": "stop"})
        log = self._logs[-1]
        log.t_stop = t
        self.demonstrations_done += 1
        self.step_name = None
        if self.demonstrations_done >= self.task.demonstrations:
            self.phase = "done"
            self.done = True
            if self.release_when_done:
                self.world.apply_external_wrench(self._tool, self._zero6)
                self.world.apply_external_wrench(self._elbow, self._zero6)
            return
        self._begin_to_start(t)

    def _wait_ok(self, t: float, cond: Any) -> bool:
        w = self.world
        if callable(cond):
            return bool(cond(w))
        if t - self._timer < 0.1:  # give the hand time to start moving
            return False
        a = w.finger_inner_angles(out=self._fingers)
        if cond == "open":
            ok = a[0] < 0.1 and a[1] < 0.1 and a[2] < 0.1
            if not ok:
                self._since = math.nan
                return False
            if self._since != self._since:  # nan
                self._since = t
            return t - self._since >= 0.1
        # "closed": closed some way, and no finger moved more than 0.01 rad in 0.1 s (a
        # stalled finger may buzz, so not an instantaneous velocity)
        ref = self._fingers_v
        if self._since != self._since:
            self._since = t
            ref[:] = a
            return False
        if t - self._since < 0.1:
            return False
        still = (abs(a[0] - ref[0]) < 0.01 and abs(a[1] - ref[1]) < 0.01
                 and abs(a[2] - ref[2]) < 0.01)
        self._since = t
        ref[:] = a
        return still and a[0] + a[1] + a[2] > 0.6

    # ------------------------------------------------------------------ the step hook
    def _on_step(self, world: Any) -> None:
        t = world.data.time
        phase = self.phase
        if phase == "done" and self.release_when_done:
            return
        seg = self._seg
        if seg is None:
            return
        # ---- target at t
        tau = (t - seg.t0) / seg.T
        if tau >= 1.0:
            tau = 1.0
            tp0, tp1, tp2 = seg.p1
            tv = (0.0, 0.0, 0.0)
            tv0 = tv1 = tv2 = 0.0
            sdot = 0.0
            sig = 1.0
        else:
            if tau < 0.0:
                tau = 0.0
            t2 = tau * tau
            t3 = t2 * tau
            t4 = t3 * tau
            t5 = t4 * tau
            p0, c1, c3, c4, c5 = seg.p0, seg.c1, seg.c3, seg.c4, seg.c5
            tp0 = p0[0] + c1[0] * tau + c3[0] * t3 + c4[0] * t4 + c5[0] * t5
            tp1 = p0[1] + c1[1] * tau + c3[1] * t3 + c4[1] * t4 + c5[1] * t5
            tp2 = p0[2] + c1[2] * tau + c3[2] * t3 + c4[2] * t4 + c5[2] * t5
            iT = 1.0 / seg.T
            tv0 = (c1[0] + 3 * c3[0] * t2 + 4 * c4[0] * t3 + 5 * c5[0] * t4) * iT
            tv1 = (c1[1] + 3 * c3[1] * t2 + 4 * c4[1] * t3 + 5 * c5[1] * t4) * iT
            tv2 = (c1[2] + 3 * c3[2] * t2 + 4 * c4[2] * t3 + 5 * c5[2] * t4) * iT
            sig = t3 * (10.0 + tau * (-15.0 + 6.0 * tau))
            sdot = 30.0 * t2 * (1.0 - tau) * (1.0 - tau) * iT
        tp, tvv = self._tp, self._tv
        tp[0], tp[1], tp[2] = tp0, tp1, tp2
        tvv[0], tvv[1], tvv[2] = tv0, tv1, tv2

        # ---- the tool: where it is (views of the last forward pass)
        x0, x1, x2 = self._xp_tool.tolist()
        v6 = self._v
        self._objvel(self._m, self._d, self._body, self._tool, v6, 0)  # (angular, linear)
        w0, w1, w2, v0, v1, v2 = v6.tolist()
        self._speed = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)

        # ---- the spring-damper wrench
        fx = self.k * (tp0 - x0) + self.d * (tv0 - v0)
        fy = self.k * (tp1 - x1) + self.d * (tv1 - v1)
        fz = self.k * (tp2 - x2) + self.d * (tv2 - v2)
        fn = math.sqrt(fx * fx + fy * fy + fz * fz)
        fmax = self._fmax_now
        if fn > fmax:
            sc = fmax / fn
            fx, fy, fz = fx * sc, fy * sc, fz * sc
        qt = self._qt
        qt[:] = seg.q0
        mujoco.mju_quatIntegrate(qt, seg.w_local, sig)
        er = self._err
        mujoco.mju_subQuat(er, qt, self._xq_tool)  # in the tool frame
        r0, r1, r2 = er.tolist()
        m00, m01, m02, m10, m11, m12, m20, m21, m22 = self._xm_tool.tolist()
        e0 = m00 * r0 + m01 * r1 + m02 * r2
        e1 = m10 * r0 + m11 * r1 + m12 * r2
        e2 = m20 * r0 + m21 * r1 + m22 * r2
        ww = seg.w_world
        self._ang_err = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        tx = self.kr * e0 + self.dr * (ww[0] * sdot - w0)
        ty = self.kr * e1 + self.dr * (ww[1] * sdot - w1)
        tz = self.kr * e2 + self.dr * (ww[2] * sdot - w2)
        tn = math.sqrt(tx * tx + ty * ty + tz * tz)
        if tn > self.tmax:
            sc = self.tmax / tn
            tx, ty, tz = tx * sc, ty * sc, tz * sc
        # the force acts at the tool point: shift its moment to the body's COM (xfrc_applied)
        cx, cy, cz = self._xi_tool.tolist()
        rx, ry, rz = x0 - cx, x1 - cy, x2 - cz
        self._xf_tool[:] = (fx, fy, fz, tx + ry * fz - rz * fy, ty + rz * fx - rx * fz,
                            tz + rx * fy - ry * fx)
        wr = self._w
        wr[0], wr[1], wr[2], wr[3], wr[4], wr[5] = fx, fy, fz, tx, ty, tz
        if self.ke > 0.0:
            phi, ux, uy, uz = self._swivel_geometry()
            ve = self._ve
            self._objvel(self._m, self._d, self._body, self._elbow, ve, 0)
            dphi = self.elbow_swivel - phi
            if dphi > math.pi:
                dphi -= 2 * math.pi
            elif dphi < -math.pi:
                dphi += 2 * math.pi
            _, _, _, a0, a1, a2 = ve.tolist()
            f = self.ke * dphi - self.de * (a0 * ux + a1 * uy + a2 * uz)
            if f > self.femax:
                f = self.femax
            elif f < -self.femax:
                f = -self.femax
            ex, ey, ez = f * ux, f * uy, f * uz
            px, py, pz = self._xp_el.tolist()
            cx, cy, cz = self._xi_el.tolist()
            rx, ry, rz = px - cx, py - cy, pz - cz
            self._xf_el[:] = (ex, ey, ez, ry * ez - rz * ey, rz * ex - rx * ez, rx * ey - ry * ex)

        # ---- the script
        if phase == "move":
            self._move_logic(t, x0, x1, x2, tau)
        elif phase == "to_start":
            g = seg.p1
            dx, dy, dz = g[0] - x0, g[1] - x1, g[2] - x2
            near = (tau >= 1.0 and dx * dx + dy * dy + dz * dz < self.task.tolerance ** 2
                    and self._ang_err < self.task.angle_tolerance)
            if near:
                if self._since != self._since:
                    self._since = t
                elif t - self._since >= self.task.settle:
                    self._at_start(t)
            else:
                self._since = math.nan
        elif phase == "starting":
            self._start_pressed(t)
        elif phase == "wait" and self._hand_due == self._hand_due:
            # the delayed hand key of this step: pressed, then the wait begins
            if t >= self._hand_due:
                self._hand_due = math.nan
                self._press(t, {"cmd": "hand", "action": self.task.steps[self._k].hand})
                self._timer = t
        elif phase == "wait":
            s = self.task.steps[self._k]
            if self._wait_ok(t, s.wait) or t - self._timer > self.task.step_timeout:
                if t - self._timer > self.task.step_timeout:
                    self._logs[-1].timeouts.append(f"{s.name}:wait")
                self._begin_move(t)
        elif phase == "put_back":
            if self._wait_ok(t, "open") or t - self._timer > self.task.step_timeout:
                self._begin_demo(t)

    def _at_start(self, t: float) -> None:
        task = self.task
        if self.demonstrations_done > 0 or self._logs:
            if task.put_back is not None:
                task.put_back(self.world)
            if task.open_between:
                self._press(t, {"cmd": "hand", "action": "open"})
                self.phase = "put_back"
                self._timer = t
                self._since = math.nan
                return
        self._begin_demo(t)

    def _move_logic(self, t: float, x0: float, x1: float, x2: float, tau: float) -> None:
        k = self._k
        g = self._goals[k]
        dx, dy, dz = g[0] - x0, g[1] - x1, g[2] - x2
        err = math.sqrt(dx * dx + dy * dy + dz * dz)
        task = self.task
        seg = self._seg
        assert seg is not None
        timed_out = t - self._t_step > seg.T + task.step_timeout
        last = k + 1 == len(task.steps)
        if self._f < 1.0:
            frac = 1.0 - err / self._e0
            if frac >= self._f or timed_out:
                log = self._logs[-1]
                log.switch_fractions.append(self._f)
                log.reached_fractions.append(frac)
                if timed_out:
                    log.timeouts.append(task.steps[k].name)
                self._enter_step(k + 1, t)
            return
        # reach the goal (and hold it, for the last step); blocked = the hand felt contact
        blocked = False
        if tau >= 1.0 and self._speed < 0.005 and err < 3 * task.tolerance:
            if self._still != self._still:
                self._still = t
            blocked = t - self._still >= 0.2
        else:
            self._still = math.nan
        ready = tau >= (1.0 if last else task.press_at)
        if ready and (err < task.tolerance or blocked) \
                and self._ang_err < task.angle_tolerance:
            if self._since != self._since:
                self._since = t
            hold = task.final_hold if last else 0.0
            if t - self._since >= hold:
                if last:
                    self._end_demo(t)
                else:
                    self._enter_step(k + 1, t)
        else:
            self._since = math.nan
            if timed_out:
                self._logs[-1].timeouts.append(task.steps[k].name)
                if last:
                    self._end_demo(t)
                else:
                    self._enter_step(k + 1, t)

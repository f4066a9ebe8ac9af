"""A control block that runs a learned skill (``learning.Skill``) in the control loop.

Each tick (buffers preallocated; no scikit-learn call)::

    T     = tool pose, forward kinematics of the encoder-derived joint angles state.q
    obs   = the skill's flat observation (layout ``skill.layout_``), written in place
    mp    = runner.step(obs)              # the pre-compiled numpy fast path of the active node
    τ     = controllers[mp].update(state) # MPController on the spaces the MP owns

Observation channels it fills (widths as in :mod:`wamctl.mp_library`): ``tool_position``,
``tool_orientation`` (quaternion x y z w, with the sign nearer the skill's orientation
goals),
``joint_angles`` from ``state.q``; ``hand`` (4 finger angles) and ``strain`` (3) from
:attr:`hand_q` / :attr:`strain`, which the play mode refreshes from the hand every few ticks;
``object:<name>`` (7) from ``tracker()`` (a channel fed from outside the loop, e.g. the
simulator's tracker or a motion-capture client); the derived cylinder channels
(:mod:`wamctl.playback.object_features`) from the tracked ``cylinder_top`` /
``cylinder_bottom`` and the tool position, with the same functions as the teaching data. A
channel the block cannot fill is a :class:`~wamctl.errors.ConfigurationError` at
construction, not a surprise in the loop.

Each MP's learned goal is the concatenation of its task spaces' values (the library's
``space`` order): its controller pulls ``tool_position`` and ``tool_orientation`` to the
goal and leaves a space it does not own free; the hand part of a goal (space ``hand``) and the
MP's ``hand`` command are for the play mode, which receives ``on_switch(label, state)`` at
each switch (and for the first MP on the first tick).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from wamctl.dynamics.rotations import matrix_from_quaternion, quaternion_from_matrix
from wamctl.errors import ConfigurationError
from wamctl.mp_library import OBJECT_PREFIX, LibraryMP, channel_width
from wamctl.playback import object_features
from wamctl.playback.controller import MPController

__all__ = ["SkillBlock", "Switch", "goal_parts"]

_SPACE_WIDTH = {"tool_position": 3, "tool_orientation": 4, "hand": 4}


@dataclass(frozen=True)
class Switch:
    """One change of the active MP during playback."""

    t: float
    tick: int
    label: Any
    tool_position: tuple[float, float, float]


def goal_parts(skill: Any, label: Any) -> dict[str, np.ndarray]:
    """Split an MP's learned goal into its task channels: name -> values."""
    goal = np.asarray(skill.goals_[label], dtype=float).ravel()
    mp = skill.mp_library_[label]
    out: dict[str, np.ndarray] = {}
    o = 0
    for ch, dims in mp.task_channels:
        w = len(dims) if dims is not None else _SPACE_WIDTH.get(ch, 0)
        if w == 0:
            raise ConfigurationError(f"MP {label!r}: task channel {ch!r} has no known width")
        out[ch] = goal[o:o + w]
        o += w
    if o != goal.size:
        raise ConfigurationError(
            f"MP {label!r}: learned goal has {goal.size} values, its spaces {list(out)} "
            f"need {o}")
    return out


class SkillBlock:
    """Run a fitted skill: active MP from the fast runner, torques from its controller.

    Parameters
    ----------
    skill : learning.Skill
        Fitted, or loaded with ``learning.io.load_skill``.
    dynamics : WamDynamics
    library : MPLibraryFile, optional
        Hand commands, force terms and gains per MP; without it every MP controls the spaces
        of its task channels with default gains.
    on_switch : callable, optional
        ``on_switch(label, state)`` when the active MP changes.
    tracker : callable, optional
        ``tracker() -> {name: array (7,)}`` for ``object:<name>`` channels (called every
        ``tracker_every`` ticks; the last value is held in between).
    controller_options : dict, optional
        Keyword arguments of every :class:`MPController` (a library ``gain`` wins).
    start_node : int, optional
    max_switches : int

    Attributes
    ----------
    runner : learning.skill.SkillRunner
    controllers : dict label -> MPController
    goals : dict label -> dict channel -> ndarray
    active_mp : label or None
    switches : list of Switch
    tool_position : ndarray (3,)
    hand_q : ndarray (4,)
        Finger angles the ``hand`` channel reads (written by the play mode).
    strain : ndarray (3,)
    """

    def __init__(self, skill: Any, dynamics: Any, *, library: Any = None,
                 on_switch: Callable[[Any, Any], None] | None = None,
                 tracker: Callable[[], Mapping[str, Any]] | None = None, tracker_every: int = 25,
                 controller_options: Mapping[str, Any] | None = None,
                 start_node: int | None = None, max_switches: int = 10000) -> None:
        layout = list(getattr(skill, "layout_", None) or [])
        if not layout:
            raise ConfigurationError("SkillBlock needs a fitted skill (no layout_)")
        n_q = int(getattr(dynamics, "nq", 7))
        self._slices: list[tuple[str, int, int]] = []
        o = 0
        for ch, w in layout:
            if ch.startswith(OBJECT_PREFIX) or ch in object_features.DERIVED_WIDTHS:
                if tracker is None:
                    raise ConfigurationError(
                        f"the skill observes {ch!r}: give a tracker of the object poses")
                want = channel_width(ch)
            elif ch == "joint_angles":
                want = n_q
            else:
                try:
                    want = channel_width(ch)
                except KeyError:
                    raise ConfigurationError(
                        f"the skill observes channel {ch!r}, which SkillBlock cannot build from "
                        "the robot state") from None
            if w != want:
                raise ConfigurationError(f"channel {ch!r} has width {w}, expected {want}")
            self._slices.append((ch, o, o + w))
            o += w
        self.skill = skill
        self.dynamics = dynamics
        self.library = library
        self.data = dynamics.new_data() if hasattr(dynamics, "new_data") else None
        self.obs = np.zeros(o)
        self.tool_position = np.zeros(3)
        self.tool_quaternion = np.array([0.0, 0.0, 0.0, 1.0])
        # observed quaternions take the sign nearer the skill's orientation goals, the
        # hemisphere the demonstrations were aligned to (playback.train.align_orientations)
        self._qref = np.array([0.0, 0.0, 0.0, 1.0])
        self.hand_q = np.zeros(4)
        self.strain = np.zeros(3)
        self.tracker = tracker
        self.tracker_every = max(1, int(tracker_every))
        self.objects: dict[str, np.ndarray] = {}
        self.goals: dict[Any, dict[str, np.ndarray]] = {}
        self.controllers: dict[Any, MPController] = {}
        base = dict(controller_options or {})
        for lab in skill.graph_.labels():
            parts = goal_parts(skill, lab)
            self.goals[lab] = parts
            spec: LibraryMP | None = None
            if library is not None and str(lab) in library:
                spec = library[str(lab)]
            opts = dict(base)
            if spec is not None and spec.gain is not None:
                opts["gain"] = spec.gain
            q = parts.get("tool_orientation")
            self.controllers[lab] = MPController(
                dynamics, position=parts.get("tool_position"),
                orientation=None if q is None else matrix_from_quaternion(q),
                force=None if spec is None else spec.force,
                torque=None if spec is None else spec.torque, **opts)
        for parts in self.goals.values():
            if "tool_orientation" in parts:
                self._qref[:] = parts["tool_orientation"]
                break
        self.runner = skill.runner(start_node)
        self.on_switch = on_switch
        self.max_switches = int(max_switches)
        self.active_mp: Any = None
        self.switches: list[Switch] = []

    @property
    def active_node(self) -> int:
        return int(self.runner.active_node)

    @property
    def terminal(self) -> bool:
        """The active node has no successors (the skill's last MP)."""
        return not self.skill.graph_.successors(self.active_node)

    @property
    def sequence(self) -> list[Any]:
        """Labels of the MPs that were active, in order."""
        return [s.label for s in self.switches]

    @property
    def controller(self) -> MPController | None:
        return None if self.active_mp is None else self.controllers[self.active_mp]

    def reset(self, state: Any) -> None:
        """Back to the start node (the first tick of a run, or a restart)."""
        self.runner.reset()
        self.active_mp = None
        self.switches.clear()

    def _observe(self, state: Any, T: np.ndarray) -> np.ndarray:
        x = self.tool_position
        x[:] = T[:3, 3]
        quat = quaternion_from_matrix(T[:3, :3], out=self.tool_quaternion)
        if float(np.dot(quat, self._qref)) < 0.0:
            np.negative(quat, out=quat)
        if self.tracker is not None and (state.tick % self.tracker_every == 0
                                         or not self.objects):  # the first tick too
            for k, v in (self.tracker() or {}).items():
                self.objects[k] = np.asarray(v, dtype=float)
        obs = self.obs
        derived: dict[str, np.ndarray] | None = None
        for ch, lo, hi in self._slices:
            if ch == "tool_position":
                obs[lo:hi] = x
            elif ch == "tool_orientation":
                obs[lo:hi] = quat
            elif ch == "joint_angles":
                obs[lo:hi] = state.q
            elif ch == "hand":
                obs[lo:hi] = self.hand_q
            elif ch == "strain":
                obs[lo:hi] = self.strain
            elif ch == "strain_kilocounts":
                obs[lo:hi] = object_features.strain_kilocounts(self.strain)
            elif ch in object_features.DERIVED_WIDTHS:
                if derived is None:
                    top, bottom = (self.objects.get(n) for n in object_features.SOURCES)
                    derived = {} if top is None or bottom is None else \
                        object_features.cylinder_features(top, bottom, x)
                if ch in derived:
                    obs[lo:hi] = derived[ch]
            else:
                v = self.objects.get(ch[len(OBJECT_PREFIX):])
                if v is not None:
                    obs[lo:hi] = v
        return obs

    def update(self, state: Any) -> np.ndarray:
        dyn = self.dynamics
        T = dyn.tool_pose(state.q, self.data) if self.data is not None else dyn.tool_pose(state.q)
        mp = self.runner.step(self._observe(state, T))
        if mp != self.active_mp:
            self.active_mp = mp
            self.controllers[mp].reset()
            x = self.tool_position
            if len(self.switches) < self.max_switches:
                self.switches.append(Switch(float(state.t), int(state.tick), mp,
                                            (float(x[0]), float(x[1]), float(x[2]))))
            if self.on_switch is not None:
                self.on_switch(mp, state)
        return self.controllers[mp].update(state, T)

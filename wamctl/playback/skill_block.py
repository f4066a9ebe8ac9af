"""A control block that runs a learned skill (``learning.Skill``) in the control loop.

Each tick (all buffers preallocated; no scikit-learn call, no dictionary work)::

    x     = tool position, forward kinematics of the encoder-derived joint angles state.q
    obs   = the skill's flat observation (layout ``skill.layout_``), written in place
    mp    = runner.step(obs)            # the pre-compiled numpy fast path of the active node
    τ     = attractors[mp].update(state) # TaskSpaceAttractor to the MP's learned goal

Observation channels the block can fill: ``"tool_position"`` (3, from forward kinematics),
``"joint_angles"`` (n, ``state.q``) and ``"hand"`` (1, from ``hand_state()``, a callable read
every ``hand_every`` ticks — one hand GET P — and held in between); any other channel of the
skill's layout is a :class:`~wamctl.errors.ConfigurationError` at construction, not a surprise
in the loop.

Only position goals are learned, so each MP's attractor controls the tool position; an MP
whose learned goal is not 3-dimensional is refused. A switch of the active MP is recorded
(time, label) and ``on_switch(label, state)`` is called — at switches only, e.g. to send the
hand command that belongs to the new MP; keep it to one frame.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from wamctl.control.blocks import TaskSpaceAttractor
from wamctl.errors import ConfigurationError

__all__ = ["SkillBlock", "Switch"]

_FILLABLE = ("tool_position", "joint_angles", "hand")


@dataclass(frozen=True)
class Switch:
    """One change of the active MP during playback."""

    t: float
    tick: int
    label: Any
    tool_position: tuple[float, float, float]


class SkillBlock:
    """Run a fitted skill: active MP from the fast runner, torques from its attractor.

    Parameters
    ----------
    skill : learning.Skill
        Fitted (or loaded with ``learning.io.load_skill``); goals must be tool positions (3,).
    dynamics : WamDynamics
        Kinematics and gravity (its own Pinocchio data is made here).
    attractor_options : dict, optional
        Keyword arguments of every :class:`~wamctl.control.TaskSpaceAttractor`, or a mapping
        label -> such a dict (per MP).
    on_switch : callable, optional
        ``on_switch(label, state)`` when the active MP changes (and for the first MP on the
        first tick).
    start_node : int, optional
        Start node of the skill's runner (default: the skill's initial node).
    max_switches : int
        Capacity of the switch log.
    hand_state : callable, optional
        ``() -> float``: hand closure 0 (open) .. 1 (closed), for a skill observing ``"hand"``.
    hand_every : int
        Ticks between two ``hand_state()`` reads.

    Attributes
    ----------
    runner : learning.skill.SkillRunner
    attractors : dict label -> TaskSpaceAttractor
    active_mp : label or None
    switches : list of Switch
        The first entry is the MP active on the first tick.
    tool_position : ndarray, shape (3,)
        Tool position of the last tick [m].
    """

    def __init__(
        self,
        skill: Any,
        dynamics: Any,
        *,
        attractor_options: Mapping[str, Any] | None = None,
        on_switch: Callable[[Any, Any], None] | None = None,
        start_node: int | None = None,
        max_switches: int = 1000,
        hand_state: Callable[[], float] | None = None,
        hand_every: int = 25,
    ) -> None:
        layout = list(getattr(skill, "layout_", None) or [])
        if not layout:
            raise ConfigurationError("SkillBlock needs a fitted skill (no layout_)")
        n_q = int(getattr(dynamics, "nq", 7))
        self._slices: list[tuple[str, int, int]] = []
        o = 0
        for ch, w in layout:
            if ch not in _FILLABLE:
                raise ConfigurationError(
                    f"the skill observes channel {ch!r}, which SkillBlock cannot build from the "
                    f"robot state (it fills {list(_FILLABLE)})")
            if ch == "hand" and hand_state is None:
                raise ConfigurationError("the skill observes 'hand': give hand_state")
            want = {"tool_position": 3, "hand": 1}.get(ch, n_q)
            if w != want:
                raise ConfigurationError(f"channel {ch!r} has width {w}, expected {want}")
            self._slices.append((ch, o, o + w))
            o += w
        self.skill = skill
        self.dynamics = dynamics
        self.data = dynamics.new_data() if hasattr(dynamics, "new_data") else None
        self.obs = np.zeros(o)
        self.hand_state = hand_state
        self.hand_every = max(1, int(hand_every))
        self.hand = np.zeros(1)
        self.tool_position = np.zeros(3)
        per_mp = attractor_options is not None and all(
            isinstance(v, Mapping) for v in attractor_options.values()) and bool(attractor_options)
        self.attractors: dict[Any, TaskSpaceAttractor] = {}
        for lab in skill.graph_.labels():
            goal = np.asarray(skill.goals_.get(lab, ()), dtype=float)
            if goal.shape != (3,):
                raise ConfigurationError(
                    f"MP {lab!r}: learned goal has shape {goal.shape}; SkillBlock runs "
                    "tool-position goals (3,)")
            opts = dict(attractor_options.get(lab, {}) if per_mp else (attractor_options or {}))
            self.attractors[lab] = TaskSpaceAttractor(dynamics, position=goal, **opts)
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

    def reset(self, state: Any) -> None:
        """First tick of a run: back to the start node, attractors reset."""
        self.runner.reset()
        self.active_mp = None
        self.switches.clear()
        for att in self.attractors.values():
            r = getattr(att, "reset", None)
            if r is not None:
                r(state)

    def update(self, state: Any) -> np.ndarray:
        q = state.q
        dyn = self.dynamics
        T = dyn.tool_pose(q, self.data) if self.data is not None else dyn.tool_pose(q)
        x = self.tool_position
        x[0] = T[0, 3]
        x[1] = T[1, 3]
        x[2] = T[2, 3]
        if self.hand_state is not None and state.tick % self.hand_every == 0:
            self.hand[0] = self.hand_state()
        obs = self.obs
        for ch, lo, hi in self._slices:
            obs[lo:hi] = x if ch == "tool_position" else (self.hand if ch == "hand" else q)
        mp = self.runner.step(obs)
        if mp != self.active_mp:
            self.active_mp = mp
            if len(self.switches) < self.max_switches:
                self.switches.append(Switch(float(state.t), int(state.tick), mp,
                                            (float(x[0]), float(x[1]), float(x[2]))))
            if self.on_switch is not None:
                self.on_switch(mp, state)
        return self.attractors[mp].update(state)

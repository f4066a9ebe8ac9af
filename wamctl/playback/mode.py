"""Play mode: the learned sequencer running in the control thread.

Until ``start`` (or at once with ``autostart``) the arm holds its pose. Running, the
:class:`SkillBlock` picks the active MP every tick and its controller moves the arm; when an
MP becomes active its hand command is sent (or, for an MP that owns the ``hand`` space, the
fingers are moved to its learned hand goal). Commands::

    {"cmd": "start"}    run the skill from its initial node
    {"cmd": "pause"}    hold the current pose (the skill's state is kept)
    {"cmd": "resume"}   go on from where it paused
    {"cmd": "stop"}     hold the current pose; the run is over (start runs it again)
    {"cmd": "status"}   state, active MP, switches so far, tick statistics

The arm is never left powered without a controller: holding is a joint PID + gravity, and the
session that runs this mode puts every puck IDLE when it ends. The skill is *done* once its
last MP (a node without successors) has been active and settled at its goal for
``final_hold`` seconds; with
``quit_when_done`` the session then ends.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from wamctl.control.blocks import JointHold
from wamctl.control.state import ControlState
from wamctl.errors import WamError
from wamctl.playback.skill_block import SkillBlock
from wamctl.session.modes import Mode, refuse
from wamctl.teach.mode import send_hand_command

__all__ = ["JointMoveMode", "PlayMode"]


class PlayMode(Mode):
    """Run a skill; hold before start, when paused and after stop.

    Parameters
    ----------
    skill : learning.Skill
    dynamics : WamDynamics
    library : MPLibraryFile, optional
        Per MP: hand command, force terms, gains (the skill file's own library normally).
    hand : Hand, optional
    tracker : callable, optional
        Object poses for ``object:<name>`` channels.
    autostart : bool
        Start the skill on the first tick.
    final_hold : float
        Seconds the last MP must have been active and settled (its controller within
        ``done_tolerance`` m of the goal position and ``10 · done_tolerance`` rad of the goal
        orientation) before the skill counts as done.
    quit_when_done : bool
        Ask the session to end once done.
    max_seconds : float or None
        Stop (hold) after this many control seconds of running.
    hand_every : int
        Ticks between hand reads (finger angles and strain alternate) for the ``hand`` and
        ``strain`` channels; reads happen only if the skill observes them.
    read_hand_on_start : bool
        Read the finger angles and strain gauges once when a run begins, so the first
        decisions see them (otherwise they are zeros until the first periodic read: a
        strain-gauge feature would start ~2000 counts off).
    stats : callable, optional
        ``stats() -> dict`` for ``status`` (the loop's tick statistics).
    controller_options : dict, optional
    done_tolerance : float
        [m]; see ``final_hold``.
    """

    name = "play"

    def __init__(self, skill: Any, dynamics: Any, *, library: Any = None, hand: Any = None,
                 tracker: Callable[[], Mapping[str, Any]] | None = None,
                 autostart: bool = False, final_hold: float = 2.0,
                 quit_when_done: bool = False, max_seconds: float | None = None,
                 hand_every: int = 25, stats: Callable[[], dict[str, Any]] | None = None,
                 controller_options: Mapping[str, Any] | None = None,
                 done_tolerance: float = 0.01, read_hand_on_start: bool = False) -> None:
        self.block = SkillBlock(skill, dynamics, library=library, on_switch=self._on_switch,
                                tracker=tracker, controller_options=controller_options)
        self.skill = skill
        self.library = library
        self.hand = hand
        self.hold = JointHold(dynamics)
        self.final_hold = float(final_hold)
        self.quit_when_done = bool(quit_when_done)
        self.max_seconds = max_seconds
        self.hand_every = max(2, int(hand_every))
        self.stats = stats
        chans = {ch for ch, _ in skill.layout_}
        self._reads_hand = hand is not None and bool(
            chans & {"hand", "strain", "strain_kilocounts"})
        self._lock = threading.Lock()
        self._requests: list[str] = []
        self.state = "ready"
        self._autostart = bool(autostart)
        self._t = 0.0
        self._run_t0 = 0.0
        self._terminal_since: float | None = None
        self.done = False
        self.hand_errors = 0
        self._pending_hand: list[tuple[str, Any]] = []
        self.runs = 0
        self.quit_requested = False
        self.done_tolerance = float(done_tolerance)
        self._read_on_start = bool(read_hand_on_start)

    # ---------------------------------------------------------------- control thread
    def enter(self, state: ControlState) -> None:
        self._hold_here(state)
        if self._autostart:
            self._autostart = False
            self._begin(state)

    def _hold_here(self, state: ControlState) -> None:
        self.hold.hold_here(state)

    def _begin(self, state: ControlState) -> None:
        self.block.reset(state)
        if self._read_on_start and self._reads_hand:
            try:
                self.block.hand_q[:] = self.hand.positions()
                self.block.strain[:] = self.hand.strain_gauges()[:3]
            except WamError:
                self.hand_errors += 1
        self.state = "running"
        self.done = False
        self._terminal_since = None
        self._run_t0 = float(state.t)
        self.runs += 1

    def _on_switch(self, label: Any, state: ControlState) -> None:
        lib = self.library
        spec = lib[str(label)] if lib is not None and str(label) in lib else None
        if spec is not None and spec.hand is not None:
            self._pending_hand.append(("command", spec.hand))
        elif "hand" in self.block.goals.get(label, {}):
            self._pending_hand.append(("move", self.block.goals[label]["hand"]))

    def update(self, state: ControlState) -> np.ndarray:
        self._t = float(state.t)
        if self._requests:
            with self._lock:
                reqs, self._requests = self._requests, []
            for r in reqs:
                if r == "start":
                    self._begin(state)
                elif r == "pause" and self.state == "running":
                    self.state = "paused"
                    self._hold_here(state)
                elif r == "resume" and self.state == "paused":
                    self.state = "running"
                elif r == "stop" and self.state in ("running", "paused"):
                    self.state = "stopped"
                    self._hold_here(state)
        if self.state == "running":
            tau = self.block.update(state)
            c = self.block.controller
            settled = c is not None and (c.position_error < self.done_tolerance
                                         and c.orientation_error < 10 * self.done_tolerance)
            if self.block.terminal and settled:
                if self._terminal_since is None:
                    self._terminal_since = self._t
                elif not self.done and self._t - self._terminal_since >= self.final_hold:
                    self.done = True
                    if self.quit_when_done:
                        self.finished = True
                        self.quit_requested = True
            else:
                self._terminal_since = None
            if self.max_seconds is not None and self._t - self._run_t0 >= self.max_seconds:
                self.state = "stopped"
                if self.quit_when_done:
                    self.finished = True
                    self.quit_requested = True
            return tau
        return self.hold.update(state)

    def exit(self) -> None:
        if self.state in ("running", "paused"):
            self.state = "stopped"

    def after_tick(self, state: ControlState) -> None:
        if self._pending_hand and self.hand is not None:
            actions, self._pending_hand = self._pending_hand, []
            for kind, arg in actions:
                try:
                    if kind == "command":
                        send_hand_command(self.hand, arg)
                    else:
                        self.hand.move_to(arg, wait=False)
                except WamError:
                    self.hand_errors += 1
        elif self._pending_hand:
            self._pending_hand.clear()
        if self._reads_hand and self.state == "running":
            phase = state.tick % self.hand_every
            try:
                if phase == 0:
                    self.block.hand_q[:] = self.hand.positions()
                elif phase == self.hand_every // 2:
                    self.block.strain[:] = self.hand.strain_gauges()[:3]
            except WamError:
                self.hand_errors += 1

    # ---------------------------------------------------------------- commands
    def command(self, cmd: dict[str, Any]) -> dict[str, Any]:
        name = cmd.get("cmd")
        if name == "status":
            return {"ok": True, **self.status()}
        allowed = {"start": ("ready", "stopped", "running", "paused"), "pause": ("running",),
                   "resume": ("paused",), "stop": ("running", "paused")}
        if name == "quit":
            self.finished = True
            self.quit_requested = True
            return {"ok": True}
        if name not in allowed:
            return refuse(f"unknown command {name!r} (start, pause, resume, stop, status, quit)")
        if self.state not in allowed[name]:
            return refuse(f"cannot {name} while {self.state}")
        with self._lock:
            self._requests.append(name)
        return {"ok": True, "state": self.state}

    def status(self) -> dict[str, Any]:
        out = {"mode": self.name, "state": self.state, "done": self.done,
               "active_mp": None if self.block.active_mp is None else str(self.block.active_mp),
               "switches": len(self.block.switches),
               "sequence": [str(s) for s in self.block.sequence], "runs": self.runs,
               "hand_errors": self.hand_errors}
        if self.stats is not None:
            try:
                out["ticks"] = self.stats()
            except Exception:  # statistics are a courtesy
                out["ticks"] = None
        return out


class JointMoveMode(Mode):
    """Move the joints to ``q_goal`` on a minimum-jerk path (PID + gravity), then hand over.

    Parameters
    ----------
    dynamics : WamDynamics
    switch : ModeSwitch
    then : Mode
    q_goal : array (n,)
    speed : float
        Peak joint speed of the path [rad/s] (the duration follows from the largest move).
    settle : float
        Seconds held at the goal before ``then`` takes over.
    hand, hand_action : optional
        A hand command sent on the first tick.
    """

    name = "joint_move"

    def __init__(self, dynamics: Any, switch: Any, then: Mode, q_goal: Any, *,
                 speed: float = 0.6, settle: float = 0.5, hand: Any = None,
                 hand_action: str | None = None) -> None:
        self.dynamics = dynamics
        self.switch = switch
        self.then = then
        self.q_goal = np.asarray(q_goal, dtype=float)
        self.speed = float(speed)
        self.settle = float(settle)
        self.hand = hand
        self.hand_action = hand_action
        self.block: Any = None
        self._end = 0.0
        self._sent = False

    def enter(self, state: ControlState) -> None:
        from wamctl.control.blocks import JointTrajectory

        q0 = state.q.copy()
        dist = float(np.max(np.abs(self.q_goal - q0)))
        duration = max(0.5, 1.875 * dist / self.speed)  # min-jerk peak = 1.875 × mean
        u = np.linspace(0.0, 1.0, 200)
        s = 10 * u**3 - 15 * u**4 + 6 * u**5
        path = q0 + np.outer(s, self.q_goal - q0)
        self.block = JointTrajectory(u * duration, path, self.dynamics)
        self.block.reset(state)
        self._end = float(state.t) + duration + self.settle

    def update(self, state: ControlState) -> np.ndarray:
        return self.block.update(state)

    def after_tick(self, state: ControlState) -> None:
        if not self._sent and self.hand is not None and self.hand_action is not None:
            self._sent = True
            send_hand_command(self.hand, self.hand_action)
        if float(state.t) >= self._end and self.switch.pending is None:
            self.switch.request(self.then)

    def status(self) -> dict[str, Any]:
        return {"mode": self.name, "next": self.then.name}

"""The end-to-end demo: simulated WAM over the CAN protocol → teach → learn → reproduce.

:func:`run_pipeline` runs, on an open bus (normally the in-process lockstep emulator with the
``pick_place`` scene), the whole stack in eight steps:

1. ``connect``: discovery, safety start-up, wake, zero (the simulator's pendant activates);
2. gravity compensation (:func:`~wamctl.control.apps.run_gravity_compensation`): tool drift;
3. the hand, with the arm held by a :class:`~wamctl.control.JointHold` loop: HI, close, open,
   finger positions and strain gauges — the hand commands are sequenced *by ticks* from the
   control thread, so simulated time (and the run) stays deterministic;
4. teach: :class:`sim_bus.teacher.ScriptedTeacher` records demonstrations of the 3-MP
   pick-and-place task with goal perturbations and early switches;
5. learn: ``Skill(graph="global", classifier="svm")`` (goals by the paper's eqs. 1-10),
   compared with the end-point-mean baseline on the same segments;
6. ``learning.io.save_skill`` / ``load_skill``;
7. reproduce: the *loaded* skill runs in the control loop (:class:`wamctl.playback.SkillBlock`)
   from the start position; the hand command of each MP is sent when it becomes active;
8. a result dict (the CLI prints it).

Every loop uses the driver (``LowLevelWam``: GET P to group 4, packed torques to groups 1/2)
and a :class:`~wamctl.control.LoopRunner`; between loops the pucks stay in TORQUE with zero
torque, which is safe only because a lockstep simulator does not advance time between ticks —
so the pipeline requires a lockstep clock. Nothing here prints; progress goes to ``report``.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wamctl.control import JointHold, LockstepClock, LoopRunner, TaskSpaceAttractor
from wamctl.control.apps import arm_estimator, arm_torque_limits, run_gravity_compensation
from wamctl.devices.hand import CMD_HI, GRASP, SPREAD
from wamctl.errors import ConfigurationError, ControlError, PuckTimeoutError
from wamctl.puck.properties import MotorMode

__all__ = ["DemoOptions", "run_pipeline"]

SKILL_FILE = "pick_place_skill.npz"


@dataclass
class DemoOptions:
    """What :func:`run_pipeline` does.

    Parameters
    ----------
    n_demos : int
        Demonstrations the teacher records.
    seed : int
        Seeds the teacher (goal noise, switch points) and the learner.
    gravity_seconds : float
        Powered seconds of gravity compensation in step 2.
    out_dir : str or Path, optional
        Where the skill file goes; default a fresh temporary directory.
    hand : bool
        Run step 3 and the MPs' hand commands (needs a hand on the bus).
    period : float
        Control period [s].
    reproduce_seconds : float
        Upper bound of the reproduction (simulated s).
    final_hold : float
        The reproduction ends once the skill's last MP has been active this long [s].
    record_every : int
        Teacher samples one tick in this many.
    attractor_gain : float
        Gain (1/s) of every task-space attractor (teacher, moves, playback).
    start_noise : float
        Std of the teacher's start position per demonstration [m].
    switch_range : (float, float)
        The teacher's early-switch fractions.
    classifier_params : dict, optional
        Overrides of the SVM's defaults.
    """

    n_demos: int = 6
    seed: int = 0
    gravity_seconds: float = 2.0
    out_dir: str | Path | None = None
    hand: bool = True
    period: float = 0.002
    reproduce_seconds: float = 30.0
    final_hold: float = 3.0
    record_every: int = 4
    attractor_gain: float = 5.0
    start_noise: float = 0.01
    switch_range: tuple[float, float] = (0.60, 0.95)
    classifier_params: dict[str, Any] | None = None

    @property
    def attractor(self) -> dict[str, Any]:
        return {"gain": float(self.attractor_gain)}


class _Stats:
    """Sums the loop statistics of every control run of the pipeline."""

    def __init__(self) -> None:
        self.ticks = 0
        self.late_ticks = 0
        self.missed_replies = 0
        self.runs = 0

    def add(self, summary: dict[str, Any]) -> None:
        self.runs += 1
        self.ticks += int(summary.get("ticks", 0))
        self.late_ticks += int(summary.get("late_ticks", 0))
        self.missed_replies += int(summary.get("missed_replies", 0))

    def as_dict(self) -> dict[str, int]:
        return {"runs": self.runs, "ticks": self.ticks, "late_ticks": self.late_ticks,
                "missed_replies": self.missed_replies}


def _loop(wam: Any, blocks: list[Any], period: float, on_tick: Callable[[Any], None] | None,
          *, on_stop: str = "zero") -> LoopRunner:
    return LoopRunner(wam, [*blocks, arm_torque_limits(wam)], LockstepClock(), period=period,
                      estimator=arm_estimator(wam, period), on_stop=on_stop, on_tick=on_tick)


# ---------------------------------------------------------------------------------- step 3

class _HandSequence:
    """HI (fingers, then spread), close, open — advanced from the control thread by ticks.

    Each step sends its command, then checks ``done_moving`` every ``poll_ticks`` ticks; the
    positions [rad] and strain gauges are read when close and open have ended.
    """

    def __init__(self, hand: Any, *, poll_ticks: int = 50, timeout_ticks: int = 10000) -> None:
        self.hand = hand
        self.poll_ticks = int(poll_ticks)
        self.timeout_ticks = int(timeout_ticks)
        self.steps = ["hi_fingers", "hi_spread", "close", "open"]
        self.i = -1
        self.since = 0
        self.readings: dict[str, dict[str, Any]] = {}
        self.done = False

    def _start(self, name: str) -> None:
        h = self.hand
        if name == "hi_fingers":
            for p in h.pucks[:3]:
                p.set("CMD", CMD_HI)
        elif name == "hi_spread":
            h.pucks[3].set("CMD", CMD_HI)
        elif name == "close":
            h.close(GRASP, wait=False)
        else:
            h.open(GRASP, wait=False)

    def _digits(self, name: str) -> int:
        return SPREAD if name == "hi_spread" else GRASP

    def on_tick(self, state: Any) -> None:
        if self.done:
            return
        due = state.tick > self.since and (state.tick - self.since) % self.poll_ticks == 0
        if self.i < 0 or due:
            name = self.steps[self.i] if self.i >= 0 else None
            if name is not None and not self.hand.done_moving(self._digits(name)):
                if state.tick - self.since > self.timeout_ticks:
                    raise PuckTimeoutError(f"hand step {name!r} still moving after "
                                           f"{self.timeout_ticks} ticks", prop="MODE")
                return
            if name in ("close", "open"):
                self.readings[name] = {
                    "radians": [round(float(v), 4) for v in self.hand.positions()],
                    "strain": [int(v) for v in self.hand.strain_gauges()],
                    "t_s": round(float(state.t), 3),
                }
            self.i += 1
            self.since = state.tick
            if self.i >= len(self.steps):
                self.done = True
                return
            self._start(self.steps[self.i])


def _exercise_hand(wam: Any, hand: Any, dyn: Any, period: float, stats: _Stats) -> dict[str, Any]:
    seq = _HandSequence(hand)
    holder: dict[str, LoopRunner] = {}

    def tick(state: Any) -> None:
        seq.on_tick(state)
        if seq.done:
            holder["r"].stop()

    runner = _loop(wam, [JointHold(dyn)], period, tick)
    holder["r"] = runner
    summary = runner.run()
    stats.add(summary)
    return {"closed": seq.readings.get("close"), "opened": seq.readings.get("open"),
            "sim_seconds": round(summary["ticks"] * period, 3)}


# ---------------------------------------------------------------------------------- moves

def _move_tool(wam: Any, dyn: Any, goal: np.ndarray, period: float, stats: _Stats, *,
               tolerance: float = 0.012, settle: float = 0.3, timeout: float = 20.0,
               attractor: dict[str, Any] | None = None) -> float:
    """Drive the tool to ``goal`` with a task-space attractor; returns the final error [m]."""
    att = TaskSpaceAttractor(dyn, position=goal, **(attractor or {}))
    holder: dict[str, Any] = {"since": None}

    def tick(state: Any) -> None:
        if att.position_error < tolerance:
            if holder["since"] is None:
                holder["since"] = state.t
            elif state.t - holder["since"] >= settle:
                holder["r"].stop()
        else:
            holder["since"] = None
        if state.t > timeout:
            raise ControlError(f"tool did not reach {goal} within {timeout:.0f} s "
                               f"(error {att.position_error:.3f} m)")

    runner = _loop(wam, [att], period, tick)
    holder["r"] = runner
    stats.add(runner.run())
    return float(att.position_error)


# ---------------------------------------------------------------------------------- learning

def _learn(recordings: list[Any], script: Any, seed: int,
           classifier_params: dict[str, Any] | None = None,
           use_hand: bool = True) -> tuple[Any, dict[str, Any]]:
    from learning import Demonstration, MovementPrimitive, MPLibrary, Skill
    from sim_bus.teacher import end_point_mean

    demos = [
        Demonstration.from_arrays(r.time, np.array(r.labels), name=f"demo{i}",
                                  tool_position=r.tool_position, joint_angles=r.joint_angles,
                                  hand=r.hand)
        for i, r in enumerate(recordings)
    ]
    # the hand closure is a feature of the MP that follows a hand-waiting MP (carry after the
    # grasp): the transition into it is "the hand has closed", as for the paper's teacher
    waits = {script.mps[i + 1].label for i, m in enumerate(script.mps[:-1]) if m.wait_hand}
    lib = MPLibrary(MovementPrimitive(m.label, task="tool_position", frame="base",
                                      features="hand" if use_hand and m.label in waits else (),
                                      description=f"tool to {m.label}") for m in script.mps)
    skill = Skill(graph="global", classifier="svm", classifier_params=classifier_params,
                  random_state=seed).fit(demos, lib)
    truth = script.true_goals()
    baseline = end_point_mean(recordings)
    per_mp = {}
    for lab in script.labels:
        g = np.asarray(skill.goals_[lab])
        per_mp[lab] = {
            "true": [round(float(v), 4) for v in truth[lab]],
            "learned": [round(float(v), 4) for v in g],
            "end_point_mean": [round(float(v), 4) for v in baseline[lab]],
            "error_paper_m": float(np.linalg.norm(g - truth[lab])),
            "error_mean_baseline_m": float(np.linalg.norm(baseline[lab] - truth[lab])),
        }
    g = skill.graph_
    info = {
        "per_mp": per_mp,
        "mean_error_paper_m": float(np.mean([v["error_paper_m"] for v in per_mp.values()])),
        "mean_error_mean_baseline_m": float(np.mean([v["error_mean_baseline_m"]
                                                     for v in per_mp.values()])),
        "graph": {"kind": g.kind, "nodes": list(g.nodes),
                  "edges": [[int(i), int(j)] for i, j in sorted(g.edges)],
                  "initial": [int(i) for i in g.initial_nodes()]},
        "samples": int(sum(len(d) for d in demos)),
    }
    return skill, info


# ---------------------------------------------------------------------------------- step 7

def _reproduce(wam: Any, dyn: Any, skill: Any, script: Any, hand: Any, opts: DemoOptions,
               stats: _Stats, probe: Any = None) -> dict[str, Any]:
    from wamctl.playback import SkillBlock

    hand_of = {m.label: m.hand for m in script.mps}
    pending: dict[str, Any] = {"hand": None, "terminal_since": None}

    def on_switch(label: Any, state: Any) -> None:
        pending["hand"] = hand_of.get(label)

    block = SkillBlock(skill, dyn, on_switch=on_switch, attractor_options=opts.attractor,
                       hand_state=probe)
    holder: dict[str, LoopRunner] = {}

    def tick(state: Any) -> None:
        cmd = pending["hand"]
        if cmd is not None:
            pending["hand"] = None
            if hand is not None:
                (hand.close if cmd == "close" else hand.open)(GRASP, wait=False)
        if block.terminal:
            if pending["terminal_since"] is None:
                pending["terminal_since"] = state.t
            elif state.t - pending["terminal_since"] >= opts.final_hold:
                holder["r"].stop()
        if state.t >= opts.reproduce_seconds:
            holder["r"].stop()

    runner = _loop(wam, [block], opts.period, tick, on_stop="zero")
    holder["r"] = runner
    summary = runner.run()
    stats.add(summary)
    last = script.mps[-1]
    final_goal = np.asarray(last.goal)
    final = block.tool_position.copy()
    learned_last = np.asarray(skill.goals_[last.label])
    return {
        "sequence": block.sequence,
        "switches": [{"t_s": round(s.t, 3), "mp": s.label,
                      "tool_position": [round(v, 4) for v in s.tool_position]}
                     for s in block.switches],
        "final_tool_position": [round(float(v), 4) for v in final],
        "final_error_m": float(np.linalg.norm(final - final_goal)),
        "final_error_to_learned_goal_m": float(np.linalg.norm(final - learned_last)),
        "completed": bool(block.terminal),
        "sim_seconds": round(summary["ticks"] * opts.period, 3),
    }


# ---------------------------------------------------------------------------------- the run

def run_pipeline(dispatcher: Any, *, options: DemoOptions | None = None,
                 wake_settle: float = 0.06,
                 report: Callable[[str, dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Run the eight steps on an open bus with a lockstep simulated WAM behind it.

    Parameters
    ----------
    dispatcher : wamctl.bus.Dispatcher
    options : DemoOptions, optional
    wake_settle : float
        Seconds to wait after waking pucks.
    report : callable, optional
        ``report(step, partial_result)`` after each step (the CLI's progress lines).

    Returns
    -------
    dict
        ``pucks``, ``robot``, ``gravity_comp``, ``hand``, ``teach``, ``learn``, ``skill_file``,
        ``reproduce``, ``timings`` (wall s per step), ``sim_seconds``, ``loop``.

    Raises
    ------
    ConfigurationError, DiscoveryError, SafetyFault, ControlError, WatchdogError, BusError
    """
    from learning import load_skill, save_skill
    from sim_bus.teacher import ScriptedTeacher, pick_place_script
    from wamctl.dynamics import WamDynamics
    from wamctl.robot.connect import connect

    opts = options or DemoOptions()
    if opts.n_demos < 1:
        raise ConfigurationError("n_demos must be >= 1")
    say = report or (lambda step, payload: None)
    stats = _Stats()
    timings: dict[str, float] = {}
    out: dict[str, Any] = {}
    t_all = time.perf_counter()

    # 1. connect
    t0 = time.perf_counter()
    robot = connect(dispatcher, hand=opts.hand, ft=False, wake_settle=wake_settle)
    wam = robot.wam
    if wam is None or wam.n_dof != 7:
        raise ConfigurationError(f"the demo needs a 7-DOF WAM, found {robot.kind}")
    inv = robot.inventory.as_dict() if robot.inventory is not None else {}
    out["robot"] = robot.kind
    out["pucks"] = [{"id": p["id"], "role": p["role"], "status": p["status"],
                     "version": p["version"]} for p in inv.get("pucks", [])]
    out["zeroed_now"] = bool(robot.zeroed_now)
    hand = robot.hand if opts.hand else None
    dyn = WamDynamics(hand=True)
    timings["connect_s"] = time.perf_counter() - t0
    say("connect", out)

    # 2. gravity compensation (this loop also waits for the pendant's Shift+Activate)
    t0 = time.perf_counter()
    gc = run_gravity_compensation(wam, seconds=opts.gravity_seconds, clock=LockstepClock(),
                                  dynamics=dyn, period=opts.period, activate_timeout=10.0)
    stats.add(gc)
    wam.set_mode(MotorMode.TORQUE)  # the loop ended with MODE IDLE; the arm is still ACTIVE
    out["gravity_comp"] = {"seconds": gc["active_seconds"], "tool_drift_m": gc["tool_drift_m"],
                           "activated_after_s": gc["activated_after_s"]}
    timings["gravity_comp_s"] = time.perf_counter() - t0
    say("gravity_comp", out)

    # 3. hand
    t0 = time.perf_counter()
    out["hand"] = _exercise_hand(wam, hand, dyn, opts.period, stats) if hand is not None else None
    timings["hand_s"] = time.perf_counter() - t0
    say("hand", out)

    # 4. teach
    t0 = time.perf_counter()
    script = pick_place_script(start_noise=opts.start_noise, switch_range=opts.switch_range)
    probe = None
    if hand is not None:
        closed = (out["hand"] or {}).get("closed") or {}
        probe = _HandProbe(hand, float(np.mean(closed.get("radians", [2.4] * 3)[:3])))
    teacher = ScriptedTeacher(wam, dyn, script, seed=opts.seed, hand=_GraspHand(hand),
                              period=opts.period, record_every=opts.record_every,
                              attractor_options=opts.attractor, hand_state=probe)
    recordings = teacher.record(opts.n_demos)
    stats.add(teacher.summary)
    out["teach"] = {
        "demonstrations": len(recordings),
        "samples": int(sum(len(r.time) for r in recordings)),
        "sim_seconds": round(teacher.summary["ticks"] * opts.period, 3),
        "sequences": [r.label_sequence() for r in recordings],
        "switch_fractions": [[round(f, 3) for f in r.switch_fractions] for r in recordings],
        "durations_s": [round(float(r.time[-1]), 3) for r in recordings],
    }
    timings["teach_s"] = time.perf_counter() - t0
    say("teach", out)

    # 5. learn
    t0 = time.perf_counter()
    skill, learn_info = _learn(recordings, script, opts.seed, opts.classifier_params,
                                use_hand=probe is not None)
    out["learn"] = learn_info
    out["learn"]["goal_errors_m"] = {
        "paper": {k: v["error_paper_m"] for k, v in learn_info["per_mp"].items()},
        "mean_baseline": {k: v["error_mean_baseline_m"] for k, v in learn_info["per_mp"].items()},
    }
    timings["learn_s"] = time.perf_counter() - t0
    say("learn", out)

    # 6. save + load
    t0 = time.perf_counter()
    out_dir = Path(opts.out_dir) if opts.out_dir is not None else Path(
        tempfile.mkdtemp(prefix="wamctl-demo-"))
    out_dir.mkdir(parents=True, exist_ok=True)
    path = save_skill(skill, out_dir / SKILL_FILE)
    loaded = load_skill(path)
    same = all(np.allclose(loaded.goals_[k], skill.goals_[k]) for k in skill.goals_)
    out["skill_file"] = {"path": str(path), "bytes": int(Path(path).stat().st_size),
                         "reloaded_goals_equal": bool(same)}
    timings["save_load_s"] = time.perf_counter() - t0
    say("save_load", out)

    # 7. reproduce, from the start position
    t0 = time.perf_counter()
    if hand is not None:
        hand.open(GRASP, wait=False)
    start_err = _move_tool(wam, dyn, np.asarray(script.start), opts.period, stats,
                           attractor=opts.attractor)
    rep = _reproduce(wam, dyn, loaded, script, hand, opts, stats, probe)
    rep["start_error_m"] = start_err
    rep["demonstrated_sequence"] = script.labels
    rep["sequence_matches"] = rep["sequence"] == script.labels
    out["reproduce"] = rep
    timings["reproduce_s"] = time.perf_counter() - t0
    say("reproduce", out)

    wam.safe_stop()
    timings["total_s"] = time.perf_counter() - t_all
    out["timings"] = {k: round(v, 3) for k, v in timings.items()}
    out["loop"] = stats.as_dict()
    out["sim_seconds"] = round(stats.ticks * opts.period, 3)
    out["baseline_note"] = ("end_point_mean: mean of the last tool position of every activation "
                            "(early-switched segments stop short of their goals)")
    return out


class _HandProbe:
    """Hand closure 0 (open) .. 1 (closed): mean inner finger angle / the closed reference."""

    def __init__(self, hand: Any, closed_rad: float) -> None:
        self.hand = hand
        self.scale = 1.0 / max(float(closed_rad), 0.1)

    def __call__(self) -> float:
        q = self.hand.positions()
        return float((q[0] + q[1] + q[2]) / 3.0 * self.scale)


class _GraspHand:
    """The teacher's view of the hand: close/open the three fingers only (spread kept)."""

    def __init__(self, hand: Any) -> None:
        self.hand = hand

    def close(self, wait: bool = False) -> None:
        if self.hand is not None:
            self.hand.close(GRASP, wait=wait)

    def open(self, wait: bool = False) -> None:
        if self.hand is not None:
            self.hand.open(GRASP, wait=wait)

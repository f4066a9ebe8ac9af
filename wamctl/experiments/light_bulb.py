"""Experiment ``light-bulb`` (paper experiment 2): unscrew a bulb and drop it in the bin.

Protocol
--------
1. **Teach** ``demos`` demonstrations (default 3), each in its own lockstep simulator with a
   new holder position (the socket moved by ``U(-HOLDER_SPREAD, HOLDER_SPREAD)`` in x and y)
   and release turns that give 3 or 4 unscrew activations (:func:`release_range_for`): the
   virtual human (:mod:`sim_bus.human_bulb`) pushes the floating arm in teach mode and marks
   approach → (close → unscrew → open → rotate_back)* → close → unscrew → carry → home.
   Three unscrews at least, so the global graph folds the cycle.
2. **Train** one skill per (training set, graph, classifier): every single demonstration,
   every pair, all three (``--training``), :func:`wamctl.playback.train.train_skill`.
3. **Reproduce** ``trials`` times per skill, each in a new simulator with a new holder
   position and release turns giving 2 to 4 unscrews (seeded per trial; the same scenes for
   every skill, so the cells compare on equal ground): the loaded skill plays in the control
   loop over the CAN protocol.

Judge (ground truth, at the tick the active MP changes)
-------------------------------------------------------
A switch ``a → b`` is *right* when ``b`` is the successor the task needs in the world's state
at that moment:

=============  ==========================================================================
from           right successor, and the state it needs
=============  ==========================================================================
approach       close, with the palm over the bulb (glass centre within 3 cm of the palm
               axis: the cage can close)
close          unscrew, with the bulb caged (the scene's grasp latch holds it)
unscrew        open while the bulb is still screwed in, after this unscrew turned it by at
               least half a cycle's turn (earlier is premature); carry once it is loose
               (and caged): carry while screwed in, or open after it came loose, is wrong
open           rotate_back, with the hand open (the cage released)
rotate_back    close, with the palm over the bulb
carry          home, with the bulb over the bin (its centre inside the bin's walls)
home           nothing (the last MP): any later switch is wrong
=============  ==========================================================================

A trial's transitions succeed when every switch is right and the final home is reached
(a run that ends before it, stuck in some MP, failed late). ``transition_success`` is the
fraction of trials whose transitions all succeed; ``switch_success`` (extra key) the fraction
of right switches over all trials. ``task_success``: the bulb lies in the bin at the end.

Deviations to know (see :class:`sim_bus.physics.scenes.bulb.BulbScene`, ``grasp_latch``): the
cage is a latch -- the fingers' MuJoCo contacts with the round glass do not hold it -- and the
goals are in the robot's base frame (the library has no object frame), so the holder moves
by at most ``HOLDER_SPREAD`` (the cage's tolerance), not across the table. Goals are the mean
end points (:data:`GOAL_METHOD`), not the paper's convergence estimate.

What made the reproductions work (each found by watching a failing trial: the world's ground
truth, the active MP and the classifier's inputs at each switch): the classifiers' inputs are
standardized, so a feature the demonstrations hold nearly constant becomes a many-sigma
outlier at the smallest difference -- the spread angle (constant 3.1420, scale 3e-5 rad) and
the holder's x (1 mm spread) flipped close -> unscrew at the first tick; the library now
gives the height alone (``tool_position[2]``, what tells a loose bulb) and the three finger
angles (``hand[0, 1, 2]``). close and open hold the arm's pose (left free, the palm drifted
and tilted while the fingers moved); the human dwells before unscrew and carry
(:data:`sim_bus.human_bulb.MOVE_DELAY`: otherwise close's classifier learned to switch only
once the wrist was already turning); carry owns the position only (the wrist reached home's
orientation mid-carry, and home's goal distance fell below anything a demonstration's carry
showed). What still limits it (measured): when the bulb comes loose early in a turn, the
skill rightly switches unscrew -> carry at once (the hand rises), so its carry starts with
the wrist near palm down -- home's orientation -- while every demonstration's carry began at
the full turn (the human finishes the unscrew step's turn even once the bulb is loose);
home's goal distance is then 0.83 at the carry's first tick and SVM switches to home before
the bin (seed 0, trial scene 1; scene 3 fails at the same switch, not traced). With ONE
demonstration the tool height at the cage has a
spread of about 1 mm, and a reproduction a few mm lower is again an outlier (the single-
demonstration skills switch close -> unscrew at once, measured seed 0).
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from wamctl.experiments.options import ExperimentOptions, training_sets
from wamctl.experiments.report import cell

__all__ = ["DEFAULT_DEMOS", "DEFAULT_TRIALS", "NAME", "judge_switch", "run"]

NAME = "light-bulb"
DEFAULT_DEMOS = 3
DEFAULT_TRIALS = 2
LIBRARY = "light_bulb.toml"
#: The paper's global-graph figures (transition success), Sec. 5.
PAPER = {("global", "svm"): 0.976, ("global", "ivm"): 0.976, ("global", "lr"): 0.929}
#: Holder (socket) nominal position and the half-width of its uniform shift in x, y [m].
SOCKET = (0.6, 0.0, 0.25)
HOLDER_SPREAD = 0.01
#: Unscrew activations of the demonstrations and of the reproductions.
DEMO_CYCLES = (3, 4)
TRIAL_CYCLES = (2, 4)
#: Scene options of every run (the cage latch).
SCENE = {"grasp_latch": True, "glass_mass": 0.25}
#: Scale the classifiers' inputs: unscaled, the 2 cm rise of a loose bulb in the raw
#: ``tool_position`` feature (metres) is invisible to SVM and LR beside the goal-distance
#: features in [0, 1] -- both chose ``open`` at the loose unscrew's end of a demonstration;
#: scaled, both choose ``carry`` there and ``open`` at the screwed-in ends (measured offline).
STANDARDIZE = True
#: Each MP's goal: the mean of its activations' end points. The paper's estimate (the point
#: the trajectories converge to, per task dimension) puts a quaternion component of a turn
#: that passes through the palm-down orientation beyond where every demonstration stopped
#: (rotate_back: 0.843 for ends at 0.823, measured); at the demonstrations' own end the goal
#: distance was then 0.14, not 0, and the reproduction that reached the learned goal stood
#: in rotate_back outside everything its classifier had seen.
GOAL_METHOD = "mean"
#: Learn from one tick in EVERY; simulated seconds a reproduction may take.
EVERY = 5
PLAY_SECONDS = 75.0
#: Bin inner half-sizes [m] (scenes._base.add_bin defaults) and wall height.
BIN_HALF = (0.125, 0.10)
BIN_HEIGHT = 0.12


def library_path() -> Path:
    from wamctl.demo.pipeline import library_path as lp

    return lp(LIBRARY)


def _holder(rng: np.random.Generator) -> list[float]:
    d = rng.uniform(-HOLDER_SPREAD, HOLDER_SPREAD, 2)
    return [SOCKET[0] + float(d[0]), SOCKET[1] + float(d[1]), SOCKET[2]]


# ---------------------------------------------------------------------------------- judge


def bulb_in_bin(world: Any) -> bool:
    """The bulb's centre inside the bin's walls and below their top (ground truth)."""
    p = world.body_pose("bulb")[:3, 3]
    bx, by = (float(v) for v in world.scene.options["bin_pos"])
    return bool(abs(p[0] - bx) < BIN_HALF[0] and abs(p[1] - by) < BIN_HALF[1]
                and p[2] < BIN_HEIGHT)


def bulb_over_bin(world: Any) -> bool:
    p = world.body_pose("bulb")[:3, 3]
    bx, by = (float(v) for v in world.scene.options["bin_pos"])
    return bool(abs(p[0] - bx) < BIN_HALF[0] and abs(p[1] - by) < BIN_HALF[1])


def palm_over_bulb(world: Any) -> bool:
    T = world.tool_pose()
    g = world.body_pose("bulb")[:3, 3] + np.array([0.0, 0.0, 0.058])
    r = T[:3, :3].T @ (g - T[:3, 3])
    return bool(math.hypot(r[0], r[1]) < 0.03)


def judge_switch(prev: str, new: str, *, carried: bool, engaged: bool, grasped: bool,
                 turned: float, min_turn: float, over_bulb: bool, over_bin: bool) -> bool:
    """Whether the switch ``prev → new`` is right in this ground-truth state (the table in
    the module docstring).

    Parameters
    ----------
    prev, new : str
        MP names (``prev`` the one being left).
    carried : bool
        ``carry`` has been active before (unused by the rule: ``home`` is always the last).
    engaged, grasped : bool
        The bulb is screwed in; the cage (grasp latch) holds it.
    turned, min_turn : float
        Turns of the bulb during this unscrew activation, and the least that is not premature.
    over_bulb, over_bin : bool
        The palm over the bulb; the bulb over the bin.
    """
    if prev == "home":
        return False
    if prev == "approach":
        return new == "close" and over_bulb
    if prev == "close":
        return new == "unscrew" and grasped
    if prev == "unscrew":
        if engaged:
            return new == "open" and turned >= min_turn
        return new == "carry" and grasped
    if prev == "open":
        return new == "rotate_back" and not grasped
    if prev == "rotate_back":
        return new == "close" and over_bulb
    if prev == "carry":
        return new == "home" and over_bin
    return False


class _Judge:
    """Watches a reproduction tick by tick: judges each switch, ends the run when it is over."""

    def __init__(self, world: Any, min_turn: float) -> None:
        self.world = world
        self.min_turn = float(min_turn)
        self.active: str | None = None
        self.carried = False
        self.switches: list[dict[str, Any]] = []
        self.turns0 = 0.0
        self.final_since: float | None = None
        self.failures = 0
        self.since = 0.0
        self.stuck = False

    def __call__(self, state: Any, run: Any) -> None:
        mp = run.mode.block.active_mp
        w = self.world
        t = float(state.t)
        if mp is None:
            return
        mp = str(mp)
        sc = w.scene
        turns = sc.state(w)["turns"]
        if mp != self.active:
            if self.active is not None:
                ok = judge_switch(self.active, mp, carried=self.carried, engaged=sc.engaged,
                                  grasped=sc.grasped, turned=turns - self.turns0,
                                  min_turn=self.min_turn, over_bulb=palm_over_bulb(w),
                                  over_bin=bulb_over_bin(w))
                self.switches.append({"t": round(t, 3), "from": self.active, "to": mp,
                                      "ok": ok, "engaged": sc.engaged})
                self.failures += not ok
                if self.active == "home" and self.carried:
                    self.final_since = None
            if mp == "carry":
                self.carried = True
            if mp == "unscrew":
                self.turns0 = turns
            self.active = mp
            self.since = t
            if mp == "home" and self.carried:
                self.final_since = t
        # over: the final home held FINAL_HOLD s, or a failure after the carry (the bulb's
        # fate is sealed), or three failures, or one MP active for STUCK_SECONDS (late)
        if (self.final_since is not None and t - self.final_since >= FINAL_HOLD) or \
                (self.failures and self.carried) or self.failures >= 3 or \
                (self.final_since is None and t - self.since >= STUCK_SECONDS):
            self.stuck = self.final_since is None and t - self.since >= STUCK_SECONDS
            run.quit()

    def result(self) -> dict[str, Any]:
        reached = self.final_since is not None
        n_ok = sum(s["ok"] for s in self.switches)
        return {"switches": self.switches, "switches_ok": n_ok, "switches_n": len(self.switches),
                "reached_end": reached, "stuck_in": self.active if self.stuck else None,
                "transitions_ok": reached and n_ok == len(self.switches)}


#: Seconds the final home must stay active (the hand opened, the bulb fell) to end a trial;
#: seconds one MP may stay active before the trial counts as stuck (late) and ends (the
#: longest MP of a demonstration, the carry, takes about 4 s).
FINAL_HOLD = 2.5
STUCK_SECONDS = 20.0


# ---------------------------------------------------------------------------------- jobs


def teach_job(index: int, seed: int, socket_pos: list[float], release_turns: float,
              rec_dir: str) -> dict[str, Any]:
    """One demonstration in its own simulator; the MCAP path and what the human did."""
    from sim_bus.human_bulb import BulbHuman, bulb_task
    from wamctl.experiments.rig import SimRig
    from wamctl.mp_library import load_library

    lib = load_library(library_path())
    opts = {**SCENE, "socket_pos": tuple(socket_pos), "release_turns": release_turns}
    with SimRig("bulb", scene_options=opts, seed=seed) as rig:
        task = bulb_task(rig.scene, demonstrations=1)
        out = Path(rec_dir) / f"demo{index}"
        res = rig.teach(task, lib, out, seed=seed, human_factory=BulbHuman, timeout=200.0,
                        metadata={"experiment": NAME, "demonstration": index})
        in_bin = bulb_in_bin(rig.world)
        bulb = rig.world.body_pose("bulb")[:3, 3]
        return {"file": res.files[0], "cycles": res.human.cycles[0],
                "release_turns": release_turns, "socket_pos": socket_pos,
                "bulb_in_bin": in_bin, "bulb_final": [round(float(v), 3) for v in bulb],
                "timeouts": res.human.log[0]["timeouts"]}


def trial_job(skill_path: str, seed: int, socket_pos: list[float],
              release_turns: float) -> dict[str, Any]:
    """One reproduction of a skill file in a new simulator; the judge's verdict."""
    from sim_bus.human import PALM_DOWN
    from sim_bus.human_bulb import TURN
    from wamctl.errors import SafetyFault
    from wamctl.experiments.rig import SimRig
    from wamctl.playback.train import load_trained_skill, start_pose

    skill, lib = load_trained_skill(skill_path)
    opts = {**SCENE, "socket_pos": tuple(socket_pos), "release_turns": release_turns}
    with SimRig("bulb", scene_options=opts, seed=seed) as rig:
        st = start_pose(skill)
        pos = st[0] if st is not None else np.array([0.45, 0.0, 0.6])
        q0 = rig.start_joints(pos, PALM_DOWN)
        judge = _Judge(rig.world, min_turn=0.5 * TURN / (2 * math.pi))
        try:
            played = rig.play(skill, lib, q_start=q0, max_seconds=PLAY_SECONDS,
                              final_hold=1.0, on_tick=judge, init_hand=True)
        except SafetyFault as exc:
            # the skill drove the arm into a safety fault (e.g. flung it faster than the
            # velocity limit): a failed trial, named, not a failed experiment
            r = judge.result()
            r.update({"transitions_ok": False, "task_ok": False,
                      "release_turns": release_turns, "sequence": [],
                      "sim_seconds": None, "error": f"{type(exc).__name__}: {exc}"})
            return r
        r = judge.result()
        r.update({"task_ok": bulb_in_bin(rig.world), "release_turns": release_turns,
                  "sequence": played.status["sequence"][:40],
                  "sim_seconds": round(played.summary.get("ticks", 0) * 0.002, 2)})
        return r


# ---------------------------------------------------------------------------------- run


def _train(files: list[str], sets: list[tuple[int, ...]], graphs, classifiers, seed: int,
           skill_dir: Path) -> dict[tuple, str | dict]:
    from wamctl.mp_library import load_library
    from wamctl.playback.train import save_trained_skill, train_skill
    from wamctl.record import load_demonstration

    lib = load_library(library_path())
    demos = [load_demonstration(f, every=EVERY, name=Path(f).stem) for f in files]
    out: dict[tuple, str | dict] = {}
    for ts in sets:
        for g in graphs:
            for c in classifiers:
                key = (ts, g, c)
                try:
                    skill, rep = train_skill([demos[i] for i in ts], lib, graph=g,
                                             classifier=c, seed=seed, loo=False,
                                             standardize=STANDARDIZE,
                                             goal_method=GOAL_METHOD)
                    p = skill_dir / f"bulb_{'-'.join(map(str, ts))}_{g}_{c}.npz"
                    save_trained_skill(skill, p, lib, rep, overwrite=True)
                    out[key] = str(p)
                except Exception as exc:  # a set the learner cannot fit: counted as failures
                    out[key] = {"error": f"{type(exc).__name__}: {exc}"}
    return out


def _trial_summary(k: int, r: dict[str, Any]) -> dict[str, Any]:
    """One reproduction in the report: its scene index, verdicts, and every switch as
    ``"from>to"`` with ``!`` appended where the judge found it wrong."""
    return {"scene": k, "transitions_ok": r["transitions_ok"], "task_ok": r["task_ok"],
            "release_turns": round(r["release_turns"], 3), "stuck_in": r["stuck_in"],
            "error": r.get("error"),
            "switches": [f"{s['from']}>{s['to']}" + ("" if s["ok"] else "!")
                         for s in r["switches"]]}


def _label(ts: tuple[int, ...]) -> str:
    return "+".join(f"demo{i}" for i in ts)


def run(options: ExperimentOptions, pool: Any) -> dict[str, Any]:
    """Teach, train, reproduce, judge; the report (keys of issue 9 item 5 plus ``demos_taught``,
    per cell ``switch_success``, ``trials_run``, and ``by_trial[graph][classifier]``: each
    reproduction after training on all demonstrations, with its switches)."""
    n_demos = options.demos or DEFAULT_DEMOS
    n_trials = options.trials or DEFAULT_TRIALS
    out_dir = Path(options.out_dir) if options.out_dir is not None else Path(
        tempfile.mkdtemp(prefix="wamctl-bulb-"))
    rec_dir, skill_dir = out_dir / "recordings", out_dir / "skills"
    skill_dir.mkdir(parents=True, exist_ok=True)
    from sim_bus.human_bulb import release_range_for

    rng = np.random.default_rng([options.seed, 2])
    lo, hi = release_range_for(DEMO_CYCLES)
    teach = [{"index": i, "seed": int(options.seed * 1000 + i), "socket_pos": _holder(rng),
              "release_turns": float(rng.uniform(lo, hi)), "rec_dir": str(rec_dir)}
             for i in range(n_demos)]
    taught = pool.map(teach_job, teach, desc="teach")
    sets = training_sets(n_demos, options.training)
    skills = _train([t["file"] for t in taught], sets, options.graphs, options.classifiers,
                    options.seed, skill_dir)
    lo, hi = release_range_for(TRIAL_CYCLES)
    scenes = [{"seed": int(options.seed * 1000 + 500 + k), "socket_pos": _holder(rng),
               "release_turns": float(rng.uniform(lo, hi))} for k in range(n_trials)]
    jobs, keys = [], []
    for key, path in skills.items():
        if isinstance(path, str):
            for sc in scenes:
                jobs.append({"skill_path": path, **sc})
                keys.append(key)
    results = pool.map(trial_job, jobs, desc="trials")
    by_key: dict[tuple, list[dict]] = {}
    for key, r in zip(keys, results, strict=True):
        by_key.setdefault(key, []).append(r)

    def cell_of(key: tuple) -> dict[str, Any]:
        rs = by_key.get(key, [])
        g, c = key[1], key[2]
        paper = PAPER.get((g, c)) if len(key[0]) == n_demos else None
        if not rs:  # training failed: every trial of this cell fails
            err = skills[key]["error"] if isinstance(skills[key], dict) else None
            return cell(0.0, 0.0, paper, switch_success=0.0, trials_run=0, error=err)
        n = len(rs)
        sw_n = sum(r["switches_n"] for r in rs)
        return cell(sum(r["transitions_ok"] for r in rs) / n, sum(r["task_ok"] for r in rs) / n,
                    paper, switch_success=(sum(r["switches_ok"] for r in rs) / sw_n
                                           if sw_n else 0.0), trials_run=n)

    every = tuple(range(n_demos))
    results_all = {g: {c: cell_of((every, g, c)) for c in options.classifiers}
                   for g in options.graphs}
    by_trial = {g: {c: [_trial_summary(k, r) for k, r in enumerate(by_key.get((every, g, c), []))]
                    for c in options.classifiers} for g in options.graphs}
    by_set = {_label(ts): {g: {c: cell_of((ts, g, c)) for c in options.classifiers}
                           for g in options.graphs} for ts in sets if ts != every}
    return {"experiment": NAME, "seed": options.seed, "demos": n_demos, "trials": n_trials,
            "results": results_all, "by_training_set": by_set, "by_trial": by_trial,
            "demos_taught": [{k: v for k, v in t.items() if k != "file"} for t in taught],
            "trial_scenes": scenes, "out_dir": str(out_dir),
            "conditions": {"holder_spread_m": HOLDER_SPREAD, "demo_cycles": DEMO_CYCLES,
                           "trial_cycles": TRIAL_CYCLES, "scene": SCENE,
                           "play_seconds": PLAY_SECONDS, "workers": pool.workers,
                           "pool": pool.kind}}


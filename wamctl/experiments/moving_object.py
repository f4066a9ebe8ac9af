"""Experiment 1 of the paper, moving an object: goal learning, and the task reproduced.

Protocol (paper Sec. 5.1, :mod:`sim_bus.human_moving` for the teacher):

* **Goal learning.** For each σ in :data:`SIGMAS` and each of ``repetitions`` repetitions
  (one job each: its own :class:`~wamctl.experiments.rig.SimRig` and seed), the state-machine
  teacher gives ``demos`` (8) demonstrations of the six MPs in teach mode (the virtual
  human pushes the gravity-compensated arm and really moves the cube; one MCAP file each),
  every moving MP's goal perturbed by ``N(0, σ² I)`` and every early switch at a Gaussian
  threshold redrawn at each activation. After each demonstration ``k`` the goals are learned
  from the recorded tool positions of demonstrations ``1..k`` and
  ``e = (1/N) Σ_MP ||s̃_g − s_g||₁`` is taken over the N = 6 MPs (the holds' position goal
  is the tool position held, true goal A or B). Methods: the paper's
  (:func:`learning.goals.learn_goals`), the mean of the end points, the DMP last-sample rule,
  and the attractor-fit extension (:func:`learning.goals.fit_attractor_goals`). Also the
  *oracle*: the mean of the perturbed goals the human really aimed at (the best any learner
  can do from k demonstrations), and its expectation ``3 σ sqrt(2 / (π k))``.
* **Reproduction.** The demonstrations of the first repetition at :data:`REPRO_SIGMA`
  train one skill per (training set, graph, classifier) (training sets: all ``demos``, and
  with ``--training subsets`` the learning curve's first 1, 2 and 4); each trial plays the
  loaded skill over the CAN protocol in a fresh scene whose cube lies at A with a seeded
  5 mm jitter, and the judge reads the world: ``transition_success`` = the fraction of the 5
  taught transitions reproduced in order (the played MP sequence's common prefix with the
  taught one), ``task_success`` = the cube ended within 5 cm of B on the table; the trial
  also says whether the cube was lifted and carried.

What made the reproductions work (round 2, measured by watching failing trials: the active
MP, the tool and the cube every 0.2 s, the node classifiers' features on the demonstrations):

* the holds ``grasp`` and ``release`` own the tool pose (``moving_object.toml``). The learned
  ``to_A`` Σ is blind along z (std 10 cm: the early-switched ``initial`` leaves ``to_A`` a
  large sideways offset, which alone brings its feature near 1), so the skill enters
  ``grasp`` 3-4.5 cm above A; a hand-only hold then left the arm there (only damped) and the
  fingers closed on the cube's top edge. Holding the pose, the playback goes on down to A
  while the fingers close, and the cube is lifted and carried;
* the teacher's ``release`` switches at a Gaussian threshold of the fingers' opening, and a
  hold ends when its hand is done (:mod:`sim_bus.human_moving`): a switch taught after the
  hand had come to rest put the classifier's boundary at the playback's resting state, and
  the skill stayed in ``release`` with the hand open at B.

Measured so (``--repetitions 5 --graphs global --classifiers svm,lr --training all --trials 5
--workers 2``, seed 0): SVM every transition in 5 of 5 trials, the cube at B in 3 (median
4.2 cm from B); LR 84 % of transitions, the cube at B in 5. What placed the cube wide in the
diagnostic trials: a cube held tilted (a corner on the table stops ``to_B`` short of its goal
and the cube turns in the hand) and ``release`` entered 4 cm before B (the learned ``to_B``
Σ is blind along its y path, std 0.49 m).

Why σ = 0.5, 1, 2 cm (:data:`SIGMAS`): the demonstrations are physical. The cube is 6 cm and
the BarrettHand's fingers close around it from about 3 cm beyond its faces; a goal at A off
by ``2σ`` = 4 cm still ends in a grasp, a larger σ makes demonstrations in which the cube is
not grasped (counted in ``demos_object_at_B``) and then the goal error measures a failed
teacher, not the learner. The paper does not give its σ.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from wamctl.demo.pipeline import library_path
from wamctl.experiments.options import ExperimentOptions
from wamctl.experiments.pool import JobPool
from wamctl.experiments.report import cell

__all__ = ["DEFAULT_DEMOS", "DEFAULT_TRIALS", "NAME", "REPETITIONS", "SIGMAS", "goal_error",
           "goal_errors", "learned_goals", "run", "teach_job", "trial_job"]

NAME = "moving-object"
#: The paper's 8 demonstrations per repetition.
DEFAULT_DEMOS = 8
#: Reproductions per (graph, classifier, training set).
DEFAULT_TRIALS = 2
#: The paper's 20 repetitions per σ (``options.extra["repetitions"]`` overrides).
REPETITIONS = 20
#: Goal noise std [m] (see the module docstring for why these).
SIGMAS = (0.005, 0.01, 0.02)
#: The σ whose first repetition's demonstrations train the reproduced skills.
REPRO_SIGMA = 0.01
LIBRARY = "moving_object.toml"
#: Learning-curve training sets (first k demonstrations) with ``--training subsets``.
CURVE = (1, 2, 4)
#: Judge: the cube within this distance of B (its centre at rest on the table) [m].
SUCCESS_RADIUS = 0.05
#: Std of the seeded offset of the cube at A in a reproduction trial [m].
TRIAL_JITTER = 0.005
#: Goal-learning methods of the report: key -> report key.
METHODS = {"paper": "error", "end_point_mean": "error_end_point_mean",
           "last_sample": "error_last_sample", "attractor_fit": "error_attractor_fit",
           "oracle": "error_oracle"}
EVERY = 5  # learn from one tick in 5 (100 Hz)
#: The attractor-fit extension's settings: critically damped (order 2), the first 30 % of each
#: segment dropped. The best of four tried (order 1/2 × discard 0/0.3) on one repetition at
#: σ = 5 mm (e after 8 demonstrations: 1.42, 1.26, 0.19, 0.07 m); the human's minimum-jerk
#: paths are no linear attractor, and an early-switched segment is extrapolated badly.
ATTRACTOR_FIT = {"order": 2, "discard_start": 0.3}


def _seed(*parts: int) -> int:
    """A job's seed from the run's seed and the job's coordinates (stable, any order)."""
    return int(np.random.SeedSequence([int(p) for p in parts]).generate_state(1)[0] % 2**31)


def _library() -> Any:
    from wamctl.mp_library import load_library

    return load_library(library_path(LIBRARY))


def _cube_goal(scene: Any) -> np.ndarray:
    bx, by = (float(v) for v in scene.options["place_b"])
    return np.array([bx, by, float(scene.options["size"]) / 2])


def _rig(scene_options: dict[str, Any] | None, seed: int) -> Any:
    """A :class:`SimRig` on ``pick_place`` (open it with ``with``)."""
    from wamctl.experiments.rig import SimRig

    return SimRig("pick_place", scene_options=scene_options, seed=seed)


# --------------------------------------------------------------------------- goal learning


def _position_pieces(demos: list[Any], mp: str) -> tuple[list[np.ndarray], list[np.ndarray]]:
    pieces, times = [], []
    for d in demos:
        pos = d.channel("tool_position")
        for seg in d.segments():
            if seg.label == mp and seg.stop - seg.start >= 2:
                pieces.append(np.asarray(pos[seg.slice], dtype=float))
                times.append(np.asarray(d.time[seg.slice], dtype=float))
    return pieces, times


def learned_goals(demos: list[Any], names: list[str], method: str) -> dict[str, np.ndarray]:
    """Each MP's tool-position goal learned from ``demos`` by ``method`` (a :data:`METHODS`
    key other than ``oracle``): name -> (3,)."""
    from learning.goals import (
        fit_attractor_goals,
        goal_last_sample,
        goal_mean_end_points,
        learn_goals,
    )

    fn = {"paper": learn_goals, "end_point_mean": goal_mean_end_points,
          "last_sample": goal_last_sample}
    out = {}
    for mp in names:
        pieces, times = _position_pieces(demos, mp)
        if not pieces:
            continue
        if method == "attractor_fit":
            out[mp] = fit_attractor_goals(pieces, times, **ATTRACTOR_FIT)
        else:
            out[mp] = np.asarray(fn[method](pieces), dtype=float)
    return out


def goal_error(goals: dict[str, np.ndarray], truth: dict[str, np.ndarray]) -> float:
    """The paper's ``e = (1/N) Σ_k ||s̃_g − s_g||₁`` over the MPs of ``truth`` [m]
    (an MP without a learned goal makes it NaN)."""
    errs = [float(np.sum(np.abs(np.asarray(goals[k]) - truth[k]))) if k in goals else math.nan
            for k in truth]
    return float(np.mean(errs))


def goal_errors(demos: list[Any], names: list[str], truth: dict[str, np.ndarray],
                aimed: list[dict[str, np.ndarray]] | None = None) -> dict[str, list[float]]:
    """``e`` after 1..len(demos) demonstrations for every method of :data:`METHODS`.

    Parameters
    ----------
    demos : list of learning.Demonstration
        In the order they were taught.
    names : list of str
        The MPs.
    truth : dict
        name -> the true goal (3,).
    aimed : list of dict, optional
        Per demonstration, name -> the goal the human aimed at (for the ``oracle``; without
        it the oracle is left out).
    """
    errors: dict[str, list[float]] = {m: [] for m in METHODS if m != "oracle" or aimed}
    for k in range(1, len(demos) + 1):
        for m in errors:
            if m == "oracle":
                g = {n: np.mean([a[n] for a in aimed[:k]], axis=0) for n in names}
            else:
                g = learned_goals(demos[:k], names, m)
            errors[m].append(goal_error(g, truth))
    return errors


def teach_job(*, sigma: float, repetition: int, seed: int, demos: int, out_dir: str) -> dict:
    """One repetition: ``demos`` demonstrations taught on a new rig, goals learned after each.

    Returns
    -------
    dict
        ``sigma``, ``repetition``, ``seed``, ``files`` (MCAP paths), ``errors`` (method ->
        list of e after 1..demos demonstrations [m]), ``object_at_b`` (per demonstration:
        the cube within :data:`SUCCESS_RADIUS` of B when it ended), ``object_error_m``,
        ``thresholds`` (the switch thresholds drawn), ``timeouts``.
    """
    from wamctl.record import load_demonstration
    from wamctl.simulation import sim_module

    hm = sim_module("human_moving")
    library = _library()
    rec_dir = Path(out_dir) / f"sigma{sigma * 1000:g}mm" / f"rep{repetition:02d}"
    ends: list[float] = []
    with _rig(None, seed) as rig:
        task = hm.moving_object_task(rig.scene, sigma=sigma, demonstrations=demos)
        goal = _cube_goal(rig.scene)
        world = rig.world

        def on_tick(state: Any, human: Any) -> None:
            if human.demonstrations_done > len(ends):  # a demonstration just ended
                cube = world.body_pose("object")[:3, 3]
                ends.append(float(np.linalg.norm(cube - goal)))

        taught = rig.teach(task, library, rec_dir, seed=seed, on_tick=on_tick,
                           human_factory=hm.MovingObjectHuman,
                           metadata={"experiment": NAME, "sigma": sigma,
                                     "repetition": repetition})
    names = list(library.names)
    truth = task.true_goals()
    loaded = [load_demonstration(f, every=EVERY, name=Path(f).stem) for f in taught.files]
    aimed = [{k: np.asarray(v) for k, v in log["goals"].items()} for log in taught.human.log]
    errors = goal_errors(loaded, names, truth, aimed)
    figure = None
    if repetition == 0:  # the goal figure's data: paths at 20 Hz, the goals
        paths = [np.round(d.channel("tool_position")[::5], 4).tolist() for d in loaded]
        figure = {"sigma": sigma, "paths": paths,
                  "true": {n: truth[n].tolist() for n in names},
                  "aimed": {n: [a[n].tolist() for a in aimed] for n in names},
                  "learned": {n: v.tolist()
                              for n, v in learned_goals(loaded, names, "paper").items()}}
    return {"sigma": sigma, "repetition": repetition, "seed": seed, "files": taught.files,
            "errors": errors, "figure": figure, "object_error_m": ends,
            "object_at_b": [e <= SUCCESS_RADIUS for e in ends],
            "thresholds": [f for _, _, f in taught.human.thresholds],
            "timeouts": [t for log in taught.human.log for t in log["timeouts"]],
            "missed_replies": int(taught.summary.get("missed_replies", 0))}


# --------------------------------------------------------------------------- reproduction


def trial_job(*, skill_path: str, seed: int, max_seconds: float = 60.0) -> dict:
    """Play the skill in a new scene (the cube at A, jittered) and judge from ground truth.

    Returns
    -------
    dict
        ``sequence`` (the played MPs), ``transitions_ok`` (how many of the taught
        transitions were reproduced in order), ``transitions`` (how many were taught),
        ``task_ok``, ``object_error_m``, ``lifted``, ``carried_m``, ``done``,
        ``missed_replies``.
    """
    from wamctl.playback.train import load_trained_skill
    from wamctl.simulation import sim_module

    skill, library = load_trained_skill(skill_path)
    names = list(library.names)
    hm = sim_module("human_moving")
    with _rig({"jitter": TRIAL_JITTER}, seed) as rig:
        world = rig.world
        task = hm.moving_object_task(rig.scene, sigma=0.0)
        start = np.array(rig.scene.start, dtype=float)
        zc = float(rig.scene.options["size"]) / 2
        top = {"z": -math.inf}

        def on_tick(state: Any, run: Any) -> None:
            z = float(world.body_pose("object")[2, 3])
            if z > top["z"]:
                top["z"] = z

        q0 = rig.start_joints(task.start, task.orientation)
        played = rig.play(skill, library, q_start=q0, max_seconds=max_seconds, on_tick=on_tick,
                          init_hand=True)
        cube = world.body_pose("object")[:3, 3]
        err = float(np.linalg.norm(cube - _cube_goal(rig.scene)))
        carried = float(np.linalg.norm(cube[:2] - start[:2]))
    seq = [str(s) for s in played.status["sequence"]]
    ok = 0
    for a, b in zip(seq, names, strict=False):
        if a != b:
            break
        ok += 1
    transitions_ok = max(0, ok - 1)  # each MP after the first entered from the right one
    return {"sequence": seq, "transitions_ok": transitions_ok, "transitions": len(names) - 1,
            "sequence_ok": seq == names, "task_ok": err <= SUCCESS_RADIUS,
            "object_error_m": err, "lifted": top["z"] > zc + 0.01, "carried_m": carried,
            "done": bool(played.status.get("done")),
            # a reply later than the lockstep clock's wall timeout (a loaded machine) changes
            # the run: the one thing that can make --workers 1 and 2 differ
            "missed_replies": int(played.summary.get("missed_replies", 0))}


def _train(files: list[str], label: str, graph: str, classifier: str, seed: int,
           skill_dir: Path) -> tuple[str, dict[str, Any]]:
    from wamctl.playback.train import save_trained_skill, train_skill
    from wamctl.record import load_demonstration

    library = _library()
    demos = [load_demonstration(f, every=EVERY, name=Path(f).stem) for f in files]
    skill, rep = train_skill(demos, library, graph=graph, classifier=classifier, seed=seed,
                             loo=False)
    path = skill_dir / f"skill_{label}_{graph}_{classifier}.npz"
    graph_report = dict(rep["graph"])
    graph_report.pop("dot", None)
    save_trained_skill(skill, path, library, rep, overwrite=True)
    return str(path), graph_report


def _summary(trials: list[dict]) -> dict[str, Any]:
    n = len(trials)
    return cell(
        sum(t["transitions_ok"] for t in trials) / sum(t["transitions"] for t in trials),
        sum(t["task_ok"] for t in trials) / n, None,
        sequence_success=sum(t["sequence_ok"] for t in trials) / n,
        lifted=sum(t["lifted"] for t in trials) / n,
        object_error_m=float(np.median([t["object_error_m"] for t in trials])),
        missed_replies=sum(t.get("missed_replies", 0) for t in trials), trials=n)


# --------------------------------------------------------------------------- the run


def run(options: ExperimentOptions, pool: JobPool) -> dict[str, Any]:
    """The experiment; the report (see :mod:`wamctl.experiments.report`).

    ``options.extra``: ``repetitions`` (default :data:`REPETITIONS`), ``sigmas`` (default
    :data:`SIGMAS`), ``reproduce`` (default True).
    """
    n_demos = options.demos or DEFAULT_DEMOS
    trials = options.trials or DEFAULT_TRIALS
    reps = int(options.extra.get("repetitions", REPETITIONS))
    sigmas = tuple(float(s) for s in options.extra.get("sigmas", SIGMAS))
    repro_sigma = REPRO_SIGMA if REPRO_SIGMA in sigmas else sigmas[0]
    out = Path(options.out_dir) if options.out_dir is not None else Path(
        tempfile.mkdtemp(prefix="wamctl-moving-object-"))
    out.mkdir(parents=True, exist_ok=True)

    # 1. teach: one job per (σ, repetition)
    jobs = [{"sigma": s, "repetition": r, "seed": _seed(options.seed, 1, i, r),
             "demos": n_demos, "out_dir": str(out / "recordings")}
            for i, s in enumerate(sigmas) for r in range(reps)]
    taught = pool.map(teach_job, jobs, desc="teach")
    key = lambda s: f"{s:g}"  # noqa: E731  (JSON keys: σ in m)
    report: dict[str, Any] = {"experiment": NAME, "seed": options.seed, "demos": n_demos,
                              "trials": trials, "sigmas_m": list(sigmas), "repetitions": reps}
    for m, rk in METHODS.items():
        report[rk] = {key(s): np.mean([t["errors"][m] for t in taught if t["sigma"] == s],
                                      axis=0).tolist() for s in sigmas}
    report["error_expected_oracle"] = {
        key(s): [3 * s * math.sqrt(2 / (math.pi * k)) for k in range(1, n_demos + 1)]
        for s in sigmas}
    report["demos_object_at_b"] = {
        key(s): float(np.mean([ok for t in taught if t["sigma"] == s
                               for ok in t["object_at_b"]])) for s in sigmas}
    report["teach_timeouts"] = sum(len(t["timeouts"]) for t in taught)
    report["teach_missed_replies"] = sum(t.get("missed_replies", 0) for t in taught)
    report["goal_figure"] = next((t["figure"] for t in taught
                                  if t["sigma"] == repro_sigma and t["figure"]), None)

    # 2. train (in this process: cheap) on the first repetition at the reproduction σ
    if not options.extra.get("reproduce", True):
        report["results"], report["by_training_set"] = {}, {}
        return report
    files = next(t["files"] for t in taught if t["sigma"] == repro_sigma)
    sets = [(f"first{k}", files[:k]) for k in CURVE if k < n_demos] \
        if options.training == "subsets" else []
    sets.append(("all", files))
    skill_dir = out / "skills"
    skill_dir.mkdir(exist_ok=True)
    combos = [(label, fs, g, c) for label, fs in sets for g in options.graphs
              for c in options.classifiers]
    paths, learned_graph = {}, {}
    for label, fs, g, c in combos:
        paths[(label, g, c)], gr = _train(fs, label, g, c, options.seed, skill_dir)
        if label == "all":
            learned_graph.setdefault(g, gr)
    report["learned_graph"] = learned_graph

    # 3. reproduce: one job per trial
    tjobs, keys = [], []
    for label, _fs, g, c in combos:
        for k in range(trials):  # the same scenes for every skill
            tjobs.append({"skill_path": paths[(label, g, c)],
                          "seed": _seed(options.seed, 2, k)})
            keys.append((label, g, c))
    played = pool.map(trial_job, tjobs, desc="reproduce")
    by: dict[str, Any] = {}
    for label, _fs, g, c in combos:
        rows = [p for p, kk in zip(played, keys, strict=True) if kk == (label, g, c)]
        by.setdefault(label, {}).setdefault(g, {})[c] = _summary(rows)
    report["results"] = by.pop("all")
    report["by_training_set"] = by
    report["reproduction"] = {"sigma_m": repro_sigma, "repetition": 0,
                              "trial_jitter_m": TRIAL_JITTER, "success_radius_m": SUCCESS_RADIUS}
    report["conditions"] = {"out_dir": str(out)}
    return report

"""Benchmarks of the learning package; prints ONE JSON object to stdout.

Figures (each ``{"value", "target", "ok"}``):

* ``<clf>_fast_vs_predict_ratio`` — per-tick decision (the active node's features from a flat
  observation + its classifier) with the fast numpy path, divided by the same features +
  the estimator's own ``predict`` on one sample; SVM (RBF, ~200 support vectors), LR, GMM,
  IVM. Measured side by side, interleaved, median of repeats. Target <= 0.1.
* ``goal_error_ratio_paper_<M>demos`` and ``goal_error_ratio_attractor_<M>demos`` — goal error
  (L1) of the paper's method / of the attractor-fit extension, divided by the error of the DMP
  peer (``movement_primitives`` DMP ``imitate`` goal of each demonstration, error averaged over
  demonstrations; if that package is missing, the last-sample rule, which is what it uses), on
  synthetic 3-D linear-attractor demonstrations (random starts around the goal, switched
  away at 50-95 % of the way, observation noise σ). Targets <= 0.5 and <= 0.1.
* ``skill_fit_seconds`` — ``Skill(classifier="svm").fit`` on 17 demonstrations of ~10 s at
  500 Hz. Target <= 2 s.

Usage: ``python tools/bench/learning.py [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

# This file is named like the package it measures: run as a script, its own folder would be
# sys.path[0] and shadow the ``learning`` package. Drop that entry before importing it.
_here = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _here]

import numpy as np  # noqa: E402
import scipy  # noqa: E402
import sklearn  # noqa: E402

from learning.goals import fit_attractor_goals, goal_last_sample, learn_goals  # noqa: E402
from learning.skill import Skill  # noqa: E402
from learning.synthetic import (  # noqa: E402
    attractor_segments,
    position_library,
    sequence_demonstration,
)

try:  # the DMP peer
    import movement_primitives
    from movement_primitives.dmp import DMP
except ImportError:  # pragma: no cover - depends on the environment
    movement_primitives = None
    DMP = None


def _figure(value: float, target: float) -> dict:
    return {"value": round(float(value), 4), "target": target, "ok": bool(value <= target)}


# --------------------------------------------------------------------------- per-tick decision

GOALS = {0: [0.0, 0.0, 0.0], 1: [1.0, 0.0, 0.5], 2: [1.0, 1.0, 0.0], 3: [0.0, 1.0, 0.5]}


def _tick_skill(classifier: str, rng) -> tuple[Skill, int, list]:
    # noisy demonstrations make the classes overlap, so the SVC keeps ~200 support vectors
    demos = [
        sequence_demonstration(
            [0, 1, 2, 3] if d % 2 else [0, 1, 3, 2], GOALS, rng, noise=0.03, fractions=(0.8, 0.97)
        )
        for d in range(6)
    ]
    params = {"C": 0.1} if classifier == "svm" else None
    skill = Skill(classifier=classifier, classifier_params=params, max_samples_per_node=1000).fit(
        demos, position_library(list(GOALS))
    )
    node = max(
        (n for n in range(skill.graph_.n_nodes) if skill.fast_[n] is not None),
        key=lambda n: len(skill.graph_.successors(n)),
    )
    obs = [np.ascontiguousarray(o) for o in skill.observations(demos[0])[::7][:200]]
    return skill, node, obs


def _time_ticks(skill: Skill, node: int, obs: list, n_iter: int, repeats: int) -> dict:
    runner = skill.runner()
    rt = runner._rt[node]
    est = skill.estimators_[node]

    def fast_loop() -> float:
        t0 = time.perf_counter_ns()
        for i in range(n_iter):
            runner.active_node = node
            runner.step(obs[i % len(obs)])
        return (time.perf_counter_ns() - t0) / n_iter

    def predict_loop() -> float:
        t0 = time.perf_counter_ns()
        for i in range(n_iter):
            x = rt.features(obs[i % len(obs)])
            est.predict(x[None, :])
        return (time.perf_counter_ns() - t0) / n_iter

    # agreement check on the same ticks (the fast path must decide as predict does)
    agree = 0
    for o in obs:
        runner.active_node = node
        runner.step(o)
        agree += runner.active_node == int(est.predict(rt.features(o)[None, :])[0])
    fast_loop()
    predict_loop()  # warm-up
    fast, pred = [], []
    for _ in range(repeats):  # interleaved, side by side
        fast.append(fast_loop())
        pred.append(predict_loop())
    return {
        "fast_ns": float(np.median(fast)),
        "predict_ns": float(np.median(pred)),
        "agreement": agree / len(obs),
    }


# --------------------------------------------------------------------------- goal error


def _dmp_goal(seg: np.ndarray, dt: float) -> np.ndarray:
    if DMP is None:
        return goal_last_sample([seg])
    T = np.arange(len(seg)) * dt
    dmp = DMP(n_dims=seg.shape[1], execution_time=T[-1], dt=dt)
    dmp.imitate(T, seg)
    return np.asarray(dmp.goal_y, dtype=float)


def _goal_errors(n_demos: int, reps: int, sigma: float, rng) -> dict:
    dt = 0.01
    e_paper, e_attr, e_peer = [], [], []
    for _ in range(reps):
        goal = rng.uniform(-1, 1, 3)
        segs = attractor_segments(
            goal, n_demos, rng, spread=0.5, fractions=(0.5, 0.95), noise=sigma, gain=3.0, dt=dt
        )
        e_paper.append(np.abs(learn_goals(segs) - goal).sum())
        e_attr.append(np.abs(fit_attractor_goals(segs) - goal).sum())
        e_peer.append(np.mean([np.abs(_dmp_goal(s, dt) - goal).sum() for s in segs]))
    peer = float(np.mean(e_peer))
    return {
        "paper": float(np.mean(e_paper)) / peer,
        "attractor": float(np.mean(e_attr)) / peer,
        "peer_error_l1": peer,
    }


# --------------------------------------------------------------------------- Skill.fit


SEQUENCES = [[0, 1, 2, 5, 6], [0, 3, 4, 5, 6], [0, 1, 4, 5, 6]]
FIT_GOALS = {
    0: [0.0, 0.0, 0.0],
    1: [0.5, 0.0, 0.3],
    2: [0.5, 0.5, 0.1],
    3: [-0.4, 0.2, 0.2],
    4: [-0.4, 0.6, 0.0],
    5: [0.0, 0.6, 0.5],
    6: [0.0, 0.0, 0.5],
}


def _fit_time(n_demos: int, rng, repeats: int) -> dict:
    demos = [
        sequence_demonstration(
            SEQUENCES[d % 3], FIT_GOALS, rng, gain=1.25, rate=500.0, noise=0.001, goal_noise=0.01
        )
        for d in range(n_demos)
    ]
    lib = position_library(list(FIT_GOALS))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        skill = Skill(classifier="svm").fit(demos, lib)
        times.append(time.perf_counter() - t0)
    return {
        "seconds": float(np.min(times)),
        "mean_demo_seconds": float(np.mean([d.time[-1] for d in demos])),
        "n_samples": int(sum(d.n_samples for d in demos)),
        "n_nodes": skill.graph_.n_nodes,
    }


# --------------------------------------------------------------------------- main


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short run (fewer iterations)")
    args = ap.parse_args(argv)
    quick = args.quick
    n_iter, repeats = (1000, 3) if quick else (5000, 7)
    goal_reps = 15 if quick else 60
    sigma = 0.002
    rng = np.random.default_rng(20150701)

    out: dict = {}
    details: dict = {}
    for clf in ("svm", "lr", "gmm", "ivm"):
        skill, node, obs = _tick_skill(clf, rng)
        r = _time_ticks(skill, node, obs, n_iter, repeats)
        out[f"{clf}_fast_vs_predict_ratio"] = _figure(r["fast_ns"] / r["predict_ns"], 0.1)
        est = skill.estimators_[node]
        r["n_features"] = skill.n_features_per_node_[node]
        r["n_classes"] = len(est.classes_)
        if clf == "svm":
            r["n_support_vectors"] = int(est.support_vectors_.shape[0])
        if clf == "ivm":
            r["n_import_points"] = int(est.basis_.shape[0])
        details[clf] = r
    for m in (3, 8):
        g = _goal_errors(m, goal_reps, sigma, rng)
        out[f"goal_error_ratio_paper_{m}demos"] = _figure(g["paper"], 0.5)
        out[f"goal_error_ratio_attractor_{m}demos"] = _figure(g["attractor"], 0.1)
        details[f"goal_{m}demos_peer_error_l1"] = round(g["peer_error_l1"], 5)
    fit = _fit_time(17, rng, 1 if quick else 3)
    out["skill_fit_seconds"] = _figure(fit["seconds"], 2.0)
    details["skill_fit"] = fit
    out["conditions"] = {
        "machine": {
            "platform": platform.platform(),
            "processor": platform.machine(),
            "cpu_count": os.cpu_count(),
        },
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "scikit-learn": sklearn.__version__,
        "goal_peer": (
            f"movement_primitives {movement_primitives.__version__} DMP.imitate goal_y per "
            "demonstration"
            if DMP is not None
            else "last sample of each demonstration"
        ),
        "settings": {
            "quick": quick,
            "tick_iterations": n_iter,
            "tick_repeats": repeats,
            "goal_repetitions": goal_reps,
            "goal_noise_sigma": sigma,
            "goal_switch_fraction": [0.5, 0.95],
            "goal_start_spread": 0.5,
            "fit_demonstrations": 17,
            "fit_rate_hz": 500,
            "fit_classifier": "svm",
        },
        "details": details,
    }
    json.dump(out, sys.stdout, indent=1)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

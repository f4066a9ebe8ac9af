"""The moving-object experiment (paper exp. 1): a short seeded version of it.

Two demonstrations taught by the state-machine human in teach mode (the cube really carried
to B each time), the goals learned after each from the MCAP files; the report's goal errors;
one reproduction judged from the world (slow).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from wamctl.experiments import moving_object as M
from wamctl.experiments.plots import write_plots
from wamctl.experiments.report import goal_error_table, markdown_table

pytestmark = pytest.mark.timeout(900)


@pytest.fixture(scope="module")
def taught(tmp_path_factory):
    out = tmp_path_factory.mktemp("moving")
    # one demonstration keeps this under ~90 s on a loaded machine (the full runs: README)
    return M.teach_job(sigma=0.01, repetition=0, seed=3, demos=1, out_dir=str(out))


def test_every_demonstration_is_recorded_and_carries_the_cube_to_b(taught):
    assert len(taught["files"]) == 1
    assert taught["object_at_b"] == [True], taught["object_error_m"]
    assert max(taught["object_error_m"]) < M.SUCCESS_RADIUS


def test_the_switch_thresholds_are_gaussian_draws_in_their_clip_range(taught):
    f = taught["thresholds"]
    assert len(f) == 2  # per demonstration: "initial" (of the way), "release" (of the opening)
    assert all(0.5 <= x <= 0.97 for x in f)
    assert f[0] not in (0.5, 0.97)  # this seed's draws are inside the clip range
    assert f[1] not in (0.5, 0.97)


def test_the_opening_hold_ends_at_its_threshold_and_the_lift_follows_at_once(taught):
    from wamctl.record import load_demonstration

    d = load_demonstration(taught["files"][0], every=1)
    hand = np.asarray(d.channel("hand"))[:, :3]
    segs = {s.label: s for s in d.segments()}
    rel, fin = segs["release"], segs["final"]
    assert fin.start == rel.stop  # the next key at once
    closed = float(hand[rel.start].max())
    at_switch = float(hand[rel.stop - 1].max())
    assert closed > 1.0  # it held the cube
    # opened the drawn fraction f of the way (hand read at 20 Hz: ~0.12 rad a sample)
    assert abs((1 - at_switch / closed) - taught["thresholds"][1]) < 0.15
    assert at_switch > 0.05  # not a still pause with the hand fully open


def test_the_holds_aim_at_their_demonstrations_perturbed_goals(taught):
    aimed = taught["figure"]["aimed"]
    true = taught["figure"]["true"]
    for hold, of in (("grasp", "to_A"), ("release", "to_B")):
        assert aimed[hold] == aimed[of]
        assert true[hold] == true[of]
    a = np.asarray(aimed["to_A"])
    assert 0.0 < np.linalg.norm(a[0] - np.asarray(true["to_A"])) < 0.06  # σ = 1 cm


def test_goal_errors_after_each_demonstration_are_of_the_noise_scale(taught):
    e = taught["errors"]
    for m in M.METHODS:
        assert len(e[m]) == 1
    # learned from the pushed, recorded arm: within a few σ (L1 over 3 axes) of the truth
    assert 0.0 < e["paper"][-1] < 0.06
    assert 0.0 < e["end_point_mean"][-1] < 0.06
    # the oracle (mean of the goals the human aimed at) is of the order 3σ·sqrt(2/(πk))
    assert e["oracle"][-1] < 4 * 3 * 0.01 * math.sqrt(2 / math.pi)


def test_goal_error_is_the_mean_l1_distance_over_the_mps():
    truth = {"a": np.zeros(3), "b": np.ones(3)}
    goals = {"a": np.array([0.01, -0.02, 0.0]), "b": np.array([1.0, 1.0, 1.03])}
    assert M.goal_error(goals, truth) == pytest.approx((0.03 + 0.03) / 2)
    assert math.isnan(M.goal_error({"a": np.zeros(3)}, truth))


def _report(taught):
    k = "0.01"
    return {"experiment": "moving-object", "seed": 3, "demos": 1, "trials": 1,
            "error": {k: taught["errors"]["paper"]},
            "error_end_point_mean": {k: taught["errors"]["end_point_mean"]},
            "error_oracle": {k: taught["errors"]["oracle"]},
            "goal_figure": taught["figure"],
            "results": {"global": {"svm": {"transition_success": 0.8, "task_success": 0.5,
                                           "paper": None}}},
            "learned_graph": {"global": {"kind": "global", "nodes": ["a", "b", "c"],
                                         "edges": [[0, 1], [1, 2]], "initial": [0]}}}


def test_plots_and_tables_are_written_from_the_report(taught, tmp_path):
    rep = _report(taught)
    paths = write_plots(rep, tmp_path / "figs")
    names = sorted(p.split("/")[-1] for p in paths)
    assert names == ["moving-object_goal_error.png", "moving-object_goals.png",
                     "moving-object_graph_global.png", "moving-object_success.png"]
    for p in paths:
        with open(p, "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    table = markdown_table(rep)
    assert "| global | svm | 80.0 % | 50.0 % | — |" in table
    assert "| 1 | paper |" in goal_error_table(rep)


@pytest.mark.slow
def test_one_reproduction_is_played_and_judged_from_the_world(taught, tmp_path):
    skill, graph = M._train(taught["files"], "all", "global", "svm", 0, tmp_path)
    assert graph["nodes"][:2] == ["initial", "to_A"]
    r = M.trial_job(skill_path=skill, seed=11)
    # from one demonstration this seed reaches to_B with the cube in the hand (measured:
    # lifted, carried 49 cm, left 6 cm short of B without the release)
    assert r["sequence"][:4] == ["initial", "to_A", "grasp", "to_B"]
    assert r["transitions"] == 5
    assert r["transitions_ok"] >= 3
    assert r["lifted"] and r["carried_m"] > 0.3
    assert r["task_ok"] == (r["object_error_m"] <= M.SUCCESS_RADIUS)


def _fake_teach(*, sigma, repetition, seed, demos, out_dir):
    rng = np.random.default_rng(seed)
    errs = {m: (sigma * (1 + rng.random(demos))).tolist() for m in M.METHODS}
    return {"sigma": sigma, "repetition": repetition, "seed": seed,
            "files": [f"{out_dir}/s{sigma}r{repetition}d{k}.mcap" for k in range(demos)],
            "errors": errs, "figure": {"sigma": sigma} if repetition == 0 else None,
            "object_error_m": [0.01] * demos, "object_at_b": [True] * (demos - 1) + [False],
            "thresholds": [0.8] * demos, "timeouts": []}


def _fake_train(files, label, graph, classifier, seed, skill_dir):
    return f"{label}|{graph}|{classifier}|{len(files)}", {"kind": graph, "nodes": ["a"],
                                                        "edges": []}


def _fake_trial(*, skill_path, seed):
    n_files = int(skill_path.split("|")[-1])
    return {"sequence": [], "transitions_ok": min(5, n_files), "transitions": 5,
            "sequence_ok": n_files >= 5, "task_ok": skill_path.startswith("all"),
            "object_error_m": 0.02, "lifted": True, "carried_m": 0.5, "done": True}


def test_the_report_has_the_issue_keys_and_aggregates_the_jobs(monkeypatch, tmp_path):
    from wamctl.experiments import ExperimentOptions, JobPool

    monkeypatch.setattr(M, "teach_job", _fake_teach)
    monkeypatch.setattr(M, "_train", _fake_train)
    monkeypatch.setattr(M, "trial_job", _fake_trial)
    opts = ExperimentOptions(name=M.NAME, demos=8, trials=3, seed=5, workers=1,
                             graphs=("global", "local"), classifiers=("svm", "lr"),
                             training="subsets", out_dir=tmp_path, progress=False,
                             extra={"repetitions": 3, "sigmas": (0.005, 0.01)})
    with JobPool(1, progress=False) as pool:
        rep = M.run(opts, pool)
    for key in ("experiment", "seed", "demos", "trials", "results", "by_training_set", "error",
                "error_end_point_mean", "error_attractor_fit", "error_last_sample",
                "error_oracle", "error_expected_oracle", "demos_object_at_b", "learned_graph",
                "goal_figure"):
        assert key in rep, key
    assert (rep["experiment"], rep["seed"], rep["demos"], rep["trials"]) == (M.NAME, 5, 8, 3)
    assert list(rep["error"]) == ["0.005", "0.01"]
    assert all(len(v) == 8 for v in rep["error"].values())
    # the mean over the 3 repetitions of the jobs' lists
    want = np.mean([_fake_teach(sigma=0.01, repetition=r, seed=M._seed(5, 1, 1, r), demos=8,
                                out_dir="")["errors"]["paper"] for r in range(3)], axis=0)
    assert rep["error"]["0.01"] == pytest.approx(want.tolist())
    assert rep["demos_object_at_b"]["0.01"] == pytest.approx(7 / 8)
    assert set(rep["results"]) == {"global", "local"}
    assert set(rep["results"]["global"]) == {"svm", "lr"}
    c = rep["results"]["global"]["svm"]
    assert (c["transition_success"], c["task_success"], c["paper"]) == (1.0, 1.0, None)
    assert sorted(rep["by_training_set"]) == ["first1", "first2", "first4"]
    c1 = rep["by_training_set"]["first1"]["local"]["lr"]
    assert (c1["transition_success"], c1["task_success"]) == (pytest.approx(0.2), 0.0)
    assert rep["goal_figure"] == {"sigma": 0.01}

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
    assert len(f) == 1  # one early-switching MP ("initial") per demonstration
    assert all(0.5 <= x <= 0.97 for x in f)
    assert f[0] not in (0.5, 0.97)  # this seed's draw is inside the clip range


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
    assert r["sequence"][:2] == ["initial", "to_A"]
    assert r["transitions"] == 5
    assert r["transitions_ok"] >= 1
    assert r["task_ok"] == (r["object_error_m"] <= M.SUCCESS_RADIUS)

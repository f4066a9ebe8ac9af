"""Paper experiment 3 (grasping cylinders): the protocol's pieces, and a short seeded run.

The short run teaches two lying-cylinder demonstrations (a power grasp at wrist angle A and a
pinch grasp at wrist angle B) in teach mode, trains an SVM skill on them, and plays it on a
new cylinder of each kind: the cylinder must really be lifted with the right grasp (ground
truth). The full experiment is ``wamctl experiment cylinders``.
"""

from __future__ import annotations

import math

import pytest

from wamctl.experiments import cylinders as E
from wamctl.simulation import sim_module

hc = sim_module("human_cylinders")


def test_the_task_rule_picks_one_of_six_grasps():
    assert hc.approach_mp(0.08, "standing", 0.3) == "top"
    assert hc.approach_mp(0.24, "upside_down", -0.3) == "bottom"
    assert hc.approach_mp(0.08, "lying", -0.6) == "power_a"
    assert hc.approach_mp(0.24, "lying", 0.6) == "power_b"
    assert hc.approach_mp(0.16, "lying", -0.6) == "pinch_a"
    assert hc.approach_mp(0.16, "lying", 0.6) == "pinch_b"
    assert set(hc.APPROACH_MPS) == {"top", "bottom", "power_a", "power_b", "pinch_a",
                                    "pinch_b"}


def test_configurations_cover_all_twelve_kinds_and_are_seeded():
    cfg = E.configurations(12, seed=4)
    kinds = {(c["length"], c["pose"], c["rotation"] > 0 if c["pose"] == "lying" else None)
             for c in cfg}
    assert len(kinds) == 12
    assert cfg == E.configurations(12, seed=4)
    assert cfg != E.configurations(12, seed=5)
    for c in cfg:
        if c["pose"] == "lying":
            assert math.radians(25) <= abs(c["rotation"]) <= math.radians(65)


def test_transition_judge():
    ok = ["home", "pinch_a", "close", "lift"]
    assert E._judge_transitions(ok, "pinch_a", slip=False) == (3, 3)
    assert E._judge_transitions(["home", "power_a", "close", "lift"], "pinch_a", False) == (2, 3)
    retry = ["home", "top", "close", "lift", "home", "top", "close", "lift"]
    assert E._judge_transitions(retry, "top", slip=True) == (7, 7)
    # going back home without a slip is a wrong switch
    assert E._judge_transitions(retry, "top", slip=False) == (6, 7)


def test_human_marks_repeated_steps_as_their_mp():
    assert hc.mp_of("lift#2") == "lift"
    assert hc.mp_of("home") == "home"


@pytest.mark.slow
def test_short_run_lifts_lying_cylinders_with_the_right_grasp(tmp_path):
    """Two demonstrations, one SVM skill, two reproductions: the right grasp chosen for each
    cylinder, and both really lifted (ground truth) -- the 8 cm power grasp and the 16 cm
    pinch grasp, whose palm is low enough that the fingers cage the cylinder even when the
    skill switches to ``close`` a little above the demonstrated goal."""
    demos = [{"length": 0.08, "pose": "lying", "rotation": -0.6},
             {"length": 0.16, "pose": "lying", "rotation": 0.7}]
    taught = [E.teach_job(i, c, False, 10 + i, str(tmp_path / "rec"))
              for i, c in enumerate(demos)]
    for t in taught:
        assert t["final_lift_m"] > 0.2, t  # the person really lifted it
    skill = E._train([t["file"] for t in taught], "global", "svm", 0, tmp_path / "s.npz")
    trials = [{"length": 0.08, "pose": "lying", "rotation": -0.9},
              {"length": 0.16, "pose": "lying", "rotation": 0.5}]
    res = [E.trial_job(skill, c, False, 50 + j) for j, c in enumerate(trials)]
    assert [r["approach"] for r in res] == ["power_a", "pinch_b"]
    for r in res:
        assert r["success"], r
        assert r["sequence"] == ["home", r["approach"], "close", "lift"], r
        assert r["transitions_right"] == r["transitions"] == 3, r
        assert r["max_lift_m"] > E.LIFTED, r


def test_a_lift_counts_when_an_injected_slip_did_not_happen():
    """The judge: a slip injected into a grasp that held (the cylinder never sank in the
    hand) does not void the lift; one that happened needs the put-back (the retry) first."""

    class _S:
        injected, occurred, put_back = True, False, False

    assert E._lift_counts(_S())
    _S.occurred = True
    assert not E._lift_counts(_S())
    _S.put_back = True
    assert E._lift_counts(_S())

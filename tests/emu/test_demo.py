"""``wamctl demo``: the end-to-end pipeline (simulated WAM over the CAN protocol → teach →
learn → reproduce) runs and gives real outcomes, and its CLI prints the documented JSON.

One quick run (3 demonstrations, in-process lockstep emulator) is shared by the tests.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from sim_bus.teacher import pick_place_script
from wamctl.cli.main import main

pytestmark = pytest.mark.timeout(120)


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    import io
    from contextlib import redirect_stdout

    out_dir = tmp_path_factory.mktemp("demo")
    buf = io.StringIO()
    with redirect_stdout(buf):
        code = main(["demo", "--quick", "--json", "--seed", "0", "--out", str(out_dir)])
    lines = [ln for ln in buf.getvalue().splitlines() if ln.strip()]
    assert len(lines) == 1, "--json prints exactly one line"
    return code, json.loads(lines[0]), out_dir


def test_cli_json_has_the_documented_fields(demo):
    code, r, out_dir = demo
    assert code == 0
    for key in ("pucks", "robot", "gravity_comp", "hand", "teach", "learn", "skill_file",
                "reproduce", "timings", "loop", "sim_seconds"):
        assert key in r, key
    assert {p["id"] for p in r["pucks"]} >= {1, 2, 3, 4, 5, 6, 7, 10, 11, 12, 13, 14}
    assert r["robot"] == "wam7w"
    assert "tool_drift_m" in r["gravity_comp"]
    assert set(r["learn"]["goal_errors_m"]) == {"paper", "mean_baseline"}
    assert {"nodes", "edges"} <= set(r["learn"]["graph"])
    assert {"sequence", "final_error_m", "switches"} <= set(r["reproduce"])
    assert {"ticks", "late_ticks", "missed_replies"} <= set(r["loop"])
    assert r["teach"]["demonstrations"] == 3
    assert r["skill_file"]["path"].startswith(str(out_dir))
    assert r["skill_file"]["reloaded_goals_equal"]


def test_the_loop_ran_clean(demo):
    _, r, _ = demo
    assert r["loop"]["ticks"] > 5000
    assert r["loop"]["late_ticks"] == 0
    assert r["loop"]["missed_replies"] == 0
    assert r["gravity_comp"]["tool_drift_m"] < 0.01


def test_hand_closes_and_opens(demo):
    _, r, _ = demo
    closed, opened = r["hand"]["closed"], r["hand"]["opened"]
    assert min(closed["radians"][:3]) > 1.5
    assert max(opened["radians"][:3]) < 0.2


def test_teacher_switched_early(demo):
    _, r, _ = demo
    labels = pick_place_script().labels
    assert all(seq == labels for seq in r["teach"]["sequences"])
    firsts = [fs[0] for fs in r["teach"]["switch_fractions"]]  # above_A -> grasp_A: early
    assert all(0.55 <= f < 0.999 for f in firsts)


def test_learned_goals_beat_the_end_point_mean_on_early_switched_segments(demo):
    _, r, _ = demo
    # above_A is the MP the teacher leaves early (grasp_A waits for the hand, carry_B ends)
    e = r["learn"]["per_mp"]["above_A"]
    assert e["error_paper_m"] < e["error_mean_baseline_m"]
    assert r["learn"]["mean_error_paper_m"] < r["learn"]["mean_error_mean_baseline_m"]
    assert all(v["error_paper_m"] < 0.05 for v in r["learn"]["per_mp"].values())


def test_graph_is_the_demonstrated_chain(demo):
    _, r, _ = demo
    g = r["learn"]["graph"]
    assert g["nodes"] == ["above_A", "grasp_A", "carry_B"]
    assert g["edges"] == [[0, 1], [1, 2]]


def test_reproduction_follows_the_demonstrated_sequence_to_the_final_goal(demo):
    _, r, _ = demo
    rep = r["reproduce"]
    assert rep["sequence"] == rep["demonstrated_sequence"] == pick_place_script().labels
    assert rep["sequence_matches"]
    assert rep["final_error_m"] < 0.03
    times = [s["t_s"] for s in rep["switches"]]
    assert times == sorted(times) and times[0] == 0.0


def test_skill_file_loads(demo):
    from learning import load_skill

    _, r, _ = demo
    skill = load_skill(r["skill_file"]["path"])
    for lab, v in r["learn"]["per_mp"].items():
        np.testing.assert_allclose(skill.goals_[lab], v["learned"], atol=1e-4)

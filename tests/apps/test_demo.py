"""``wamctl demo`` end to end: the virtual human teaches in teach mode, the skill is learned
from the MCAP files and played; the scene's ground truth says the cube was moved to B.

One run (the default: 4 demonstrations, seed 0, in-process lockstep simulator) is shared by
the tests.
"""

from __future__ import annotations

import io
import json
from contextlib import redirect_stdout
from pathlib import Path

import pytest

from wamctl.cli.main import main

pytestmark = pytest.mark.timeout(600)


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out_dir = tmp_path_factory.mktemp("demo")
    buf = io.StringIO()
    with redirect_stdout(buf):
        code = main(["demo", "--json", "--seed", "0", "--out", str(out_dir)])
    lines = [ln for ln in buf.getvalue().splitlines() if ln.strip()]
    assert len(lines) == 1, "--json prints exactly one line"
    return code, json.loads(lines[0]), out_dir


def test_the_documented_fields_and_files(demo):
    code, r, out_dir = demo
    assert code == 0, {k: r.get(k) for k in ("sequence_ok", "object_final_error_m", "play")}
    for key in ("recordings", "skill", "sequence_ok", "object_final_error_m", "robot",
                "gravity_comp", "teach", "learn", "play", "judge", "loop", "timings"):
        assert key in r, key
    assert len(r["recordings"]) == 4
    for f in r["recordings"]:
        assert Path(f).is_file() and Path(f).parent.parent == out_dir
    assert Path(r["skill"]).is_file()


def test_the_recordings_are_labelled_demonstrations_of_the_taught_sequence(demo):
    from wamctl.record import load_demonstration, read_recording

    _, r, _ = demo
    for f in r["recordings"]:
        rec = read_recording(f, can=False)
        assert not rec.truncated and rec.dropped.get("total", 0) == 0
        assert [lab for _, lab in rec.mp] == r["teach"]["taught_sequence"]
        d = load_demonstration(f)
        assert d.label_sequence() == r["teach"]["taught_sequence"]
    # taught by pushing: the human's presses were all accepted, none refused
    assert r["teach"]["refused_presses"] == []


def test_the_reproduction_moves_the_cube_to_b(demo):
    _, r, _ = demo
    assert r["sequence_ok"], r["play"]["sequence"]
    assert r["play"]["sequence"] == r["teach"]["taught_sequence"]
    # the cube (6 cm) really travelled from A to B (0.5 m) and rests on the table near B;
    # the bound is a third of the cube's edge (it is released from the fingers, not placed
    # by a fixture)
    assert r["judge"]["object_moved_m"] > 0.4
    assert r["object_final_error_m"] < 0.02
    z = r["judge"]["object_final_position"][2]
    assert abs(z - 0.03) < 0.005  # standing on the table, not tipped or held


def test_learned_goals_and_the_loop(demo):
    _, r, _ = demo
    # the grasp-critical goals (reached, not switched early) are learned within a centimetre
    assert r["learn"]["goal_error_m"]["descend_A"] < 0.01
    assert r["learn"]["goal_error_m"]["place_B"] < 0.01
    assert r["learn"]["loo"]["mean_accuracy"] > 0.6
    assert r["loop"]["late_ticks"] == 0 and r["loop"]["missed_replies"] == 0
    assert r["gravity_comp"]["tool_drift_m"] < 0.005

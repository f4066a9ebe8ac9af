"""Experiment light-bulb: the judge's rule, the human's script, the scene's cage latch, and a
short seeded end-to-end run (slow)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_bus.human_bulb import MP_NAMES, TURN, bulb_task, release_range_for
from sim_bus.physics import make_world
from wamctl.errors import ConfigurationError
from wamctl.experiments.light_bulb import judge_switch
from wamctl.mp_library import load_library

STATE = {"carried": False, "engaged": True, "grasped": True, "turned": 0.4, "min_turn": 0.2,
         "over_bulb": True, "over_bin": False}


def _j(prev, new, **kw):
    return judge_switch(prev, new, **{**STATE, **kw})


def test_unscrew_ends_in_open_while_screwed_in_and_in_carry_once_loose():
    assert _j("unscrew", "open")
    assert not _j("unscrew", "carry")                       # carry while screwed in: wrong
    assert not _j("unscrew", "open", turned=0.1)            # premature: not turned enough
    assert _j("unscrew", "carry", engaged=False)
    assert not _j("unscrew", "open", engaged=False)         # loose: open would drop it
    assert not _j("unscrew", "carry", engaged=False, grasped=False)


def test_the_cycle_and_the_end_need_their_states():
    assert not _j("home", "approach", carried=True)         # home is the last MP
    assert _j("approach", "close") and not _j("approach", "close", over_bulb=False)
    assert _j("close", "unscrew") and not _j("close", "unscrew", grasped=False)
    assert _j("open", "rotate_back", grasped=False) and not _j("open", "rotate_back")
    assert _j("rotate_back", "close") and not _j("rotate_back", "approach")
    assert _j("carry", "home", over_bin=True) and not _j("carry", "home")
    assert not _j("approach", "unscrew")


def test_release_range_gives_the_asked_unscrew_counts():
    per = TURN / (2 * math.pi)
    lo, hi = release_range_for((3, 4))
    # unscrews needed = ceil(release / per): 3 at lo, 4 at hi
    assert math.ceil(lo / per) == 3 and math.ceil(hi / per) == 4
    with pytest.raises(ConfigurationError):
        release_range_for((0, 2))


def test_bulb_task_matches_the_library_and_ends_at_home():
    w = make_world("bulb", seed=0, scene_options={"release_turns": 1.0, "grasp_latch": True})
    task = bulb_task(w.scene)
    lib = load_library("wamctl/libraries/light_bulb.toml")
    assert task.names == lib.names == list(MP_NAMES)
    assert task.steps[-1].name == "home" and task.steps[-1].hand == "open"  # drops the bulb
    assert lib["unscrew"].force is not None and lib["unscrew"].force[2] < 0  # up, palm down
    assert lib["unscrew"].spaces == ("tool_orientation",)


def test_library_features_may_take_columns_of_a_channel():
    from wamctl.mp_library import parse_library

    text = """
[[mp]]
name = "a"
space = ["tool_position"]
features = ["tool_position[2]", "hand[0, 1, 2]", "strain"]
"""
    lib = parse_library(text)
    mp = lib["a"].movement_primitive()
    assert tuple(mp.feature_channels) == (("tool_position", (2,)), ("hand", (0, 1, 2)),
                                          ("strain", None))
    assert lib.channels() == ["hand", "strain", "tool_position"]
    assert lib.to_dict()["mp"][0]["features"][0] == "tool_position[2]"  # round trip as written
    for bad in ("hand[4]", "hand[1, 1]", "tool_position[]"):
        with pytest.raises(ConfigurationError):
            parse_library(text.replace("tool_position[2]", bad))


def test_bulb_library_features_leave_out_the_spread_angle_and_the_holder_xy():
    """Standardized, the constant spread angle and the holder's x, y (1 mm spread over the
    demonstrations) became many-sigma outliers in a reproduction and flipped close -> unscrew
    at once; the decisions need the height and the three finger angles."""
    lib = load_library("wamctl/libraries/light_bulb.toml")
    assert lib["unscrew"].features == ("tool_position[2]",)
    assert lib["close"].features == lib["open"].features == ("hand[0, 1, 2]",)
    assert lib["carry"].spaces == ("tool_position",)  # the wrist stays turned while carrying
    assert set(lib["close"].spaces) == {"tool_position", "tool_orientation", "hand"}


def test_dwell_restarts_its_clock_at_each_activation():
    from types import SimpleNamespace

    from sim_bus.human_bulb import Dwell

    d = Dwell(1.0)
    w = SimpleNamespace(data=SimpleNamespace(time=0.0))
    out = []
    for t in np.arange(0.0, 1.2, 0.002):
        w.data.time = float(t)
        out.append(d(w))
    assert not out[0] and out[-1] and not out[int(0.9 / 0.002)]
    w.data.time = 5.0  # a later activation: a new clock
    assert not d(w)


def test_bulb_human_repeats_the_cycle_until_loose_and_counts_unscrews():
    from sim_bus.human_bulb import BulbHuman

    w = make_world("bulb", seed=0, scene_options={"release_turns": 1.0, "grasp_latch": True})
    w.scene.reset(w)
    h = BulbHuman(w, bulb_task(w.scene), press=lambda cmd: {"ok": True})
    ix = {n: i for i, n in enumerate(MP_NAMES)}
    assert h.next_step(-1, ix["approach"]) == ix["approach"] and h.cycles == [0]
    assert h.next_step(ix["close"], ix["unscrew"]) == ix["unscrew"] and h.cycles == [1]
    assert h.next_step(ix["unscrew"], ix["open"]) == ix["open"]        # screwed in
    assert h.next_step(ix["rotate_back"], ix["carry"]) == ix["close"]  # the cycle again
    w.scene.engaged = False
    assert h.next_step(ix["unscrew"], ix["open"]) == ix["carry"]       # loose: carry it
    assert h.next_step(ix["carry"], ix["home"]) == ix["home"]


def _hold_arm_at(w, q):
    from wamctl.models import config as C

    m = w.model
    qa = np.asarray(m.jnt_qposadr[[m.joint(n).id for n in C.ARM_JOINT_NAMES]])
    va = np.asarray(m.jnt_dofadr[[m.joint(n).id for n in C.ARM_JOINT_NAMES]])
    w.data.qpos[qa] = q
    w.data.qvel[va] = 0.0
    return qa, va


def test_latch_cages_the_bulb_turns_it_and_lets_go_when_the_hand_opens():
    from sim_bus.human import PALM_DOWN, tool_ik
    from sim_bus.human_bulb import CAGE_HEIGHT

    w = make_world("bulb", seed=0, scene_options={"release_turns": 0.3, "grasp_latch": True})
    q = tool_ik(w, np.asarray(w.scene.socket_top) + np.array([0, 0, CAGE_HEIGHT]), PALM_DOWN)
    for _ in range(600):  # close the fingers (motor torque), arm held kinematically
        _hold_arm_at(w, q)
        w.set_hand_motor_torques([0.05, 0.05, 0.05, 0.0])
        w.step(1)
    assert w.scene.grasped
    q2 = q.copy()
    for i in range(3000):  # turn the wrist 2.5 rad: counter-clockwise seen from above
        q2[6] = q[6] - 2.5 * min(1.0, i / 2000)
        _hold_arm_at(w, q2)
        w.set_hand_motor_torques([0.05, 0.05, 0.05, 0.0])
        w.step(1)
        if not w.scene.engaged:
            break
    assert not w.scene.engaged, w.scene.state(w)
    for _ in range(800):  # open: the bulb is let go and falls
        _hold_arm_at(w, q2)
        w.set_hand_motor_torques([-0.05, -0.05, -0.05, 0.0])
        w.step(1)
    assert not w.scene.grasped
    assert w.body_pose("bulb")[2, 3] < 0.25  # fell from the socket's height


@pytest.mark.slow
def test_one_demonstration_teaches_a_skill_that_starts_the_task(tmp_path):
    """Teach one demonstration (the bulb really ends in the bin), train SVM on the global
    graph, reproduce once: the report has the issue's keys and ``by_trial`` lists the
    reproduction's switches; the approach ends right over the bulb. What one demonstration
    reaches today (seed 0): the first switch of three right -- the single-demonstration limit
    named in the module docstring of wamctl.experiments.light_bulb (the cage height of one
    demonstration spreads by about 1 mm; standardized, a reproduction a few mm lower is an
    outlier and close gives way to unscrew at once). About 50 s."""
    from wamctl.experiments import JobPool
    from wamctl.experiments.light_bulb import run
    from wamctl.experiments.options import ExperimentOptions

    opts = ExperimentOptions("light-bulb", demos=1, trials=1, seed=0, workers=1,
                             graphs=("global",), classifiers=("svm",), training="all",
                             out_dir=tmp_path, progress=False)
    with JobPool(1, progress=False) as pool:
        rep = run(opts, pool)
    assert {"experiment", "seed", "demos", "trials", "results", "by_training_set"} <= set(rep)
    taught = rep["demos_taught"][0]
    assert taught["bulb_in_bin"] and taught["cycles"] >= 3
    c = rep["results"]["global"]["svm"]
    assert c["trials_run"] == 1 and c["paper"] == pytest.approx(0.976)
    (trial,) = rep["by_trial"]["global"]["svm"]
    assert trial["switches"][0] == "approach>close"  # right: the palm over the bulb
    assert c["switch_success"] == pytest.approx(len([s for s in trial["switches"]
                                                     if not s.endswith("!")])
                                                / len(trial["switches"]))
    assert c["switch_success"] >= 1 / 3  # measured 1/3 (seed 0)

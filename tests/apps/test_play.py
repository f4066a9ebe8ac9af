"""Play mode on the lockstep simulator: a learned skill moves the arm through its MPs.

The skill is learned from synthetic demonstrations of a two-MP reaching task (tool from the
home pose out to A, then to B), so the test does not depend on the teach mode; what it
protects is the playback side: observation → classifier → active MP → its controller → the
arm, over the CAN protocol, and the commands of the play mode.
"""

from __future__ import annotations

import numpy as np
import pytest

from wamctl.mp_library import parse_library
from wamctl.playback.mode import PlayMode
from wamctl.session.modes import ModeSwitch
from wamctl.session.runner import Session

pytestmark = pytest.mark.timeout(180)

A = np.array([0.35, 0.0, 0.50])
B = np.array([0.45, 0.15, 0.35])
HOME_TOOL = np.array([-0.212, 0.0, 0.353])

LIB = parse_library("""
[[mp]]
name = "out"
space = "tool_position"
[[mp]]
name = "over"
space = "tool_position"
""")


def _demos(n=3, seed=0):
    """A teacher who moves the tool on a min-jerk path towards each goal and presses the key
    for the next MP early, at 70-90 % of the way, as people do (paper, experiment 1); the
    last MP is followed to its goal."""
    from learning import Demonstration

    rng = np.random.default_rng(seed)
    demos = []
    for k in range(n):
        xs, labels = [], []
        x = HOME_TOOL + rng.normal(0, 0.005, 3)
        for lab, goal in (("out", A), ("over", B)):
            g = goal + rng.normal(0, 0.005, 3)
            start = x.copy()
            steps = 120
            stop = rng.uniform(0.7, 0.9) if lab == "out" else 1.0
            for i in range(steps + 1):
                u = i / steps
                s = 10 * u**3 - 15 * u**4 + 6 * u**5
                x = start + (g - start) * s + rng.normal(0, 0.0005, 3)
                xs.append(x.copy())
                labels.append(lab)
                if s >= stop:
                    break
        demos.append(Demonstration.from_arrays(np.arange(len(xs)) * 0.01, np.array(labels),
                                               name=f"d{k}", tool_position=np.array(xs)))
    return demos


@pytest.fixture(scope="module")
def skill():
    from learning import Skill

    return Skill(graph="global", classifier="svm", random_state=0).fit(_demos(),
                                                                       LIB.learning_library())


def test_the_skill_runs_its_mps_in_order_and_ends_at_the_last_goal(arm, skill):
    a = arm(hand=False)
    play = PlayMode(skill, a.dynamics, library=LIB, autostart=True, final_hold=1.0,
                    quit_when_done=True, max_seconds=25.0)
    session = Session(a.wam, ModeSwitch(play), a.clock(), activate_timeout=10.0)
    summary = session.run()
    st = play.status()
    assert st["sequence"] == ["out", "over"], st
    assert st["done"]
    goal_b = np.asarray(skill.goals_["over"])
    # the tool of the last tick; the steady-state error of the attractor (stiffness
    # D·gain = 450 N/m against the model error of the simulated arm) is a few mm
    assert np.linalg.norm(play.block.tool_position - goal_b) < 0.015
    assert summary["missed_replies"] == 0
    # the session ended with the arm stopped: every arm puck IDLE
    assert all(m == 0 for m in a.server.arm_modes())


def test_play_commands_are_refused_in_the_wrong_state_and_pause_holds(arm, skill):
    a = arm(hand=False)
    play = PlayMode(skill, a.dynamics, library=LIB, final_hold=0.5, max_seconds=30.0)
    positions = {}

    def on_tick(st):
        if st.tick == 20:
            assert not play.command({"cmd": "pause"})["ok"]  # not running yet
            assert play.command({"cmd": "start"})["ok"]
        if st.tick == 400:
            assert play.command({"cmd": "pause"})["ok"]
        if st.tick == 650:  # 0.5 s after the pause: the PID has caught the moving arm
            positions["paused"] = st.q.copy()
        if st.tick == 950:
            positions["later"] = st.q.copy()
            assert play.status()["state"] == "paused"
            assert play.command({"cmd": "resume"})["ok"]
        if st.tick == 3000:
            assert play.command({"cmd": "stop"})["ok"]
            assert not play.command({"cmd": "resume"})["ok"]
            session.quit()

    session = Session(a.wam, ModeSwitch(play), a.clock(), activate_timeout=10.0,
                      on_tick=on_tick)
    session.run()
    # paused: the arm holds (joint PID with integrator) — 0.6 s later it is where it was
    assert np.max(np.abs(positions["later"] - positions["paused"])) < 2e-3
    assert play.status()["state"] == "stopped"
    assert play.status()["sequence"][0] == "out"
    assert not play.command({"cmd": "fly"})["ok"]

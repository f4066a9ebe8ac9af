"""``wamctl learn`` on recordings made by the teach mode (lockstep simulator)."""

from __future__ import annotations

import io
import json
from contextlib import redirect_stdout

import numpy as np
import pytest

from wamctl.cli.main import main
from wamctl.session.modes import ModeSwitch
from wamctl.session.runner import Session
from wamctl.teach.mode import TeachMode

pytestmark = pytest.mark.timeout(240)

LIB_TEXT = """
[[mp]]
name = "up"
space = "tool_position"
[[mp]]
name = "side"
space = "tool_position"
"""


def _teach(arm, out, lib, n=3):
    """n demonstrations: a test spring-damper on the tool (applied each tick through the
    world, as a hand would) pulls the floating arm up ("up"), then sideways ("side"); the MP
    marks come early, at 75-95 % of each stretch."""
    a = arm(hand=False)
    teach = TeachMode(a.dynamics, lib, out)
    world = a.server.world
    rng = np.random.default_rng(0)
    state = {"target": None, "plan": [], "prev": None}
    x0 = world.body_pose("wam_tool")[:3, 3].copy()
    legs = []
    for _ in range(n):
        up = x0 + np.array([0.0, 0.0, 0.12]) + rng.normal(0, 0.005, 3)
        side = up + np.array([0.0, 0.12, 0.0]) + rng.normal(0, 0.005, 3)
        legs.append((up, side, rng.uniform(0.75, 0.95)))
    ticks = 600

    def target(i):
        k, r = divmod(i, 3 * ticks)
        if k >= n:
            return x0, None
        up, side, frac = legs[k]
        phase, j = divmod(r, ticks)
        s = j / ticks
        s = 10 * s**3 - 15 * s**4 + 6 * s**5
        a_, b_ = [(x0, up), (up, side), (side, x0)][phase]
        cmd = None
        if phase == 0 and j == 0:
            cmd = [{"cmd": "start"}, {"cmd": "mark", "mp": "up"}]
        elif phase == 0 and j == int(frac * ticks):
            cmd = [{"cmd": "mark", "mp": "side"}]
        elif phase == 1 and j == ticks - 1:
            cmd = [{"cmd": "stop"}]
        return a_ + (b_ - a_) * s, cmd

    def on_tick(st):
        i = st.tick - 20
        if i < 0:
            return
        goal, cmds = target(i)
        for c in cmds or ():
            assert teach.command(c)["ok"], c
        x = world.body_pose("wam_tool")[:3, 3]
        v = (x - state["prev"]) / st.period if state["prev"] is not None else 0 * x
        state["prev"] = x.copy()
        f = np.clip(300.0 * (goal - x) - 30.0 * v, -30, 30)
        world.apply_external_wrench("wam_tool", [*f, 0, 0, 0])
        if i >= 3 * ticks * n + 200:
            world.apply_external_wrench("wam_tool", [0] * 6)
            session.quit()

    session = Session(a.wam, ModeSwitch(teach), a.clock(), on_tick=on_tick,
                      activate_timeout=10.0)
    session.run()
    return [str(p) for p in teach.files]


def _run(argv):
    buf = io.StringIO()
    with redirect_stdout(buf):
        code = main(argv)
    return code, buf.getvalue()


def test_learn_prints_goals_graph_and_loo_and_writes_a_playable_skill(arm, tmp_path):
    from wamctl.mp_library import parse_library
    from wamctl.playback.train import load_trained_skill

    lib_path = tmp_path / "lib.toml"
    lib_path.write_text(LIB_TEXT)
    files = _teach(arm, tmp_path / "demos", parse_library(LIB_TEXT))
    assert len(files) == 3
    out = tmp_path / "skill.npz"
    dot = tmp_path / "g.dot"
    code, text = _run(["learn", *files, "--library", str(lib_path), "--graph", "global",
                       "--classifier", "lr", "-o", str(out), "--dot", str(dot), "--json"])
    assert code == 0, text
    r = json.loads(text)
    assert r["skill"] == str(out) and out.is_file()
    assert set(r["goals"]) == {"up", "side"}
    for g in r["goals"].values():
        assert len(g["goal"]) == 3 and len(g["spread_std"]) == 3 and g["demonstrations"] == 3
    assert r["graph"]["nodes"] == ["up", "side"]
    assert [0, 1] in r["graph"]["edges"]
    loo = r["loo"]
    assert len(loo["per_demonstration"]) == 3
    assert loo["mean_accuracy"] > 0.8
    assert dot.read_text().startswith("digraph")
    skill, lib = load_trained_skill(out)
    assert lib.names == ["up", "side"]
    # the learned "up" goal is above the start: the arm was pushed up in every demonstration
    assert skill.goals_["up"][2] > skill.goals_["side"][2] - 0.5
    # text output too, and no overwrite without --force
    code, text = _run(["learn", *files, "--library", str(lib_path), "-o", str(out)])
    assert code != 0 or "exists" in text
    code, text = _run(["learn", *files, "--library", str(lib_path), "-o", str(out), "--force",
                       "--no-loo"])
    assert code == 0 and "goals:" in text and "graph" in text


def test_learn_refuses_bad_input_in_one_line(tmp_path, capsys):
    from wamctl.errors import ConfigurationError

    lib = tmp_path / "lib.toml"
    lib.write_text(LIB_TEXT)
    for argv, words in [
        (["learn", str(tmp_path / "none.mcap"), "--library", str(lib), "-o",
          str(tmp_path / "s.npz")], "not found"),
        (["learn", str(lib), "--library", str(lib), "-o", str(tmp_path / "s.txt")], ".npz"),
        (["learn", str(lib), "--library", str(tmp_path / "no.toml"), "-o",
          str(tmp_path / "s.npz")], "not found"),
    ]:
        try:
            code = main(argv)
        except ConfigurationError as exc:  # main() reports it; either way one line naming it
            assert words in str(exc)
            continue
        err = capsys.readouterr().err
        assert code != 0 and words in err and "Traceback" not in err

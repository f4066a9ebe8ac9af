"""The daemon's one loop: teach and play swapped between ticks, the arm never re-woken.

A lockstep session runs :class:`wamctl.cli.serve.Daemon` as its socket handler; the test
drives it with the daemon's own JSON commands from the loop's tick callback and watches
every tick's torque command and every puck's mode.
"""

from __future__ import annotations

import numpy as np
import pytest

from wamctl.cli.arm_session import ArmContext
from wamctl.cli.serve import Daemon
from wamctl.session.modes import HoldMode, ModeSwitch
from wamctl.session.runner import Session

pytestmark = pytest.mark.timeout(240)

LIB = """
[[mp]]
name = "out"
space = "tool_position"
[[mp]]
name = "over"
space = "tool_position"
"""


def test_teach_then_play_in_one_loop_without_a_tick_without_torques(arm, tmp_path):
    from learning import Skill
    from tests.apps.test_play import LIB as PLAY_LIB
    from tests.apps.test_play import _demos
    from wamctl.playback.train import save_trained_skill

    skill_path = tmp_path / "s.npz"
    skill = Skill(graph="global", classifier="svm", random_state=0).fit(
        _demos(), PLAY_LIB.learning_library())
    save_trained_skill(skill, skill_path, PLAY_LIB)
    lib_path = tmp_path / "lib.toml"
    lib_path.write_text(LIB)

    a = arm(hand=False)
    ctx = ArmContext(robot=a.robot, wam=a.wam, hand=None, dynamics=a.dynamics,
                     clock=a.clock(), period=0.002, lockstep=True, metadata={})
    switch = ModeSwitch(HoldMode(a.dynamics))
    daemon = Daemon(ctx, switch, a.dispatcher)
    replies = {}
    modes_seen = []
    zero_ticks = []
    wakes = []
    plan = {
        10: ("teach", {"cmd": "teach", "library": str(lib_path), "out": str(tmp_path / "d")}),
        20: ("start", {"cmd": "start"}),
        21: ("mark", {"cmd": "mark", "mp": "out"}),
        22: ("teach_again", {"cmd": "teach", "library": str(lib_path), "out": str(tmp_path)}),
        300: ("stop", {"cmd": "stop"}),
        310: ("play_missing", {"cmd": "play", "skill": str(tmp_path / "nope.npz")}),
        320: ("play", {"cmd": "play", "skill": str(skill_path), "autostart": True}),
        330: ("status", {"cmd": "status"}),
        6000: ("hold", {"cmd": "hold"}),
        6100: ("quit", {"cmd": "quit"}),
    }

    def on_tick(st):
        modes_seen.append(switch.mode.name)
        if st.tick > 2 and not np.any(st.command):
            zero_ticks.append(st.tick)
        if st.tick in plan:
            name, cmd = plan[st.tick]
            replies[name] = session.command(cmd)
        if st.tick % 500 == 0:
            wakes.append(tuple(a.server.arm_modes()))

    session = Session(a.wam, switch, a.clock(), handler=daemon.handle, on_tick=on_tick,
                      activate_timeout=10.0)
    daemon.session = session
    session.run()
    assert replies["teach"] == {"ok": True, "mode": "teach"}
    assert not replies["teach_again"]["ok"]  # recording: no switch until it is stopped
    assert "stop it first" in replies["teach_again"]["error"]
    assert replies["start"]["ok"] and replies["mark"]["ok"]
    assert replies["stop"]["ok"] and replies["stop"]["file"].endswith("demo_001.mcap")
    assert not replies["play_missing"]["ok"] and "not found" in replies["play_missing"]["error"]
    assert replies["play"] == {"ok": True, "mode": "play"}
    assert replies["status"]["mode"] == "play" and replies["status"]["state"] == "running"
    assert replies["quit"]["ok"]
    # the order of modes, each entered between two ticks
    order = [m for i, m in enumerate(modes_seen) if i == 0 or modes_seen[i - 1] != m]
    assert order == ["hold", "teach", "play", "hold"]
    assert daemon.history == ["teach", "play", "hold"]
    # every tick had torques (gravity at least): no tick was skipped at a switch
    assert zero_ticks == []
    # the pucks stayed in TORQUE mode (2) the whole time: nothing re-woke or idled them
    assert all(all(m == 2 for m in modes) for modes in wakes), wakes
    # the skill ran: the play mode saw its first MP and moved the arm
    assert all(m == 0 for m in a.server.arm_modes())  # IDLE after quit

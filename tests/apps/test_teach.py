"""Teach mode on the lockstep simulator: gravity compensation, commands, recordings on disk.

A scripted sequence of commands (the socket's JSON objects, sent from the control loop's
tick callback so the run is deterministic) teaches two demonstrations while a test force on
the tool moves the floating arm; the files are read back with the stock MCAP reader and as
``learning.Demonstration``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from wamctl.mp_library import parse_library
from wamctl.record import load_demonstration, read_recording
from wamctl.session.control_socket import request
from wamctl.session.hand_init import HandInitMode
from wamctl.session.modes import ModeSwitch
from wamctl.session.runner import Session
from wamctl.teach.mode import TeachMode

pytestmark = pytest.mark.timeout(180)

LIB = parse_library("""
[[mp]]
name = "reach"
space = "tool_position"
[[mp]]
name = "grasp"
space = ["tool_position", "hand"]
hand = "close"
features = ["hand"]
""", source="t.toml")


def test_a_scripted_teach_session_writes_labelled_demonstrations(arm, tmp_path):
    a = arm(hand=True)
    teach = TeachMode(a.dynamics, LIB, tmp_path, hand=a.hand, dispatcher=a.dispatcher,
                      metadata={"robot": {"kind": a.robot.kind}})
    switch = ModeSwitch(teach)
    switch.mode = HandInitMode(a.dynamics, a.hand, switch, teach)
    world = a.server.world
    replies: dict[str, dict] = {}
    script = {}  # tick (after the hand is ready) -> command
    t0 = {}

    def push(force):
        world.apply_external_wrench("wam_tool", [*force, 0, 0, 0])

    def on_tick(st):
        if switch.mode is not teach:
            return
        k = t0.setdefault("k", st.tick)
        i = st.tick - k
        if i in script:
            name, cmd = script[i]
            replies[name] = session.command(cmd)
        if i == 10:
            push([0.0, 0.0, 8.0])
        if i == 800:
            push([0.0, 0.0, 0.0])
        if i == 2600:
            session.quit()

    script.update({
        0: ("mark_before_start", {"cmd": "mark", "mp": "reach"}),
        5: ("start", {"cmd": "start"}),
        6: ("start_again", {"cmd": "start"}),
        10: ("mark_reach", {"cmd": "mark", "mp": "reach"}),
        300: ("mark_bad", {"cmd": "mark", "mp": "teleport"}),
        500: ("mark_grasp", {"cmd": "mark", "mp": "grasp"}),
        501: ("hand_close", {"cmd": "hand", "action": "close"}),
        502: ("hand_bad", {"cmd": "hand", "action": "wave"}),
        900: ("status", {"cmd": "status"}),
        1000: ("stop", {"cmd": "stop"}),
        1001: ("stop_again", {"cmd": "stop"}),
        1100: ("start2", {"cmd": "start"}),
        1110: ("mark2", {"cmd": "mark", "mp": "reach"}),
        2500: ("stop2", {"cmd": "stop"}),
    })
    session = Session(a.wam, switch, a.clock(), on_tick=on_tick, activate_timeout=10.0)
    summary = session.run()
    assert summary["missed_replies"] == 0
    ok = {k: v["ok"] for k, v in replies.items()}
    assert ok == {"mark_before_start": False, "start": True, "start_again": False,
                  "mark_reach": True, "mark_bad": False, "mark_grasp": True, "hand_close": True,
                  "hand_bad": False, "status": True, "stop": True, "stop_again": False,
                  "start2": True, "mark2": True, "stop2": True}, replies
    assert "teleport" in replies["mark_bad"]["error"]
    st = replies["status"]
    assert st["recording"] and st["mp"] == "grasp" and st["samples"] == 895
    f1, f2 = replies["stop"]["file"], replies["stop2"]["file"]
    assert f1.endswith("demo_001.mcap") and f2.endswith("demo_002.mcap")
    assert replies["stop"]["samples"] == 995  # ticks 6..1000 of the mode
    assert replies["stop"]["dropped"] == 0

    rec = read_recording(f1)
    assert not rec.truncated
    assert [lab for _, lab in rec.mp] == ["reach", "grasp"]
    # the switch is recorded at the tick after the mark (where it took effect)
    assert rec.mp[1][0] == pytest.approx(rec.mp[0][0] + 490 * 0.002, abs=1e-6)
    names = [name for _, name, _ in rec.events]
    assert names[0] == "start" and names[-1] == "stop" and "hand_close" in names
    assert rec.metadata["robot"]["kind"] == "wam7w"
    assert rec.metadata["library"]["mp"][1]["name"] == "grasp"
    assert len(rec.can) > 995 * 8  # every tick's GET P, 7 replies and 2 torque frames
    assert len(rec.hand_times) > 10

    demo = load_demonstration(f1)
    assert demo.label_sequence() == ["reach", "grasp"]
    x = demo.channel("tool_position")
    # the test force pushed the floating arm up: the tool moved (gravity compensation only:
    # nothing in teach mode drives the arm)
    assert np.linalg.norm(x[-1] - x[0]) > 0.03
    assert demo.channel("hand").shape[1] == 4
    q = demo.channel("tool_orientation")
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)
    # the hand was closed on the grasp key: the fingers moved
    h = demo.channel("hand")
    assert h[-1, :3].mean() - h[0, :3].mean() > 0.5
    d2 = load_demonstration(f2)
    assert d2.label_sequence() == ["reach"]


def test_teach_refuses_an_unwritable_directory_before_anything_runs(tmp_path, arm):
    from wamctl.errors import ConfigurationError

    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    a = arm(hand=False)
    try:
        import os

        if os.geteuid() != 0:  # root writes into a 0500 directory; nobody writes into /proc
            with pytest.raises(ConfigurationError, match="not writable"):
                TeachMode(a.dynamics, LIB, ro)
        with pytest.raises(ConfigurationError, match="not writable"):
            TeachMode(a.dynamics, LIB, Path("/proc/self"))
    finally:
        ro.chmod(0o700)


def test_the_teach_socket_answers_the_documented_replies(arm, tmp_path):
    a = arm(hand=False)
    teach = TeachMode(a.dynamics, LIB, tmp_path / "out")
    sock = tmp_path / "t.sock"
    got = {}

    def on_tick(st):
        # in lockstep the loop runs as fast as it can; a client in another thread talks to it
        if st.tick == 5:
            import threading

            def client():
                got["start"] = request(sock, {"cmd": "start"})
                got["mark"] = request(sock, {"cmd": "mark", "mp": "reach"})
                got["status"] = request(sock, {"cmd": "status"})
                got["stop"] = request(sock, {"cmd": "stop"})
                got["quit"] = request(sock, {"cmd": "quit"})

            threading.Thread(target=client, daemon=True).start()

    session = Session(a.wam, ModeSwitch(teach), a.clock(), socket_path=sock, on_tick=on_tick,
                      activate_timeout=10.0)
    session.run()
    assert got["start"]["ok"] and got["start"]["file"].endswith("demo_001.mcap")
    assert got["mark"] == {"ok": True, "mp": "reach"}
    assert set(got["status"]) >= {"ok", "recording", "mp", "samples", "seconds"}
    assert got["status"]["recording"] is True
    assert got["stop"]["ok"] and got["stop"]["file"] == got["start"]["file"]
    assert got["quit"]["ok"]
    assert read_recording(got["stop"]["file"]).n_samples == got["stop"]["samples"]
    assert not sock.exists()
    assert all(m == 0 for m in a.server.arm_modes())  # IDLE after quit

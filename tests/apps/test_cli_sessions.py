"""``wamctl teach`` and ``wamctl play`` as a person runs them: a process, its control socket,
Ctrl-C / SIGTERM, one final line and the documented exit codes (lockstep simulator)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from wamctl.session.control_socket import request

pytestmark = pytest.mark.timeout(180)

LIB = """
[[mp]]
name = "reach"
space = "tool_position"
[[mp]]
name = "lift"
space = "tool_position"
"""


def _spawn(*args):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "wamctl", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)


def _wait_socket(path: Path, proc, timeout=60.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if path.exists():
            try:
                st = request(path, {"cmd": "status"}, timeout=5)
                if st.get("ok"):
                    return st
            except Exception:
                pass
        if proc.poll() is not None:
            raise AssertionError(f"exited early: {proc.communicate()}")
        time.sleep(0.1)
    raise AssertionError("no socket")


def test_teach_over_the_socket_writes_a_file_and_quits_with_the_arm_idle(tmp_path):
    lib = tmp_path / "lib.toml"
    lib.write_text(LIB)
    sock = tmp_path / "teach.sock"
    proc = _spawn("teach", "--library", str(lib), "--out", str(tmp_path / "demos"),
                  "--socket", str(sock), "--sim", "--lockstep", "--no-hand", "--json")
    try:
        _wait_socket(sock, proc)
        assert request(sock, {"cmd": "start"})["ok"]
        r = request(sock, {"cmd": "mark", "mp": "nope"})
        assert not r["ok"] and "nope" in r["error"]
        assert request(sock, {"cmd": "mark", "mp": "reach"})["ok"]
        time.sleep(0.3)
        st = request(sock, {"cmd": "status"})
        assert st["recording"] and st["mp"] == "reach" and st["samples"] > 0
        stop = request(sock, {"cmd": "stop"})
        assert stop["ok"] and Path(stop["file"]).is_file()
        assert request(sock, {"cmd": "quit"})["ok"]
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    payload = json.loads(out.strip().splitlines()[-1])
    assert payload["files"] == [stop["file"]] and payload["arm"] == "idle"
    assert "Traceback" not in err


def test_sigterm_during_a_recording_closes_the_file_and_says_the_arm_stopped(tmp_path):
    from wamctl.record import read_recording

    lib = tmp_path / "lib.toml"
    lib.write_text(LIB)
    sock = tmp_path / "teach.sock"
    proc = _spawn("teach", "--library", str(lib), "--out", str(tmp_path / "demos"),
                  "--socket", str(sock), "--sim", "--lockstep", "--no-hand")
    try:
        _wait_socket(sock, proc)
        start = request(sock, {"cmd": "start"})
        assert request(sock, {"cmd": "mark", "mp": "lift"})["ok"]
        time.sleep(0.3)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, (out, err)
    assert "Traceback" not in err
    assert "arm stopped" in out + err
    rec = read_recording(start["file"])
    assert not rec.truncated  # closed properly, not torn
    assert [lab for _, lab in rec.mp] == ["lift"]

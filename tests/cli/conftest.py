"""Fixtures for the CLI tests: an in-process runner, real captures, a simulator to point at.

``cli(*argv)`` runs ``wamctl.cli.main.main`` in this process and returns a :class:`Result`
(``code``, ``out``, ``err``); ``captures`` is a dict suffix → path of real captures of one
lockstep session (candump ``.log``, ``.asc``, ``.blf`` written by python-can's own writers,
and a ``.mcap`` recording with ``/can/frames``), made once per test session.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass

import can
import pytest

from tests.cli.captures import record_session

pytest.importorskip("sim_bus.server")

SIM = ["--sim", "--lockstep", "--wake-settle", "0.08"]


def as_from_a_terminal() -> None:
    """``preexec_fn`` for a child that a test will Ctrl-C: SIGINT at its default, as a shell
    in a terminal starts a program. A test run started in the background (``pytest &``, a
    non-interactive ``nohup``) passes SIGINT on *ignored*, and a program rightly keeps an
    ignored SIGINT ignored (``wamctl.cli.common.handle_signals``), so without this the test
    would measure how it was launched, not the program."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


@dataclass
class Result:
    code: int
    out: str
    err: str

    @property
    def err_lines(self) -> list[str]:
        return [ln for ln in self.err.splitlines() if ln.strip()]

    def json_lines(self) -> list[dict]:
        return [json.loads(ln) for ln in self.out.splitlines() if ln.strip()]


@pytest.fixture
def cli(capsys):
    from wamctl.cli.main import main

    def run(*argv: str) -> Result:
        code = main([str(a) for a in argv])
        cap = capsys.readouterr()
        return Result(code, cap.out, cap.err)

    return run


def write_mcap(path: str, frames: list[can.Message], *, torn: bool = False) -> None:
    """A wamctl-style recording: ``/can/frames`` JSON messages, unchunked (as the recorder)."""
    from mcap.writer import Writer

    with open(path, "wb") as f:
        w = Writer(f, use_chunking=False)
        w.start(profile="", library="wamctl-test")
        ch = w.register_channel(topic="/can/frames", message_encoding="json", schema_id=0)
        other = w.register_channel(topic="/joint_states", message_encoding="json", schema_id=0)
        for m in frames:
            t = int(m.timestamp * 1e9)
            body = {"id": m.arbitration_id, "data": bytes(m.data).hex(), "dir": "rx" if m.is_rx else "tx"}
            w.add_message(ch, log_time=t, publish_time=t, data=json.dumps(body).encode())
            w.add_message(other, log_time=t, publish_time=t, data=b'{"q": [0]}')
        if not torn:
            w.finish()
        f.flush()
    if torn:
        size = os.path.getsize(path)
        with open(path, "r+b") as f:
            f.truncate(size - 7)  # a record cut in the middle, no footer: a crash while recording


@pytest.fixture(scope="session")
def captures(tmp_path_factory):
    d = tmp_path_factory.mktemp("captures")
    out = {}
    for suffix in (".log", ".asc", ".blf"):
        p = str(d / f"session{suffix}")
        record_session(p, error_frames=2 if suffix == ".log" else 0)
        out[suffix] = p
    frames = [m for m in can.LogReader(out[".log"]) if not m.is_error_frame]
    out["frames"] = frames
    out[".mcap"] = str(d / "session.mcap")
    write_mcap(out[".mcap"], frames)
    out["torn.mcap"] = str(d / "torn.mcap")
    write_mcap(out["torn.mcap"], frames, torn=True)
    return out

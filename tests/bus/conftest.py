import os
import socket
import subprocess
import sys
import uuid
from pathlib import Path

import pytest


@pytest.fixture
def channel() -> str:
    return f"test-{uuid.uuid4().hex[:12]}"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def remote_peer():
    """Start peer_process.py in its own process; yield (url, Popen); kill it afterwards.

    The child binds port 0 and reports the port it got, so no other process can take the port
    between choosing and binding it."""
    proc = subprocess.Popen(
        [sys.executable, str(Path(__file__).with_name("peer_process.py"))],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    line = proc.stdout.readline()
    word, _, port = line.strip().partition(" ")
    if word != "ready" or not port.isdigit():
        proc.kill()
        pytest.fail(f"peer did not start: {line!r} {proc.stderr.read()}")
    yield f"ws://127.0.0.1:{port}/", proc
    proc.kill()
    proc.wait(5)

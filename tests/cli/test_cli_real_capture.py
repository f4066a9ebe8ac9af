"""The diagnostic commands on a capture taken by python-can's own ``can.logger`` tool from a
``wamctl sim serve`` process that ``wamctl discover`` and ``wamctl monitor`` talked to: three
processes, the same capture a user would make with ``python -m can.logger`` on a real arm."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from tests.cli.conftest import as_from_a_terminal

pytestmark = [pytest.mark.remote, pytest.mark.timeout(180)]

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _env():
    return dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))


def _wamctl(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "wamctl", *argv], capture_output=True, text=True,
                          env=_env(), cwd=ROOT, timeout=90)


@pytest.fixture(scope="module")
def real_capture(tmp_path_factory):
    path = str(tmp_path_factory.mktemp("real") / "wam.log")
    server = subprocess.Popen([sys.executable, "-m", "wamctl", "sim", "serve", "--lockstep",
                               "--port", "0", "--json"], stdout=subprocess.PIPE, text=True,
                              env=_env(), cwd=ROOT)
    logger = None
    try:
        info = json.loads(server.stdout.readline())
        url = f"ws://127.0.0.1:{info['port']}/"
        logger = subprocess.Popen([sys.executable, "-m", "can.logger", "-i", "remote", "-c", url,
                                   "-f", path], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  text=True, env=_env(), cwd=ROOT,
                                  preexec_fn=as_from_a_terminal)  # it stops on SIGINT
        # can.logger prints "Connected to ..." once its bus is open: wait for that line, not
        # for a fixed time (a loaded machine takes longer than 2 s to import python-can)
        line = logger.stdout.readline()
        while line and not line.startswith("Connected to"):
            line = logger.stdout.readline()
        assert line.startswith("Connected to"), logger.stderr.read()
        spec = f"remote:{url}"
        # probe windows of 0.2 s: a websocket on a loaded machine is slower than a CAN bus
        r = _wamctl("discover", "--bus", spec, "--wake-settle", "0.1", "--window", "0.2")
        assert r.returncode == 0, r.stderr
        r = _wamctl("monitor", "--count", "25", "--bus", spec, "--wake-settle", "0.1", "--json",
                    "--summary", "--window", "0.2")
        assert r.returncode == 0, r.stderr
        time.sleep(0.5)
        logger.send_signal(signal.SIGINT)  # can.logger writes its file on SIGINT
        logger.wait(30)
    finally:
        for p in (logger, server):
            if p is not None and p.poll() is None:
                p.terminate()
                try:
                    p.wait(10)
                except subprocess.TimeoutExpired:
                    p.kill()
    return path


def test_dump_decodes_a_can_logger_capture(real_capture):
    r = _wamctl("dump", "--file", real_capture, "--json")
    assert r.returncode == 0, r.stderr
    rows = [json.loads(x) for x in r.stdout.splitlines()]
    assert len(rows) > 300
    assert not [x for x in rows if x["kind"] in ("invalid", "unknown")]
    probes = [x for x in rows if x["kind"] == "get" and x["prop"] == "STAT" and not x["to_group"]]
    assert {x["dst_name"] for x in probes} >= {"safety", "J1", "J7", "F1", "spread"}
    assert any(x["kind"] == "reply" and x["prop"] == "ROLE" and "BHAND" in x["meaning"] for x in rows)
    assert sum(1 for x in rows if x["kind"] == "position" and x["src_name"] == "J4") >= 25


def test_bus_stats_on_a_can_logger_capture(real_capture):
    r = _wamctl("bus-stats", "--file", real_capture, "--json")
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep["frames"] > 300 and rep["error_frames"] == 0 and rep["bus_load_pct"] > 0
    assert {"J1", "J7", "safety", "F1"} <= set(rep["per_puck"])

"""Crash safety: SIGKILL the recording process (and its writer process) mid-recording.

A child records at 500 Hz (simulated timestamps, real sleeping) and prints the number of tick
samples the writer process reports as written *and flushed* whenever it grows. The test kills
the child once that number passes 500 (≥ 1 s of samples) and checks that at least the last
printed number of samples is in the file: with the stock ``mcap.stream_reader`` and with
``read_recording`` (``truncated=True``). The assertions count samples; nothing is timed.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from mcap.exceptions import EndOfFile
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader

from wamctl.record import read_recording
from wamctl.record import topics as T

pytestmark = pytest.mark.timeout(120)

CHILD = r"""
import sys, time
import numpy as np
from wamctl.record import RecordingWriter

w = RecordingWriter(sys.argv[1], {"robot": "wam7w", "test": "sigkill"})
print(f"pid {w.writer_pid}", flush=True)
q = np.zeros(7)
quat = np.array([0.0, 0.0, 0.0, 1.0])
w.event(0.0, "start")
w.mp(0.0, "reach")
last = -1
k = 0
while True:
    t = k * 0.002
    q[:] = t
    w.tick(t, q, q, q, np.array([t, 0.0, 0.0]), quat)
    for j in range(10):
        w.can_frame(t, 0x400 + j, b"\x01\x02", "tx" if j == 0 else "rx")
    k += 1
    n = w.flushed_samples
    if n != last:
        print(f"flushed {n}", flush=True)
        last = n
    time.sleep(0.002)
"""


def _run_child(path):
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(path)], stdout=subprocess.PIPE,
                            text=True)
    first = proc.stdout.readline().split()
    assert first[0] == "pid", first
    writer_pid = int(first[1])
    flushed = 0
    for line in proc.stdout:
        flushed = int(line.split()[1])
        if flushed >= 500:
            break
    return proc, writer_pid, flushed


def _stock_count(path):
    """Joint-state messages the stock stream reader yields before the file ends."""
    channels, n, ended = {}, 0, "footer"
    with open(path, "rb") as f:
        try:
            for rec in StreamReader(f).records:
                if isinstance(rec, Channel):
                    channels[rec.id] = rec.topic
                elif isinstance(rec, Message) and channels.get(rec.channel_id) == T.JOINT_STATE:
                    n += 1
        except EndOfFile:
            ended = "EndOfFile"
    return n, ended


def _gone(pid):
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(") ", 1)[1].startswith(("Z", "X"))
    except FileNotFoundError:
        return True


def test_sigkill_of_the_recording_process_writer_finishes_the_file(tmp_path):
    """Only the control process dies: its writer process writes what it got and closes."""
    path = tmp_path / "killed.mcap"
    proc, writer_pid, flushed = _run_child(path)
    proc.send_signal(signal.SIGKILL)
    proc.wait(10)
    for _ in range(2000):  # the writer process notices (stdin EOF) and finishes the file
        if _gone(writer_pid):
            break
        time.sleep(0.005)
    assert _gone(writer_pid)
    n, ended = _stock_count(path)
    assert ended == "footer" and n >= flushed >= 500
    rec = read_recording(path)
    assert rec.truncated and rec.state == "aborted" and not rec.torn
    assert rec.n_samples == n and rec.counts[T.CAN] >= 10 * (flushed - 1)  # the frames follow their tick
    assert [e[1] for e in rec.events] == ["start"] and rec.mp == [(0.0, "reach")]
    assert rec.q[flushed - 1, 0] == pytest.approx((flushed - 1) * 0.002)


def test_sigkill_of_both_processes_leaves_a_readable_torn_file(tmp_path):
    path = tmp_path / "torn.mcap"
    proc, writer_pid, flushed = _run_child(path)
    os.kill(writer_pid, signal.SIGKILL)
    proc.send_signal(signal.SIGKILL)
    proc.wait(10)
    n, ended = _stock_count(path)
    assert ended == "EndOfFile" and n >= flushed >= 500
    rec = read_recording(path)
    assert rec.truncated and rec.torn and rec.state is None
    assert rec.n_samples >= flushed and rec.duration_s >= (flushed - 1) * 0.002 - 1e-9
    r = subprocess.run([sys.executable, "-m", "wamctl", "record", "info", str(path), "--json"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["truncated"] and info["torn"]
    assert info["topics"][T.JOINT_STATE]["count"] == rec.n_samples
    assert info["duration_s"] == pytest.approx(rec.duration_s)

#!/usr/bin/env python3
"""Benchmark: the teach-mode recorder's call costs and its writer process's throughput.

Prints one JSON object. A 500 Hz WAM session gives the recorder one ``tick`` and about ten
CAN frames (``can_tap``) per 2 ms tick, all on the control thread. Measured here:

* ``tick_us`` / ``can_tap_us``: median per-call time in batches of ``--batch`` calls on a
  live recorder (its writer process running), targets ≤ 5 µs and ≤ 2 µs, so that a tick's
  recording costs under 1.5 % of the period;
* ``writer_realtime_factor``: ticks (each with ten CAN frames) the writer process turns into
  flushed MCAP per wall second, divided by 500, with the control side waiting for room
  (``when_full="wait"``); target ≥ 2 (the writer keeps up with twice the real rate on this
  machine, so a 500 Hz session drops nothing);
* ``bytes_per_tick`` of the file, and the writer process's CPU per tick.

The 500 Hz loop with the recorder on against the simulator is in ``loop.py``
(``recording_p99_lateness_ratio``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import can
import numpy as np
from _common import conditions, target

from wamctl.record import RecordingWriter


def _proc_cpu_s(pid: int) -> float | None:
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(") ", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


def call_costs(tmp: str, batch: int, repeats: int) -> dict[str, float]:
    q = np.linspace(-1, 1, 7)
    pos, quat = np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0])
    msg = can.Message(arbitration_id=0x423, data=bytes(range(6)), is_extended_id=False)
    tick_s, tap_s = np.empty(repeats), np.empty(repeats)
    # a ring large enough for the whole measurement: nothing is dropped or waited for
    w = RecordingWriter(os.path.join(tmp, "calls.mcap"), {}, capacity_ticks=batch * repeats + 64,
                        block_can=4096)
    k = 0
    for r in range(repeats):
        t0 = time.perf_counter_ns()
        for _ in range(batch):
            w.tick(k * 0.002, q, q, q, pos, quat)
            k += 1
        tick_s[r] = (time.perf_counter_ns() - t0) / batch / 1e3
        t0 = time.perf_counter_ns()
        for _ in range(batch):
            w.can_tap(time.monotonic(), msg, "rx")
        tap_s[r] = (time.perf_counter_ns() - t0) / batch / 1e3
        time.sleep(0.002)
    summary = w.close()
    return {"tick_median": float(np.median(tick_s)), "tick_p99": float(np.percentile(tick_s, 99)),
            "tap_median": float(np.median(tap_s)), "tap_p99": float(np.percentile(tap_s, 99)),
            "dropped": summary["dropped"]["total"]}


def throughput(tmp: str, ticks: int) -> dict[str, float]:
    q = np.linspace(-1, 1, 7)
    pos, quat = np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0])
    msgs = [can.Message(arbitration_id=0x403 + 0x20 * j, data=bytes(range(6)),
                        is_extended_id=False) for j in range(10)]
    path = os.path.join(tmp, "throughput.mcap")
    w = RecordingWriter(path, {}, when_full="wait")
    cpu0 = _proc_cpu_s(w.writer_pid)
    t0 = time.monotonic()
    for k in range(ticks):
        t = k * 0.002
        w.tick(t, q, q, q, pos, quat)
        for m in msgs:
            w.can_frame(t, m.arbitration_id, m.data, "rx")
    while w.flushed_samples < ticks - 64:  # everything but the last partial block is on disk
        time.sleep(0.001)
    wall = time.monotonic() - t0
    cpu1 = _proc_cpu_s(w.writer_pid)
    summary = w.close()
    cpu = None if cpu0 is None or cpu1 is None else cpu1 - cpu0
    return {"ticks_per_s": ticks / wall, "wall_s": wall, "bytes": summary["bytes"],
            "samples": summary["samples"], "dropped": summary["dropped"]["total"],
            "writer_cpu_us_per_tick": None if cpu is None else cpu / ticks * 1e6}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="fewer repeats and ticks")
    p.add_argument("--batch", type=int, default=200)
    args = p.parse_args(argv)
    repeats = 50 if args.quick else 200
    ticks = 5000 if args.quick else 20000
    with tempfile.TemporaryDirectory(prefix="wamctl-bench-record-") as tmp:
        c = call_costs(tmp, args.batch, repeats)
        th = throughput(tmp, ticks)
    out = {
        "tick_us": target(c["tick_median"], 5.0, unit="us"),
        "can_tap_us": target(c["tap_median"], 2.0, unit="us"),
        "writer_realtime_factor": target(th["ticks_per_s"] / 500.0, 2.0, higher_is_better=True),
        "tick_us_p99_of_batches": c["tick_p99"],
        "can_tap_us_p99_of_batches": c["tap_p99"],
        "bytes_per_tick": th["bytes"] / max(1, th["samples"]),
        "writer_cpu_us_per_tick": th["writer_cpu_us_per_tick"],
        "throughput": th,
        "conditions": conditions(batch=args.batch, repeats=repeats, ticks=ticks,
                                 can_frames_per_tick=10, quick=args.quick),
    }
    json.dump(out, sys.stdout)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

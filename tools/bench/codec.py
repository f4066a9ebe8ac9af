#!/usr/bin/env python3
"""Benchmark: per-frame encode/decode time of the puck codec.

Prints one JSON object. Each path is timed in batches of ``--batch`` calls; the per-frame
time of a batch is its duration divided by the batch size, and the median and p99 are taken
over ``--repeats`` batches. Target: median ≤ 4 µs per frame, so that the ten frames of a
control tick cost under 2 % of the 2 ms period. A bare Python loop doing nothing is measured
in the same run, as the floor the machine sets.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
from _common import conditions, target

from wamctl.puck import codec


def per_call_us(fn, args_list, batch: int, repeats: int) -> tuple[float, float]:
    n = len(args_list)
    samples = np.empty(repeats)
    for r in range(repeats):
        t0 = time.perf_counter_ns()
        for i in range(batch):
            fn(args_list[i % n])
        samples[r] = (time.perf_counter_ns() - t0) / batch / 1e3
    return float(np.median(samples)), float(np.percentile(samples, 99))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=200)
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    args = parser.parse_args(argv)
    if args.quick:
        args.repeats = 30
    rng = np.random.default_rng(0)
    torques = [tuple(float(x) for x in rng.uniform(-9000, 9000, 4)) for _ in range(256)]
    torque_frames = [codec.pack_torques(t) for t in torques]
    counts = [int(x) for x in rng.integers(codec.POSITION_MIN, codec.POSITION_MAX, 256)]
    pos_frames = [codec.encode_position(c) for c in counts]
    replies = [
        (int(v), codec.encode_reply(5, int(v), width=16)) for v in rng.integers(-32768, 32767, 256)
    ]
    paths = {
        "pack_torques": (codec.pack_torques, torques),
        "unpack_torques": (codec.unpack_torques, torque_frames),
        "encode_position": (codec.encode_position, counts),
        "decode_position": (codec.decode_position, pos_frames),
        "encode_set": (lambda v: codec.encode_set(8, v), [v for v, _ in replies]),
        "decode_reply": (lambda d: codec.decode_reply(d, 5), [d for _, d in replies]),
    }
    result: dict[str, object] = {}
    floor_med, _ = per_call_us(lambda x: None, [0], args.batch, args.repeats)
    worst = 0.0
    for name, (fn, data) in paths.items():
        med, p99 = per_call_us(fn, data, args.batch, args.repeats)
        worst = max(worst, med)
        result[f"{name}_us"] = {"median": round(med, 3), "p99": round(p99, 3)}
        result[f"{name}_median_us"] = target(med, 4.0, unit="us")
    result["worst_median_us"] = target(worst, 4.0, unit="us")
    result["tick_share_percent"] = target(100 * worst * 10 / 2000, 2.0, unit="%")
    result["bare_call_floor_us"] = round(floor_med, 3)
    result["conditions"] = conditions(batch=args.batch, repeats=args.repeats)
    json.dump(result, sys.stdout, indent=1)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

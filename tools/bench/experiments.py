#!/usr/bin/env python3
"""Benchmark: reproduction trials of ``wamctl experiment`` and how they fan out.

Prints one JSON object.

* ``seconds_per_trial``: wall seconds of one moving-object reproduction trial (a new lockstep
  rig, the hand initialised, the learned skill played over the CAN protocol until done or
  60 simulated s, judged), from the serial run. Target ≤ 60 s (information: the machine's
  load decides it).
* ``speedup_workers_2``: (wall of the trial set with ``--workers 1``) / (wall of the same
  trial set with ``--workers 2``), measured side by side in this run; the 2-process pool is
  warmed up first (its spawn start-up is reported apart as ``pool_start_s``). Target ≥ 1.7
  on 2 free cores.
* ``identical``: the two runs' trial results are equal (they should be; ``differences`` lists
  what was not). Once, at load 11 on 2 cores, they were not: a preempted control thread then
  skipped replies already queued, which the dispatcher no longer does; on the quiet machine
  after that fix they were identical.

Setup (not timed): one teach job (2 demonstrations, σ = 1 cm) and one skill (global graph,
LR). ``--quick``: 2 trials instead of 4.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
# last: this folder's learning.py must not shadow the learning package
sys.path.append(str(Path(__file__).resolve().parent))

from _common import conditions, target

from wamctl.experiments import moving_object as M
from wamctl.experiments.pool import JobPool


def _noop(*, i: int) -> int:
    return i


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--trials", type=int, default=None)
    args = ap.parse_args(argv)
    n = args.trials or (2 if args.quick else 4)
    out = Path(tempfile.mkdtemp(prefix="wamctl-bench-exp-"))
    t0 = time.perf_counter()
    taught = M.teach_job(sigma=0.01, repetition=0, seed=7, demos=2, out_dir=str(out))
    skill, _ = M._train(taught["files"], "all", "global", "lr", 0, out)
    setup_s = time.perf_counter() - t0
    jobs = [{"skill_path": skill, "seed": 1000 + k} for k in range(n)]

    with JobPool(1, progress=False) as serial:
        t0 = time.perf_counter()
        a = serial.map(M.trial_job, jobs)
        t_serial = time.perf_counter() - t0
    with JobPool(2, progress=False) as pool:
        t0 = time.perf_counter()
        pool.map(_noop, [{"i": 0}, {"i": 1}])  # spawn the workers and import wamctl
        t_start = time.perf_counter() - t0
        t0 = time.perf_counter()
        b = pool.map(M.trial_job, jobs)
        t_pool = time.perf_counter() - t0
    per_trial = t_serial / n
    result = {
        "seconds_per_trial": target(per_trial, 60.0, unit="s"),
        "speedup_workers_2": target(t_serial / t_pool, 1.7, higher_is_better=True, unit="x"),
        "identical": a == b,
        "differences": [{"trial": i, "key": k, "workers_1": x[k], "workers_2": y[k]}
                        for i, (x, y) in enumerate(zip(a, b, strict=True))
                        for k in x if x[k] != y[k]],
        "wall_workers_1_s": round(t_serial, 2),
        "wall_workers_2_s": round(t_pool, 2),
        "pool_start_s": round(t_start, 2),
        "setup_s": round(setup_s, 1),
        "trials": n,
        "task_ok": [t["task_ok"] for t in a],
        "conditions": conditions(trials=n, quick=args.quick, demos=2, graph="global",
                                 classifier="lr"),
    }
    json.dump(result, sys.stdout)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

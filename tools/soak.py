#!/usr/bin/env python3
"""Soak: a lockstep control loop for many ticks; memory growth and tick-cost drift.

Prints ONE JSON object. An in-process lockstep :class:`~sim_bus.server.SimServer` and the
driver (``connect`` + ``activate``) run gravity compensation with torque limits and the
velocity filter, as ``wamctl gravity-comp`` does, for ``--ticks`` ticks (default 10⁶ = 2000
simulated seconds at 500 Hz). Every ``--window`` ticks the process's resident set size
(``/proc/self/statm``) and the wall and control-thread CPU time per tick are sampled.

Figures:

* ``rss_growth_mb``: RSS at the end minus RSS after the warm-up (``--warmup`` ticks), target
  < 1 MB;
* ``tick_cost_drift``: mean control-thread CPU per tick in the last quarter of the windows
  divided by the first quarter after warm-up (reported; target ≤ 1.2);
* ``tick_us``: per-window CPU µs per tick (first, median, last), the wall µs per tick, and the
  integrity counters of the arm (late, rejected, garbage: all 0 on a clean run).

Usage::

    python tools/soak.py [--ticks 1000000] [--window 20000] [--warmup 50000] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent / "bench"))

import numpy as np
from _common import conditions, target


def rss_bytes() -> int:
    """Resident set size of this process [bytes] (Linux /proc)."""
    with open("/proc/self/statm", encoding="ascii") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ticks", type=int, default=1_000_000)
    p.add_argument("--window", type=int, default=20_000)
    p.add_argument("--warmup", type=int, default=50_000)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    if args.ticks < 4 * args.window or args.warmup >= args.ticks - 2 * args.window:
        p.error("need --ticks >= 4 windows and a warm-up that leaves at least 2 windows")

    from sim_bus.server import SimServer
    from wamctl.bus import Dispatcher, open_bus
    from wamctl.control import GravityCompensation, LockstepClock, LoopRunner
    from wamctl.control.apps import arm_estimator, arm_torque_limits
    from wamctl.dynamics import WamDynamics
    from wamctl.robot import connect

    channel = f"virtual:soak-{os.getpid()}"
    samples: list[tuple[int, int, float, float]] = []  # (tick, rss, wall, thread cpu)
    with SimServer(channel, lockstep=True, seed=args.seed) as server:
        bus = open_bus(channel)
        d = Dispatcher(bus)
        try:
            robot = connect(d, wake_settle=0.05, ft=False)
            robot.activate(5.0)
            wam = robot.wam
            dyn = WamDynamics()
            window = args.window

            def on_tick(st) -> None:
                if st.tick % window == 0:
                    samples.append((st.tick, rss_bytes(), time.perf_counter(), time.thread_time()))

            runner = LoopRunner(
                wam, [GravityCompensation(dyn), arm_torque_limits(wam)],
                LockstepClock(reply_timeout=0.05), estimator=arm_estimator(wam, 0.002),
                on_tick=on_tick,
            )
            t0 = time.perf_counter()
            summary = runner.run(ticks=args.ticks, timeout=None)
            wall = time.perf_counter() - t0
            integrity = wam.integrity.as_dict() if hasattr(wam, "integrity") else {}
        finally:
            d.close()
            bus.shutdown()
        sim_s = server.sim_time

    ticks = np.array([s[0] for s in samples], dtype=float)
    rss = np.array([s[1] for s in samples], dtype=float)
    wall_t = np.array([s[2] for s in samples])
    cpu_t = np.array([s[3] for s in samples])
    cpu_us = np.diff(cpu_t) / np.diff(ticks) * 1e6
    wall_us = np.diff(wall_t) / np.diff(ticks) * 1e6
    after = ticks[1:] > args.warmup  # windows that end after the warm-up
    cpu_after = cpu_us[after]
    q = max(1, len(cpu_after) // 4)
    drift = float(cpu_after[-q:].mean() / cpu_after[:q].mean())
    i_warm = int(np.argmax(ticks >= args.warmup))
    growth_mb = float((rss[-1] - rss[i_warm]) / 2**20)
    out = {
        "rss_growth_mb": target(growth_mb, 1.0, unit="MB"),
        "tick_cost_drift": target(drift, 1.2, unit="ratio last/first quarter"),
        "tick_us": {
            "cpu_first": float(cpu_after[0]), "cpu_median": float(np.median(cpu_after)),
            "cpu_last": float(cpu_after[-1]), "wall_median": float(np.median(wall_us[after])),
        },
        "rss_mb": {"after_warmup": float(rss[i_warm] / 2**20), "end": float(rss[-1] / 2**20)},
        "ticks": int(summary["ticks"]),
        "sim_seconds": sim_s,
        "wall_seconds": wall,
        "missed_replies": int(summary["missed_replies"]),
        "integrity": integrity,
        "conditions": conditions(ticks=args.ticks, window=args.window, warmup=args.warmup,
                                 seed=args.seed, transport="virtual (in process), lockstep",
                                 controller="gravity compensation + torque limits"),
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())

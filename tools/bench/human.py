#!/usr/bin/env python3
"""Benchmark: the virtual human's per-physics-step cost (it runs inside the control thread).

Prints one JSON object.

* ``hook_us_per_step``: wall time of :class:`sim_bus.human.VirtualHuman`'s step hook per
  1 ms physics step [µs], measured as (stepping with the human) - (stepping without it) on the
  same ``pick_place`` world, the arm floating on MuJoCo's exact gravity + Coriolis, the human
  teaching the pick-and-place task (no driver: only the hook is timed). Target ≤ 50 µs.
* ``step_us_with_human`` / ``step_us_without``: the two totals (information).

The median of ``--repeats`` runs is taken (the VM is noisy). ``--quick`` shortens it.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
from _common import conditions, target

from sim_bus.human import VirtualHuman, pick_place_task, tool_ik
from sim_bus.physics import make_world
from wamctl.models import config as C

TARGET_US = 50.0


def _run(steps: int, with_human: bool) -> float:
    w = make_world("pick_place", seed=0)
    task = pick_place_task(w.scene, demonstrations=50)
    w.set_arm_joint_positions(tool_ik(w, task.start, task.orientation))
    m2jp_t = np.linalg.inv(C.J2MP_WAM7W).T
    arm = [w.model.joint(n).dofadr[0] for n in C.ARM_JOINT_NAMES]
    bias = w.data.qfrc_bias
    if with_human:
        VirtualHuman(w, task, press=lambda c: {"ok": True}, seed=0).attach()
    else:
        w.add_step_hook(lambda world: None)  # the same per-step loop, an empty hook
    tau = np.empty(7)
    t0 = time.perf_counter()
    for _ in range(steps // 2):
        np.dot(m2jp_t, bias[arm], out=tau)
        w.set_arm_motor_torques(tau)
        w.step(2)
    return (time.perf_counter() - t0) / steps * 1e6


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    steps = 2000 if args.quick else 8000
    repeats = 1 if args.quick else max(1, args.repeats)
    with_h, without = [], []
    for _ in range(repeats):
        without.append(_run(steps, False))
        with_h.append(_run(steps, True))
    w_med, wo_med = statistics.median(with_h), statistics.median(without)
    out = {
        "hook_us_per_step": target(w_med - wo_med, TARGET_US, unit="us"),
        "step_us_with_human": round(w_med, 2),
        "step_us_without": round(wo_med, 2),
        "conditions": conditions(steps=steps, repeats=repeats, scene="pick_place"),
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

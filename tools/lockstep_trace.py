#!/usr/bin/env python3
"""Record a bit-exact trace of a lockstep run (arm + hand, real driver, a controller).

The guard for every speed change in the emulator and the driver's per-tick path: the same
seed must give the same bytes. Prints one JSON object with the SHA-256 of the trace and, with
``--out FILE.npz``, writes the arrays; ``--compare FILE.npz`` reports the first tick and
field that differ (exit status 1 on any difference).

The run: an in-process lockstep :class:`~sim_bus.server.SimServer` (``sim:`` channel, hand,
seed ``--seed``), the driver brought up with :func:`wamctl.robot.connect` (woken, zeroed,
activated), then ``--ticks`` ticks of a :class:`~wamctl.control.ManualRunner` holding a joint
goal pushed away from the start (JointHold + torque limits + the arm estimator); the hand
closes at tick 100 and opens at tick 900 (puck-side moves, so the per-physics-step puck
controllers run). Recorded after every tick: the World's ``qpos``, ``qvel``, ``ctrl``,
``qacc`` and time, the driver's joint positions, velocities and commanded torques.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

FIELDS = ("time", "qpos", "qvel", "ctrl", "qacc", "drv_q", "drv_qd", "drv_tau")


def record(seed: int = 0, ticks: int = 1500) -> dict[str, np.ndarray]:
    from sim_bus.server import SimServer
    from wamctl.bus import Dispatcher, open_bus
    from wamctl.control import JointHold, ManualRunner
    from wamctl.control.apps import arm_estimator, arm_torque_limits
    from wamctl.dynamics import WamDynamics
    from wamctl.robot import connect

    dyn = WamDynamics()
    spec = f"sim:trace-{seed}"
    rows: dict[str, list[np.ndarray]] = {k: [] for k in FIELDS}
    with SimServer(spec, lockstep=True, seed=seed, hand=True) as server:
        bus = open_bus(spec)
        d = Dispatcher(bus)
        try:
            robot = connect(d, wake_settle=0.05, ft=False)
            robot.activate(5.0)
            wam = robot.wam
            goal = np.asarray(wam.update(1.0).q) + np.array(
                [0.05, -0.04, 0.05, 0.05, -0.1, 0.1, 0.15])
            hold = JointHold(dyn, q_goal=goal)
            runner = ManualRunner(wam, [hold, arm_torque_limits(wam)],
                                  estimator=arm_estimator(wam, 0.002), reply_timeout=1.0)
            world = server.world
            data = world.data
            for k in range(ticks):
                if robot.hand is not None and k == 100:
                    robot.hand.close(wait=False)
                if robot.hand is not None and k == 900:
                    robot.hand.open(wait=False)
                st = runner.step()
                rows["time"].append(np.array([data.time]))
                rows["qpos"].append(data.qpos.copy())
                rows["qvel"].append(data.qvel.copy())
                rows["ctrl"].append(data.ctrl.copy())
                rows["qacc"].append(data.qacc.copy())
                rows["drv_q"].append(np.asarray(st.q, dtype=float).copy())
                rows["drv_qd"].append(np.asarray(st.dq, dtype=float).copy())
                rows["drv_tau"].append(np.asarray(st.command, dtype=float).copy())
            runner.stop()
        finally:
            d.close()
            bus.shutdown()
    return {k: np.stack(v) for k, v in rows.items()}


def digest(trace: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for k in FIELDS:
        h.update(k.encode())
        h.update(np.ascontiguousarray(trace[k]).tobytes())
    return h.hexdigest()


def first_difference(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> dict | None:
    for k in FIELDS:
        x, y = a[k], b[k]
        if x.shape != y.shape:
            return {"field": k, "shapes": [list(x.shape), list(y.shape)]}
        bad = np.nonzero(np.any(x.reshape(len(x), -1) != y.reshape(len(y), -1), axis=1))[0]
        if bad.size:
            t = int(bad[0])
            return {"field": k, "tick": t, "max_abs": float(np.max(np.abs(x[t] - y[t])))}
    return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--ticks", type=int, default=1500)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--compare", type=Path)
    args = ap.parse_args(argv)
    trace = record(args.seed, args.ticks)
    out = {"sha256": digest(trace), "ticks": args.ticks, "seed": args.seed}
    if args.out:
        np.savez(args.out, **trace)
    rc = 0
    if args.compare:
        ref = dict(np.load(args.compare))
        diff = first_difference(ref, trace)
        out["identical"] = diff is None
        out["difference"] = diff
        rc = 0 if diff is None else 1
    print(json.dumps(out))
    return rc


if __name__ == "__main__":
    sys.exit(main())

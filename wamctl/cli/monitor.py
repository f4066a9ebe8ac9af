"""``wamctl monitor``: live joint angles, velocities, torques and safety state.

Brings the arm up without zeroing and without changing the safety limits (discover, wake,
CTS/IPNM, MODE untouched except that sleeping pucks are woken), then samples at ``--rate``
Hz until ``--seconds`` or ``--count`` is reached (one of them is required, so the command
always ends). Each sample is one GET P to group 4 (the arm positions), one GET T to group 4
(the torque each puck currently applies, converted back to joint N·m) and one GET MODE to
the safety puck. Velocities are backward differences between samples (unfiltered).

Output: a text line per sample; with ``--json`` one JSON object per sample (JSON lines)::

    {"t": 0.02, "sample": 1, "q": [7 floats, rad], "dq": [rad/s], "torque": [N·m],
     "safety": "IDLE", "n_missing": 0}

and with ``--json --summary`` a single object instead::

    {"samples": 50, "seconds": 1.0, "q_first": [...], "q_last": [...], "q_min": [...],
     "q_max": [...], "missing": 0, "safety_modes": {"IDLE": 50}, "zeroed": true, "robot": "wam7w"}

With ``--sim --lockstep`` each sample advances the simulator by one control period: ``t``,
``dq`` and ``--seconds`` then count simulated time and the loop does not sleep (``--rate``
only matters in real time). Do not run it against a lockstep simulator that another process
drives: each GET P to group 4 advances simulated time there.
"""

from __future__ import annotations

import argparse
import time
from collections import Counter

import numpy as np

from wamctl.cli.common import add_bus_arguments, bus_session, emit, float_in, int_in, seconds_arg
from wamctl.cli.discover import add_wake_argument, wake_settle
from wamctl.devices.group import PuckGroup
from wamctl.errors import ConfigurationError, DiscoveryError, PuckTimeoutError
from wamctl.puck.ids import Group
from wamctl.puck.properties import SafetyMode
from wamctl.robot.connect import connect

#: Simulated seconds per GET P of a lockstep simulator in another process (its default
#: control period; ``wamctl sim status`` shows the one it runs).
LOCKSTEP_PERIOD = 0.002

__all__ = ["register", "run"]


def register(subparsers) -> None:
    p = subparsers.add_parser("monitor", help="live joint angles, velocities, torques, safety state",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds", type=seconds_arg(allow_zero=False), default=None,
                   help="stop after this many seconds")
    p.add_argument("--count", type=int_in(1, 10**9, name="count"), default=None,
                   help="stop after this many samples")
    p.add_argument("--rate", type=float_in(0, 1000, low_open=True, name="rate"), default=50.0,
                   help="samples per second (default 50)")
    p.add_argument("--summary", action="store_true", help="with --json: one summary object at the end")
    p.add_argument("--no-torque", action="store_true", help="skip the GET T of each sample")
    p.add_argument("--window", type=float_in(0, 10, low_open=True, name="seconds"), default=None,
                   metavar="S", help="seconds each discovery probe waits for a reply (default "
                                     "0.01; more for a slow transport)")
    add_wake_argument(p)
    add_bus_arguments(p)
    p.set_defaults(func=run)


def _mode_name(mode: int | None) -> str:
    if mode is None:
        return "?"
    try:
        return SafetyMode(mode).name
    except ValueError:
        return str(mode)


def run(args: argparse.Namespace) -> int:
    if args.seconds is None and args.count is None:
        raise ConfigurationError("give --seconds N or --count N so that monitor ends")
    if args.rate <= 0:
        raise ConfigurationError(f"--rate must be positive, got {args.rate}")
    period = 1.0 / args.rate
    with bus_session(args) as session:
        extra = {} if args.window is None else {"probe_window": args.window}
        robot = connect(session.dispatcher, zero=False, hand=False, ft=False, load_default_limits=False,
                        poll_safety=True, wake_settle=wake_settle(args, session), **extra)
        wam = robot.wam
        if wam is None:
            raise DiscoveryError("no arm on the bus")
        zeroed = robot.safety.is_zeroed()
        group = PuckGroup(int(Group.WAM), wam.pucks)
        tr = wam.transmission
        torque = np.zeros(wam.n_dof)
        pt = np.zeros(wam.n_dof)
        modes: Counter[str] = Counter()
        first = last = None
        q_min = np.full(wam.n_dof, np.inf)
        q_max = np.full(wam.n_dof, -np.inf)
        missing = 0
        n = 0
        # lockstep: one sample = one GET P = one control period of simulated time; a simulator
        # in another process says its clock through the protocol (wamctl.puck.sim_clock)
        sim_period = session.server.control_period if session.lockstep else None
        if sim_period is None and session.server is None:
            from wamctl.puck.sim_clock import peer_clock

            if peer_clock(lambda name: robot.safety.puck.get(name, timeout=0.05,
                                                            retries=1)) == "lockstep":
                sim_period = LOCKSTEP_PERIOD
        t0 = time.monotonic()
        next_t = t0
        summary = args.json and args.summary
        if not args.json and not zeroed:
            emit(args, {}, "note: the arm is not zeroed (run 'wamctl zero'); angles are relative")
        while True:
            now = t0 + n * sim_period if sim_period is not None else time.monotonic()
            if args.seconds is not None and now - t0 >= args.seconds:
                break
            if args.count is not None and n >= args.count:
                break
            r = wam.update(timeout=0.01, now=now if sim_period is not None else None)
            n += 1
            missing += r.n_missing
            if not args.no_torque:
                try:
                    values = group.get("T", timeout=0.01, retries=0)
                    for i, pid in enumerate(wam.ids):
                        pt[i] = values[pid]
                    tr.puck_to_joint_torque(pt, out=torque)
                except PuckTimeoutError:
                    torque[:] = np.nan
            mode = _mode_name(r.safety_mode)
            modes[mode] += 1
            np.minimum(q_min, r.q, out=q_min)
            np.maximum(q_max, r.q, out=q_max)
            if first is None:
                first = r.q.tolist()
            last = r.q.tolist()
            sample = {"t": round(now - t0, 6), "sample": n, "q": r.q.tolist(), "dq": r.dq.tolist(),
                      "torque": None if args.no_torque else torque.tolist(), "safety": mode,
                      "n_missing": r.n_missing}
            if not summary:
                text = (f"{now - t0:7.3f}s  q=[{' '.join(f'{x:+.4f}' for x in r.q)}]  "
                        f"dq=[{' '.join(f'{x:+.3f}' for x in r.dq)}]  "
                        + ("" if args.no_torque else f"tau=[{' '.join(f'{x:+.2f}' for x in torque)}]  ")
                        + f"safety={mode}" + (f"  missing={r.n_missing}" if r.n_missing else ""))
                emit(args, sample, text)
            if sim_period is not None:
                continue
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                next_t = time.monotonic()
        if summary:
            emit(args, {
                "samples": n, "seconds": round((n * sim_period) if sim_period is not None
                                               else time.monotonic() - t0, 4), "q_first": first, "q_last": last,
                "q_min": q_min.tolist() if n else None, "q_max": q_max.tolist() if n else None,
                "missing": missing, "safety_modes": dict(modes), "zeroed": zeroed, "robot": robot.kind,
            })
    return 0

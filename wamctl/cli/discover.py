"""``wamctl discover``: which pucks are on the bus, and which robot they make.

Probes the known ids one at a time (safety puck first; ``--full`` probes 1-31), never with a
broadcast, then reads ROLE, VERS and STAT of each puck that answers. To tell a wrist from
gimbals on a 7-DOF arm, puck 7 is woken and its POLES read, as libbarrett does during
enumeration (``--no-wake`` skips this; the robot is then reported as ``"wam7"``).

JSON (``--json``)::

    {"pucks": [{"id": 10, "role": "SAFETY", "role_word": 2, "status": "READY", "version": 150},
               {"id": 1, "role": "TATER", "role_word": 256, "status": "RESET", "version": 175}, ...],
     "robot": "wam7w", "hand": true, "ft": false, "safety": true, "seconds": 0.21}
"""

from __future__ import annotations

import argparse

from wamctl.cli.common import add_bus_arguments, bus_session, emit, float_in
from wamctl.robot.discovery import KNOWN_IDS, PROBE_WINDOW, arm_kind, discover
from wamctl.robot.wakeup import wake

__all__ = ["register", "run", "wake_settle"]


def wake_settle(args: argparse.Namespace, session) -> float:
    """Seconds to wait after waking pucks: ``--wake-settle``, else the simulator's wake delay
    with a margin, else libbarrett's 1.0 s."""
    if getattr(args, "wake_settle", None) is not None:
        return float(args.wake_settle)
    server = getattr(session, "server", None)
    if server is not None and hasattr(server, "wake_delay"):
        return max(0.02, 2.0 * float(server.wake_delay))
    return 1.0


def add_wake_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--wake-settle", type=float_in(0, 60, name="seconds"), default=None, metavar="S",
                        help="seconds to wait after waking pucks (default 1.0; with --sim the "
                             "simulator's wake delay)")


def register(subparsers) -> None:
    p = subparsers.add_parser("discover", help="list the pucks on the bus and the robot they make",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--full", action="store_true", help="probe every id 1-31, not only the known ones")
    p.add_argument("--window", type=float_in(0, 10, low_open=True, name="seconds"),
                   default=PROBE_WINDOW, metavar="S",
                   help=f"seconds each probe waits for a reply (default {PROBE_WINDOW})")
    p.add_argument("--no-wake", action="store_true",
                   help="do not wake puck 7 to tell a wrist from gimbals")
    add_wake_argument(p)
    add_bus_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    with bus_session(args) as session:
        ids = range(1, 32) if args.full else KNOWN_IDS
        inv = discover(session.dispatcher, ids=ids, window=args.window)
        if args.no_wake and set(inv.arm_ids) == set(range(1, 8)) and not inv.pucks[7].awake:
            inv.kind = "wam7"
        else:
            settle = wake_settle(args, session)
            arm_kind(inv, wake_one=lambda p: wake([p], settle=settle))
        payload = inv.as_dict()
        lines = [f"{'id':>3}  {'role':<8} {'role word':>9}  {'status':<6} {'VERS':>5}"]
        for d in payload["pucks"]:
            lines.append(f"{d['id']:>3}  {d['role']:<8} {d['role_word']:#9x}  {d['status']:<6} {d['version']:>5}")
        lines.append(
            f"robot: {payload['robot'] or 'none'}   hand: {'yes' if payload['hand'] else 'no'}   "
            f"F/T: {'yes' if payload['ft'] else 'no'}   safety: {'yes' if payload['safety'] else 'no'}"
            f"   ({payload['seconds'] * 1e3:.0f} ms)"
        )
        emit(args, payload, "\n".join(lines))
    return 0 if inv.pucks else 1

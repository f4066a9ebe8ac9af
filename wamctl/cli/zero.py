"""``wamctl zero``: define the arm's position as its home pose (spec §5.6).

The arm must rest in the home pose (folded, J4 bent 3.13 rad on a wam7w) when this runs:
the pucks' counts are *defined* from it. Steps: discover, wake, MODE IDLE to the arm,
IFAULT := 5, SET P := floor(j2pp · home) per puck, ZERO := 1, then one read-back.

If the safety puck already says ZERO = 1 nothing is written unless ``--force``. On a real
robot the command asks for confirmation unless ``--yes`` (with ``--sim`` it does not ask).

JSON: ``{"zeroed": true, "already": false, "robot": "wam7w", "home": [...], "counts": [...],
"q": [...], "max_error_counts": 0.3}``.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from wamctl.cli.common import (add_bus_arguments, bus_session, check_joint_values,
                               check_not_active, emit, finite_float)
from wamctl.cli.discover import add_wake_argument, wake_settle
from wamctl.errors import ConfigurationError, DiscoveryError
from wamctl.robot.connect import connect

__all__ = ["register", "run"]


def register(subparsers) -> None:
    p = subparsers.add_parser("zero", help="define the current pose as the home pose",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--force", action="store_true", help="zero even if the safety puck says ZERO = 1")
    p.add_argument("--yes", action="store_true", help="do not ask; the arm is in the home pose")
    p.add_argument("--home", type=finite_float, nargs="+", metavar="Q",
                   help="home pose in rad (default: the model's home pose)")
    add_wake_argument(p)
    add_bus_arguments(p)
    p.set_defaults(func=run)


def _confirm(args: argparse.Namespace) -> None:
    if args.yes or args.sim:
        return
    if not sys.stdin.isatty():
        raise ConfigurationError("zeroing needs the arm in its home pose: pass --yes to confirm")
    try:
        answer = input("Is the WAM resting in its home pose (folded, J4 bent)? [y/N] ")
    except EOFError:
        answer = ""
    if answer.strip().lower() not in ("y", "yes"):
        raise ConfigurationError("not zeroed: put the arm in its home pose first")


def run(args: argparse.Namespace) -> int:
    if args.home is not None and len(args.home) in (4, 7):  # before anything is sent
        check_joint_values(args.home, "wam7w" if len(args.home) == 7 else "wam4", what="--home")
    with bus_session(args) as session:
        check_not_active(session.dispatcher, command="zeroing")
        robot = connect(session.dispatcher, zero=False, hand=False, ft=False,
                        wake_settle=wake_settle(args, session))
        wam = robot.wam
        if wam is None:
            raise DiscoveryError("no arm on the bus")
        if args.home is not None:
            check_joint_values(args.home, robot.kind, what="--home")
        home = wam.home if args.home is None else np.asarray(args.home, dtype=float)
        already = robot.safety.is_zeroed()
        counts = None
        if not already or args.force:
            _confirm(args)
            counts = wam.define_position(home)
        r = wam.update(timeout=0.05)
        err = np.abs(wam.transmission.joint_to_counts(r.q - home))
        payload = {
            "zeroed": robot.safety.is_zeroed(),
            "already": already and not args.force,
            "robot": robot.kind,
            "home": home.tolist(),
            "counts": None if counts is None else counts.tolist(),
            "q": r.q.tolist(),
            "max_error_counts": float(err.max()),
        }
        if payload["already"]:
            text = "already zeroed (ZERO = 1); pass --force to define the home pose again"
        else:
            text = (f"zeroed {robot.kind} at home [{' '.join(f'{x:.3f}' for x in home)}]; "
                    f"read back within {err.max():.2f} counts")
        emit(args, payload, text)
    return 0

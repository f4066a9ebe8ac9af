"""``wamctl hand``: initialise, open, close or move the BarrettHand.

::

    wamctl hand init                              HI: fingers, then spread (run once after power-up)
    wamctl hand open  [--digits f1,f2,f3,spread]  move to OT
    wamctl hand close [--digits ...]              move to CT (stops on stall or strain)
    wamctl hand move  --radians A B C D           trapezoidal move (inner-joint / spread rad)
    wamctl hand move  --counts A B C D            ... in motor counts
    wamctl hand state                             positions and strain gauges only

Each command waits until the digits stop (``--no-wait`` returns at once) and prints the
final state. Targets are checked before anything is sent: ``--radians`` within the hand's
range (fingers 0..140° inner joint, spread 0..180°), ``--counts`` within the same range in
counts. Ctrl-C or SIGTERM during a move puts the hand pucks in MODE IDLE. JSON: ``{"command": "close", "counts": [4 ints], "radians": [4 floats],
"strain": [4 ints], "seconds": 1.2}``.
"""

from __future__ import annotations

import argparse
import time

from wamctl.cli.common import (add_bus_arguments, bus_session, check_hand_counts, check_hand_radians,
                               emit, finite_float, float_in)
from wamctl.cli.discover import add_wake_argument, wake_settle
from wamctl.devices.hand import F1, F2, F3, SPREAD, WHOLE_HAND, Hand
from wamctl.errors import ConfigurationError, DiscoveryError
from wamctl.puck import codec
from wamctl.puck.ids import HAND_IDS, Group
from wamctl.robot.discovery import discover
from wamctl.robot.wakeup import wake

__all__ = ["parse_digits", "register", "run"]

_DIGIT_NAMES = {"f1": F1, "f2": F2, "f3": F3, "spread": SPREAD, "s": SPREAD, "grasp": F1 | F2 | F3,
                "all": WHOLE_HAND}


def parse_digits(text: str) -> int:
    """``"f1,f3"`` → bitmask 5; ``"all"`` → 15."""
    mask = 0
    for part in text.lower().replace(" ", "").split(","):
        if part not in _DIGIT_NAMES:
            raise ConfigurationError(f"unknown digit {part!r}; use f1, f2, f3, spread, grasp or all")
        mask |= _DIGIT_NAMES[part]
    return mask


def register(subparsers) -> None:
    p = subparsers.add_parser("hand", help="initialise, open, close or move the BarrettHand",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("action", choices=("init", "open", "close", "move", "state"))
    p.add_argument("--digits", type=parse_digits, default=WHOLE_HAND, help="f1,f2,f3,spread (default all)")
    target = p.add_mutually_exclusive_group()
    target.add_argument("--radians", type=finite_float, nargs=4, metavar=("F1", "F2", "F3", "SPREAD"))
    target.add_argument("--counts", type=finite_float, nargs=4, metavar=("F1", "F2", "F3", "SPREAD"))
    p.add_argument("--no-wait", action="store_true", help="do not wait for the move to end")
    p.add_argument("--timeout", type=float_in(0, 600, low_open=True, name="timeout"), default=20.0,
                   help="seconds to wait for the move")
    add_wake_argument(p)
    add_bus_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.action == "move" and args.radians is None and args.counts is None:
        raise ConfigurationError("hand move needs --radians or --counts (4 values)")
    if args.action != "move" and (args.radians is not None or args.counts is not None):
        raise ConfigurationError(f"--radians/--counts go with 'hand move', not 'hand {args.action}'")
    if args.radians is not None:
        check_hand_radians(args.radians)
    if args.counts is not None:
        check_hand_counts(args.counts)  # nominal CTS; checked again with the pucks' own below
    with bus_session(args) as session:
        d = session.dispatcher
        inv = discover(d, ids=HAND_IDS)
        if not inv.hand:
            raise DiscoveryError(f"no BarrettHand: pucks {sorted(inv.pucks)} of {list(HAND_IDS)} answered")
        pucks = [inv.pucks[i] for i in HAND_IDS]
        wake(pucks, settle=wake_settle(args, session))
        tick = None
        if session.lockstep:
            # a lockstep simulator advances only on the arm's GET P: keep it moving while waiting
            get_p = codec.make_get_positions(int(Group.WAM))

            def tick() -> None:
                d.send(get_p)
                time.sleep(0.0005)

        hand = Hand(pucks, tick=tick)
        if args.counts is not None:
            check_hand_counts(args.counts, hand.counts_per_rad)
        session.guard(hand)
        wait = not args.no_wait
        if wait and args.action != "state":
            import sys

            sys.stderr.write(f"wamctl hand: {args.action} running, waiting up to {args.timeout:g} s "
                             "(Ctrl-C or SIGTERM stops the hand)\n")
            sys.stderr.flush()
        t0 = time.monotonic()
        if args.action == "init":
            hand.initialize(timeout=args.timeout)
        elif args.action == "open":
            hand.open(args.digits, wait=wait, timeout=args.timeout)
        elif args.action == "close":
            hand.close(args.digits, wait=wait, timeout=args.timeout)
        elif args.action == "move":
            if args.radians is not None:
                hand.move_to(args.radians, args.digits, wait=wait, timeout=args.timeout)
            else:
                hand.move_counts(args.counts, args.digits, wait=wait, timeout=args.timeout)
        counts = hand.counts()
        radians = counts / hand.counts_per_rad
        strain = hand.strain_gauges()
        payload = {"command": args.action, "counts": [int(c) for c in counts], "radians": radians.tolist(),
                   "strain": strain.tolist(), "seconds": round(time.monotonic() - t0, 3)}
        text = (f"hand {args.action}: counts {payload['counts']}  rad "
                f"[{' '.join(f'{x:.3f}' for x in radians)}]  SG {payload['strain']}")
        emit(args, payload, text)
    return 0

"""What the arm-running commands (teach, play, serve) share: loop options, bring-up, metadata.

``add_loop_arguments`` adds ``--rate``, ``--spin-us``, ``--sched-fifo``, ``--cpu`` and
``--activate-timeout``; :func:`bring_up` connects (discovery, wake, zero, safety start-up),
checks the arm is a 7-DOF WAM, builds the dynamics model and the clock (lockstep with a
lockstep simulator, else real time), and returns them with the metadata a recording stores.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from typing import Any

from wamctl.errors import ConfigurationError

__all__ = ["ArmContext", "add_loop_arguments", "bring_up"]


def add_loop_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("control loop")
    from wamctl.cli import common as C

    g.add_argument("--rate", type=C.float_in(0, 1000, low_open=True, name="rate"), default=500.0,
                   metavar="HZ",
                   help="control rate (default 500)")
    g.add_argument("--spin-us", type=C.float_in(0, 1e5, name="spin-us"), default=350.0,
                   metavar="US",
                   help="real time: spin before each deadline (default 350; 0 = sleep only)")
    g.add_argument("--sched-fifo", action="store_true", help="ask for SCHED_FIFO for the loop")
    g.add_argument("--cpu", type=int, default=None, metavar="N",
                   help="pin the control thread to CPU N")
    g.add_argument("--activate-timeout", type=C.seconds_arg(allow_zero=False), default=60.0,
                   metavar="S",
                   help="stop if the arm is not activated (Shift+Activate) within S control "
                        "seconds (default 60)")
    g.add_argument("--no-hand-init", action="store_true",
                   help="the hand is already initialised: skip HI")


def add_tracker_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--tracker", choices=("sim",), default=None,
                   help="object poses for the object:tracked channel: 'sim' = the simulated "
                        "scene's magnetic tracker (with --sim --lockstep)")


def make_tracker(args: argparse.Namespace, session: Any) -> Any:
    """The tracker ``--tracker`` names (None without one)."""
    if getattr(args, "tracker", None) != "sim":
        return None
    from wamctl.simulation import sim_tracker

    return sim_tracker(session.server)


def check_socket_path(path: str) -> None:
    """A control socket can be created at ``path`` (its directory exists and is writable)."""
    import os

    d = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(d):
        raise ConfigurationError(f"--socket {path!r}: directory {d!r} does not exist")
    if not os.access(d, os.W_OK):
        raise ConfigurationError(f"--socket {path!r}: directory {d!r} is not writable")


def check_loop_arguments(args: argparse.Namespace) -> float:
    """Validate the loop options; returns the control period [s]."""
    rate = args.rate
    if not math.isfinite(rate) or not 0 < rate <= 1000:
        raise ConfigurationError(f"--rate must be in (0, 1000] Hz, got {rate}")
    if not math.isfinite(args.spin_us) or not 0 <= args.spin_us < 1e6 / rate:
        raise ConfigurationError(f"--spin-us must be in [0, period), got {args.spin_us}")
    t = args.activate_timeout
    if not math.isfinite(t) or t <= 0:
        raise ConfigurationError(f"--activate-timeout must be a positive number, got {t}")
    if args.cpu is not None:
        import os

        cpus = os.sched_getaffinity(0)
        if args.cpu not in cpus:
            raise ConfigurationError(f"--cpu {args.cpu}: this process may run on CPUs "
                                     f"{sorted(cpus)} only")
    return 1.0 / rate


@dataclass
class ArmContext:
    """A connected arm and what runs it."""

    robot: Any
    wam: Any
    hand: Any
    dynamics: Any
    clock: Any
    period: float
    lockstep: bool
    metadata: dict[str, Any]


def bring_up(args: argparse.Namespace, session: Any, period: float) -> ArmContext:
    """Connect, check, and build dynamics, clock and recording metadata."""
    from wamctl import __version__
    from wamctl.cli import common as C
    from wamctl.cli.discover import wake_settle
    from wamctl.control import LockstepClock, RealTimeClock
    from wamctl.dynamics import WamDynamics
    from wamctl.errors import DiscoveryError
    from wamctl.robot.connect import connect

    C.check_not_active(session.dispatcher, command=f"wamctl {getattr(args, 'command', '')}")
    robot = connect(session.dispatcher, hand=not getattr(args, "no_hand", False), ft=False,
                    wake_settle=wake_settle(args, session))
    if hasattr(session, "guard"):
        session.guard(robot)  # safe stop on any abnormal exit, said in the final line
    wam = robot.wam
    if wam is None:
        raise DiscoveryError("no arm on the bus")
    if wam.n_dof != 7:
        raise ConfigurationError(f"this command needs the 7-DOF WAM; this is a {robot.kind}")
    dyn = WamDynamics(hand=robot.hand is not None)
    lockstep = bool(session.lockstep)
    clock = (LockstepClock() if lockstep else
             RealTimeClock(spin=args.spin_us * 1e-6, sched_fifo=args.sched_fifo, cpu=args.cpu))
    inv = robot.inventory.as_dict() if robot.inventory is not None else {}
    meta = {
        "software": {"wamctl": __version__},
        "robot": {"kind": robot.kind, "pucks": inv.get("pucks", []),
                  "zeroed_now": bool(robot.zeroed_now),
                  "home_rad": None if wam.home is None else [float(v) for v in wam.home]},
        "bus": session.spec,
        "clock": "lockstep" if lockstep else "realtime",
        "period_s": period,
    }
    return ArmContext(robot=robot, wam=wam, hand=robot.hand, dynamics=dyn, clock=clock,
                      period=period, lockstep=lockstep, metadata=meta)


def end_of_command(ctx: ArmContext) -> str:
    """The command is over: the arm and the safety module to IDLE, confirmed per puck (the
    next command starts with Shift+Activate, as a session on the robot does). Returns the
    stop report's one-line summary."""
    report = ctx.wam.safe_stop()
    return report.summary() if hasattr(report, "summary") else "arm stopped"

"""``wamctl gravity-comp``: float the arm in gravity compensation (teach mode without recording).

The control loop starts at once and already compensates gravity while the safety module is
still IDLE, so the arm does not drop when you press Shift+Activate (with ``--sim`` the
simulator activates by itself). ``--seconds`` counts powered time from activation; 0 runs
until Ctrl-C. At the end the arm goes to IDLE (resistive braking).

With ``--sim --lockstep`` the simulated WAM advances one control period per tick, as fast as
the CPU allows (10 simulated seconds take a few wall seconds); without ``--lockstep`` the
loop runs in real time (absolute deadlines, hybrid sleep + spin; ``--sched-fifo`` and
``--cpu`` are requested and reported, never required; they are refused with ``--lockstep``,
where there is no real-time loop to apply them to). Ctrl-C or SIGTERM ends the run: the arm
goes IDLE, the summary is printed and the exit code is 130.

The clock follows the peer: against a simulator in another process (``--bus
remote:...``) the driver reads which clock it runs from its safety puck (``X6``/``X7``, see
:mod:`wamctl.puck.sim_clock`) and refuses a mismatch: a lockstep simulator needs
``--lockstep`` (its time moves only with the ticks), and ``--lockstep`` needs a lockstep
simulator.

JSON (``--json``): ``tool_drift_m`` (largest tool displacement from its position at
activation), ``max_joint_drift_rad`` (largest |q_end − q_start| over the joints, the wrist's
turning that the tool figure hides), ``sim_clock`` (the peer's clock, ``null`` on hardware),
``ticks``, ``late_ticks``, ``missed_replies``, ``lateness_us`` (p50/p90/p99/
p999/max), ``period_s``, ``sched_fifo`` (granted?), ``mode`` (lockstep/realtime),
``active_seconds``, ``wall_s``, ``robot``, ...
"""

from __future__ import annotations

import argparse
import time

from wamctl.cli import common as C
from wamctl.cli.common import add_bus_arguments, bus_session, emit, float_in, int_in
from wamctl.cli.discover import add_wake_argument, wake_settle
from wamctl.errors import ConfigurationError, DiscoveryError, SafetyFault

__all__ = ["check_clock", "register", "run"]


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "gravity-comp", help="float the arm in gravity compensation",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--seconds", type=C.seconds_arg(allow_zero=True), default=10.0, metavar="N",
                   help="powered seconds, counted from activation (0: until Ctrl-C; default 10)")
    p.add_argument("--rate", type=float_in(0, 2000, low_open=True, name="rate"), default=500.0,
                   metavar="HZ",
                   help="control rate (default 500; libbarrett allows up to 1000)")
    p.add_argument("--payload-mass", type=float_in(0, 4, name="payload mass"), default=0.0,
                   metavar="KG",
                   help="payload at the tool")
    p.add_argument("--payload-com", type=float_in(-0.5, 0.5, name="payload COM"), nargs=3,
                   default=None, metavar=("X", "Y", "Z"),
                   help="payload centre of mass in the tool frame [m]")
    p.add_argument("--activate-timeout", type=float_in(0, 3600, low_open=True, name="seconds"),
                   default=30.0, metavar="S",
                   help="give up if the arm is not activated within S control seconds (default 30)")
    p.add_argument("--sched-fifo", action="store_true",
                   help="ask for SCHED_FIFO (priority 50) for the loop")
    p.add_argument("--cpu", type=int_in(0, 4095, name="CPU"), default=None, metavar="N",
                   help="pin the control thread to CPU N")
    p.add_argument("--spin-us", type=float_in(0, 5000, name="spin"), default=350.0, metavar="US",
                   help="real time: spin before each deadline (default 350; 0 = sleep only)")
    p.add_argument("--max-missed", type=int_in(1, 10**6, name="count"), default=5, metavar="N",
                   help="watchdog: missed-reply ticks in a row that stop the arm (default 5)")
    p.add_argument("--max-late", type=int_in(1, 10**6, name="count"), default=25, metavar="N",
                   help="watchdog: late ticks in a row that stop the arm (default 25)")
    add_wake_argument(p)
    add_bus_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from wamctl.control import LockstepClock, RealTimeClock, Watchdog
    from wamctl.control.apps import run_gravity_compensation
    from wamctl.dynamics import WamDynamics
    from wamctl.robot.connect import connect

    if args.cpu is not None:
        import os

        allowed = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
        if allowed is not None and args.cpu not in allowed:
            raise ConfigurationError(f"--cpu {args.cpu}: this process may run on CPUs {allowed}")
    if args.sim and args.lockstep and (args.cpu is not None or args.sched_fifo):
        raise ConfigurationError("--cpu and --sched-fifo apply to the real-time loop, not to --lockstep")
    period = 1.0 / args.rate
    options = {}
    if args.sim:
        options["control_period"] = period
    with bus_session(args, **options) as session:
        lockstep = session.lockstep
        C.check_not_active(session.dispatcher, command="gravity-comp")
        robot = connect(session.dispatcher, hand=not getattr(args, "no_hand", False), ft=False,
                        wake_settle=wake_settle(args, session))
        session.guard(robot)
        wam = robot.wam
        if wam is None:
            raise DiscoveryError("no arm on the bus")
        sim_clock = check_clock(args, session, robot)
        lockstep = lockstep or sim_clock == "lockstep"
        if wam.n_dof != 7:
            raise ConfigurationError(f"gravity-comp needs the 7-DOF model; this is a {robot.kind}")
        dyn = WamDynamics(hand=robot.hand is not None or bool(args.sim and not args.no_hand),
                          payload_mass=args.payload_mass, payload_com=args.payload_com)
        if lockstep:
            clock = LockstepClock()
        else:
            clock = RealTimeClock(spin=args.spin_us * 1e-6, sched_fifo=args.sched_fifo,
                                  cpu=args.cpu)
        import sys

        status = (f"wamctl gravity-comp: loop running on {robot.kind}; "
                  + ("waiting for Shift+Activate, then " if not args.sim else "")
                  + (f"{args.seconds:g} s powered" if args.seconds else "until Ctrl-C")
                  + " (Ctrl-C or SIGTERM stops the arm)\n")
        said = []

        def on_tick(state) -> None:  # control thread: one write, on the first tick only
            if not said:
                said.append(True)
                sys.stderr.write(status)
                sys.stderr.flush()

        t0 = time.perf_counter()
        try:
            result = run_gravity_compensation(
                wam, seconds=args.seconds or None, clock=clock, dynamics=dyn, period=period,
                watchdog=Watchdog(max_missed=args.max_missed, max_late=args.max_late),
                activate_timeout=args.activate_timeout, on_tick=on_tick,
            )
        except SafetyFault as exc:
            hint = _pendant_hint(session.spec, exc.code) if sim_clock is not None else None
            if hint is None:
                raise
            raise SafetyFault(f"{exc}; {hint}", code=exc.code) from exc
        # the command is over: the arm and the safety module go to IDLE (the next command
        # starts with Shift+Activate, as a session on the robot does)
        stop = wam.safe_stop()
        total = time.perf_counter() - t0
        if result["interrupted"]:
            session.stop_guarded()  # the loop already went IDLE; confirm it for the final line
    clock_info = result.pop("clock", {})
    payload = {
        "robot": robot.kind,
        "mode": "lockstep" if lockstep else "realtime",
        "bus": session.spec,
        "sim_clock": sim_clock,
        "tool_drift_m": result["tool_drift_m"],
        "max_joint_drift_rad": result["max_joint_drift_rad"],
        "ticks": result["ticks"],
        "late_ticks": result["late_ticks"],
        "missed_replies": result["missed_replies"],
        "missed_reply_ticks": result["missed_reply_ticks"],
        "skipped_deadlines": result["skipped_deadlines"],
        "period_s": period,
        "sched_fifo": bool(clock_info.get("sched_fifo", False)),
        "sched_fifo_requested": bool(clock_info.get("sched_fifo_requested", False)),
        "cpu": clock_info.get("cpu"),
        "gc_frozen": bool(clock_info.get("gc_frozen", False)),
        "lateness_us": result.get("lateness_us"),
        "work_us": result.get("work_us"),
        "period_measured_s": result.get("period_measured_s"),
        "active_seconds": result["active_seconds"],
        "activated_after_s": result["activated_after_s"],
        "tool_drift_final_m": result["tool_drift_final_m"],
        "saturated_ticks": result["saturated_ticks"],
        "interrupted": result["interrupted"],
        "arm_stop": stop.summary(),
        "wall_s": total,
        "loop_wall_s": result.get("wall_s"),
        "cpu_us_per_tick": result.get("cpu_us_per_tick"),
        "q_start": result["q_start"],
        "q_end": result["q_end"],
    }
    if lockstep and payload["loop_wall_s"]:
        payload["sim_seconds_per_wall_second"] = result["ticks"] * period / payload["loop_wall_s"]
    lat = payload["lateness_us"] or {}
    fifo = ("granted" if payload["sched_fifo"]
            else "not granted" if payload["sched_fifo_requested"] else "not requested")
    text = (
        f"gravity compensation on {robot.kind} ({payload['mode']}, {args.rate:.0f} Hz): "
        f"{payload['active_seconds']:.2f} s powered, "
        f"tool drift {payload['tool_drift_m'] * 1e3:.2f} mm, "
        f"joint drift {payload['max_joint_drift_rad']:.4f} rad\n"
        f"ticks {payload['ticks']}, late {payload['late_ticks']}, "
        f"missed replies {payload['missed_replies']}, "
        f"lateness p50 {lat.get('p50', 0):.1f} µs p99 {lat.get('p99', 0):.1f} µs, SCHED_FIFO {fifo}"
    )
    if args.cpu is not None:
        pinned = clock_info.get("cpu")
        text += (f", pinned to CPU {pinned}" if pinned is not None else
                 f", NOT pinned to CPU {args.cpu} ({clock_info.get('cpu_error', 'not supported here')})")
    emit(args, payload, text)
    if result["interrupted"]:
        import sys

        sys.stderr.write(f"wamctl gravity-comp: {C.note_interrupt()}\n")
        return C.EXIT_INTERRUPTED
    return 0


def check_clock(args: argparse.Namespace, session, robot) -> str | None:
    """The peer's clock (``"lockstep"``, ``"realtime"``, ``None`` = hardware); refuse a mismatch.

    Raises
    ------
    ConfigurationError
        A lockstep simulator without ``--lockstep``, or ``--lockstep`` against a peer that
        does not run one (one line saying which and what to do).
    """
    from wamctl.puck.sim_clock import peer_clock

    clock = peer_clock(lambda name: robot.safety.puck.get(name, timeout=0.05, retries=1))
    if session.server is not None:
        return clock  # --sim: the clock is the one this process asked for
    if clock == "lockstep" and not args.lockstep:
        raise ConfigurationError(
            f"the simulator on {session.spec} runs in lockstep (its time moves only with this "
            "loop's ticks): add --lockstep, or serve it without --lockstep for real time")
    if args.lockstep and clock != "lockstep":
        what = "a real-time simulator" if clock == "realtime" else "no simulator (hardware?)"
        raise ConfigurationError(
            f"--lockstep needs a lockstep simulator, but {session.spec} is {what}: "
            "drop --lockstep, or start `wamctl sim serve --lockstep`")
    return clock


def _pendant_hint(spec: str, code: str | None) -> str | None:
    """How to press the simulator's pendant, for a ``remote:ws://127.0.0.1:PORT/`` bus."""
    import re

    m = re.match(r"remote:wss?://(?:127\.0\.0\.1|localhost):(\d+)/?$", spec or "")
    if m is None:
        return None
    port = m.group(1)
    if code == "idle":
        return (f"on the simulator, run `wamctl sim pendant activate --port {port}` while "
                "this command waits (after a fault or an E-stop it waits for a press)")
    if code in ("heartbeat", "torque", "velocity", "estop"):
        verb = "reset" if code == "estop" else "idle"
        return (f"the simulator now waits for a press: `wamctl sim pendant {verb} --port {port}` "
                "lets it activate the next session")
    return None

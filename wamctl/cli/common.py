"""What every subcommand shares: bus arguments and session, validators, exit codes, signals, output.

How a new command uses this module
----------------------------------
::

    from wamctl.cli import common as C

    def register(subparsers):
        p = subparsers.add_parser("teach", help="...", description=__doc__,
                                  formatter_class=argparse.RawDescriptionHelpFormatter)
        # the parser class, its one-line errors and the exit-code epilog come from main's
        # WamArgumentParser automatically (add_parser inherits the parent's class)
        p.add_argument("--seconds", type=C.seconds_arg(allow_zero=False), default=10.0)
        p.add_argument("--rate", type=C.float_in(1, 2000, name="rate"), default=500.0)
        p.add_argument("-o", "--out", type=str, required=True)
        C.add_bus_arguments(p)
        p.set_defaults(func=run)

    def run(args):
        C.check_writable(args.out)                 # before anything is sent
        with C.bus_session(args) as session:
            robot = connect(session.dispatcher, ...)
            session.guard(robot)                   # safe_stop() on any abnormal exit
            C.check_not_active(robot.safety)       # explain a simulator already ACTIVE
            ...                                    # Ctrl-C / SIGTERM raise KeyboardInterrupt here
        C.emit(args, payload, text)
        return C.EXIT_OK

``main`` calls :func:`run_command`, which turns what escapes ``run`` into one line on stderr
and the exit code of :data:`EXIT_CODES` (a :class:`~wamctl.errors.WamError` by its class,
``KeyboardInterrupt`` = SIGINT or SIGTERM → 130, ``BrokenPipeError`` (``| head``) → 141),
and appends what was done to leave the arm safe ("arm stopped: zero torque, MODE IDLE").
:func:`handle_signals` makes SIGTERM behave as Ctrl-C, so every ``except KeyboardInterrupt``
and ``finally`` already in the driver also runs on SIGTERM.

Validators come in two kinds: argparse ``type=`` factories (:func:`finite_float`,
:func:`float_in`, :func:`int_in`, :func:`seconds_arg`, :func:`port_arg`, :func:`puck_id`,
:func:`bus_spec_arg`) that fail at parse time with exit 2, and checks called at the start of
``run`` that raise :class:`~wamctl.errors.ConfigurationError` (exit 2): :func:`check_joint_values`,
:func:`check_hand_radians`, :func:`check_hand_counts`, :func:`check_writable`,
:func:`check_readable`, :func:`check_port_free`; and :func:`check_not_active`
(:class:`RobotStateError`, exit 3).

Bus options
-----------
Every command takes ``--bus SPEC`` (``virtual:NAME``, ``socketcan:IFACE``,
``remote:ws://127.0.0.1:PORT/``; default ``socketcan:wamcan0``, the name the udev rules give
the adapter), ``--sim`` to start the emulator in this process on a private in-process
``wamsim`` channel (``sim:NAME``: the emulated pucks answer in the sender's thread; ``--bus
virtual:NAME`` puts them on a python-can virtual channel instead) (with ``--lockstep``,
``--scene`` and ``--seed``), and ``--json`` for machine-readable output.
"""

from __future__ import annotations

import argparse
import errno
import json
import math
import os
import signal
import socket
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import can

from wamctl.bus import Dispatcher, close_bus, open_bus
from wamctl.errors import (
    ConfigurationError,
    ControlError,
    DiscoveryError,
    SafetyFault,
    SensorFault,
    UnsupportedPropertyError,
    WamError,
    WatchdogError,
)

__all__ = [
    "EXIT_CODES",
    "EXIT_CODES_EPILOG",
    "EXIT_FAILURE",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "EXIT_PIPE",
    "EXIT_ROBOT",
    "EXIT_SAFETY",
    "EXIT_USAGE",
    "BusSession",
    "RobotStateError",
    "WamArgumentParser",
    "add_bus_arguments",
    "bus_session",
    "bus_spec_arg",
    "check_hand_counts",
    "check_hand_radians",
    "check_joint_values",
    "check_not_active",
    "check_port_free",
    "check_readable",
    "check_writable",
    "emit",
    "exit_code_for",
    "finite_float",
    "float_in",
    "handle_signals",
    "int_in",
    "note_interrupt",
    "port_arg",
    "progress",
    "puck_id",
    "run_command",
    "seconds_arg",
]

DEFAULT_BUS = "socketcan:wamcan0"
_session_counter = 0

# --------------------------------------------------------------------------- exit codes

EXIT_OK = 0
#: The command ran but its answer is "no" (nothing found, a check or a read-back differed).
EXIT_FAILURE = 1
#: Bad command line or a value that cannot work (out of range, not finite, unwritable path).
EXIT_USAGE = 2
#: The robot or the bus failed (no answer, bus down, wrong robot, robot in the wrong state).
EXIT_ROBOT = 3
#: A safety fault or the watchdog stopped the arm (it was left with zero torque, IDLE).
EXIT_SAFETY = 4
#: Interrupted by SIGINT (Ctrl-C) or SIGTERM; the arm was stopped first.
EXIT_INTERRUPTED = 130
#: Standard output was closed by the reader (``wamctl dump | head``); the arm was stopped first.
EXIT_PIPE = 141

EXIT_CODES: dict[int, str] = {
    EXIT_OK: "success",
    EXIT_FAILURE: "ran, but the answer is negative (nothing found, read-back differs)",
    EXIT_USAGE: "usage error or invalid value (nothing was sent)",
    EXIT_ROBOT: "robot or bus error (no answer, bus down, robot in the wrong state)",
    EXIT_SAFETY: "safety fault or watchdog stop (arm left with zero torque, IDLE)",
    EXIT_INTERRUPTED: "interrupted by SIGINT or SIGTERM (arm stopped first)",
    EXIT_PIPE: "output closed by the reader, e.g. '| head' (arm stopped first)",
}

EXIT_CODES_EPILOG = "exit codes:\n" + "\n".join(f"  {k:>3}  {v}" for k, v in EXIT_CODES.items())


class RobotStateError(DiscoveryError):
    """The robot answers but is in a state the command cannot start from (exit 3).

    For example the safety module is already ACTIVE when a command that powers the arm
    starts (another program drives it, or a simulator was left activated).
    """


def exit_code_for(exc: BaseException) -> int:
    """The documented exit code for an exception that ended a command.

    ``ConfigurationError`` and ``UnsupportedPropertyError`` → 2 (the request cannot work as
    given); ``SafetyFault``, ``WatchdogError``, ``ControlError``, ``SensorFault`` → 4 (the arm
was stopped);
    any other :class:`WamError` → 3; ``KeyboardInterrupt`` → 130; ``BrokenPipeError`` → 141;
    any other ``OSError`` (a file that cannot be written) → 1.
    """
    code = getattr(exc, "exit_code", None)
    if isinstance(code, int):
        return code
    if isinstance(exc, KeyboardInterrupt):
        return EXIT_INTERRUPTED
    if isinstance(exc, BrokenPipeError):
        return EXIT_PIPE
    if isinstance(exc, RobotStateError):
        return EXIT_ROBOT
    if isinstance(exc, (ConfigurationError, UnsupportedPropertyError)):
        return EXIT_USAGE
    if isinstance(exc, (SafetyFault, WatchdogError, ControlError, SensorFault)):
        return EXIT_SAFETY
    if isinstance(exc, WamError):
        return EXIT_ROBOT
    if isinstance(exc, OSError):
        return EXIT_FAILURE
    raise TypeError(f"no exit code for {type(exc).__name__}")


# --------------------------------------------------------------------------- the parser


class WamArgumentParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line and whose help ends with the exit codes.

    ``add_subparsers().add_parser`` creates parsers of the parent's class, so every
    subcommand parser is one of these too.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        epilog = kwargs.pop("epilog", None)
        self._raw_epilog = EXIT_CODES_EPILOG if epilog is None else epilog
        super().__init__(*args, **kwargs)

    def format_help(self) -> str:
        # the exit-code table is appended as it is, whatever the formatter class
        return super().format_help().rstrip("\n") + "\n\n" + self._raw_epilog + "\n"

    #: Set by ``main`` when the command line has ``--json``: errors then also go to stdout as
    #: ``{"error": "ConfigurationError", "message": ..., "exit_code": 2}``.
    json_errors = False

    def error(self, message: str) -> None:  # type: ignore[override]
        first = " ".join(str(message).split())
        if WamArgumentParser.json_errors:
            sys.stdout.write(json.dumps({"error": "ConfigurationError", "message": first,
                                         "exit_code": EXIT_USAGE}) + "\n")
            sys.stdout.flush()
        sys.stderr.write(f"{self.prog}: error: {first} (see '{self.prog} --help')\n")
        raise SystemExit(EXIT_USAGE)


# --------------------------------------------------------------------------- argparse types


def _named(fn: Callable[[str], Any], name: str) -> Callable[[str], Any]:
    fn.__name__ = name  # argparse names the type in "invalid <name> value" messages
    return fn


def _parse_float(text: str) -> float:
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


def finite_float(text: str) -> float:
    """argparse type: a finite float (NaN and ±inf refused)."""
    return _parse_float(text)


def float_in(low: float | None = None, high: float | None = None, *, low_open: bool = False,
             high_open: bool = False, name: str = "value") -> Callable[[str], float]:
    """argparse type factory: a finite float in ``[low, high]`` (``low_open``: ``(low, ...``)."""

    def parse(text: str) -> float:
        value = _parse_float(text)
        bad = ((low is not None and (value <= low if low_open else value < low))
               or (high is not None and (value >= high if high_open else value > high)))
        if bad:
            lo = "-inf" if low is None else f"{low:g}"
            hi = "inf" if high is None else f"{high:g}"
            raise argparse.ArgumentTypeError(
                f"{name} must be in {'(' if low_open else '['}{lo}, {hi}{')' if high_open else ']'}, "
                f"got {text}")
        return value

    return _named(parse, name)


def int_in(low: int | None = None, high: int | None = None, *, name: str = "integer",
           base: int = 0) -> Callable[[str], int]:
    """argparse type factory: an integer (``0x..`` accepted) in ``[low, high]``."""

    def parse(text: str) -> int:
        try:
            value = int(str(text).strip(), base)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if (low is not None and value < low) or (high is not None and value > high):
            raise argparse.ArgumentTypeError(
                f"{name} must be in {low if low is not None else '-inf'}.."
                f"{high if high is not None else 'inf'}, got {value}")
        return value

    return _named(parse, name)


def seconds_arg(*, allow_zero: bool = True, maximum: float = 1e7) -> Callable[[str], float]:
    """argparse type factory: a finite duration in seconds, ``>= 0`` (or ``> 0``)."""
    return float_in(0.0, maximum, low_open=not allow_zero, name="seconds")


def port_arg(*, allow_zero: bool = True) -> Callable[[str], int]:
    """argparse type factory: a TCP port 1..65535 (0 = any free port with ``allow_zero``)."""
    return int_in(0 if allow_zero else 1, 65535, name="port", base=10)


#: argparse type: a puck node id 1..31.
puck_id = int_in(1, 31, name="puck id")


def bus_spec_arg(text: str) -> str:
    """argparse type: a bus spec that :func:`wamctl.bus.parse_bus_spec` accepts (port in range)."""
    from wamctl.bus import parse_bus_spec

    try:
        parsed = parse_bus_spec(text)
    except ConfigurationError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    except ValueError as exc:  # urllib: "Port out of range 0-65535"
        raise argparse.ArgumentTypeError(f"bad bus spec {text!r}: {exc}") from None
    if parsed.kind == "remote":
        from urllib.parse import urlparse

        port = urlparse(parsed.channel).port
        if port is None or not 1 <= port <= 65535:
            raise argparse.ArgumentTypeError(f"remote bus port must be 1..65535, got {text!r}")
    return text


_named(bus_spec_arg, "bus spec")


# --------------------------------------------------------------------------- checks in run()


def check_joint_values(values: Sequence[float], kind: str = "wam7w", *, what: str = "joint values",
                       margin: float = 0.0) -> list[float]:
    """Raise ``ConfigurationError`` unless ``values`` are finite and within the model's limits.

    Parameters
    ----------
    values : sequence of float, shape (n,)
        Joint angles [rad], n = the model's number of joints.
    kind : str
        WAM model ("wam7w", "wam7g", "wam4", "wam3"); limits from :mod:`wamctl.models.config`.
    what : str
        How the message names the values (``"--home"``).
    margin : float
        Required distance from each limit [rad].

    Returns
    -------
    list of float
    """
    from wamctl.robot.connect import home_pose, joint_limits

    q = [float(v) for v in values]
    n = len(home_pose(kind))
    if len(q) != n:
        raise ConfigurationError(f"{what} needs {n} values for a {kind}, got {len(q)}")
    for j, v in enumerate(q):
        if not math.isfinite(v):
            raise ConfigurationError(f"{what}: joint {j + 1} is not finite ({v})")
    limits = joint_limits(kind)
    if limits is not None:
        for j, v in enumerate(q):
            lo, hi = float(limits[j][0]) + margin, float(limits[j][1]) - margin
            if not lo <= v <= hi:
                raise ConfigurationError(
                    f"{what}: joint {j + 1} = {v:g} rad is outside its limits [{lo:g}, {hi:g}]")
    return q


_HAND_NAMES = ("F1", "F2", "F3", "SPREAD")


def _hand_limits() -> list[tuple[float, float]]:
    from wamctl.models.config import FINGER_INNER_LIMITS, SPREAD_LIMITS

    f = (float(FINGER_INNER_LIMITS[0]), float(FINGER_INNER_LIMITS[1]))
    return [f, f, f, (float(SPREAD_LIMITS[0]), float(SPREAD_LIMITS[1]))]


def check_hand_radians(values: Sequence[float], *, what: str = "--radians") -> list[float]:
    """Raise ``ConfigurationError`` unless 4 finite inner-joint/spread angles within the hand's range."""
    q = [float(v) for v in values]
    if len(q) != 4:
        raise ConfigurationError(f"{what} needs 4 values (F1 F2 F3 SPREAD), got {len(q)}")
    for name, v, (lo, hi) in zip(_HAND_NAMES, q, _hand_limits(), strict=True):
        if not math.isfinite(v) or not lo <= v <= hi:
            raise ConfigurationError(
                f"{what}: {name} = {v:g} rad is outside the hand's range [{lo:g}, {hi:.4g}]")
    return q


def check_hand_counts(values: Sequence[float], counts_per_rad: Sequence[float] | None = None,
                      *, what: str = "--counts") -> list[float]:
    """Raise ``ConfigurationError`` unless 4 finite motor counts within the hand's range.

    ``counts_per_rad`` (shape (4,), from :attr:`Hand.counts_per_rad`) converts the range; the
    default assumes CTS 4096.
    """
    from wamctl.models.config import FINGER_INNER_RATIO, SPREAD_RATIO

    c = [float(v) for v in values]
    if len(c) != 4:
        raise ConfigurationError(f"{what} needs 4 values (F1 F2 F3 SPREAD), got {len(c)}")
    if counts_per_rad is None:
        base = 4096 / (2 * math.pi)
        counts_per_rad = [base * FINGER_INNER_RATIO] * 3 + [base * SPREAD_RATIO]
    for name, v, k, (lo, hi) in zip(_HAND_NAMES, c, counts_per_rad, _hand_limits(), strict=True):
        lo_c, hi_c = lo * float(k), hi * float(k)
        if not math.isfinite(v) or not lo_c <= v <= hi_c:
            raise ConfigurationError(
                f"{what}: {name} = {v:g} counts is outside the hand's range [{lo_c:.0f}, {hi_c:.0f}]")
    return c


def check_writable(path: str | os.PathLike, *, what: str = "output", directory: bool = False) -> str:
    """Raise ``ConfigurationError`` unless ``path`` can be written (tried, not guessed).

    A file path: its directory must exist and accept a new file, and the path must not be a
    directory. ``directory=True``: the path is a directory that exists or can be created, and
    accepts a new file. Nothing is left behind (a probe file is created and removed; a
    directory created for the probe stays, as the command will write into it).
    """
    p = os.fspath(path)
    if not p:
        raise ConfigurationError(f"{what} path is empty")
    if directory:
        target = p
        if os.path.exists(target) and not os.path.isdir(target):
            raise ConfigurationError(f"{what} {p!r} exists and is not a directory")
        if not os.path.exists(target):
            try:
                os.makedirs(target, exist_ok=True)
            except OSError as exc:
                raise ConfigurationError(f"{what} directory {p!r} cannot be created: "
                                         f"{exc.strerror or exc}") from None
    else:
        if os.path.isdir(p):
            raise ConfigurationError(f"{what} {p!r} is a directory, not a file")
        target = os.path.dirname(os.path.abspath(p))
        if not os.path.isdir(target):
            raise ConfigurationError(f"{what} {p!r}: directory {target!r} does not exist")
        if os.path.exists(p):
            try:
                with open(p, "ab"):
                    pass
            except OSError as exc:
                raise ConfigurationError(f"{what} {p!r} cannot be written: "
                                         f"{exc.strerror or exc}") from None
    try:
        fd, probe = tempfile.mkstemp(prefix=".wamctl-probe-", dir=target)
    except OSError as exc:
        raise ConfigurationError(f"{what} {p!r} cannot be written: {exc.strerror or exc}") from None
    os.close(fd)
    os.unlink(probe)
    return p


def check_readable(path: str | os.PathLike, *, what: str = "input") -> str:
    """Raise ``ConfigurationError`` unless ``path`` is an existing, readable file."""
    p = os.fspath(path)
    if not os.path.exists(p):
        raise ConfigurationError(f"{what} {p!r} does not exist")
    if os.path.isdir(p):
        raise ConfigurationError(f"{what} {p!r} is a directory, not a file")
    try:
        with open(p, "rb"):
            pass
    except OSError as exc:
        raise ConfigurationError(f"{what} {p!r} cannot be read: {exc.strerror or exc}") from None
    return p


def check_port_free(port: int, host: str = "127.0.0.1") -> int:
    """Raise ``ConfigurationError`` if TCP ``port`` on ``host`` is out of range or already in use.

    Port 0 (any free port) always passes.
    """
    if not isinstance(port, int) or not 0 <= port <= 65535:
        raise ConfigurationError(f"port must be 0..65535, got {port!r}")
    if port == 0:
        return port
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        s.bind((host, port))
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            raise ConfigurationError(
                f"port {port} on {host} is already in use (another 'wamctl sim serve'?); "
                f"choose another with --port, or --port 0 for any free one") from None
        raise ConfigurationError(f"port {port} on {host} cannot be used: {exc.strerror or exc}") from None
    finally:
        s.close()
    return port


def check_not_active(safety: Any, *, command: str = "this command") -> None:
    """Raise :class:`RobotStateError` if the safety module is already ACTIVE.

    A command that powers the arm starts from IDLE: an ACTIVE module means another program
    drives the arm, or a simulator (``wamctl sim serve``) was left activated by an earlier
    session. Call it before ``connect`` (which already writes to the arm): ``safety`` is a
    ``SafetyModule`` or a ``Dispatcher`` (the safety puck is then asked directly). A safety
    puck that does not answer is left to ``connect``'s own checks.
    """
    from wamctl.errors import PuckTimeoutError
    from wamctl.puck.properties import SafetyMode

    try:
        if isinstance(safety, Dispatcher):
            from wamctl.devices.puck import Puck
            from wamctl.devices.safety import SafetyModule
            from wamctl.puck.ids import SAFETY_ID

            puck = Puck(safety, SAFETY_ID)
            puck.refresh(role=True)
            safety = SafetyModule(puck, config_spacing=0.0)
        mode = safety.mode()
    except (PuckTimeoutError, UnsupportedPropertyError):
        return
    if mode == SafetyMode.ACTIVE:
        raise RobotStateError(
            f"the safety module is already ACTIVE before {command} started: another program "
            "drives the arm, or the simulator was left activated; press Shift+Idle (with "
            "'wamctl sim serve': restart it) and try again")


# --------------------------------------------------------------------------- signals


@dataclass
class _Outcome:
    """What the current command did to leave the arm safe (for the final line)."""

    signal_name: str | None = None
    stops: list[str] = field(default_factory=list)
    powered: bool = False


_outcome = _Outcome()


def _on_signal(signum: int, frame: Any) -> None:
    name = signal.Signals(signum).name
    if _outcome.signal_name is not None:
        return  # already stopping: let the clean-up finish
    _outcome.signal_name = name
    raise KeyboardInterrupt(name)


@contextmanager
def handle_signals(*, exiting: bool = False) -> Iterator[None]:
    """SIGINT and SIGTERM raise ``KeyboardInterrupt`` in the main thread (once; a second
    signal while the command cleans up is ignored). A signal the process was started with
    ignored stays ignored. Elsewhere than the main thread: no-op.

    On the way out the previous handlers come back; with ``exiting=True`` (the process ends
    after the block) the signals are ignored instead, so a late one cannot interrupt the
    interpreter's own shut-down with a traceback."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {}
    for s in (signal.SIGINT, signal.SIGTERM):
        if signal.getsignal(s) is signal.SIG_IGN:
            continue  # started with the signal ignored (nohup, a background job): keep it so
        try:
            old[s] = signal.signal(s, _on_signal)
        except (ValueError, OSError):  # pragma: no cover - not the main interpreter
            pass
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, signal.SIG_IGN if exiting else h)


def _stop_note() -> str:
    if _outcome.stops:
        return "; ".join(_outcome.stops)
    return "no torque was commanded" if not _outcome.powered else "arm state unknown"


def run_command(args: argparse.Namespace) -> int:
    """Run ``args.func(args)``; map what escapes to one stderr line and an exit code.

    The line is ``wamctl CMD: ErrorClass: message — arm stopped: ...`` (or JSON on stdout
    with ``--json``: ``{"error": ..., "message": ..., "exit_code": ..., "arm": ...}``).
    Exceptions outside the error tree, ``KeyboardInterrupt`` and ``BrokenPipeError`` aside,
    are bugs and keep their traceback.
    """
    global _outcome
    _outcome = _Outcome()
    command = getattr(args, "command", None) or "?"
    try:
        return int(args.func(args) or 0)
    except BrokenPipeError:
        _silence_stdout()
        try:
            sys.stderr.write(f"wamctl {command}: output closed by the reader — {_stop_note()}\n")
            sys.stderr.flush()
        except (BrokenPipeError, OSError, ValueError):
            pass
        return EXIT_PIPE
    except KeyboardInterrupt as exc:
        name = _outcome.signal_name or (str(exc) if str(exc) in ("SIGINT", "SIGTERM") else "SIGINT")
        _report(args, command, None, f"interrupted by {name}", EXIT_INTERRUPTED)
        return EXIT_INTERRUPTED
    except (WamError, OSError) as exc:
        code = exit_code_for(exc)
        text = str(exc) or type(exc).__name__
        if isinstance(exc, OSError) and not isinstance(exc, WamError):
            text = f"{exc.strerror or exc}" + (f": {exc.filename!r}" if exc.filename else "")
        _report(args, command, type(exc).__name__, text, code)
        return code


def note_interrupt(summary_line: str | None = None) -> str:
    """The final line for a command that handled its own interruption (e.g. printed a summary)."""
    name = _outcome.signal_name or "SIGINT"
    return f"interrupted by {name}; {_stop_note()}" + (f"; {summary_line}" if summary_line else "")


def _report(args: argparse.Namespace, command: str, kind: str | None, message: str, code: int) -> None:
    message = " ".join(message.split())
    arm = _stop_note()
    for tail_words in ("; arm stopped", ", arm stopped"):
        if message.endswith(tail_words) and code in (EXIT_SAFETY, EXIT_INTERRUPTED):
            message = message[: -len(tail_words)]
    try:
        if getattr(args, "json", False):
            print(json.dumps({"error": kind or "Interrupted", "message": message, "exit_code": code,
                              "arm": arm}), flush=True)
        tail = f" — {arm}" if (code in (EXIT_SAFETY, EXIT_INTERRUPTED) or _outcome.stops) else ""
        head = f"{kind}: " if kind else ""
        sys.stderr.write(f"wamctl {command}: {head}{message}{tail}\n")
        sys.stderr.flush()
    except BrokenPipeError:
        _silence_stdout()


def _silence_stdout() -> None:
    """After a broken pipe: point stdout at /dev/null so the interpreter's final flush is quiet."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass


# --------------------------------------------------------------------------- bus session


def add_bus_arguments(
    parser: argparse.ArgumentParser, *, sim_default_lockstep: bool = False
) -> None:
    """Add ``--bus``, ``--sim``, ``--lockstep``, ``--scene``, ``--seed`` and ``--json``."""
    group = parser.add_argument_group("bus")
    group.add_argument(
        "--bus",
        metavar="SPEC",
        type=bus_spec_arg,
        default=None,
        help=f"virtual:NAME | socketcan:IFACE | remote:ws://127.0.0.1:PORT/ | sim:NAME "
        f"(default {DEFAULT_BUS}; with --sim a private in-process sim: channel)",
    )
    group.add_argument("--sim", action="store_true", help="start the simulated WAM in this process")
    group.add_argument(
        "--lockstep",
        action="store_true",
        default=sim_default_lockstep,
        help="with --sim: simulated time advances one control period per tick (deterministic, fast)",
    )
    group.add_argument("--scene", default="empty", help="with --sim: scene name (default: empty)")
    group.add_argument("--seed", type=int_in(0, 2**32 - 1, name="seed"), default=0,
                       help="with --sim: random seed (default: 0)")
    group.add_argument("--no-hand", action="store_true", help="with --sim: no BarrettHand")
    group.add_argument("--ft", action="store_true", help="with --sim: add the F/T sensor (puck 8)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


@dataclass
class BusSession:
    """An open bus, its dispatcher, and the in-process simulator when ``--sim`` was given."""

    bus: can.BusABC
    dispatcher: Dispatcher
    server: Any = None  # sim_bus.server.SimServer when --sim
    spec: str = ""
    _stops: list[tuple[str, Callable[[], Any]]] = field(default_factory=list, repr=False)

    @property
    def lockstep(self) -> bool:
        return bool(self.server is not None and getattr(self.server, "lockstep", False))

    def guard(self, thing: Any, *, what: str | None = None) -> Any:
        """Stop ``thing`` if the command ends abnormally (error, signal, broken pipe).

        ``thing`` is a :class:`~wamctl.robot.connect.Robot` or a ``LowLevelWam`` (its
        ``safe_stop()``: zero torque, MODE IDLE), a ``Hand`` (``idle()``), or a callable.
        Returns ``thing``.
        """
        if callable(getattr(thing, "safe_stop", None)):
            label = what or "arm stopped: zero torque, MODE IDLE"
            fn = thing.safe_stop
        elif callable(getattr(thing, "idle", None)):
            label = what or "hand stopped: MODE IDLE"
            fn = thing.idle
        elif callable(thing):
            label, fn = what or "stopped", thing
        else:
            raise TypeError(f"cannot guard {thing!r}")
        _outcome.powered = True
        self._stops.append((label, fn))
        return thing

    def guard_bus(self) -> None:
        """Stop whatever this command may have powered, without a driver object.

        For commands whose robot object lives inside a library call (e.g. the demo
        pipeline): on an abnormal exit, zero packed torques to groups 1 and 2, MODE IDLE to
        the arm (group 4) and the hand (group 5), each frame sent as is.
        """
        from wamctl.puck import codec
        from wamctl.puck.ids import Group
        from wamctl.puck.properties import MOTOR_TABLE

        mode = MOTOR_TABLE.id("MODE")

        def stop() -> bool:
            d = self.dispatcher
            d.send(codec.make_packed_torques(int(Group.LOWER_WAM), [0, 0, 0, 0]))
            d.send(codec.make_packed_torques(int(Group.UPPER_WAM), [0, 0, 0, 0]))
            d.send(codec.make_set(int(Group.WAM), mode, 0, group=True))
            d.send(codec.make_set(int(Group.HAND), mode, 0, group=True))
            return True

        self.guard(stop, what="arm and hand stopped: zero torque, MODE IDLE (sent to groups 1, 2, 4, 5)")

    def stop_guarded(self) -> str:
        """Stop what :meth:`guard` registered now (a command that handled an interrupt
        itself); returns the note for the final line. Each thing is stopped once."""
        self._stop_all()
        return _stop_note()

    def _stop_all(self) -> None:
        stops, self._stops = self._stops, []
        for label, fn in reversed(stops):
            try:
                ok = fn()
            except WamError as exc:  # the bus may be what failed
                _outcome.stops.append(f"{label.split(':')[0]} NOT confirmed ({exc})")
                continue
            except BaseException:  # a second interrupt during the stop: say so, keep going
                _outcome.stops.append(f"{label.split(':')[0]} NOT confirmed (interrupted)")
                continue
            _outcome.stops.append(label if ok is not False else
                                  f"{label.split(':')[0]} NOT confirmed (see log)")


@contextmanager
def bus_session(args: argparse.Namespace, **server_options: Any) -> Iterator[BusSession]:
    """Open the bus named by ``args`` (starting the simulator first with ``--sim``).

    On an abnormal exit what :meth:`BusSession.guard` registered is stopped first; then the
    dispatcher, the bus and the simulator are closed, in that order.
    """
    global _session_counter
    server = None
    spec = args.bus
    if args.sim:
        from wamctl.simulation import SimServer  # the simulator is optional at run time

        _session_counter += 1
        spec = spec or f"sim:wamctl-sim-{os.getpid()}-{_session_counter}"
        try:
            server = SimServer(
                spec,
                scene=args.scene,
                lockstep=args.lockstep,
                seed=args.seed,
                hand=not getattr(args, "no_hand", False),
                ft=getattr(args, "ft", False),
                **server_options,
            )
        except (ValueError, KeyError) as exc:  # unknown scene, bad period: a usage error
            raise ConfigurationError(f"cannot start the simulator: {exc}") from None
        try:
            server.start()
        except BaseException:
            server.stop()
            raise
    spec = spec or DEFAULT_BUS
    try:
        bus = open_bus(spec)
    except BaseException:
        if server is not None:
            server.stop()
        raise
    dispatcher = None
    session = None
    try:
        dispatcher = Dispatcher(bus)
        session = BusSession(bus=bus, dispatcher=dispatcher, server=server, spec=spec)
        yield session
    except BaseException:
        if session is not None:
            session._stop_all()
        raise
    finally:
        if dispatcher is not None:
            dispatcher.close()
        close_bus(bus)
        if server is not None:
            server.stop()


# --------------------------------------------------------------------------- output


def emit(args: argparse.Namespace, payload: dict[str, Any], text: str | None = None) -> None:
    """Print ``payload`` as one JSON object with ``--json``, else ``text`` (or a plain rendering).

    A closed stdout raises ``BrokenPipeError``, which :func:`run_command` turns into exit 141
    after the session stopped what it guards.
    """
    if getattr(args, "json", False):
        try:
            line = json.dumps(payload, default=_jsonable, allow_nan=False)
        except ValueError:  # NaN or infinity (a reading that did not arrive): null, valid JSON
            line = json.dumps(_finite(payload), default=_jsonable, allow_nan=False)
        sys.stdout.write(line + "\n")
    else:
        sys.stdout.write((text if text is not None else _plain(payload)) + "\n")
    sys.stdout.flush()


def progress(args: argparse.Namespace | None = None, *, total: float | None = None,
             desc: str = "", unit: str = "it") -> Any:
    """A progress bar on stderr (tqdm) when stderr is a terminal, else a silent stand-in.

    Use as ``with progress(args, total=n, desc="frames") as bar: bar.update(k)``.
    ``bar.set_postfix_str(text)`` sets a status text.
    """
    enabled = sys.stderr.isatty() and not getattr(args, "no_progress", False)
    if enabled:
        try:
            from tqdm import tqdm

            return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, leave=False,
                        dynamic_ncols=True)
        except ImportError:  # pragma: no cover
            pass
    return _NoProgress()


class _NoProgress:
    n = 0

    def __enter__(self) -> _NoProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def update(self, k: float = 1) -> None:
        self.n += k

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:
        pass

    def set_description(self, desc: str | None = None, refresh: bool = True) -> None:
        pass

    def close(self) -> None:
        pass


def _finite(obj: Any) -> Any:
    """``obj`` with every non-finite float (also inside arrays) replaced by ``None``."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if hasattr(obj, "tolist"):
        return _finite(obj.tolist())
    return obj


def _jsonable(obj: Any) -> Any:
    try:
        import numpy as np

        if isinstance(obj, np.ndarray):
            return obj.tolist()
        if isinstance(obj, np.generic):
            return obj.item()
    except ImportError:  # pragma: no cover
        pass
    if hasattr(obj, "_asdict"):
        return obj._asdict()
    return str(obj)


def _plain(payload: dict[str, Any]) -> str:
    return "\n".join(f"{k}: {v}" for k, v in payload.items())

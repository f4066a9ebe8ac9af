"""``wamctl``: the command-line entry point. Each subcommand lives in its own module.

A subcommand module exposes ``register(subparsers)``, which adds its parser and sets
``func=run``; ``run(args) -> int`` returns the exit code. What escapes ``run`` is turned into
one line on stderr (JSON on stdout with ``--json``) and a documented exit code by
:func:`wamctl.cli.common.run_command`: usage 2, robot/bus error 3, safety fault 4,
interrupted (SIGINT or SIGTERM) 130, output closed 141. Anything outside the project's error
tree is a bug and keeps its traceback.

Run as the program, ``kill -USR1 PID`` writes every thread's Python stack to stderr and the
command goes on (:mod:`faulthandler`): a command that seems to hang can be looked into
without stopping it.
"""

from __future__ import annotations

import faulthandler
import signal
import sys


def _early_signal(signum: int, frame: object) -> None:
    raise KeyboardInterrupt(signal.Signals(signum).name)


# Run as the program (console script or ``python -m wamctl``): SIGTERM during the imports
# below must not kill the process silently, nor Ctrl-C print a traceback; both become
# KeyboardInterrupt, caught here (main() installs the real handlers). Imported as a library
# (tests), the process's handlers are left alone.
_argv0 = sys.argv[0].replace("\\", "/") if sys.argv else ""
_AS_PROGRAM = _argv0.rsplit("/", 1)[-1] == "wamctl" or _argv0.endswith("wamctl/__main__.py")
if _AS_PROGRAM:
    try:
        signal.signal(signal.SIGTERM, _early_signal)
    except ValueError:  # not the main thread
        pass
    if hasattr(signal, "SIGUSR1") and sys.stderr is not None:
        faulthandler.register(signal.SIGUSR1, all_threads=True, chain=False)

try:
    import argparse
    import importlib
    import logging
    from collections.abc import Sequence

    from wamctl.cli.common import (
        EXIT_INTERRUPTED,
        EXIT_PIPE,
        EXIT_USAGE,
        WamArgumentParser,
        _silence_stdout,
        handle_signals,
        run_command,
    )
except KeyboardInterrupt as _exc:
    sys.stderr.write(f"wamctl: interrupted by {_exc or 'SIGINT'} during start-up; nothing was sent\n")
    sys.exit(130)

#: Subcommand modules, in the order ``--help`` lists them. Modules that are not there yet are
#: skipped, so the CLI grows with the project.
SUBCOMMANDS = (
    "demo",
    "experiment",
    "discover",
    "props",
    "monitor",
    "safety",
    "dump",
    "bus_stats",
    "hand",
    "zero",
    "gravity_comp",
    "teach",
    "learn",
    "play",
    "serve",
    "record",
    "sim",
)


def build_parser() -> argparse.ArgumentParser:
    parser = WamArgumentParser(
        prog="wamctl",
        description="Barrett WAM + BarrettHand over CAN: driver, simulator and skill learning.",
    )
    from wamctl import __version__

    parser.add_argument("--version", action="version", version=f"wamctl {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMANDS:
        try:
            module = importlib.import_module(f"wamctl.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"wamctl.cli.{name}":
                continue
            raise
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` and run the command; returns the exit code (never raises SystemExit)."""
    # the driver's warnings (a puck that did not confirm IDLE, ...) as one readable line each
    logging.basicConfig(level=logging.WARNING, format="wamctl: %(levelname)s: %(message)s")
    with handle_signals(exiting=_AS_PROGRAM):
        try:
            parser = build_parser()
            WamArgumentParser.json_errors = "--json" in (sys.argv[1:] if argv is None else list(argv))
            try:
                args = parser.parse_args(argv)
            except SystemExit as exc:  # --help, --version (0) or a usage error (2)
                return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else EXIT_USAGE)
            if not getattr(args, "func", None):
                parser.print_help()
                return 1
            return run_command(args)
        except KeyboardInterrupt as exc:  # while the commands are imported
            name = str(exc) if str(exc) in ("SIGINT", "SIGTERM") else "SIGINT"
            sys.stderr.write(f"wamctl: interrupted by {name} during start-up; nothing was sent\n")
            return EXIT_INTERRUPTED
        except BrokenPipeError:
            _silence_stdout()
            return EXIT_PIPE


if __name__ == "__main__":
    sys.exit(main())

"""``wamctl``: the command-line entry point. Each subcommand lives in its own module.

A subcommand module exposes ``register(subparsers)``, which adds its parser and sets
``func=run``; ``run(args) -> int`` returns the exit code. Errors of the project's own tree
(:class:`~wamctl.errors.WamError`) are reported in one line (or as JSON with ``--json``) and
give exit code 2; anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from collections.abc import Sequence

from wamctl.errors import WamError

#: Subcommand modules, in the order ``--help`` lists them. Modules that are not there yet are
#: skipped, so the CLI grows with the project.
SUBCOMMANDS = (
    "demo",
    "discover",
    "props",
    "monitor",
    "hand",
    "zero",
    "gravity_comp",
    "teach",
    "learn",
    "playback",
    "record",
    "sim",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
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
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 1
    try:
        return int(args.func(args) or 0)
    except WamError as exc:
        if getattr(args, "json", False):
            print(json.dumps({"error": type(exc).__name__, "message": str(exc)}))
        else:
            print(f"wamctl {args.command}: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())

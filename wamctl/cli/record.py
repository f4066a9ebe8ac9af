"""``wamctl record info FILE``: what a recording holds (topics, counts, rates, duration).

A torn file (the recorder was killed) is read up to its last whole record and reported as
truncated, with its duration; exit code 0. A file that is not a readable recording (not an
MCAP, random bytes, empty, wrong fields) is one line on stderr (or ``{"error": ...}`` with
``--json``) and exit code 3.

JSON: ``{"path", "bytes", "topics": {topic: {"count", "rate_hz", "first_s", "last_s"}},
"messages", "duration_s", "truncated", "torn", "state", "dropped", "metadata", "recording"}``.
"""

from __future__ import annotations

import argparse
import json
import sys

from wamctl.cli.common import emit
from wamctl.errors import RecordingError

__all__ = ["register", "run"]

EXIT_BAD_FILE = 3


def register(subparsers) -> None:
    p = subparsers.add_parser("record", help="inspect teach-mode recordings (MCAP)",
                              description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="record_command", metavar="ACTION")
    info = sub.add_parser("info", help="topics, counts, rates, duration, truncation, metadata")
    info.add_argument("file", metavar="FILE", help="a .mcap recording")
    info.add_argument("--json", action="store_true", help="print one JSON object")
    info.set_defaults(func=run_info)
    p.set_defaults(func=_usage, _parser=p)


def _usage(args: argparse.Namespace) -> int:
    args._parser.print_help()
    return 1


def _text(info: dict) -> str:
    lines = [f"{info['path']}: {info['bytes']} bytes, {info['messages']} messages, "
             f"{info['duration_s']:.3f} s"
             + (" (TRUNCATED" + (": torn tail" if info["torn"] else "")
                + (f", state {info['state']}" if info["state"] else ", no status") + ")"
                if info["truncated"] else "")]
    for topic, t in info["topics"].items():
        rate = t.get("rate_hz")
        lines.append(f"  {topic:<20} {t['count']:>9}" + (f"  {rate:9.1f} Hz" if rate else ""))
    if info["dropped"].get("total"):
        lines.append("  dropped: " + ", ".join(f"{k} {v}" for k, v in info["dropped"].items() if v))
    for k, v in info["metadata"].items():
        s = v if isinstance(v, str) else json.dumps(v)
        lines.append(f"  meta {k}: {s if len(s) <= 100 else s[:97] + '...'}")
    return "\n".join(lines)


def run_info(args: argparse.Namespace) -> int:
    from wamctl.record.reader import recording_info

    try:
        info = recording_info(args.file)
    except RecordingError as exc:
        if args.json:
            print(json.dumps({"error": type(exc).__name__, "message": str(exc)}))
        else:
            print(f"wamctl record info: {exc}", file=sys.stderr)
        return EXIT_BAD_FILE
    emit(args, info, _text(info))
    return 0


run = run_info

"""``wamctl dump``: decode CAN traffic frame by frame, live or from a capture.

::

    wamctl dump --file capture.log            candump .log, python-can .asc/.blf, recording .mcap
    wamctl dump --bus socketcan:wamcan0 --seconds 2
    wamctl dump --file rec.mcap --json        one JSON object per frame (JSON lines)

Each frame is shown with its sender and receiver by name (``J3``, ``safety``, ``F1``,
``group 4 WAM``), what it is (GET, SET, reply, packed position, packed torques, F/T, tactile,
error frame), the property by name and its value, with enums and bit fields decoded (MODE
for motor and safety pucks, STAT, ROLE, GRPx, PEN as the pendant's lamps and checks). A
reply's property table follows the puck's state (a sleeping puck answers the monitor table).

Live: ``--seconds`` or ``--count`` end the dump, else it runs until Ctrl-C (exit 130). Nothing
is sent on the bus. ``--id 0x404 --id 0x466``: only those CAN ids; ``--puck 3``: only frames
from or to node 3. JSON line fields: ``t``, ``id`` (hex), ``data`` (hex), ``kind``, ``src``,
``src_name``, ``dst``, ``dst_name``, ``to_group``, ``prop``, ``value``, ``meaning``, ``dir``,
``note``. Exit code 1 when no frame was read.
"""

from __future__ import annotations

import argparse
import json
import sys

from wamctl.cli import common as C
from wamctl.cli.capture import live_frames, read_capture
from wamctl.devices.describe import FrameDecoder

__all__ = ["add_source_arguments", "frames_from", "register", "run"]


def add_source_arguments(p: argparse.ArgumentParser) -> None:
    """``--file`` or ``--bus`` with ``--seconds``/``--count``, shared with ``bus-stats``."""
    p.add_argument("--file", metavar="CAPTURE", default=None,
                   help="read a capture (.log candump, .asc, .blf, .mcap recording) instead of the bus")
    p.add_argument("--bus", metavar="SPEC", type=C.bus_spec_arg, default=None,
                   help=f"live bus (default {C.DEFAULT_BUS}); nothing is sent")
    p.add_argument("--seconds", type=C.seconds_arg(allow_zero=False), default=None,
                   help="live: stop after N seconds")
    p.add_argument("--count", type=C.int_in(1, 10**9, name="count"), default=None,
                   help="stop after N frames")
    p.add_argument("--json", action="store_true", help="JSON output")


def register(subparsers) -> None:
    p = subparsers.add_parser("dump", help="decode CAN traffic (live or a capture) frame by frame",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_source_arguments(p)
    p.add_argument("--id", dest="ids", action="append", type=C.int_in(0, 0x1FFFFFFF, name="CAN id"),
                   default=None, metavar="ID", help="only this CAN id (0x.. accepted; repeatable)")
    p.add_argument("--puck", dest="pucks", action="append", type=C.puck_id, default=None,
                   metavar="N", help="only frames from or to node N (repeatable)")
    p.set_defaults(func=run)


class _Source:
    """Frames of ``--file`` or of the live bus; a context manager that closes the bus."""

    def __init__(self, args: argparse.Namespace):
        self.args = args
        self.bus = None

    def __enter__(self):
        a = self.args
        if a.file is not None:
            if a.seconds is not None:
                raise C.ConfigurationError("--seconds is for a live bus; with --file use --count")
            C.check_readable(a.file, what="capture")
            it = read_capture(a.file)
            if a.count is not None:
                it = _take(it, a.count)
            return it
        from wamctl.bus import open_bus

        self.bus = open_bus(a.bus or C.DEFAULT_BUS)
        return live_frames(self.bus, seconds=a.seconds, count=a.count)

    def __exit__(self, *exc: object) -> None:
        if self.bus is not None:
            from wamctl.bus import close_bus

            close_bus(self.bus)


def frames_from(args: argparse.Namespace) -> _Source:
    """``with frames_from(args) as frames: for msg in frames: ...``"""
    return _Source(args)


def _take(it, n):
    for k, msg in enumerate(it):
        if k >= n:
            return
        yield msg


def _wanted(args: argparse.Namespace, info) -> bool:
    if args.ids is not None and info.arbitration_id not in args.ids:
        return False
    if args.pucks is not None:
        nodes = {info.src} | ({info.dst} if not info.to_group else set())
        if not nodes & set(args.pucks):
            return False
    return True


def run(args: argparse.Namespace) -> int:
    decoder = FrameDecoder()
    n = shown = 0
    out = sys.stdout
    with frames_from(args) as frames, C.progress(args, desc="frames", unit="fr") as bar:
        for msg in frames:
            n += 1
            bar.update(1)
            info = decoder.decode(msg)
            if not _wanted(args, info):
                continue
            shown += 1
            if args.json:
                d = info.as_dict()
                d["t"] = d.pop("timestamp")
                out.write(json.dumps(d) + "\n")
            else:
                out.write(info.text() + "\n")
            if shown % 64 == 0:
                out.flush()
    out.flush()
    if not args.json:
        sys.stderr.write(f"wamctl dump: {shown} of {n} frames shown\n")
    return C.EXIT_OK if n else C.EXIT_FAILURE

"""``wamctl bus-stats``: bus load, frames per second per CAN id and per puck, error frames.

::

    wamctl bus-stats --file capture.log [--start S] [--end S]
    wamctl bus-stats --bus socketcan:wamcan0 --seconds 5 [--interval 1]

The window is the whole capture (or ``--start``/``--end`` seconds from its first frame), or
``--seconds`` of live traffic (``--interval``: a status line every N seconds while it runs).
Bus load is the nominal bit count of the frames (standard frame 47 + 8 × DLC bits, extended
67 + 8 × DLC, no stuff bits) over the window at ``--bitrate`` (default 1 Mbit/s, the WAM's).

JSON: ``{"seconds", "frames", "frames_per_s", "bus_load_pct", "bitrate", "error_frames",
"errors": {kind: n}, "per_id": {"0x404": {"frames", "per_s"}}, "per_puck": {"J1": {...}}}``.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter

from wamctl.cli import common as C
from wamctl.cli.dump import add_source_arguments, frames_from
from wamctl.devices.describe import puck_name
from wamctl.puck.ids import split_id

__all__ = ["BusStats", "frame_bits", "register", "run"]


def frame_bits(dlc: int, extended: bool = False) -> int:
    """Nominal bits on the wire of one data frame, stuff bits not counted."""
    return (67 if extended else 47) + 8 * dlc


class BusStats:
    """Counts frames into per-id, per-puck and error tallies."""

    def __init__(self) -> None:
        self.per_id: Counter[int] = Counter()
        self.per_puck: Counter[str] = Counter()
        self.errors: Counter[str] = Counter()
        self.bits = 0
        self.frames = 0
        self.first: float | None = None
        self.last: float | None = None

    def add(self, msg) -> None:
        ts = float(msg.timestamp or 0.0)
        self.first = ts if self.first is None else self.first
        self.last = ts
        self.frames += 1
        if msg.is_error_frame:
            from wamctl.bus import decode_error_frame

            kinds = [e.kind.name for e in decode_error_frame(msg)] or ["ERROR"]
            for k in kinds:
                self.errors[k] += 1
            self.bits += frame_bits(len(msg.data or b""))
            return
        self.per_id[msg.arbitration_id] += 1
        self.bits += frame_bits(len(msg.data or b""), bool(msg.is_extended_id))
        if not msg.is_extended_id and msg.arbitration_id <= 0x7FF:
            src, dst, to_group = split_id(msg.arbitration_id)
            self.per_puck[puck_name(src) if src else (f"host→{puck_name(dst)}" if not to_group
                                                     else "host")] += 1

    def report(self, seconds: float, bitrate: float) -> dict:
        s = max(seconds, 1e-9)
        n_err = sum(self.errors.values())
        return {
            "seconds": round(seconds, 6),
            "frames": self.frames,
            "frames_per_s": round(self.frames / s, 1),
            "bus_load_pct": round(100.0 * self.bits / (s * bitrate), 2),
            "bitrate": bitrate,
            "error_frames": n_err,
            "errors": dict(self.errors),
            "per_id": {f"{k:#05x}": {"frames": v, "per_s": round(v / s, 1)}
                       for k, v in sorted(self.per_id.items())},
            "per_puck": {k: {"frames": v, "per_s": round(v / s, 1)}
                         for k, v in sorted(self.per_puck.items())},
        }


def register(subparsers) -> None:
    p = subparsers.add_parser("bus-stats", help="bus load, frames/s per id and per puck, error frames",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_source_arguments(p)
    p.add_argument("--start", type=C.float_in(0, None, name="start"), default=None,
                   help="capture: window start, seconds after the first frame")
    p.add_argument("--end", type=C.float_in(0, None, name="end"), default=None,
                   help="capture: window end, seconds after the first frame")
    p.add_argument("--bitrate", type=C.float_in(1e3, 8e6, name="bitrate"), default=1e6,
                   help="bit rate for the load (default 1000000)")
    p.add_argument("--interval", type=C.float_in(0.1, 3600, name="interval"), default=None,
                   help="live: print a status line every N seconds")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.start is not None and args.end is not None and args.end <= args.start:
        raise C.ConfigurationError(f"--end ({args.end}) must be after --start ({args.start})")
    if args.file is None and (args.start is not None or args.end is not None):
        raise C.ConfigurationError("--start/--end select a window of a capture (--file)")
    stats = BusStats()
    t0_wall = time.monotonic()
    next_status = None if args.interval is None else t0_wall + args.interval
    origin = None
    interrupted = False
    try:
        with frames_from(args) as frames, C.progress(args, desc="frames", unit="fr") as bar:
            for msg in frames:
                bar.update(1)
                if args.file is not None:
                    ts = float(msg.timestamp or 0.0)
                    origin = ts if origin is None else origin
                    rel = ts - origin
                    if args.start is not None and rel < args.start:
                        continue
                    if args.end is not None and rel > args.end:
                        break
                stats.add(msg)
                if next_status is not None and time.monotonic() >= next_status:
                    el = time.monotonic() - t0_wall
                    r = stats.report(el, args.bitrate)
                    sys.stderr.write(f"{el:7.1f} s  {r['frames']} frames  {r['frames_per_s']:.0f}/s  "
                                     f"load {r['bus_load_pct']:.1f} %  errors {r['error_frames']}\n")
                    next_status += args.interval
    except KeyboardInterrupt:
        interrupted = True  # live without an end: Ctrl-C ends the window, the report follows
    if args.file is not None:
        if args.start is not None or args.end is not None:
            lo = args.start or 0.0
            hi = args.end if args.end is not None else ((stats.last or 0.0) - (origin or 0.0))
            seconds = max(0.0, hi - lo)
        else:
            seconds = (stats.last - stats.first) if stats.frames > 1 else 0.0
    else:
        seconds = args.seconds if (args.seconds is not None and not interrupted) else time.monotonic() - t0_wall
    rep = stats.report(seconds, args.bitrate)
    rep["source"] = args.file or (args.bus or C.DEFAULT_BUS)
    lines = [f"{rep['source']}: {rep['frames']} frames in {rep['seconds']:.3f} s = "
             f"{rep['frames_per_s']:.0f} frames/s, bus load {rep['bus_load_pct']:.1f} % at "
             f"{args.bitrate / 1e6:g} Mbit/s, {rep['error_frames']} error frames"
             + (f" {rep['errors']}" if rep["errors"] else "")]
    lines.append("  per id:   " + "  ".join(f"{k} {v['per_s']:.0f}/s" for k, v in rep["per_id"].items()))
    lines.append("  per puck: " + "  ".join(f"{k} {v['per_s']:.0f}/s" for k, v in rep["per_puck"].items()))
    C.emit(args, rep, "\n".join(lines))
    if interrupted:
        sys.stderr.write(f"wamctl bus-stats: {C.note_interrupt()}\n")
        return C.EXIT_INTERRUPTED
    return C.EXIT_OK if stats.frames else C.EXIT_FAILURE

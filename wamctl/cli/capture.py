"""Frames from a capture file or a live bus, for ``wamctl dump`` and ``wamctl bus-stats``.

Capture formats, chosen by the file's extension:

* ``.log`` — candump (``can.LogReader``; what ``candump -l`` and ``python -m can.logger`` write),
* ``.asc`` — Vector ASCII, ``.blf`` — Vector binary (python-can's readers),
* ``.mcap`` — a wamctl recording: topic ``/can/frames``, JSON messages ``{"id": int,
  "data": "hex", "dir": "tx"|"rx"}``, log time in ns; read with the streaming reader, so a
  recording torn by a crash yields every whole record before the tear.

A file that cannot be read raises :class:`~wamctl.errors.ConfigurationError` naming the file
(and the record, for a malformed one), never a parser's own exception.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterator

import can

from wamctl.errors import BusError, ConfigurationError

__all__ = ["CAPTURE_SUFFIXES", "live_frames", "read_capture"]

CAPTURE_SUFFIXES = (".log", ".asc", ".blf", ".mcap")
FRAMES_TOPIC = "/can/frames"


def read_capture(path: str) -> Iterator[can.Message]:
    """Yield the frames of a capture file in order (timestamps in seconds)."""
    if not os.path.isfile(path):
        raise ConfigurationError(f"capture {path!r} does not exist or is not a file")
    suffix = os.path.splitext(path)[1].lower()
    if suffix not in CAPTURE_SUFFIXES:
        raise ConfigurationError(
            f"capture {path!r}: unknown format {suffix or '(no extension)'!r}; "
            f"use one of {', '.join(CAPTURE_SUFFIXES)}")
    if suffix == ".mcap":
        yield from _read_mcap(path)
        return
    try:
        reader = can.LogReader(path)
    except Exception as exc:  # python-can raises what its parser raises
        raise ConfigurationError(f"capture {path!r} cannot be opened: {type(exc).__name__}: {exc}") from None
    n = 0
    try:
        it = iter(reader)
        while True:
            try:
                msg = next(it)
            except StopIteration:
                break
            except Exception as exc:
                raise ConfigurationError(
                    f"capture {path!r}: frame {n + 1} is malformed: {type(exc).__name__}: {exc}") from None
            n += 1
            yield msg
    finally:
        stop = getattr(reader, "stop", None)
        if stop is not None:
            try:
                stop()
            except Exception:  # closing a reader of a broken file
                pass


def _read_mcap(path: str) -> Iterator[can.Message]:
    try:
        from mcap.exceptions import McapError
        from mcap.records import Channel, Message
        from mcap.stream_reader import StreamReader
    except ImportError:  # pragma: no cover
        raise ConfigurationError("reading .mcap captures needs the 'mcap' package") from None
    channels: dict[int, str] = {}
    n = 0
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, skip_magic=False).records:
                if isinstance(record, Channel):
                    channels[record.id] = record.topic
                elif isinstance(record, Message) and channels.get(record.channel_id) == FRAMES_TOPIC:
                    n += 1
                    yield _mcap_frame(path, n, record)
        except McapError as exc:
            if n == 0 and not channels:
                raise ConfigurationError(f"capture {path!r} is not an MCAP file: {exc}") from None
            return  # a torn tail (crash while recording): keep what was whole
        except (EOFError, ValueError, KeyError) as exc:  # torn tail / bad record header
            if n == 0 and not channels:
                raise ConfigurationError(f"capture {path!r} is not an MCAP file: {exc}") from None
            return


def _mcap_frame(path: str, n: int, record) -> can.Message:
    try:
        obj = json.loads(record.data)
        arb = int(obj["id"])
        data = bytes.fromhex(str(obj.get("data", "")))
        direction = obj.get("dir", "rx")
        if not 0 <= arb <= 0x1FFFFFFF or len(data) > 8:
            raise ValueError("id or data length out of range")
    except (ValueError, KeyError, TypeError) as exc:
        raise ConfigurationError(
            f"capture {path!r}: {FRAMES_TOPIC} message {n} is malformed: {exc}") from None
    return can.Message(timestamp=record.log_time / 1e9, arbitration_id=arb, data=data,
                       is_extended_id=arb > 0x7FF, is_rx=direction != "tx",
                       is_error_frame=bool(obj.get("error", False)))


def live_frames(bus: can.BusABC, *, seconds: float | None = None, count: int | None = None,
                poll: float = 0.1) -> Iterator[can.Message]:
    """Frames received on ``bus`` until ``seconds`` have passed or ``count`` frames came.

    Both ``None``: until interrupted (Ctrl-C / SIGTERM raise KeyboardInterrupt).
    """
    t_end = None if seconds is None else time.monotonic() + seconds
    n = 0
    while count is None or n < count:
        wait = poll
        if t_end is not None:
            wait = min(poll, t_end - time.monotonic())
            if wait <= 0:
                return
        try:
            msg = bus.recv(timeout=wait)
        except (OSError, can.CanError) as exc:
            raise BusError(f"receive failed: {exc}") from exc
        if msg is not None:
            n += 1
            yield msg

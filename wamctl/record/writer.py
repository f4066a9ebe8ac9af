"""The control-side recorder: cheap calls from the 500 Hz loop, MCAP written by another process.

Design (why not a thread: a busy Python thread in the control process holds the GIL and
delays every tick, see ``shared/notes/transport_and_timing.md``):

* The constructor creates the file itself (``open(path, "xb")``: an existing file or an
  unwritable directory is a :class:`~wamctl.errors.ConfigurationError` before any work
  starts), maps a shared ring of preallocated blocks (:mod:`wamctl.record.layout`, an
  anonymous ``memfd``), and starts the **writer process** (``python -m
  wamctl.record._worker``, a fresh interpreter: nothing forked from a threaded process) with
  the file and the ring passed as file descriptors. It returns once the writer process has
  written and flushed the MCAP header, the ``wamctl`` metadata record, the schemas and the
  channels.
* :meth:`tick`, :meth:`can_frame`, :meth:`hand`, :meth:`tracker` copy numbers into numpy views
  of the current block (no JSON, no per-call lists or dicts). A block is handed off when one
  of its sections is full or when ``flush_interval`` seconds of *sample time* have passed
  since its first tick (25 ticks at 500 Hz and 50 ms): one 8-byte store, no system call.
  :meth:`mp` and :meth:`event` are rare and JSON-encode their small payload into the block's
  text section.
* The writer process polls the ring every 5 ms, JSON-encodes the block's records (sorted by
  time), writes them as unchunked MCAP records and flushes the file after every batch, so
  after a SIGKILL everything up to the last hand-off (≤ ``flush_interval`` + 5 ms + one write)
  is readable with ``mcap.stream_reader.StreamReader``.
* Never blocking: if the writer process falls ``n_slots`` blocks behind (or died), records are
  dropped and counted per kind (:attr:`dropped`); the cumulative counts travel with every
  block and the writer process writes them to ``/rec/dropped`` when they change.
* If the control process dies, the writer process sees its stdin close, writes what was
  handed off, a ``/rec/status`` ``{"state": "aborted"}`` message and the MCAP footer, and
  exits. :meth:`close` ends with ``{"state": "closed"}``.

Times: every ``t`` is seconds on the caller's sample clock (``ControlState.t`` for example);
``log_time = round(t * 1e9)`` ns. :meth:`can_tap` (for
:meth:`wamctl.bus.Dispatcher.set_tap`, whose ``t`` is ``time.monotonic()``) maps a frame to
the sample clock through the offset seen at the latest :meth:`tick` (before the first tick:
seconds since the writer was created).
"""

from __future__ import annotations

import json
import math
import mmap
import os
import select
import subprocess
import sys
import threading
import time
import weakref
from pathlib import Path
from typing import Any

import numpy as np

from wamctl.errors import ConfigurationError, RecordingError
from wamctl.record.layout import (
    DROP_KINDS,
    H_CAN,
    H_DROPS,
    H_HAND,
    H_TEXT,
    H_TICKS,
    H_TRACKER,
    R_READ,
    R_TICKS_FLUSHED,
    R_WRITE,
    TX_FLAG,
    Layout,
)

__all__ = ["RecordingWriter"]

_TICK, _HAND, _CAN, _MP, _EVENT, _TRACKER = range(len(DROP_KINDS))


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def encode_metadata(metadata: dict[str, Any]) -> tuple[dict[str, str], list[str]]:
    """String key/values for the MCAP metadata record, and the keys whose values are JSON."""
    out: dict[str, str] = {}
    json_keys: list[str] = []
    for k, v in metadata.items():
        key = str(k)
        if isinstance(v, str):
            out[key] = v
        else:
            try:
                out[key] = json.dumps(v, default=_json_default, sort_keys=True)
            except (TypeError, ValueError) as exc:
                raise ConfigurationError(
                    f"recording metadata {key!r} is not JSON serialisable: {exc}") from exc
            json_keys.append(key)
    return out, json_keys


class _Block:
    """Numpy views of one ring slot plus the fill counts (Python ints, control side only)."""

    __slots__ = (
        "cdata",
        "cid",
        "cmeta",
        "ct",
        "header",
        "hpos",
        "hstrain",
        "ht",
        "nc",
        "nh",
        "no",
        "nt",
        "nx",
        "orows",
        "slot",
        "t_due",
        "tdq",
        "text",
        "tpos",
        "tq",
        "tquat",
        "tt",
        "ttau",
    )

    def __init__(self, views: dict[str, np.ndarray], slot: int) -> None:
        for k, v in views.items():
            setattr(self, k, v)
        self.slot = slot
        self.nt = self.nh = self.nc = self.no = self.nx = 0
        self.t_due = math.inf


class RecordingWriter:
    """Record one session to an MCAP file without disturbing the control loop.

    Parameters
    ----------
    path : str or Path
        The file to create (must not exist; its directory must be writable).
    metadata : dict
        Written at the start of the file as the MCAP metadata record ``wamctl`` (robot:
        pucks, firmware versions, zero offsets; the MP library; software version).
        Non-string values are JSON-encoded.
    flush_interval : float
        Longest sample time (s) a tick waits in the control process before its block is handed
        to the writer process (which flushes the file after every batch it writes).
    capacity_ticks : int
        Ring capacity in tick rows (``n_slots = capacity_ticks / block_ticks``, at least 4).
        With blocks handed off every ``flush_interval``, the writer process may fall
        ``n_slots * flush_interval`` seconds behind before anything is dropped (defaults:
        256 blocks of 29 KiB = 7.4 MiB, 12.8 s at 500 Hz).
    n_dof : int
        Joints per tick (q, dq, tau have shape (n_dof,)).
    block_ticks, block_can, block_hand, block_tracker, block_text : int
        Rows (bytes for text) of each kind per block; a full section hands its block off
        early. Defaults fit 50 ms at 500 Hz (25 ticks, ~12 frames per tick) with a margin.
    tf_hz : float
        Also write ``/tf`` (``foxglove.FrameTransforms``: every URDF link from forward
        kinematics of the recorded q, computed in the writer process) at this rate in sample
        time; 0 (default) writes none. Needs ``n_dof == 7``.
    when_full : {"drop", "wait"}
        What a call does when the ring is full: ``"drop"`` (real time: count and return at
        once) or ``"wait"`` (lockstep / offline runs, where losing samples is worse than
        waiting: block until the writer process frees a block).
    start_timeout : float
        Seconds to wait for the writer process to be ready.

    Raises
    ------
    ConfigurationError
        The file exists, the directory is not writable, or the metadata is not JSON-able.
    RecordingError
        The writer process did not start.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        metadata: dict[str, Any],
        *,
        flush_interval: float = 0.05,
        capacity_ticks: int = 8192,
        n_dof: int = 7,
        block_ticks: int = 32,
        block_can: int = 512,
        block_hand: int = 32,
        block_tracker: int = 64,
        block_text: int = 4096,
        when_full: str = "drop",
        tf_hz: float = 0.0,
        start_timeout: float = 30.0,
    ) -> None:
        if not tf_hz >= 0:
            raise ConfigurationError(f"tf_hz must be >= 0, got {tf_hz!r}")
        if tf_hz and n_dof != 7:
            raise ConfigurationError(f"/tf needs the 7-DOF WAM model, not n_dof={n_dof}")
        if when_full not in ("drop", "wait"):
            raise ConfigurationError(f"when_full must be 'drop' or 'wait', got {when_full!r}")
        self.when_full = when_full
        if not flush_interval > 0:
            raise ConfigurationError(f"flush_interval must be positive, got {flush_interval!r}")
        if n_dof < 1 or block_ticks < 1 or capacity_ticks < 1:
            raise ConfigurationError(
                f"n_dof, block_ticks and capacity_ticks must be positive, got "
                f"{n_dof}, {block_ticks}, {capacity_ticks}")
        if not isinstance(metadata, dict):
            raise ConfigurationError(
                f"recording metadata must be a dict, got {type(metadata).__name__}")
        self.path = Path(path)
        meta_kv, json_keys = encode_metadata(metadata)
        n_slots = max(4, -(-int(capacity_ticks) // int(block_ticks)))
        self.layout = Layout(n_dof=int(n_dof), n_slots=n_slots, ticks=int(block_ticks),
                             hand=int(block_hand), can=int(block_can),
                             tracker=int(block_tracker), text=int(block_text))
        self.flush_interval = float(flush_interval)
        try:
            fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            raise ConfigurationError(
                f"recording {self.path} already exists (refusing to overwrite)") from None
        except OSError as exc:
            raise ConfigurationError(
                f"cannot create recording {self.path}: {exc.strerror or exc}") from exc
        shm_fd = -1
        self._proc: subprocess.Popen | None = None
        try:
            shm_fd = _anonymous_shared_fd(self.layout.total_bytes)
            self._mm = mmap.mmap(shm_fd, self.layout.total_bytes)
            # touch every page now: no first-touch page fault in the control loop later
            np.frombuffer(self._mm, dtype=np.uint8)[:] = 0
            self._ring = self.layout.ring_header(self._mm)
            self._blocks = [_Block(self.layout.views(self._mm, s), s) for s in range(n_slots)]
            config = {
                "layout": self.layout.to_dict(),
                "metadata": meta_kv,
                "recording": {"json_keys": json_keys, "flush_interval": self.flush_interval,
                              "created_unix": time.time()},
                "tf_hz": float(tf_hz),
            }
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "wamctl.record._worker", str(fd), str(shm_fd)],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, pass_fds=(fd, shm_fd),
                close_fds=True, env=_worker_env(),
            )
            assert self._proc.stdin is not None and self._proc.stdout is not None
            self._proc.stdin.write(json.dumps(config).encode() + b"\n")
            self._proc.stdin.flush()
            ready = _read_line(self._proc.stdout, start_timeout)
            try:
                msg = json.loads(ready) if ready else {}
            except ValueError:
                msg = {}
            if msg.get("ready") is not True:
                self._proc.kill()
                self._proc.wait(5)
                why = msg.get("error") or f"no ready line, exit code {self._proc.returncode}"
                raise RecordingError(
                    f"recording {self.path}: the writer process did not start ({why})")
        except BaseException:
            if self._proc is not None and self._proc.poll() is None:
                self._proc.kill()
                self._proc.wait(5)
            os.close(fd)
            if shm_fd >= 0:
                os.close(shm_fd)
            raise
        os.close(fd)
        os.close(shm_fd)
        self.writer_pid = self._proc.pid
        self._lock = threading.Lock()
        self._cur: _Block | None = None
        self._handed = 0  # blocks handed off (mirror of ring[R_WRITE])
        self._drops = [0] * len(DROP_KINDS)
        self._samples = 0
        self._max_backlog = 0  # most blocks waiting for the writer process at once
        self._closed = False
        self._dead = False
        self._summary: dict[str, Any] | None = None
        self._objects: dict[str, int] = {}
        self._mono_offset = -time.monotonic()
        self._finalizer = weakref.finalize(self, _abandon, self._proc)

    # ------------------------------------------------------------------ hot path

    def _acquire(self) -> _Block | None:
        """The block to fill next, or None when the ring is full (or the writer died)."""
        if self._dead or self._closed:
            return None
        ring, n_slots = self._ring, self.layout.n_slots
        backlog = self._handed - int(ring[R_READ])
        if backlog > self._max_backlog:
            self._max_backlog = backlog
        if backlog >= n_slots:
            if self._proc.poll() is not None:
                self._dead = True
                return None
            if self.when_full == "drop":
                return None
            while self._handed - int(ring[R_READ]) >= n_slots:
                if self._proc.poll() is not None:
                    self._dead = True
                    return None
                time.sleep(0.0005)
        b = self._blocks[self._handed % self.layout.n_slots]
        b.nt = b.nh = b.nc = b.no = b.nx = 0
        b.t_due = math.inf
        return b

    def _handoff(self) -> None:
        b = self._cur
        if b is None:
            return
        h = b.header
        h[H_TICKS] = b.nt
        h[H_HAND] = b.nh
        h[H_CAN] = b.nc
        h[H_TRACKER] = b.no
        h[H_TEXT] = b.nx
        h[H_DROPS:H_DROPS + len(DROP_KINDS)] = self._drops
        self._handed += 1
        self._ring[R_WRITE] = self._handed
        self._cur = None

    def _block(self, kind: int) -> _Block | None:
        """The block being filled (a fresh one if none); None, counted as a drop of ``kind``,
        when the ring is full (lock held)."""
        b = self._cur
        if b is None:
            b = self._cur = self._acquire()
            if b is None and not self._closed:
                self._drops[kind] += 1
        return b

    def tick(self, t: float, q, dq, tau, position, quaternion) -> None:
        """One control tick: joint state (n,), (n,), (n,) and tool pose (3,), (4,) x y z w."""
        with self._lock:
            b = self._block(_TICK)
            if b is None:
                return
            self._mono_offset = t - time.monotonic()
            i = b.nt
            try:
                b.tt[i] = t
                b.tq[i] = q
                b.tdq[i] = dq
                b.ttau[i] = tau
                b.tpos[i] = position
                b.tquat[i] = quaternion
            except (ValueError, TypeError) as exc:
                n = self.layout.n_dof
                raise ConfigurationError(
                    f"recording tick: q, dq, tau must have shape ({n},), position (3,), "
                    f"quaternion (4,): {exc}") from exc
            b.nt = i + 1
            self._samples += 1
            if i == 0:
                b.t_due = t + self.flush_interval - 1e-9
            if b.nt == self.layout.ticks or t >= b.t_due:
                self._handoff()

    def can_frame(self, t: float, arbitration_id: int, data: bytes, direction: str) -> None:
        """One CAN frame (classic CAN, ≤ 8 data bytes), ``direction`` "tx" or "rx"."""
        with self._lock:
            b = self._block(_CAN)
            if b is None:
                return
            n = len(data)
            if n > 8:
                self._drops[_CAN] += 1
                return
            i = b.nc
            b.ct[i] = t
            b.cid[i] = arbitration_id
            b.cmeta[i] = n | TX_FLAG if direction == "tx" else n
            b.cdata[i] = int.from_bytes(data, "little")
            b.nc = i + 1
            if b.nc == self.layout.can:
                self._handoff()

    def can_tap(self, t_monotonic: float, msg: Any, direction: str) -> None:
        """:meth:`wamctl.bus.Dispatcher.set_tap` callback: records ``msg`` via :meth:`can_frame`."""
        self.can_frame(t_monotonic + self._mono_offset, msg.arbitration_id, msg.data, direction)

    def hand(self, t: float, position4, strain3) -> None:
        """Hand state: finger 1-3 + spread angles (4,) rad and strain gauges (3,)."""
        with self._lock:
            b = self._block(_HAND)
            if b is None:
                return
            i = b.nh
            try:
                b.ht[i] = t
                b.hpos[i] = position4
                b.hstrain[i] = strain3
            except (ValueError, TypeError) as exc:
                raise ConfigurationError(
                    f"recording hand: position must have shape (4,), strain (3,): {exc}") from exc
            b.nh = i + 1
            if b.nh == self.layout.hand:
                self._handoff()

    def tracker(self, t: float, objects: dict[str, Any]) -> None:
        """Tracked object poses: name → (7,) x y z qx qy qz qw."""
        with self._lock:
            for name, pose in objects.items():
                b = self._block(_TRACKER)
                if b is None:
                    continue
                idx = self._objects.get(name)
                if idx is None:
                    idx = len(self._objects)
                    if not self._text(["name", idx, str(name)], _TRACKER):
                        continue
                    self._objects[name] = idx
                    b = self._cur
                    if b is None:
                        continue
                i = b.no
                row = b.orows[i]
                row[0] = t
                row[1] = idx
                try:
                    row[2:] = pose
                except (ValueError, TypeError) as exc:
                    raise ConfigurationError(
                        f"recording tracker: pose of {name!r} must have shape (7,): {exc}"
                    ) from exc
                b.no = i + 1
                if b.no == self.layout.tracker:
                    self._handoff()

    # ------------------------------------------------------------------ rare records

    def _text(self, record: list[Any], kind: int) -> bool:
        """Append one JSON line to the current block's text (lock held). False if dropped."""
        try:
            line = json.dumps(record, default=_json_default, separators=(",", ":")).encode()
        except (TypeError, ValueError) as exc:
            raise ConfigurationError(
                f"recording {record[0]} {record[2]!r}: payload is not JSON serialisable: {exc}"
            ) from exc
        line += b"\n"
        if len(line) > self.layout.text:
            self._drops[kind] += 1
            return False
        b = self._cur
        if b is not None and b.nx + len(line) > self.layout.text:
            self._handoff()
            b = None
        if b is None:
            b = self._cur = self._acquire()
            if b is None:
                if not self._closed:
                    self._drops[kind] += 1
                return False
        b.text[b.nx:b.nx + len(line)] = np.frombuffer(line, dtype=np.uint8)
        b.nx += len(line)
        return True

    def mp(self, t: float, label: str | int) -> None:
        """The MP ``label`` became active at sample time ``t``."""
        with self._lock:
            self._text(["mp", float(t), {"label": label}], _MP)

    def event(self, t: float, name: str, **detail: Any) -> None:
        """A teach event (``start``, ``stop``, ``hand_open``, ``hand_close``, ...) with details."""
        with self._lock:
            self._text(["event", float(t), {"event": str(name), **detail}], _EVENT)

    # ------------------------------------------------------------------ state

    @property
    def dropped(self) -> int:
        """Records dropped so far (all kinds)."""
        return sum(self._drops)

    @property
    def dropped_by_kind(self) -> dict[str, int]:
        return dict(zip(DROP_KINDS, self._drops, strict=True))

    @property
    def samples(self) -> int:
        """Tick samples accepted (not dropped) so far."""
        return self._samples

    @property
    def flushed_samples(self) -> int:
        """Tick samples the writer process has written and flushed to the file."""
        if self._summary is not None:
            return int(self._summary.get("samples", 0))
        return int(self._ring[R_TICKS_FLUSHED])

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def alive(self) -> bool:
        """Whether the writer process runs (a system call: not for every tick)."""
        return self._summary is None and self._proc.poll() is None

    def flush(self) -> None:
        """Hand the current block off now (e.g. when ticks pause)."""
        with self._lock:
            self._handoff()

    def close(self, timeout: float = 30.0) -> dict[str, Any]:
        """Hand off what is left, let the writer process finish the file, return a summary.

        Returns
        -------
        dict
            ``path``, ``samples`` (ticks written), ``duration_s`` (first to last tick),
            ``dropped`` (kind → count, plus ``total``), ``dropped_total``, ``bytes`` (file
            size), ``messages``,
            ``max_backlog_blocks`` (of ``ring_blocks``: how far the writer process fell
            behind), ``state`` ("closed"), ``error`` (None, or why the writer process failed).
        """
        with self._lock:
            if self._summary is not None:
                return self._summary
            self._handoff()
            self._closed = True
        deadline = time.monotonic() + timeout
        proc = self._proc
        error = None
        # the last blocks: wait for room would only matter if the ring was full; they are in
        # the ring already, the writer process drains everything before it finishes
        try:
            assert proc.stdin is not None
            final = dict(zip(DROP_KINDS, self._drops, strict=True))
            proc.stdin.write(b"close " + json.dumps(final).encode() + b"\n")
            proc.stdin.close()
        except OSError:
            pass
        line = _read_line(proc.stdout, max(0.1, deadline - time.monotonic()))
        try:
            proc.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
            error = "the writer process did not finish in time"
        summary: dict[str, Any] = {}
        if line:
            try:
                summary = json.loads(line)
            except ValueError:
                error = error or f"unreadable summary from the writer process: {line[:200]!r}"
        elif error is None:
            error = f"the writer process ended without a summary (exit code {proc.returncode})"
        if self._dead and error is None:
            error = f"the writer process died during the recording (exit code {proc.returncode})"
        drops = self.dropped_by_kind
        drops["total"] = sum(self._drops)
        try:
            size = self.path.stat().st_size
        except OSError:
            size = 0
        out = {
            "path": str(self.path),
            "samples": int(summary.get("samples", 0)),
            "duration_s": float(summary.get("duration_s", 0.0)),
            "dropped": drops,
            "dropped_total": drops["total"],
            "bytes": size,
            "messages": int(summary.get("messages", 0)),
            "max_backlog_blocks": self._max_backlog,
            "ring_blocks": self.layout.n_slots,
            "state": summary.get("state", "failed"),
            "error": error if error is not None else summary.get("error"),
        }
        self._summary = out
        self._finalizer.detach()
        try:
            proc.stdout.close()
        except OSError:
            pass
        self._ring = np.zeros_like(self._ring)  # drop the views before unmapping
        self._blocks = []
        try:
            self._mm.close()
        except BufferError:  # a caller still holds a view; the mapping goes with the process
            pass
        return out

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return (f"RecordingWriter({str(self.path)!r}, samples={self._samples}, "
                f"dropped={self.dropped}, closed={self._closed})")


def _abandon(proc: subprocess.Popen) -> None:
    """Garbage-collected without close(): let the writer process finish the file as aborted."""
    try:
        if proc.stdin is not None:
            proc.stdin.close()
    except OSError:
        pass


def _worker_env() -> dict[str, str]:
    """The environment of the writer process: this wamctl first on its path."""
    import wamctl

    env = dict(os.environ)
    root = str(Path(wamctl.__file__).resolve().parent.parent)
    old = env.get("PYTHONPATH", "")
    env["PYTHONPATH"] = root + (os.pathsep + old if old else "")
    return env


def _anonymous_shared_fd(size: int) -> int:
    """A file descriptor of ``size`` zeroed bytes that another process can map."""
    if hasattr(os, "memfd_create"):
        fd = os.memfd_create("wamctl-record", os.MFD_CLOEXEC)
    else:  # pragma: no cover - non-Linux
        import tempfile

        f = tempfile.TemporaryFile(dir="/dev/shm" if os.path.isdir("/dev/shm") else None)
        fd = os.dup(f.fileno())
        f.close()
    os.ftruncate(fd, size)
    return fd


def _read_line(stream, timeout: float) -> bytes:
    """One line from a pipe within ``timeout`` seconds (b"" on EOF or timeout)."""
    fd = stream.fileno()
    deadline = time.monotonic() + timeout
    buf = b""
    while not buf.endswith(b"\n"):
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return b""
        r, _, _ = select.select([fd], [], [], remaining)
        if not r:
            return b""
        chunk = os.read(fd, 65536)
        if not chunk:
            return buf
        buf += chunk
    return buf.split(b"\n", 1)[0]

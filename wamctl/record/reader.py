"""Read a recording back: :func:`read_recording` (arrays per topic) and :func:`recording_info`.

Both read the MCAP *stream* (``mcap.stream_reader.StreamReader``), never the footer: a file
torn by a crash is read up to its last whole record and reported with ``truncated=True``. A
recording is also ``truncated`` when it was finished by the writer process after the
recording process died (``/rec/status`` ``aborted``), or has no ``/rec/status`` at all.
Anything else that is wrong (not an MCAP, random bytes, an empty file, a wamctl topic with
a wrong schema or missing fields) is a :class:`~wamctl.errors.RecordingError` naming the file
and the topic/field.
"""

from __future__ import annotations

import json
import os
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.exceptions import EndOfFile, InvalidMagic, McapError
from mcap.records import Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from wamctl.errors import RecordingError
from wamctl.record import topics as T

__all__ = ["CanFrames", "Recording", "load_demonstration", "read_recording", "recording_info"]


@dataclass
class CanFrames:
    """Every CAN frame of a recording.

    Attributes
    ----------
    times : ndarray, shape (m,)
        Seconds.
    ids : ndarray, shape (m,), int64
        Arbitration ids.
    data : list of bytes, length m
    tx : ndarray, shape (m,), bool
        True for frames the host sent, False for received ones.
    """

    times: np.ndarray
    ids: np.ndarray
    data: list[bytes]
    tx: np.ndarray

    def __len__(self) -> int:
        return int(self.times.size)


@dataclass
class Recording:
    """A recording as arrays (times in seconds, ``log_time / 1e9``).

    Attributes
    ----------
    path : Path
    metadata : dict
        The ``wamctl`` metadata record (JSON-encoded values decoded again).
    info : dict
        The ``wamctl.recording`` metadata record (format, n_dof, flush interval, ...).
    times : ndarray, shape (N,)
        Tick times (``/wam/joint_state``).
    q, dq, tau : ndarray, shape (N, n)
    pose_times : ndarray, shape (P,)
        ``/wam/tool_pose`` times (the same as ``times`` unless the file was torn between two).
    position : ndarray, shape (P, 3)
    quaternion : ndarray, shape (P, 4)
        x y z w.
    hand_times : ndarray, shape (H,)
    hand_position : ndarray, shape (H, 4)
    hand_strain : ndarray, shape (H, 3)
    mp : list of (float, label)
        MP switches in time order.
    events : list of (float, str, dict)
        ``(t, event name, the other fields)``.
    can : CanFrames or None
        None when read with ``can=False``.
    tracker : dict name -> (times (K,), poses (K, 7))
        Poses as x y z qx qy qz qw.
    dropped : dict
        The last ``/rec/dropped`` counts (kind → n, ``total``); zeros if none.
    counts : dict
        Messages per topic.
    state : str or None
        ``"closed"``, ``"aborted"`` (``/rec/status``), or None if the file ends without one.
    truncated : bool
        The file was torn (no footer) or not closed by its recorder.
    duration_s : float
        Last minus first tick time (all messages if there are no ticks).
    """

    path: Path
    metadata: dict[str, Any]
    info: dict[str, Any]
    times: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    pose_times: np.ndarray
    position: np.ndarray
    quaternion: np.ndarray
    hand_times: np.ndarray
    hand_position: np.ndarray
    hand_strain: np.ndarray
    mp: list[tuple[float, Any]]
    events: list[tuple[float, str, dict[str, Any]]]
    can: CanFrames | None
    tracker: dict[str, tuple[np.ndarray, np.ndarray]]
    dropped: dict[str, int]
    counts: dict[str, int]
    state: str | None
    truncated: bool
    duration_s: float
    torn: bool = False
    status: dict[str, Any] = field(default_factory=dict)

    @property
    def n_samples(self) -> int:
        return int(self.times.size)

    @property
    def n_dof(self) -> int:
        return int(self.q.shape[1])


class _Strict:
    """A file wrapper whose short reads raise EndOfFile (a torn last record is not returned)."""

    def __init__(self, f) -> None:
        self._f = f

    def read(self, n: int = -1) -> bytes:
        data = self._f.read(n)
        if n is not None and n > 0 and len(data) < n:
            raise EndOfFile()
        return data


@dataclass
class _Scan:
    metadata_records: dict[str, dict[str, str]] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    schemas: dict[int, Schema] = field(default_factory=dict)
    messages: dict[str, list[tuple[int, bytes]]] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    first: dict[str, int] = field(default_factory=dict)
    last: dict[str, int] = field(default_factory=dict)
    torn: bool = False
    footer: bool = False
    n_records: int = 0


def _scan(path: Path, keep: set[str] | None) -> _Scan:
    """Read every record of ``path``; keep the payloads of the topics in ``keep`` (None: all)."""
    try:
        size = os.path.getsize(path)
        f = open(path, "rb")
    except OSError as exc:
        raise RecordingError(f"recording {path}: cannot open: {exc.strerror or exc}") from exc
    if size == 0:
        f.close()
        raise RecordingError(f"recording {path}: empty file (not an MCAP recording)")
    s = _Scan()
    topic_of: dict[int, str] = {}
    with f:
        reader = StreamReader(_Strict(f), record_size_limit=max(1 << 20, size))
        records: Iterator[Any] = reader.records
        while True:
            try:
                rec = next(records)
            except StopIteration:
                break
            except InvalidMagic:
                if s.n_records == 0:
                    raise RecordingError(
                        f"recording {path}: not an MCAP file (bad magic bytes)") from None
                raise RecordingError(f"recording {path}: bad MCAP closing magic after "
                                     f"{s.n_records} records") from None
            except EndOfFile:
                if s.n_records == 0:
                    raise RecordingError(
                        f"recording {path}: not an MCAP file (shorter than its header)") from None
                s.torn = True
                break
            except (McapError, struct.error, UnicodeDecodeError, ValueError, KeyError) as exc:
                raise RecordingError(
                    f"recording {path}: corrupt MCAP record after {s.n_records} records: "
                    f"{type(exc).__name__}: {exc}") from exc
            s.n_records += 1
            if isinstance(rec, Message):
                topic = topic_of.get(rec.channel_id)
                if topic is None:
                    raise RecordingError(
                        f"recording {path}: message on unknown channel id {rec.channel_id}")
                s.counts[topic] += 1
                if topic not in s.first:
                    s.first[topic] = rec.log_time
                s.last[topic] = rec.log_time
                if keep is None or topic in keep:
                    s.messages[topic].append((rec.log_time, rec.data))
            elif isinstance(rec, Channel):
                s.channels[rec.id] = rec
                topic_of[rec.id] = rec.topic
                s.counts.setdefault(rec.topic, 0)
                s.messages.setdefault(rec.topic, [])
            elif isinstance(rec, Schema):
                s.schemas[rec.id] = rec
            elif isinstance(rec, Metadata):
                s.metadata_records[rec.name] = dict(rec.metadata)
            elif isinstance(rec, Footer):
                s.footer = True
    if s.n_records == 0:
        raise RecordingError(f"recording {path}: no MCAP records")
    return s


def _decode_metadata(path: Path, s: _Scan) -> tuple[dict[str, Any], dict[str, Any]]:
    raw = s.metadata_records.get(T.METADATA_NAME, {})
    info_raw = s.metadata_records.get(T.RECORDING_NAME, {})
    info: dict[str, Any] = dict(info_raw)
    for k in ("json_keys", "layout"):
        if k in info:
            try:
                info[k] = json.loads(info[k])
            except ValueError:
                raise RecordingError(
                    f"recording {path}: metadata {T.RECORDING_NAME}.{k} is not JSON") from None
    for k in ("n_dof",):
        if k in info:
            info[k] = int(info[k])
    for k in ("flush_interval_s", "created_unix"):
        if k in info:
            info[k] = float(info[k])
    meta: dict[str, Any] = dict(raw)
    for k in info.get("json_keys", []):
        if k in meta:
            try:
                meta[k] = json.loads(meta[k])
            except ValueError:
                raise RecordingError(
                    f"recording {path}: metadata {T.METADATA_NAME}.{k} is not JSON") from None
    return meta, info


def _check_channels(path: Path, s: _Scan) -> None:
    expected = T.schemas(1)
    for ch in s.channels.values():
        if ch.topic not in expected:
            continue
        if ch.message_encoding != "json":
            raise RecordingError(
                f"recording {path}: topic {ch.topic} has message encoding "
                f"{ch.message_encoding!r}, expected 'json'")
        sch = s.schemas.get(ch.schema_id)
        if sch is not None and sch.name != expected[ch.topic][0]:
            raise RecordingError(
                f"recording {path}: topic {ch.topic} has schema {sch.name!r}, "
                f"expected {expected[ch.topic][0]!r}")


def _loads(path: Path, topic: str, k: int, data: bytes) -> Any:
    try:
        d = json.loads(data)
    except (ValueError, UnicodeDecodeError):
        raise RecordingError(f"recording {path}: topic {topic} message {k} is not JSON") from None
    if not isinstance(d, dict):
        raise RecordingError(f"recording {path}: topic {topic} message {k} is not a JSON object")
    return d


def _vectors(path: Path, topic: str, msgs: list[tuple[int, bytes]], fields: dict[str, int | None]
             ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Times (m,) and field → (m, width) arrays; ``None`` width = take it from the data."""
    times = np.array([m[0] for m in msgs], dtype=np.int64) / 1e9
    cols: dict[str, list[Any]] = {f: [] for f in fields}
    for k, (_, data) in enumerate(msgs):
        d = _loads(path, topic, k, data)
        for f in fields:
            try:
                cols[f].append(d[f])
            except KeyError:
                raise RecordingError(
                    f"recording {path}: topic {topic} message {k} has no field {f!r}") from None
    out: dict[str, np.ndarray] = {}
    for f, width in fields.items():
        if not msgs:
            out[f] = np.zeros((0, width or 0))
            continue
        try:
            a = np.array(cols[f], dtype=float)
        except (TypeError, ValueError):
            raise RecordingError(
                f"recording {path}: topic {topic} field {f!r} is not a list of numbers "
                "of one length") from None
        if a.ndim != 2 or (width is not None and a.shape[1] != width):
            raise RecordingError(
                f"recording {path}: topic {topic} field {f!r} has shape {a.shape}, "
                f"expected (n, {width if width is not None else 'n_dof'})")
        out[f] = a
    return times, out


def read_recording(path: str | os.PathLike[str], *, can: bool = True) -> Recording:
    """Read a wamctl recording into arrays.

    Parameters
    ----------
    path : str or Path
    can : bool
        Decode ``/can/frames`` (the bulk of a file; ``False`` skips them, counts stay).

    Returns
    -------
    Recording

    Raises
    ------
    RecordingError
        Not a readable MCAP, or a wamctl topic with a wrong schema or fields (names the file
        and the topic/field).
    """
    p = Path(path)
    keep = set(T.schemas(1)) if can else set(T.schemas(1)) - {T.CAN}
    s = _scan(p, keep)
    _check_channels(p, s)
    meta, info = _decode_metadata(p, s)
    n_dof = info.get("n_dof")
    msgs = s.messages

    times, js = _vectors(p, T.JOINT_STATE, msgs.get(T.JOINT_STATE, []),
                         {"q": n_dof, "dq": n_dof, "tau": n_dof})
    if n_dof is None:
        widths = {a.shape[1] for a in js.values()}
        if len(widths) > 1:
            raise RecordingError(f"recording {p}: topic {T.JOINT_STATE} fields q, dq, tau "
                                 f"have different lengths {sorted(widths)}")
    pose_times, tp = _vectors(p, T.TOOL_POSE, msgs.get(T.TOOL_POSE, []),
                              {"position": 3, "quaternion": 4})
    hand_times, hs = _vectors(p, T.HAND, msgs.get(T.HAND, []), {"position": 4, "strain": 3})

    mp: list[tuple[float, Any]] = []
    for k, (ns, data) in enumerate(msgs.get(T.MP, [])):
        d = _loads(p, T.MP, k, data)
        label = d.get("label")
        if isinstance(label, bool) or not isinstance(label, str | int):
            raise RecordingError(
                f"recording {p}: topic {T.MP} message {k} field 'label' must be a string")
        mp.append((ns / 1e9, label))
    mp.sort(key=lambda x: x[0])

    events: list[tuple[float, str, dict[str, Any]]] = []
    for k, (ns, data) in enumerate(msgs.get(T.EVENT, [])):
        d = _loads(p, T.EVENT, k, data)
        name = d.pop("event", None)
        if not isinstance(name, str):
            raise RecordingError(
                f"recording {p}: topic {T.EVENT} message {k} field 'event' must be a string")
        events.append((ns / 1e9, name, d))
    events.sort(key=lambda x: x[0])

    frames = None
    if can:
        cm = msgs.get(T.CAN, [])
        ids = np.zeros(len(cm), dtype=np.int64)
        tx = np.zeros(len(cm), dtype=bool)
        data_list: list[bytes] = []
        for k, (_, data) in enumerate(cm):
            d = _loads(p, T.CAN, k, data)
            try:
                ids[k] = d["id"]
                data_list.append(bytes.fromhex(d["data"]))
                direction = d["dir"]
            except KeyError as exc:
                raise RecordingError(
                    f"recording {p}: topic {T.CAN} message {k} has no field {exc.args[0]!r}"
                ) from None
            except (TypeError, ValueError):
                raise RecordingError(
                    f"recording {p}: topic {T.CAN} message {k} has a bad 'id' or 'data'") from None
            if direction not in ("tx", "rx"):
                raise RecordingError(
                    f"recording {p}: topic {T.CAN} message {k} field 'dir' is {direction!r}")
            tx[k] = direction == "tx"
        frames = CanFrames(np.array([m[0] for m in cm], dtype=np.int64) / 1e9, ids, data_list, tx)

    tracker_rows: dict[str, list[tuple[float, list[float]]]] = {}
    for k, (ns, data) in enumerate(msgs.get(T.TRACKER, [])):
        d = _loads(p, T.TRACKER, k, data)
        objs = d.get("objects")
        if not isinstance(objs, dict):
            raise RecordingError(
                f"recording {p}: topic {T.TRACKER} message {k} field 'objects' must be an object")
        for name, pose in objs.items():
            try:
                row = [*pose["position"], *pose["quaternion"]]
            except (KeyError, TypeError):
                raise RecordingError(
                    f"recording {p}: topic {T.TRACKER} message {k} object {name!r} needs "
                    "'position' and 'quaternion'") from None
            if len(row) != 7:
                raise RecordingError(
                    f"recording {p}: topic {T.TRACKER} message {k} object {name!r} pose has "
                    f"{len(row)} numbers, expected 7")
            tracker_rows.setdefault(name, []).append((ns / 1e9, row))
    tracker = {
        name: (np.array([r[0] for r in rows]), np.array([r[1] for r in rows], dtype=float))
        for name, rows in tracker_rows.items()
    }

    dropped = {k: 0 for k in (*T.DROP_KINDS, "total")}
    dm = msgs.get(T.DROPPED, [])
    if dm:
        d = _loads(p, T.DROPPED, len(dm) - 1, dm[-1][1])
        dropped.update({k: int(v) for k, v in d.items() if isinstance(v, int)})
    status: dict[str, Any] = {}
    sm = msgs.get(T.STATUS, [])
    if sm:
        status = _loads(p, T.STATUS, len(sm) - 1, sm[-1][1])
    state = status.get("state")
    return Recording(
        path=p, metadata=meta, info=info,
        times=times, q=js["q"], dq=js["dq"], tau=js["tau"],
        pose_times=pose_times, position=tp["position"], quaternion=tp["quaternion"],
        hand_times=hand_times, hand_position=hs["position"], hand_strain=hs["strain"],
        mp=mp, events=events, can=frames, tracker=tracker, dropped=dropped,
        counts=dict(s.counts), state=state, truncated=s.torn or state != "closed",
        duration_s=_duration(s), torn=s.torn, status=status,
    )


def _duration(s: _Scan) -> float:
    if s.counts.get(T.JOINT_STATE):
        return (s.last[T.JOINT_STATE] - s.first[T.JOINT_STATE]) / 1e9
    firsts = [v for k, v in s.first.items() if k != T.STATUS]
    lasts = [v for k, v in s.last.items() if k != T.STATUS]
    return (max(lasts) - min(firsts)) / 1e9 if firsts else 0.0


def recording_info(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Topics with message counts and rates, duration, truncation, metadata (no array decoding).

    Returns
    -------
    dict
        ``path``, ``bytes``, ``topics`` (topic → ``count``, ``rate_hz``, ``first_s``,
        ``last_s``), ``messages``, ``duration_s``, ``truncated``, ``torn``, ``state``,
        ``dropped``, ``metadata``, ``recording`` (the ``wamctl.recording`` record).
    """
    p = Path(path)
    s = _scan(p, {T.STATUS, T.DROPPED})
    _check_channels(p, s)
    meta, info = _decode_metadata(p, s)
    topics: dict[str, dict[str, Any]] = {}
    for topic, n in sorted(s.counts.items()):
        entry: dict[str, Any] = {"count": n}
        if n:
            a, b = s.first[topic] / 1e9, s.last[topic] / 1e9
            entry.update(first_s=a, last_s=b,
                         rate_hz=(n - 1) / (b - a) if n > 1 and b > a else None)
        topics[topic] = entry
    status: dict[str, Any] = {}
    if s.messages.get(T.STATUS):
        status = _loads(p, T.STATUS, 0, s.messages[T.STATUS][-1][1])
    dropped = {k: 0 for k in (*T.DROP_KINDS, "total")}
    if s.messages.get(T.DROPPED):
        d = _loads(p, T.DROPPED, 0, s.messages[T.DROPPED][-1][1])
        dropped.update({k: int(v) for k, v in d.items() if isinstance(v, int)})
    state = status.get("state")
    return {
        "path": str(p),
        "bytes": os.path.getsize(p),
        "topics": topics,
        "messages": sum(s.counts.values()),
        "duration_s": _duration(s),
        "truncated": s.torn or state != "closed",
        "torn": s.torn,
        "state": state,
        "dropped": dropped,
        "metadata": meta,
        "recording": info,
    }


def load_demonstration(path: str | os.PathLike[str], **kw: Any):
    """See :func:`wamctl.record.demonstration.load_demonstration` (re-exported here)."""
    from wamctl.record.demonstration import load_demonstration as _load

    return _load(path, **kw)

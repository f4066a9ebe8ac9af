"""One recorded demonstration as a :class:`learning.Demonstration`.

The span between a ``start`` event and the following ``stop`` event of ``/teach/event`` is
the demonstration (without a ``stop``, e.g. in a torn file, it runs to the last tick). Its
samples are the ticks in ``[t_start, t_stop]`` (every ``every``-th); the label of a sample is
the MP of the latest ``/teach/mp`` message at or before it (samples before the first MP mark
are dropped). Channels:

=====================  ======  ================================================================
``tool_position``      (n, 3)  ``/wam/tool_pose`` position, m
``tool_orientation``   (n, 4)  quaternion x y z w, sign flipped where needed to stay continuous
``joint_angles``       (n, d)  ``/wam/joint_state`` q, rad
``hand``               (n, 4)  finger angles, the latest ``/hand/state`` at or before each
                               sample (the first one before it); omitted without hand messages
``strain``             (n, 3)  the same for the strain gauges
``object:<name>``      (n, 7)  each tracked object, held the same way
``cylinder_*``,        (n, w)  derived from ``object:cylinder_top`` / ``object:cylinder_bottom``
``tool_from_cylinder``         and ``tool_position`` when both are tracked
                               (:mod:`wamctl.playback.object_features`)
``strain_kilocounts``  (n, 3)  ``strain`` / 1000, with ``strain`` and the cylinder channels
=====================  ======  ================================================================
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from wamctl.errors import RecordingError
from wamctl.record import topics as T
from wamctl.record.reader import Recording, read_recording

__all__ = ["continuous_quaternions", "demonstration_spans", "load_demonstration"]


def continuous_quaternions(quat: np.ndarray) -> np.ndarray:
    """Flip signs so that consecutive quaternions (m, 4) have a non-negative dot product."""
    qs = np.array(quat, dtype=float)
    if len(qs) < 2:
        return qs
    dots = np.einsum("ij,ij->i", qs[1:], qs[:-1])
    flips = np.concatenate([[1.0], np.cumprod(np.where(dots < 0, -1.0, 1.0))])
    return qs * flips[:, None]


def demonstration_spans(rec: Recording) -> list[tuple[float, float | None]]:
    """``(t_start, t_stop)`` of every ``start`` … ``stop`` pair (``t_stop`` None if missing)."""
    spans: list[tuple[float, float | None]] = []
    start: float | None = None
    for t, name, _ in rec.events:
        if name == "start" and start is None:
            start = t
        elif name == "stop" and start is not None:
            spans.append((start, t))
            start = None
    if start is not None:
        spans.append((start, None))
    return spans


def _hold(src_t: np.ndarray, src: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Sample-and-hold ``src`` (k, d) at times ``src_t`` onto ``t`` (first value before it)."""
    idx = np.searchsorted(src_t, t, side="right") - 1
    return src[np.clip(idx, 0, len(src_t) - 1)]


def load_demonstration(
    path: str | os.PathLike[str], *, every: int = 1, name: str | None = None, index: int = 0
):
    """Load the ``index``-th ``start`` … ``stop`` span of a recording as a Demonstration.

    Parameters
    ----------
    path : str or Path
    every : int
        Keep every ``every``-th tick (decimation; 1 keeps all).
    name : str, optional
        Default: the file's stem (plus ``#index`` when ``index > 0``).
    index : int
        Which start/stop span (0: the first).

    Returns
    -------
    learning.Demonstration
        ``time`` (n,) in recording seconds, the channels above, ``labels`` (n,) the MP labels;
        ``meta`` holds ``path``, ``metadata``, ``t_start``, ``t_stop``, ``complete``,
        ``truncated``.

    Raises
    ------
    RecordingError
        Unreadable file, no ``start`` event, no ``/teach/mp`` mark, or no tick inside the
        span after the first mark.
    """
    from learning import Demonstration

    if int(every) < 1:
        raise RecordingError(f"load_demonstration: every must be >= 1, got {every!r}")
    p = Path(path)
    rec = read_recording(p, can=False)
    spans = demonstration_spans(rec)
    if not spans:
        raise RecordingError(f"recording {p}: topic {T.EVENT} has no 'start' event")
    if not 0 <= index < len(spans):
        raise RecordingError(
            f"recording {p}: demonstration {index} requested, the file has {len(spans)}")
    t0, t1 = spans[index]
    if not rec.mp:
        raise RecordingError(f"recording {p}: topic {T.MP} is empty (no MP labels)")
    n = min(rec.times.size, rec.pose_times.size)
    times = rec.times[:n]
    sel = times >= t0
    if t1 is not None:
        sel &= times <= t1
    idx = np.flatnonzero(sel)[:: int(every)]
    mp_t = np.array([m[0] for m in rec.mp])
    which = np.searchsorted(mp_t, times[idx], side="right") - 1
    keep = which >= 0
    idx, which = idx[keep], which[keep]
    if idx.size == 0:
        raise RecordingError(
            f"recording {p}: no tick of {T.JOINT_STATE} between the start event "
            f"({t0:.3f} s) and {'the stop event' if t1 is not None else 'the end'} "
            "after the first MP mark")
    t = times[idx]
    labels = [rec.mp[w][1] for w in which]
    lab = np.array(labels, dtype=object) if len({type(x) for x in labels}) > 1 else np.array(labels)
    channels: dict[str, Any] = {
        "tool_position": rec.position[idx],
        "tool_orientation": continuous_quaternions(rec.quaternion[idx]),
        "joint_angles": rec.q[idx],
    }
    if rec.hand_times.size:
        channels["hand"] = _hold(rec.hand_times, rec.hand_position, t)
        channels["strain"] = _hold(rec.hand_times, rec.hand_strain, t)
    for obj, (ot, poses) in sorted(rec.tracker.items()):
        channels[f"object:{obj}"] = _hold(ot, poses, t)
    from wamctl.playback import object_features

    top, bottom = (f"object:{n}" for n in object_features.SOURCES)
    if top in channels and bottom in channels:
        channels.update(object_features.cylinder_features(channels[top], channels[bottom],
                                                          channels["tool_position"]))
        if "strain" in channels:
            channels["strain_kilocounts"] = object_features.strain_kilocounts(
                channels["strain"])
    if name is None:
        name = p.stem if index == 0 else f"{p.stem}#{index}"
    demo = Demonstration(t, channels, lab, name=name, meta={
        "path": str(p), "metadata": rec.metadata, "t_start": t0, "t_stop": t1,
        "complete": t1 is not None, "truncated": rec.truncated,
    })
    return demo

"""Robot-agnostic demonstration data model and movement-primitive library.

A :class:`Demonstration` is a time series with named channels and one MP label per sample::

    time      (n,)                 seconds (or sample index where the source gives no clock)
    channels  name -> (n, d)       e.g. "joint_angles" (n, 7), "tool_position" (n, 3),
                                   "tool_orientation" (n, 4), "hand" (n, 4), "strain" (n, 3),
                                   "object_pose" (n, 7) ... task-state and feature channels alike
    labels    (n,)                 the active MP at every sample (int or str)

Runs of equal labels are the MP *activations* (:meth:`Demonstration.segments`); the first
sample of every activation but the first is a *transition point*
(:meth:`Demonstration.transition_points`). Nothing here knows a robot or a bus: the robot side
(a WAM recording) fills the arrays, e.g. with :meth:`Demonstration.from_arrays`.

A :class:`MovementPrimitive` says which task-space channel columns the MP acts on (its goal is
learned on exactly these, in their reference frame) and which feature channels belong to it; a
:class:`MPLibrary` maps MP label -> primitive.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import DemonstrationError, LearningTypeError

__all__ = [
    "ChannelSelection",
    "Demonstration",
    "MPLibrary",
    "MovementPrimitive",
    "Segment",
]

Label = int | str
#: ``(channel name, column indices or None for all columns)``
ChannelSelection = tuple[str, tuple[int, ...] | None]


def _check_label(x, where: str) -> Label:
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, bool) or not isinstance(x, int | str):
        raise DemonstrationError(f"{where}: MP label {x!r} must be an int or a str")
    return x


@dataclass(frozen=True)
class Segment:
    """One activation of an MP: samples ``start <= i < stop`` of a demonstration."""

    label: Label
    start: int
    stop: int

    def __len__(self) -> int:
        return self.stop - self.start

    @property
    def slice(self) -> slice:
        return slice(self.start, self.stop)


class Demonstration:
    """One recorded demonstration (time stamps, named channels, per-sample MP labels).

    Parameters
    ----------
    time : array_like, shape (n_samples,)
        Strictly increasing time stamps.
    channels : mapping str -> array_like, each shape (n_samples, n_dims) or (n_samples,)
        Task-state and feature channels (1-D arrays become one column).
    labels : array_like, shape (n_samples,)
        The MP active at every sample (ints or strs).
    name : str, optional
    meta : dict, optional
        Free-form description (source, robot, units); not used by the learning.
    """

    def __init__(
        self,
        time,
        channels: Mapping[str, Any],
        labels,
        name: str = "",
        meta: Mapping[str, Any] | None = None,
    ) -> None:
        t = np.array(time, dtype=float)  # own copy: it is made read-only below
        if t.ndim != 1 or t.size == 0:
            raise DemonstrationError(f"time must be a non-empty 1-D array; got shape {t.shape}")
        if not np.all(np.isfinite(t)):
            raise DemonstrationError("time contains NaN or infinite values")
        if t.size > 1 and np.any(np.diff(t) <= 0):
            k = int(np.argmax(np.diff(t) <= 0))
            raise DemonstrationError(f"time is not strictly increasing at sample {k + 1}")
        n = t.size
        if not isinstance(channels, Mapping):
            raise LearningTypeError(
                f"channels must be a mapping name -> array, got {type(channels).__name__}"
            )
        chans: dict[str, np.ndarray] = {}
        for key, v in channels.items():
            if not isinstance(key, str) or not key:
                raise DemonstrationError(f"channel name {key!r} must be a non-empty str")
            try:
                a = np.asarray(v, dtype=float)
            except (TypeError, ValueError) as exc:
                raise DemonstrationError(f"channel {key!r} is not numeric") from exc
            if a.ndim == 1:
                a = a[:, None]
            if a.ndim != 2 or a.shape[0] != n:
                raise DemonstrationError(
                    f"channel {key!r} must have shape ({n}, n_dims) to match time; got {a.shape}"
                )
            if not np.all(np.isfinite(a)):
                raise DemonstrationError(f"channel {key!r} contains NaN or infinite values")
            a = np.array(a, order="C")  # own copy: made read-only
            a.setflags(write=False)
            chans[key] = a
        lab = np.asarray(labels)
        if lab.ndim != 1 or lab.shape[0] != n:
            raise DemonstrationError(
                f"labels must have shape ({n},) to match time; got {lab.shape}"
            )
        if lab.dtype.kind not in "iuU" and lab.dtype != object:
            raise DemonstrationError(
                f"labels must be ints or strs (dtype {lab.dtype} is not allowed)"
            )
        if lab.dtype == object:
            for k in np.flatnonzero(np.r_[True, lab[1:] != lab[:-1]]):
                _check_label(lab[k], f"labels[{k}]")
        lab = lab.copy()
        lab.setflags(write=False)
        t.setflags(write=False)
        self.time = t
        self.channels: Mapping[str, np.ndarray] = chans
        self.labels = lab
        self.name = str(name)
        self.meta = dict(meta or {})
        starts = np.flatnonzero(np.r_[True, lab[1:] != lab[:-1]])
        self._starts = starts
        self._stops = np.r_[starts[1:], n]

    @classmethod
    def from_arrays(cls, time, labels, name: str = "", **channels) -> Demonstration:
        """Convenience: ``Demonstration.from_arrays(t, labels, joint_angles=q, tool_pose=x)``."""
        return cls(time, channels, labels, name=name)

    # ------------------------------------------------------------------ shape

    @property
    def n_samples(self) -> int:
        return int(self.time.size)

    def __len__(self) -> int:
        return self.n_samples

    def __repr__(self) -> str:
        ch = ", ".join(f"{k}{tuple(v.shape)}" for k, v in self.channels.items())
        return (
            f"Demonstration(name={self.name!r}, n_samples={self.n_samples}, "
            f"activations={len(self._starts)}, channels=[{ch}])"
        )

    # ------------------------------------------------------------------ segmentation

    def segments(self) -> list[Segment]:
        """MP activations in order (runs of equal labels)."""
        return [
            Segment(_check_label(self.labels[a], f"labels[{a}]"), int(a), int(b))
            for a, b in zip(self._starts, self._stops, strict=True)
        ]

    def label_sequence(self) -> list[Label]:
        """MP label of every activation, one per activation."""
        return [_check_label(self.labels[a], f"labels[{a}]") for a in self._starts]

    def transition_points(self) -> np.ndarray:
        """Sample index at which activations ``1 .. n_activations-1`` start, shape (n-1,)."""
        return self._starts[1:].copy()

    # ------------------------------------------------------------------ channels

    def channel(self, name: str) -> np.ndarray:
        """The channel's samples, shape (n_samples, n_dims) (read-only)."""
        try:
            return self.channels[name]
        except KeyError:
            raise DemonstrationError(
                f"demonstration {self.name!r} has no channel {name!r}; "
                f"it has {sorted(self.channels)}"
            ) from None

    def select(self, selection: Iterable[ChannelSelection]) -> np.ndarray:
        """Concatenate selected channel columns, shape (n_samples, n_selected)."""
        parts = []
        for ch, dims in selection:
            a = self.channel(ch)
            if dims is not None:
                if any(d < 0 or d >= a.shape[1] for d in dims):
                    raise DemonstrationError(
                        f"channel {ch!r} has {a.shape[1]} columns; selected {list(dims)}"
                    )
                a = a[:, list(dims)]
            parts.append(a)
        if not parts:
            return np.zeros((self.n_samples, 0))
        return np.concatenate(parts, axis=1)

    def slice(self, start: int, stop: int) -> Demonstration:
        """A new demonstration with samples ``start <= i < stop``."""
        return Demonstration(
            self.time[start:stop],
            {k: v[start:stop] for k, v in self.channels.items()},
            self.labels[start:stop],
            name=self.name,
            meta=self.meta,
        )


# --------------------------------------------------------------------------- MP library


def _selection(x, what: str) -> tuple[ChannelSelection, ...]:
    """Normalise "ch" | ["ch", ...] | {"ch": dims} | [("ch", dims), ...] to a tuple."""
    if x is None:
        return ()
    if isinstance(x, str):
        return ((x, None),)
    if isinstance(x, Mapping):
        items = list(x.items())
    else:
        items = []
        for it in x:
            if isinstance(it, str):
                items.append((it, None))
            elif isinstance(it, tuple | list) and len(it) == 2 and isinstance(it[0], str):
                items.append((it[0], it[1]))
            else:
                raise DemonstrationError(
                    f"{what}: entry {it!r} must be a channel name or (channel, dims)"
                )
    out = []
    for ch, dims in items:
        if not isinstance(ch, str) or not ch:
            raise DemonstrationError(f"{what}: channel name {ch!r} must be a non-empty str")
        if dims is not None:
            if isinstance(dims, int | np.integer):
                dims = (int(dims),)
            try:
                dims = tuple(int(d) for d in dims)
            except TypeError as exc:
                raise DemonstrationError(f"{what}: dims of {ch!r} must be ints") from exc
            if len(dims) == 0 or len(set(dims)) != len(dims):
                raise DemonstrationError(f"{what}: dims of {ch!r} must be distinct and non-empty")
        out.append((ch, dims))
    return tuple(out)


@dataclass(frozen=True)
class MovementPrimitive:
    """What is known about an MP before learning (everything but its goal).

    Parameters
    ----------
    label : int or str
    task : str, list or mapping
        Task-space channels the MP controls, as a channel name, a list of names or
        ``(name, dims)`` pairs, or a mapping name -> dims (``None`` = all columns). The goal is
        learned on these columns, concatenated in order.
    features : same forms as ``task``, optional
        Extra feature channels that belong to this MP (used by the classifiers of the nodes that
        involve it, besides its goal-distance feature).
    frame : str, optional
        Name of the reference frame of ``task`` (documentation; the learning does not transform).
    goal_distance : bool, default True
        Whether the MP contributes a goal-distance feature (eqs. 12, 13).
    description : str, optional
    """

    label: Label
    task: Any = ()
    features: Any = ()
    frame: str | None = None
    goal_distance: bool = True
    description: str = ""
    task_channels: tuple[ChannelSelection, ...] = field(init=False, repr=False)
    feature_channels: tuple[ChannelSelection, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        _check_label(self.label, "MovementPrimitive.label")
        object.__setattr__(self, "task_channels", _selection(self.task, f"MP {self.label!r} task"))
        object.__setattr__(
            self, "feature_channels", _selection(self.features, f"MP {self.label!r} features")
        )
        if not self.task_channels and self.goal_distance:
            raise DemonstrationError(
                f"MP {self.label!r} has no task channels, so neither a goal nor a goal-distance "
                "feature can be learned (set goal_distance=False for a feature-only MP)"
            )

    def task_state(self, demo: Demonstration) -> np.ndarray:
        """The MP's task state in ``demo``, shape (n_samples, n_task_dims)."""
        return demo.select(self.task_channels)

    def feature_state(self, demo: Demonstration) -> np.ndarray:
        """The MP's extra feature channels in ``demo``, shape (n_samples, n_feature_dims)."""
        return demo.select(self.feature_channels)

    def to_dict(self) -> dict:
        return {
            "label": self.label,
            "task": [[c, None if d is None else list(d)] for c, d in self.task_channels],
            "features": [[c, None if d is None else list(d)] for c, d in self.feature_channels],
            "frame": self.frame,
            "goal_distance": self.goal_distance,
            "description": self.description,
        }

    @classmethod
    def from_dict(cls, d: Mapping) -> MovementPrimitive:
        try:
            return cls(
                label=d["label"],
                task=[(c, dims) for c, dims in d["task"]],
                features=[(c, dims) for c, dims in d["features"]],
                frame=d.get("frame"),
                goal_distance=bool(d.get("goal_distance", True)),
                description=str(d.get("description", "")),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise DemonstrationError(f"malformed movement-primitive description: {exc}") from exc


class MPLibrary(Mapping):
    """The predefined library of MPs, a mapping MP label -> :class:`MovementPrimitive`.

    Parameters
    ----------
    primitives : iterable of MovementPrimitive
        Labels must be unique.
    """

    def __init__(self, primitives: Iterable[MovementPrimitive]) -> None:
        self._mps: dict[Label, MovementPrimitive] = {}
        for p in primitives:
            if not isinstance(p, MovementPrimitive):
                raise LearningTypeError(
                    f"MPLibrary takes MovementPrimitive objects, got {type(p).__name__}"
                )
            if p.label in self._mps:
                raise DemonstrationError(f"MP label {p.label!r} appears twice in the library")
            self._mps[p.label] = p
        if not self._mps:
            raise DemonstrationError("the MP library is empty")

    @classmethod
    def uniform(cls, labels: Iterable[Label], task, features=()) -> MPLibrary:
        """Every MP acts on the same task channels (a common case for tool-position MPs)."""
        return cls(MovementPrimitive(lab, task=task, features=features) for lab in labels)

    def __getitem__(self, label: Hashable) -> MovementPrimitive:
        try:
            return self._mps[label]
        except KeyError:
            raise DemonstrationError(
                f"MP {label!r} is not in the library (labels: {list(self._mps)})"
            ) from None

    def __contains__(self, label: object) -> bool:
        return label in self._mps

    def __iter__(self) -> Iterator[Label]:
        return iter(self._mps)

    def __len__(self) -> int:
        return len(self._mps)

    @property
    def labels(self) -> list[Label]:
        return list(self._mps)

    def to_dict(self) -> dict:
        return {"primitives": [p.to_dict() for p in self._mps.values()]}

    @classmethod
    def from_dict(cls, d: Mapping) -> MPLibrary:
        try:
            prims = d["primitives"]
        except (KeyError, TypeError) as exc:
            raise DemonstrationError("malformed MP library description") from exc
        return cls(MovementPrimitive.from_dict(p) for p in prims)

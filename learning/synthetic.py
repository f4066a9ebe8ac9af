"""Synthetic demonstrations from linear-attractor MPs (for tests, benchmarks and examples).

Every MP is a first-order linear attractor in task space,
``s_{i+1} = s_i + dt * k * (g - s_i)``, switched away from when a noisy fraction of its way
has been covered (the paper's simulated experiment: thresholds with Gaussian noise redrawn at
every activation). Observation noise ``N(0, noise^2)`` is added to the recorded states.
All randomness comes from the ``rng`` argument (a seeded ``numpy.random.Generator``).
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence

import numpy as np

from .demonstration import Demonstration, MovementPrimitive, MPLibrary
from .errors import LearningValueError

__all__ = ["attractor_segment", "attractor_segments", "position_library", "sequence_demonstration"]


def attractor_segment(
    start,
    goal,
    fraction: float,
    rng: np.random.Generator,
    gain: float = 3.0,
    dt: float = 0.01,
    noise: float = 0.0,
    min_samples: int = 5,
) -> np.ndarray:
    """One activation of a first-order attractor from ``start`` towards ``goal``.

    The segment ends (the MP is switched away) at the first sample at which
    ``|s - start| >= fraction |goal - start|`` (Euclidean).

    Returns
    -------
    ndarray, shape (n_samples, n_dims)
        Recorded states (with observation noise).
    """
    start = np.asarray(start, dtype=float).ravel()
    goal = np.asarray(goal, dtype=float).ravel()
    if not 0 < fraction < 1:
        raise LearningValueError(f"fraction must be in (0, 1), got {fraction}")
    # closed form of the discrete attractor: s_i = g + (s_0 - g) (1 - dt k)^i
    r = 1.0 - dt * gain
    n = max(min_samples, int(np.ceil(np.log(1.0 - fraction) / np.log(r))) + 1)
    i = np.arange(n)[:, None]
    s = goal + (start - goal) * r**i
    if noise > 0:
        s = s + rng.normal(0.0, noise, s.shape)
    return s


def attractor_segments(
    goal,
    n_segments: int,
    rng: np.random.Generator,
    spread: float = 1.0,
    fractions=(0.5, 0.95),
    noise: float = 0.0,
    gain: float = 3.0,
    dt: float = 0.01,
) -> list[np.ndarray]:
    """Segments from random starts around ``goal`` (uniform in a cube of half-width
    ``spread``), each switched away at a fraction drawn uniformly from ``fractions``."""
    goal = np.asarray(goal, dtype=float).ravel()
    out = []
    for _ in range(n_segments):
        start = goal + rng.uniform(-spread, spread, goal.size)
        f = rng.uniform(*fractions)
        out.append(attractor_segment(start, goal, f, rng, gain, dt, noise))
    return out


def sequence_demonstration(
    labels: Sequence[Hashable],
    goals: Mapping[Hashable, Sequence[float]],
    rng: np.random.Generator,
    start=None,
    fractions=(0.85, 0.97),
    gain: float = 3.0,
    rate: float = 100.0,
    noise: float = 0.0,
    goal_noise: float = 0.0,
    extra_channels: Mapping[str, object] | None = None,
    name: str = "",
) -> Demonstration:
    """A demonstration of an MP sequence; every MP drives channel ``"position"`` to its goal.

    Parameters
    ----------
    labels : sequence of labels
        One per activation.
    goals : mapping label -> goal, shape (n_dims,)
    rng : numpy.random.Generator
    start : array_like, shape (n_dims,), optional
        Initial state (default: the first goal plus a unit offset).
    fractions : (float, float)
        Range of the switching fraction (redrawn at every activation).
    gain, rate
        Attractor gain [1/s] and sampling rate [Hz].
    noise : float
        Observation noise on ``"position"``.
    goal_noise : float
        Per-demonstration perturbation of each goal, ``N(0, goal_noise^2 I)``.
    extra_channels : mapping name -> callable(label_per_sample, position) -> array, optional
    name : str

    Returns
    -------
    Demonstration
    """
    dt = 1.0 / rate
    goal_of = {
        k: np.asarray(v, dtype=float) + rng.normal(0, goal_noise, len(v))
        if goal_noise > 0
        else np.asarray(v, dtype=float)
        for k, v in goals.items()
    }
    first = goal_of[labels[0]]
    s = first + 1.0 if start is None else np.asarray(start, dtype=float)
    parts, labs = [], []
    for lab in labels:
        seg = attractor_segment(s, goal_of[lab], rng.uniform(*fractions), rng, gain, dt)
        seg = seg[1:] if parts else seg
        parts.append(seg)
        labs.append(np.full(len(seg), lab, dtype=object))
        s = seg[-1]
    pos = np.concatenate(parts)
    lab_arr = np.concatenate(labs)
    if all(isinstance(x, int | np.integer) for x in labels):
        lab_arr = lab_arr.astype(np.int64)
    elif all(isinstance(x, str) for x in labels):
        lab_arr = lab_arr.astype(str)
    channels = {"position": pos + (rng.normal(0, noise, pos.shape) if noise > 0 else 0.0)}
    for key, fn in (extra_channels or {}).items():
        channels[key] = fn(lab_arr, pos)
    t = np.arange(len(pos)) * dt
    return Demonstration(t, channels, lab_arr, name=name)


def position_library(labels: Sequence[Hashable]) -> MPLibrary:
    """An MP library whose MPs all act on channel ``"position"``."""
    return MPLibrary(MovementPrimitive(lab, task="position") for lab in labels)

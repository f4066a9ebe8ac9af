"""Features for the transition classifiers (paper §3): the goal-distance feature and its Σ.

Goal-distance feature of MP ``k`` (its "progress indicator"), eqs. (12), (13)::

    Δ = s_g^(k) - s^(k),    x^(k) = 1 - exp(-0.5 Δ^T Σ_k^{-1} Δ)

with ``Σ_k`` diagonal and positive; ``x`` lies in ``[0, 1)``: 0 at the goal, towards 1 far
from it. Here ``sigma`` always means the *diagonal of Σ* (variances, units of ``s`` squared).

Learning Σ — the reading implemented
------------------------------------
The paper: "learned from the demonstrations by minimising the variance of the feature values
while keeping their minimum near 0 and maximum near 1". Read over *all* samples, that objective
is degenerate: a step-like feature (Σ → 0, ``x = 1`` everywhere but at the goal) has almost no
variance and touches both 0 and 1. The reading implemented instead minimises the variance of
the feature at the moments that matter for switching — the **end of every activation of the
MP** (the transition point at which it is left) — while the range over all samples of its
activations is pulled to ``[0, 1]``::

    J(θ) = Var_j[x(s_end_j)] + (min_i x(s_i))**2 + (1 - max_i x(s_i))**2,   Σ = diag(exp θ)

(``i`` over the samples of the MP's activations, ``j`` over its activations). Minimised over
``θ = log diag Σ`` with L-BFGS-B (numerical gradients; at most ``max_samples`` samples, taken by
a uniform stride, so the cost is bounded), started at ``Σ_d = mean_i Δ_d**2``. Dimensions in
which the MP's samples never differ from the goal keep that start value (floored at
``1e-12`` plus a relative floor) since they cannot influence the feature.

Other features
--------------
Anything measurable can be added (positions, joint angles, strain gauges, object pose): the
only requirement is that successive MPs separate in feature space. :class:`ChannelFeature`
takes columns of a named channel as they are; :mod:`learning.skill` concatenates, per node,
the goal-distance features of the MPs involved, their own feature channels and the skill's
shared feature channels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from .errors import LearningValueError, NotFittedError

__all__ = [
    "ChannelFeature",
    "GoalDistanceFeature",
    "goal_distance",
    "learn_sigma",
    "sigma_objective",
]


def _check_states(s, n_dims: int | None = None, name: str = "s") -> np.ndarray:
    a = np.asarray(s, dtype=float)
    if a.ndim == 1:
        a = a[None, :] if n_dims is None or a.size == n_dims else a[:, None]
    if a.ndim != 2:
        raise LearningValueError(f"{name} must have shape (n_samples, n_dims); got {a.shape}")
    if n_dims is not None and a.shape[1] != n_dims:
        raise LearningValueError(f"{name} has {a.shape[1]} dimensions, expected {n_dims}")
    return a


def goal_distance(s, goal, sigma) -> np.ndarray:
    """Goal-distance feature, eqs. (12), (13).

    Parameters
    ----------
    s : array_like, shape (n_samples, n_dims) or (n_dims,)
        Task states of the MP.
    goal : array_like, shape (n_dims,)
        The MP's attractor goal ``s_g``.
    sigma : array_like, shape (n_dims,)
        Diagonal of ``Σ`` (variances), all > 0.

    Returns
    -------
    x : ndarray, shape (n_samples,)
        ``1 - exp(-0.5 Δ^T Σ^{-1} Δ)`` per sample.
    """
    goal = np.asarray(goal, dtype=float).ravel()
    sigma = np.asarray(sigma, dtype=float).ravel()
    if goal.shape != sigma.shape:
        raise LearningValueError(f"goal {goal.shape} and sigma {sigma.shape} differ in shape")
    if not np.all(sigma > 0):
        raise LearningValueError("sigma (the diagonal of Σ) must be > 0 everywhere")
    a = _check_states(s, goal.size)
    delta = goal - a
    m = np.einsum("ij,ij->i", delta * (1.0 / sigma), delta)
    return -np.expm1(-0.5 * m)


def sigma_objective(theta, deltas, end_deltas) -> float:
    """Objective ``J(θ)`` of the Σ learning (see module docstring).

    Parameters
    ----------
    theta : array_like, shape (n_dims,)
        ``log diag Σ``.
    deltas : ndarray, shape (n_samples, n_dims)
        ``s_g - s`` over the samples of the MP's activations.
    end_deltas : ndarray, shape (n_activations, n_dims)
        ``s_g - s`` at the last sample of every activation.

    Returns
    -------
    float
    """
    inv = np.exp(-np.asarray(theta, dtype=float))
    x = -np.expm1(-0.5 * (deltas * deltas) @ inv)
    xe = -np.expm1(-0.5 * (end_deltas * end_deltas) @ inv)
    return float(np.var(xe) + x.min() ** 2 + (1.0 - x.max()) ** 2)


def learn_sigma(segments, goal, max_samples: int = 2000) -> np.ndarray:
    """Learn the diagonal of ``Σ`` of one MP's goal-distance feature (see module docstring).

    Parameters
    ----------
    segments : sequence of array_like, each shape (n_samples_j, n_dims)
        The MP's task states during each of its activations.
    goal : array_like, shape (n_dims,)
        The MP's learned goal.
    max_samples : int, default 2000
        At most this many samples (uniform stride over all activations) enter the objective.

    Returns
    -------
    sigma : ndarray, shape (n_dims,)
        Diagonal of ``Σ``, all > 0.
    """
    goal = np.asarray(goal, dtype=float).ravel()
    if len(segments) == 0:
        raise LearningValueError("segments is empty; Σ needs at least one activation")
    segs = [_check_states(s, goal.size, f"segments[{j}]") for j, s in enumerate(segments)]
    for j, s in enumerate(segs):
        if s.shape[0] == 0:
            raise LearningValueError(f"segments[{j}] is empty")
    allx = np.concatenate(segs, axis=0)
    if not np.all(np.isfinite(allx)):
        raise LearningValueError("segments contain NaN or infinite values")
    stride = max(1, int(np.ceil(allx.shape[0] / max_samples)))
    deltas = goal - allx[::stride]
    end_deltas = goal - np.array([s[-1] for s in segs])
    ms = np.mean(deltas * deltas, axis=0)
    scale = float(np.max(ms)) if np.max(ms) > 0 else 1.0
    floor = 1e-12 + 1e-12 * scale
    s0 = np.maximum(ms, floor)
    free = ms > floor
    if not np.any(free):
        return s0
    theta0 = np.log(s0)

    def f(th_free):
        th = theta0.copy()
        th[free] = th_free
        return sigma_objective(th, deltas, end_deltas)

    # each dimension's variance is bounded by the largest squared deviation the MP showed in
    # it: beyond that the dimension would only stop counting (the objective is flat there, so
    # L-BFGS-B may wander off to σ → ∞ and the feature go blind along a moving dimension)
    top = np.log(np.maximum(np.max(deltas * deltas, axis=0), floor))
    res = minimize(
        f,
        theta0[free],
        method="L-BFGS-B",
        bounds=[(t - 25.0, max(t, u)) for t, u in zip(theta0[free], top[free], strict=True)],
        options={"maxiter": 200},
    )
    theta = theta0.copy()
    if np.all(np.isfinite(res.x)) and res.fun <= f(theta0[free]):
        theta[free] = res.x
    return np.exp(theta)


class GoalDistanceFeature:
    """Goal-distance feature of one MP, with its learned Σ (eqs. 12, 13).

    Parameters
    ----------
    max_samples : int, default 2000
        See :func:`learn_sigma`.

    Attributes
    ----------
    goal_ : ndarray, shape (n_dims,)
    sigma_ : ndarray, shape (n_dims,)
        Diagonal of ``Σ``.
    """

    def __init__(self, max_samples: int = 2000) -> None:
        self.max_samples = max_samples

    def fit(self, segments, goal) -> GoalDistanceFeature:
        """Learn ``Σ`` from the MP's activations and its goal. Returns ``self``."""
        self.goal_ = np.asarray(goal, dtype=float).ravel().copy()
        self.sigma_ = learn_sigma(segments, self.goal_, self.max_samples)
        return self

    def transform(self, s) -> np.ndarray:
        """Feature values, shape (n_samples,)."""
        if not hasattr(self, "sigma_"):
            raise NotFittedError("GoalDistanceFeature is not fitted; call fit first")
        return goal_distance(s, self.goal_, self.sigma_)


@dataclass(frozen=True)
class ChannelFeature:
    """A raw feature: columns of a named channel of a demonstration, used as they are.

    Parameters
    ----------
    channel : str
        Channel name (e.g. ``"strain_gauges"``, ``"object_pose"``, ``"joint_angles"``).
    dims : tuple of int or None
        Columns to take; ``None`` takes all.
    """

    channel: str
    dims: tuple[int, ...] | None = None

    def select(self, values) -> np.ndarray:
        """The selected columns, shape (n_samples, n_selected)."""
        a = np.asarray(values, dtype=float)
        if a.ndim == 1:
            a = a[:, None]
        if self.dims is None:
            return a
        return a[:, list(self.dims)]

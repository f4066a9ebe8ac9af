"""Attractor-goal learning (paper §2, eqs. 1-10), its baselines, and an attractor-fit extension.

For one movement primitive (MP) and one task-space dimension, the M segments in which the MP
was active are each summarised by a weighted line fit in velocity-normalised time; the goal is
the point that conflicts least with the direction in which every segment was heading.

Pipeline for one dimension::

    segment j ──normalized_time (1)──► t ──fit_line (3)──► (a_j, b_j) ──► u_j = a_j t_N + b_j
    {(a_j, u_j)} ──goal_from_predictions (5)-(10)──► s_g

Readings chosen where the paper is not exact
--------------------------------------------
* Eq. (1) is implemented *as written* by default, with the squared difference
  ``t_i = t_{i-1} + (s_i - s_{i-1})**2`` (not the absolute difference, which would be
  arc length). Consequence: ``ds/dt = 1/|Δs|`` grows as the motion slows down, so on a
  decelerating approach ``s(t)`` is convex and the weighted line's end prediction ``u`` lags
  behind the last sample in the direction of motion. On smooth, noise-free data (the LASA
  handwriting set) this lag is large; with ``time_exponent=1`` (arc length, which may be the
  intended "velocity normalisation") a monotone segment is exactly linear in ``t`` and
  ``u`` is its last sample. Both are available; the default follows the paper's text.
* A segment whose normalised time does not advance (a constant segment, ``t_N == t_1``) has no
  defined slope; it gets ``a = 0`` and ``b`` = the weighted mean of its samples, so it pulls the
  goal to its value from both sides (eq. 5, ``a_j = 0`` branch).
* ``a_j == 0`` is tested exactly unless ``slope_tol > 0`` is given; with ``slope_tol`` the
  test is ``|a_j| <= slope_tol``.
* Ties: the cost (7) is convex (a sum of squared hinge functions), so different minimisers
  exist only when a zero-cost region exists; that region is a single interval between two
  consecutive thresholds (``[max u_j over a_j > 0, min u_j over a_j < 0]``), and its candidate
  (centre or finite border) is returned even though its end points, reached as clipped
  candidates of the neighbouring intervals, cost zero as well. Without a zero-cost region the
  candidates are evaluated in increasing order and the first with the lowest cost is kept
  (ties are then floating-point coincidences).
* Zero-cost interval: the centre of the interval, as the paper says. If that interval is
  unbounded (every segment points the same way, the paper's Figure 9a), its *finite border* is
  taken: the farthest prediction in the direction of motion, the least extrapolation that does
  not conflict with any segment.

Baselines: :func:`goal_mean_end_points` (the naive baseline of the paper) and
:func:`goal_last_sample` (the rule of DMP libraries: the goal is the final sample of the
demonstration the primitive was imitated from).

Extension (not in the paper, clearly separate): :func:`fit_attractor_goal` fits the linear
attractor dynamics themselves, ``s(t) = g + c exp(-alpha t)`` (first order) or
``s(t) = g + (c_1 + c_2 t) exp(-omega t)`` (critically damped second order), with a shared goal
``g`` over all segments. Because the curvature of the approach reveals where it is heading, this
sees past an early switch even from a single segment, provided the MP really is a linear
attractor.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.optimize import minimize_scalar

from .errors import LearningTypeError, LearningValueError

__all__ = [
    "LineFit",
    "fit_attractor_goal",
    "fit_attractor_goals",
    "fit_line",
    "goal_from_predictions",
    "goal_last_sample",
    "goal_mean_end_points",
    "learn_goal",
    "learn_goals",
    "line_predictions",
    "normalized_time",
]


# --------------------------------------------------------------------------- validation helpers


def _as_1d(s, name: str = "segment") -> np.ndarray:
    try:
        a = np.asarray(s, dtype=float)
    except (TypeError, ValueError) as exc:
        raise LearningTypeError(
            f"{name} must be numeric array-like, got {type(s).__name__}"
        ) from exc
    if a.ndim != 1:
        raise LearningValueError(f"{name} must be 1-D, shape (n_samples,); got shape {a.shape}")
    if a.size == 0:
        raise LearningValueError(f"{name} is empty; a segment needs at least one sample")
    if not np.all(np.isfinite(a)):
        raise LearningValueError(f"{name} contains NaN or infinite values")
    return a


def _as_segments_1d(segments) -> list[np.ndarray]:
    if isinstance(segments, np.ndarray) and segments.ndim == 1 and segments.dtype != object:
        raise LearningTypeError(
            "segments must be a sequence of 1-D arrays (one per activation of the MP), "
            "not a single 1-D array; wrap it in a list"
        )
    if not isinstance(segments, Sequence | np.ndarray):
        raise LearningTypeError(
            f"segments must be a sequence of arrays, got {type(segments).__name__}"
        )
    if len(segments) == 0:
        raise LearningValueError("segments is empty; the MP needs at least one activation")
    return [_as_1d(s, f"segments[{j}]") for j, s in enumerate(segments)]


def _as_segments_2d(segments) -> list[np.ndarray]:
    if isinstance(segments, np.ndarray) and segments.dtype != object:
        raise LearningTypeError(
            "segments must be a sequence of arrays of shape (n_samples, n_dims), "
            "not a single array; wrap it in a list"
        )
    if not isinstance(segments, Sequence | np.ndarray):
        raise LearningTypeError(
            f"segments must be a sequence of arrays, got {type(segments).__name__}"
        )
    if len(segments) == 0:
        raise LearningValueError("segments is empty; the MP needs at least one activation")
    out = []
    n_dims = None
    for j, s in enumerate(segments):
        try:
            a = np.asarray(s, dtype=float)
        except (TypeError, ValueError) as exc:
            raise LearningTypeError(f"segments[{j}] must be numeric array-like") from exc
        if a.ndim == 1:
            a = a[:, None]
        if a.ndim != 2:
            raise LearningValueError(
                f"segments[{j}] must have shape (n_samples, n_dims); got shape {a.shape}"
            )
        if a.shape[0] == 0:
            raise LearningValueError(f"segments[{j}] is empty")
        if not np.all(np.isfinite(a)):
            raise LearningValueError(f"segments[{j}] contains NaN or infinite values")
        if n_dims is None:
            n_dims = a.shape[1]
        elif a.shape[1] != n_dims:
            raise LearningValueError(
                f"segments[{j}] has {a.shape[1]} dimensions, segments[0] has {n_dims}"
            )
        out.append(a)
    return out


# --------------------------------------------------------------------------- eq. (1)


def normalized_time(s, exponent: float = 2.0) -> np.ndarray:
    """Velocity-normalised time of a segment, eq. (1).

    ``t_0 = 0`` and ``t_i = t_{i-1} + (s_i - s_{i-1})**2``: time advances with the *squared*
    change of the state, as the paper writes it, so the speed of the teacher does not matter.

    Parameters
    ----------
    s : array_like, shape (n_samples,) or (n_samples, n_dims)
        The task state of one segment. A 2-D input is treated column by column (each dimension
        gets its own time axis, as in the per-dimension goal learning).

    Returns
    -------
    t : ndarray, same shape as ``s``
        Non-decreasing, ``t[0] == 0``.
    """
    a = np.asarray(s, dtype=float)
    if a.ndim not in (1, 2):
        raise LearningValueError(f"s must have shape (n,) or (n, d); got shape {a.shape}")
    if a.shape[0] == 0:
        raise LearningValueError("s is empty")
    t = np.zeros_like(a)
    if a.shape[0] > 1:
        d = np.abs(np.diff(a, axis=0))
        np.cumsum(d * d if exponent == 2.0 else d**exponent, axis=0, out=t[1:])
    return t


# --------------------------------------------------------------------------- eq. (3)


class LineFit(tuple):
    """Result of :func:`fit_line`: ``(slope, intercept)`` plus the prediction at the end.

    Attributes
    ----------
    slope : float
        ``a`` of ``f(t) = a t + b``.
    intercept : float
        ``b``.
    """

    __slots__ = ()

    def __new__(cls, slope: float, intercept: float):
        return super().__new__(cls, (float(slope), float(intercept)))

    @property
    def slope(self) -> float:
        return self[0]

    @property
    def intercept(self) -> float:
        return self[1]

    def __call__(self, t):
        return self[0] * np.asarray(t, dtype=float) + self[1]


def fit_line(t, s, power: float = 2.0) -> LineFit:
    """Weighted least-squares line ``f(t) = a t + b``, eq. (3).

    Minimises ``J(a, b) = sum_i g(i) (s_i - a t_i - b)**2`` with ``g(i) = i**power / N``,
    ``i = 1 .. N`` (the paper uses ``power = 2``: the end of the segment weighs most, because the
    start is disturbed by the previous MP's motion; higher powers are noise sensitive).

    Parameters
    ----------
    t : array_like, shape (n_samples,)
        Time axis, usually :func:`normalized_time` of ``s``.
    s : array_like, shape (n_samples,)
        Task state, one dimension.
    power : float, default 2.0
        Exponent of the weights.

    Returns
    -------
    LineFit
        ``(a, b)``. If ``t`` does not vary (a single sample, or a constant segment under eq. 1),
        the slope is undefined and ``a = 0``, ``b`` = weighted mean of ``s`` is returned.
    """
    t = _as_1d(t, "t")
    s = _as_1d(s, "s")
    if t.shape != s.shape:
        raise LearningValueError(f"t and s must have the same shape; got {t.shape} and {s.shape}")
    n = t.size
    w = np.arange(1, n + 1, dtype=float) ** float(power) / n
    sw = w.sum()
    tm = np.dot(w, t) / sw
    sm = np.dot(w, s) / sw
    if n == 1 or np.ptp(t) == 0.0:
        return LineFit(0.0, sm)
    dt = t - tm
    stt = np.dot(w, dt * dt)
    if stt <= 0.0:
        return LineFit(0.0, sm)
    a = np.dot(w, dt * (s - sm)) / stt
    return LineFit(a, sm - a * tm)


def line_predictions(
    segments, power: float = 2.0, time_exponent: float = 2.0
) -> tuple[np.ndarray, np.ndarray]:
    """Slopes and end predictions of every segment of one dimension (eqs. 1, 3, 4).

    Parameters
    ----------
    segments : sequence of array_like, each shape (n_samples_j,)
    power : float, default 2.0
        Weight exponent of eq. (3).
    time_exponent : float, default 2.0
        Exponent of eq. (1), see :func:`normalized_time`.

    Returns
    -------
    slopes : ndarray, shape (n_segments,)
        ``a_j``.
    predictions : ndarray, shape (n_segments,)
        ``u_j = f_j(t_N^(j))``, the fitted line at the segment's last (normalised) time.
    """
    segs = _as_segments_1d(segments)
    a = np.empty(len(segs))
    u = np.empty(len(segs))
    for j, s in enumerate(segs):
        t = normalized_time(s, time_exponent)
        fit = fit_line(t, s, power)
        a[j] = fit.slope
        u[j] = fit.slope * t[-1] + fit.intercept
    return a, u


# --------------------------------------------------------------------------- eqs. (5)-(10)


def _cost(c: float, a: np.ndarray, u: np.ndarray, pos: np.ndarray, neg: np.ndarray) -> float:
    d = np.abs(c - u)
    d[pos & (c >= u)] = 0.0
    d[neg & (c <= u)] = 0.0
    return float(np.dot(d, d))


def goal_from_predictions(slopes, predictions, slope_tol: float = 0.0) -> float:
    """The goal that conflicts least with every segment's expectation, eqs. (5)-(10).

    With ``d_j(s) = 0`` if (``a_j > 0`` and ``s >= u_j``) or (``a_j < 0`` and ``s <= u_j``),
    otherwise ``|s - u_j|`` (eq. 5, also for ``a_j = 0``), returns
    ``argmin_s J(s), J(s) = sum_j d_j(s)**2`` (eqs. 6, 7) by the interval search: on each
    interval between consecutive sorted thresholds ``u_j`` the set ``D`` of segments with a
    non-zero ``d_j`` is fixed; the stationary point is the mean of their ``u_j`` (eq. 9),
    clipped into the interval (eq. 10); if ``D`` is empty the interval's centre is taken, or
    for an unbounded interval its finite border (see module docstring). ``J`` is evaluated at
    every candidate and the lowest is kept (first one on ties).

    Parameters
    ----------
    slopes : array_like, shape (n_segments,)
        ``a_j``.
    predictions : array_like, shape (n_segments,)
        ``u_j``.
    slope_tol : float, default 0.0
        Slopes with ``|a_j| <= slope_tol`` count as zero.

    Returns
    -------
    float
        The goal ``s_g`` of this dimension.
    """
    a = _as_1d(slopes, "slopes")
    u = _as_1d(predictions, "predictions")
    if a.shape != u.shape:
        raise LearningValueError(
            f"slopes and predictions must have the same shape; got {a.shape} and {u.shape}"
        )
    if slope_tol < 0:
        raise LearningValueError(f"slope_tol must be >= 0, got {slope_tol}")
    pos = a > slope_tol
    neg = a < -slope_tol
    zero = ~(pos | neg)
    thr = np.unique(u)  # sorted, ties collapsed
    lows = np.concatenate(([-np.inf], thr))
    highs = np.concatenate((thr, [np.inf]))
    best_c, best_j = None, np.inf
    for lo, hi in zip(lows, highs, strict=True):
        # d_j is non-zero in the interior of [lo, hi]:
        #   a_j > 0: interior below u_j  <=> hi <= u_j
        #   a_j < 0: interior above u_j  <=> lo >= u_j
        #   a_j = 0: always (unless the interval is the point u_j itself, which cannot happen)
        active = zero | (pos & (hi <= u)) | (neg & (lo >= u))
        if np.any(active):
            c = float(np.clip(u[active].mean(), lo, hi))  # eqs. (9), (10)
        elif np.isfinite(lo) and np.isfinite(hi):
            c = 0.5 * (lo + hi)  # zero-cost interval: its centre
        elif np.isfinite(lo):
            c = float(lo)  # unbounded zero-cost region above: its finite border
        else:
            c = float(hi)  # unbounded zero-cost region below: its finite border
        if not np.any(active):
            # The zero-cost region (unique, see module docstring). Its borders also cost 0 and
            # may have been reached as clipped candidates of neighbouring intervals; the paper
            # takes the interval's centre (or finite border), so this candidate wins.
            return c
        j = _cost(c, a, u, pos, neg)
        if j < best_j:
            best_c, best_j = c, j
    assert best_c is not None
    return best_c


def learn_goal(
    segments, power: float = 2.0, slope_tol: float = 0.0, time_exponent: float = 2.0
) -> float:
    """Attractor goal of one MP in one task-space dimension (paper §2, eqs. 1-10).

    Parameters
    ----------
    segments : sequence of array_like, each shape (n_samples_j,)
        One 1-D array per activation of the MP (its samples of this dimension).
    power : float, default 2.0
        Weight exponent of eq. (3).
    slope_tol : float, default 0.0
        Slopes with ``|a_j| <= slope_tol`` count as zero in eq. (5).
    time_exponent : float, default 2.0
        Exponent of eq. (1): 2 as the paper writes it, 1 for arc length.

    Returns
    -------
    float
        The learned goal.

    Examples
    --------
    Two segments approaching 1.0 from below and above, both switched early:

    >>> import numpy as np
    >>> t = np.linspace(0, 1, 50)
    >>> up, down = 1 - 0.8 * np.exp(-2 * t), 1 + 0.5 * np.exp(-2 * t)
    >>> 0.88 < learn_goal([up, down]) < 1.07
    True
    """
    a, u = line_predictions(segments, power, time_exponent)
    return goal_from_predictions(a, u, slope_tol)


def learn_goals(
    segments, power: float = 2.0, slope_tol: float = 0.0, time_exponent: float = 2.0
) -> np.ndarray:
    """Attractor goal of one MP, every dimension learned independently.

    Parameters
    ----------
    segments : sequence of array_like, each shape (n_samples_j, n_dims)
        One array per activation of the MP.
    power, slope_tol, time_exponent
        See :func:`learn_goal`.

    Returns
    -------
    goal : ndarray, shape (n_dims,)
    """
    segs = _as_segments_2d(segments)
    n_dims = segs[0].shape[1]
    return np.array(
        [
            learn_goal([s[:, d] for s in segs], power, slope_tol, time_exponent)
            for d in range(n_dims)
        ]
    )


# --------------------------------------------------------------------------- baselines


def goal_mean_end_points(segments) -> np.ndarray:
    """Naive baseline: the mean of the segments' final samples.

    Parameters
    ----------
    segments : sequence of array_like, each shape (n_samples_j, n_dims) or (n_samples_j,)

    Returns
    -------
    goal : ndarray, shape (n_dims,)
    """
    segs = _as_segments_2d(segments)
    return np.mean([s[-1] for s in segs], axis=0)


def goal_last_sample(segments) -> np.ndarray:
    """DMP-library baseline: the final sample of the last (most recent) segment.

    A DMP imitated from one demonstration takes that demonstration's final state as its goal
    (e.g. ``movement_primitives.dmp.DMP.imitate`` sets ``goal_y = Y[-1]``).

    Parameters
    ----------
    segments : sequence of array_like, each shape (n_samples_j, n_dims) or (n_samples_j,)

    Returns
    -------
    goal : ndarray, shape (n_dims,)
    """
    segs = _as_segments_2d(segments)
    return segs[-1][-1].copy()


# --------------------------------------------------------------------------- extension


def _basis(tau: np.ndarray, rate: float, order: int) -> np.ndarray:
    e = np.exp(-rate * tau)
    if order == 1:
        return e[:, None]
    return np.column_stack((e, tau * e))


def _projected(y: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``y`` minus its least-squares projection onto the columns of ``B`` (and a constant)."""
    X = np.column_stack((np.ones(len(y)), B))
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    return y - X @ coef


def _segment_rate(tau: np.ndarray, y: np.ndarray, order: int) -> float:
    """Variable projection: the decay rate minimising the residual of ``g + B(rate) c``.

    ``y`` has shape (n,) or (n, k); with several columns the rate is shared by all of them.
    """
    span = tau[-1] - tau[0]
    lo, hi = np.log(0.05 / span), np.log(200.0 / span)
    Y = y if y.ndim == 2 else y[:, None]

    def resid(log_rate: float) -> float:
        r = _projected(Y, _basis(tau, np.exp(log_rate), order))
        return float(np.sum(r * r))

    # coarse grid, then a bounded refinement around the best grid point (deterministic)
    grid = np.linspace(lo, hi, 25)
    vals = [resid(g) for g in grid]
    k = int(np.argmin(vals))
    a, b = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    if b > a:
        res = minimize_scalar(resid, bounds=(a, b), method="bounded", options={"xatol": 1e-4})
        if res.fun <= vals[k]:
            return float(np.exp(res.x))
    return float(np.exp(grid[k]))


def fit_attractor_goal(
    segments, times=None, order: int = 1, discard_start: float = 0.0, rates=None
) -> float:
    """EXTENSION (not in the paper): goal from fitting linear-attractor dynamics, one dimension.

    Model of segment ``j`` (``tau`` = time since the segment's first kept sample)::

        order 1:  s(tau) = g + c_j exp(-alpha_j tau)
        order 2:  s(tau) = g + (c_j1 + c_j2 tau) exp(-omega_j tau)   (critically damped)

    The decay rate of each segment is found by variable projection (for a fixed rate the model
    is linear; a 1-D search over the log-rate on ``[0.05, 200] / duration``); then the shared
    goal ``g`` and all ``c_j`` are solved jointly by linear least squares. Because the
    curvature of the approach tells where it is heading, one early-switched segment suffices.

    If the model does not identify ``g`` (every segment constant, or a decay so slow that it is
    indistinguishable from a straight line), the result of :func:`learn_goal` is returned.

    Parameters
    ----------
    segments : sequence of array_like, each shape (n_samples_j,)
    times : sequence of array_like, each shape (n_samples_j,), optional
        Time stamps of each segment; default: sample index (uniform sampling).
    order : {1, 2}, default 1
    discard_start : float in [0, 0.9], default 0.0
        Fraction of each segment's samples dropped at its start (the previous MP's motion
        disturbs it).
    rates : sequence of float, optional
        Known decay rate of each segment (skips the search; used by
        :func:`fit_attractor_goals` to share one rate over all dimensions of a segment).

    Returns
    -------
    float
    """
    segs = _as_segments_1d(segments)
    if order not in (1, 2):
        raise LearningValueError(f"order must be 1 or 2, got {order!r}")
    if not 0.0 <= discard_start <= 0.9:
        raise LearningValueError(f"discard_start must be in [0, 0.9], got {discard_start}")
    if times is None:
        ts = [np.arange(len(s), dtype=float) for s in segs]
    else:
        if len(times) != len(segs):
            raise LearningValueError(f"times has {len(times)} entries but segments has {len(segs)}")
        ts = [_as_1d(t, f"times[{j}]") for j, t in enumerate(times)]
        for j, (t, s) in enumerate(zip(ts, segs, strict=True)):
            if t.shape != s.shape:
                raise LearningValueError(f"times[{j}] has shape {t.shape}, segment {s.shape}")
            if np.any(np.diff(t) <= 0):
                raise LearningValueError(f"times[{j}] is not strictly increasing")
    num = 0.0
    den = 0.0
    min_len = order + 3
    for j, (t, s) in enumerate(zip(ts, segs, strict=True)):
        k0 = int(discard_start * len(s))
        t, s = t[k0:], s[k0:]
        if len(s) < min_len or np.ptp(s) == 0.0:
            continue
        tau = t - t[0]
        # Scale-free: the rate search is on tau, the values are centred for conditioning.
        rate = _segment_rate(tau, s - s.mean(), order) if rates is None else float(rates[j])
        B = _basis(tau, rate, order)
        # Projector onto the orthogonal complement of span(B): g enters as g * 1.
        q, _ = np.linalg.qr(B)
        one = np.ones(len(s))
        p1 = one - q @ (q.T @ one)
        ps = s - q @ (q.T @ s)
        num += float(np.dot(p1, ps))
        den += float(np.dot(p1, p1))
    # The goal is identified only if the constant is far from span(B) for some segment.
    total = sum(len(s) for s in segs)
    if den <= 1e-6 * total:
        return learn_goal(segs)
    return num / den


def fit_attractor_goals(
    segments, times=None, order: int = 1, discard_start: float = 0.0, shared_rate: bool = True
) -> np.ndarray:
    """EXTENSION: :func:`fit_attractor_goal` for every dimension of one MP.

    Parameters
    ----------
    segments : sequence of array_like, each shape (n_samples_j, n_dims)
    times : sequence of array_like, each shape (n_samples_j,), optional
    order, discard_start
        See :func:`fit_attractor_goal`.
    shared_rate : bool, default True
        One decay rate per segment for all dimensions (an MP is one attractor with one gain),
        found by variable projection on all dimensions together; ``False`` searches a rate
        per dimension.

    Returns
    -------
    goal : ndarray, shape (n_dims,)
    """
    segs = _as_segments_2d(segments)
    n_dims = segs[0].shape[1]
    rates = None
    if shared_rate and n_dims > 1:
        if order not in (1, 2):
            raise LearningValueError(f"order must be 1 or 2, got {order!r}")
        if not 0.0 <= discard_start <= 0.9:
            raise LearningValueError(f"discard_start must be in [0, 0.9], got {discard_start}")
        rates = []
        for j, s in enumerate(segs):
            t = np.arange(len(s), dtype=float) if times is None else _as_1d(times[j], "times")
            k0 = int(discard_start * len(s))
            t, s = t[k0:], s[k0:]
            if len(s) < order + 3 or np.ptp(t) == 0.0:
                rates.append(1.0)  # segment is skipped by fit_attractor_goal anyway
                continue
            rates.append(_segment_rate(t - t[0], s - s.mean(axis=0), order))
    return np.array(
        [
            fit_attractor_goal([s[:, d] for s in segs], times, order, discard_start, rates)
            for d in range(n_dims)
        ]
    )

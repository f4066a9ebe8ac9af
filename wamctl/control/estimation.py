"""Joint velocity from the pucks' 22-bit motor positions.

The pucks report positions only (quantised at one encoder count, 2π/4096 motor rad, i.e.
37-105 µrad at the joints); velocity is the host's job (barrett_protocol §5.4). A plain
backward difference at 2 ms turns one count into a 0.02-0.05 rad/s velocity step, and
libbarrett low-pass filters it (ω_p = 180 rad/s). Here:

* :func:`design_velocity_filter` designs a constant-velocity (or constant-acceleration)
  Kalman filter per joint **with filterpy** — measurement noise from the quantisation
  (``R = resolution² / 12``), process noise from a white-acceleration (jerk) model
  (``filterpy.common.Q_discrete_white_noise``) — and iterates filterpy's own
  ``predict``/``update`` until the gain stops changing: that is the steady-state gain.
* :class:`SteadyStateVelocityFilter` runs that fixed gain in plain numpy in the tick (a
  filterpy ``KalmanFilter`` costs 180-390 µs per tick p99, the fixed-gain filter ~30 µs; see
  ``shared/notes/transport_and_timing.md``). It is an alpha-beta(-gamma) filter.
* :class:`FiniteDifference` and :class:`LowPassDifference` (libbarrett's way) for comparison.

What it buys (``tests/unit/test_estimation.py`` measures it: wam7w, 500 Hz, a 0.5 Hz /
0.5 rad sine quantised at one encoder count; "noise" = RMS error left after removing the
best-fit delay, "lag" = that delay):

=====================  ==================  ==================
estimator              J1 (36.5 µrad/cnt)  J7 (103 µrad/cnt)
=====================  ==================  ==================
finite difference      7.2 mrad/s, 1.0 ms  (spikes of one count per tick: 18 / 51 mrad/s)
KF, σ_a = 2 rad/s²     2.5 mrad/s, 2.5 ms  3.2 mrad/s, 4.5 ms
libbarrett LP 180      1.2 mrad/s, 6.5 ms  3.2 mrad/s, 6.5 ms
=====================  ==================  ==================

So against a plain difference: ~3x less noise for 1.5 ms more lag; against libbarrett's
fixed low-pass: much less lag at equal noise on the coarse joints, because the gain follows
each joint's resolution (``R``) instead of one cut-off for all. At rest a quantised reading is
constant and every estimator reads exactly 0. ``accel_std`` is the knob: lower smooths more
and lags more (σ_a = 1: 1.7 mrad/s, 3.5 ms on J1).

Every estimator has the same interface: ``reset(q0)``, ``update(q) -> (position, velocity)``
(views of preallocated arrays, shape (n,)), and attributes ``position``, ``velocity``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wamctl.errors import ConfigurationError

__all__ = [
    "FiniteDifference",
    "LowPassDifference",
    "SteadyStateVelocityFilter",
    "VelocityFilterDesign",
    "design_velocity_filter",
    "joint_resolution",
]


def joint_resolution(j2mp: np.ndarray, cts: np.ndarray | float = 4096) -> np.ndarray:
    """Joint-side standard resolution of one encoder count per motor.

    Parameters
    ----------
    j2mp : array, shape (n, n)
        Joint → motor position matrix.
    cts : array, shape (n,) or float
        Encoder counts per motor revolution.

    Returns
    -------
    ndarray, shape (n,)
        ``sqrt(sum_j (m2jp[i, j] * 2π / cts_j)²)`` rad: joint ``i`` moves this much (RMS
        over its motors) per count, so its quantisation variance is ``resolution² / 12``.
    """
    j2mp = np.asarray(j2mp, dtype=float)
    n = j2mp.shape[0]
    rpc = 2 * np.pi / np.broadcast_to(np.asarray(cts, dtype=float), (n,))
    p2jp = np.linalg.inv(j2mp) * rpc[None, :]
    return np.sqrt((p2jp**2).sum(axis=1))


@dataclass(frozen=True)
class VelocityFilterDesign:
    """A steady-state Kalman filter for ``n`` independent joints.

    Attributes
    ----------
    model : str
        ``"cv"`` (state position, velocity) or ``"ca"`` (+ acceleration).
    period : float
        Sample period (s).
    F : ndarray, shape (k, k)
        State transition.
    K : ndarray, shape (n, k)
        Steady-state Kalman gain per joint.
    P : ndarray, shape (n, k, k)
        Steady-state posterior covariance per joint.
    R : ndarray, shape (n,)
        Measurement variance per joint (rad²).
    iterations : ndarray of int, shape (n,)
        filterpy predict/update cycles until the gain converged.
    """

    model: str
    period: float
    F: np.ndarray
    K: np.ndarray
    P: np.ndarray
    R: np.ndarray
    iterations: np.ndarray

    @property
    def n(self) -> int:
        return int(self.K.shape[0])

    @property
    def dim(self) -> int:
        return int(self.K.shape[1])


def design_velocity_filter(
    period: float,
    resolution: np.ndarray | float,
    *,
    model: str = "cv",
    accel_std: float | np.ndarray = 2.0,
    jerk_std: float | np.ndarray = 1000.0,
    n_joints: int | None = None,
    tol: float = 1e-12,
    max_iter: int = 100_000,
) -> VelocityFilterDesign:
    """Design the per-joint Kalman filter with filterpy and return its steady-state gain.

    Parameters
    ----------
    period : float
        Sample period (s), e.g. 0.002.
    resolution : array, shape (n,) or float
        Joint rad per encoder count (:func:`joint_resolution`); ``R = resolution² / 12``.
    model : {"cv", "ca"}
        Constant velocity (white acceleration, variance ``accel_std²``) or constant
        acceleration (white jerk, variance ``jerk_std²``).
    accel_std, jerk_std : float or array, shape (n,)
        Process noise (rad/s², rad/s³). Larger follows faster and smooths less; the default
        σ_a = 2 rad/s² suits hand-guided and attractor motions of the WAM.
    n_joints : int, optional
        Number of joints when ``resolution`` is a scalar (default 7).
    tol : float
        Convergence tolerance on the gain (max abs change per iteration).
    max_iter : int
        Iteration limit.

    Returns
    -------
    VelocityFilterDesign

    Raises
    ------
    ConfigurationError
        Bad period, model or resolution, or the gain did not converge.
    """
    from filterpy.common import Q_discrete_white_noise
    from filterpy.kalman import KalmanFilter

    if not period > 0:
        raise ConfigurationError(f"period must be positive, got {period!r}")
    if model not in ("cv", "ca"):
        raise ConfigurationError(f"model must be 'cv' or 'ca', got {model!r}")
    res = np.atleast_1d(np.asarray(resolution, dtype=float))
    if res.size == 1:
        res = np.full(n_joints or 7, float(res[0]))
    if np.any(~np.isfinite(res)) or np.any(res <= 0):
        raise ConfigurationError("resolution must be positive and finite")
    n = res.size
    dt = float(period)
    k = 2 if model == "cv" else 3
    if k == 2:
        F = np.array([[1.0, dt], [0.0, 1.0]])
        var = np.broadcast_to(np.asarray(accel_std, dtype=float) ** 2, (n,))
    else:
        F = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
        var = np.broadcast_to(np.asarray(jerk_std, dtype=float) ** 2, (n,))
    H = np.zeros((1, k))
    H[0, 0] = 1.0
    K = np.zeros((n, k))
    P = np.zeros((n, k, k))
    R = res**2 / 12.0
    iters = np.zeros(n, dtype=int)
    for j in range(n):
        kf = KalmanFilter(dim_x=k, dim_z=1)
        kf.F = F.copy()
        kf.H = H.copy()
        kf.R = np.array([[R[j]]])
        kf.Q = Q_discrete_white_noise(dim=k, dt=dt, var=float(var[j]))
        kf.P = np.eye(k) * 1.0
        kf.x = np.zeros((k, 1))
        last = np.full(k, np.inf)
        for it in range(1, max_iter + 1):
            kf.predict()
            kf.update(np.array([[0.0]]))  # the gain does not depend on the data
            gain = kf.K[:, 0].copy()
            if np.max(np.abs(gain - last)) < tol * max(1.0, np.max(np.abs(gain))):
                break
            last = gain
        else:
            raise ConfigurationError(
                f"Kalman gain of joint {j} did not converge in {max_iter} steps")
        K[j] = gain
        P[j] = kf.P
        iters[j] = it
    for a in (F, K, P, R, iters):
        a.flags.writeable = False
    return VelocityFilterDesign(model=model, period=dt, F=F, K=K, P=P, R=R, iterations=iters)


class SteadyStateVelocityFilter:
    """Fixed-gain (steady-state Kalman) filter in numpy; no allocation per update.

    Parameters
    ----------
    design : VelocityFilterDesign
        From :func:`design_velocity_filter`.

    Attributes
    ----------
    x : ndarray, shape (n, k)
        Filter state per joint (position, velocity[, acceleration]).
    position, velocity : ndarray, shape (n,)
        Views into ``x``.
    """

    def __init__(self, design: VelocityFilterDesign) -> None:
        self.design = design
        n, k = design.n, design.dim
        self.n = n
        self._FT = np.ascontiguousarray(design.F.T)
        self._K = np.ascontiguousarray(design.K)
        self.x = np.zeros((n, k))
        self._xp = np.zeros((n, k))
        self._r = np.zeros((n, 1))
        self._corr = np.zeros((n, k))
        self.position = self.x[:, 0]
        self.velocity = self.x[:, 1]

    @classmethod
    def for_arm(cls, period: float, j2mp: np.ndarray, cts: np.ndarray | float = 4096,
                **design_kw: object) -> SteadyStateVelocityFilter:
        """Design from the arm's transmission (``j2mp``, CTS) and build the filter."""
        return cls(design_velocity_filter(period, joint_resolution(j2mp, cts), **design_kw))

    def reset(self, q0: np.ndarray) -> None:
        """Start at rest at ``q0``, shape (n,)."""
        self.x[:] = 0.0
        self.x[:, 0] = q0

    def update(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One predict + fixed-gain correct with measured positions ``q``, shape (n,)."""
        np.matmul(self.x, self._FT, out=self._xp)
        np.subtract(q, self._xp[:, 0], out=self._r[:, 0])
        np.multiply(self._K, self._r, out=self._corr)
        np.add(self._xp, self._corr, out=self.x)
        return self.position, self.velocity


class FiniteDifference:
    """Backward difference ``(q_k - q_{k-1}) / period``.

    Parameters
    ----------
    n : int
        Number of joints.
    period : float
        Sample period (s).
    """

    def __init__(self, n: int, period: float) -> None:
        self.n = int(n)
        self.period = float(period)
        self.position = np.zeros(self.n)
        self.velocity = np.zeros(self.n)

    def reset(self, q0: np.ndarray) -> None:
        self.position[:] = q0
        self.velocity[:] = 0.0

    def update(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        np.subtract(q, self.position, out=self.velocity)
        self.velocity *= 1.0 / self.period
        self.position[:] = q
        return self.position, self.velocity


class LowPassDifference(FiniteDifference):
    """libbarrett's estimator: backward difference, then ``ω_p / (s + ω_p)`` (Tustin).

    Parameters
    ----------
    n : int
        Number of joints.
    period : float
        Sample period (s).
    omega_p : float
        Cut-off (rad/s); wam7w uses 180 on every joint.
    """

    def __init__(self, n: int, period: float, omega_p: float = 180.0) -> None:
        super().__init__(n, period)
        w = float(omega_p) * self.period
        self._a = (2.0 - w) / (2.0 + w)  # y_k = a y_{k-1} + b (u_k + u_{k-1})
        self._b = w / (2.0 + w)
        self._u_prev = np.zeros(self.n)
        self._u = np.zeros(self.n)

    def reset(self, q0: np.ndarray) -> None:
        super().reset(q0)
        self._u_prev[:] = 0.0

    def update(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        np.subtract(q, self.position, out=self._u)
        self._u *= 1.0 / self.period
        self.position[:] = q
        self.velocity *= self._a
        self._u_prev += self._u
        self._u_prev *= self._b
        self.velocity += self._u_prev
        self._u_prev[:] = self._u
        return self.position, self.velocity

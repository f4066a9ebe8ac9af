"""Velocity estimation: filterpy design, fixed-gain numpy filter, comparison with differences."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from wamctl.control.estimation import (
    FiniteDifference,
    LowPassDifference,
    SteadyStateVelocityFilter,
    design_velocity_filter,
    joint_resolution,
)
from wamctl.errors import ConfigurationError
from wamctl.models import config as C

DT = 0.002
RES = joint_resolution(C.J2MP_WAM7W, 4096)


def _run(est, q):
    est.reset(q[0])
    out = np.zeros_like(q)
    for k in range(1, len(q)):
        _, v = est.update(q[k])
        out[k] = v
    return out


def _noise_and_lag(v, v_true, t, joint, max_lag=0.015):
    """Best-fit delay of the estimate and the RMS error left after removing it."""
    sl = slice(500, None)
    lags = np.arange(0.0, max_lag, DT / 8)
    errs = [np.sqrt(np.mean((v[sl, joint] - np.interp(t[sl] - lag, t, v_true[:, joint])) ** 2)) for lag in lags]
    i = int(np.argmin(errs))
    return errs[i], lags[i]


@pytest.fixture(scope="module")
def sine():
    """0.5 Hz, 0.5 rad sine on every joint, quantised at one encoder count (seeded offsets)."""
    t = np.arange(0.0, 6.0, DT)
    q = 0.5 * np.sin(2 * np.pi * 0.5 * t)[:, None] * np.ones(7)
    v = 0.5 * 2 * np.pi * 0.5 * np.cos(2 * np.pi * 0.5 * t)[:, None] * np.ones(7)
    off = np.random.default_rng(0).uniform(0, 1, 7)
    qm = np.floor(q / RES + off) * RES
    return t, qm, v


def test_joint_resolution_wam7w():
    # J1: 2π/4096 / 42 motor rad per joint rad
    assert RES[0] == pytest.approx(2 * np.pi / 4096 / 42.0, rel=1e-3)
    assert RES.shape == (7,) and np.all(RES > 0)


def test_design_converges_to_the_riccati_solution():
    d = design_velocity_filter(DT, RES, accel_std=2.0)
    assert d.K.shape == (7, 2) and d.P.shape == (7, 2, 2) and np.all(d.iterations > 1)
    F = d.F
    H = np.array([[1.0, 0.0]])
    from filterpy.common import Q_discrete_white_noise

    for j in (0, 6):
        Q = Q_discrete_white_noise(2, DT, 4.0)
        # predicted covariance from the discrete algebraic Riccati equation (dual form)
        Pp = scipy.linalg.solve_discrete_are(F.T, H.T, Q, np.array([[d.R[j]]]))
        K = Pp @ H.T / (H @ Pp @ H.T + d.R[j])
        np.testing.assert_allclose(d.K[j], K[:, 0], rtol=1e-6)
    assert not d.K.flags.writeable


def test_constant_acceleration_design():
    d = design_velocity_filter(DT, RES, model="ca", jerk_std=300.0)
    assert d.K.shape == (7, 3)
    f = SteadyStateVelocityFilter(d)
    f.reset(np.zeros(7))
    for k in range(1, 2000):  # a ramp is followed without error
        q, v = f.update(np.full(7, 0.1 * k * DT))
    np.testing.assert_allclose(v, 0.1, atol=1e-6)


def test_bad_designs():
    with pytest.raises(ConfigurationError):
        design_velocity_filter(0.0, RES)
    with pytest.raises(ConfigurationError):
        design_velocity_filter(DT, RES, model="cj")
    with pytest.raises(ConfigurationError):
        design_velocity_filter(DT, -RES)
    assert design_velocity_filter(DT, 1e-4, n_joints=4).n == 4


def test_fixed_gain_filter_equals_filterpy_in_steady_state(sine):
    from filterpy.common import Q_discrete_white_noise
    from filterpy.kalman import KalmanFilter

    _, qm, _ = sine
    d = design_velocity_filter(DT, RES, accel_std=2.0)
    fast = SteadyStateVelocityFilter(d)
    out = _run(fast, qm[:600])
    j = 3
    kf = KalmanFilter(dim_x=2, dim_z=1)
    kf.F = d.F.copy()
    kf.H = np.array([[1.0, 0.0]])
    kf.R = np.array([[d.R[j]]])
    kf.Q = Q_discrete_white_noise(2, DT, 4.0)
    kf.P = d.P[j].copy()  # start in steady state: filterpy then uses the same gain
    kf.x = np.array([[qm[0, j]], [0.0]])
    ref = np.zeros(600)
    for k in range(1, 600):
        kf.predict()
        kf.update(np.array([[qm[k, j]]]))
        ref[k] = kf.x[1, 0]
    np.testing.assert_allclose(out[:, j], ref, atol=1e-9)


def test_kalman_versus_finite_differences_and_libbarrett(sine):
    """What the filter buys: ~3x less velocity noise than a plain difference for ~1.5 ms
    more lag, and less lag than libbarrett's 180 rad/s low-pass at comparable noise."""
    t, qm, v_true = sine
    kf = _run(SteadyStateVelocityFilter(design_velocity_filter(DT, RES, accel_std=2.0)), qm)
    fd = _run(FiniteDifference(7, DT), qm)
    lp = _run(LowPassDifference(7, DT), qm)
    n_kf, lag_kf = _noise_and_lag(kf, v_true, t, 0)
    n_fd, lag_fd = _noise_and_lag(fd, v_true, t, 0)
    n_lp, lag_lp = _noise_and_lag(lp, v_true, t, 0)
    assert n_kf < n_fd / 2.5  # J1: ~2.5 vs ~7.2 mrad/s
    assert lag_fd <= lag_kf < 3.5e-3  # ~2.5 ms vs the difference's half sample (1 ms)
    assert lag_kf < 0.6 * lag_lp  # lp: ~6.5 ms
    n7_kf, lag7_kf = _noise_and_lag(kf, v_true, t, 6)
    n7_lp, lag7_lp = _noise_and_lag(lp, v_true, t, 6)
    assert n7_kf < 1.1 * n7_lp and lag7_kf < lag7_lp  # J7 (coarser): same noise, less lag
    # at rest the quantised reading is constant and every estimator reads exactly zero
    rest = np.tile(qm[:1], (300, 1))
    assert np.all(_run(SteadyStateVelocityFilter(design_velocity_filter(DT, RES)), rest) == 0.0)


def test_one_count_step_response():
    """A single count step: the difference shows one 18 mrad/s spike, the filter spreads it."""
    q = np.zeros((200, 7))
    q[100:] = RES
    fd = _run(FiniteDifference(7, DT), q)
    kf = _run(SteadyStateVelocityFilter(design_velocity_filter(DT, RES, accel_std=2.0)), q)
    assert fd[100, 0] == pytest.approx(RES[0] / DT)
    assert np.max(np.abs(kf[:, 0])) < 0.5 * RES[0] / DT
    assert np.sum(kf[:, 0]) * DT == pytest.approx(RES[0], rel=0.05)  # it integrates to the step


def test_low_pass_difference_is_libbarretts_filter():
    rng = np.random.default_rng(1)
    q = np.cumsum(rng.normal(scale=1e-3, size=(400, 7)), axis=0)
    lp = _run(LowPassDifference(7, DT, omega_p=180.0), q)
    u = np.vstack([np.zeros((1, 7)), np.diff(q, axis=0) / DT])
    b, a = scipy.signal.bilinear([180.0], [1.0, 180.0], fs=1 / DT)
    ref = scipy.signal.lfilter(b, a, u, axis=0)
    np.testing.assert_allclose(lp[1:], ref[1:], atol=1e-9)


def test_filter_update_does_not_allocate_arrays():
    f = SteadyStateVelocityFilter(design_velocity_filter(DT, RES))
    f.reset(np.zeros(7))
    pos, vel = f.position, f.velocity
    q = np.full(7, 1e-3)
    p2, v2 = f.update(q)
    assert p2 is pos and v2 is vel

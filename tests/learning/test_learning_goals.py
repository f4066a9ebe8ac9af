"""Goal learning (paper eqs. 1-10), its baselines and the attractor-fit extension."""

import numpy as np
import pytest

from learning.errors import LearningTypeError, LearningValueError
from learning.goals import (
    fit_attractor_goal,
    fit_attractor_goals,
    fit_line,
    goal_from_predictions,
    goal_last_sample,
    goal_mean_end_points,
    learn_goal,
    learn_goals,
    line_predictions,
    normalized_time,
)
from learning.synthetic import attractor_segment, attractor_segments


def approach(start, goal, fraction, n=200, rate=3.0):
    """Exponential approach from start towards goal, stopped at `fraction` of the way."""
    t = np.linspace(0, -np.log(1 - fraction) / rate, n)
    return goal + (start - goal) * np.exp(-rate * t)


# ------------------------------------------------------------------ eq. (1)


def test_normalized_time_accumulates_squared_differences():
    s = np.array([0.0, 1.0, 3.0, 3.0, 2.0])
    np.testing.assert_allclose(normalized_time(s), [0, 1, 5, 5, 6])


def test_normalized_time_is_independent_of_speed():
    slow = np.linspace(0, 1, 11)
    fast_then_pause = np.r_[slow[::2], np.ones(5)]
    # same path, different timing: the normalised time at the end is the path's property
    assert normalized_time(slow)[-1] == pytest.approx(10 * 0.1**2)
    assert normalized_time(fast_then_pause)[-1] == pytest.approx(5 * 0.2**2)
    assert np.all(np.diff(normalized_time(fast_then_pause)[-5:]) == 0)


def test_normalized_time_per_column_for_2d_input():
    s = np.column_stack((np.arange(4.0), 2 * np.arange(4.0)))
    np.testing.assert_allclose(normalized_time(s), [[0, 0], [1, 4], [2, 8], [3, 12]])


# ------------------------------------------------------------------ eq. (3)


def test_fit_line_recovers_exact_line():
    t = np.linspace(0, 2, 30)
    fit = fit_line(t, 3 * t - 1)
    assert fit.slope == pytest.approx(3)
    assert fit.intercept == pytest.approx(-1)


def test_fit_line_weights_the_end_of_the_segment_most():
    # a kink: the first half flat, the second half rising; g(i) = i^2/N favours the end
    t = np.linspace(0, 1, 101)
    s = np.where(t < 0.5, 0.0, t - 0.5)
    w_fit = fit_line(t, s)
    ols = np.polyfit(t, s, 1)
    assert w_fit.slope > ols[0]
    assert abs(w_fit(t[-1]) - s[-1]) < abs(np.polyval(ols, t[-1]) - s[-1])


def test_fit_line_matches_weighted_normal_equations():
    rng = np.random.default_rng(0)
    t = np.sort(rng.uniform(0, 1, 40))
    s = rng.normal(size=40)
    w = np.arange(1, 41) ** 2 / 40
    A = np.column_stack((t, np.ones(40)))
    a, b = np.linalg.solve(A.T @ (w[:, None] * A), A.T @ (w * s))
    fit = fit_line(t, s)
    assert fit.slope == pytest.approx(a)
    assert fit.intercept == pytest.approx(b)


def test_fit_line_constant_time_gives_zero_slope_and_weighted_mean():
    fit = fit_line(np.zeros(3), np.array([1.0, 2.0, 4.0]))
    assert fit.slope == 0.0
    assert fit.intercept == pytest.approx((1 * 1 + 4 * 2 + 9 * 4) / 14)


# ------------------------------------------------------------------ eqs. (5)-(10)


def test_converging_segments_put_goal_between_them():
    # Figure 4, case 1: one rising to u=1, one falling to u=3 -> zero-cost interval [1, 3]
    assert goal_from_predictions([1.0, -1.0], [1.0, 3.0]) == pytest.approx(2.0)


def test_diverging_segments_average_their_predictions():
    # Figure 4, case 2: rising to 5, falling to 3 -> conflict, least squares: the mean
    assert goal_from_predictions([1.0, -1.0], [5.0, 3.0]) == pytest.approx(4.0)


def test_same_direction_segments_put_goal_at_far_end_of_predictions():
    # Figure 4 case 3 / Figure 9a: all rising -> the farthest prediction
    assert goal_from_predictions([2.0, 0.5, 1.0], [1.0, 4.0, 2.0]) == pytest.approx(4.0)
    assert goal_from_predictions([-2.0, -0.5], [1.0, -4.0]) == pytest.approx(-4.0)


def test_zero_slope_pulls_goal_from_both_sides():
    # a constant segment at 2 and a rising one to 1: the goal may not pass 2
    assert goal_from_predictions([0.0, 1.0], [2.0, 1.0]) == pytest.approx(2.0)
    # a constant segment at 0 and a rising one to 1: conflict -> mean 0.5
    assert goal_from_predictions([0.0, 1.0], [0.0, 1.0]) == pytest.approx(0.5)


def test_tied_predictions_are_handled():
    assert goal_from_predictions([1.0, 1.0, -1.0], [1.0, 1.0, 1.0]) == pytest.approx(1.0)
    assert goal_from_predictions([1.0, -1.0, -1.0], [2.0, 4.0, 4.0]) == pytest.approx(3.0)


def test_goal_minimises_cost_against_brute_force():
    rng = np.random.default_rng(1)
    for _ in range(200):
        m = rng.integers(1, 6)
        a = rng.choice([-1.0, 0.0, 1.0], size=m) * rng.uniform(0.5, 2, m)
        u = rng.normal(size=m)
        g = goal_from_predictions(a, u)

        def J(s, a=a, u=u):
            # eq. (7) on a column of candidates s, shape (k, 1) against (m,)
            s = np.atleast_1d(s)[:, None]
            d = np.abs(s - u)
            d[((a > 0) & (s >= u)) | ((a < 0) & (s <= u))] = 0
            return np.sum(d**2, axis=1)

        grid = np.linspace(u.min() - 1, u.max() + 1, 4001)
        assert J(g)[0] <= J(grid).min() + 1e-9


def test_slope_tol_treats_small_slopes_as_zero():
    assert goal_from_predictions([1e-9, 1.0], [0.0, 1.0]) == pytest.approx(1.0)
    assert goal_from_predictions([1e-9, 1.0], [0.0, 1.0], slope_tol=1e-6) == pytest.approx(0.5)


# ------------------------------------------------------------------ learn_goal


def test_single_rising_segment_goal_at_its_prediction():
    seg = approach(0.0, 1.0, 0.9)
    a, u = line_predictions([seg])
    assert a[0] > 0
    assert learn_goal([seg]) == pytest.approx(u[0])


def test_single_constant_segment_goal_is_its_value():
    assert learn_goal([np.full(20, 3.5)]) == pytest.approx(3.5)
    assert learn_goal([np.array([2.0])]) == pytest.approx(2.0)


def test_early_switched_segments_from_both_sides_beat_end_point_mean():
    goal = 1.0
    # below: one nearly converged, two switched very early; above: one nearly converged
    segs = [
        approach(0.0, goal, 0.97),
        approach(-0.5, goal, 0.5),
        approach(0.2, goal, 0.55),
        approach(2.0, goal, 0.97),
    ]
    learned = learn_goal(segs)
    naive = goal_mean_end_points(segs)[0]
    assert abs(learned - goal) < 0.5 * abs(naive - goal)
    # mirrored: early switches from above
    segs = [2 * goal - s for s in segs]
    learned = learn_goal(segs)
    naive = goal_mean_end_points(segs)[0]
    assert abs(learned - goal) < 0.5 * abs(naive - goal)


def test_learn_goals_learns_each_dimension_independently():
    """Expected goals by hand, not by calling learn_goal: with arc-length time
    (time_exponent=1) a monotone segment is exactly linear in t, so its prediction u is its
    last sample; when every segment of a dimension heads the same way the zero-cost region is
    unbounded and its finite border (the farthest prediction) is the goal; a dimension whose
    segments are constant has a = 0 and its goal is the mean of their values (eq. 9)."""
    n = 30
    rise_a, rise_b = np.linspace(0.0, 0.8, n), np.linspace(0.1, 0.9, n)  # heading up
    fall_a, fall_b = np.linspace(0.0, -1.5, n), np.linspace(-0.2, -1.7, n)  # heading down
    segs = [
        np.column_stack([rise_a, fall_a, np.full(n, 3.0)]),
        np.column_stack([rise_b, fall_b, np.full(n, 4.0)]),
    ]
    g = learn_goals(segs, time_exponent=1.0)
    assert g == pytest.approx([0.9, -1.7, 3.5], abs=1e-9)
    # the dimensions do not mix: permuting the columns permutes the goals
    g_perm = learn_goals([s[:, [2, 0, 1]] for s in segs], time_exponent=1.0)
    assert g_perm == pytest.approx([3.5, 0.9, -1.7], abs=1e-9)
    # power, slope_tol and time_exponent reach every dimension: a slope tolerance above the
    # slopes turns every segment into a "constant" one, whose goal is the mean of the u_j
    g_tol = learn_goals(segs, time_exponent=1.0, slope_tol=1e3)
    assert g_tol == pytest.approx([0.85, -1.6, 3.5], abs=1e-9)


def test_noise_sweep_error_is_consistent_with_sigma():
    """Paper experiment 1: goals perturbed by N(0, σ²) per demonstration; error ~ σ."""
    rng = np.random.default_rng(3)
    goal = np.array([0.3, -0.2, 0.5])
    errors = []
    sigmas = [0.005, 0.02, 0.08]
    for sigma in sigmas:
        e = []
        for _ in range(20):
            segs = []
            for _ in range(8):
                g_demo = goal + rng.normal(0, sigma, 3)
                start = goal + rng.uniform(-0.5, 0.5, 3)
                segs.append(attractor_segment(start, g_demo, 0.99, rng, noise=sigma / 10))
            e.append(np.mean(np.abs(learn_goals(segs) - goal)))
        errors.append(np.mean(e))
    errors = np.array(errors)
    assert np.all(np.diff(errors) > 0), errors
    ratio = errors / np.array(sigmas)
    # Bounds from the noise model, not from observed output: with 8 demonstrations whose goals
    # scatter as N(g, σ²), no estimator does better on average than their mean, whose mean
    # absolute error is σ·sqrt(2/π)/sqrt(8) = 0.28σ (0.2 leaves room for the 20-trial sampling
    # spread); and the learned goal lies among the 8 demonstrated goals, so its error is at most
    # their largest deviation, on average E[max of 8 |N(0,1)|] ≈ 1.63σ.
    assert np.all((ratio > 0.2) & (ratio < 1.63)), ratio


def test_baselines():
    segs = [np.array([[0.0, 0.0], [1.0, 2.0]]), np.array([[0.0, 0.0], [3.0, 4.0]])]
    np.testing.assert_allclose(goal_mean_end_points(segs), [2.0, 3.0])
    np.testing.assert_allclose(goal_last_sample(segs), [3.0, 4.0])


@pytest.mark.parametrize(
    "bad, exc",
    [
        ([], LearningValueError),
        (np.arange(5.0), LearningTypeError),
        ([np.array([1.0, np.nan])], LearningValueError),
        ([np.ones((3, 2))], LearningValueError),
        ([np.array([])], LearningValueError),
        ("abc", LearningTypeError),
    ],
)
def test_learn_goal_rejects_bad_input_with_typed_error(bad, exc):
    with pytest.raises(exc):
        learn_goal(bad)


def test_learn_goals_rejects_inconsistent_dimensions():
    with pytest.raises(LearningValueError, match="dimensions"):
        learn_goals([np.ones((3, 2)), np.ones((3, 3))])


# ------------------------------------------------------------------ extension


def test_attractor_fit_sees_past_early_switch_from_one_segment():
    seg = approach(0.0, 1.0, 0.5)
    assert fit_attractor_goal([seg]) == pytest.approx(1.0, abs=1e-6)
    assert learn_goal([seg]) < 0.6  # the paper's method cannot see past the switch


def test_attractor_fit_second_order_model():
    t = np.linspace(0, 0.8, 200)
    w = 4.0
    seg = 2.0 + (-1.0 - 3.0 * t) * np.exp(-w * t)  # critically damped, switched early
    assert fit_attractor_goal([seg], [t], order=2) == pytest.approx(2.0, abs=1e-4)


def test_attractor_fit_multidim_with_noise_beats_last_sample():
    rng = np.random.default_rng(4)
    goal = np.array([0.2, -0.4, 0.1])
    errs_fit, errs_last = [], []
    for _ in range(10):
        segs = attractor_segments(goal, 3, rng, spread=0.5, noise=0.002)
        errs_fit.append(np.abs(fit_attractor_goals(segs) - goal).sum())
        errs_last.append(np.abs(goal_last_sample(segs) - goal).sum())
    assert np.mean(errs_fit) < 0.2 * np.mean(errs_last)


def test_attractor_fit_falls_back_to_paper_method_for_constant_segments():
    # constant segments do not identify g; the paper's method gives the mean of their values
    # (a_j = 0 for each, eq. 9) — a value worked out by hand, not by calling learn_goal
    assert fit_attractor_goal([np.full(30, 2.0), np.full(30, 2.0)]) == pytest.approx(2.0)
    assert fit_attractor_goal([np.full(30, 1.0), np.full(30, 4.0)]) == pytest.approx(2.5)

"""learning.goals beyond the happy path: the errors name what was wrong (checked from the start
of the message, so a changed or lost message fails), the defaults are the documented ones, and
the attractor-fit extension uses exactly the samples, times and rates it is given.

Expected goals are worked out by hand from the model, not by calling the function under test.
Noise-free attractor segments identify the goal exactly when the decay rate is known; when the
rate is searched, the search stops at 1e-4 in log rate, which leaves a goal error of order
1e-5 on these unit-sized segments: such checks use abs=1e-4.
"""

from __future__ import annotations

import numpy as np
import pytest

from learning.errors import LearningTypeError, LearningValueError
from learning.goals import (
    LineFit,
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


def expo(goal: float, start: float, rate: float, n: int = 60, t0: float = 0.0) -> np.ndarray:
    """A first-order attractor segment s(t) = g + (s0 - g) exp(-rate t), t = 0, 1, ..."""
    t = np.arange(n, dtype=float) + t0
    return goal + (start - goal) * np.exp(-rate * (t - t0))


# ------------------------------------------------------------------ messages


@pytest.mark.parametrize(
    ("call", "exc", "message"),
    [
        (lambda: learn_goal([object()]), LearningTypeError, r"^segments\[0\] must be numeric array-like, got object$"),
        (lambda: learn_goal([np.ones((2, 2))]), LearningValueError, r"^segments\[0\] must be 1-D, shape \(n_samples,\); got shape \(2, 2\)$"),
        (lambda: learn_goal([[1.0], []]), LearningValueError, r"^segments\[1\] is empty; a segment needs at least one sample$"),
        (lambda: learn_goal([[1.0, np.inf]]), LearningValueError, r"^segments\[0\] contains NaN or infinite values$"),
        (lambda: learn_goal(np.arange(3.0)), LearningTypeError, r"^segments must be a sequence of 1-D arrays \(one per activation of the MP\), not a single 1-D array; wrap it in a list$"),
        (lambda: learn_goal(3.0), LearningTypeError, r"^segments must be a sequence of arrays, got float$"),
        (lambda: learn_goal([]), LearningValueError, r"^segments is empty; the MP needs at least one activation$"),
        (lambda: learn_goals(np.ones((3, 2))), LearningTypeError, r"^segments must be a sequence of arrays of shape \(n_samples, n_dims\), not a single array; wrap it in a list$"),
        (lambda: learn_goals(3.0), LearningTypeError, r"^segments must be a sequence of arrays, got float$"),
        (lambda: learn_goals([]), LearningValueError, r"^segments is empty; the MP needs at least one activation$"),
        (lambda: learn_goals([np.ones((2, 1)), object()]), LearningTypeError, r"^segments\[1\] must be numeric array-like$"),
        (lambda: learn_goals([np.ones((2, 2, 2))]), LearningValueError, r"^segments\[0\] must have shape \(n_samples, n_dims\); got shape \(2, 2, 2\)$"),
        (lambda: learn_goals([np.ones((2, 1)), np.ones((0, 1))]), LearningValueError, r"^segments\[1\] is empty$"),
        (lambda: learn_goals([np.ones((2, 1)), [[np.nan]]]), LearningValueError, r"^segments\[1\] contains NaN or infinite values$"),
        (lambda: learn_goals([np.ones((2, 2)), np.ones((2, 3))]), LearningValueError, r"^segments\[1\] has 3 dimensions, segments\[0\] has 2$"),
        (lambda: normalized_time(np.ones((2, 2, 2))), LearningValueError, r"^s must have shape \(n,\) or \(n, d\); got shape \(2, 2, 2\)$"),
        (lambda: normalized_time([]), LearningValueError, r"^s is empty$"),
        (lambda: fit_line([0.0, 1.0], [0.0]), LearningValueError, r"^t and s must have the same shape; got \(2,\) and \(1,\)$"),
        (lambda: fit_line([np.nan], [0.0]), LearningValueError, r"^t contains NaN"),
        (lambda: fit_line([0.0], [np.nan]), LearningValueError, r"^s contains NaN"),
        (lambda: goal_from_predictions([1.0], [np.nan]), LearningValueError, r"^predictions contains NaN"),
        (lambda: goal_from_predictions([np.nan], [1.0]), LearningValueError, r"^slopes contains NaN"),
        (lambda: goal_from_predictions([1.0, 1.0], [1.0]), LearningValueError, r"^slopes and predictions must have the same shape; got \(2,\) and \(1,\)$"),
        (lambda: goal_from_predictions([1.0], [1.0], slope_tol=-1.0), LearningValueError, r"^slope_tol must be >= 0, got -1.0$"),
        (lambda: fit_attractor_goal([expo(1, 0, 0.1)], order=3), LearningValueError, r"^order must be 1 or 2, got 3$"),
        (lambda: fit_attractor_goal([expo(1, 0, 0.1)], discard_start=0.95), LearningValueError, r"^discard_start must be in \[0, 0.9\], got 0.95$"),
        (lambda: fit_attractor_goal([expo(1, 0, 0.1)], times=[]), LearningValueError, r"^times has 0 entries but segments has 1$"),
        (lambda: fit_attractor_goal([expo(1, 0, 0.1)], times=[np.arange(3.0)]), LearningValueError, r"^times\[0\] has shape \(3,\), segment \(60,\)$"),
        (lambda: fit_attractor_goal([expo(1, 0, 0.1, n=3)], times=[[0.0, 1.0, 1.0]]), LearningValueError, r"^times\[0\] is not strictly increasing$"),
        (lambda: fit_attractor_goal([expo(1, 0, 0.1, n=2)], times=[[np.nan, 1.0]]), LearningValueError, r"^times\[0\] contains NaN"),
        (lambda: fit_attractor_goals([np.ones((9, 2))], order=3), LearningValueError, r"^order must be 1 or 2, got 3$"),
        (lambda: fit_attractor_goals([np.ones((9, 2))], discard_start=0.95), LearningValueError, r"^discard_start must be in \[0, 0.9\], got 0.95$"),
        (lambda: fit_attractor_goals([np.ones((3, 2))], times=[[np.nan, 1.0, 2.0]]), LearningValueError, r"^times contains NaN"),
    ],
)
def test_errors_name_what_was_wrong(call, exc, message):
    with pytest.raises(exc, match=message):
        call()


def test_default_segment_name_in_messages():
    from learning.goals import _as_1d

    with pytest.raises(LearningValueError, match=r"^segment is empty"):
        _as_1d([])


# ------------------------------------------------------------------ eq. (1) and (3)


def test_normalized_time_by_hand():
    s = np.array([0.0, 1.0, 3.0, 2.0])
    assert normalized_time(s).tolist() == [0.0, 1.0, 5.0, 6.0]  # cumulative squared steps
    assert normalized_time(s, exponent=1.0).tolist() == [0.0, 1.0, 3.0, 4.0]  # arc length
    assert normalized_time(s, exponent=3.0).tolist() == [0.0, 1.0, 9.0, 10.0]
    two = normalized_time(np.column_stack([s, 2 * s]))
    assert two[:, 1].tolist() == [0.0, 4.0, 20.0, 24.0]  # per column
    assert normalized_time([5.0]).tolist() == [0.0]


def test_fit_line_two_samples_is_the_line_through_them():
    f = fit_line([0.0, 2.0], [1.0, 5.0])
    assert (f.slope, f.intercept) == pytest.approx((2.0, 1.0))
    assert f(3.0) == pytest.approx(7.0)
    assert isinstance(f, LineFit) and f == (f.slope, f.intercept)


def test_fit_line_weights_the_end_more_with_a_higher_power():
    # one outlier at the start: a flatter weighting (power 0) is pulled more by it
    t = np.arange(10.0)
    s = t.copy()
    s[0] = 10.0
    a2 = fit_line(t, s).slope  # default power 2
    a0 = fit_line(t, s, power=0.0).slope
    assert a0 < a2 < 1.0
    assert fit_line(t, s, power=2.0) == fit_line(t, s)


def test_fit_line_constant_time_gives_the_weighted_mean():
    # weights i**2 / N for i = 1..3: (1, 4, 9) / 3 -> mean (1*0 + 4*3 + 9*6) / 14
    f = fit_line([2.0, 2.0, 2.0], [0.0, 3.0, 6.0])
    assert (f.slope, f.intercept) == (0.0, pytest.approx(66.0 / 14.0))


def test_line_predictions_by_hand():
    # arc-length time, monotone segments: u is the last sample, a has the sign of motion
    a, u = line_predictions([[0.0, 1.0, 2.0], [5.0, 4.0]], time_exponent=1.0)
    assert np.sign(a).tolist() == [1.0, -1.0]
    assert u == pytest.approx([2.0, 4.0])
    # default is the paper's squared eq. (1)
    a2, u2 = line_predictions([[0.0, 1.0, 3.0]])
    assert u2[0] != pytest.approx(3.0)


def test_baselines_by_hand():
    segs = [np.array([[0.0, 1.0], [2.0, 3.0]]), np.array([[0.0, 0.0], [4.0, 7.0]])]
    assert goal_mean_end_points(segs).tolist() == [3.0, 5.0]
    last = goal_last_sample(segs)
    assert last.tolist() == [4.0, 7.0]
    last[0] = 99.0  # a copy, not a view into the input
    assert segs[1][-1, 0] == 4.0
    assert goal_last_sample([[1.0, 2.0, 3.0]]).tolist() == [3.0]


def test_cost_counts_only_conflicting_segments():
    # a > 0 with u = 1 and a < 0 with u = 3: any goal in [1, 3] costs nothing -> centre 2;
    # with a third, constant segment at 0 (a = 0) the goal is pulled: min of (c-0)² + (c-1)²·[c<1]
    assert goal_from_predictions([1.0, -1.0], [1.0, 3.0]) == pytest.approx(2.0)
    assert goal_from_predictions([1.0, -1.0, 0.0], [1.0, 3.0, 0.0]) == pytest.approx(0.5)
    # opposite conflicts: a < 0 at 0 and a > 0 at 2: the goal is the mean, 1
    assert goal_from_predictions([-1.0, 1.0], [0.0, 2.0]) == pytest.approx(1.0)
    # all heading up: the farthest prediction; all heading down: the lowest
    assert goal_from_predictions([1.0, 1.0], [0.5, 0.9]) == pytest.approx(0.9)
    assert goal_from_predictions([-1.0, -1.0], [0.5, 0.9]) == pytest.approx(0.5)


def test_learn_goal_passes_power_and_time_exponent_on():
    seg = np.array([0.0, 0.5, 0.8, 0.95, 1.0])
    # arc length: monotone -> u = last sample = 1.0, whatever the power
    assert learn_goal([seg], time_exponent=1.0) == pytest.approx(1.0)
    assert learn_goal([seg], power=5.0, time_exponent=1.0) == pytest.approx(1.0)
    # squared time: the end lags (module docstring), and the power changes the fit
    assert learn_goal([seg]) < 1.0
    assert learn_goal([seg], power=0.0) != pytest.approx(learn_goal([seg]))
    # slope tolerance turns rising segments into constant ones: the mean of their u_j
    low = np.array([0.0, 0.4, 0.8])
    assert learn_goal([seg, low], time_exponent=1.0) == pytest.approx(1.0)  # farthest
    assert learn_goal([seg, low], slope_tol=1e9, time_exponent=1.0) == pytest.approx(0.9)


def test_learn_goals_passes_power_on():
    segs = [np.column_stack([[0.0, 0.5, 0.8, 0.95, 1.0]])]
    assert learn_goals(segs, power=0.0)[0] != pytest.approx(learn_goals(segs)[0])
    two = [np.array([[0.0], [0.4], [0.8]]), np.array([[0.0], [0.5], [1.0]])]
    assert learn_goals(two, time_exponent=1.0)[0] == pytest.approx(1.0)
    assert learn_goals(two, slope_tol=1e9, time_exponent=1.0)[0] == pytest.approx(0.9)


# ------------------------------------------------------------------ attractor-fit extension


def test_attractor_fit_defaults_are_first_order_and_no_discard():
    t = np.arange(80.0)
    seg = 2.0 + (-1.0 - 0.3 * t) * np.exp(-0.1 * t)  # critically damped (second order)
    first = fit_attractor_goal([seg])
    assert first == fit_attractor_goal([seg], order=1, discard_start=0.0)
    assert abs(first - 2.0) > 1e-3  # a first-order model is wrong for it
    assert fit_attractor_goal([seg], order=2) == pytest.approx(2.0, abs=1e-4)


def test_attractor_fit_uses_segments_of_exactly_order_plus_3_samples():
    # 4 samples of a first-order attractor identify g exactly; the paper's fallback would not
    seg = expo(1.0, 0.0, 0.5, n=4)
    assert fit_attractor_goal([seg]) == pytest.approx(1.0, abs=1e-4)
    assert learn_goal([seg]) < 0.95  # so the result above is not the fallback
    # 3 samples are too few: skipped, and with nothing left the fallback is used
    assert fit_attractor_goal([seg[:3]]) == pytest.approx(learn_goal([seg[:3]]))


def test_attractor_fit_skips_short_and_constant_segments_and_uses_the_rest():
    good = expo(1.0, 0.0, 0.2)
    assert fit_attractor_goal([good]) == pytest.approx(1.0, abs=1e-4)
    assert fit_attractor_goal([np.full(30, 5.0), good]) == pytest.approx(1.0, abs=1e-4)
    assert fit_attractor_goal([np.array([4.0, 3.0, 7.0]), good]) == pytest.approx(1.0, abs=1e-4)


def test_attractor_fit_discard_start_drops_the_disturbed_start():
    seg = expo(1.0, 0.0, 0.1, n=100)
    seg[:20] += np.linspace(0.5, 0.0, 20)  # the previous MP's motion at the start
    assert abs(fit_attractor_goal([seg]) - 1.0) > 1e-3
    assert fit_attractor_goal([seg], discard_start=0.3) == pytest.approx(1.0, abs=1e-4)
    assert fit_attractor_goal([expo(1.0, 0.0, 0.1)], discard_start=0.9) == pytest.approx(1.0, abs=1e-4)


def test_attractor_fit_time_origin_does_not_matter():
    seg = expo(1.0, 0.0, 2.0, n=40)
    t = np.arange(40.0) * 0.05
    g0 = fit_attractor_goal([seg], times=[t])
    assert g0 == pytest.approx(1.0, abs=1e-4)
    assert fit_attractor_goal([seg], times=[t + 1000.0]) == pytest.approx(1.0, abs=1e-4)


def test_attractor_fit_uses_the_given_rates():
    seg = expo(1.0, 0.0, 0.2)
    assert fit_attractor_goal([seg], rates=[0.2]) == pytest.approx(1.0, abs=1e-9)
    assert abs(fit_attractor_goal([seg], rates=[0.02]) - 1.0) > 1e-2


def test_attractor_fit_rate_search_finds_fast_and_slow_decays():
    # the search covers rates in [0.05, 200] / duration (199 samples here: up to ~1.0)
    for rate in (0.02, 0.3, 0.9):
        assert fit_attractor_goal([expo(1.0, 0.0, rate, n=200)]) == pytest.approx(1.0, abs=1e-4), rate


def test_attractor_goals_share_one_rate_per_segment_by_default():
    # two dimensions decaying at different rates: not one attractor. With one shared rate the
    # fit cannot be exact in both; with a rate per dimension it is.
    seg = np.column_stack([expo(1.0, 0.0, 0.05, n=80), expo(-1.0, 0.0, 0.5, n=80)])
    shared = fit_attractor_goals([seg])
    assert np.max(np.abs(shared - [1.0, -1.0])) > 1e-3
    own = fit_attractor_goals([seg], shared_rate=False)
    assert own == pytest.approx([1.0, -1.0], abs=1e-4)
    # with two dimensions at the same rate the shared fit is exact
    same = np.column_stack([expo(1.0, 0.0, 0.2, n=80), expo(-1.0, 0.0, 0.2, n=80)])
    assert fit_attractor_goals([same]) == pytest.approx([1.0, -1.0], abs=1e-4)


def test_attractor_goals_pass_order_times_and_discard_on():
    t = np.arange(80.0)
    col = 2.0 + (-1.0 - 0.3 * t) * np.exp(-0.1 * t)
    seg = np.column_stack([col, col - 1.0])
    assert fit_attractor_goals([seg], order=2) == pytest.approx([2.0, 1.0], abs=1e-4)
    assert np.max(np.abs(fit_attractor_goals([seg]) - [2.0, 1.0])) > 1e-3  # default order 1
    fast = np.column_stack([expo(1.0, 0.0, 2.0, n=40), expo(3.0, 0.0, 2.0, n=40)])
    tt = np.arange(40.0) * 0.05
    assert fit_attractor_goals([fast], times=[tt + 500.0]) == pytest.approx([1.0, 3.0], abs=1e-4)
    dist = np.column_stack([expo(1.0, 0.0, 0.1, n=100)] * 2)
    dist[:20] += np.linspace(0.5, 0.0, 20)[:, None]
    assert fit_attractor_goals([dist], discard_start=0.3) == pytest.approx([1.0, 1.0], abs=1e-4)
    # a short segment next to a good one is skipped in the shared-rate search too
    short = np.array([[4.0, 4.0], [3.0, 5.0], [7.0, 1.0]])
    good = np.column_stack([expo(1.0, 0.0, 0.2), expo(2.0, 0.0, 0.2)])
    assert fit_attractor_goals([short, good]) == pytest.approx([1.0, 2.0], abs=1e-4)
    assert fit_attractor_goals([good, short]) == pytest.approx([1.0, 2.0], abs=1e-4)


def test_mean_end_points_uses_the_last_sample():
    segs = [np.array([[0.0], [5.0], [1.0]]), np.array([[0.0], [7.0], [3.0]])]
    assert goal_mean_end_points(segs).tolist() == [2.0]


def test_attractor_goals_edges_of_the_shared_rate_search():
    good = np.column_stack([expo(1.0, 0.0, 0.2), expo(2.0, 0.0, 0.2)])
    assert fit_attractor_goals([good], discard_start=0.9) == pytest.approx([1.0, 2.0], abs=1e-3)
    # a segment of exactly order + 3 = 4 samples takes part, with its own searched rate
    four = np.column_stack([expo(1.0, 0.0, 0.5, n=4), expo(3.0, 0.0, 0.5, n=4)])
    assert fit_attractor_goals([four]) == pytest.approx([1.0, 3.0], abs=1e-4)

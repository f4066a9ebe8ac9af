"""Goal-distance feature (eqs. 12, 13) and the learning of its Σ."""

import numpy as np
import pytest

from learning.errors import LearningValueError, NotFittedError
from learning.features import (
    ChannelFeature,
    GoalDistanceFeature,
    goal_distance,
    learn_sigma,
    sigma_objective,
)
from learning.synthetic import attractor_segments


def test_goal_distance_matches_equation_13():
    s = np.array([[1.0, 2.0], [0.0, 0.0]])
    g = np.array([0.0, 0.0])
    sigma = np.array([0.5, 2.0])
    expected = 1 - np.exp(-0.5 * (1 / 0.5 + 4 / 2.0))
    np.testing.assert_allclose(goal_distance(s, g, sigma), [expected, 0.0])


def test_goal_distance_is_in_unit_interval_and_zero_at_goal():
    rng = np.random.default_rng(0)
    x = goal_distance(rng.normal(0, 10, (500, 3)), np.zeros(3), np.ones(3))
    assert np.all((x >= 0) & (x <= 1))
    assert goal_distance(np.ones(3), np.ones(3), np.ones(3))[0] == 0.0


def test_goal_distance_rejects_non_positive_sigma():
    with pytest.raises(LearningValueError, match="> 0"):
        goal_distance(np.zeros((2, 2)), np.zeros(2), np.array([1.0, 0.0]))


def test_learned_sigma_spans_the_unit_interval_over_activations():
    rng = np.random.default_rng(1)
    goal = np.array([0.5, -0.5, 0.2])
    segs = attractor_segments(goal, 6, rng, spread=0.4, fractions=(0.9, 0.97), noise=0.001)
    sigma = learn_sigma(segs, goal)
    x = goal_distance(np.concatenate(segs), goal, sigma)
    assert x.min() < 0.1 and x.max() > 0.9
    # better than the starting point of the optimisation (Σ_d = mean Δ_d^2)
    deltas = goal - np.concatenate(segs)
    ends = goal - np.array([s[-1] for s in segs])
    th0 = np.log(np.mean(deltas**2, axis=0))
    assert sigma_objective(np.log(sigma), deltas, ends) <= sigma_objective(th0, deltas, ends)


def test_learned_sigma_makes_end_values_consistent_across_activations():
    rng = np.random.default_rng(2)
    goal = np.zeros(2)
    segs = attractor_segments(goal, 8, rng, spread=1.0, fractions=(0.9, 0.95))
    sigma = learn_sigma(segs, goal)
    ends = goal_distance(np.array([s[-1] for s in segs]), goal, sigma)
    starts = goal_distance(np.array([s[0] for s in segs]), goal, sigma)
    assert ends.std() < 0.1
    assert ends.max() < starts.min()


def test_dimension_without_motion_keeps_a_positive_sigma():
    segs = [np.column_stack((np.linspace(1, 0.1, 50), np.zeros(50)))]
    sigma = learn_sigma(segs, np.zeros(2))
    assert np.all(sigma > 0) and np.all(np.isfinite(sigma))


def test_goal_distance_feature_estimator():
    rng = np.random.default_rng(3)
    goal = np.array([1.0, 1.0])
    segs = attractor_segments(goal, 3, rng)
    f = GoalDistanceFeature()
    with pytest.raises(NotFittedError):
        f.transform(segs[0])
    assert f.fit(segs, goal) is f
    # eq. (13) written out here, not by calling goal_distance (which transform uses)
    by_hand = 1.0 - np.exp(-0.5 * np.sum((segs[0] - goal) ** 2 / f.sigma_, axis=1))
    np.testing.assert_allclose(f.transform(segs[0]), by_hand, rtol=1e-12)
    np.testing.assert_allclose(f.sigma_, learn_sigma(segs, goal))


def test_channel_feature_selects_columns():
    a = np.arange(12.0).reshape(4, 3)
    np.testing.assert_array_equal(ChannelFeature("x", (2, 0)).select(a), a[:, [2, 0]])
    np.testing.assert_array_equal(ChannelFeature("x").select(a), a)

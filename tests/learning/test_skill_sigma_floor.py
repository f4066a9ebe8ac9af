"""``Skill(sigma_floor=...)``: the floor under each MP's learned Σ, dimension by dimension.

``sigmas_[mp]`` holds variances; a floor f (a standard deviation) raises every variance below
f² to f² and leaves the others as learned. The floor is given for all channels (a float) or
per channel (a mapping; a channel not named, or named with None, gets none), and it follows
the MP's task channels and their selected dimensions in order.
"""

from __future__ import annotations

import numpy as np
import pytest

from learning.demonstration import MovementPrimitive, MPLibrary
from learning.skill import Skill
from learning.synthetic import sequence_demonstration

GOALS = {0: [0.0, 0.0, 0.0], 1: [1.0, 0.5, 0.2], 2: [0.2, 1.0, 0.8]}


def _demos():
    rng = np.random.default_rng(3)

    def speed(labels, position):  # a second channel: twice the position's first two dims
        return 2.0 * np.asarray(position)[:, :2]

    return [
        sequence_demonstration([0, 1, 2], GOALS, rng, noise=0.003, goal_noise=0.02,
                               extra_channels={"other": speed}, name=f"d{k}")
        for k in range(4)
    ]


def _library(task):
    return MPLibrary(MovementPrimitive(lab, task=task) for lab in GOALS)


@pytest.fixture(scope="module")
def demos():
    return _demos()


def _fit(demos, task, floor):
    return Skill(classifier="lr", sigma_floor=floor).fit(demos, _library(task))


def test_a_float_floor_raises_only_the_variances_below_it(demos):
    free = _fit(demos, "position", None)
    all_var = np.concatenate([free.sigmas_[k] for k in GOALS])
    f = float(np.sqrt(np.median(all_var)))  # some variances below f**2, some above
    assert (all_var < f**2).any() and (all_var > f**2).any()
    floored = _fit(demos, "position", f)
    for k in GOALS:
        np.testing.assert_array_equal(floored.sigmas_[k], np.maximum(free.sigmas_[k], f**2))


def test_a_mapping_floors_the_named_channel_as_a_float_would(demos):
    free = _fit(demos, "position", None)
    f = float(np.sqrt(np.max(np.concatenate(list(free.sigmas_.values()))))) * 2
    by_name = _fit(demos, "position", {"position": f})
    for k in GOALS:
        np.testing.assert_array_equal(by_name.sigmas_[k], np.full(3, f**2))


@pytest.mark.parametrize("floor", [{"elsewhere": 5.0}, {"position": None}, 0.0])
def test_no_floor_for_a_channel_not_named_none_or_zero(demos, floor):
    free = _fit(demos, "position", None)
    got = _fit(demos, "position", floor)
    for k in GOALS:
        np.testing.assert_array_equal(got.sigmas_[k], free.sigmas_[k])


def test_the_floor_follows_channels_and_selected_dimensions_in_order(demos):
    task = [("position", [0, 2]), ("other", None)]  # 2 + 2 task dimensions
    free = _fit(demos, task, None)
    big = float(np.sqrt(np.max(np.concatenate(list(free.sigmas_.values()))))) * 10
    got = _fit(demos, task, {"position": big, "other": None})
    for k in GOALS:
        assert got.sigmas_[k].shape == (4,)
        np.testing.assert_array_equal(got.sigmas_[k][:2], np.full(2, big**2))
        np.testing.assert_array_equal(got.sigmas_[k][2:], free.sigmas_[k][2:])
    got = _fit(demos, task, {"other": big})
    for k in GOALS:
        np.testing.assert_array_equal(got.sigmas_[k][:2], free.sigmas_[k][:2])
        np.testing.assert_array_equal(got.sigmas_[k][2:], np.full(2, big**2))

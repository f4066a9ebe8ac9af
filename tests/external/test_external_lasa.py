"""LASA handwriting: every demonstration ends at the origin, so the true goal is known."""

import numpy as np
import pytest

from learning.datasets import lasa_shapes, load_lasa_handwriting
from learning.goals import goal_mean_end_points, learn_goals

pytestmark = pytest.mark.external


def test_loader_gives_seven_demonstrations_ending_at_origin(lasa):
    shapes = lasa_shapes(lasa)
    assert len(shapes) == 30
    demos = load_lasa_handwriting("Angle", lasa)
    assert len(demos) == 7
    for d in demos:
        assert d.channel("position").shape == (1000, 2)
        np.testing.assert_allclose(d.channel("position")[-1], 0.0, atol=1e-9)
        assert d.label_sequence() == [0]


def test_goal_from_cut_straight_line_demonstrations_is_near_origin(lasa):
    demos = load_lasa_handwriting("Line", lasa)
    extent = np.mean([np.linalg.norm(d.channel("position")[0]) for d in demos])
    cut = [d.channel("position")[:800] for d in demos]  # switched away at 80 % of the time
    learned = np.linalg.norm(learn_goals(cut))
    naive = np.linalg.norm(goal_mean_end_points(cut))
    assert learned < 0.06 * extent
    assert learned < naive


def test_goals_from_complete_demonstrations_are_near_origin_for_most_shapes(lasa):
    """Characterisation: the per-dimension rule assumes each dimension heads monotonically to
    the goal; curved shapes violate it, so only most shapes (not all) come out near 0."""
    rel = []
    for shape in lasa_shapes(lasa):
        demos = load_lasa_handwriting(shape, lasa)
        extent = np.mean([np.linalg.norm(d.channel("position")[0]) for d in demos])
        rel.append(np.linalg.norm(learn_goals([d.channel("position") for d in demos])) / extent)
    assert np.median(rel) < 0.2

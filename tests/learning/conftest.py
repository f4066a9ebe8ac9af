"""Shared synthetic demonstrations for the learning tests (seeded)."""

import numpy as np
import pytest

from learning.synthetic import position_library, sequence_demonstration

GOALS = {0: [0.0, 0.0, 0.0], 1: [1.0, 0.0, 0.5], 2: [1.0, 1.0, 0.0], 3: [0.0, 1.0, 0.5]}


@pytest.fixture(scope="session")
def branching_demos():
    """Six demonstrations of two sequences sharing the prefix 0 1: 0 1 2 3 and 0 1 3 2."""
    rng = np.random.default_rng(0)
    return [
        sequence_demonstration(
            [0, 1, 2, 3] if d % 2 else [0, 1, 3, 2], GOALS, rng, noise=0.002, name=f"demo{d}"
        )
        for d in range(6)
    ]


@pytest.fixture(scope="session")
def library():
    return position_library([0, 1, 2, 3])


@pytest.fixture(scope="session")
def goals():
    return GOALS

"""Module-level jobs for the pool tests (a spawned worker or a Ray worker imports them)."""

from __future__ import annotations

import time

import numpy as np


def seeded(*, seed: int, index: int, delay: float = 0.0) -> dict:
    """A result that depends only on the kwargs; later jobs finish first (``delay``)."""
    if delay:
        time.sleep(delay)
    return {"index": index, "draw": np.random.default_rng(seed).normal(size=3).tolist()}


def fails_at(*, index: int, bad: tuple[int, ...]) -> int:
    if index in bad:
        raise ValueError(f"job {index} is bad")
    return index

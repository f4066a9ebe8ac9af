"""Speed work must not change a lockstep run: the recorded states of a seeded run (arm + hand,
the real driver, a controller) are bit-for-bit those of the tree before the speed-up."""

from __future__ import annotations

import importlib.util
import platform
from pathlib import Path

import mujoco
import numpy as np
import pytest

pytestmark = pytest.mark.timeout(180)

_TOOL = Path(__file__).resolve().parents[2] / "tools" / "lockstep_trace.py"
# tools/lockstep_trace.py --seed 0 --ticks 1500 on main at 18891d9 (before the speed-up)
GOLDEN = {
    "sha256": "51fde4f73c79b8088083503cfd994bcb035ae2cebe193b328e53c7f8f971b340",
    # MuJoCo versions whose run gives this very digest (4.2.0 checked 2026-12-19: identical)
    "mujoco": ("4.1.0", "4.2.0"),
    "numpy": "2.4.6",
    "machine": "x86_64",
}


def _tool():
    spec = importlib.util.spec_from_file_location("lockstep_trace", _TOOL)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_a_seeded_lockstep_run_is_bit_for_bit_the_recorded_one():
    if (mujoco.__version__ not in GOLDEN["mujoco"]
            or (np.__version__, platform.machine()) != (GOLDEN["numpy"], GOLDEN["machine"])):
        pytest.skip("the golden trace was recorded with other MuJoCo/numpy/CPU")
    t = _tool()
    trace = t.record(seed=0, ticks=1500)
    assert trace["qpos"].shape == (1500, 15)
    assert np.ptp(trace["qpos"][:, 8]) > 1.0  # the hand really closed and opened
    assert t.digest(trace) == GOLDEN["sha256"]


def test_first_difference_names_the_field_and_tick():
    t = _tool()
    a = {k: np.zeros((4, 2)) for k in t.FIELDS}
    b = {k: v.copy() for k, v in a.items()}
    assert t.first_difference(a, b) is None
    b["qvel"][2, 1] = 1e-12
    assert t.first_difference(a, b) == {"field": "qvel", "tick": 2, "max_abs": 1e-12}

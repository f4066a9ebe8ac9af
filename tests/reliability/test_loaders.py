"""File loaders of the core fed truncated, random and wrong files.

The core (errors, puck, bus, devices, robot, models, dynamics, control) has one loader: the
URDF read by :class:`wamctl.dynamics.WamDynamics`. The skill, recording, library, props and
capture loaders are tested by their owners. The file given must never be written to.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from wamctl.errors import WamError

CASES = {
    "truncated": b'<robot name="wam"><link name="base"/><jo',
    "random": np.random.default_rng(0).integers(0, 256, 400, dtype=np.uint8).tobytes(),
    "wrong type": b'{"not": "a urdf"}',
    "empty": b"",
}


@pytest.mark.parametrize("hand", [True, False])
@pytest.mark.parametrize("kind", sorted(CASES))
def test_urdf_loader_gives_a_typed_error_naming_the_file(tmp_path, kind, hand):
    from wamctl.dynamics import WamDynamics

    path = tmp_path / f"{kind.replace(' ', '_')}.urdf"
    path.write_bytes(CASES[kind])
    before = hashlib.sha256(path.read_bytes()).hexdigest()
    try:
        with pytest.raises(WamError, match=str(path.name)):
            WamDynamics(path, hand=hand)
    finally:
        assert hashlib.sha256(path.read_bytes()).hexdigest() == before  # never overwritten

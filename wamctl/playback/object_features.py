"""Derived observation channels of a tracked cylinder (paper exp. 3), from two tracked frames.

The magnetic tracker carries two sensors on the cylinder, one at the centre of each end face:
``object:cylinder_top`` (the marked cap) and ``object:cylinder_bottom``, each a pose (7,)
``x y z qx qy qz qw`` in the base frame whose z axis is the cylinder's axis (towards the
marked cap). From them, and the tool position, the features of the paper's experiment 3:

=========================  ===  ===========================================================
``cylinder_length``        1    ``|p_top - p_bottom|`` [dm]
``cylinder_inclination``   1    angle of the axis (mean of both sensors' z axes) from the
                                world's +z [rad]: 0 standing, π/2 lying, π upside down
``cylinder_rotation``      1    direction of the axis in the table plane, folded to
                                [-π/2, π/2) (an axis, not an arrow) [rad]; meaningless (noise)
                                for an upright cylinder
``tool_from_cylinder``     3    tool position minus the cylinder's centre (the sensors'
                                midpoint), base-frame axes [dm]
``strain_kilocounts``      3    the hand's strain gauges / 1000 [kilo-counts] (computed from
                                the ``strain`` channel, not from the tracker)
=========================  ===  ===========================================================

Units: the transition classifiers do not standardise their inputs (an RBF kernel with
``gamma="scale"`` sees raw distances), so lengths are in decimetres and the strain in
kilo-counts: every feature then varies by O(1) over the task (the cylinder lengths 0.8 /
1.6 / 2.4, the inclination 0 … π, finger angles 0 … 2.4 rad), where metres would make the
8 cm steps between lengths invisible beside 2000-count strain values.

The same functions compute a channel in the teaching data
(:func:`wamctl.record.load_demonstration`, arrays of samples) and in playback
(:class:`wamctl.playback.SkillBlock`, one sample), so the two are identical by construction.
Pure numpy; no state.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["DERIVED_WIDTHS", "LENGTH_SCALE", "SOURCES", "STRAIN_SCALE", "cylinder_features",
           "derived_channel", "strain_kilocounts"]

#: The two tracked frames the channels are computed from (tracker object names).
SOURCES = ("cylinder_top", "cylinder_bottom")
#: Derived channel -> width.
DERIVED_WIDTHS = {"cylinder_length": 1, "cylinder_inclination": 1, "cylinder_rotation": 1,
                  "tool_from_cylinder": 3}
#: Units of the lengths (decimetres per metre) and of the strain (kilo-counts per count).
LENGTH_SCALE = 10.0
STRAIN_SCALE = 1e-3


def strain_kilocounts(strain: np.ndarray) -> np.ndarray:
    """The ``strain_kilocounts`` channel: strain counts (..., 3) -> (..., 3) / 1000."""
    return np.asarray(strain, dtype=float) * STRAIN_SCALE


def _axis(quat: np.ndarray) -> np.ndarray:
    """z axis of quaternions ``x y z w``, shape (..., 4) -> (..., 3)."""
    x, y, z, w = (quat[..., i] for i in range(4))
    return np.stack([2.0 * (x * z + w * y), 2.0 * (y * z - w * x),
                     1.0 - 2.0 * (x * x + y * y)], axis=-1)


def cylinder_features(top: np.ndarray, bottom: np.ndarray,
                      tool_position: np.ndarray) -> dict[str, np.ndarray]:
    """All derived channels for one or many samples.

    Parameters
    ----------
    top, bottom : ndarray, shape (7,) or (n, 7)
        Poses of the two end sensors (position, quaternion x y z w).
    tool_position : ndarray, shape (3,) or (n, 3)

    Returns
    -------
    dict
        channel -> ndarray of shape (w,) for one sample or (n, w) for many (widths in
        :data:`DERIVED_WIDTHS`).
    """
    top = np.asarray(top, dtype=float)
    bottom = np.asarray(bottom, dtype=float)
    tool = np.asarray(tool_position, dtype=float)
    pt, pb = top[..., :3], bottom[..., :3]
    length = LENGTH_SCALE * np.linalg.norm(pt - pb, axis=-1)
    a = _axis(top[..., 3:7]) + _axis(bottom[..., 3:7])
    a = a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), 1e-12)
    incl = np.arccos(np.clip(a[..., 2], -1.0, 1.0))
    rot = np.arctan2(a[..., 1], a[..., 0])
    rot = np.mod(rot + math.pi / 2, math.pi) - math.pi / 2
    rel = LENGTH_SCALE * (tool - 0.5 * (pt + pb))
    return {"cylinder_length": length[..., None], "cylinder_inclination": incl[..., None],
            "cylinder_rotation": rot[..., None], "tool_from_cylinder": rel}


def derived_channel(channel: str, top: np.ndarray, bottom: np.ndarray,
                    tool_position: np.ndarray) -> np.ndarray:
    """One derived channel (see :func:`cylinder_features`); shape (w,) or (n, w)."""
    if channel not in DERIVED_WIDTHS:
        raise KeyError(channel)
    return cylinder_features(top, bottom, tool_position)[channel]

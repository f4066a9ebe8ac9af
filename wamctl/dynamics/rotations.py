"""Quaternions ↔ rotation matrices, pure numpy (the recordings' and the skills' orientation).

Quaternions are ``(x, y, z, w)`` (the order of ROS, Foxglove and MCAP viewers), unit norm.
"""

from __future__ import annotations

import numpy as np

__all__ = ["matrix_from_quaternion", "quaternion_from_matrix", "rotation_vector"]


def quaternion_from_matrix(R: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Unit quaternion (x, y, z, w), shape (4,), of a rotation matrix, shape (3, 3).

    Shepperd's method (the largest of the four squared terms picks the branch), so it is
    accurate for every rotation; the sign is chosen with ``w >= 0``.
    """
    q = np.empty(4) if out is None else out
    m00, m11, m22 = R[0, 0], R[1, 1], R[2, 2]
    tr = m00 + m11 + m22
    if tr > 0.0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q[3] = 0.25 * s
        q[0] = (R[2, 1] - R[1, 2]) / s
        q[1] = (R[0, 2] - R[2, 0]) / s
        q[2] = (R[1, 0] - R[0, 1]) / s
    elif m00 > m11 and m00 > m22:
        s = 2.0 * np.sqrt(1.0 + m00 - m11 - m22)
        q[3] = (R[2, 1] - R[1, 2]) / s
        q[0] = 0.25 * s
        q[1] = (R[0, 1] + R[1, 0]) / s
        q[2] = (R[0, 2] + R[2, 0]) / s
    elif m11 > m22:
        s = 2.0 * np.sqrt(1.0 + m11 - m00 - m22)
        q[3] = (R[0, 2] - R[2, 0]) / s
        q[0] = (R[0, 1] + R[1, 0]) / s
        q[1] = 0.25 * s
        q[2] = (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * np.sqrt(1.0 + m22 - m00 - m11)
        q[3] = (R[1, 0] - R[0, 1]) / s
        q[0] = (R[0, 2] + R[2, 0]) / s
        q[1] = (R[1, 2] + R[2, 1]) / s
        q[2] = 0.25 * s
    if q[3] < 0.0:
        np.negative(q, out=q)
    q /= np.linalg.norm(q)
    return q


def matrix_from_quaternion(q: np.ndarray) -> np.ndarray:
    """Rotation matrix, shape (3, 3), of a quaternion (x, y, z, w) (normalised first)."""
    x, y, z, w = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """Rotation vector (axis × angle, rad), shape (3,), of a rotation matrix, shape (3, 3)."""
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    c = min(1.0, max(-1.0, c))
    angle = float(np.arccos(c))
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if angle < 1e-7:
        return 0.5 * w
    if angle > np.pi - 1e-4:
        # near π: axis from the diagonal of (R + I) / 2 = a aᵀ
        B = 0.5 * (R + np.eye(3))
        k = int(np.argmax(np.diag(B)))
        axis = B[:, k] / np.sqrt(max(B[k, k], 1e-12))
        if np.dot(axis, w) < 0:
            axis = -axis
        return axis * angle
    return w * (angle / (2.0 * np.sin(angle)))

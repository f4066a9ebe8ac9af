"""Inverse kinematics of the tool frame on the driver's Pinocchio model (damped least squares).

For bringing the arm to a task's start posture (``wamctl demo``, scripted sessions): the
joint move is then planned in joint space, where the path is predictable, instead of letting
a Cartesian attractor wander through the null space from the folded home pose.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from wamctl.dynamics.rotations import rotation_vector
from wamctl.errors import ConfigurationError

__all__ = ["READY_POSE", "tool_ik"]

#: A mid-workspace, elbow-up posture of the WAM 7-DOF (the IK's default seed) [rad].
READY_POSE = (0.0, 0.6, 0.0, 1.8, 0.0, 0.4, 0.0)


def tool_ik(dynamics: Any, position: Any, orientation: Any = None, q0: Any = None, *,
            iterations: int = 300, tolerance: float = 1e-6, damping: float = 1e-4) -> np.ndarray:
    """Joint angles, shape (7,), that put the tool at ``position`` (and ``orientation``).

    Parameters
    ----------
    dynamics : WamDynamics
    position : array_like, shape (3,)
        Base frame [m].
    orientation : array_like, shape (3, 3), optional
        Tool orientation (base <- tool); position only if omitted.
    q0 : array_like, shape (7,), optional
        Seed (default :data:`READY_POSE`); the solution stays in its branch.
    iterations, tolerance, damping : int, float, float

    Raises
    ------
    ConfigurationError
        The pose was not reached within 1 mm / 1 mrad (out of reach or against the limits).
    """
    from wamctl.models.config import JOINT_LIMITS

    lim = np.asarray(JOINT_LIMITS, dtype=float)[:7]
    p = np.asarray(position, dtype=float).reshape(3)
    R = None if orientation is None else np.asarray(orientation, dtype=float).reshape(3, 3)
    q = np.array(READY_POSE if q0 is None else q0, dtype=float).reshape(7)
    data = dynamics.new_data()
    rows = 3 if R is None else 6
    e = np.zeros(rows)
    for _ in range(int(iterations)):
        T = dynamics.tool_pose(q, data)
        e[:3] = p - T[:3, 3]
        if R is not None:
            e[3:] = rotation_vector(R @ T[:3, :3].T)
        if float(e @ e) < tolerance * tolerance:
            break
        J = dynamics.jacobian(q, data)[:rows]
        dq = J.T @ np.linalg.solve(J @ J.T + damping * np.eye(rows), e)
        q = np.clip(q + dq, lim[:, 0] + 1e-3, lim[:, 1] - 1e-3)
    if np.linalg.norm(e[:3]) > 1e-3 or (R is not None and np.linalg.norm(e[3:]) > 1e-3):
        raise ConfigurationError(
            f"no joint angles put the tool at {np.round(p, 3).tolist()}: position error "
            f"{np.linalg.norm(e[:3]):.4f} m" + ("" if R is None else
                                                 f", orientation {np.linalg.norm(e[3:]):.4f} rad"))
    return q

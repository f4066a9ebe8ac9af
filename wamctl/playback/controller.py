"""The controller of one movement primitive in playback: an attractor on the spaces it owns.

An MP of the library controls some of the tool's task variables — position, orientation —
and leaves the rest free (paper, "Setting": an MP drives *its* task variables to its goal).
Per tick, with the tool Jacobian ``J`` (6 × n, base axes, at the tool) and the measured
joint velocities ``dq``::

    v*  = gain · e + ki · ∫e  on the controlled rows (position error; orientation error as a
          rotation vector), norm-limited;  0 on the free rows. The integral (clamped, reset
          when the MP starts) removes the steady error that joint friction and the model's
          mismatch leave against a pure spring — the arrival at a goal is what the next
          transition classifier waits for.
    F   = D (v* − J dq) + F_c                   F_c: the MP's constant tool-frame wrench, in
                                                base axes (e.g. the bulb's upward pull)
    τ   = Jᵀ F − null_damping · N dq + τ_limits + g(q)

So a free row is only damped (it moves when pushed, e.g. by the constant force when the bulb
comes loose), a controlled row is a spring-damper to the goal, and the hand is commanded by
the play mode, not here. ``N dq`` is computed on the vector (an m × m solve), as in
:class:`wamctl.control.TaskSpaceAttractor`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from wamctl.control.state import ControlState
from wamctl.dynamics.rotations import rotation_vector

__all__ = ["MPController"]


class MPController:
    """Attractor on the controlled task rows of one MP, damping on the others.

    Parameters
    ----------
    dynamics : WamDynamics
    position : array (3,) or None
        Goal tool position in the base frame [m]; None: position free.
    orientation : array (3, 3) or None
        Goal tool orientation; None: orientation free.
    force, torque : array (3,) or None
        Constant wrench in the tool frame [N, N·m].
    gain : float
        Attractor rate [1/s].
    max_speed, max_angular_speed : float
    damping, angular_damping, null_damping : float
        ``D`` of the position rows [N·s/m], of the orientation rows when the orientation is
        controlled [N·m·s/rad], and the null-space joint damping [N·m·s/rad].
    free_angular_damping : float
        ``D`` of the orientation rows when the orientation is free.
    joint_limits : array (n, 2), optional
    limit_margin, limit_gain : float
    integral_gain : float
        ``ki`` [1/s] of the integral term (0: a pure spring-damper).
    max_integral_speed, max_integral_angular_speed : float
        Clamp of ``ki · ∫e`` [m/s, rad/s] (so its force is at most ``D`` times that).
    """

    def __init__(self, dynamics: Any, *, position: Any = None, orientation: Any = None,
                 force: Any = None, torque: Any = None, gain: float = 3.0,
                 max_speed: float = 0.25, max_angular_speed: float = 0.8,
                 damping: float = 150.0, angular_damping: float = 6.0,
                 free_angular_damping: float = 3.0,
                 null_damping: float = 0.5, joint_limits: Any = None,
                 limit_margin: float = 0.15, limit_gain: float = 20.0,
                 integral_gain: float = 2.0, max_integral_speed: float = 0.05,
                 max_integral_angular_speed: float = 0.15) -> None:
        self.dynamics = dynamics
        self.data = dynamics.new_data() if hasattr(dynamics, "new_data") else None
        n = int(getattr(dynamics, "nq", 7))
        self.n = n
        self.goal_position = None if position is None else np.array(position, float).reshape(3)
        self.goal_orientation = (None if orientation is None
                                 else np.array(orientation, float).reshape(3, 3))
        self.wrench = np.zeros(6)
        if force is not None:
            self.wrench[:3] = np.asarray(force, float).reshape(3)
        if torque is not None:
            self.wrench[3:] = np.asarray(torque, float).reshape(3)
        self.has_wrench = bool(np.any(self.wrench))
        self.gain = float(gain)
        self.max_speed = float(max_speed)
        self.max_angular_speed = float(max_angular_speed)
        # a free orientation is damped more lightly than a controlled one: heavy damping of
        # the tool's rotation while only the position is driven makes the arm unfold from a
        # folded pose through the null space (measured from the WAM's home pose)
        rot = angular_damping if self.goal_orientation is not None else free_angular_damping
        self.D = np.array([damping] * 3 + [rot] * 3, dtype=float)
        self.null_damping = float(null_damping)
        if joint_limits is None:
            from wamctl.models.config import JOINT_LIMITS

            joint_limits = np.asarray(JOINT_LIMITS)[:n]
        self.joint_limits = np.asarray(joint_limits, float).reshape(n, 2)
        self.limit_margin = float(limit_margin)
        self.limit_gain = float(limit_gain)
        self.integral_gain = float(integral_gain)
        self.max_integral = np.array([max_integral_speed] * 3 + [max_integral_angular_speed] * 3)
        self._integral = np.zeros(6)
        self._v = np.zeros(6)
        self._F = np.zeros(6)
        self._wb = np.zeros(6)
        self.out = np.zeros(n)
        self.position_error = 0.0 if self.goal_position is None else np.inf
        self.orientation_error = 0.0 if self.goal_orientation is None else np.inf

    def reset(self) -> None:
        """Forget the integral (the MP starts again)."""
        self._integral[:] = 0.0

    @property
    def controls_arm(self) -> bool:
        return self.goal_position is not None or self.goal_orientation is not None

    def update(self, state: ControlState, T: np.ndarray | None = None) -> np.ndarray:
        """Torques, shape (n,); ``T`` the tool pose of ``state.q`` if already computed."""
        q, dq = state.q, state.dq
        dyn, data = self.dynamics, self.data
        if T is None:
            T = dyn.tool_pose(q, data) if data is not None else dyn.tool_pose(q)
        J = dyn.jacobian(q, data) if data is not None else dyn.jacobian(q)
        v = self._v
        v[:] = 0.0
        ki, acc, dt = self.integral_gain, self._integral, state.period
        if self.goal_position is not None:
            e = self.goal_position - T[:3, 3]
            self.position_error = float(np.linalg.norm(e))
            v[:3] = self.gain * e
            s = float(np.linalg.norm(v[:3]))
            if s > self.max_speed:
                v[:3] *= self.max_speed / s
            elif ki > 0.0:  # integrate near the goal only (no wind-up on the way)
                acc[:3] += ki * dt * e
                np.clip(acc[:3], -self.max_integral[:3], self.max_integral[:3], out=acc[:3])
                v[:3] += acc[:3]
        if self.goal_orientation is not None:
            e = rotation_vector(self.goal_orientation @ T[:3, :3].T)
            self.orientation_error = float(np.linalg.norm(e))
            v[3:] = self.gain * e
            s = float(np.linalg.norm(v[3:]))
            if s > self.max_angular_speed:
                v[3:] *= self.max_angular_speed / s
            elif ki > 0.0:
                acc[3:] += ki * dt * e
                np.clip(acc[3:], -self.max_integral[3:], self.max_integral[3:], out=acc[3:])
                v[3:] += acc[3:]
        Jdq = J @ dq
        F = self._F
        np.subtract(v, Jdq, out=F)
        F *= self.D
        if self.has_wrench:
            R = T[:3, :3]
            self._wb[:3] = R @ self.wrench[:3]
            self._wb[3:] = R @ self.wrench[3:]
            F += self._wb
        tau = J.T @ F
        JJt = J @ J.T
        JJt.flat[::7] += 1e-4
        tau -= self.null_damping * (dq - J.T @ np.linalg.solve(JJt, Jdq))
        lo, hi = self.joint_limits[:, 0], self.joint_limits[:, 1]
        m = self.limit_margin
        tau += self.limit_gain * (np.clip(m - (q - lo), 0.0, None)
                                  - np.clip(m - (hi - q), 0.0, None))
        tau += dyn.gravity(q, data) if data is not None else dyn.gravity(q)
        np.add(state.command, tau, out=self.out)
        return self.out

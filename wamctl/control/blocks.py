"""Control blocks: ``update(state) -> command`` in joint torques (N·m), pure numpy.

Controllers *add* their torque to ``state.command`` (the previous block's output), so a list
of controllers sums; :class:`TorqueLimits` saturates what reaches it and refuses NaN. Typical
chains::

    [GravityCompensation(dyn), TorqueLimits()]                      # teach mode: the arm floats
    [JointHold(dyn), TorqueLimits()]                                # PD + gravity at the start pose
    [JointTrajectory(times, positions, dyn), TorqueLimits()]        # play back joint samples
    [TaskSpaceAttractor(dyn, position=p, orientation=R), TorqueLimits()]   # a movement primitive

``dyn`` is a :class:`wamctl.dynamics.WamDynamics` (or anything with ``gravity(q, data)``,
``tool_pose(q, data)`` (4, 4), ``jacobian(q, data)`` (6, n) in LOCAL_WORLD_ALIGNED, and
optionally ``new_data()``). Each block keeps its own Pinocchio data and output buffer.

Gains default to libbarrett's wam7w ``joint_position_control`` (barrett_protocol §7.1); the PID
output is clamped at ``control_signal_limit`` *before* gravity is added, as in libbarrett.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from wamctl.control.state import ControlState
from wamctl.dynamics.rotations import rotation_vector
from wamctl.errors import ConfigurationError, ControlError

__all__ = [
    "CONTINUOUS_TORQUE_WAM7W",
    "CONTROL_SIGNAL_LIMIT_WAM7W",
    "KD_WAM7W",
    "KI_WAM7W",
    "KP_WAM7W",
    "GravityCompensation",
    "JointHold",
    "JointTrajectory",
    "TaskSpaceAttractor",
    "ToolDrift",
    "TorqueLimits",
    "rotation_vector",
]


def _ro(a: Any) -> np.ndarray:
    arr = np.array(a, dtype=float)
    arr.flags.writeable = False
    return arr


#: Joint PID gains, wam7w (libbarrett ``config/wam7w.conf``, barrett_protocol §7.1).
KP_WAM7W = _ro([900, 2500, 600, 500, 50, 50, 8])
KI_WAM7W = _ro([2.5, 5, 2, 0.5, 0.5, 0.5, 0.1])
KD_WAM7W = _ro([10, 20, 5, 2, 0.5, 0.5, 0.05])
#: PID output clamp (N·m), wam7w (§7.1).
CONTROL_SIGNAL_LIMIT_WAM7W = _ro([25, 20, 15, 15, 5, 5, 5])
#: Joint-side continuous torque when one joint is loaded alone (N·m), wam_model §1.5.
CONTINUOUS_TORQUE_WAM7W = _ro([62.6, 84.2, 50.1, 26.8, 6.9, 6.9, 1.36])


def _vec(value: Any, n: int, name: str, *, truncate: bool = True) -> np.ndarray:
    """``value`` as a finite vector of shape (n,); a scalar is broadcast. With ``truncate``
    (gains and limits) a longer vector keeps its first n values (the wam7w defaults on a
    4-DOF arm: J1-J4); a goal is never cut (a 7-joint goal on a 4-joint hold is a mistake)."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = np.full(n, float(a))
    elif truncate and a.ndim == 1 and a.shape[0] > n:
        a = a[:n]
    if a.shape != (n,):
        raise ConfigurationError(f"{name} must have shape ({n},), got {a.shape}")
    if not np.isfinite(a).all():
        raise ConfigurationError(f"{name} must be finite")
    return a.copy()


class _DynBlock:
    def __init__(self, dynamics: Any, n: int | None) -> None:
        self.dynamics = dynamics
        has_data = dynamics is not None and hasattr(dynamics, "new_data")
        self.data = dynamics.new_data() if has_data else None
        nq = getattr(dynamics, "nq", None) if dynamics is not None else None
        self.n = int(n if n is not None else (nq if nq is not None else 7))
        self.out = np.zeros(self.n)

    def _gravity(self, q: np.ndarray) -> np.ndarray:
        if self.data is not None:
            return self.dynamics.gravity(q, self.data)
        return self.dynamics.gravity(q)

    def _pose(self, q: np.ndarray) -> np.ndarray:
        if self.data is not None:
            return self.dynamics.tool_pose(q, self.data)
        return self.dynamics.tool_pose(q)

    def _jacobian(self, q: np.ndarray) -> np.ndarray:
        if self.data is not None:
            return self.dynamics.jacobian(q, self.data)
        return self.dynamics.jacobian(q)


class GravityCompensation(_DynBlock):
    """Adds the model's gravity torque ``scale * g(q)``: the arm floats (teach mode).

    Parameters
    ----------
    dynamics : WamDynamics
        Gravity model (payload included via ``set_payload``).
    scale : float
        Fraction of the model gravity to apply (1.0 = full).
    """

    def __init__(self, dynamics: Any, *, scale: float = 1.0, n: int | None = None) -> None:
        super().__init__(dynamics, n)
        self.scale = float(scale)

    def update(self, state: ControlState) -> np.ndarray:
        g = self._gravity(state.q)
        np.multiply(g, self.scale, out=self.out)
        self.out += state.command
        return self.out


class JointHold(_DynBlock):
    """PID to a joint goal (libbarrett's joint position control) + gravity.

    ``u = clip(kp (q* - q) + ki ∫(q* - q) + kd (dq* - dq), ±limit) + g(q)``. The integral
    stops growing while the PID output is clamped (anti-windup).

    Parameters
    ----------
    dynamics : WamDynamics or None
        Gravity model; ``None`` gives a pure PID.
    q_goal : array, shape (n,), optional
        Goal; ``None`` holds the pose of the first tick.
    kp, ki, kd : array, shape (n,)
        Gains (N·m/rad, N·m/(rad·s), N·m·s/rad); wam7w defaults.
    limit : array, shape (n,)
        PID output clamp (N·m); wam7w ``control_signal_limit``.
    n : int, optional
        Number of joints (default: the model's).
    """

    def __init__(
        self,
        dynamics: Any = None,
        q_goal: np.ndarray | None = None,
        *,
        kp: Any = KP_WAM7W,
        ki: Any = KI_WAM7W,
        kd: Any = KD_WAM7W,
        limit: Any = CONTROL_SIGNAL_LIMIT_WAM7W,
        n: int | None = None,
    ) -> None:
        if n is None and q_goal is not None:
            n = len(q_goal)
        super().__init__(dynamics, n)
        n = self.n
        self.kp = _vec(kp, n, "kp")
        self.ki = _vec(ki, n, "ki")
        self.kd = _vec(kd, n, "kd")
        self.limit = _vec(limit, n, "limit")
        self.goal = np.zeros(n)
        self.goal_velocity = np.zeros(n)
        self._fixed_goal = q_goal is not None
        if q_goal is not None:
            self.goal[:] = _vec(q_goal, n, "q_goal", truncate=False)
        self.integral = np.zeros(n)
        self.error = np.zeros(n)
        self._u = np.zeros(n)
        self._tmp = np.zeros(n)

    def set_goal(self, q_goal: np.ndarray, dq_goal: np.ndarray | None = None) -> None:
        """Move the goal (and its velocity feed-forward), shape (n,)."""
        self.goal[:] = q_goal
        self.goal_velocity[:] = 0.0 if dq_goal is None else dq_goal
        self._fixed_goal = True

    def reset(self, state: ControlState) -> None:
        if not self._fixed_goal:
            self.goal[:] = state.q
        self.integral[:] = 0.0

    def hold_here(self, state: ControlState) -> None:
        """Hold the pose of this tick from now on (goal := q, no feed-forward, integral reset)."""
        self.set_goal(state.q)
        self.integral[:] = 0.0

    def _pid(self, state: ControlState) -> np.ndarray:
        np.subtract(self.goal, state.q, out=self.error)
        u, tmp = self._u, self._tmp
        np.multiply(self.kp, self.error, out=u)
        np.subtract(self.goal_velocity, state.dq, out=tmp)
        tmp *= self.kd
        u += tmp
        np.multiply(self.ki, self.integral, out=tmp)
        u += tmp
        # anti-windup: integrate only the joints whose output is inside the clamp
        inside = np.abs(u) < self.limit
        self.integral += np.where(inside, self.error * state.period, 0.0)
        np.clip(u, -self.limit, self.limit, out=u)
        return u

    def update(self, state: ControlState) -> np.ndarray:
        out = self.out
        np.add(state.command, self._pid(state), out=out)
        if self.dynamics is not None:
            out += self._gravity(state.q)
        return out


class JointTrajectory(JointHold):
    """Plays back a recorded joint trajectory with PID + gravity (hold the last sample).

    Parameters
    ----------
    times : array, shape (m,)
        Sample times (s), strictly increasing; playback time 0 is the first tick.
    positions : array, shape (m, n)
        Joint positions (rad).
    dynamics : WamDynamics or None
        Gravity model.
    max_start_error : float
        Refuse (ControlError on the first tick) if the arm is farther than this (rad, any
        joint) from the first sample: playback would start with a jump.
    time_scale : float
        > 1 plays slower.
    **gains
        ``kp``, ``ki``, ``kd``, ``limit`` as for :class:`JointHold`.
    """

    def __init__(
        self,
        times: np.ndarray,
        positions: np.ndarray,
        dynamics: Any = None,
        *,
        max_start_error: float = 0.2,
        time_scale: float = 1.0,
        **gains: Any,
    ) -> None:
        t = np.asarray(times, dtype=float)
        p = np.asarray(positions, dtype=float)
        if t.ndim != 1 or p.ndim != 2 or p.shape[0] != t.shape[0] or t.shape[0] < 2:
            raise ConfigurationError(
                f"need times (m,) and positions (m, n), m >= 2; got {t.shape}, {p.shape}")
        if not np.all(np.diff(t) > 0):
            raise ConfigurationError("trajectory times must be strictly increasing")
        if not (np.isfinite(t).all() and np.isfinite(p).all()):
            raise ConfigurationError("trajectory must be finite")
        super().__init__(dynamics, p[0], n=p.shape[1], **gains)
        self.times = t - t[0]
        self.positions = p.copy()
        self.velocities = np.zeros_like(p)
        self.velocities[:-1] = np.diff(p, axis=0) / np.diff(self.times)[:, None]
        self.max_start_error = float(max_start_error)
        self.time_scale = float(time_scale)
        self._t0 = 0.0
        self.done = False

    @property
    def duration(self) -> float:
        return float(self.times[-1] * self.time_scale)

    def reset(self, state: ControlState) -> None:
        err = float(np.max(np.abs(state.q - self.positions[0])))
        if err > self.max_start_error:
            raise ControlError(
                f"arm is {err:.3f} rad from the trajectory's first sample "
                f"(max_start_error {self.max_start_error}); move there first"
            )
        self._t0 = state.t
        self.done = False
        super().reset(state)
        self.goal[:] = self.positions[0]

    def update(self, state: ControlState) -> np.ndarray:
        tp = (state.t - self._t0) / self.time_scale
        if tp >= self.times[-1]:
            self.goal[:] = self.positions[-1]
            self.goal_velocity[:] = 0.0
            self.done = True
        else:
            i = int(np.searchsorted(self.times, tp, side="right")) - 1
            i = max(i, 0)
            a = (tp - self.times[i]) / (self.times[i + 1] - self.times[i])
            np.subtract(self.positions[i + 1], self.positions[i], out=self.goal)
            self.goal *= a
            self.goal += self.positions[i]
            np.multiply(self.velocities[i], 1.0 / self.time_scale, out=self.goal_velocity)
        return super().update(state)


class TaskSpaceAttractor(_DynBlock):
    """Linear attractor to a tool goal in a reference frame: what a movement primitive runs.

    The goal is attracting in task space: the desired task velocity is
    ``v* = gain · (x* - x)`` (norm-limited to ``max_speed`` / ``max_angular_speed``) and the
    arm is pushed towards it through the Jacobian transpose,
    ``τ = J_tᵀ D (v* - J_t dq) + N (-null_damping · dq) + τ_limits + g(q)``
    with ``N = I - J_t⁺ J_t`` (damped pseudo-inverse) and ``τ_limits`` a spring pushing away
    from joint limits inside ``limit_margin``. The effective Cartesian stiffness is
    ``D · gain``.

    Task dimensions: position (3) and either the full orientation (3) or a single wrist
    angle (joint 7, 1), or position only.

    Parameters
    ----------
    dynamics : WamDynamics
        Kinematics (``tool_pose``, ``jacobian``) and gravity.
    position : array, shape (3,)
        Goal tool position in ``frame`` (m).
    orientation : array, shape (3, 3), optional
        Goal tool orientation in ``frame``.
    wrist_angle : float, optional
        Goal of joint 7 (rad) instead of a full orientation.
    frame : array, shape (4, 4), or callable () -> (4, 4), optional
        World ← reference frame of the goal (e.g. an object's tracked pose); identity if
        omitted.
    gain : float
        Attractor rate (1/s).
    max_speed, max_angular_speed : float
        Limits of ``v*`` (m/s, rad/s).
    damping, angular_damping, wrist_damping : float
        ``D`` for the position (N·s/m), orientation (N·m·s/rad) and wrist rows.
    null_damping : float
        Joint damping in the null space (N·m·s/rad).
    joint_limits : array, shape (n, 2), optional
        Lower/upper joint limits (rad) for the avoidance term; default
        ``wamctl.models.config.JOINT_LIMITS``.
    limit_margin, limit_gain : float
        Avoidance acts within ``limit_margin`` rad of a limit with ``limit_gain`` N·m/rad.
    gravity : bool
        Add ``g(q)``.
    tolerance : float
        Position (m) and orientation (rad) error below which :attr:`converged` is True.
    """

    def __init__(
        self,
        dynamics: Any,
        *,
        position: np.ndarray,
        orientation: np.ndarray | None = None,
        wrist_angle: float | None = None,
        frame: np.ndarray | Callable[[], np.ndarray] | None = None,
        gain: float = 2.0,
        max_speed: float = 0.3,
        max_angular_speed: float = 1.0,
        damping: float = 150.0,
        angular_damping: float = 3.0,
        wrist_damping: float = 0.3,
        null_damping: float = 0.5,
        joint_limits: np.ndarray | None = None,
        limit_margin: float = 0.15,
        limit_gain: float = 20.0,
        gravity: bool = True,
        tolerance: float = 0.005,
        n: int | None = None,
    ) -> None:
        super().__init__(dynamics, n)
        if orientation is not None and wrist_angle is not None:
            raise ConfigurationError("give orientation or wrist_angle, not both")
        self.goal_position = np.array(position, dtype=float).reshape(3)
        self.goal_orientation = (
            None if orientation is None else np.array(orientation, dtype=float).reshape(3, 3))
        self.wrist_angle = None if wrist_angle is None else float(wrist_angle)
        self.frame = frame
        self.gain = float(gain)
        self.max_speed = float(max_speed)
        self.max_angular_speed = float(max_angular_speed)
        n = self.n
        has_rot = self.goal_orientation is not None
        has_wrist = self.wrist_angle is not None
        rows = 3 + (3 if has_rot else 0) + (1 if has_wrist else 0)
        self.m = rows
        self.D = np.empty(rows)
        self.D[:3] = damping
        if self.goal_orientation is not None:
            self.D[3:6] = angular_damping
        if self.wrist_angle is not None:
            self.D[3] = wrist_damping
        self.null_damping = float(null_damping)
        if joint_limits is None:
            from wamctl.models.config import JOINT_LIMITS

            joint_limits = np.asarray(JOINT_LIMITS)[:n]
        self.joint_limits = np.asarray(joint_limits, dtype=float).reshape(n, 2)
        self.limit_margin = float(limit_margin)
        self.limit_gain = float(limit_gain)
        self.use_gravity = bool(gravity)
        self.tolerance = float(tolerance)
        self._J = np.zeros((rows, n))
        self._err = np.zeros(rows)
        self.position_error = np.inf
        self.orientation_error = np.inf if (has_rot or has_wrist) else 0.0

    def goal_in_world(self) -> tuple[np.ndarray, np.ndarray | None]:
        """Goal position (3,) and orientation (3, 3) or None, in the world frame."""
        F = self.frame() if callable(self.frame) else self.frame
        if F is None:
            return self.goal_position, self.goal_orientation
        F = np.asarray(F, dtype=float)
        p = F[:3, :3] @ self.goal_position + F[:3, 3]
        R = None if self.goal_orientation is None else F[:3, :3] @ self.goal_orientation
        return p, R

    @property
    def converged(self) -> bool:
        return self.position_error < self.tolerance and self.orientation_error < 4 * self.tolerance

    def _limit_torque(self, q: np.ndarray) -> np.ndarray:
        lo, hi = self.joint_limits[:, 0], self.joint_limits[:, 1]
        m = self.limit_margin
        push_up = np.clip(m - (q - lo), 0.0, None)
        push_down = np.clip(m - (hi - q), 0.0, None)
        return self.limit_gain * (push_up - push_down)

    def update(self, state: ControlState) -> np.ndarray:
        q, dq = state.q, state.dq
        T = self._pose(q)
        Jfull = self._jacobian(q)
        p_goal, R_goal = self.goal_in_world()
        J, err = self._J, self._err
        J[:3] = Jfull[:3]
        err[:3] = p_goal - T[:3, 3]
        self.position_error = float(np.linalg.norm(err[:3]))
        if R_goal is not None:
            J[3:6] = Jfull[3:6]
            err[3:6] = rotation_vector(R_goal @ T[:3, :3].T)
            self.orientation_error = float(np.linalg.norm(err[3:6]))
        elif self.wrist_angle is not None:
            J[3] = 0.0
            J[3, self.n - 1] = 1.0
            err[3] = self.wrist_angle - q[self.n - 1]
            self.orientation_error = abs(float(err[3]))
        v = self.gain * err
        s = float(np.linalg.norm(v[:3]))
        if s > self.max_speed:
            v[:3] *= self.max_speed / s
        if self.m > 3:
            s = float(np.linalg.norm(v[3:]))
            if s > self.max_angular_speed:
                v[3:] *= self.max_angular_speed / s
        Jdq = J @ dq
        F = self.D * (v - Jdq)
        tau = J.T @ F
        # null space: N dq = dq - J⁺ J dq with the damped pseudo-inverse J⁺ = Jᵀ (J Jᵀ + λI)⁻¹,
        # evaluated on the vector (an m×m solve) instead of forming J⁺ and the n×n N
        JJt = J @ J.T
        JJt.flat[:: self.m + 1] += 1e-4
        tau -= self.null_damping * (dq - J.T @ np.linalg.solve(JJt, Jdq))
        tau += self._limit_torque(q)
        if self.use_gravity:
            tau += self._gravity(q)
        np.add(state.command, tau, out=self.out)
        return self.out


class TorqueLimits:
    """Saturation before packing; refuses non-finite commands.

    Parameters
    ----------
    limits : array, shape (n,)
        Per-joint symmetric limit (N·m); default the continuous joint torques (wam_model
        §1.5).
    j2pt : array, shape (n, n), optional
        Joint torque → puck units (``diag(IPNM) · j2mt``). With ``puck_limit``, the whole
        command is scaled down (direction kept) so that no puck value exceeds the limit —
        e.g. TL1 = 4731 to stay clear of the safety puck's torque fault.
    puck_limit : float, optional
        See ``j2pt``.

    Raises
    ------
    ControlError
        From :meth:`update`, for a NaN / infinite / misshapen command.
    """

    def __init__(self, limits: Any = CONTINUOUS_TORQUE_WAM7W, *, j2pt: np.ndarray | None = None,
                 puck_limit: float | None = None, n: int | None = None) -> None:
        lim = np.asarray(limits, dtype=float)
        n = n if n is not None else (lim.shape[0] if lim.ndim else 7)
        self.limits = _vec(lim, n, "limits")
        if np.any(self.limits < 0):
            raise ConfigurationError("torque limits must be >= 0")
        self.n = n
        self.j2pt = None if j2pt is None else np.asarray(j2pt, dtype=float).reshape(n, n)
        self.puck_limit = None if puck_limit is None else float(puck_limit)
        if (self.j2pt is None) != (self.puck_limit is None):
            raise ConfigurationError("give j2pt and puck_limit together")
        self.out = np.zeros(n)
        self.saturated = 0  # ticks in which anything was clipped

    def update(self, state: ControlState) -> np.ndarray:
        cmd = state.command
        if cmd.shape != (self.n,):
            raise ControlError(f"torque command has shape {cmd.shape}, expected ({self.n},)")
        if not np.isfinite(cmd).all():
            raise ControlError(f"non-finite torque command {cmd!r}")
        out = self.out
        np.clip(cmd, -self.limits, self.limits, out=out)
        clipped = not np.array_equal(out, cmd)
        if self.j2pt is not None:
            pt = self.j2pt @ out
            peak = float(np.max(np.abs(pt)))
            if peak > self.puck_limit:
                out *= self.puck_limit / peak
                clipped = True
        if clipped:
            self.saturated += 1
        return out


class ToolDrift(_DynBlock):
    """A probe, not a controller: tracks the tool's largest displacement from its start.

    Passes ``state.command`` through unchanged. The start is the first tick on which the arm
    is powered (``state.armed``: the safety module ACTIVE, or no safety polling). Forward
    kinematics every ``every`` ticks.

    Attributes
    ----------
    start : ndarray, shape (3,)
        Tool position at the start (m).
    max_drift : float
        Largest distance from ``start`` seen (m).
    last_drift : float
        Distance at the last evaluated tick (m).
    started : bool
        Whether the start was taken.
    """

    def __init__(self, dynamics: Any, *, every: int = 1, n: int | None = None) -> None:
        super().__init__(dynamics, n)
        self.every = max(1, int(every))
        self.start = np.zeros(3)
        self.max_drift = 0.0
        self.last_drift = 0.0
        self.started = False

    def reset(self, state: ControlState) -> None:
        self.max_drift = 0.0
        self.last_drift = 0.0
        self.started = False

    def update(self, state: ControlState) -> np.ndarray:
        if not self.started:
            if getattr(state, "armed", True):
                self.start[:] = self._pose(state.q)[:3, 3]
                self.started = True
        elif state.tick % self.every == 0:
            d = float(np.linalg.norm(self._pose(state.q)[:3, 3] - self.start))
            self.last_drift = d
            if d > self.max_drift:
                self.max_drift = d
        return state.command

"""A fake robot io for unit tests of the control layer (no bus, no emulator).

:class:`FakeArm` behaves like ``wamctl.robot.LowLevelWam`` from the loop's point of view:
``update(timeout)`` advances its own little physics by one control period with the torque
latched so far (like the lockstep emulator), quantises the positions like a 4096-count
encoder, and returns a reading; ``command_torques`` latches; ``safe_stop`` zeroes torques and
goes IDLE. Faults are injected by attributes: missing replies, a safety MODE, a torque fault
level (like the safety puck's TL2), a hang.

The physics is either a Pinocchio forward-dynamics model (:class:`WamDynamics`-like object
with ``.model``) or, without one, ``n`` independent unit-inertia pendulums
(:class:`PendulumModel`, which also serves as the blocks' "dynamics").
"""

from __future__ import annotations

import threading

import numpy as np

from wamctl.control.state import SAFETY_ACTIVE, SAFETY_IDLE

__all__ = ["FakeArm", "FakeReading", "PendulumModel"]


class PendulumModel:
    """``n`` independent pendulums: ``g(q) = m_gl * sin(q)``; a dynamics stand-in.

    ``tool_pose`` puts a point at ``(sum cos q, sum sin q, 0)`` and ``jacobian`` is its
    derivative (rows 3-5 zero): enough to exercise code paths, not a real arm.
    """

    def __init__(self, n: int = 7, m_gl: np.ndarray | float = 5.0, inertia: float = 0.1) -> None:
        self.nq = int(n)
        self.m_gl = np.broadcast_to(np.asarray(m_gl, dtype=float), (self.nq,)).copy()
        self.inertia = float(inertia)

    def gravity(self, q: np.ndarray, data: object = None) -> np.ndarray:
        return self.m_gl * np.sin(q)

    def tool_pose(self, q: np.ndarray, data: object = None) -> np.ndarray:
        T = np.eye(4)
        T[0, 3] = np.cos(q).sum()
        T[1, 3] = np.sin(q).sum()
        return T

    def jacobian(self, q: np.ndarray, data: object = None) -> np.ndarray:
        J = np.zeros((6, self.nq))
        J[0] = -np.sin(q)
        J[1] = np.cos(q)
        return J


class FakeReading:
    __slots__ = ("counts", "dq", "missing", "n_missing", "q", "safety_mode", "t", "tick")

    def __init__(self, n: int) -> None:
        self.q = np.zeros(n)
        self.counts = np.zeros(n)
        self.dq = np.zeros(n)
        self.missing = np.zeros(n, dtype=bool)
        self.n_missing = 0
        self.safety_mode: int | None = SAFETY_ACTIVE
        self.t = 0.0
        self.tick = 0


class FakeArm:
    """A robot io with its own physics, stepped one period per ``update`` (lockstep-like).

    Parameters
    ----------
    n : int
        Joints (7 with a Pinocchio model).
    model : object, optional
        Something with ``.model`` (a ``pinocchio.Model``, e.g. ``WamDynamics``) for rigid-body
        forward dynamics; else :class:`PendulumModel` physics.
    period : float
        Control period (s).
    substeps : int
        Integration steps per period.
    resolution : float or array, shape (n,)
        Position quantisation (rad per count); 0 disables.
    damping : float or array, shape (n,)
        Viscous joint damping (N·m·s/rad).
    q0 : array, shape (n,)
        Start pose.
    poll_safety : bool
        Whether readings carry a safety MODE.
    armature : float or array, shape (n,), optional
        Reflected rotor inertia added to the Pinocchio model (kg·m²).

    Attributes
    ----------
    q, dq : ndarray, shape (n,)
        True state.
    drop : int
        Number of replies missing in each following update (0 = none).
    safety_mode : int
        MODE reported (set to SAFETY_IDLE to inject a fault).
    torque_fault : float or None
        If any commanded |torque| exceeds it, the next reading reports IDLE (like TL2).
    hang : threading.Event or None
        If set to an unset Event, ``update`` blocks on it (a hung bus).
    commands : int
        ``command_torques`` calls.
    safe_stops : int
        ``safe_stop`` calls.
    mode : str
        "torque" or "idle" (after a safe stop torques are ignored).
    """

    def __init__(
        self,
        n: int = 7,
        *,
        model: object = None,
        period: float = 0.002,
        substeps: int = 2,
        resolution: float | np.ndarray = 36.5e-6,
        damping: float | np.ndarray = 0.0,
        q0: np.ndarray | None = None,
        poll_safety: bool = True,
        armature: float | np.ndarray | None = None,
    ) -> None:
        self.n_dof = int(n)
        self.model = model if model is not None else PendulumModel(n)
        pin_model = getattr(self.model, "model", None)
        self._pin = pin_model.copy() if pin_model is not None else None  # never touch the caller's
        if self._pin is not None:
            if armature is not None:
                self._pin.armature[:] = np.broadcast_to(np.asarray(armature, dtype=float), (n,))
            self._data = self._pin.createData()
        self.period = float(period)
        self.substeps = int(substeps)
        self.resolution = np.broadcast_to(np.asarray(resolution, dtype=float), (n,)).copy()
        self.damping = np.broadcast_to(np.asarray(damping, dtype=float), (n,)).copy()
        self.q = np.zeros(n) if q0 is None else np.array(q0, dtype=float)
        self.dq = np.zeros(n)
        self.tau = np.zeros(n)
        self.t = 0.0
        self.reading = FakeReading(n)
        self.poll_safety = poll_safety
        self.drop = 0
        self.safety_mode = SAFETY_ACTIVE
        self.torque_fault: float | None = None
        self.hang: threading.Event | None = None
        self.commands = 0
        self.safe_stops = 0
        self.mode = "torque"
        self.last_command = np.zeros(n)
        self.timeouts: list[float] = []

    def _accel(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        tau_eff = tau - self.damping * dq
        if self._pin is not None:
            import pinocchio as pin

            return np.array(pin.aba(self._pin, self._data, q, dq, tau_eff))
        m = self.model
        return (tau_eff - m.gravity(q)) / m.inertia

    def _step(self) -> None:
        h = self.period / self.substeps
        tau = self.tau if self.mode == "torque" else np.zeros(self.n_dof)
        for _ in range(self.substeps):
            if self.mode == "idle":  # resistive braking
                self.dq *= 0.5
            a = self._accel(self.q, self.dq, tau)
            self.dq += h * a
            self.q += h * self.dq
        self.t += self.period

    def update(self, timeout: float = 0.0015) -> FakeReading:
        if self.hang is not None:
            self.hang.wait()
        self.timeouts.append(timeout)
        self._step()
        r = self.reading
        res = self.resolution
        qm = np.where(res > 0, np.floor(self.q / np.where(res > 0, res, 1.0)) * res, self.q)
        r.missing[:] = False
        if self.drop:
            r.missing[-min(self.drop, self.n_dof):] = True
        keep = ~r.missing
        r.q[keep] = qm[keep]
        r.n_missing = int(r.missing.sum())
        r.safety_mode = self.safety_mode if self.poll_safety else None
        r.t = self.t
        r.tick += 1
        return r

    def command_torques(self, jt: np.ndarray) -> None:
        jt = np.asarray(jt, dtype=float)
        self.commands += 1
        self.last_command[:] = jt
        if self.mode == "torque":
            self.tau[:] = jt
        if self.torque_fault is not None and np.max(np.abs(jt)) > self.torque_fault:
            self.safety_mode = SAFETY_IDLE
            self.mode = "idle"

    def safe_stop(self) -> bool:
        self.safe_stops += 1
        self.tau[:] = 0.0
        self.mode = "idle"
        return True

"""The MuJoCo world of the emulator: WAM + BH8-280 + a scene, seen from the motors.

The pucks of ``sim_bus.firmware`` see *motors*, as real pucks do: the world models the cable
transmissions (motor angle = ``J2MP @ q``; joint torque = ``J2MP.T @ tau_motor``; rotor
inertia reflected through the transmission, wam_model §3.5) and the BH8-280 finger drive
(finger motor = 93.75 (inner + outer), secondary encoder = 50 inner, spread motor =
17.5 spread) with TorqueSwitch breakaway (wam_model §4.7).

Threading: one World = one MjData, owned by one thread. :meth:`World.step` binds the world to
the first thread that steps it and refuses any other (call :meth:`World.bind_thread` to hand
it over explicitly). Getters do not lock; call them from the owning thread.

Cost: the getters write into preallocated arrays (``out=``) or return a fresh small copy; they
never return a view that the next step would change. State getters compute from ``qpos`` /
``qvel`` *after* the step (exact); sensor-like getters (:meth:`World.ft_wrench`,
:meth:`World.ft_accel`, :meth:`World.fingertip_torques`) use MuJoCo's values from the last
step, which lag the state by one physics step (1 ms), like a sampled sensor.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

from sim_bus.physics import params as P
from sim_bus.physics.robot import ARM_ACTUATORS, HAND_ACTUATORS, build_robot_spec
from sim_bus.physics.scenes import EmptyScene, Scene
from wamctl.errors import ConfigurationError, WamError
from wamctl.models import config as C

__all__ = ["PhysicsDivergence", "World"]


class PhysicsDivergence(WamError, RuntimeError):
    """The physics blew up: non-finite state/acceleration, or MuJoCo raised a warning.

    Attributes
    ----------
    time : float
        Simulated time at detection [s].
    warnings : dict[str, int]
        MuJoCo warning name -> count increase since the previous check.
    """

    def __init__(self, message: str, *, time: float = math.nan,
                 warnings: dict[str, int] | None = None) -> None:
        super().__init__(message)
        self.time = time
        self.warnings = dict(warnings or {})


def _as_vec(x: Any, n: int, what: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != (n,):
        raise ConfigurationError(f"{what}: expected shape ({n},), got {a.shape}")
    return a


def _contiguous(adrs: np.ndarray) -> slice | None:
    if len(adrs) and np.all(np.diff(adrs) == 1):
        return slice(int(adrs[0]), int(adrs[0]) + len(adrs))
    return None


class World:
    """MuJoCo world with the motor-side interface the emulated pucks use.

    Parameters
    ----------
    scene : Scene, optional
        What is on the table (:mod:`sim_bus.physics.scenes`); its generator is the world's
        (scene randomisation, tracker noise). Default: an :class:`EmptyScene` with a
        generator seeded 0. By name: :func:`sim_bus.physics.registry.make_world`.
    timestep : float
        Physics step [s] (1 ms: wam_model §6.2).
    hand : bool
        Mount the BH8-280 (else the bare flange; hand methods then raise).
    ft : bool
        Add the wrist F/T sensor (force, torque, accelerometer). Without it
        :meth:`ft_wrench` / :meth:`ft_accel` raise :class:`ConfigurationError`.
    breakaway_torque : float, optional
        TorqueSwitch threshold at the inner joint [N·m]; default
        :data:`sim_bus.physics.params.BREAKAWAY_TORQUE`.
    spec_edit : callable, optional
        ``f(spec)`` called on the MjSpec after the scene is built and before compiling
        (tests and experiments: add an obstacle, change a parameter).

    Raises
    ------
    ConfigurationError
        Bad timestep.

    Notes
    -----
    Initial state: arm at ``config.HOME_WAM7W`` (the zeroing pose), hand open (all hand
    joints 0), zero velocity. World frame = robot base frame (see scenes).
    """

    def __init__(self, scene: Scene | None = None, *, timestep: float = 0.001,
                 hand: bool = True, ft: bool = False,
                 breakaway_torque: float | None = None,
                 spec_edit: Callable[[mujoco.MjSpec], None] | None = None) -> None:
        if not (0 < timestep <= 0.01):
            raise ConfigurationError(f"timestep must be in (0, 0.01] s, got {timestep}")
        if scene is None:
            scene = EmptyScene(np.random.default_rng(0))
        elif not isinstance(scene, Scene):
            raise ConfigurationError(
                f"scene must be a Scene object, got {type(scene).__name__} {scene!r} "
                "(by name: sim_bus.physics.registry.make_world)")
        self.scene = scene
        self.rng = scene.rng
        self.has_hand = bool(hand)
        self.has_ft = bool(ft)
        self.breakaway_torque = float(P.BREAKAWAY_TORQUE if breakaway_torque is None
                                      else breakaway_torque)
        spec = build_robot_spec(hand=hand, ft=ft, timestep=timestep)
        self.scene.build(spec)
        if spec_edit is not None:
            spec_edit(spec)
        self.spec = spec
        self.model: mujoco.MjModel = spec.compile()
        self.data: mujoco.MjData = mujoco.MjData(self.model)
        self._owner: int | None = None
        self._hand_hook = False
        self._step_hooks: tuple[Callable[[World], None], ...] = ()
        self._friction_saved: dict[int, np.ndarray] = {}
        self._bind_ids()
        self.scene.bind(self)
        self.reset()

    # ------------------------------------------------------------------ setup
    def _bind_ids(self) -> None:
        m, d = self.model, self.data
        jid = [m.joint(n).id for n in C.ARM_JOINT_NAMES]
        self._arm_jid = np.array(jid)
        qadr = m.jnt_qposadr[jid]
        vadr = m.jnt_dofadr[jid]
        self._arm_qadr, self._arm_vadr = qadr, vadr
        qs, vs = _contiguous(qadr), _contiguous(vadr)
        if qs is None or vs is None:  # pragma: no cover - the URDF tree guarantees order
            raise ConfigurationError("arm joints are not contiguous in qpos/qvel")
        self._q_arm = d.qpos[qs]
        self._v_arm = d.qvel[vs]
        self._arm_dofs = vs
        aid = [m.actuator(n).id for n in ARM_ACTUATORS]
        a_s = _contiguous(np.array(aid))
        assert a_s is not None
        self._ctrl_arm = d.ctrl[a_s]
        self._arm_tendon_ids = np.array([m.tendon(f"wam_motor{i + 1}_tendon").id for i in range(7)])
        self._arm_tendon_damping0 = m.tendon_damping[self._arm_tendon_ids].copy()
        self._arm_braking = np.zeros(7)
        self._j2mp = np.ascontiguousarray(C.J2MP_WAM7W)
        self._j2mp_T = np.ascontiguousarray(self._j2mp.T)
        self._buf7 = np.empty(7)
        self._v6 = np.empty(6)
        self._tool_bid = int(m.body(C.TOOL_FRAME).id)
        # view onto mjData.warning[].number (cheap to poll; cached: d.warning is slow)
        self._warn_numbers = d.warning.number
        self._warn_zero = bytes(self._warn_numbers.nbytes)
        if self.has_hand:
            hj = [m.joint(n).id for n in C.HAND_JOINT_NAMES]
            hq = _contiguous(m.jnt_qposadr[hj])
            hv = _contiguous(m.jnt_dofadr[hj])
            assert hq is not None and hv is not None
            self._q_hand = d.qpos[hq]
            self._v_hand = d.qvel[hv]
            self._hand_dofs = hv
            names = list(C.HAND_JOINT_NAMES)
            self._inner_i = np.array([names.index(n) for n in C.FINGER_INNER_JOINTS])
            self._outer_i = np.array([names.index(n) for n in C.FINGER_OUTER_JOINTS])
            self._spread_i = names.index(C.SPREAD_JOINTS[0])
            hm = np.zeros((4, len(names)))
            for k in range(3):
                hm[k, self._inner_i[k]] = C.FINGER_MOTOR_RATIO
                hm[k, self._outer_i[k]] = C.FINGER_MOTOR_RATIO
            hm[3, self._spread_i] = C.SPREAD_RATIO
            self._hand_m = hm
            sec = np.zeros((3, len(names)))
            for k in range(3):
                sec[k, self._inner_i[k]] = C.BREAKAWAY_ENCODER_RATIO
            self._hand_sec = sec
            ha = [m.actuator(n).id for n in HAND_ACTUATORS]
            hs = _contiguous(np.array(ha))
            assert hs is not None
            self._ctrl_hand = d.ctrl[hs]
            self._coupling_eq = np.array(
                [m.equality(f"bhand_f{k}_coupling").id for k in (1, 2, 3)])
            self._lock_eq = np.array(
                [m.equality(f"bhand_f{k}_inner_lock").id for k in (1, 2, 3)])
            self._inner_qadr = m.jnt_qposadr[[m.joint(n).id for n in C.FINGER_INNER_JOINTS]]
            self._outer_qadr = m.jnt_qposadr[[m.joint(n).id for n in C.FINGER_OUTER_JOINTS]]
            self._inner_vadr = m.jnt_dofadr[[m.joint(n).id for n in C.FINGER_INNER_JOINTS]]
            self._outer_jid = np.array([m.joint(n).id for n in C.FINGER_OUTER_JOINTS])
            outer_bodies = [m.body(f"bhand_f{k}_outer").id for k in (1, 2, 3)]
            # geom -> finger index (0..2) for geoms on an outer link, else -1
            g2f = np.full(m.ngeom, -1, dtype=int)
            for k, b in enumerate(outer_bodies):
                g2f[m.geom_bodyid == b] = k
            self._geom_finger = g2f
            self._f6 = np.zeros(6)
            self._finger_tendon_ids = np.array(
                [m.tendon(f"bhand_f{k}_tendon").id for k in (1, 2, 3)])
            self._finger_idle = np.zeros(3, dtype=bool)
            m.tendon_frictionloss[self._finger_tendon_ids] = P.WORM_HOLD_FRICTIONLOSS
            self._finger_idle[:] = True  # no torque yet: the worms hold
            self._broken = np.zeros(3, dtype=bool)
            self._armed = np.zeros(3, dtype=bool)
            self._stall = np.zeros(3)
        if self.has_ft:
            self._s_force = self._sensor_slice("ft_force")
            self._s_torque = self._sensor_slice("ft_torque")
            self._s_accel = self._sensor_slice("ft_accel")

    def _sensor_slice(self, name: str) -> slice:
        s = self.model.sensor(name)
        a = int(s.adr[0])
        return slice(a, a + int(s.dim[0]))

    def reset(self) -> None:
        """Reset to the initial state (arm at HOME, hand open, scene initial state)."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self._q_arm[:] = C.HOME_WAM7W
        if self.has_hand:
            self._broken[:] = False
            self._armed[:] = False
            self._stall[:] = 0.0
            self._hand_hook = False
            self._finger_idle[:] = True
            m.tendon_frictionloss[self._finger_tendon_ids] = P.WORM_HOLD_FRICTIONLOSS
            d.eq_active[self._coupling_eq] = 1
            d.eq_active[self._lock_eq] = 0
        self.scene.reset(self)
        mujoco.mj_forward(m, d)

    def bind_thread(self) -> None:
        """Make the calling thread the owner of this world (the only one that may step)."""
        self._owner = threading.get_ident()

    # ------------------------------------------------------------------ stepping
    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return float(self.data.time)

    @property
    def timestep(self) -> float:
        """Physics step [s]."""
        return float(self.model.opt.timestep)

    def _hooks_needed(self) -> bool:
        return bool(self.scene.needs_step_hook or self._hand_hook or self._step_hooks)

    def add_step_hook(self, fn: Callable[[World], None]) -> None:
        """Call ``fn(world)`` after every physics step (after the hand and scene hooks).

        The hook runs in the thread that steps the world (in lockstep with the in-process
        ``sim:`` channel: the driver's control thread, inside its GET P), so it must be
        cheap (µs) and must not block. What it writes (``xfrc_applied``, torques) acts on
        the next step. Hooks run in the order they were added; adding one twice raises.

        Parameters
        ----------
        fn : callable
            ``fn(world) -> None``.

        Raises
        ------
        ConfigurationError
            ``fn`` is already a hook of this world, or not callable.
        """
        if not callable(fn):
            raise ConfigurationError(f"step hook must be callable, got {fn!r}")
        if any(h is fn or h == fn for h in self._step_hooks):
            raise ConfigurationError(f"step hook {fn!r} is already added")
        # a new tuple (not an in-place append): a stepping thread iterates a snapshot
        self._step_hooks = (*self._step_hooks, fn)

    def remove_step_hook(self, fn: Callable[[World], None]) -> None:
        """Stop calling ``fn`` after each step.

        Raises
        ------
        ConfigurationError
            ``fn`` is not a hook of this world.
        """
        hooks = self._step_hooks
        keep = tuple(h for h in hooks if not (h is fn or h == fn))
        if len(keep) == len(hooks):
            raise ConfigurationError(f"step hook {fn!r} is not added")
        self._step_hooks = keep

    @property
    def step_hooks(self) -> tuple[Callable[[World], None], ...]:
        """The user step hooks, in call order."""
        return self._step_hooks

    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps with the torques set so far (held).

        Parameters
        ----------
        n : int
            Number of physics steps (>= 1).

        Raises
        ------
        PhysicsDivergence
            Non-finite acceleration/state, or any MuJoCo warning during these steps.
        ConfigurationError
            Called from a thread that does not own the world, or n < 1.
        """
        tid = threading.get_ident()
        if self._owner is None:
            self._owner = tid
        elif self._owner != tid:
            raise ConfigurationError(
                "World.step called from a thread that does not own this World "
                "(one MjData per thread); call bind_thread() to hand it over")
        if n < 1:
            raise ConfigurationError(f"step(n) needs n >= 1, got {n}")
        m, d = self.model, self.data
        if self._hooks_needed():
            for _ in range(n):
                mujoco.mj_step(m, d)
                if self.has_hand:
                    self._torque_switch()
                if self.scene.needs_step_hook:
                    self.scene.after_step(self)
                for fn in self._step_hooks:
                    fn(self)
        else:
            mujoco.mj_step(m, d, n)
        self._check()

    def _check(self) -> None:
        # MuJoCo itself flags NaN/inf/huge qpos, qvel, qacc (mjWARN_BAD*) and full buffers;
        # autoreset is disabled, so polling the warning counters catches every divergence.
        if self._warn_numbers.tobytes() != self._warn_zero:  # any counter nonzero (fast)
            d = self.data
            names = {mujoco.mjtWarning(i).name: int(c)
                     for i, c in enumerate(self._warn_numbers) if c}
            self._warn_numbers[:] = 0  # report each warning once
            raise PhysicsDivergence(
                f"physics diverged at t={d.time:.4f} s (MuJoCo warnings {names})",
                time=float(d.time), warnings=names)

    # ------------------------------------------------------------------ TorqueSwitch
    def _torque_switch(self) -> None:
        d, m = self.data, self.model
        dt = m.opt.timestep
        qpos, qvel, ctrl = d.qpos, d.qvel, self._ctrl_hand
        for k in range(3):
            if self._broken[k]:
                qi = qpos[self._inner_qadr[k]]
                if ctrl[k] < 0.0 and qpos[self._outer_qadr[k]] <= qi / 3.0 + 1e-4:
                    # clutch re-seats: back on the coupled manifold while opening
                    d.eq_active[self._lock_eq[k]] = 0
                    d.eq_active[self._coupling_eq[k]] = 1
                    self._broken[k] = False
                    self._stall[k] = 0.0
                    self._update_hand_hook()
            elif self._armed[k]:
                if qvel[self._inner_vadr[k]] < P.BREAKAWAY_STALL_SPEED:
                    self._stall[k] += dt
                    if self._stall[k] >= P.BREAKAWAY_STALL_TIME - 1e-12:
                        m.eq_data[self._lock_eq[k], 0] = qpos[self._inner_qadr[k]]
                        d.eq_active[self._coupling_eq[k]] = 0
                        d.eq_active[self._lock_eq[k]] = 1
                        self._broken[k] = True
                        self._update_hand_hook()
                else:
                    self._stall[k] = 0.0

    def finger_broken_away(self) -> np.ndarray:
        """Return which fingers are in TorqueSwitch breakaway.

        Returns
        -------
        ndarray of bool, shape (3,)
        """
        self._need_hand()
        return self._broken.copy()

    # ------------------------------------------------------------------ arm, motor side
    def arm_motor_positions(self, out: np.ndarray | None = None) -> np.ndarray:
        """Motor angles ``J2MP @ q`` [motor rad].

        Parameters
        ----------
        out : ndarray, shape (7,), optional
            Preallocated float64 output (no allocation).

        Returns
        -------
        ndarray, shape (7,)
        """
        if out is None:
            out = np.empty(7)
        np.dot(self._j2mp, self._q_arm, out=out)
        return out

    def arm_motor_velocities(self, out: np.ndarray | None = None) -> np.ndarray:
        """Motor velocities ``J2MP @ qdot`` [motor rad/s].

        Parameters
        ----------
        out : ndarray, shape (7,), optional

        Returns
        -------
        ndarray, shape (7,)
        """
        if out is None:
            out = np.empty(7)
        np.dot(self._j2mp, self._v_arm, out=out)
        return out

    def set_arm_motor_torques(self, tau_m: Any) -> None:
        """Set the 7 motor torques [N·m at the motor], held until changed.

        Joint torque = ``J2MP.T @ tau_m``; each actuator saturates at the peak motor torque.

        Parameters
        ----------
        tau_m : array_like, shape (7,)

        Raises
        ------
        ConfigurationError
            Wrong shape or non-finite value.
        """
        if tau_m.__class__ is list and len(tau_m) == 7:
            # the server's per-tick call: 7 Python floats, checked without an array round trip
            # (same test: the sum of squares must be finite)
            s = 0.0
            try:
                for x in tau_m:
                    s += x * x
            except TypeError:
                s = math.nan  # not numbers: the checked path below says what is wrong
            if math.isfinite(s):
                self._ctrl_arm[:] = tau_m
                return
        t = np.asarray(tau_m, dtype=float)
        if t.shape != (7,) or not math.isfinite(float(np.dot(t, t))):
            raise ConfigurationError(f"arm motor torques must be 7 finite floats, got {t!r}")
        self._ctrl_arm[:] = t

    def set_arm_motor_braking(self, damping: Any) -> None:
        """Add motor-side viscous damping [N·m·s/rad] to each arm motor, held until changed.

        Models the resistive braking of a puck that is not driving its motor (IDLE, RESET, or
        unpowered in E-stop: the windings are shorted). It is applied as MuJoCo tendon damping,
        which the implicit integrator treats implicitly, so any value is stable at any step
        (an explicit torque ``-b·ω`` computed once per control period is not).

        Parameters
        ----------
        damping : array_like, shape (7,)
            Extra damping per motor, ≥ 0; zeros for motors that are driven.
        """
        b = np.asarray(damping, dtype=float)
        if b.shape != (7,) or not np.all(np.isfinite(b)) or np.any(b < 0):
            raise ConfigurationError(f"arm motor braking must be 7 finite values >= 0, got {b!r}")
        if np.array_equal(b, self._arm_braking):
            return
        self._arm_braking[:] = b
        self.model.tendon_damping[self._arm_tendon_ids] = self._arm_tendon_damping0 + b

    # ------------------------------------------------------------------ arm, joint side
    def arm_joint_positions(self, out: np.ndarray | None = None) -> np.ndarray:
        """Joint angles (ground truth, for tests) [rad], shape (7,)."""
        if out is None:
            return self._q_arm.copy()
        out[:] = self._q_arm
        return out

    def arm_joint_velocities(self, out: np.ndarray | None = None) -> np.ndarray:
        """Joint velocities (ground truth) [rad/s], shape (7,)."""
        if out is None:
            return self._v_arm.copy()
        out[:] = self._v_arm
        return out

    def set_arm_joint_positions(self, q: Any) -> None:
        """Teleport the arm to ``q`` with zero velocity everywhere (for tests).

        Parameters
        ----------
        q : array_like, shape (7,)
        """
        q = _as_vec(q, 7, "set_arm_joint_positions")
        self._q_arm[:] = q
        self.data.qvel[:] = 0.0
        self.data.qacc_warmstart[:] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def body_id(self, body: str | int) -> int:
        """Return the MuJoCo id of a body (pass it instead of the name in per-step code).

        Raises
        ------
        ConfigurationError
            No body of that name (or id out of range).
        """
        if isinstance(body, (int, np.integer)):
            if not 0 <= int(body) < self.model.nbody:
                raise ConfigurationError(f"no body with id {body}")
            return int(body)
        try:
            return int(self.model.body(body).id)
        except KeyError:
            raise ConfigurationError(f"no body named {body!r}") from None

    def apply_external_wrench(self, body: str | int, wrench: Any,
                              point: Any = None) -> None:
        """Apply a world-frame wrench (force, torque) to a body, held until changed.

        Written to ``xfrc_applied`` (MuJoCo applies it at the body's COM); with ``point``,
        the force acts at that world point (the torque is shifted to the COM). Allocation
        free for a float64 ``wrench`` of shape (6,) and an integer ``body``.

        Parameters
        ----------
        body : str or int
            Body name (e.g. ``"wam_tool"``, ``"bhand_palm"``, ``"bulb"``) or id
            (:meth:`body_id`).
        wrench : array_like, shape (6,)
            (fx, fy, fz, tx, ty, tz) [N, N·m]; zeros to clear.
        point : array_like, shape (3,), optional
            World point where the force acts [m]; default the body's COM.
        """
        w = _as_vec(wrench, 6, "apply_external_wrench")
        bid = self.body_id(body)
        xf = self.data.xfrc_applied[bid]
        xf[:] = w
        if point is not None:
            c = self.data.xipos[bid]
            rx, ry, rz = point[0] - c[0], point[1] - c[1], point[2] - c[2]
            fx, fy, fz = w[0], w[1], w[2]
            xf[3] += ry * fz - rz * fy
            xf[4] += rz * fx - rx * fz
            xf[5] += rx * fy - ry * fx

    # ------------------------------------------------------------------ ground truth
    def tool_pose(self, out: np.ndarray | None = None) -> np.ndarray:
        """True pose of the tool frame (``config.TOOL_FRAME``), world <- tool, (4, 4).

        From the last forward pass (after :meth:`step`: the state at the start of the last
        step, 1 ms old), like :meth:`body_pose`.

        Parameters
        ----------
        out : ndarray, shape (4, 4), optional
            Preallocated float64 output (its last row is written too).
        """
        return self.body_pose(self._tool_bid, out=out)

    def body_velocity(self, body: str | int, out: np.ndarray | None = None) -> np.ndarray:
        """True twist of a body's frame origin, world frame: (vx, vy, vz, wx, wy, wz).

        Parameters
        ----------
        body : str or int
        out : ndarray, shape (6,), optional

        Returns
        -------
        ndarray, shape (6,)
            Linear [m/s] then angular [rad/s] velocity (from the last forward pass).
        """
        bid = self.body_id(body)
        if out is None:
            out = np.empty(6)
        v = self._v6
        mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_BODY, bid, v, 0)
        out[:3] = v[3:]
        out[3:] = v[:3]
        return out

    def set_body_pose(self, body: str, position: Any, quat: Any = (1.0, 0.0, 0.0, 0.0)) -> None:
        """Teleport a free body (e.g. the scene's ``"object"``) and stop it (ground truth).

        Only this body's free-joint position and velocity change; then a forward pass.

        Parameters
        ----------
        body : str
            A body with a free joint.
        position : array_like, shape (3,)
            World position of the body frame [m].
        quat : array_like, shape (4,)
            Orientation (w, x, y, z), normalised here.

        Raises
        ------
        ConfigurationError
            Unknown body, or the body has no free joint.
        """
        bid = self.body_id(body)
        m = self.model
        jadr = int(m.body_jntadr[bid])
        if jadr < 0 or m.jnt_type[jadr] != mujoco.mjtJoint.mjJNT_FREE:
            raise ConfigurationError(f"body {body!r} has no free joint")
        pos = _as_vec(position, 3, "set_body_pose position")
        q = _as_vec(quat, 4, "set_body_pose quat")
        n = float(np.linalg.norm(q))
        if not math.isfinite(n) or n == 0.0:
            raise ConfigurationError(f"set_body_pose: bad quaternion {quat!r}")
        qa, va = int(m.jnt_qposadr[jadr]), int(m.jnt_dofadr[jadr])
        d = self.data
        d.qpos[qa:qa + 3] = pos
        d.qpos[qa + 3:qa + 7] = q / n
        d.qvel[va:va + 6] = 0.0
        d.qacc_warmstart[va:va + 6] = 0.0
        mujoco.mj_forward(m, d)

    # ------------------------------------------------------------------ scene objects
    def scale_friction(self, factor: float, body: str | None = None) -> list[str]:
        """Scale the sliding friction of a scene object's geoms by ``factor`` (< 1: it slips).

        The originals are kept: the factor always applies to them. ``factor == 1.0`` restores
        and forgets them: for ``body`` only that body's, without ``body`` every geom ever
        scaled (robot bodies scaled by name included) (the fault injector's ``slip``).

        Parameters
        ----------
        factor : float
            Multiplier on the original friction; 1.0 restores it.
        body : str, optional
            Body whose geoms change; default: every geom not on the robot (``wam``/``bhand``
            bodies) nor the world body.

        Returns
        -------
        list of str
            Names of the bodies changed, sorted, each once.
        """
        model = self.model
        saved = self._friction_saved

        def body_of(g: int) -> str:
            return mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY,
                                     int(model.geom_bodyid[g])) or ""

        names = []
        changed = []
        for g in range(model.ngeom):
            bname = body_of(g)
            if body is not None and bname != body:
                continue
            if body is None and (
                bname.startswith(("wam", "bhand", "world")) or model.geom_bodyid[g] == 0
            ):
                continue
            if g not in saved:
                saved[g] = model.geom_friction[g].copy()
            model.geom_friction[g] = saved[g] * factor
            names.append(bname)
            changed.append(g)
        if factor == 1.0:
            if body is None:
                # restore everything ever scaled, robot bodies named explicitly included
                for g, original in saved.items():
                    if g not in changed:
                        model.geom_friction[g] = original
                        names.append(body_of(g))
                saved.clear()
            else:  # only this body's originals are forgotten; others stay restorable
                for g in changed:
                    del saved[g]
        return sorted(set(names))

    @property
    def friction_scaled(self) -> bool:
        """Some geom's friction is scaled by :meth:`scale_friction` (not restored yet)."""
        return bool(self._friction_saved)

    # ------------------------------------------------------------------ hand
    def _need_hand(self) -> None:
        if not self.has_hand:
            raise ConfigurationError("this World has no hand (hand=False)")

    def hand_motor_positions(self, out: np.ndarray | None = None) -> np.ndarray:
        """Hand motor angles [motor rad]: F1-F3 ``93.75 (inner + outer)``, spread ``17.5 s``.

        ``counts = angle * CTS / 2π`` (CTS 4096). Before breakaway this is 125 * inner.

        Parameters
        ----------
        out : ndarray, shape (4,), optional

        Returns
        -------
        ndarray, shape (4,)
        """
        self._need_hand()
        if out is None:
            out = np.empty(4)
        np.dot(self._hand_m, self._q_hand, out=out)
        return out

    def hand_motor_velocities(self, out: np.ndarray | None = None) -> np.ndarray:
        """Hand motor velocities [motor rad/s], shape (4,) (same map as the positions)."""
        self._need_hand()
        if out is None:
            out = np.empty(4)
        np.dot(self._hand_m, self._v_hand, out=out)
        return out

    def hand_secondary_positions(self, out: np.ndarray | None = None) -> np.ndarray:
        """Breakaway (secondary) encoder angles ``50 * inner`` [encoder rad], shape (3,)."""
        self._need_hand()
        if out is None:
            out = np.empty(3)
        np.dot(self._hand_sec, self._q_hand, out=out)
        return out

    def set_hand_motor_torques(self, tau: Any) -> None:
        """Set the 4 hand motor torques (F1, F2, F3, spread) [N·m at the motor], held.

        Positive closes the finger / increases the spread.

        Parameters
        ----------
        tau : array_like, shape (4,)

        Raises
        ------
        ConfigurationError
            No hand, wrong shape or non-finite value.
        """
        self._need_hand()
        t = np.asarray(tau, dtype=float)
        if t.shape != (4,) or not math.isfinite(float(np.dot(t, t))):
            raise ConfigurationError(f"hand motor torques must be 4 finite floats, got {t!r}")
        self._ctrl_hand[:] = t
        # self-locking worm drive: an undriven finger holds (params.WORM_HOLD_FRICTIONLOSS)
        idle = self._finger_idle
        for k in range(3):
            i = bool(-P.WORM_IDLE_TORQUE < t[k] < P.WORM_IDLE_TORQUE)
            if i != idle[k]:
                idle[k] = i
                self.model.tendon_frictionloss[self._finger_tendon_ids[k]] = (
                    P.WORM_HOLD_FRICTIONLOSS if i else P.FINGER_MOTOR_FRICTIONLOSS)
        thr = self.breakaway_torque / C.FINGER_INNER_RATIO
        armed, stall = self._armed, self._stall
        for k in range(3):
            a = bool(t[k] > thr)
            armed[k] = a
            if not a:
                stall[k] = 0.0
        self._update_hand_hook()

    def _update_hand_hook(self) -> None:
        a, b = self._armed, self._broken
        self._hand_hook = bool(a[0] or a[1] or a[2] or b[0] or b[1] or b[2])

    def hand_joint_positions(self, out: np.ndarray | None = None) -> np.ndarray:
        """Hand joint angles (truth), ``config.HAND_JOINT_NAMES`` order [rad], shape (8,)."""
        self._need_hand()
        if out is None:
            return self._q_hand.copy()
        out[:] = self._q_hand
        return out

    def hand_joint_velocities(self, out: np.ndarray | None = None) -> np.ndarray:
        """Hand joint velocities (truth), ``config.HAND_JOINT_NAMES`` order [rad/s], (8,)."""
        self._need_hand()
        if out is None:
            return self._v_hand.copy()
        out[:] = self._v_hand
        return out

    def finger_inner_angles(self, out: np.ndarray | None = None) -> np.ndarray:
        """Inner joint angle of F1, F2, F3 (truth) [rad], shape (3,)."""
        self._need_hand()
        if out is None:
            out = np.empty(3)
        np.take(self._q_hand, self._inner_i, out=out)
        return out

    def finger_inner_velocities(self, out: np.ndarray | None = None) -> np.ndarray:
        """Inner joint velocity of F1, F2, F3 (truth) [rad/s], shape (3,)."""
        self._need_hand()
        if out is None:
            out = np.empty(3)
        np.take(self._v_hand, self._inner_i, out=out)
        return out

    def set_hand_joint_positions(self, inner: Any, spread: float = 0.0) -> None:
        """Teleport the fingers (coupled, outer = inner / 3) and spread; zero velocity.

        Parameters
        ----------
        inner : array_like, shape (3,)
            Inner joint angles [rad].
        spread : float
            Spread angle [rad] (F1 and F2).
        """
        self._need_hand()
        inner = _as_vec(inner, 3, "set_hand_joint_positions")
        q = self._q_hand
        q[self._inner_i] = inner
        q[self._outer_i] = inner * (C.FINGER_INNER_RATIO / C.FINGER_OUTER_RATIO)
        q[[0, 3]] = spread
        d = self.data
        d.eq_active[self._coupling_eq] = 1
        d.eq_active[self._lock_eq] = 0
        self._broken[:] = False
        self._stall[:] = 0.0
        self._update_hand_hook()
        d.qvel[:] = 0.0
        mujoco.mj_forward(self.model, d)

    def fingertip_torques(self, out: np.ndarray | None = None) -> np.ndarray:
        """Torque about each distal (outer) joint from contact loads on the outer link [N·m].

        Positive = the load resists closing (strain gauge above its ≈2000 no-load count).
        This is the quantity the BH8-280 strain gauges measure (wam_model §4.8); the
        firmware turns it into 12-bit counts. Gravity/inertia of the link are not included.

        Parameters
        ----------
        out : ndarray, shape (3,), optional

        Returns
        -------
        ndarray, shape (3,)
        """
        self._need_hand()
        if out is None:
            out = np.zeros(3)
        else:
            out[:] = 0.0
        m, d = self.model, self.data
        ncon = d.ncon
        if ncon == 0:
            return out
        geoms = d.contact.geom[:ncon]
        f1 = self._geom_finger[geoms[:, 0]]
        f2 = self._geom_finger[geoms[:, 1]]
        hits = np.nonzero((f1 >= 0) | (f2 >= 0))[0]
        f6 = self._f6
        for i in hits:
            i = int(i)
            mujoco.mj_contactForce(m, d, i, f6)
            frame = d.contact.frame[i].reshape(3, 3)
            fw = frame.T @ f6[:3]  # force on geom2, world frame
            pos = d.contact.pos[i]
            for k, sign in ((f2[i], 1.0), (f1[i], -1.0)):
                if k < 0:
                    continue
                jid = self._outer_jid[k]
                r = pos - d.xanchor[jid]
                tau = np.dot(np.cross(r, sign * fw), d.xaxis[jid])
                out[k] -= tau
        return out

    def fingertip_contact_forces(self, out: np.ndarray | None = None) -> np.ndarray:
        """Touch-sensor normal force at each fingertip site (r = 12 mm) [N], shape (3,)."""
        self._need_hand()
        if out is None:
            out = np.empty(3)
        sd = self.data.sensordata
        for k in range(3):
            out[k] = sd[self.model.sensor(f"bhand_f{k + 1}_touch").adr[0]]
        return out

    # ------------------------------------------------------------------ F/T
    def ft_wrench(self, out: np.ndarray | None = None) -> np.ndarray:
        """Wrist F/T reading (fx, fy, fz, tx, ty, tz) in the ``ft_site`` frame [N, N·m].

        MuJoCo convention: the force/torque the arm (parent) exerts on the hand subtree, at
        the flange. With the hand hanging still this is its weight (tare in firmware).

        Returns
        -------
        ndarray, shape (6,)

        Raises
        ------
        ConfigurationError
            World built with ``ft=False``.
        """
        if not self.has_ft:
            raise ConfigurationError("this World has no F/T sensor (ft=False)")
        if out is None:
            out = np.empty(6)
        sd = self.data.sensordata
        out[:3] = sd[self._s_force]
        out[3:] = sd[self._s_torque]
        return out

    def ft_accel(self, out: np.ndarray | None = None) -> np.ndarray:
        """Accelerometer at ``ft_site`` (specific force, includes -gravity) [m/s²], (3,)."""
        if not self.has_ft:
            raise ConfigurationError("this World has no F/T sensor (ft=False)")
        if out is None:
            out = np.empty(3)
        out[:] = self.data.sensordata[self._s_accel]
        return out

    # ------------------------------------------------------------------ scene
    def tracker_pose(self) -> np.ndarray:
        """Noisy pose of the scene's tracked object (magnetic tracker), world frame.

        Returns
        -------
        ndarray, shape (4, 4)
            Homogeneous transform world <- object.

        Raises
        ------
        ConfigurationError
            The scene has no tracker.
        """
        return self.scene.tracker_pose(self)

    def body_pose(self, body: str | int, out: np.ndarray | None = None) -> np.ndarray:
        """True pose of a body (world <- body), shape (4, 4) (from the last forward pass).

        Parameters
        ----------
        body : str or int
            Name or id (:meth:`body_id`).
        out : ndarray, shape (4, 4), optional
            Preallocated float64 output.
        """
        b = self.body_id(body)
        T = np.eye(4) if out is None else out
        if out is not None:
            T[3, :3] = 0.0
            T[3, 3] = 1.0
        T[:3, :3] = self.data.xmat[b].reshape(3, 3)
        T[:3, 3] = self.data.xpos[b]
        return T

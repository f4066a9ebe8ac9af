"""Motor puck firmware: the WAM's pucks 1-7 (and the base of the hand pucks).

What the emulated motor puck does (spec §2.4-2.6, §4.3-4.4, §8 items 3-7):

* boots in STAT = RESET answering only the Monitor table; SET STAT := 2 makes it drop off the
  bus for :attr:`SimServer.wake_delay` seconds on the host's delay clock (wall-clock time, or
  simulated time with ``SimServer(delays="simulated")``), then come back READY with
  the main-firmware table and MODE = IDLE;
* listens to its node id and to the groups in GRPA/GRPB/GRPC; PIDX picks its slot of a packed
  torque frame;
* GET P (to its id or a group) answers on group 3 with the 22-bit packed count, bit 7 set;
* the count is ``round(motor_angle * CTS / 2π) + offset``: the World gives motor angles (the
  cable transmission is the World's business), the offset is seeded-random at every power-up
  (the incremental encoder does not know where it is), and SET P while IDLE redefines it —
  so zeroing matters, as on the real arm;
* MODE IDLE: no drive, resistive braking (a motor-side viscous torque, :data:`BRAKE_DAMPING`);
  TORQUE: applies T (from SET T or the packed frames) clamped to ±MT, as ``T / IPNM`` N·m;
  PID / VELOCITY / TRAPEZOIDAL: a puck-side motor position loop (see :class:`MotorLoop`).

The motor-side state comes from a :class:`Plant` the server refreshes after every physics step.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from sim_bus.firmware.base import Frame, PuckFirmware
from wamctl.models import config as C
from wamctl.puck import codec
from wamctl.puck.ids import Group
from wamctl.puck.properties import MotorMode, Role, RoleOption, Status

if TYPE_CHECKING:  # pragma: no cover
    from sim_bus.firmware.host import PuckHost

__all__ = [
    "ARM_ROLE",
    "BRAKE_DAMPING",
    "MOTOR_VERSION",
    "ArmPuck",
    "MotorLoop",
    "MotorPuck",
    "Plant",
    "arm_defaults",
]

#: VERS of the emulated main motor firmware (the modern table, ≥ 175).
MOTOR_VERSION = 200
#: ROLE of a WAM puck: TATER + magnetic encoder on the serial interface (spec §4.1).
ARM_ROLE = Role.TATER | RoleOption.MAG_ENC_ON_SERIAL
#: Resistive braking of a motor whose puck does not drive it (IDLE, RESET, unpowered), motor
#: side [N·m·s/rad] for pucks 1-7 — the emulator's reading of "the WAM resistively brakes"
#: (spec §4.6): shorted windings give b = kt²/R; with the third-party kt of spec §7.6
#: (0.457 / 0.236 / 0.067 N·m/A) and winding resistances of about 0.4-1 Ω this is
#: 0.2-0.5 / 0.05-0.15 / 0.005-0.01. UNCONFIRMED. Applied as implicit tendon damping by the
#: World (``set_arm_motor_braking``), so it is stable at any value; reflected to the joints it
#: is hundreds of N·m·s/rad at J1-J4, so an idle arm sinks only slowly, as the real one does.
BRAKE_DAMPING = (0.4, 0.4, 0.4, 0.4, 0.12, 0.12, 0.01)
_TWO_PI = 2.0 * math.pi


class Plant:
    """Motor-side state of a group of motors, shared by the server and the pucks.

    The server writes ``q`` and ``qd`` (lists of float, motor rad and rad/s) after every
    physics step and reads ``tau`` (motor N·m) before the next one. ``version`` counts steps.
    """

    __slots__ = ("q", "qd", "tau", "version")

    def __init__(self, n: int):
        self.q = [0.0] * n
        self.qd = [0.0] * n
        self.tau = [0.0] * n
        self.version = 0


def arm_defaults(puck_id: int) -> dict[str, int]:
    """Factory values of WAM puck ``puck_id`` (p3util numbers, spec §1.3 and §7.1)."""
    d = C.ARM_PUCK_DEFAULTS[puck_id]
    upper = puck_id >= 5
    return {
        "MODE": 0,
        "TEMP": 32,
        "PTEMP": 35,
        "OTEMP": 60,
        "THERM": 30,
        "VBUS": 48,
        "VLOGIC": 12,
        "GRPA": 0,
        "GRPB": 2 if upper else 1,
        "GRPC": 4,
        "PIDX": puck_id - 4 if upper else puck_id,
        "JIDX": puck_id,
        "CTS": d["CTS"],
        "IPNM": d["IPNM"],
        "MT": d["MT"],
        "POLES": d["POLES"],
        "MV": 1500,
        "ACCEL": 100,
        "KP": 2000,
        "KD": 8000,
        "KI": 0,
        "IKP": 500,
        "IKI": 204,
        "IKCOR": 102,
        "HOLD": 0,
        "TSTOP": 0,
        "MPE": 0,
        "TACTID": -2,
    }


class MotorLoop:
    """The puck-side motor position loop used by PID, VELOCITY, TRAPEZOIDAL and hand moves.

    A PD on the motor angle toward a reference that follows a trapezoidal profile. The gains
    are designed from the *rotor* inertia (a lower bound of the inertia the motor really
    drives) and the physics step, so the loop is stable whatever the links add:
    ``kd = 0.5·I/dt``, ``kp = 0.1·I/dt²`` (explicit-discretisation bounds are 2·I/dt and
    4·I/dt²). The firmware's KP/KD/KI are stored but not used (their scaling is UNCONFIRMED).

    Parameters
    ----------
    inertia : float
        Rotor inertia [kg·m²].
    dt : float
        Physics step [s].
    """

    __slots__ = ("accel", "goal", "kd", "kp", "ref", "vel", "vmax")

    def __init__(self, inertia: float, dt: float):
        self.kd = 0.5 * inertia / dt
        self.kp = 0.1 * inertia / (dt * dt)
        self.ref = 0.0  # reference [counts]
        self.vel = 0.0  # reference velocity [counts/s]
        self.goal: float | None = None  # None: pure hold / velocity tracking
        self.vmax = 0.0  # counts/s
        self.accel = 0.0  # counts/s², 0 = no ramp

    def hold(self, counts: float) -> None:
        self.ref = counts
        self.vel = 0.0
        self.goal = None

    def move_to(self, goal: float, vmax: float, accel: float, start: float) -> None:
        if self.goal is None:
            self.ref = start
            self.vel = 0.0
        self.goal = goal
        self.vmax = abs(vmax)
        self.accel = abs(accel)

    def velocity(self, v: float, start: float) -> None:
        if self.goal is not None or self.vel == 0.0:
            self.ref = start
        self.goal = None
        self.vel = v

    @property
    def done(self) -> bool:
        return self.goal is None or (self.ref == self.goal and self.vel == 0.0)

    def advance(self, dt: float) -> None:
        goal = self.goal
        if goal is None:
            self.ref += self.vel * dt
            return
        d = goal - self.ref
        if d == 0.0:
            self.vel = 0.0
            return
        direction = 1.0 if d > 0 else -1.0
        v = self.vmax
        if self.accel > 0.0:
            v = min(v, math.sqrt(2.0 * self.accel * abs(d)), abs(self.vel) + self.accel * dt)
        step = v * dt
        if step >= abs(d):
            self.ref = goal
            self.vel = 0.0
        else:
            self.ref += direction * step
            self.vel = direction * v

    def torque(self, counts: float, counts_per_s: float, rad_per_count: float) -> float:
        """Motor torque [N·m] toward the reference (before the MT clamp)."""
        return (self.kp * (self.ref - counts) + self.kd * (self.vel - counts_per_s)) * rad_per_count


class MotorPuck(PuckFirmware):
    """A motor puck driving motor ``axis`` of a :class:`Plant`.

    Parameters
    ----------
    node_id : int
    axis : int
        Index of the motor in ``plant``.
    plant : Plant
    defaults : dict
        Factory values (see :func:`arm_defaults`).
    role : int
    rotor_inertia : float
        For the puck-side position loop's gains.
    brake : float
        IDLE resistive braking [N·m·s/rad].
    server : PuckHost or None
    """

    braking = False

    def __init__(
        self,
        node_id: int,
        *,
        axis: int,
        plant: Plant,
        defaults: dict[str, int],
        role: int = ARM_ROLE,
        version: int = MOTOR_VERSION,
        rotor_inertia: float = 1e-4,
        brake: float = 0.0,
        server: PuckHost | None = None,
        physics_dt: float = 0.001,
    ):
        self.axis = axis
        self.plant = plant
        self.brake = brake
        self.loop = MotorLoop(rotor_inertia, physics_dt)
        self.offset = 0
        self.secondary_offset = 0
        self._stuck_count: int | None = None
        self._cpr = 4096 / _TWO_PI
        self._rpc = _TWO_PI / 4096
        self._torque = 0.0  # motor N·m currently applied in TORQUE mode
        self._pos_base = 0
        super().__init__(node_id, role=role, version=version, defaults=defaults, server=server)
        self._pos_base = self._reply_base | Group.MOTOR_POSITION
        self.write_callbacks.update(
            MODE=self._write_mode,
            T=self._write_t,
            MT=self._write_mt,
            P=self._write_p,
            E=self._write_e,
            V=self._write_v,
            CTS=self._write_cts,
            IPNM=self._write_ipnm,
            MECH=self._write_readonly,
        )
        self.read_callbacks.update(
            MECH=self._read_mech,
            V=self._read_v,
            IMOTOR=self._read_imotor,
        )

    # ------------------------------------------------------------------ power

    def power_on(self, status: int = Status.RESET) -> None:
        super().power_on(status)
        self._update_scale()
        self._torque = 0.0
        self._stuck_count = None
        self.loop.hold(0.0)
        if hasattr(self, "plant"):
            self.plant.tau[self.axis] = 0.0
            self.offset, self.secondary_offset = self._random_offsets()

    def power_off(self) -> None:
        super().power_off()
        self.values["MODE"] = MotorMode.IDLE
        self.values["T"] = 0
        self._torque = 0.0
        self.plant.tau[self.axis] = 0.0
        self._refresh_control()

    @property
    def brake_damping(self) -> float:
        """Motor-side damping this puck's motor gets now: resistive braking unless driven."""
        return self.brake if self.braking else 0.0

    def _random_offsets(self) -> tuple[int, int]:
        if self.server is None:
            return 0, 0
        rng = self.server.rng_for(self.id)
        return int(rng.integers(-200_000, 200_000)), int(rng.integers(-20_000, 20_000))

    def on_wake(self) -> None:
        self._set_mode(MotorMode.IDLE)

    def _update_scale(self) -> None:
        cts = self.values.get("CTS", 4096) or 4096
        self._cpr = cts / _TWO_PI
        self._rpc = _TWO_PI / cts

    def _write_cts(self, value: int) -> None:
        self.values["CTS"] = value
        self._update_scale()

    def _write_ipnm(self, value: int) -> None:
        self.values["IPNM"] = value
        self._apply_t(self.values.get("T", 0))

    # ------------------------------------------------------------------ positions

    def raw_counts(self) -> float:
        """Motor angle in (un-offset) counts."""
        return self.plant.q[self.axis] * self._cpr

    def count(self) -> int:
        """The 32-bit position count (what P holds)."""
        if self._stuck_count is not None:
            return self._stuck_count
        c = round(self.plant.q[self.axis] * self._cpr) + self.offset
        if self.server is not None and self.server.encoder_stuck(self.id):
            self._stuck_count = c
        return c

    def unstick(self) -> None:
        """Release a stuck encoder (the fault injector calls this)."""
        self._stuck_count = None

    def secondary_count(self) -> int | None:
        """Secondary encoder count, or ``None`` without one (WAM pucks here: none)."""
        return None

    @property
    def position_reply_id(self) -> int:
        """CAN id of this puck's position reply (to group MOTOR_POSITION)."""
        return self._pos_base

    def wrapped_count(self) -> int:
        """The 22-bit value the position reply carries (:func:`codec.wrap_position` of P)."""
        return codec.wrap_position(self.count())

    def position_frame(self) -> Frame:
        sec = self.secondary_count()
        data = codec.encode_position(
            self.wrapped_count(), None if sec is None else codec.wrap_position(sec)
        )
        return self._pos_base, data

    def on_get(self, prop_id: int) -> list[Frame]:
        if prop_id == codec.PROP_P and self.values["STAT"] == Status.READY:
            self.stats["gets"] += 1
            return [self.position_frame()]
        return super().on_get(prop_id)

    def read(self, name: str) -> int:
        if name == "P":
            return self.count()
        return super().read(name)

    def _write_p(self, value: int) -> None:
        mode = self.values["MODE"]
        if mode in (MotorMode.PID, MotorMode.VELOCITY, MotorMode.TRAPEZOIDAL):
            self._set_mode(MotorMode.PID)
            self.loop.hold(float(value) - self.offset)
            return
        # IDLE (and TORQUE): define the current position as ``value``
        self.offset = value - round(self.raw_counts())
        self._stuck_count = None

    def _read_mech(self) -> int:
        cts = self.values.get("CTS", 4096)
        return int(self.raw_counts()) % cts

    def _read_v(self) -> int:
        if self.values["MODE"] == MotorMode.VELOCITY:
            return self.values.get("V", 0)
        return int(self.plant.qd[self.axis] * self._cpr / 1000.0)

    def _read_imotor(self) -> int:
        return int(self.plant.tau[self.axis] * self.values.get("IPNM", 1))

    # ------------------------------------------------------------------ modes and torque

    @property
    def mode(self) -> int:
        return self.values["MODE"]

    def _write_mode(self, value: int) -> None:
        self._set_mode(value)

    def _set_mode(self, value: int) -> None:
        try:
            mode = MotorMode(value)
        except ValueError:
            return  # unknown modes are ignored
        self.values["MODE"] = mode
        here = self.raw_counts()
        if mode is MotorMode.IDLE or mode is MotorMode.DUTY or mode is MotorMode.TORQUE:
            self.values["T"] = 0
            self._set_torque(0.0)
        elif mode is MotorMode.PID:
            self.loop.hold(here)
        elif mode is MotorMode.VELOCITY:
            self.loop.velocity(self.values.get("V", 0) * 1000.0, here)
        elif mode is MotorMode.TRAPEZOIDAL:
            self._start_trapezoid(
                float(self.values.get("E", 0)) - self.offset, self.values.get("MV", 0)
            )
        self._refresh_control()

    def _start_trapezoid(self, goal_raw: float, mv: int) -> None:
        accel = self.values.get("ACCEL", 0) * 1e6  # counts/ms² -> counts/s² (UNCONFIRMED unit)
        self.loop.move_to(goal_raw, mv * 1000.0, accel, self.raw_counts())

    def _refresh_control(self) -> None:
        mode = self.values["MODE"]
        self.needs_control = mode in (MotorMode.PID, MotorMode.VELOCITY, MotorMode.TRAPEZOIDAL)
        self.braking = mode in (MotorMode.IDLE, MotorMode.DUTY) and self.brake > 0.0
        if self.server is not None:
            self.server.invalidate_control()

    def _write_e(self, value: int) -> None:
        self.values["E"] = value
        if self.values["MODE"] == MotorMode.TRAPEZOIDAL:
            self._start_trapezoid(float(value) - self.offset, self.values.get("MV", 0))

    def _write_v(self, value: int) -> None:
        self.values["V"] = value
        if self.values["MODE"] == MotorMode.VELOCITY:
            self.loop.velocity(value * 1000.0, self.raw_counts())

    def _write_t(self, value: int) -> None:
        self._apply_t(value)

    def _write_mt(self, value: int) -> None:
        self.values["MT"] = value
        self._apply_t(self.values.get("T", 0))

    def _apply_t(self, value: int) -> None:
        mt = abs(self.values.get("MT", 0))
        if value > mt:
            value = mt
        elif value < -mt:
            value = -mt
        self.values["T"] = value
        if self.values["MODE"] == MotorMode.TORQUE and self.ready:
            ipnm = self.values.get("IPNM", 0) or 1
            self._set_torque(value / ipnm)

    def _set_torque(self, tau: float) -> None:
        self._torque = tau
        self.plant.tau[self.axis] = tau

    def on_packed_torques(self, group: int, values: tuple[int, int, int, int]) -> None:
        v = self.values
        if v["STAT"] != Status.READY or v["MODE"] != MotorMode.TORQUE:
            return
        pidx = v.get("PIDX", 0)
        if 1 <= pidx <= 4:
            # _apply_t inlined (every tick, every arm puck): clamp to MT, store T, drive
            value = values[pidx - 1]
            mt = abs(v.get("MT", 0))
            if value > mt:
                value = mt
            elif value < -mt:
                value = -mt
            v["T"] = value
            # self.ready, without the property calls when the puck is plainly on the bus
            if (self.powered and not self._offline_until) or self.ready:
                self._set_torque(value / (v.get("IPNM", 0) or 1))

    def control(self, t: float, dt: float) -> None:
        mode = self.values["MODE"]
        a = self.axis
        if mode in (MotorMode.PID, MotorMode.VELOCITY, MotorMode.TRAPEZOIDAL):
            self.loop.advance(dt)
            tau = self.loop.torque(self.raw_counts(), self.plant.qd[a] * self._cpr, self._rpc)
            limit = abs(self.values.get("MT", 0)) / (self.values.get("IPNM", 0) or 1)
            tau = limit if tau > limit else (-limit if tau < -limit else tau)
            self.plant.tau[a] = tau
            if mode == MotorMode.TRAPEZOIDAL and self.loop.done:
                self.on_move_done()

    def on_move_done(self) -> None:
        """A TRAPEZOIDAL move reached its end: hold (HOLD = 1) or go IDLE."""
        if self.values.get("HOLD", 0):
            self.values["MODE"] = MotorMode.PID
            self.loop.hold(self.loop.ref)
            self._refresh_control()
        else:
            self._set_mode(MotorMode.IDLE)


class ArmPuck(MotorPuck):
    """A WAM motor puck (ids 1-7) on the arm plant, with p3util factory values."""

    def __init__(
        self,
        node_id: int,
        *,
        plant: Plant,
        server: PuckHost | None = None,
        physics_dt: float = 0.001,
    ):
        super().__init__(
            node_id,
            axis=node_id - 1,
            plant=plant,
            defaults=arm_defaults(node_id),
            role=ARM_ROLE,
            rotor_inertia=float(C.ARM_MOTOR_ROTOR_INERTIA[node_id - 1]),
            brake=BRAKE_DAMPING[node_id - 1],
            server=server,
            physics_dt=physics_dt,
        )
        self._refresh_control()

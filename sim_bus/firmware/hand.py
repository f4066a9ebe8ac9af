"""BarrettHand BH8-280 puck firmware: pucks 11-13 (fingers F1-F3) and 14 (spread).

On top of the motor puck (:mod:`sim_bus.firmware.motor`):

* **Supervisory moves run on the puck** (spec §6.3, §6.6): CMD HI (13), CLOSE (18), MOVE (19),
  OPEN (20), IC/IO (14/15, by DS), TERM (21); writing M starts a move to the value; MODE 5
  with E is a trapezoidal move. A move follows a trapezoidal profile at MCV (closing) or MOV
  (opening) counts/ms (MV for MODE 5 / M), reports MODE = 5 while it runs, and ends when

  - the goal is reached (within max(MPE, 50) counts),
  - the motor has stalled for TSTOP ms (0 = never give up): speed < 2 counts/ms while the
    profile is more than 300 counts ahead,
  - SG rises above HSG while closing, or falls below LSG while opening (0 = off; the special
    HSG values 10000/10001 only toggle self-protection, which is not modelled),

  then goes IDLE (HOLD = 0) or holds its position in PID (HOLD = 1): libbarrett's "done" test.
* **HI** drives toward the open stop at |IVEL| counts/ms until the motor stalls for 20 ms,
  then defines the motor count (and the breakaway count) as 0 there. Before HI the counts
  start at a seeded random offset, as an uninitialised hand's would.
* **TorqueSwitch breakaway** is the World's mechanics (the outer link keeps closing when the
  inner one is blocked); the puck only runs its motor.
* **Strain gauge** SG (F1-F3): ``2000 + 2000 · τ_distal`` counts, clamped to 0..4095, with
  ``τ_distal`` the World's fingertip torque in N·m (positive when the load resists closing):
  ±1 N·m ≈ ±2 kg at the tip ≈ full scale (spec §6.4). The spread puck answers SG = 2000.
* **Positions**: the fingers have the breakaway (secondary Hall) encoder, so GET P answers
  6 bytes (motor count + secondary count, ``50 · inner`` encoder rad in counts); the spread
  answers 3 bytes.
* Packed torques to group 5 (``0xAA`` + PIDX slots) drive the motors in MODE TORQUE. The
  libbarrett 0xFB frames (spec §6.7) are counted in ``stats['bad_torque_header']`` and ignored.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sim_bus.firmware.motor import MotorPuck, Plant
from wamctl.models import config as C
from wamctl.puck.properties import MotorMode, Role, RoleOption, Status

if TYPE_CHECKING:  # pragma: no cover
    from sim_bus.firmware.host import PuckHost

__all__ = ["FINGER_ROLE", "SPREAD_ROLE", "HandPuck", "hand_defaults", "strain_counts"]

#: ROLE of the finger pucks: BHAND + strain gauge + Hall (breakaway) encoder (spec §4.1).
FINGER_ROLE = Role.BHAND | RoleOption.STRAIN | RoleOption.MAG_ENC_ON_HALL
#: ROLE of the spread puck: BHAND + strain option (libbarrett enables SG reads hand-wide).
SPREAD_ROLE = Role.BHAND | RoleOption.STRAIN

CMD_HI = 13
CMD_IC = 14
CMD_IO = 15
CMD_CLOSE = 18
CMD_MOVE = 19
CMD_OPEN = 20
CMD_TERM = 21

SG_ZERO = 2000
SG_PER_NM = 2000.0
_STALL_SPEED = 2.0 * 1000.0  # counts/s
_STALL_LAG = 300.0  # counts
_HI_STALL_S = 0.020
_GOAL_TOL = 50


def strain_counts(tau_distal: float) -> int:
    """SG counts for a distal-joint torque [N·m] (12-bit, ≈2000 unloaded)."""
    v = round(SG_ZERO + SG_PER_NM * tau_distal)
    return 0 if v < 0 else (4095 if v > 4095 else v)


def hand_defaults(puck_id: int) -> dict[str, int]:
    """Factory values of hand puck ``puck_id`` (p3util ``bh8Defs``, spec §6.1)."""
    d = C.HAND_PUCK_DEFAULTS[puck_id]
    spread = puck_id == 14
    return {
        "MODE": 0,
        "TEMP": 30,
        "PTEMP": 32,
        "OTEMP": 60,
        "THERM": 28,
        "VBUS": 24,
        "CTS": d["CTS"],
        "IPNM": d["IPNM"],
        "POLES": d["POLES"],
        "MT": d["MT"],
        "MV": d["MV"],
        "MCV": 200,
        "MOV": 200,
        "ACCEL": 200,
        "CT": d["CT"],
        "DP": d["DP"],
        "OT": 0,
        "HOLD": d["HOLD"],
        "TSTOP": d["TSTOP"],
        "KP": 1000 if spread else 500,
        "KD": 10000 if spread else 2500,
        "KI": 0,
        "HSG": 0,
        "LSG": 0,
        "IVEL": -75,
        "IOFF": 0,
        "DS": 25600,
        "IKP": 500,
        "IKI": 204,
        "IKCOR": 102,
        "GRPA": 0,
        "GRPB": 7,
        "GRPC": 5,
        "PIDX": puck_id - 10,
        "JIDX": puck_id - 3,
        "IHIT": 2200 if spread else 1700,
        "HALLH": 7,
        "MPE": 0,
        "SG": SG_ZERO,
        "TACT": 0,
        "TACTID": -2,
    }


class HandPuck(MotorPuck):
    """A BH8-280 puck (11-13 fingers, 14 spread) on the hand plant.

    Parameters
    ----------
    node_id : int
        11..14.
    plant : Plant
        Hand motors (4: F1, F2, F3, spread).
    secondary : Plant or None
        Breakaway encoders (3) for the fingers; ``None`` for a hand without them.
    strain : list of float or None
        Fingertip torques [N·m] (3), refreshed by the server after each step.
    """

    def __init__(
        self,
        node_id: int,
        *,
        plant: Plant,
        secondary: Plant | None,
        strain: list[float],
        server: PuckHost | None = None,
        physics_dt: float = 0.001,
    ):
        self.finger = node_id != 14
        self.secondary = secondary if self.finger else None
        self.strain = strain
        self._move: str | None = None  # None, "move", "hi"
        self._closing = True
        self._stall_t = 0.0
        self._t_moving = 0.0
        super().__init__(
            node_id,
            axis=node_id - 11,
            plant=plant,
            defaults=hand_defaults(node_id),
            role=FINGER_ROLE if self.finger else SPREAD_ROLE,
            rotor_inertia=C.HAND_MOTOR_ROTOR_INERTIA,
            brake=0.0,
            server=server,
            physics_dt=physics_dt,
        )
        self.write_callbacks.update(
            CMD=self._write_cmd, M=self._write_m, HSG=self._write_hsg, SG=self._write_readonly
        )
        self.read_callbacks.update(SG=self._read_sg)

    # ------------------------------------------------------------------ sensors

    def secondary_count(self) -> int | None:
        if self.secondary is None:
            return None
        return round(self.secondary.q[self.axis] * self._cpr) + self.secondary_offset

    def _read_sg(self) -> int:
        if not self.finger:
            return SG_ZERO
        return strain_counts(self.strain[self.axis])

    def _write_hsg(self, value: int) -> None:
        if value in (10000, 10001):  # self-protection off/on: the stored HSG is unchanged
            return
        self.values["HSG"] = value

    def power_on(self, status: int = Status.RESET) -> None:
        self._move = None
        super().power_on(status)

    # ------------------------------------------------------------------ commands

    def _write_cmd(self, value: int) -> None:
        self.values["CMD"] = value
        if self.values["STAT"] != Status.READY:
            return
        here = self.count()
        if value == CMD_HI:
            self._start_move("hi", goal=None)
        elif value == CMD_CLOSE:
            self._start_move("move", goal=self.values.get("CT", 0))
        elif value == CMD_OPEN:
            self._start_move("move", goal=self.values.get("OT", 0))
        elif value == CMD_MOVE:
            self._start_move("move", goal=self.values.get("DP", 0))
        elif value == CMD_IC:
            self._start_move("move", goal=here + self.values.get("DS", 0))
        elif value == CMD_IO:
            self._start_move("move", goal=here - self.values.get("DS", 0))
        elif value == CMD_TERM:
            if self._move is not None:
                self._end_move()
        # other CMD values (LOAD, SAVE, RESET, ...) are not modelled: stored only

    def _write_m(self, value: int) -> None:
        self.values["M"] = value
        if self.values["STAT"] == Status.READY:
            self._start_move("move", goal=value, speed=self.values.get("MV", 0))

    def _start_move(self, kind: str, goal: int | None, speed: int | None = None) -> None:
        here_raw = self.raw_counts()
        self._stall_t = 0.0
        self._t_moving = 0.0
        self._move = kind
        self.values["MODE"] = MotorMode.TRAPEZOIDAL
        self.loop.goal = None  # restart the profile from here
        if kind == "hi":
            self._closing = False
            ivel = abs(self.values.get("IVEL", -75)) or 75
            self.loop.velocity(-ivel * 1000.0, here_raw)
        else:
            assert goal is not None
            goal_raw = float(goal - self.offset)
            self._closing = goal_raw >= here_raw
            if speed is None:
                speed = self.values.get("MCV" if self._closing else "MOV", 0) or self.values.get(
                    "MV", 0
                )
            accel = self.values.get("ACCEL", 0) * 1e6
            self.loop.move_to(goal_raw, speed * 1000.0, accel, here_raw)
        self._refresh_control()

    def _set_mode(self, value: int) -> None:
        if value == MotorMode.TRAPEZOIDAL and self.values["STAT"] == Status.READY:
            self._start_move("move", goal=self.values.get("E", 0), speed=self.values.get("MV", 0))
            return
        self._move = None
        super()._set_mode(value)

    def _write_e(self, value: int) -> None:
        self.values["E"] = value
        if self._move == "move" and self.values["MODE"] == MotorMode.TRAPEZOIDAL:
            self._start_move("move", goal=value, speed=self.values.get("MV", 0))

    def _refresh_control(self) -> None:
        mode = self.values["MODE"]
        self.needs_control = mode in (MotorMode.PID, MotorMode.VELOCITY, MotorMode.TRAPEZOIDAL)
        if self.server is not None:
            self.server.invalidate_control()

    def _end_move(self) -> None:
        kind = self._move
        self._move = None
        if kind == "hi":
            # the open stop is the hand's zero: define both encoders there
            self.offset = -round(self.raw_counts())
            if self.secondary is not None:
                self.secondary_offset = -round(self.secondary.q[self.axis] * self._cpr)
        if self.values.get("HOLD", 0):
            self.values["MODE"] = MotorMode.PID
            self.loop.hold(self.raw_counts())
            self._refresh_control()
        else:
            MotorPuck._set_mode(self, MotorMode.IDLE)

    # ------------------------------------------------------------------ motor control

    def control(self, t: float, dt: float) -> None:
        mode = self.values["MODE"]
        a = self.axis
        if mode not in (MotorMode.PID, MotorMode.VELOCITY, MotorMode.TRAPEZOIDAL):
            return
        loop = self.loop
        loop.advance(dt)
        pos = self.raw_counts()
        vel = self.plant.qd[a] * self._cpr
        tau = loop.torque(pos, vel, self._rpc)
        limit = abs(self.values.get("MT", 0)) / (self.values.get("IPNM", 0) or 1)
        tau = limit if tau > limit else (-limit if tau < -limit else tau)
        self.plant.tau[a] = tau
        if self._move is None:
            if mode == MotorMode.TRAPEZOIDAL and loop.done:
                self.on_move_done()
            return
        self._t_moving += dt
        # termination conditions
        stalled = abs(vel) < _STALL_SPEED and abs(loop.ref - pos) > _STALL_LAG
        self._stall_t = self._stall_t + dt if stalled else 0.0
        if self._move == "hi":
            if self._stall_t >= _HI_STALL_S:
                self._end_move()
            return
        tol = max(abs(self.values.get("MPE", 0)), _GOAL_TOL)
        if loop.done and abs(loop.ref - pos) <= tol:
            self._end_move()
            return
        tstop = self.values.get("TSTOP", 0)
        if tstop > 0 and self._stall_t * 1000.0 >= tstop:
            self._end_move()
            return
        if self.finger:
            sg = self._read_sg()
            hsg = self.values.get("HSG", 0)
            lsg = self.values.get("LSG", 0)
            if self._closing and hsg > 0 and sg > hsg:
                self._end_move()
            elif not self._closing and lsg > 0 and sg < lsg:
                self._end_move()

    def on_move_done(self) -> None:
        self._move = "move"
        self._end_move()

    @property
    def moving(self) -> bool:
        """A puck-side move (CMD or MODE 5) is running."""
        return self._move is not None

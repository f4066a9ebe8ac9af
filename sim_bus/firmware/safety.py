"""Safety puck firmware (node 10) and the pendant.

The emulated safety board (spec §4.5-4.6, §8 item 8):

* boots READY (VERS ≥ 61, ROLE SAFETY) in MODE IDLE, as if the user had pressed Shift+Idle;
  the arm pucks are then powered (in STAT RESET);
* MODE 0 ESTOP / 1 IDLE / 2 ACTIVE: software may only lower it; only the pendant raises it;
* listens to groups 1, 2 and 3, so it **overhears** every packed torque command and every
  position reply, and checks them:

  - **torque**: every slot of every packed frame on groups 1 and 2 against TL1 (warning) and
    TL2 (fault);
  - **velocity**: once it has heard all seven arm positions of a cycle, it unwraps the 22-bit
    counts, turns motors 1-4 into joint angles with the wam7w transmission and CTS = 4096 (the
    board's own configuration, ``wamctl.models.config``), runs the 4-DOF forward kinematics
    (DH rows 1-4 of ``DH_WAM7W``) and takes the larger Cartesian speed of two points, the
    elbow (frame-3 origin) and a forearm point 350 mm along the J4 link axis past frame 4
    (the "4-DOF end-point", spec §4.5: "about 350 mm from the elbow, wrist motion not
    included"). Speed = displacement between two samples / simulated time between them,
    compared in Q4.12 m/s with VL1 (warning) and VL2 (fault, 0 = never). IFAULT := n makes
    it skip the checks of the next n samples. A velocity fault that is still ≥ VL2 0.5 s
    after it escalates to E-stop (wiki);
  - **heartbeat**: while ACTIVE, once position replies have been heard, a gap of more than
    :data:`HEARTBEAT_TIMEOUT` (50 ms, simulated time) in group-3 traffic is a heartbeat fault.
    This timeout is the emulator's reading of an UNCONFIRMED behaviour (spec §4.6). In
    lockstep simulated time only advances with GET P, so the heartbeat fault can only be seen
    in real-time mode (or when the arm pucks stop answering while GET P keeps coming);

* faults are only acted on while ACTIVE: the board drops to IDLE, sets the arm pucks to MODE
  IDLE and latches the status group at FAULT (PEN) until the next pendant press. Warnings are
  live (recomputed every sample);
* E-stop (pendant, software MODE := 0, or escalation): the arm pucks lose power and go silent,
  ZERO is cleared; Shift+Idle powers them again in STAT RESET with new (random) encoder offsets;
* Shift+Activate (IDLE → ACTIVE) sets every READY arm puck to MODE TORQUE, as the real board
  does (spec §2.9/§4.3), and clears latched faults;
* PEN is computed: one-hot status groups (velocity, torque, voltage = SAFE, heartbeat, other =
  SAFE), the display ('0' normal, 'E' E-stop, 'H' heartbeat fault, 'L' velocity/torque fault),
  Idle/Activate lights, and the button being pressed (shown for 0.2 s of wall time after
  :meth:`Pendant.press`, else NONE).

**Auto-activate** (``SimServer(auto_activate=...)``) models the person at the pendant. Three
policies (:data:`AUTO_ACTIVATE_POLICIES`):

* ``"per-session"`` (the default; ``True`` means this): the person presses Shift+Activate for
  every new driver session. A session announces itself by zeroing (ZERO := 1) or by reading
  ZERO and finding 1 (what ``connect`` does, spec §4.4 step 6); once the board has then heard
  :data:`AUTO_ACTIVATE_CYCLES` (5) complete position cycles (all seven arm replies) with
  MODE IDLE and ZERO = 1, Shift+Activate is pressed. A session that ends with the arm IDLE
  (the driver's clean stop, MODE := IDLE to every arm puck) is seen as the person sees it:
  in real time the position replies stop while every arm puck is IDLE, which is then the end
  of the session, not a heartbeat fault (the board goes IDLE, nothing latched); in lockstep no
  time passes between sessions, so a new session that finds the board ACTIVE with every arm
  puck IDLE first presses Shift+Idle. After a fault or an E-stop the person does *not* press
  on their own: :attr:`SafetyPuck.auto_hold` is set until somebody presses a pendant button
  (:meth:`SafetyPuck.press`, ``wamctl sim pendant ...``).
* ``"per-zeroing"``: the old rule, once per zeroing (ZERO 0 → 1) only.
* ``"off"`` (``False``): never; press the pendant yourself.

Simulator signature: ``X6`` and ``X7`` read back :data:`wamctl.puck.sim_clock.SIGNATURE` and
the clock code (real time / lockstep), so a driver learns through the protocol which clock
the simulator runs.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from sim_bus.firmware.base import PuckFirmware
from wamctl.models import config as C
from wamctl.puck import sim_clock
from wamctl.puck.ids import Group
from wamctl.puck.properties import MotorMode, Role, SafetyMode, Status

if TYPE_CHECKING:  # pragma: no cover
    from sim_bus.firmware.host import PuckHost

__all__ = [
    "AUTO_ACTIVATE_CYCLES",
    "AUTO_ACTIVATE_POLICIES",
    "PENDANT_VERBS",
    "HEARTBEAT_TIMEOUT",
    "SAFETY_VERSION",
    "Pendant",
    "SafetyPuck",
    "four_dof_points",
]

SAFETY_VERSION = 150
HEARTBEAT_TIMEOUT = 0.050
AUTO_ACTIVATE_CYCLES = 5
ESCALATION_TIME = 0.5
ENDPOINT_DISTANCE = 0.35
#: Upper bound of the distance of the elbow and end points from any of axes 1-4 [m].
_REACH = 0.55 + 0.045 + 0.045 + ENDPOINT_DISTANCE + 0.05
BUTTON_SHOW_S = 0.2

SAFE, WARNING, FAULT = 0, 1, 2
_DISPLAY = {"0": 0x3F, "E": 0x79, "H": 0x76, "L": 0x38}
_BUTTON_BITS = {"estop": 0b00, "shift_activate": 0b01, "shift_idle": 0b10, None: 0b11}
BUTTONS = ("shift_idle", "shift_activate", "estop", "reset")
#: What ``wamctl sim pendant VERB`` presses: verb -> button.
PENDANT_VERBS = {
    "activate": "shift_activate",
    "idle": "shift_idle",
    "estop": "estop",
    "reset": "reset",
}
AUTO_ACTIVATE_POLICIES = ("per-session", "per-zeroing", "off")
_DISPLAY_CHAR = {v: k for k, v in _DISPLAY.items()}
_STATUS_NAMES = ("safe", "warning", "fault")


def auto_activate_policy(value: bool | str) -> str:
    """Normalise an auto-activate setting: ``True`` → per-session, ``False`` → off.

    Raises
    ------
    ValueError
        For a string that is not one of :data:`AUTO_ACTIVATE_POLICIES`.
    """
    if value is True:
        return "per-session"
    if value is False or value is None:
        return "off"
    if value not in AUTO_ACTIVATE_POLICIES:
        raise ValueError(
            f"unknown auto-activate policy {value!r}; use one of {AUTO_ACTIVATE_POLICIES}"
        )
    return str(value)

_M2JP4 = [[float(C.M2JP_WAM7W[i][j]) for j in range(4)] for i in range(4)]
_DH4 = [tuple(float(x) for x in C.DH_WAM7W[i]) for i in range(4)]
_RAD_PER_COUNT = 2.0 * math.pi / C.ARM_PUCK_DEFAULTS[1]["CTS"]


def _wrap22(d: int) -> int:
    return ((d + (1 << 21)) & 0x3FFFFF) - (1 << 21)


def four_dof_points(
    q: list[float],
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Elbow and forearm-end points [m] of the 4-DOF arm at joint angles ``q[:4]``.

    Returns
    -------
    elbow, end : tuple of 3 floats
        The frame-3 origin, and the point :data:`ENDPOINT_DISTANCE` along z of frame 4.
    """
    # R (3x3 row-major) and p accumulate A1..A4, A_i = Rz(th) Tz(d) Tx(a) Rx(alpha)
    r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    p = [0.0, 0.0, 0.0]
    elbow = (0.0, 0.0, 0.0)
    for i in range(4):
        a, alpha, d, off = _DH4[i]
        th = q[i] + off
        ct, st, ca, sa = math.cos(th), math.sin(th), math.cos(alpha), math.sin(alpha)
        # local A rotation columns and translation
        m = (ct, -st * ca, st * sa, st, ct * ca, -ct * sa, 0.0, sa, ca)
        t = (a * ct, a * st, d)
        p = [p[k] + r[3 * k] * t[0] + r[3 * k + 1] * t[1] + r[3 * k + 2] * t[2] for k in range(3)]
        r = [
            r[3 * k] * m[c] + r[3 * k + 1] * m[3 + c] + r[3 * k + 2] * m[6 + c]
            for k in range(3)
            for c in range(3)
        ]
        if i == 2:
            elbow = (p[0], p[1], p[2])
    end = (
        p[0] + ENDPOINT_DISTANCE * r[2],
        p[1] + ENDPOINT_DISTANCE * r[5],
        p[2] + ENDPOINT_DISTANCE * r[8],
    )
    return elbow, end


def safety_defaults() -> dict[str, int]:
    """Power-up values of the safety puck (wiki defaults, p3util; spec §4.5, §7.1)."""
    return {
        "MODE": SafetyMode.IDLE,
        "GRPA": Group.LOWER_WAM,
        "GRPB": Group.UPPER_WAM,
        "GRPC": Group.MOTOR_POSITION,
        "ZERO": 0,
        "VL1": 2048,
        "VL2": 4096,
        "TL1": 4731,
        "TL2": 5204,
        "VOLTL1": 36,
        "VOLTL2": 30,
        "VOLTH1": 54,
        "VOLTH2": 57,
        "VBUS": 48,
        "VNOM": 48,
        "TEMP": 30,
        "OTEMP": 60,
        "IFAULT": 0,
    }


class SafetyPuck(PuckFirmware):
    """The safety board (node 10). See the module docstring for the rules it applies.

    Attributes
    ----------
    speed : float
        Last computed Cartesian speed [m/s].
    max_torque : int
        Largest |packed torque| heard since the last pendant press (puck units).
    events : list of tuple
        ``(sim_time, kind, detail)`` for faults, E-stops and pendant presses.
    auto_policy : str
        One of :data:`AUTO_ACTIVATE_POLICIES`.
    auto_hold : bool
        A fault or an E-stop happened: no automatic press until somebody presses a button.
    last_press : tuple or None
        ``(sim_time, button, by)`` of the last press, ``by`` = ``"person"`` or ``"auto"``.
    """

    def __init__(self, *, server: PuckHost | None = None, auto_activate: bool | str = False):
        self.auto_policy = auto_activate_policy(auto_activate)
        self.auto_hold = False
        self.last_press: tuple[float, str, str] | None = None
        self.sessions = 0
        self.events: list[tuple[float, str, str]] = []
        self._reset_monitor()
        super().__init__(
            10,
            role=Role.SAFETY,
            version=SAFETY_VERSION,
            defaults=safety_defaults(),
            status=Status.READY,
            server=server,
        )
        self.write_callbacks.update(
            MODE=self._write_mode,
            ZERO=self._write_zero,
            IFAULT=self._write_ifault,
            PEN=self._write_readonly,
            **{sim_clock.SIGNATURE_PROP: self._write_readonly},
            **{sim_clock.CLOCK_PROP: self._write_readonly},
        )
        self.read_callbacks.update(
            PEN=self.pen,
            ZERO=self._read_zero,
            **{sim_clock.SIGNATURE_PROP: lambda: sim_clock.SIGNATURE},
            **{sim_clock.CLOCK_PROP: self._clock_code},
        )
        self.overheard = 0

    def _reset_monitor(self) -> None:
        self.status_vel = SAFE
        self.status_torque = SAFE
        self.status_hb = SAFE
        self._torque_warn = {1: False, 2: False}
        self.speed = 0.0
        self.max_torque = 0
        self._counts: list[int | None] = [None] * 7
        self._heard = 0
        self._unwrapped: list[int] = [0] * 7
        self._prev_pts: tuple | None = None
        self._prev_t = 0.0
        self._last_pos_t: float | None = None
        self._hb_armed = False
        self._vfault_t: float | None = None
        self._auto_count = 0
        self._auto_armed = False
        self._button: str | None = None
        self._button_until = 0.0

    def power_on(self, status: int = Status.READY) -> None:
        super().power_on(status)
        self._reset_monitor()

    # ------------------------------------------------------------------ helpers

    def _now(self) -> float:
        return self.server.sim_time if self.server is not None else 0.0

    def _log(self, kind: str, detail: str = "") -> None:
        self.events.append((self._now(), kind, detail))
        if self.server is not None:
            self.server.log_event(kind, detail)

    @property
    def mode(self) -> int:
        return self.values["MODE"]

    @property
    def auto_activate(self) -> bool:
        """Whether any automatic press happens (policy not ``"off"``)."""
        return self.auto_policy != "off"

    def _clock_code(self) -> int:
        lockstep = bool(getattr(self.server, "lockstep", False))
        return sim_clock.CLOCK_LOCKSTEP if lockstep else sim_clock.CLOCK_REALTIME

    def _arm_idle(self) -> bool:
        """No arm puck drives its motor (all IDLE, or not awake / unpowered)."""
        return all(not p.ready or p.values.get("MODE", 0) == MotorMode.IDLE for p in self._arm())

    def _arm(self):
        return self.server.arm_pucks if self.server is not None else ()

    # ------------------------------------------------------------------ MODE transitions

    def _write_mode(self, value: int) -> None:
        current = self.values["MODE"]
        if value >= current or value < 0:
            return  # software may only lower the mode
        if value == SafetyMode.ESTOP:
            self.estop("software MODE := ESTOP")
        else:
            self._go_idle()

    def _go_idle(self) -> None:
        self.values["MODE"] = SafetyMode.IDLE
        self._hb_armed = False
        for p in self._arm():
            if p.ready:
                p._set_mode(MotorMode.IDLE)

    def estop(self, reason: str = "E-stop") -> None:
        """Enter E-stop: arm pucks lose power, ZERO is cleared."""
        self.values["MODE"] = SafetyMode.ESTOP
        self.values["ZERO"] = 0
        self._auto_armed = False
        self.auto_hold = True
        self._hb_armed = False
        self._vfault_t = None
        for p in self._arm():
            p.power_off()
        self._counts = [None] * 7
        self._heard = 0
        self._prev_pts = None
        self._log("estop", reason)

    def fault(self, code: str, detail: str) -> None:
        """A safety fault while ACTIVE: drop to IDLE, arm pucks IDLE, latch the status."""
        if code == "velocity":
            self.status_vel = FAULT
        elif code == "torque":
            self.status_torque = FAULT
        elif code == "heartbeat":
            self.status_hb = FAULT
        self._log("fault", f"{code}: {detail}")
        self.auto_hold = True
        self._auto_armed = False
        self._go_idle()

    def press(self, button: str, *, by: str = "person") -> None:
        """A pendant button is pressed: ``shift_idle``, ``shift_activate``, ``estop`` or ``reset``.

        ``reset`` is what a person does to recover: release the E-stop (if engaged), clear the
        latched faults and Shift+Idle (from E-stop the arm pucks power up in STAT RESET, to be
        woken and zeroed again). A press by a person (``by="person"``) lifts
        :attr:`auto_hold`; the automatic presses pass ``by="auto"``.

        Raises
        ------
        ValueError
            For an unknown button.
        """
        if button not in BUTTONS:
            raise ValueError(f"unknown pendant button {button!r}; use one of {BUTTONS}")
        self._button = "shift_idle" if button == "reset" else button
        self._button_until = self._delay_now() + BUTTON_SHOW_S
        self.last_press = (self._now(), button, by)
        self._log("pendant", button if by == "person" else f"{button} (auto)")
        if by == "person":
            self.auto_hold = button == "estop"
        mode = self.values["MODE"]
        if button == "reset":
            self._clear_faults()
            self._auto_armed = False
            if mode == SafetyMode.ESTOP:
                self.values["MODE"] = SafetyMode.IDLE
                for p in self._arm():
                    p.power_on(Status.RESET)
                    p.on_reboot()
            elif mode == SafetyMode.ACTIVE:
                self._go_idle()
            return
        if button == "estop":
            if mode != SafetyMode.ESTOP:
                self.estop("pendant E-stop")
            return
        if button == "shift_idle":
            self._clear_faults()
            if mode == SafetyMode.ESTOP:
                self.values["MODE"] = SafetyMode.IDLE
                for p in self._arm():
                    p.power_on(Status.RESET)
                    p.on_reboot()
            elif mode == SafetyMode.ACTIVE:
                self._go_idle()
            return
        # shift_activate
        if mode != SafetyMode.IDLE:
            return  # from E-stop the user must shift-idle first
        self._clear_faults()
        self.values["MODE"] = SafetyMode.ACTIVE
        self._hb_armed = False
        self._auto_armed = False
        for p in self._arm():
            if p.ready:
                p._set_mode(MotorMode.TORQUE)

    def _clear_faults(self) -> None:
        self.status_vel = SAFE
        self.status_torque = SAFE
        self.status_hb = SAFE
        self._vfault_t = None
        self.max_torque = 0

    # ------------------------------------------------------------------ plain properties

    def _write_zero(self, value: int) -> None:
        old = self.values.get("ZERO", 0)
        self.values["ZERO"] = value
        if value != 1:
            return
        if self.auto_policy == "per-zeroing" and old != 1:
            self._auto_armed = True
            self._auto_count = 0
        elif self.auto_policy == "per-session":
            self._session_start("zeroed (ZERO := 1)")

    def _read_zero(self) -> int:
        value = self.values.get("ZERO", 0)
        if value == 1 and self.auto_policy == "per-session":
            self._session_start("found ZERO = 1")
        return value

    def _session_start(self, how: str) -> None:
        """A driver session announced itself (per-session policy): count 5 cycles, then press."""
        if self._auto_armed:
            self._auto_count = 0  # 5 cycles of *this* session (the last one may not have run)
            return
        mode = self.values["MODE"]
        if mode == SafetyMode.ACTIVE and self._arm_idle():
            # the previous session ended with the arm IDLE and no time passed since (lockstep)
            self._log("session_end", "board ACTIVE, every arm puck IDLE")
            self.press("shift_idle", by="auto")
            mode = self.values["MODE"]
        if mode != SafetyMode.IDLE:
            return
        if self.auto_hold:
            self._log("session", f"{how}; waiting for a pendant press after a fault or E-stop")
            return
        self.sessions += 1
        self._auto_armed = True
        self._auto_count = 0
        self._log("session", how)

    def _write_ifault(self, value: int) -> None:
        self.values["IFAULT"] = max(0, value)

    def pen(self) -> int:
        """The PEN bit field (spec §4.5)."""
        mode = self.values["MODE"]
        vel = self.status_vel if self.status_vel == FAULT else (WARNING if self._vel_warn else SAFE)
        tq = self.status_torque
        if tq != FAULT and (self._torque_warn[1] or self._torque_warn[2]):
            tq = WARNING
        word = (
            (1 << vel)
            | ((1 << tq) << 3)
            | ((1 << SAFE) << 6)
            | ((1 << self.status_hb) << 9)
            | ((1 << SAFE) << 12)
        )
        if mode == SafetyMode.ESTOP:
            disp = "E"
        elif self.status_hb == FAULT:
            disp = "H"
        elif FAULT in (self.status_vel, self.status_torque):
            disp = "L"
        else:
            disp = "0"
        word |= _DISPLAY[disp] << 16
        if mode == SafetyMode.IDLE:
            word |= 1 << 24
        elif mode == SafetyMode.ACTIVE:
            word |= 1 << 25
        button = self._button if self._delay_now() < self._button_until else None
        word |= _BUTTON_BITS[button] << 26
        return word

    _vel_warn = False

    def state(self) -> dict:
        """A JSON-friendly view of the board and the pendant (``wamctl sim status``)."""
        pen = self.pen()
        vel = pen & 0b111
        names = lambda bits: _STATUS_NAMES[(bits & 0b111).bit_length() - 1]  # noqa: E731
        faults = [
            n
            for n, v in (
                ("velocity", self.status_vel),
                ("torque", self.status_torque),
                ("heartbeat", self.status_hb),
            )
            if v == FAULT
        ]
        last = self.last_press
        return {
            "mode": SafetyMode(self.values["MODE"]).name,
            "zero": self.values.get("ZERO", 0),
            "status": {
                "velocity": names(vel),
                "torque": names(pen >> 3),
                "voltage": names(pen >> 6),
                "heartbeat": names(pen >> 9),
                "other": names(pen >> 12),
            },
            "latched_faults": faults,
            "speed_m_s": self.speed,
            "max_torque": self.max_torque,
            "pendant": {
                "display": _DISPLAY_CHAR.get((pen >> 16) & 0xFF, "?"),
                "idle_light": bool(pen & (1 << 24)),
                "activate_light": bool(pen & (1 << 25)),
                "auto_activate": self.auto_policy,
                "auto_hold": self.auto_hold,
                "waiting_cycles": (
                    AUTO_ACTIVATE_CYCLES - self._auto_count if self._auto_armed else None
                ),
                "sessions": self.sessions,
                "last_press": (
                    None if last is None else {"t": last[0], "button": last[1], "by": last[2]}
                ),
            },
        }

    # ------------------------------------------------------------------ what it overhears

    def on_packed_torques(self, group: int, values: tuple[int, int, int, int]) -> None:
        if group not in (1, 2):
            return
        tl1 = self.values.get("TL1", 0)
        tl2 = self.values.get("TL2", 0)
        peak = max(abs(values[0]), abs(values[1]), abs(values[2]), abs(values[3]))
        if peak > self.max_torque:
            self.max_torque = peak
        self._torque_warn[group] = tl1 > 0 and peak > tl1
        if tl2 > 0 and peak > tl2 and self.values["MODE"] == SafetyMode.ACTIVE:
            self.fault("torque", f"|T| = {peak} > TL2 = {tl2} on group {group}")

    def overhear(self, src: int, group: int, data: bytes) -> None:
        if group != Group.MOTOR_POSITION or not 1 <= src <= 7 or len(data) not in (3, 6):
            return
        self.overheard += 1
        t = self._now()
        self._last_pos_t = t
        if self.values["MODE"] == SafetyMode.ACTIVE:
            self._hb_armed = True
        raw = ((data[0] & 0x3F) << 16) | (data[1] << 8) | data[2]
        if raw & 0x200000:
            raw -= 1 << 22
        i = src - 1
        prev = self._counts[i]
        self._counts[i] = raw
        self._unwrapped[i] = raw if prev is None else self._unwrapped[i] + _wrap22(raw - prev)
        self._heard |= 1 << i
        if self._heard == 0x7F:
            self._heard = 0
            self._sample(t)

    @property
    def between_samples(self) -> bool:
        """Some, not all, of the seven position replies of a cycle were overheard so far."""
        return self._heard != 0

    def overhear_arm_positions(self, raws: list[int]) -> None:
        """The seven position replies of one GET P cycle at once (the server's tick path).

        Exactly what :meth:`overhear` does for pucks 1..7 in order, in one pass: ``raws[i]``
        is puck ``i + 1``'s 22-bit signed count. Only valid when no partial cycle is pending
        (:attr:`between_samples` false); the server checks.
        """
        self.overheard += 7
        t = self._now()
        self._last_pos_t = t
        if self.values["MODE"] == SafetyMode.ACTIVE:
            self._hb_armed = True
        counts, u = self._counts, self._unwrapped
        for i in range(7):
            raw = raws[i]
            prev = counts[i]
            counts[i] = raw
            u[i] = raw if prev is None else u[i] + _wrap22(raw - prev)
        self._heard = 0
        self._sample(t)

    def _sample(self, t: float) -> None:
        u = self._unwrapped
        m0, m1, m2, m3 = (
            u[0] * _RAD_PER_COUNT,
            u[1] * _RAD_PER_COUNT,
            u[2] * _RAD_PER_COUNT,
            u[3] * _RAD_PER_COUNT,
        )
        q = [r[0] * m0 + r[1] * m1 + r[2] * m2 + r[3] * m3 for r in _M2JP4]
        prev, prev_t = self._prev_pts, self._prev_t
        if prev is not None and t <= prev_t:
            return  # no simulated time passed since the last sample: nothing to learn
        self._prev_pts, self._prev_t = q, t
        mode = self.values["MODE"]
        if self._auto_armed and mode == SafetyMode.IDLE and self.values.get("ZERO", 0) == 1:
            self._auto_count += 1
            if self._auto_count >= AUTO_ACTIVATE_CYCLES:
                self._auto_armed = False
                self._log("auto_activate", f"after {AUTO_ACTIVATE_CYCLES} cycles with ZERO = 1")
                self.press("shift_activate", by="auto")
                mode = self.values["MODE"]
        if prev is None:
            return
        dt = t - prev_t
        if self.values.get("IFAULT", 0) > 0:
            self.values["IFAULT"] -= 1
            return
        vl1 = self.values.get("VL1", 0)
        vl2 = self.values.get("VL2", 0)
        # cheap upper bound first: no point of the 4-DOF arm is farther than _REACH from any
        # of the first four axes, so |v| <= _REACH * sum|dq| / dt; compute the kinematics only
        # when the bound could cross a threshold
        bound = (
            _REACH
            * (
                abs(q[0] - prev[0])
                + abs(q[1] - prev[1])
                + abs(q[2] - prev[2])
                + abs(q[3] - prev[3])
            )
            / dt
        )
        limit = min(x for x in (vl1, vl2, 1 << 30) if x > 0) / 4096.0
        if bound < limit and self._vfault_t is None:
            self.speed = bound
            self._vel_warn = False
            return
        a, b = four_dof_points(q), four_dof_points(prev)
        speed = max(math.dist(a[0], b[0]), math.dist(a[1], b[1])) / dt
        self.speed = speed
        q412 = speed * 4096.0
        self._vel_warn = vl1 > 0 and q412 > vl1
        over = vl2 > 0 and q412 > vl2
        if over and mode == SafetyMode.ACTIVE:
            self._vfault_t = t
            self.fault("velocity", f"{speed:.3f} m/s > VL2 = {vl2 / 4096:.3f} m/s")
        elif self._vfault_t is not None:
            if not over:
                self._vfault_t = None
            elif t - self._vfault_t >= ESCALATION_TIME:
                self._vfault_t = None
                self.estop(f"velocity still above VL2 {ESCALATION_TIME} s after the fault")

    def tick(self, t: float) -> None:
        """Called after every physics step: the heartbeat watch (simulated time)."""
        if (
            self._hb_armed
            and self.values["MODE"] == SafetyMode.ACTIVE
            and self._last_pos_t is not None
            and t - self._last_pos_t > HEARTBEAT_TIMEOUT
        ):
            self._hb_armed = False
            if self.auto_policy == "per-session" and self._arm_idle():
                # the driver stopped cleanly (every arm puck IDLE), then left: end of a
                # session, and the person presses Shift+Idle; nothing to latch
                self._log("session_end", "position replies stopped with every arm puck IDLE")
                self.press("shift_idle", by="auto")
                return
            self.fault(
                "heartbeat", f"no position replies for {(t - self._last_pos_t) * 1e3:.0f} ms"
            )


class Pendant:
    """The WAM pendant, for people, scripts and tests.

    ``press("shift_activate")`` etc., or the verbs of ``wamctl sim pendant``:
    ``press("activate" | "idle" | "estop" | "reset")`` (see :data:`PENDANT_VERBS`).
    """

    BUTTONS = BUTTONS
    VERBS = tuple(PENDANT_VERBS)

    def __init__(self, safety: SafetyPuck, lock=None):
        self._safety = safety
        self._lock = lock

    def press(self, button: str) -> None:
        """Press a button (``shift_idle``, ``shift_activate``, ``estop``, ``reset``) or a verb.

        Raises
        ------
        ValueError
            For an unknown button.
        """
        button = PENDANT_VERBS.get(button, button)
        if button not in BUTTONS:
            raise ValueError(
                f"unknown pendant button {button!r}; use one of {tuple(PENDANT_VERBS)}"
            )
        if self._lock is None:
            self._safety.press(button)
        else:
            with self._lock:
                self._safety.press(button)

    @property
    def mode(self) -> SafetyMode:
        """The safety MODE the pendant's lights show."""
        return SafetyMode(self._safety.values["MODE"])

"""The safety module (puck 10): modes, limits in SI units, zeroing flag, faults (spec §4.5-4.6).

The safety puck watches every packed torque (groups 1, 2) and every position reply (group 3).
On a fault it drops MODE from ACTIVE to IDLE; the pendant's Shift+Activate is the only way
back up (software may only *lower* the mode). :meth:`SafetyModule.fault` turns the mode and
the PEN word into a :class:`~wamctl.errors.SafetyFault` with a readable reason.

Limits (spec §4.5, libbarrett ``SafetyModule``):

* velocity: VL2 (fault) and VL1 (warning) in Q4.12 m/s, ``int(m_per_s * 4096)``;
* torque: TL2 (fault) and TL1 (warning) in puck units, ``int(N·m * ipnm)`` with
  ``ipnm = 2700`` by default ("N·m at each motor, assuming equal IPNM");
* the warning defaults to 0.9 × the fault value.

The wiki asks for at least 10 ms between configuration writes; ``config_spacing`` (seconds)
is slept between them.
"""

from __future__ import annotations

import time
import weakref
from collections.abc import Callable
from dataclasses import dataclass

from wamctl.devices.pendant import PendantState, decode_pendant
from wamctl.devices.puck import DEFAULT_GET_RETRIES, DEFAULT_GET_TIMEOUT, Puck
from wamctl.errors import ConfigurationError, SafetyFault, WamError
from wamctl.puck.codec import MAX_PUCK_TORQUE
from wamctl.puck.ids import Group
from wamctl.puck.properties import SafetyMode

__all__ = [
    "DEFAULT_IPNM",
    "IFAULT_VELOCITY_HISTORY",
    "REQUIRED_GROUPS",
    "SafetyLimits",
    "SafetyModule",
    "describe_fault",
]

#: libbarrett ``Puck::DEFAULT_IPNM``: the IPNM assumed when converting torque limits.
DEFAULT_IPNM = 2700
#: IFAULT value that makes the safety puck ignore the next velocity fault (libbarrett).
IFAULT_VELOCITY_HISTORY = 5
_Q412 = 4096.0
_LIMIT_NAMES = ("VL1", "VL2", "TL1", "TL2")
#: The groups the safety puck must listen to: the two torque groups and the position replies.
REQUIRED_GROUPS = {"GRPA": int(Group.LOWER_WAM), "GRPB": int(Group.UPPER_WAM),
                   "GRPC": int(Group.MOTOR_POSITION)}


@dataclass(frozen=True)
class SafetyLimits:
    """Safety thresholds in SI units (and the raw property values).

    Attributes
    ----------
    velocity_warning, velocity_fault : float
        m/s at the elbow / 4-DOF end point (0 fault = never velocity-fault).
    torque_warning, torque_fault : float
        N·m at each motor, with ``ipnm`` puck units per N·m.
    raw : dict
        ``{"VL1": int, "VL2": int, "TL1": int, "TL2": int}``.
    ipnm : float
    """

    velocity_warning: float
    velocity_fault: float
    torque_warning: float
    torque_fault: float
    raw: dict
    ipnm: float = DEFAULT_IPNM


def describe_fault(mode: int, pendant: PendantState | None, limits: dict | None = None) -> SafetyFault:
    """A :class:`SafetyFault` with a readable reason for a safety mode below ACTIVE.

    Parameters
    ----------
    mode : int
        Safety MODE (0 ESTOP, 1 IDLE).
    pendant : PendantState or None
        The decoded PEN word, if it could be read.
    limits : dict, optional
        Raw limits (``TL2``, ``VL2``) to quote in the reason.
    """
    limits = limits or {}
    if mode == SafetyMode.ESTOP:
        return SafetyFault(
            "E-stop: the safety module is in ESTOP and the arm pucks are unpowered "
            "(release the E-stop, Shift+Idle, then start again)",
            code="estop",
        )
    faults = pendant.faults if pendant is not None else ()
    if "torque" in faults:
        tl2 = limits.get("TL2")
        extra = f" (TL2 = {tl2} puck units ≈ {tl2 / DEFAULT_IPNM:.2f} N·m at IPNM {DEFAULT_IPNM})" if tl2 else ""
        return SafetyFault(
            f"torque fault: a commanded motor torque exceeded the safety limit{extra}; "
            "the safety module dropped the arm to IDLE",
            code="torque",
        )
    if "velocity" in faults:
        vl2 = limits.get("VL2")
        extra = f" (VL2 = {vl2 / _Q412:.2f} m/s)" if vl2 else ""
        return SafetyFault(
            f"velocity fault: the arm moved faster than the safety limit{extra}; "
            "the safety module dropped the arm to IDLE",
            code="velocity",
        )
    if "heartbeat" in faults:
        return SafetyFault(
            "heartbeat fault: the safety module stopped seeing position replies "
            "(the control loop stalled or stopped polling)",
            code="heartbeat",
        )
    if "voltage" in faults:
        return SafetyFault("voltage fault: motor supply voltage out of range", code="voltage")
    if "other" in faults:
        return SafetyFault("safety module reports a fault of class OTHER", code="other")
    return SafetyFault(
        "the safety module is IDLE (Shift+Idle pressed, or a fault without a flagged cause); "
        "torques are not applied",
        code="idle",
    )


class SafetyModule:
    """Client for the safety puck.

    Parameters
    ----------
    puck : Puck
        Puck 10, READY (the safety puck boots READY; it is never woken).
    config_spacing : float
        Seconds slept between configuration writes (wiki: at least 10 ms).
    ipnm : float
        Puck units per motor N·m used for the torque limits.
    """

    def __init__(self, puck: Puck, *, config_spacing: float = 0.01, ipnm: float = DEFAULT_IPNM):
        self.puck = puck
        self.config_spacing = float(config_spacing)
        self.ipnm = float(ipnm)
        self.mode_prop_id = puck.prop("MODE").id if puck.has("MODE") else 8
        self._step_listeners: list[weakref.WeakMethod] = []

    @property
    def id(self) -> int:
        return self.puck.id

    def _pause(self) -> None:
        if self.config_spacing > 0:
            time.sleep(self.config_spacing)

    # ------------------------------------------------------------------ mode

    def mode(self, timeout: float = DEFAULT_GET_TIMEOUT, retries: int = DEFAULT_GET_RETRIES) -> SafetyMode:
        """The safety MODE: ESTOP, IDLE or ACTIVE."""
        return SafetyMode(self.puck.get("MODE", timeout, retries))

    def set_mode(self, mode: SafetyMode | int) -> None:
        """Lower the safety mode (IDLE or ESTOP).

        Raises
        ------
        ConfigurationError
            For ACTIVE: software cannot raise the mode (press Shift+Activate).
        """
        mode = SafetyMode(mode)
        if mode is SafetyMode.ACTIVE:
            raise ConfigurationError(
                "software can only lower the safety mode; press Shift+Activate on the pendant"
            )
        self.puck.set("MODE", int(mode), blocking=True)

    def wait_for_mode(self, mode: SafetyMode | int, timeout: float, *, poll: float = 0.05) -> SafetyMode:
        """Poll MODE every ``poll`` seconds until it equals ``mode``.

        Raises
        ------
        SafetyFault
            If ``timeout`` seconds pass first (code ``"idle"``, or ``"estop"`` when in ESTOP).
        """
        want = SafetyMode(mode)
        deadline = time.monotonic() + float(timeout)
        current = self.mode()
        while current is not want:
            if time.monotonic() >= deadline:
                hint = "press Shift+Activate" if want is SafetyMode.ACTIVE else "press Shift+Idle"
                raise SafetyFault(
                    f"safety module is {current.name}, not {want.name}, after {timeout:.1f} s: {hint}",
                    code="estop" if current is SafetyMode.ESTOP else "idle",
                )
            time.sleep(poll)
            current = self.mode()
        return current

    # ------------------------------------------------------------------ limits

    def limits(self) -> SafetyLimits:
        """Read VL1, VL2, TL1, TL2 and convert them to m/s and N·m."""
        raw = {name: self.puck.get(name) for name in _LIMIT_NAMES}
        return SafetyLimits(
            velocity_warning=raw["VL1"] / _Q412,
            velocity_fault=raw["VL2"] / _Q412,
            torque_warning=raw["TL1"] / self.ipnm,
            torque_fault=raw["TL2"] / self.ipnm,
            raw=raw,
            ipnm=self.ipnm,
        )

    def set_velocity_limit(self, fault: float, warning: float | None = None) -> None:
        """Velocity fault (VL2) and warning (VL1) thresholds in m/s (warning = 0.9 × fault).

        ``fault = 0`` disables velocity faults. Raises ConfigurationError outside 0..7.99 m/s.
        """
        warning = 0.9 * fault if warning is None else warning
        for what, v in (("fault", fault), ("warning", warning)):
            if not 0.0 <= v < 32768 / _Q412:
                raise ConfigurationError(f"velocity {what} limit {v} m/s outside 0..8 m/s")
        if warning > fault > 0:
            raise ConfigurationError(f"velocity warning {warning} m/s above the fault {fault} m/s")
        self.puck.set("VL2", int(fault * _Q412))
        self._pause()
        self.puck.set("VL1", int(warning * _Q412), blocking=True)
        self._pause()

    def set_torque_limit(self, fault: float, warning: float | None = None, *, ipnm: float | None = None) -> None:
        """Torque fault (TL2) and warning (TL1) thresholds in motor N·m (warning = 0.9 × fault)."""
        ipnm = self.ipnm if ipnm is None else float(ipnm)
        warning = 0.9 * fault if warning is None else warning
        for what, v in (("fault", fault), ("warning", warning)):
            if not 0.0 <= v * ipnm < 32768:
                raise ConfigurationError(
                    f"torque {what} limit {v} N·m × IPNM {ipnm:g} does not fit TL1/TL2 (16-bit)"
                )
        if warning > fault:
            raise ConfigurationError(f"torque warning {warning} N·m above the fault {fault} N·m")
        self.puck.set("TL2", int(fault * ipnm))
        self._pause()
        self.puck.set("TL1", int(warning * ipnm), blocking=True)
        self._pause()

    def verify_configuration(self, *, repair: bool = True) -> list[str]:
        """Check what the driver relies on; repair what has one right value, refuse the rest.

        * GRPA/GRPB/GRPC must be 1, 2, 3: the module hears the packed torques (groups 1, 2)
          it checks against TL1/TL2 and the position replies (group 3) it checks against
          VL1/VL2 and takes as the heartbeat. A wrong group is set right and read back.
        * TL2 must be in 1..8191 (0 switches the torque fault off; above 8191 it can never
          trip, puck torques saturate there) and VL2 in 1..32767 (0 switches the velocity
          fault off): refused, the driver does not pick a limit for the user.
        * TL1 must be in 1..TL2 and VL1 in 1..VL2 (warnings): set to 0.9 × the fault value.
        * MODE must be 0, 1 or 2.

        Parameters
        ----------
        repair : bool
            False: refuse what would be repaired, too.

        Returns
        -------
        list of str
            One line per repair made (empty when all was right).

        Raises
        ------
        ConfigurationError
            Naming the property, its value and what is needed.
        """
        notes: list[str] = []
        puck = self.puck

        def fix(name: str, value: int, want: int, why: str) -> None:
            if not repair:
                raise ConfigurationError(f"safety puck {name} = {value}, needed {want}: {why}")
            puck.set(name, want, blocking=True)
            back = puck.get(name)
            if back != want:
                raise ConfigurationError(
                    f"safety puck {name} = {back} after writing {want} ({why}); refusing to run")
            notes.append(f"safety puck {name} was {value}, set to {want} ({why})")
            self._pause()

        for name, want in REQUIRED_GROUPS.items():
            value = puck.get(name)
            if value != want:
                fix(name, value, want, "the safety module must hear groups 1, 2 and 3")
        raw = {name: puck.get(name) for name in _LIMIT_NAMES}
        if not 0 < raw["TL2"] <= MAX_PUCK_TORQUE:
            raise ConfigurationError(
                f"safety puck TL2 = {raw['TL2']}: the torque fault is off or can never trip "
                f"(needed 1..{MAX_PUCK_TORQUE}); set one with SafetyModule.set_torque_limit()")
        if not 0 < raw["VL2"] < 32768:
            raise ConfigurationError(
                f"safety puck VL2 = {raw['VL2']}: the velocity fault is off (needed 1..32767); "
                "set one with SafetyModule.set_velocity_limit()")
        for warn, fault in (("TL1", "TL2"), ("VL1", "VL2")):
            if not 0 < raw[warn] <= raw[fault]:
                fix(warn, raw[warn], int(0.9 * raw[fault]),
                    f"the warning must be in 1..{fault} = {raw[fault]}")
        mode = puck.get("MODE")
        if mode not in (SafetyMode.ESTOP, SafetyMode.IDLE, SafetyMode.ACTIVE):
            raise ConfigurationError(f"safety puck MODE = {mode}: not ESTOP, IDLE or ACTIVE")
        return notes

    def load_default_limits(self) -> None:
        """For VL1, VL2, TL1, TL2: SET DEF := id, SET LOAD := id, GET STAT (spec §4.4 step 7).

        This restores the saved limits, so whatever an earlier program set is forgotten.
        """
        for name in _LIMIT_NAMES:
            pid = self.puck.prop(name).id
            self.puck.set("DEF", pid)
            self._pause()
            self.puck.set("LOAD", pid, blocking=True)
            self._pause()

    # ------------------------------------------------------------------ zeroing, faults

    def is_zeroed(self) -> bool:
        """ZERO = 1: the WAM has been zeroed since the safety module powered up."""
        return self.puck.get("ZERO") == 1

    def set_zeroed(self) -> None:
        """SET ZERO := 1 (after defining the positions)."""
        self.puck.set("ZERO", 1, blocking=True)

    def ignore_next_velocity_fault(self) -> None:
        """SET IFAULT := 5, before a step change of the reported positions (zeroing, start-up).

        Also tells the listeners (:meth:`on_position_step`: the arm's jump check) that the
        next positions may step.
        """
        self.puck.set("IFAULT", IFAULT_VELOCITY_HISTORY, blocking=True)
        alive = []
        for ref in self._step_listeners:
            fn = ref()
            if fn is not None:
                fn()
                alive.append(ref)
        self._step_listeners = alive

    def on_position_step(self, method: Callable[[], None]) -> None:
        """Call the bound ``method`` whenever a position step is announced (weakly held)."""
        self._step_listeners.append(weakref.WeakMethod(method))

    def pendant_state(self) -> PendantState:
        """Read and decode PEN."""
        return decode_pendant(self.puck.get("PEN"))

    def fault(self, mode: int | None = None) -> SafetyFault:
        """The :class:`SafetyFault` describing why the module is not ACTIVE (not raised).

        Reads PEN and the limits to name the cause; tolerates those reads failing.
        """
        if mode is None:
            mode = self.mode()
        pendant = None
        limits: dict = {}
        try:
            pendant = self.pendant_state()
        except WamError:
            pass
        try:
            limits = {"TL2": self.puck.get("TL2"), "VL2": self.puck.get("VL2")}
        except WamError:
            pass
        return describe_fault(int(mode), pendant, limits)

    def check_active(self) -> None:
        """Raise :class:`SafetyFault` unless the mode is ACTIVE."""
        mode = self.mode()
        if mode is not SafetyMode.ACTIVE:
            raise self.fault(mode)

    def __repr__(self) -> str:
        return f"SafetyModule(puck={self.puck!r})"

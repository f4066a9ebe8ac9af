"""Start-up of the whole robot: discover, safety module, wake, transmissions, zero (spec §4.4).

:func:`connect` does what libbarrett's ``ProductManager`` + ``LowLevelWam`` constructor do:

1. discovery, one known id at a time, safety puck first (:func:`~wamctl.robot.discovery.discover`);
2. safety module start-up: DEF, LOAD, GET STAT for VL1, VL2, TL1, TL2 (§4.4 step 7); then
   its configuration is verified (:meth:`SafetyModule.verify_configuration`: groups 1, 2, 3
   repaired with a logged message, torque and velocity faults switched off refused);
3. robot kind: puck 7 woken alone, POLES read (6 wrist, 8 gimbals); wake the other arm pucks;
4. per puck GET CTS and IPNM; check P and T have the same ids on every puck; MODE IDLE to group 4;
5. transmission matrices from the model's j2mp (:mod:`wamctl.models.config`);
6. zeroing: GET ZERO on the safety puck; if not 1 (or when forced), define the home pose
   (the arm must be resting in it): MODE IDLE, IFAULT := 5, SET P per puck, ZERO := 1;
7. IFAULT := 5 again and one position update;
8. hand (pucks 11-14) and F/T sensor (puck 8, tared) when present and asked for;
9. optionally wait for the pendant's Shift+Activate (:meth:`Robot.activate`).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from wamctl.bus import Dispatcher
from wamctl.devices.ft import ForceTorqueSensor
from wamctl.devices.group import PuckGroup
from wamctl.devices.hand import Hand
from wamctl.devices.puck import Puck
from wamctl.devices.safety import SafetyModule
from wamctl.errors import ConfigurationError, DiscoveryError, SafetyFault, WamError
from wamctl.puck.ids import ARM_IDS, FT_ID, HAND_IDS, SAFETY_ID, Group
from wamctl.puck.properties import MotorMode, SafetyMode
from wamctl.robot.discovery import PROBE_WINDOW, Inventory, arm_kind, discover
from wamctl.robot.low_level import LowLevelWam
from wamctl.robot.transmission import ArmTransmission, default_j2mp
from wamctl.robot.wakeup import SETTLE, SPACING
from wamctl.robot.wakeup import wake as wake_pucks

__all__ = ["Robot", "connect", "home_pose", "joint_limits"]

_ZERO_CHOICES = ("if_needed", True, False)
log = logging.getLogger(__name__)


def home_pose(kind: str) -> np.ndarray:
    """The zeroing (home) pose of a WAM model [rad], from :mod:`wamctl.models.config`."""
    from wamctl.models import config

    table = {"wam7w": config.HOME_WAM7W, "wam7g": config.HOME_WAM7G, "wam4": config.HOME_WAM4,
             "wam3": config.HOME_WAM4[:3]}
    if kind not in table:
        raise ConfigurationError(f"no home pose for WAM model {kind!r}")
    return np.array(table[kind], dtype=float)


def joint_limits(kind: str) -> np.ndarray | None:
    """Joint limits, shape (n, 2), of a WAM model (None where the config has none)."""
    from wamctl.models import config

    if kind in ("wam7w", "wam7g"):
        return np.array(config.JOINT_LIMITS, dtype=float)
    if kind == "wam4":
        return np.array(config.JOINT_LIMITS_WAM4, dtype=float)
    return None


@dataclass
class Robot:
    """Everything :func:`connect` brought up.

    Attributes
    ----------
    wam : LowLevelWam or None
    safety : SafetyModule
    hand : Hand or None
    ft : ForceTorqueSensor or None
    pucks : dict
        id → Puck for every puck found.
    kind : str or None
        "wam7w", "wam7g", "wam4", "wam3".
    inventory : Inventory
    zeroed_now : bool
        Whether connect defined the position (False when the safety puck said ZERO = 1).
    safety_notes : list of str
        What connect repaired in the safety module's configuration.
    """

    wam: LowLevelWam | None
    safety: SafetyModule
    hand: Hand | None = None
    ft: ForceTorqueSensor | None = None
    pucks: dict[int, Puck] = field(default_factory=dict)
    kind: str | None = None
    inventory: Inventory | None = None
    zeroed_now: bool = False
    safety_notes: list[str] = field(default_factory=list)

    def activate(self, timeout: float = 30.0, *, keep_alive: bool = True, period: float = 0.002,
                 check_every: float = 0.05) -> None:
        """Wait until the safety module is ACTIVE (the user pressed Shift+Activate).

        With ``keep_alive`` the arm is read and sent zero torques every ``period`` seconds
        while waiting, as libbarrett runs its loop before activation (the safety module's
        heartbeat is the stream of position replies; in lockstep this also advances time).
        Start the control loop right after: a pause of more than a few ticks with the arm
        ACTIVE and no position requests is a heartbeat fault.

        Raises
        ------
        SafetyFault
            After ``timeout`` seconds without ACTIVE (code "idle" or "estop").
        """
        if not keep_alive or self.wam is None:
            self.safety.wait_for_mode(SafetyMode.ACTIVE, timeout, poll=check_every)
            return
        wam = self.wam
        deadline = time.monotonic() + timeout
        next_check = 0.0
        mode = None
        while True:
            now = time.monotonic()
            reading = wam.update()
            wam.zero_torques()
            if reading.safety_mode is not None:
                mode = reading.safety_mode
            elif now >= next_check:
                mode = self.safety.mode()
                next_check = now + check_every
            if mode == SafetyMode.ACTIVE:
                return
            if now >= deadline:
                raise SafetyFault(
                    f"safety module is {SafetyMode(mode).name if mode is not None else '?'}, "
                    f"not ACTIVE, after {timeout:.1f} s: press Shift+Activate on the pendant",
                    code="estop" if mode == SafetyMode.ESTOP else "idle",
                )
            sleep = period - (time.monotonic() - now)
            if sleep > 0:
                time.sleep(sleep)

    def safe_stop(self):
        """Zero torques, MODE IDLE to the arm and the safety module, confirmed (best effort).

        Returns the arm's :class:`~wamctl.robot.low_level.StopReport` (True without an arm,
        after lowering the safety module).
        """
        if self.wam is not None:
            return self.wam.safe_stop()
        try:
            self.safety.set_mode(SafetyMode.IDLE)
        except WamError as exc:
            log.warning("safe_stop: safety MODE IDLE not confirmed: %s", exc)
            return False
        return True


def connect(
    dispatcher: Dispatcher,
    *,
    wake: bool = True,
    zero: str | bool = "if_needed",
    hand: bool = True,
    ft: bool = True,
    wait_active: bool = False,
    activate_timeout: float = 30.0,
    poll_safety: bool = True,
    home=None,
    load_default_limits: bool = True,
    wake_settle: float = SETTLE,
    wake_spacing: float = SPACING,
    probe_window: float = PROBE_WINDOW,
    tare_ft: bool = True,
    require_arm: bool = True,
    repair_safety: bool = True,
) -> Robot:
    """Bring the robot up (see the module docstring for the steps).

    Parameters
    ----------
    dispatcher : Dispatcher
    wake : bool
        Wake sleeping pucks (False: every puck used must already be READY).
    zero : {"if_needed", True, False}
        Define the home pose when the safety puck's ZERO is not 1 / always / never. The arm
        must rest in the home pose when it is defined.
    hand, ft : bool
        Bring up the BarrettHand / the F/T sensor when present.
    wait_active : bool
        Finish with :meth:`Robot.activate` (``activate_timeout`` seconds).
    poll_safety : bool
        The LowLevelWam polls the safety MODE every tick (a fault is seen within 1-2 ticks).
    home : array_like, shape (n,), optional
        The zeroing pose; default the model's home from :mod:`wamctl.models.config`.
    load_default_limits : bool
        The safety module start-up of spec §4.4 step 7 (restores the saved limits).
    wake_settle, wake_spacing : float
        Seconds to wait after the wake commands / between two of them (libbarrett 1.0 / 0.01).
    probe_window : float
        Seconds each discovery probe waits.
    require_arm : bool
        Raise DiscoveryError when no arm answers (False: a hand-only or safety-only robot).
    repair_safety : bool
        Set a wrong safety-puck group (or warning limit) right, with a logged message; False
        refuses it with ConfigurationError instead.

    Raises
    ------
    DiscoveryError
        No safety puck, an E-stopped or unknown arm.
    WakeError
        A puck did not come back READY.
    ProtocolError
        Arm pucks with incompatible property tables.
    ConfigurationError
        The safety module's configuration is unusable (names the property): a torque or
        velocity fault switched off, or a group that would not take the right value.
    """
    if zero not in _ZERO_CHOICES:
        raise ConfigurationError(f"zero must be one of {_ZERO_CHOICES}, got {zero!r}")
    inv = discover(dispatcher, window=probe_window)
    if not inv.safety:
        raise DiscoveryError(
            "no safety module (puck 10) answered: is the WAM powered and the CAN cable plugged in?"
        )
    safety = SafetyModule(inv.pucks[SAFETY_ID])
    if load_default_limits:
        safety.load_default_limits()
    notes = safety.verify_configuration(repair=repair_safety)
    for line in notes:
        log.warning("connect: %s", line)

    def wake_some(pucks: list[Puck]) -> None:
        if not wake:
            asleep = [p.id for p in pucks if not p.awake]
            if asleep:
                raise DiscoveryError(f"puck(s) {asleep} are asleep and connect(wake=False) was asked")
            return
        wake_pucks(pucks, spacing=wake_spacing, settle=wake_settle)

    robot = Robot(wam=None, safety=safety, pucks=dict(inv.pucks), inventory=inv,
                  safety_notes=notes)
    if not inv.arm_ids:
        if require_arm:
            mode = safety.mode()
            if mode == SafetyMode.ESTOP:
                raise DiscoveryError(
                    "no arm pucks answered and the safety module is in E-STOP: release the E-stop "
                    "and press Shift+Idle, then connect again"
                )
            raise DiscoveryError("no arm pucks (1-7) answered; the safety module is "
                                 f"{SafetyMode(mode).name}")
    else:
        kind = arm_kind(inv, wake_one=lambda p: wake_some([p]))
        robot.kind = kind
        arm = [inv.pucks[i] for i in ARM_IDS if i in inv.pucks]
        wake_some(arm)
        robot.wam = _bring_up_arm(dispatcher, arm, safety, kind, home=home, zero=zero,
                                  poll_safety=poll_safety, robot=robot)

    if hand and inv.hand:
        hp = [inv.pucks[i] for i in HAND_IDS]
        wake_some(hp)
        robot.hand = Hand(hp)
    if ft and inv.ft:
        fp = inv.pucks[FT_ID]
        wake_some([fp])
        robot.ft = ForceTorqueSensor(fp)
        if tare_ft:
            robot.ft.tare()
    if wait_active:
        robot.activate(activate_timeout)
    return robot


def _bring_up_arm(dispatcher, arm, safety, kind, *, home, zero, poll_safety, robot) -> LowLevelWam:
    group = PuckGroup(int(Group.WAM), arm)
    group.verify(("P", "T"))
    cts = [p.get("CTS") for p in arm]
    ipnm = [p.get("IPNM") for p in arm]
    bad = [(p.id, c, i) for p, c, i in zip(arm, cts, ipnm, strict=True) if c <= 0 or i <= 0]
    if bad:
        raise DiscoveryError(f"arm pucks report unusable CTS/IPNM (id, CTS, IPNM): {bad}")
    group.set("MODE", int(MotorMode.IDLE), blocking=True)
    transmission = ArmTransmission(default_j2mp(kind), cts, ipnm)
    home_q = home_pose(kind) if home is None else np.asarray(home, dtype=float)
    wam = LowLevelWam(
        dispatcher, arm, transmission, safety=safety, poll_safety=poll_safety,
        home=home_q, joint_limits=joint_limits(kind), kind=kind,
    )
    if zero is True or (zero == "if_needed" and not safety.is_zeroed()):
        wam.define_position(home_q)
        robot.zeroed_now = True
    safety.ignore_next_velocity_fault()
    wam.update(timeout=0.05)
    return wam

"""LowLevelWam: one control tick's bus traffic for the arm (spec §5.2-5.6).

Each tick::

    update(timeout)        GET P → group 4 (0x404); the n arm pucks answer on group 3; the
                           replies are collected by source within ``timeout`` seconds;
                           counts → joint angles (p2jp). With ``poll_safety`` the same tick
                           also GETs the safety MODE (reply key (10, 6)).
    command_torques(jt)    joint N·m → puck units (j2pt) → floor(saturate(±8191)) → packed
                           frames to groups 1 (pucks 1-4) and 2 (pucks 5-7).

The per-tick path allocates no numpy arrays: every array lives on the object and is written
in place. :meth:`LowLevelWam.update` returns the same :class:`JointReading` every tick, with
its arrays overwritten; call :meth:`JointReading.copy` to keep one.

The 22-bit position wraps at ±2^21 counts (±512 motor revolutions), far outside the joint
ranges, so counts are used as they come. Secondary (joint) encoders are not used: on a DLC-6
reply only the motor count is taken.

Every reply goes through :mod:`wamctl.robot.integrity` before it becomes a joint angle: a
reply counts only for the tick whose request it answers (late ones are counted and dropped),
frames of an impossible length or content on the arm's reply ids are counted and ignored,
a position that moved faster than the motor can is rejected (several ticks in a row:
:class:`~wamctl.errors.SensorFault`), and a motor whose count stays frozen under a torque
that must move it is a stuck encoder (:class:`~wamctl.errors.SensorFault`).
:attr:`LowLevelWam.integrity` holds the counters.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import can
import numpy as np

from wamctl.bus import Dispatcher
from wamctl.devices.puck import Puck, reply_matcher
from wamctl.devices.safety import SafetyModule
from wamctl.errors import BusOffError, ConfigurationError, ControlError, WamError
from wamctl.puck import codec
from wamctl.puck.ids import HOST_ID, SAFETY_ID, Group, can_id
from wamctl.puck.properties import MotorMode, SafetyMode
from wamctl.robot.integrity import ReadingIntegrity
from wamctl.robot.transmission import ArmTransmission

__all__ = ["DEFAULT_TICK_TIMEOUT", "JointReading", "LowLevelWam", "StopReport"]

log = logging.getLogger(__name__)

#: Default seconds update() waits for the tick's replies (a 2 ms tick leaves ~1.5 ms).
DEFAULT_TICK_TIMEOUT = 0.0015
_SAFETY_REPLY_ID = can_id(SAFETY_ID, int(Group.OTHER), group=True)  # 0x546
_MODE_ID = 8
_STAT_ID = 5
_MODE_REPLY = 0x80 | _MODE_ID


@dataclass
class StopReport:
    """What :meth:`LowLevelWam.safe_stop` did and what it could confirm.

    Truthy when the stop commands went out (zero torques, MODE IDLE to the arm and to the
    safety module); :attr:`ok` when, in addition, every arm puck answered MODE = IDLE and the
    safety module answered IDLE (or ESTOP).

    Attributes
    ----------
    sent : bool
    confirmed : list of int
        Arm pucks that answered MODE = IDLE.
    unconfirmed : list of int
        Arm pucks that did not (silent, unpowered, bus-off, or another mode).
    safety_mode : int or None
        The safety MODE read back (None: no answer).
    problems : list of str
        One line per thing that did not work.
    """

    sent: bool = True
    confirmed: list[int] = field(default_factory=list)
    unconfirmed: list[int] = field(default_factory=list)
    safety_mode: int | None = None
    problems: list[str] = field(default_factory=list)

    def __bool__(self) -> bool:
        return self.sent

    @property
    def ok(self) -> bool:
        return (self.sent and not self.unconfirmed
                and self.safety_mode in (SafetyMode.IDLE, SafetyMode.ESTOP))

    def summary(self) -> str:
        """One line for a person."""
        if self.ok:
            return f"arm stopped: pucks {self.confirmed} IDLE, safety module " \
                   f"{SafetyMode(self.safety_mode).name}"
        return "arm stop not confirmed: " + "; ".join(self.problems or ["unknown"])


class JointReading:
    """The arm's state as read in one tick (reused: see :meth:`copy`).

    Attributes
    ----------
    q : ndarray, shape (n,)
        Joint angles [rad]; joints whose reply was missing keep their last value.
    counts : ndarray, shape (n,)
        Motor encoder counts (float64 holding integers).
    dq : ndarray, shape (n,)
        Backward-difference joint velocity [rad/s] over the time since the previous update
        (unfiltered; 0 on the first tick).
    missing : ndarray of bool, shape (n,)
        Joints whose position reply did not arrive this tick.
    n_missing : int
    rejected : ndarray of bool, shape (n,)
        Joints whose position was rejected as a jump this tick (they keep their last value).
    n_rejected : int
    n_late : int
        Replies to earlier ticks that arrived in this one (dropped).
    safety_mode : int or None
        Safety MODE read this tick (0 ESTOP, 1 IDLE, 2 ACTIVE), None when not polled or lost.
    t : float
        Time of the reading [s] (``now`` passed to update, else ``time.monotonic()``).
    tick : int
        Number of updates so far, starting at 1.
    """

    __slots__ = ("counts", "dq", "missing", "n_late", "n_missing", "n_rejected", "q", "rejected",
                 "safety_mode", "t", "tick")

    def __init__(self, n: int):
        self.q = np.zeros(n)
        self.counts = np.zeros(n)
        self.dq = np.zeros(n)
        self.missing = np.zeros(n, dtype=bool)
        self.n_missing = 0
        self.rejected = np.zeros(n, dtype=bool)
        self.n_rejected = 0
        self.n_late = 0
        self.safety_mode: int | None = None
        self.t = 0.0
        self.tick = 0

    def copy(self) -> JointReading:
        """A snapshot that later updates do not overwrite."""
        out = JointReading(len(self.q))
        out.q[:] = self.q
        out.counts[:] = self.counts
        out.dq[:] = self.dq
        out.missing[:] = self.missing
        out.n_missing = self.n_missing
        out.rejected[:] = self.rejected
        out.n_rejected = self.n_rejected
        out.n_late = self.n_late
        out.safety_mode = self.safety_mode
        out.t = self.t
        out.tick = self.tick
        return out

    def as_dict(self) -> dict[str, object]:
        return {
            "t": self.t,
            "tick": self.tick,
            "q": self.q.tolist(),
            "dq": self.dq.tolist(),
            "counts": [int(c) for c in self.counts],
            "n_missing": self.n_missing,
            "n_rejected": self.n_rejected,
            "n_late": self.n_late,
            "safety_mode": self.safety_mode,
        }

    def __repr__(self) -> str:
        return (f"JointReading(tick={self.tick}, q={np.array2string(self.q, precision=4)}, "
                f"n_missing={self.n_missing}, safety_mode={self.safety_mode})")


class LowLevelWam:
    """The arm's pucks as one device: positions in, torques out.

    Parameters
    ----------
    dispatcher : Dispatcher
    pucks : sequence of Puck
        Arm pucks in joint order (ids 1..n), awake.
    transmission : ArmTransmission
        Built from the arm's j2mp and the pucks' CTS and IPNM.
    safety : SafetyModule, optional
        Needed for :meth:`define_position` (IFAULT, ZERO) and safety polling.
    torque_groups : sequence of int
        Packed-torque groups, 4 consecutive pucks per group (default 1 then 2).
    poll_safety : bool
        Also GET the safety MODE in every :meth:`update`.
    home : array_like, shape (n,), optional
        Home pose [rad] (the zeroing pose).
    joint_limits : array_like, shape (n, 2), optional
        (lower, upper) joint limits [rad].
    kind : str
        "wam7w", "wam7g", "wam4" or "wam3".
    period : float
        Control period [s], the least time one update stands for in the jump check.
    integrity : ReadingIntegrity, optional
        The reply checks with their settings (default: built from the transmission,
        ``period`` and ``joint_limits``).

    Attributes
    ----------
    n_dof : int
    reading : JointReading
        The object every update() fills.
    last_puck_torques : ndarray, shape (n,)
        The puck units last sent (after saturation and floor).
    integrity : ReadingIntegrity
        Late/garbage/rejected/stuck counters in ``integrity.stats``.
    """

    def __init__(
        self,
        dispatcher: Dispatcher,
        pucks: Sequence[Puck],
        transmission: ArmTransmission,
        *,
        safety: SafetyModule | None = None,
        torque_groups: Sequence[int] = (int(Group.LOWER_WAM), int(Group.UPPER_WAM)),
        poll_safety: bool = False,
        home=None,
        joint_limits=None,
        kind: str = "wam7w",
        period: float = 0.002,
        integrity: ReadingIntegrity | None = None,
    ):
        n = len(pucks)
        if transmission.n != n:
            raise ConfigurationError(f"transmission is for {transmission.n} joints, got {n} pucks")
        n_groups = math.ceil(n / 4)
        if len(torque_groups) < n_groups:
            raise ConfigurationError(f"{n} pucks need {n_groups} torque groups, got {list(torque_groups)}")
        if poll_safety and safety is None:
            raise ConfigurationError("poll_safety needs the safety module")
        self.dispatcher = dispatcher
        self.pucks = tuple(pucks)
        self.ids = tuple(p.id for p in self.pucks)
        self.n_dof = n
        self.kind = kind
        self.transmission = transmission
        self.safety = safety
        self.poll_safety = bool(poll_safety)
        self.home = None if home is None else np.array(home, dtype=float).reshape(n)
        self.joint_limits = None if joint_limits is None else np.array(joint_limits, dtype=float).reshape(n, 2)

        # ---- preallocated tick state
        self.reading = JointReading(n)
        self._q_prev = np.zeros(n)
        self._t_prev: float | None = None
        self._pt = np.zeros(n)
        self.last_puck_torques = np.zeros(n)
        self._index = {pid: i for i, pid in enumerate(self.ids)}
        pos_group = int(Group.MOTOR_POSITION)
        self._pos_keys = tuple((pid, pos_group) for pid in self.ids)
        self._stat_keys = tuple((pid, int(Group.OTHER)) for pid in self.ids)
        self._safety_key = (safety.id, int(Group.OTHER)) if safety is not None else None
        self._needed_plain = {k: 1 for k in self._pos_keys}
        self._needed_safety = dict(self._needed_plain)
        if self._safety_key is not None:
            self._needed_safety[self._safety_key] = 1
        self._get_p = codec.make_get_positions(int(Group.WAM))
        self._get_mode = codec.make_get(safety.id, _MODE_ID) if safety is not None else None
        self._slices = tuple((i * 4, min(n, i * 4 + 4)) for i in range(n_groups))
        self._torque_msgs = tuple(
            can.Message(arbitration_id=can_id(HOST_ID, int(g), group=True),
                        data=codec.pack_torques([0.0] * (hi - lo)), is_extended_id=False)
            for g, (lo, hi) in zip(torque_groups, self._slices, strict=False)
        )
        self._armed = False  # safety seen ACTIVE since the last reset
        self.integrity = integrity if integrity is not None else ReadingIntegrity(
            transmission, period=period, joint_limits=self.joint_limits, slots=n + 1)
        if safety is not None and hasattr(safety, "on_position_step"):
            # a step announced to the safety module (IFAULT) is one for the jump check too
            safety.on_position_step(self.integrity.reset_reference)
        self._counts_prev = np.zeros(n)
        # reply slots in the order the bus delivers them: pucks 1..n, then the MODE reply
        self._slot_keys = self._pos_keys + ((self._safety_key,) if self._safety_key else ())
        self._unsolicited_seen = [0] * len(self._slot_keys)

    # ------------------------------------------------------------------ tick path

    def _match(self, msg: can.Message) -> bool:
        """Which frames on the tick's keys are replies: DLC 3/6 positions, a MODE reply."""
        data = msg.data
        if msg.arbitration_id == _SAFETY_REPLY_ID:
            if len(data) < 1 or data[0] != _MODE_REPLY:
                return False  # another property's reply: somebody else's
            if len(data) in (4, 6) and data[1] == 0:
                return True
            self.integrity.stats.garbage += 1
            return False
        if len(data) == 3 or len(data) == 6:
            return True
        self.integrity.stats.garbage += 1
        return False

    def _settle_unsolicited(self) -> bool:
        """Before a tick's request: pay owed replies with frames that came while nobody waited.

        Returns whether any reply is still owed (the tick then expects more frames from it).
        """
        ig = self.integrity
        unsolicited = self.dispatcher.unsolicited
        seen = self._unsolicited_seen
        for s_, key in enumerate(self._slot_keys):
            if ig.owed[s_]:
                delta = unsolicited.get(key, 0) - seen[s_]
                if delta > 0:
                    ig.stats.extra += ig.pay(s_, delta)
        ig.write_off(time.monotonic())
        return ig.has_debt()

    def update(self, timeout: float = DEFAULT_TICK_TIMEOUT, *, now: float | None = None) -> JointReading:
        """One position read: GET P to group 4 (and GET MODE to the safety puck if polled).

        Parameters
        ----------
        timeout : float
            Seconds to wait for the replies (the per-tick deadline); a reply that arrives
            later is late: counted in ``integrity.stats.late`` and never used.
        now : float, optional
            The tick's time [s] (the control clock's, e.g. simulated time in lockstep); used
            for :attr:`JointReading.t` and the velocity. Default ``time.monotonic()``.

        Returns
        -------
        JointReading
            :attr:`reading`, updated in place.

        Raises
        ------
        BusError
            If the transport failed. Missing replies never raise; they are counted.
        SensorFault
            Positions rejected as jumps several ticks in a row, or a stuck encoder.
        """
        d = self.dispatcher
        r = self.reading
        ig = self.integrity
        poll = self.poll_safety
        d.drain()  # late replies queued since the last tick: routed now, to nobody
        needed = self._needed_safety if poll else self._needed_plain
        slots = self._slot_keys if poll else self._pos_keys
        debt = ig.has_debt() and self._settle_unsolicited()
        if debt:
            needed = dict(needed)
            for s_, key in enumerate(slots):
                if ig.owed[s_]:
                    needed[key] = 1 + len(ig.owed[s_])
        w = d.expect(needed, match=self._match)
        t_send = time.monotonic()
        try:
            d.send(self._get_p)
            if poll:
                d.send(self._get_mode)
        except BaseException:
            w.cancel()
            raise
        frames = w.wait(timeout, partial=True)
        t = time.monotonic() if now is None else float(now)

        counts = r.counts
        np.copyto(self._counts_prev, counts)
        missing = r.missing
        missing[:] = True
        index = self._index
        mode = None
        late0 = ig.stats.late
        if debt:
            chosen = ig.settle_frames([frames.get(key, []) for key in slots], t_send)
        else:
            chosen = None
        short = False
        for s_, key in enumerate(slots):
            if chosen is not None:
                own = chosen[s_]
                if own is None:
                    continue
            else:
                got_k = frames[key]
                if not got_k:
                    short = True
                    continue
                own = got_k[0]
                if len(got_k) > 1:
                    ig.stats.extra += len(got_k) - 1
            if key == self._safety_key:
                value = codec.decode_reply(bytes(own.data), _MODE_ID)
                if 0 <= value <= 2:
                    mode = value
                else:
                    ig.stats.garbage += 1
                continue
            i = index[key[0]]
            v = codec.decode_position(bytes(own.data))
            counts[i] = v if v.__class__ is int else v[0]
            missing[i] = False
        if short:  # a reply missing: lost or in flight (FIFO decides, see integrity)
            ig.settle([1 if frames[key] else 0 for key in slots], t_send)
        n_missing = int(np.count_nonzero(missing))
        n_late = ig.stats.late - late0
        if debt or short:
            unsolicited = d.unsolicited
            owed = ig.owed
            for s_, key in enumerate(slots):
                if owed[s_]:
                    self._unsolicited_seen[s_] = unsolicited.get(key, 0)

        tick = r.tick + 1
        n_rej = ig.check_positions(counts, missing, t, tick)
        np.copyto(self._q_prev, r.q)
        self.transmission.counts_to_joint(counts, out=r.q)
        if self._t_prev is not None and t > self._t_prev:
            np.subtract(r.q, self._q_prev, out=r.dq)
            r.dq *= 1.0 / (t - self._t_prev)
        else:
            r.dq[:] = 0.0
        self._t_prev = t
        r.t = t
        r.n_missing = n_missing
        np.copyto(r.rejected, ig.rejected)
        r.n_rejected = n_rej
        r.n_late = n_late
        r.safety_mode = mode
        r.tick = tick
        if mode == SafetyMode.ACTIVE:
            self._armed = True
        if mode == SafetyMode.ACTIVE or not poll:
            ig.check_stuck(self._counts_prev, counts, ig.accepted, self.last_puck_torques, r.q)
        elif mode is not None:
            ig.pause_stuck()
        return r

    def command_torques(self, jt) -> None:
        """Send joint torques [N·m], shape (n,), as packed puck units to the torque groups.

        Raises
        ------
        ControlError
            For a wrong shape or a NaN/infinite value (nothing is sent).
        BusError
            If the transport failed.
        """
        pt = self._pt
        try:
            self.transmission.joint_torque_to_puck(jt, out=pt)
        except ValueError as exc:
            raise ControlError(f"joint torques must have shape ({self.n_dof},): {exc}") from None
        s = float(pt.sum())
        if s != s or s in (math.inf, -math.inf):
            raise ControlError(f"joint torques are not finite: {np.asarray(jt)!r}")
        last = self.last_puck_torques
        send = self.dispatcher.send
        for msg, (lo, hi) in zip(self._torque_msgs, self._slices, strict=False):
            msg.data = bytearray(codec.pack_torques(pt[lo:hi].tolist()))
            send(msg)
        np.clip(pt, -codec.MAX_PUCK_TORQUE, codec.MAX_PUCK_TORQUE, out=last)
        np.floor(last, out=last)

    def zero_torques(self) -> None:
        """Send zero in every torque slot."""
        self.command_torques(np.zeros(self.n_dof))

    # ------------------------------------------------------------------ safety

    def check_safety(self, reading: JointReading | None = None) -> None:
        """Raise :class:`SafetyFault` if this tick shows the safety module has left ACTIVE.

        A fault is a drop below ACTIVE after ACTIVE was seen (a torque, velocity or heartbeat
        fault, or Shift+Idle), an ESTOP at any time, or every reply missing while the safety
        puck says ESTOP. The reason is read from PEN (extra GETs, only on a fault).
        """
        r = self.reading if reading is None else reading
        mode = r.safety_mode
        if mode is None:
            return
        if mode == SafetyMode.ESTOP or (self._armed and mode != SafetyMode.ACTIVE):
            self._armed = False
            assert self.safety is not None
            raise self.safety.fault(mode)

    def rearm(self) -> None:
        """Forget that ACTIVE was seen (after the caller handled a fault)."""
        self._armed = False

    @property
    def armed(self) -> bool:
        """ACTIVE has been seen in a polled update since the last fault."""
        return self._armed

    def _send_stop(self, msg: can.Message, what: str, report: StopReport) -> bool:
        """Send one stop frame; while bus-off, still try the transport once (best effort)."""
        try:
            self.dispatcher.send(msg)
            return True
        except BusOffError:
            try:  # the controller may already be back; the dispatcher waits for RESTARTED
                self.dispatcher.bus.send(msg, timeout=0.05)
                return True
            except Exception as exc:  # noqa: BLE001 - a stop must not raise
                report.problems.append(f"{what} not sent: bus-off ({type(exc).__name__}: {exc})")
        except WamError as exc:
            report.problems.append(f"{what} not sent: {exc}")
        return False

    def idle_arm(self, confirm_timeout: float = 0.05) -> StopReport:
        """The clean end of a run: zero torques and MODE IDLE to the arm, confirmed; the safety
        module is left as it is (a following run needs no new Shift+Activate)."""
        return self.safe_stop(confirm_timeout, safety_idle=False)

    def safe_stop(self, confirm_timeout: float = 0.05, *, safety_idle: bool = True) -> StopReport:
        """Best effort: zero torques, MODE IDLE to the arm and the safety module, confirm each.

        Never raises a WamError. Steps: zero torques to every torque group; MODE := IDLE to
        group 4; MODE := IDLE to the safety puck (software may lower it; ESTOP stays ESTOP),
        so that the safety board itself holds every arm puck in IDLE, even one that no longer
        hears the host; then one GET MODE to group 4 and to the safety puck, answered by
        each puck after it processed the SETs (pucks handle frames in order). At most
        ``confirm_timeout`` seconds are spent waiting. While bus-off the frames are still
        offered to the transport once. ``safety_idle=False`` leaves the safety module alone
        (:meth:`idle_arm`).

        Returns
        -------
        StopReport
            Truthy when the stop frames went out; ``report.ok`` when every arm puck said
            IDLE and the safety module IDLE or ESTOP; ``report.unconfirmed`` names the
            pucks that did not. Problems are also logged as warnings.
        """
        rep = StopReport()
        pt = self._pt
        pt[:] = 0.0
        for msg, (lo, hi) in zip(self._torque_msgs, self._slices, strict=False):
            msg.data = bytearray(codec.pack_torques([0] * (hi - lo)))
            rep.sent &= self._send_stop(msg, "zero torques", rep)
        self.last_puck_torques[:] = 0.0
        rep.sent &= self._send_stop(
            codec.make_set(int(Group.WAM), _MODE_ID, int(MotorMode.IDLE), group=True),
            "arm MODE IDLE", rep)
        if self.safety is not None and safety_idle:
            rep.sent &= self._send_stop(
                codec.make_set(self.safety.id, _MODE_ID, int(SafetyMode.IDLE)),
                "safety MODE IDLE", rep)
        keys = list(self._stat_keys)
        msgs = [codec.make_get(int(Group.WAM), _MODE_ID, group=True)]
        if self._safety_key is not None:
            keys.append(self._safety_key)
            msgs.append(self._get_mode)
        got: dict = {}
        try:
            got = self.dispatcher.request_frames(
                msgs, {k: 1 for k in keys}, confirm_timeout, match=reply_matcher(_MODE_ID),
                partial=True)
        except WamError as exc:
            rep.problems.append(f"MODE IDLE not confirmed: {exc}")
        for pid, key in zip(self.ids, self._stat_keys, strict=True):
            frames = got.get(key) or []
            value = None
            if frames:
                try:
                    value = codec.decode_reply(bytes(frames[-1].data), _MODE_ID)
                except WamError:
                    value = None
            (rep.confirmed if value == MotorMode.IDLE else rep.unconfirmed).append(pid)
        if rep.unconfirmed:
            rep.problems.append(f"pucks {rep.unconfirmed} did not confirm MODE IDLE")
        if self._safety_key is not None:
            frames = got.get(self._safety_key) or []
            if frames:
                try:
                    rep.safety_mode = codec.decode_reply(bytes(frames[-1].data), _MODE_ID)
                except WamError:
                    rep.safety_mode = None
            if safety_idle and rep.safety_mode not in (SafetyMode.IDLE, SafetyMode.ESTOP):
                rep.problems.append(
                    "safety module did not confirm IDLE" if rep.safety_mode is None
                    else f"safety module is still MODE {rep.safety_mode}")
        if safety_idle:
            self._armed = False
        self.integrity.pause_stuck()
        for line in rep.problems:
            log.warning("safe_stop: %s", line)
        return rep

    # ------------------------------------------------------------------ zeroing

    def set_mode(self, mode: MotorMode | int) -> None:
        """MODE := ``mode`` to group 4 (all arm pucks), then GET STAT from each (blocking)."""
        self.dispatcher.send(codec.make_set(int(Group.WAM), _MODE_ID, int(mode), group=True))
        for p in self.pucks:
            p.sync()

    def define_position(self, q) -> np.ndarray:
        """Define the current pose as ``q`` [rad], shape (n,) (spec §5.6).

        MODE IDLE to group 4 first (SET P in PID would be a set-point, not a definition),
        IFAULT := 5, SET P := floor(j2pp · q) to each puck, then ZERO := 1.

        Returns
        -------
        ndarray of int, shape (n,)
            The counts written.
        """
        q = np.asarray(q, dtype=float).reshape(self.n_dof)
        if not np.all(np.isfinite(q)):
            raise ControlError(f"cannot define a non-finite position {q!r}")
        counts = np.floor(self.transmission.joint_to_counts(q)).astype(np.int64)
        if np.any(np.abs(counts) > codec.POSITION_MAX):
            raise ConfigurationError(f"position {q} is outside the 22-bit count range")
        self.set_mode(MotorMode.IDLE)
        if self.safety is not None:
            self.safety.ignore_next_velocity_fault()
        for p, c in zip(self.pucks, counts, strict=True):
            p.set("P", int(c))
        for p in self.pucks:
            p.sync()
        if self.safety is not None:
            self.safety.set_zeroed()
        self._t_prev = None
        self.integrity.reset_reference()
        return counts

    def within_limits(self, q=None, margin: float = 0.0) -> np.ndarray:
        """Per joint: inside (lower + margin, upper - margin). All True without limits."""
        q = self.reading.q if q is None else np.asarray(q, dtype=float)
        if self.joint_limits is None:
            return np.ones(self.n_dof, dtype=bool)
        lo, hi = self.joint_limits[:, 0] + margin, self.joint_limits[:, 1] - margin
        return (q >= lo) & (q <= hi)

    def __repr__(self) -> str:
        return f"LowLevelWam(kind={self.kind!r}, ids={list(self.ids)}, poll_safety={self.poll_safety})"

"""Reply integrity of one tick: which reply counts, which position is believable, which
encoder is stuck.

Three checks, all O(n) numpy on arrays preallocated by :class:`ReadingIntegrity`:

**Late replies** (replies carry no tick number). Pucks answer in order and the transport
keeps the order of frames (CAN, SocketCAN, python-can's virtual and remote buses are FIFO;
the pucks of one GET P answer in id order, the safety MODE reply after them). A reply
missing at the end of tick *k* is either lost or still in flight; in flight it is *owed*:
in the next tick the first frames from that puck pay what it owes (counted as late and
dropped) and only the next one is taken for the tick itself. FIFO settles which it was as
soon as a reply produced *after* it arrives: when puck *j* (or the MODE reply, which comes
last) delivered this tick's reply, every frame produced before it — the replies of the
pucks before *j* — has arrived or never will, so what those pucks still owe is written off
as lost. Without such evidence (every reply of a tick missing: a stalled peer, or a whole
tick's replies lost) nothing is written off by default — the tick's frames pay the oldest
debts, so after a stall the burst of old replies is dropped, and after a whole lost tick
every later reply counts as late until the watchdog stops the arm (safe, if not kind);
``late_horizon`` (seconds) writes such debts off instead, and a puck owes at most
``max_owed`` replies. Frames already queued before a tick's request is sent are
routed first (:meth:`wamctl.bus.Dispatcher.drain`): with nobody waiting they are
unsolicited, and they pay debts too. Reading chosen: when a puck owes and delivers fewer
frames than it owes plus one, they are all taken as late (a lost older reply then costs one
more missing tick): a reply is never used for a later tick.

**Position jumps.** A motor can turn no faster than its no-load speed (wam_model.md §3.4:
M1-M4 100.218 rad/s, M5-M6 192.309, M7 569.022 at 48 V), which through the transmission is
the joint limit of wam_model.md §1.4 (J1 2.39 rad/s ... J7 38.1). A count that moved more
than ``speed_margin`` × that speed × the elapsed time (at least one control period per tick,
so lockstep's fast wall clock does not shrink it) + ``count_margin`` counts since the last
accepted sample is *rejected*: counted, the joint keeps its last value; ``max_rejected``
ticks in a row with a rejected sample raise :class:`~wamctl.errors.SensorFault`.

**Stuck encoders.** A held joint does not move because its net torque is within static
friction, and it stays so: the holding torque (gravity at a still pose) does not change
while the pose does not. So a motor whose count has not changed for ``stuck_ticks`` ticks
while the torque commanded to it stays more than its static-friction bound away from the
torque it had when it last moved is stuck (Newton: that change of net torque beyond
friction must accelerate it). The bound is ``friction_margin`` × the joint Coulomb friction
of wam_model.md §6.1 (J1-J4 ≤ 1.5 N·m, J5-J7 ≤ 0.2 N·m) mapped to puck units through the
transmission. Joints within ``limit_margin`` of a joint limit are exempt (a joint stop also
holds a joint against torque), and so is a robot whose safety module is not ACTIVE (the
pucks ignore torques then).

What is not checked: secondary (joint) encoders against the motor encoders — the emulated
WAM has none, and a DLC-6 reply's secondary count is ignored.
"""

from __future__ import annotations

import numpy as np

from wamctl.errors import SensorFault

#: Number of true entries of a bool array: ``x.any()`` / ``x.sum()`` / ``x.all()`` per tick
#: at a fraction of the cost of a ufunc reduction (the update path runs these every tick).
_count = np.count_nonzero

__all__ = [
    "JOINT_COULOMB_FRICTION_MAX",
    "MOTOR_NO_LOAD_SPEED",
    "IntegrityStats",
    "ReadingIntegrity",
]

#: Motor no-load speed at 48 V [motor rad/s], per arm puck 1..7 (wam_model.md §3.4, WIKI-M).
MOTOR_NO_LOAD_SPEED = (100.218, 100.218, 100.218, 100.218, 192.309, 192.309, 569.022)
#: Upper end of the joint Coulomb friction ranges [N·m] (wam_model.md §6.1, UNCONFIRMED).
JOINT_COULOMB_FRICTION_MAX = (1.5, 1.5, 1.5, 1.5, 0.2, 0.2, 0.2)


class IntegrityStats:
    """Counters over a run (plain ints; :meth:`as_dict` for JSON).

    Attributes
    ----------
    late : int
        Replies that arrived after their tick (dropped).
    written_off : int
        Owed replies given up as lost (FIFO evidence or ``late_horizon``).
    rejected : int
        Position samples rejected by the jump check.
    garbage : int
        Frames on the arm's reply ids with an impossible length or content.
    extra : int
        More frames on a reply id in one tick than requests (the surplus was dropped).
    stuck : int
        Stuck-encoder faults raised.
    """

    __slots__ = ("extra", "garbage", "late", "rejected", "stuck", "written_off")

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.late = 0
        self.written_off = 0
        self.rejected = 0
        self.garbage = 0
        self.extra = 0
        self.stuck = 0

    def as_dict(self) -> dict[str, int]:
        return {k: getattr(self, k) for k in self.__slots__}


class ReadingIntegrity:
    """The per-joint state of the three checks (see the module docstring).

    Parameters
    ----------
    transmission : ArmTransmission
    period : float
        Control period [s]: the least time one tick can stand for.
    joint_limits : ndarray, shape (n, 2), optional
    late_horizon : float or None
        Seconds an owed reply is waited for, without FIFO evidence, before it is written off
        (None: never; a stall longer than the horizon would let a late reply through).
    max_owed : int
        Owed replies kept per slot (older ones are written off).
    slots : int
        Reply slots tracked for lateness: the n arm pucks, plus one for the safety MODE reply.
    speed_margin : float
        Factor on the no-load speed.
    count_margin : float
        Counts always allowed (quantisation).
    max_rejected : int
        Ticks in a row with a rejected sample that raise SensorFault.
    stuck_ticks : int
        Ticks without a count change under a changed torque that raise SensorFault.
    friction_margin : float
        Factor on the Coulomb friction bound.
    limit_margin : float
        Joints this close to a limit [rad] are not checked for sticking.
    """

    def __init__(
        self,
        transmission,
        *,
        period: float = 0.002,
        joint_limits=None,
        late_horizon: float | None = None,
        max_owed: int = 4096,
        slots: int | None = None,
        speed_margin: float = 1.5,
        count_margin: float = 8.0,
        max_rejected: int = 3,
        stuck_ticks: int = 250,
        friction_margin: float = 2.0,
        limit_margin: float = 0.05,
    ):
        n = transmission.n
        self.n = n
        self.transmission = transmission
        self.period = float(period)
        self.late_horizon = None if late_horizon is None else float(late_horizon)
        self.max_owed = int(max_owed)
        self.max_rejected = int(max_rejected)
        self.stuck_ticks = int(stuck_ticks)
        self.count_margin = float(count_margin)
        self.limit_margin = float(limit_margin)
        self.joint_limits = None if joint_limits is None else np.asarray(joint_limits, float)
        speed = np.array(MOTOR_NO_LOAD_SPEED[:n] + (MOTOR_NO_LOAD_SPEED[-1],) * max(0, n - 7))
        #: counts per second a motor can at most turn
        self.count_speed = speed * transmission.cpr * float(speed_margin)
        friction = np.array(JOINT_COULOMB_FRICTION_MAX[:n] + (0.2,) * max(0, n - 7))
        #: puck units: a torque change beyond this must move the motor
        self.torque_bound = np.abs(transmission.j2pt) @ (friction * float(friction_margin))
        self.stats = IntegrityStats()
        # ---- preallocated state
        m = n + 1 if slots is None else int(slots)
        #: per slot (pucks, then MODE): wall send times of the requests whose reply is owed,
        #: oldest first
        self.owed: list[list[float]] = [[] for _ in range(m)]
        self.acc_counts = np.zeros(n)  # last accepted count per motor
        self.acc_t = np.zeros(n)  # its time
        self.acc_tick = np.zeros(n)  # its tick
        self.have_ref = np.zeros(n, dtype=bool)
        self.rejected = np.zeros(n, dtype=bool)
        self.rejected_streak = 0
        self.rest_torque = np.zeros(n)  # puck torque when the count last changed
        self.still = np.zeros(n, dtype=np.int64)  # ticks without change under changed torque
        self._bound = np.zeros(n)
        self._dt = np.zeros(n)
        self._tmp = np.zeros(n)
        self._same = np.zeros(n, dtype=bool)
        self._push = np.zeros(n, dtype=bool)
        self._moved = np.zeros(n, dtype=bool)
        self.fresh = np.zeros(m, dtype=bool)
        # fast path: every motor accepted in the last tick, time step within 1.5 periods
        self._all_fresh = False
        self._t_last = 0.0
        self._tick_last = 0
        self._fast_dt = 1.5 * self.period
        self._bound_fast = self.count_speed * self._fast_dt + self.count_margin
        self._still_any = False
        self._ok = np.zeros(n, dtype=bool)
        #: motors with a fresh, accepted sample in the last :meth:`check_positions`
        self.accepted = self._ok
        self._stuck_live = False

    # ------------------------------------------------------------------ lifecycle

    def reset_reference(self) -> None:
        """Forget the accepted positions (after a position definition or a reboot)."""
        self.have_ref[:] = False
        self.still[:] = 0
        self._stuck_live = False
        self._all_fresh = False
        self.rejected_streak = 0
        for o in self.owed:
            o.clear()

    # ------------------------------------------------------------------ late replies

    def has_debt(self) -> bool:
        return any(self.owed)

    def owed_counts(self) -> list[int]:
        return [len(o) for o in self.owed]

    def pay(self, slot: int, frames: int) -> int:
        """``frames`` arrived on ``slot`` and answer its oldest owed requests; returns the surplus."""
        o = self.owed[slot]
        paid = min(len(o), frames)
        del o[:paid]
        self.stats.late += paid
        return frames - paid

    def write_off(self, now_wall: float) -> None:
        """Give up owed replies whose request is older than the horizon."""
        h = self.late_horizon
        for o in self.owed:
            while o and (len(o) > self.max_owed or (h is not None and now_wall - o[0] > h)):
                del o[0]
                self.stats.written_off += 1

    def settle(self, got: list[int], t_send: float) -> None:
        """A tick without debts: slots that got nothing owe this tick's reply, unless FIFO says
        it is lost (a later slot delivered). Surplus frames are counted by the caller.

        Parameters
        ----------
        got : list of int
            1 if the slot received its reply this tick, else 0.
        t_send : float
            Wall time the tick's request went out.
        """
        last_fresh = -1
        for s_, k in enumerate(got):
            self.fresh[s_] = bool(k)
            if k:
                last_fresh = s_
        for s_, k in enumerate(got):
            if not k:
                if s_ < last_fresh:
                    self.stats.written_off += 1
                else:
                    self.owed[s_].append(t_send)

    def settle_frames(self, frames: list, t_send: float) -> list:
        """A tick with debts: decide per slot which frame (if any) answers this tick.

        Parameters
        ----------
        frames : list of list of can.Message
            Per slot, the frames received this tick in arrival order (``len(owed) + 1`` were
            asked for).
        t_send : float
            Wall time the tick's request went out.

        Returns
        -------
        list
            Per slot, the frame of this tick or None. :attr:`owed` and :attr:`fresh` are
            updated.

        Notes
        -----
        A slot that delivered more frames than it owed has its own reply after the owed ones
        (*certain*). Frames of other slots are ordered against the certain ones by their
        receive timestamps (FIFO): a late frame precedes every reply of this tick, a slot's
        own reply follows the own replies of the slots before it. Once one certain reply came,
        every older request is settled (arrived or lost).
        """
        st = self.stats
        fresh = self.fresh
        m = len(frames)
        chosen: list = [None] * m
        own_ts = [None] * m
        for s_, got in enumerate(frames):
            o = len(self.owed[s_])
            if len(got) > o:
                st.late += o
                st.extra += len(got) - o - 1
                chosen[s_] = got[o]
                own_ts[s_] = got[o].timestamp
                self.owed[s_].clear()
        certain = [s_ for s_ in range(m) if own_ts[s_] is not None]
        if not certain:  # no evidence: the frames pay the oldest debts
            for s_, got in enumerate(frames):
                st.extra += self.pay(s_, len(got))
                self.owed[s_].append(t_send)
                fresh[s_] = False
            return chosen
        for s_, got in enumerate(frames):
            if chosen[s_] is not None:
                fresh[s_] = True
                continue
            before = [own_ts[j] for j in certain if j < s_]
            after_any = any(j > s_ for j in certain)
            self.owed[s_].clear()  # older requests: settled by the certain reply
            pick = None
            if before:
                t0 = min(before)
                for idx, msg in enumerate(got):
                    if msg.timestamp > t0:
                        pick = idx
                        break
            if pick is not None:
                chosen[s_] = got[pick]
                st.late += pick
                st.extra += len(got) - pick - 1
                fresh[s_] = True
            else:
                st.late += len(got)
                fresh[s_] = False
                if not after_any:  # this tick's own reply may still be in flight
                    self.owed[s_].append(t_send)
        return chosen

    # ------------------------------------------------------------------ position jumps

    def check_positions(self, counts, missing, t: float, tick: int) -> int:
        """Reject implausible samples in ``counts`` (in place: they get the accepted value).

        Parameters
        ----------
        counts : ndarray, shape (n,)
            This tick's counts; missing entries hold the last value.
        missing : ndarray of bool, shape (n,)
        t : float
            The tick's time [s].
        tick : int

        Returns
        -------
        int
            Number of samples rejected this tick.

        Raises
        ------
        SensorFault
            ``max_rejected`` ticks in a row with a rejected sample (code "jump").
        """
        rej = self.rejected
        tmp = self._tmp
        ok = self._ok
        dt = t - self._t_last
        if self._all_fresh and dt <= self._fast_dt and not _count(missing):
            # every motor was accepted last tick and answered now: one scalar time step
            np.subtract(counts, self.acc_counts, out=tmp)
            np.abs(tmp, out=tmp)
            np.greater(tmp, self._bound_fast, out=rej)
            if not _count(rej):
                ok.fill(True)
                np.copyto(self.acc_counts, counts)
                self._t_last = t
                self._tick_last = tick
                self.rejected_streak = 0
                return 0
        have = self.have_ref
        if self._all_fresh:  # the fast path kept only the scalar time: bring it back
            self.acc_t[:] = self._t_last
            self.acc_tick[:] = self._tick_last
        dtv = self._dt
        np.subtract(t, self.acc_t, out=dtv)
        np.maximum(dtv, (tick - self.acc_tick) * self.period, out=dtv)
        bound = self._bound
        np.multiply(self.count_speed, dtv, out=bound)
        bound += self.count_margin
        np.subtract(counts, self.acc_counts, out=tmp)
        np.abs(tmp, out=tmp)
        np.greater(tmp, bound, out=rej)
        rej &= have
        np.logical_not(missing, out=ok)
        rej &= ok
        n_rej = _count(rej)
        if n_rej:
            counts[rej] = self.acc_counts[rej]
            self.stats.rejected += n_rej
            self.rejected_streak += 1
            if self.rejected_streak >= self.max_rejected:
                bad = [int(i) + 1 for i in np.flatnonzero(rej)]
                self.rejected_streak = 0
                self._all_fresh = False
                raise SensorFault(
                    f"position of puck(s) {bad} jumped beyond the motor's no-load speed "
                    f"{self.max_rejected} ticks in a row; arm stopped", code="jump",
                    puck=bad[0] if len(bad) == 1 else None)
            ok &= ~rej
        else:
            self.rejected_streak = 0
        np.copyto(self.acc_counts, counts, where=ok)
        np.copyto(self.acc_t, t, where=ok)
        np.copyto(self.acc_tick, tick, where=ok)
        have |= ok
        self._all_fresh = _count(ok) == ok.size
        if self._all_fresh:
            self._t_last = t
            self._tick_last = tick
        return n_rej

    # ------------------------------------------------------------------ stuck encoders

    def pause_stuck(self) -> None:
        """The torques do not act (safety not ACTIVE): restart the stuck check when they do."""
        self._stuck_live = False

    def check_stuck(self, prev_counts, counts, accepted, puck_torque, q) -> None:
        """Update the stuck-encoder streaks with one tick.

        Parameters
        ----------
        prev_counts, counts : ndarray, shape (n,)
            Accepted counts of the previous and this tick.
        accepted : ndarray of bool, shape (n,)
            Motors with a fresh, accepted sample this tick.
        puck_torque : ndarray, shape (n,)
            Puck units in force since the previous tick (what was last sent).
        q : ndarray, shape (n,)
            Joint angles [rad] (for the limit exemption).

        Raises
        ------
        SensorFault
            A motor's count did not change for ``stuck_ticks`` ticks under a torque that
            must move it (code "stuck").
        """
        if not self._stuck_live:  # (re)start: the torque now in force is the resting one
            np.copyto(self.rest_torque, puck_torque)
            self.still[:] = 0
            self._stuck_live = True
            return
        same = self._same
        np.equal(prev_counts, counts, out=same)
        all_ok = self._all_fresh
        if not all_ok:
            same &= accepted
        if not _count(same):  # every motor moved: they all rest at the torque of now
            np.copyto(self.rest_torque, puck_torque)
            if self._still_any:
                self.still[:] = 0
                self._still_any = False
            return
        moved = self._moved
        np.logical_not(same, out=moved)
        if not all_ok:
            moved &= accepted
        np.copyto(self.rest_torque, puck_torque, where=moved)
        push = self._push
        tmp = self._tmp
        np.subtract(puck_torque, self.rest_torque, out=tmp)
        np.abs(tmp, out=tmp)
        np.greater(tmp, self.torque_bound, out=push)
        push &= same
        if not _count(push):
            if self._still_any:
                self.still[:] = 0
                self._still_any = False
            return
        if self.joint_limits is not None:
            lo = self.joint_limits[:, 0] + self.limit_margin
            hi = self.joint_limits[:, 1] - self.limit_margin
            inside = (q > lo) & (q < hi)
            # a motor is exempt when a joint it drives is at a stop
            at_stop = (np.abs(self.transmission.j2mp) > 1e-9) @ ~inside
            push &= ~at_stop
        self.still += push
        self.still *= push
        self._still_any = _count(push) != 0
        worst = int(self.still.argmax())
        if self.still[worst] >= self.stuck_ticks:
            self.stats.stuck += 1
            ticks = int(self.still[worst])
            self.still[:] = 0
            raise SensorFault(
                f"encoder of puck {worst + 1} is stuck: its count did not change for {ticks} "
                f"ticks while the torque commanded to it moved "
                f"{abs(puck_torque[worst] - self.rest_torque[worst]):.0f} puck units from where "
                f"it rested (static friction bound {self.torque_bound[worst]:.0f}); arm stopped",
                code="stuck", puck=worst + 1)

    def as_dict(self) -> dict[str, int]:
        return self.stats.as_dict()

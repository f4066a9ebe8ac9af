"""LowLevelWam's tick against a scripted dispatcher (no threads, no timing): which frames a tick
sends and asks for, which replies it takes, counts as garbage or extra, how a missing reply
becomes a debt that the next tick asks for (or that a reply arriving between ticks pays), when
the stuck-encoder check runs, its configuration, and the stop's report. Frames are built by
hand from spec §2.3-2.5 (ids: 0x400 | src << 5 | group)."""

from __future__ import annotations

import logging
from collections import Counter
from types import SimpleNamespace

import can
import numpy as np
import pytest

from wamctl.errors import (
    BusOffError,
    ConfigurationError,
    ControlError,
    ProtocolError,
    SafetyFault,
)
from wamctl.robot import ArmTransmission, LowLevelWam, default_j2mp
from wamctl.robot.integrity import ReadingIntegrity
from wamctl.robot.low_level import JointReading, StopReport

IPNM = [2700, 2700, 2700, 2700, 6500, 6500, 17474]
POS_GROUP, OTHER = 3, 6
SAFETY_REPLY = 0x400 | 10 << 5 | OTHER  # 0x546


def pos(pid, count, ts=0.0, secondary=None):
    """A position reply (spec §2.4): 22-bit fields, bit 7 of the first byte set."""
    def field(c):
        c &= 0x3FFFFF
        return bytes([0x80 | (c >> 16), (c >> 8) & 0xFF, c & 0xFF])

    data = field(count) + (b"" if secondary is None else field(secondary))
    return can.Message(arbitration_id=0x400 | pid << 5 | POS_GROUP, data=data,
                       is_extended_id=False, timestamp=ts)


def mode_reply(value, ts=0.0, second=0x00):
    """GET MODE's reply from the safety puck (0x80|8, 0x00, value little-endian 16 bit)."""
    return can.Message(arbitration_id=SAFETY_REPLY,
                       data=bytes([0x88, second, value & 0xFF, (value >> 8) & 0xFF]),
                       is_extended_id=False, timestamp=ts)


def raw(arbitration_id, data, ts=0.0):
    return can.Message(arbitration_id=arbitration_id, data=bytes(data), is_extended_id=False,
                       timestamp=ts)


def key_of(msg):
    return (msg.arbitration_id >> 5) & 0x1F, msg.arbitration_id & 0x1F


class Waiter:
    def __init__(self, d):
        self.d = d

    def wait(self, timeout, *, partial=False):
        d = self.d
        d.timeouts.append((timeout, partial))
        frames = {k: [] for k in d.needed}
        for msg in d.replies:
            k = key_of(msg)
            if k in frames and (d.match is None or d.match(msg)):
                frames[k].append(msg)
            else:
                d.unsolicited[k] += 1
        d.replies = []
        return frames

    def cancel(self):
        self.d.cancelled += 1


class ScriptedDispatcher:
    """Delivers ``replies`` to the next tick's waiter; records what was sent and asked."""

    def __init__(self):
        self.replies: list[can.Message] = []
        self.sent: list[can.Message] = []
        self.unsolicited: Counter = Counter()
        self.needed = None
        self.match = None
        self.timeouts = []
        self.cancelled = 0
        self.drains = 0
        self.fail_send = None
        self.confirm = None  # request_frames' answer
        self.requests = []
        self.bus = SimpleNamespace(sent=[], fail=None)

        def bus_send(msg, timeout=None):
            if self.bus.fail is not None:
                raise self.bus.fail
            self.bus.sent.append(msg)
            self.bus.timeouts.append(timeout)

        self.bus.timeouts = []

        self.bus.send = bus_send

    def drain(self):
        self.drains += 1
        return 0

    def expect(self, needed, *, match=None):
        self.needed = dict(needed)
        self.match = match
        return Waiter(self)

    def send(self, msg, timeout=0.1):
        if self.fail_send is not None:
            raise self.fail_send
        self.sent.append(msg)

    def request_frames(self, msgs, needed, timeout, *, match=None, partial=False):
        self.requests.append((msgs, dict(needed), timeout, match, partial))
        if isinstance(self.confirm, Exception):
            raise self.confirm
        return self.confirm or {}


class Safety:
    id = 10

    def __init__(self, with_hook=True):
        self.calls = []
        if with_hook:
            self.hooks = []
            self.on_position_step = self.hooks.append

    def fault(self, mode):
        self.calls.append(("fault", mode))
        from wamctl.errors import SafetyFault

        return SafetyFault(f"mode {mode}", code="idle")

    def ignore_next_velocity_fault(self):
        self.calls.append(("ignore",))

    def set_zeroed(self):
        self.calls.append(("zeroed",))


class Pk:
    def __init__(self, pid, log=None):
        self.id = pid
        self.log = log if log is not None else []

    def set(self, name, value):
        self.log.append((self.id, name, value))

    def sync(self):
        self.log.append((self.id, "sync"))


def make(poll=True, safety=True, **kw):
    d = ScriptedDispatcher()
    tr = ArmTransmission(default_j2mp("wam7w"), [4096] * 7, IPNM)
    s = Safety() if safety else None
    wam = LowLevelWam(d, [Pk(i) for i in range(1, 8)], tr, safety=s, poll_safety=poll, **kw)
    return d, wam


def all_positions(counts, ts=0.0):
    return [pos(i + 1, int(c), ts) for i, c in enumerate(counts)]


COUNTS = [100, -200, 300, -400, 500, -600, 700]


# -- configuration -------------------------------------------------------------------------

def test_configuration_is_checked_by_name():
    d = ScriptedDispatcher()
    tr = ArmTransmission(default_j2mp("wam7w"), [4096] * 7, IPNM)
    with pytest.raises(ConfigurationError, match=r"^transmission is for 7 joints, got 6 pucks$"):
        LowLevelWam(d, [Pk(i) for i in range(1, 7)], tr)
    with pytest.raises(ConfigurationError, match=r"^7 pucks need 2 torque groups, got \[1\]$"):
        LowLevelWam(d, [Pk(i) for i in range(1, 8)], tr, torque_groups=(1,))
    with pytest.raises(ConfigurationError, match=r"^poll_safety needs the safety module$"):
        LowLevelWam(d, [Pk(i) for i in range(1, 8)], tr, poll_safety=True)


def test_defaults_and_what_the_integrity_check_is_given():
    d, wam = make(poll=False)
    assert wam.poll_safety is False and wam.kind == "wam7w" and wam.armed is False
    assert wam.home is None and wam.joint_limits is None
    assert wam.integrity.period == 0.002 and len(wam.integrity.owed) == 8  # 7 pucks + MODE
    assert wam.safety.hooks == [wam.integrity.reset_reference]  # IFAULT steps reset it too
    lim = [[-1, 1]] * 7
    d, wam = make(home=[0, -2, 0, 3, 0, 0, 0], joint_limits=np.ravel(lim), period=0.004)
    assert wam.home.dtype == np.float64 and wam.home.tolist() == [0, -2, 0, 3, 0, 0, 0]
    assert wam.joint_limits.dtype == np.float64 and wam.joint_limits.shape == (7, 2)
    assert wam.integrity.joint_limits.tolist() == lim and wam.integrity.period == 0.004
    own = ReadingIntegrity(wam.transmission)
    d, wam = make(integrity=own)
    assert wam.integrity is own
    # a safety object without the hook, and no safety module at all, are both fine
    d = ScriptedDispatcher()
    tr = ArmTransmission(default_j2mp("wam7w"), [4096] * 7, IPNM)
    LowLevelWam(d, [Pk(i) for i in range(1, 8)], tr, safety=Safety(with_hook=False))
    bare = LowLevelWam(d, [Pk(i) for i in range(1, 8)], tr)
    assert len(bare.integrity.owed) == 8
    d.replies = all_positions(COUNTS)
    assert bare.update(0.01).safety_mode is None and d.needed == {(i, 3): 1 for i in range(1, 8)}
    assert repr(bare) == "LowLevelWam(kind='wam7w', ids=[1, 2, 3, 4, 5, 6, 7], poll_safety=False)"


def test_extra_torque_groups_are_ignored_and_frames_are_standard_ids():
    d = ScriptedDispatcher()
    tr = ArmTransmission(default_j2mp("wam7w"), [4096] * 7, IPNM)
    wam = LowLevelWam(d, [Pk(i) for i in range(1, 8)], tr, torque_groups=(1, 2, 3))
    wam.command_torques(np.zeros(7))
    assert [m.arbitration_id for m in d.sent] == [0x401, 0x402]
    assert all(m.is_extended_id is False for m in d.sent)
    wam.zero_torques()
    assert [bytes(m.data) for m in d.sent[2:]] == [bytes([0xAA] + [0] * 7)] * 2


# -- one clean tick ------------------------------------------------------------------------

def test_a_clean_polled_tick():
    d, wam = make()
    d.replies = [*all_positions(COUNTS), mode_reply(2)]
    r = wam.update(0.0123, now=5.0)
    assert d.drains == 1 and d.timeouts == [(0.0123, True)]
    assert d.needed == {**{(i, 3): 1 for i in range(1, 8)}, (10, 6): 1}
    # GET P to group 4 (0x404, one byte: P = 48) and GET MODE to puck 10 (id 0x00A, byte 8)
    assert [(m.arbitration_id, bytes(m.data)) for m in d.sent] == [(0x404, b"\x30"), (0x00A, b"\x08")]
    assert r.counts.tolist() == COUNTS and r.missing.tolist() == [False] * 7
    assert (r.n_missing, r.n_rejected, r.n_late, r.safety_mode, r.tick, r.t) == (0, 0, 0, 2, 1, 5.0)
    assert wam.armed and wam.integrity.stats.garbage == 0 and wam.integrity.stats.extra == 0


def test_an_unpolled_tick_asks_only_for_positions():
    d, wam = make(poll=False)
    d.replies = all_positions(COUNTS)
    r = wam.update(0.01)
    assert d.needed == {(i, 3): 1 for i in range(1, 8)}
    assert [m.arbitration_id for m in d.sent] == [0x404]
    assert r.safety_mode is None and r.n_missing == 0


def test_a_failed_send_cancels_the_waiter():
    d, wam = make()
    d.fail_send = ProtocolError("tx queue full")
    with pytest.raises(ProtocolError):
        wam.update(0.01)
    assert d.cancelled == 1


def test_six_byte_replies_give_the_motor_count():
    d, wam = make(poll=False)
    d.replies = [pos(i + 1, c, secondary=999) for i, c in enumerate(COUNTS)]
    assert wam.update(0.01).counts.tolist() == COUNTS


# -- what a tick takes ---------------------------------------------------------------------

def test_frames_of_the_wrong_shape_are_counted_as_garbage_one_each():
    d, wam = make()
    d.replies = [
        *all_positions(COUNTS),
        raw(0x400 | 2 << 5 | 3, [0x80, 0, 1, 2]),  # DLC 4 on a position key
        raw(0x400 | 3 << 5 | 3, [0x80, 0, 1, 2, 3, 4, 5]),  # DLC 7
        raw(SAFETY_REPLY, [0x88]),  # a MODE reply of one byte
        raw(SAFETY_REPLY, [0x88, 0x01, 2, 0]),  # second byte not 0
        raw(SAFETY_REPLY, [0x85, 0x00, 2, 0]),  # another property's reply: somebody else's
        raw(SAFETY_REPLY, []),
        mode_reply(1),
    ]
    r = wam.update(0.01)
    assert wam.integrity.stats.garbage == 4
    assert r.safety_mode == 1 and r.counts.tolist() == COUNTS and wam.integrity.stats.extra == 0


def test_a_six_byte_mode_reply_is_taken():
    d, wam = make()
    d.replies = [*all_positions(COUNTS), raw(SAFETY_REPLY, [136, 0, 2, 0, 0, 0])]
    assert wam.update(0.01).safety_mode == 2


def test_mode_values_outside_0_to_2_are_garbage():
    for value, want in ((0, 0), (1, 1), (2, 2), (3, None)):
        d, wam = make()
        d.replies = [*all_positions(COUNTS), raw(0x400 | 1 << 5 | 3, [0x80]), mode_reply(value)]
        r = wam.update(0.01)
        assert r.safety_mode == want
        assert wam.integrity.stats.garbage == (2 if want is None else 1)
        assert r.counts.tolist() == COUNTS  # the MODE slot comes last: positions are all in


def test_surplus_replies_count_as_extra_and_the_first_is_used():
    d, wam = make(poll=False)
    d.replies = [*all_positions(COUNTS), pos(1, 111), pos(1, 112), pos(4, 444)]
    r = wam.update(0.01)
    assert r.counts[0] == 100 and r.counts[3] == -400
    assert wam.integrity.stats.extra == 3


# -- a missing reply becomes a debt --------------------------------------------------------

def test_a_missing_reply_is_owed_and_the_next_tick_asks_for_it_too():
    d, wam = make(poll=False)
    d.replies = [m for m in all_positions(COUNTS) if key_of(m)[0] != 7]  # puck 7 silent
    r = wam.update(0.01)
    assert r.n_missing == 1 and r.missing.tolist() == [False] * 6 + [True]
    assert wam.integrity.owed_counts()[:7] == [0] * 6 + [1]
    # next tick: puck 7 owes one reply, so two frames are asked for on its key
    late, own = pos(7, 701, ts=1.0), pos(7, 702, ts=2.0)
    d.replies = [*all_positions(COUNTS, ts=1.5)[:6], late, own]
    r = wam.update(0.01)
    assert d.needed[(7, 3)] == 2 and d.needed[(1, 3)] == 1
    assert r.counts[6] == 702 and r.n_late == 1 and r.n_missing == 0
    assert wam.integrity.owed_counts() == [0] * 8
    # debt paid: the following tick asks for one frame each again
    d.replies = all_positions(COUNTS)
    wam.update(0.01)
    assert d.needed == {(i, 3): 1 for i in range(1, 8)}


def test_a_late_reply_between_ticks_pays_the_debt():
    d, wam = make(poll=False)
    d.replies = [m for m in all_positions(COUNTS) if key_of(m)[0] != 7]
    wam.update(0.01)
    assert wam.integrity.owed_counts()[6] == 1
    d.unsolicited[(7, 3)] += 1  # the late reply came while nobody was waiting
    d.replies = all_positions(COUNTS)
    r = wam.update(0.01)
    assert d.needed == {(i, 3): 1 for i in range(1, 8)}  # paid before the request: no debt
    assert wam.integrity.stats.late == 1 and r.n_late == 0 and r.n_missing == 0
    # the same arrival is not counted twice: a new miss is owed, and the next tick asks for
    # two frames; the one frame that comes (no later timestamp than the others) is the late
    # one, so this tick's own reply is owed again
    d.replies = [m for m in all_positions(COUNTS) if key_of(m)[0] != 7]
    wam.update(0.01)
    d.replies = all_positions(COUNTS)
    r = wam.update(0.01)
    assert d.needed[(7, 3)] == 2 and wam.integrity.stats.late == 2 and r.n_late == 1
    assert wam.integrity.owed_counts()[6] == 1
    # three frames between ticks for one owed reply: one pays it, two are extra
    d.unsolicited[(7, 3)] += 3
    d.replies = all_positions(COUNTS)
    extra = wam.integrity.stats.extra
    wam.update(0.01)
    assert wam.integrity.stats.extra == extra + 2 and wam.integrity.stats.late == 3
    assert d.needed[(7, 3)] == 1


def test_a_lost_reply_before_a_later_slot_is_not_owed():
    d, wam = make(poll=False)
    d.replies = [m for m in all_positions(COUNTS) if key_of(m)[0] != 2]  # 3..7 did answer
    wam.update(0.01)
    assert wam.integrity.owed_counts() == [0] * 8  # FIFO: puck 2's reply is lost, not late
    assert wam.integrity.stats.written_off == 1


# -- the stuck-encoder check ---------------------------------------------------------------

def test_the_stuck_check_runs_only_while_the_torques_act():
    d, wam = make()
    calls = []
    wam.integrity.check_stuck = lambda *a: calls.append(("check", [np.copy(x) for x in a]))
    wam.integrity.pause_stuck = lambda: calls.append(("pause", None))
    d.replies = [*all_positions(COUNTS), mode_reply(2)]
    wam.update(0.01)
    d.replies = [*all_positions([c + 1 for c in COUNTS]), mode_reply(1)]
    wam.update(0.01)
    d.replies = all_positions(COUNTS)  # MODE lost: neither
    wam.update(0.01)
    # the lost MODE reply is owed: the next tick takes the second MODE frame as its own
    d.replies = [*all_positions([c + 1 for c in COUNTS]), mode_reply(1), mode_reply(1)]
    wam.update(0.01)
    assert [c[0] for c in calls] == ["check", "pause", "pause"]
    prev, counts, accepted, torque, q = calls[0][1]
    assert prev.tolist() == [0] * 7 and counts.tolist() == COUNTS
    assert accepted.tolist() == [True] * 7 and torque.tolist() == [0] * 7
    assert q.tolist() == wam.transmission.counts_to_joint(np.array(COUNTS, float)).tolist()
    unpolled_calls = []
    d, wam = make(poll=False)
    wam.integrity.check_stuck = lambda *a: unpolled_calls.append(a)
    d.replies = all_positions(COUNTS)
    wam.update(0.01)
    assert len(unpolled_calls) == 1


# -- JointReading --------------------------------------------------------------------------

def test_a_fresh_reading_and_its_copy():
    r = JointReading(3)
    assert (r.n_missing, r.n_rejected, r.n_late, r.safety_mode, r.t, r.tick) == (0, 0, 0, None, 0.0, 0)
    assert r.missing.dtype == bool and r.rejected.dtype == bool
    r.q[:] = [1.0, 2.0, 3.0]
    r.missing[1] = True
    r.rejected[2] = True
    r.n_missing, r.n_rejected, r.n_late, r.safety_mode = 1, 1, 4, 2
    c = r.copy()
    assert c.q.tolist() == [1.0, 2.0, 3.0] and c.missing.tolist() == [False, True, False]
    assert c.rejected.tolist() == [False, False, True]
    assert (c.n_missing, c.n_rejected, c.n_late, c.safety_mode) == (1, 1, 4, 2)
    d = c.as_dict()
    assert d == {"t": 0.0, "tick": 0, "q": [1.0, 2.0, 3.0], "dq": [0.0] * 3, "counts": [0] * 3,
                 "n_missing": 1, "n_rejected": 1, "n_late": 4, "safety_mode": 2}
    r.q[:] = [1.23456789, 0.0, 0.0]
    assert repr(r) == "JointReading(tick=0, q=[1.2346 0.     0.    ], n_missing=1, safety_mode=2)"


# -- torques and stopping ------------------------------------------------------------------

@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
def test_torque_errors_are_named():
    d, wam = make()
    with pytest.raises(ControlError, match=r"^joint torques must have shape \(7,\): "):
        wam.command_torques(np.zeros(6))
    with pytest.raises(ControlError, match=r"^joint torques are not finite: array\(\[ 0\., inf,"):
        wam.command_torques(np.array([0.0, np.inf, 0, 0, 0, 0, 0]))
    assert d.sent == []


def test_safe_stop_report_on_a_scripted_bus(caplog):
    d, wam = make()
    wam.command_torques(np.full(7, 1.0))
    d.sent.clear()
    d.confirm = {**{(i, OTHER): [raw(0x400 | i << 5 | OTHER, [0x88, 0, 0, 0])] for i in range(1, 7)},
                 (7, OTHER): [raw(0x400 | 7 << 5 | OTHER, [0x88, 0, 2, 0])],  # puck 7 still TORQUE
                 (10, OTHER): [mode_reply(2)]}
    d.replies = [*all_positions(COUNTS), mode_reply(2)]
    wam.update(0.01)
    assert wam.armed
    d.sent.clear()
    with caplog.at_level(logging.WARNING, logger="wamctl.robot.low_level"):
        rep = wam.safe_stop(confirm_timeout=0.07)
    assert [(m.arbitration_id, bytes(m.data).hex()) for m in d.sent] == [
        (0x401, "aa00000000000000"), (0x402, "aa00000000000000"),
        (0x404, "880000000000"), (0x00A, "880001000000")]
    msgs, needed, timeout, match, partial = d.requests[0]
    assert [(m.arbitration_id, bytes(m.data)) for m in msgs] == [(0x404, b"\x08"), (0x00A, b"\x08")]
    assert needed == {**{(i, OTHER): 1 for i in range(1, 8)}, (10, OTHER): 1}
    assert timeout == 0.07 and partial is True and match is not None
    assert rep.sent and rep.confirmed == [1, 2, 3, 4, 5, 6] and rep.unconfirmed == [7]
    assert rep.safety_mode == 2 and not rep.ok
    assert rep.problems == ["pucks [7] did not confirm MODE IDLE", "safety module is still MODE 2"]
    assert [rec.getMessage() for rec in caplog.records] == [
        "safe_stop: pucks [7] did not confirm MODE IDLE", "safe_stop: safety module is still MODE 2"]
    assert wam.last_puck_torques.tolist() == [0.0] * 7 and wam.armed is False


def test_safe_stop_with_garbled_confirmations():
    d, wam = make()
    d.confirm = {(1, OTHER): [raw(0x400 | 1 << 5 | OTHER, [0x88])],  # undecodable
                 (10, OTHER): [raw(SAFETY_REPLY, [0x88])]}
    rep = wam.safe_stop()
    assert rep.unconfirmed == [1, 2, 3, 4, 5, 6, 7] and rep.safety_mode is None
    assert rep.problems[-1] == "safety module did not confirm IDLE"
    d.confirm = ProtocolError("bus gone")
    rep = wam.safe_stop()
    assert rep.problems[0] == "MODE IDLE not confirmed: bus gone"


def test_safe_stop_while_bus_off_and_after_a_failed_frame():
    d, wam = make()
    d.fail_send = BusOffError("bus-off")
    rep = wam.safe_stop()
    assert rep.sent  # the transport took every frame directly
    assert [m.arbitration_id for m in d.bus.sent] == [0x401, 0x402, 0x404, 0x00A]
    assert d.bus.timeouts == [0.05] * 4
    d.bus.fail = OSError("down")
    rep = wam.safe_stop()
    assert not rep.sent
    assert rep.problems[:4] == [
        "zero torques not sent: bus-off (OSError: down)",
        "zero torques not sent: bus-off (OSError: down)",
        "arm MODE IDLE not sent: bus-off (OSError: down)",
        "safety MODE IDLE not sent: bus-off (OSError: down)"]
    d, wam = make()
    fails = iter([ProtocolError("x")])

    def send_once(msg, timeout=0.1):
        e = next(fails, None)
        if e is not None:
            raise e
        d.sent.append(msg)

    d.send = send_once
    rep = wam.safe_stop()
    assert not rep.sent and rep.problems[0] == "zero torques not sent: x"


def test_idle_arm_keeps_the_armed_state():
    d, wam = make()
    d.replies = [*all_positions(COUNTS), mode_reply(2)]
    wam.update(0.01)
    d.sent.clear()
    d.confirm = {(i, OTHER): [raw(0x400 | i << 5 | OTHER, [0x88, 0, 0, 0])] for i in range(1, 8)}
    rep = wam.idle_arm(confirm_timeout=0.02)
    assert wam.armed and rep.problems == [] and rep.confirmed == list(range(1, 8))
    assert 0x00A not in [m.arbitration_id for m in d.sent]
    assert d.requests[-1][2] == 0.02


def test_stop_report_defaults():
    rep = StopReport()
    assert rep.sent is True and rep.confirmed == [] and rep.safety_mode is None


def test_within_limits_with_a_margin_and_the_last_reading():
    d, wam = make(joint_limits=[[-1.0, 1.0]] * 7)
    assert wam.within_limits().tolist() == [True] * 7  # the reading starts at zero
    q = np.array([0.95, -0.95, 0.5, 0, 0, 0, 0])
    assert wam.within_limits(q, margin=0.1).tolist() == [False, False] + [True] * 5
    assert wam.within_limits([1, -1, 0, 0, 0, 0, 0]).tolist() == [True] * 7
    bare, nolim = make(poll=False)
    out = nolim.within_limits()
    assert out.dtype == bool and out.tolist() == [True] * 7


def test_check_safety_raises_the_modules_fault_once_armed():
    d, wam = make()
    wam.check_safety()  # no MODE read yet: nothing to judge
    d.replies = [*all_positions(COUNTS), mode_reply(2)]
    wam.check_safety(wam.update(0.01))
    assert wam.armed
    d.replies = [*all_positions(COUNTS), mode_reply(1)]
    wam.update(0.01)
    with pytest.raises(SafetyFault, match=r"^mode 1$"):
        wam.check_safety()  # the last reading by default
    assert wam.armed is False and wam.safety.calls[-1] == ("fault", 1)
    other = JointReading(7)
    other.safety_mode = 2
    wam.check_safety(other)  # a given reading is judged, not the last one
    d.replies = [*all_positions(COUNTS), mode_reply(2)]
    wam.update(0.01)
    wam.rearm()
    assert wam.armed is False


def test_define_position_sets_counts_in_idle_and_tells_the_safety_module():
    log = []
    d = ScriptedDispatcher()
    tr = ArmTransmission(default_j2mp("wam7w"), [4096] * 7, IPNM)
    wam = LowLevelWam(d, [Pk(i, log) for i in range(1, 8)], tr, safety=Safety())
    q = [0.0, -2.0, 0.0, 3.13, 0.0, 0.0, 0.0]
    counts = wam.define_position(np.array(q).reshape(1, 7))
    assert counts.dtype == np.int64 and counts.tolist() == [0, -36833, 36832, -36728, 0, 0, 0]
    assert [(m.arbitration_id, bytes(m.data).hex()) for m in d.sent] == [(0x404, "880000000000")]
    sets = [e for e in log if len(e) == 3]
    assert sets == [(i + 1, "P", c) for i, c in enumerate(counts.tolist())]
    assert wam.safety.calls == [("ignore",), ("zeroed",)]
    with pytest.raises(ControlError, match=r"^cannot define a non-finite position array\(\[nan,"):
        wam.define_position([np.nan] * 7)
    with pytest.raises(ConfigurationError, match=r"^position \[1000\.    0\.    0\.    0\.    0\.    0\.    0\.\] is outside the 22-bit count range$"):
        wam.define_position([1000.0, 0, 0, 0, 0, 0, 0])
    lim = codec_limit_joint(tr)
    wam.define_position([lim, 0, 0, 0, 0, 0, 0])  # exactly at the limit is allowed


def codec_limit_joint(tr):
    """A joint-1 angle whose count is exactly the 22-bit maximum."""
    from wamctl.puck import codec

    c = np.zeros(7)
    c[0] = codec.POSITION_MAX
    return float(tr.counts_to_joint(c)[0])


def test_home_of_any_shape_becomes_a_vector():
    d, wam = make(home=[[0, -2, 0, 3, 0, 0, 0]])
    assert wam.home.shape == (7,)


def test_non_finite_torques_of_either_sign_are_refused_and_puck_units_saturate():
    d, wam = make()
    for bad in (np.inf, -np.inf):
        with pytest.raises(ControlError, match=r"^joint torques are not finite"):
            wam.command_torques(np.array([bad, 0, 0, 0, 0, 0, 0]))
    assert d.sent == []
    seen = []
    for tau in (1000.0, -1000.0):  # far beyond ±8191 puck units either way
        wam.command_torques(np.array([0, 0, 0, 0, 0, 0, tau]))
        seen.append(wam.last_puck_torques[6])
    assert sorted(seen) == [-8191.0, 8191.0]


def test_stop_timeouts_default_to_50_ms():
    d, wam = make()
    wam.safe_stop()
    wam.idle_arm()
    assert [r[2] for r in d.requests] == [0.05, 0.05]


def test_a_late_horizon_writes_off_old_debts():
    d = ScriptedDispatcher()
    tr = ArmTransmission(default_j2mp("wam7w"), [4096] * 7, IPNM)
    ig = ReadingIntegrity(tr, late_horizon=0.0, slots=8)
    wam = LowLevelWam(d, [Pk(i) for i in range(1, 8)], tr, safety=Safety(), integrity=ig)
    d.replies = [m for m in all_positions(COUNTS) if key_of(m)[0] != 7]
    wam.update(0.01)
    assert ig.owed_counts()[6] == 1
    d.replies = all_positions(COUNTS)
    wam.update(0.01)  # the debt is older than the horizon: written off, not asked for
    assert d.needed[(7, 3)] == 1 and ig.stats.written_off >= 1


def test_a_debt_tick_reads_every_slot_after_one_without_its_reply():
    d, wam = make(poll=False)
    d.replies = [m for m in all_positions(COUNTS) if key_of(m)[0] != 7]
    wam.update(0.01)
    d.replies = [m for m in all_positions([c + 2 for c in COUNTS], ts=1.0)
                 if key_of(m)[0] not in (1, 7)]
    d.replies.append(pos(7, 702, ts=0.5))  # the late one, before this tick's own
    d.replies.append(pos(7, 703, ts=1.5))
    r = wam.update(0.01)
    assert r.missing.tolist() == [True] + [False] * 6
    assert r.counts[1:6].tolist() == [c + 2 for c in COUNTS[1:6]] and r.counts[6] == 703

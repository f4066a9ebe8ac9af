"""The inline pump takes what is already queued even when its time is up (a preempted thread)."""

from __future__ import annotations

import can

from wamctl.bus import Dispatcher
from wamctl.puck import codec
from wamctl.puck.ids import Group, reply_id


def test_inline_wait_with_no_time_left_still_takes_queued_replies():
    a = can.Bus(interface="virtual", channel="pump-queued", receive_own_messages=False)
    b = can.Bus(interface="virtual", channel="pump-queued")
    d = Dispatcher(a)
    try:
        with d.inline():
            keys = [(n, Group.MOTOR_POSITION) for n in (1, 2, 3)]
            w = d.expect(keys)
            for n in (1, 2, 3):
                b.send(can.Message(arbitration_id=reply_id(n, Group.MOTOR_POSITION),
                                   data=codec.encode_position(n), is_extended_id=False))
            # virtual delivers into a's queue synchronously; no time left at all:
            got = w.wait(0.0, partial=True)
            assert [codec.decode_position(got[k][0].data) for k in keys] == [1, 2, 3]
            # and nothing queued, no time: returns at once with nothing
            w2 = d.expect([(4, Group.MOTOR_POSITION)])
            assert w2.wait(0.0, partial=True) == {(4, Group.MOTOR_POSITION): []}
    finally:
        d.close()
        a.shutdown()
        b.shutdown()

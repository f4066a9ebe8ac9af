"""HI then CLOSE on an empty hand, checked against the simulated joints (``server.world``):
the fingers really close to the factory close target and the spread really turns.

Expected angles come from spec §6.2, typed in here: the close target CT = 195,000 counts
(fingers) and 35,950 (spread); 81,487.3 counts per finger inner-joint radian (before
break-away the outer joint follows at 125/375 of the inner one) and 11,408.2 counts per
spread radian. The tolerance on the counts is the puck's stall band (a move ends within TSTOP
of stopping, a few hundred counts: 0.5 % of CT); the joints must get 99 % of the way and stay
inside the hand's stops (140° inner, π spread).
"""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest

from wamctl.bus import Dispatcher, open_bus
from wamctl.devices import Hand
from wamctl.puck import codec
from wamctl.puck.ids import HAND_IDS, Group
from wamctl.robot import discover, wake

sim_server = pytest.importorskip("sim_bus.server")
from sim_bus.physics import make_world  # noqa: E402

pytestmark = pytest.mark.timeout(120)
_counter = itertools.count()

CT_FINGER, CT_SPREAD = 195_000, 35_950
FINGER_CPR, SPREAD_CPR = 81_487.3, 11_408.2


def test_hand_init_then_close_reaches_the_close_target_in_the_world():
    world = make_world("empty", seed=0)
    world.set_arm_joint_positions(np.zeros(7))  # arm straight up: the hand clear of the table
    server = sim_server.SimServer(f"virtual:hand-truth-{next(_counter)}", lockstep=True, seed=0,
                                  world=world).start()
    bus = open_bus(server.channel)
    d = Dispatcher(bus)
    try:
        inv = discover(d, ids=HAND_IDS)
        pucks = [inv.pucks[i] for i in HAND_IDS]
        wake(pucks, settle=0.08)
        get_p = codec.make_get_positions(int(Group.WAM))

        def tick():  # lockstep time moves with GET P to group 4
            d.send(get_p)
            time.sleep(0.0002)

        hand = Hand(pucks, tick=tick, poll=0.02)
        hand.initialize(timeout=20.0)
        q_open = world.hand_joint_positions().copy()
        hand.close(timeout=20.0)
        counts = hand.counts()
        q = world.hand_joint_positions()
        # the pucks say they got there ...
        assert counts[:3] == pytest.approx([CT_FINGER] * 3, abs=0.005 * CT_FINGER)
        # (the spread's CT lies past its π stop at 35,840 counts: it stops on the stop)
        assert 35_840 * 0.99 < counts[3] <= CT_SPREAD
        # ... and the simulated fingers did: HI left them open (near 0), CLOSE turned each inner
        # joint at least 99 % of the way to CT's angle (2.393 rad) without passing the 140°
        # stop (2.443 rad), the outer joint following at 125/375 (no break-away without
        # contact), and the spread onto its π stop
        inner, outer = q[[1, 4, 6]], q[[2, 5, 7]]
        assert np.all(np.abs(q_open) < 0.01), q_open
        target = CT_FINGER / FINGER_CPR
        assert np.all((inner > 0.99 * target) & (inner < 2.443)), inner
        assert outer == pytest.approx(inner * 125 / 375, rel=0.01)
        assert q[[0, 3]] == pytest.approx([np.pi, np.pi], abs=0.01 * np.pi)
    finally:
        d.close()
        bus.shutdown()
        server.stop()

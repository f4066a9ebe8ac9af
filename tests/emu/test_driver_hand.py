"""The BarrettHand closes on an object and its strain gauges rise (emulator, lockstep).

No scene in ``sim_bus.physics.scenes.SCENES`` holds an object between the fingers, so the test
builds its World with a ``spec_edit`` that fixes a 6 × 6 × 10 cm block to the palm, 9 cm out
along the palm's z axis, where the three fingertips meet when they close (a cylinder there is
touched by the inner links of F1/F2 only, whose contact the distal strain gauges do not see).
"""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest

from wamctl.bus import Dispatcher, open_bus
from wamctl.devices import GRASP, Hand
from wamctl.puck import codec
from wamctl.puck.ids import HAND_IDS, Group
from wamctl.robot import discover, wake

mujoco = pytest.importorskip("mujoco")
sim_server = pytest.importorskip("sim_bus.server")
from sim_bus.physics import make_world  # noqa: E402
from sim_bus.physics import params as P  # noqa: E402

_counter = itertools.count()
WAKE = 0.08


def _object_in_palm(spec) -> None:
    palm = spec.body("bhand_palm")
    g = palm.add_geom(name="test_grasp_block", type=mujoco.mjtGeom.mjGEOM_BOX,
                      size=[0.03, 0.03, 0.05], pos=[0, 0, 0.09])
    g.contype, g.conaffinity = P.OBJECT_CONTYPE, P.OBJECT_CONAFFINITY


def _hand_rig(channel, world):
    world.set_arm_joint_positions(np.zeros(7))  # arm straight up: the hand clear of the table
    server = sim_server.SimServer(f"virtual:{channel}", lockstep=True, seed=0, world=world)
    server.start()
    bus = open_bus(f"virtual:{channel}")
    d = Dispatcher(bus)
    inv = discover(d, ids=HAND_IDS)
    pucks = [inv.pucks[i] for i in HAND_IDS]
    wake(pucks, settle=WAKE)
    get_p = codec.make_get_positions(int(Group.WAM))

    def tick():  # lockstep time moves with GET P to group 4
        d.send(get_p)
        time.sleep(0.0002)

    return server, bus, d, Hand(pucks, tick=tick, poll=0.02)


def _close(server, bus, d):
    d.close()
    bus.shutdown()
    server.stop()


def test_hand_closes_on_object_and_strain_rises():
    world = make_world("empty", seed=0, spec_edit=_object_in_palm)
    server, bus, d, hand = _hand_rig(f"driver-hand-{next(_counter)}", world)
    try:
        assert hand.strain_gauges()[:3].tolist() == [2000, 2000, 2000]
        hand.initialize(timeout=10.0)
        c0 = hand.counts()
        assert np.all(np.abs(c0) < 2000)  # at the open stop after HI
        hand.close(GRASP, timeout=10.0)
        counts = hand.counts()
        sg = hand.strain_gauges()
        # the object stops the fingers well short of the close target CT = 195000
        assert np.all(counts[:3] > 50000) and np.all(counts[:3] < 190000), counts
        assert np.all(sg[:3] > 2300), sg
        inner, outer = hand.joint_positions()
        assert np.all(inner[:3] > 0.5)
        hand.open(GRASP, timeout=10.0)
        assert np.all(hand.strain_gauges()[:3] < 2100)
    finally:
        _close(server, bus, d)


def test_hand_without_object_closes_fully_and_moves_in_radians():
    world = make_world("empty", seed=5)
    server, bus, d, hand = _hand_rig(f"driver-hand-{next(_counter)}", world)
    try:
        hand.initialize(timeout=10.0)
        hand.move_to([1.0, 1.0, 1.0, 0.0], GRASP, timeout=10.0)
        q = hand.positions()
        assert q[:3] == pytest.approx([1.0, 1.0, 1.0], abs=0.02)
        assert np.all(np.abs(hand.strain_gauges()[:3] - 2000) < 100)
    finally:
        _close(server, bus, d)

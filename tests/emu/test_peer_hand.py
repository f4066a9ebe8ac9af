"""BarrettHand pucks: HI, CLOSE/OPEN, HOLD, TSTOP, strain gauges (spec §6)."""

from __future__ import annotations

import mujoco
import pytest

from wamctl.puck import codec
from wamctl.puck.ids import HAND_IDS, Group

pytestmark = pytest.mark.timeout(90)

FINGERS = (11, 12, 13)
CMD_HI, CMD_CLOSE, CMD_OPEN = 13, 18, 20


def _hand_positions(h) -> dict[int, int]:
    pos = h.positions(Group.HAND, HAND_IDS)
    return {n: (v[0] if isinstance(v, tuple) else v) for n, v in pos.items()}


def _modes(h) -> dict[int, int]:
    return h.get_group(Group.HAND, "MODE", HAND_IDS)


def _run_until_done(h, max_ticks: int = 1500, every: int = 25) -> int:
    """Tick the arm loop (lockstep clock) until libbarrett's doneMoving holds for the hand."""
    hold = h.get_group(Group.HAND, "HOLD", HAND_IDS)
    for k in range(max_ticks):
        h.tick()
        if k % every == 0:
            modes = _modes(h)
            if all(m == 0 or (m == 3 and hold[n]) for n, m in modes.items()):
                return k
    raise AssertionError(f"hand still moving after {max_ticks} ticks: {_modes(h)}")


def _init_hand(h):
    h.wake(list(HAND_IDS))
    h.wake(list(range(1, 8)))  # the arm pucks answer the GET P ticks that drive the clock
    for n in FINGERS:
        h.set(n, "CMD", CMD_HI)
    _run_until_done(h)
    h.set(14, "CMD", CMD_HI)
    _run_until_done(h)


def test_hi_close_open(peer):
    h = peer().host
    _init_hand(h)
    pos = _hand_positions(h)
    assert all(abs(pos[n]) < 1500 for n in HAND_IDS), pos  # HI defines 0 at the open stop
    h.set(5, "CMD", CMD_CLOSE, group=True)
    assert _modes(h) == {n: 5 for n in HAND_IDS}  # moving
    _run_until_done(h)
    pos = _hand_positions(h)
    for n in FINGERS:
        assert pos[n] > 150_000, pos
    assert pos[14] > 30_000
    # HOLD: fingers (HOLD 0) go IDLE, the spread (HOLD 1) holds in PID
    assert _modes(h) == {11: 0, 12: 0, 13: 0, 14: 3}
    # secondary (breakaway) encoder follows the inner joint: 50/125 of the motor before breakaway
    full = h.positions(Group.HAND, HAND_IDS)
    primary, secondary = full[11]
    assert secondary == pytest.approx(primary * 50 / 125, rel=0.05)
    h.set(5, "CMD", CMD_OPEN, group=True)
    _run_until_done(h)
    pos = _hand_positions(h)
    assert all(abs(pos[n]) < 2000 for n in HAND_IDS), pos


def test_position_mode_and_torque_mode(peer):
    h = peer().host
    _init_hand(h)
    h.set(12, "MODE", 3)
    h.set(12, "P", 50_000)  # PID set-point
    for _ in range(400):
        h.tick()
    assert abs(_hand_positions(h)[12] - 50_000) < 1500
    h.set(11, "MODE", 2)
    start = _hand_positions(h)[11]
    for _ in range(100):
        h.positions()
        h.dispatcher.send(codec.make_packed_torques(Group.HAND, [1500, 0, 0, 0]))
    assert _hand_positions(h)[11] > start + 5000


def test_strain_gauge_rises_on_an_object(peer):
    p = peer(scene="pick_place")
    server = p.require_server()
    h = p.host
    _init_hand(h)
    sg0 = h.get_group(Group.HAND, "SG", HAND_IDS)
    assert all(abs(v - 2000) < 50 for v in sg0.values())  # ≈ 2000 unloaded
    with server.lock:  # a weightless cube between the fingers
        w = server.world
        m, d = w.model, w.data
        m.opt.gravity[:] = 0
        m.geom_size[m.geom("object_geom").id] = 0.025  # a 5 cm cube: between the fingertips
        w.set_arm_joint_positions([0.0, 0.6, 0.0, 1.6, 0.0, 0.5, 0.0])  # hand clear of the arm
        T = w.body_pose("bhand_palm")
        a = m.jnt_qposadr[m.joint("object_free").id]
        d.qpos[a : a + 3] = T[:3, 3] + 0.12 * T[:3, 2]
        d.qpos[a + 3 : a + 7] = [1, 0, 0, 0]
        d.qvel[:] = 0
        mujoco.mj_forward(m, d)
    for n in FINGERS:  # a grasp: the fingers close, the spread stays
        h.set(n, "TSTOP", 0)  # keep squeezing
        h.set(n, "CMD", CMD_CLOSE)
    peak = {n: 0 for n in FINGERS}
    for k in range(600):
        h.tick()
        if k % 20 == 0:
            for n, v in h.get_group(Group.HAND, "SG", HAND_IDS).items():
                if n in peak:
                    peak[n] = max(peak[n], v)
    assert sum(v > 2600 for v in peak.values()) >= 2, peak
    assert h.get(14, "SG") == 2000
    # the blocked fingers stopped short of CT
    pos = _hand_positions(h)
    assert min(pos[n] for n in FINGERS) < 190_000

"""The control cycle: positions, zeroing, packed torques, MT, modes, F/T (spec §2.4-2.7, §5)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wamctl.models import config as C
from wamctl.puck import codec
from wamctl.puck.ids import ARM_IDS, HAND_IDS, Group

pytestmark = pytest.mark.timeout(60)

HOME_COUNTS = (0, -36833, 36832, -36728, 0, 0, 0)  # spec §5.6 example


def _zero(h):
    """libbarrett's definePosition at home: IFAULT, SET P per puck, ZERO := 1."""
    h.set(10, "IFAULT", 5)
    counts = C.J2MP_WAM7W @ np.asarray(C.HOME_WAM7W) * 4096 / (2 * math.pi)
    for n, c in zip(ARM_IDS, counts, strict=True):
        h.set(n, "P", math.floor(c))
    h.set(10, "ZERO", 1)
    h.get(10, "STAT")


def test_get_p_to_group_4_gives_seven_packed_replies(peer):
    h = peer().host
    h.wake(list(ARM_IDS))
    w = h.dispatcher.expect({(n, Group.MOTOR_POSITION): 1 for n in ARM_IDS})
    h.dispatcher.send(codec.make_get_positions())
    frames = w.wait(0.5)
    assert sorted(frames) == [(n, 3) for n in ARM_IDS]
    for (n, _), [msg] in frames.items():
        assert msg.arbitration_id == 0x400 | (n << 5) | 3
        assert len(msg.data) == 3 and msg.data[0] & 0x80 and not msg.data[0] & 0x40
    # nothing else came (no second reply per puck, nothing unasked)
    h.dispatcher.wait_idle(0.05)
    assert sum(h.dispatcher.unsolicited.values()) == 0


def test_counts_start_arbitrary_and_zeroing_defines_them(peer):
    p = peer(seed=3)
    h = p.host
    h.wake(list(ARM_IDS))
    before = h.positions()
    assert before != dict(zip(ARM_IDS, HOME_COUNTS, strict=True))  # random offsets: not zeroed
    _zero(h)
    after = h.positions()
    for n, c in zip(ARM_IDS, HOME_COUNTS, strict=True):
        assert abs(after[n] - c) <= 3, (n, after[n], c)  # the arm sits at home (it may sag a count)
    assert h.get(10, "ZERO") == 1


def test_counts_follow_the_transmission(peer):
    p = peer()
    server = p.require_server()
    h = p.host
    h.wake(list(ARM_IDS))
    _zero(h)
    q = np.array([0.3, -1.5, 0.4, 2.0, -0.5, 0.6, 0.7])
    with server.lock:
        server.world.set_arm_joint_positions(q)
        server._refresh_state()
    counts = np.array([h.positions()[n] for n in ARM_IDS], dtype=float)
    expected = C.J2MP_WAM7W @ q * 4096 / (2 * math.pi)
    assert np.allclose(counts, expected, atol=10.0)  # the arm may sag a few counts before zeroing
    # the driver's inverse (p2jp) recovers the joint angles
    assert np.allclose(C.M2JP_WAM7W @ (counts * 2 * math.pi / 4096), q, atol=1e-3)
    # MECH is the motor angle within one revolution
    mech = h.get(1, "MECH")
    assert 0 <= mech < 4096


def test_packed_torques_reach_the_pucks_named_by_pidx(peer):
    h = peer().host
    h.wake(list(ARM_IDS))
    h.set(4, "MODE", 2, group=True)
    values = [100, -200, 300, -400, 500, -600, 700]
    h.torques(values)
    assert [h.get(n, "T") for n in ARM_IDS] == values
    # PIDX decides the slot: swap pucks 1 and 2
    h.set(1, "PIDX", 2)
    h.set(2, "PIDX", 1)
    h.torques([11, 22, 33, 44, 0, 0, 0])
    assert h.get(1, "T") == 22 and h.get(2, "T") == 11


def test_mt_clamps_and_idle_ignores_torques(peer):
    h = peer(auto_activate=False).host
    h.wake(list(ARM_IDS))
    h.set(4, "MODE", 2, group=True)
    h.set(10, "TL2", 0)  # no torque fault for this test
    h.torques([8191, -8191, 4000, 8191, 8191, 8191, -8191])
    got = [h.get(n, "T") for n in ARM_IDS]
    assert got == [4860, -4860, 4000, 4320, 3900, 3900, -1600]
    h.set(3, "MT", 1000)
    h.torques([0, 0, 3000, 0, 0, 0, 0])
    assert h.get(3, "T") == 1000
    h.set(4, "MODE", 0, group=True)
    h.torques([1, 1, 1, 1, 1, 1, 1])
    assert [h.get(n, "T") for n in ARM_IDS] == [0] * 7


def test_torque_moves_the_arm(peer):
    p = peer(auto_activate=False)
    server = p.require_server()
    h = p.host
    h.wake(list(ARM_IDS))
    h.set(10, "VL2", 0)  # let it move
    h.set(4, "MODE", 2, group=True)
    start = h.positions()[1]
    for _ in range(100):
        h.tick([2000, 0, 0, 0, 0, 0, 0])
    end = h.positions()[1]
    assert end - start > 500  # positive motor torque turns motor 1 forward
    assert server.sim_time == pytest.approx(0.204, abs=1e-9)  # 102 GET P to group 4 in lockstep


def test_single_set_t_and_set_p_in_pid_holds(peer):
    p = peer(auto_activate=False)
    h = p.host
    h.wake([7])
    h.set(7, "MODE", 2)
    h.set(7, "T", 5000)
    assert h.get(7, "T") == 1600  # MT
    h.set(7, "MODE", 3)  # PID holds where it is
    assert h.get(7, "MODE") == 3
    # ... and it holds: the motor stops where it was and stays (the torque it had in TORQUE
    # mode would keep turning it; tests/emu/test_ground_truth_hold.py checks the physics)
    track = [h.positions(nodes=[7])[7] for _ in range(200)]  # 0.4 s of simulated time
    # it stops within 0.02 rad of J7 of where it was (195 counts at 9733 counts/rad, spec
    # §7.2 j2pp), the same bound as the loaded-arm hold, and then rests: over the last 0.2 s
    # only a few counts of rounding and residual settling. Unheld it runs off by 10⁴ counts.
    assert max(abs(c - track[0]) for c in track) < 195
    assert max(track[100:]) - min(track[100:]) <= 5


def test_hand_positions_have_secondary_encoders(peer):
    h = peer().host
    h.wake(list(HAND_IDS))
    pos = h.positions(Group.HAND, HAND_IDS)
    for n in (11, 12, 13):
        assert isinstance(pos[n], tuple) and len(pos[n]) == 2
    assert isinstance(pos[14], int)


def test_ft_frames_and_tare(peer):
    h = peer(ft=True).host
    h.wake([*ARM_IDS, 8])
    for _ in range(25):  # 50 ms of simulated time: the braked arm settles at rest
        h.tick()
    w = h.dispatcher.expect([(8, Group.FT_FORCE), (8, Group.FT_TORQUE)])
    h.dispatcher.send(codec.make_get(8, codec.PROP_FT))
    frames = w.wait(0.5)
    force = codec.decode_ft_force(frames[(8, 10)][0].data)
    # At rest the sensor carries the hand's weight: 1.202 kg (wam_model §4.5, the sensor's own
    # mass excluded) × 9.81 m/s² = 11.79 N. The tolerance is the slow sinking of the braked
    # arm (accelerations of mm/s²) plus the 1/256 N resolution (spec §2.7): 0.05 N.
    assert np.linalg.norm(force) == pytest.approx(1.202 * 9.81, abs=0.05)
    h.set(8, "FT", 0)  # tare
    r = h.dispatcher.request_frames(
        codec.make_get(8, codec.PROP_FT), {(8, 10): 1, (8, 11): 1}, timeout=0.5
    )
    assert np.linalg.norm(codec.decode_ft_force(r[(8, 10)][0].data)) < 0.5
    acc = h.dispatcher.request(codec.make_get(8, 64), [(8, Group.FT_ACCEL)], timeout=0.5)
    # specific force at rest: gravity alone, 9.81 m/s² (the emulator's unit; spec §2.7 leaves
    # m/s² or g open), within the 1/1024 resolution and the same slow sinking
    assert np.linalg.norm(codec.decode_ft_accel(acc[(8, 12)].data)) == pytest.approx(9.81, abs=0.02)

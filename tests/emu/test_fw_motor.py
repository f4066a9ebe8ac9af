"""The emulated motor puck's firmware on its own (no server, no bus): frames in, frames and
motor torques out. Property ids and factory values are the spec's (§3.2, §7.1), typed in here;
torques are worked out by hand from the puck-side loop's documented gains
(``kp = 0.1·I/dt²``, ``kd = 0.5·I/dt`` on the rotor inertia)."""

from __future__ import annotations

import math

import pytest

from sim_bus.firmware.motor import BRAKE_DAMPING, ArmPuck, MotorLoop, Plant, arm_defaults

# spec §3.2 ids
STAT, MODE, T, MT, V, MV, P, E, MECH, CTS, PIDX, HOLD, ACCEL, IPNM, IMOTOR = (
    5, 8, 42, 43, 44, 45, 48, 52, 66, 68, 70, 77, 82, 86, 22)
IDLE, DUTY, TORQUE, PID, VELOCITY, TRAPEZOIDAL = 0, 1, 2, 3, 4, 5  # spec §4.3
I_ROTOR_1 = 9.293e-5  # kg·m², motor 1 (the emulator's rotor inertia, wam_model)
DT = 0.001


def reply_value(frames):
    """The value of a single standard reply (spec §2.3, decoded by hand)."""
    (cid, data), = frames
    n = len(data) - 2
    return cid, int.from_bytes(data[2:], "little", signed=True) if n in (2, 4) else None


def awake(puck_id: int = 1, q: float = 0.0):
    plant = Plant(7)
    plant.q[puck_id - 1] = q
    puck = ArmPuck(puck_id, plant=plant, physics_dt=DT)
    assert puck.values["STAT"] == 0  # boots in the monitor (spec §4.4)
    puck.on_set(STAT, 2)
    assert puck.values["STAT"] == 2 and puck.values["MODE"] == IDLE
    return puck, plant


def get(puck, prop_id):
    return reply_value(puck.on_get(prop_id))[1]


def test_factory_values_are_the_spec_table():
    want = {1: (4096, 2700, 4860, 12, 1, 1), 4: (4096, 2700, 4320, 12, 4, 1),
            5: (4096, 6500, 3900, 8, 1, 2), 7: (4096, 17474, 1600, 6, 3, 2)}
    for pid, (cts, ipnm, mt, poles, pidx, grpb) in want.items():
        d = arm_defaults(pid)
        assert (d["CTS"], d["IPNM"], d["MT"], d["POLES"], d["PIDX"], d["GRPB"]) == (
            cts, ipnm, mt, poles, pidx, grpb)
        assert (d["GRPA"], d["GRPC"], d["JIDX"], d["MODE"]) == (0, 4, pid, 0)
    assert BRAKE_DAMPING == (0.4, 0.4, 0.4, 0.4, 0.12, 0.12, 0.01)


def test_position_reply_is_group_3_with_the_count():
    puck, plant = awake(3, q=1.0)  # motor 3 at 1 rad: 4096 / 2π = 651.9 -> 652 counts
    (cid, data), = puck.on_get(P)
    assert cid == 0x463 and data == bytes([0x80, 0x02, 0x8C])  # 652 = 0x28C, bit 7 set
    assert puck.read("P") == 652


def test_set_p_while_idle_defines_the_position():
    puck, plant = awake(2, q=0.5)
    puck.on_set(P, -36833)
    (cid, data), = puck.on_get(P)
    assert data == bytes.fromhex("BF701F")  # spec §2.4: -36833
    plant.q[1] += 2 * math.pi  # one motor revolution later: 4096 counts more
    assert puck.read("P") == -36833 + 4096
    assert get(puck, MECH) == int((0.5 + 2 * math.pi) * 4096 / (2 * math.pi)) % 4096


def test_torque_mode_applies_t_clamped_to_mt_over_ipnm():
    puck, plant = awake(1)
    puck.on_set(T, 1000)  # IDLE: stored, not applied
    assert plant.tau[0] == 0.0
    puck.on_set(MODE, TORQUE)
    assert puck.values["T"] == 0  # entering TORQUE zeroes T
    puck.on_set(T, 1350)
    assert plant.tau[0] == pytest.approx(1350 / 2700)
    assert get(puck, IMOTOR) == 1350
    puck.on_set(T, 30000)  # T is 16-bit (spec §3.2)
    assert get(puck, T) == 4860 and plant.tau[0] == pytest.approx(4860 / 2700)
    puck.on_set(T, -30000)
    assert get(puck, T) == -4860
    puck.on_set(MT, 1000)  # lowering MT re-clamps the present T
    assert get(puck, T) == -1000 and plant.tau[0] == pytest.approx(-1000 / 2700)
    puck.on_set(IPNM, 2000)  # a new IPNM rescales the present T
    assert plant.tau[0] == pytest.approx(-1000 / 2000)
    puck.on_set(MODE, IDLE)
    assert plant.tau[0] == 0.0 and get(puck, T) == 0


def test_packed_torques_go_by_pidx_and_only_in_torque_mode():
    puck, plant = awake(2)
    puck.on_packed_torques(1, (10, 20, 30, 40))
    assert plant.tau[1] == 0.0  # IDLE ignores them
    puck.on_set(MODE, TORQUE)
    puck.on_packed_torques(1, (10, 20, 30, 40))
    assert get(puck, T) == 20  # PIDX 2
    puck.on_set(PIDX, 4)
    puck.on_packed_torques(1, (10, 20, 30, 40))
    assert get(puck, T) == 40
    puck.on_set(PIDX, 0)  # no slot: nothing changes
    puck.on_packed_torques(1, (1, 2, 3, 4))
    assert get(puck, T) == 40
    puck.on_set(PIDX, 5)
    puck.on_packed_torques(1, (1, 2, 3, 4))
    assert get(puck, T) == 40


def test_pid_holds_with_the_documented_gains():
    puck, plant = awake(1, q=0.25)
    puck.on_set(MODE, PID)
    assert puck.needs_control and not puck.braking
    kp = 0.1 * I_ROTOR_1 / DT**2  # N·m per motor rad
    kd = 0.5 * I_ROTOR_1 / DT
    plant.q[0] = 0.25 - 0.01  # pushed back by 0.01 rad
    plant.qd[0] = -0.5
    puck.control(0.0, DT)
    assert plant.tau[0] == pytest.approx(kp * 0.01 + kd * 0.5, rel=1e-6)
    plant.q[0] = 0.25 + 10.0  # far off: clamped to MT / IPNM
    plant.qd[0] = 0.0
    puck.control(0.0, DT)
    assert plant.tau[0] == pytest.approx(-4860 / 2700)
    plant.q[0] = 0.25 - 10.0
    puck.control(0.0, DT)
    assert plant.tau[0] == pytest.approx(4860 / 2700)


def test_set_p_in_pid_moves_the_set_point_by_counts():
    puck, plant = awake(1)
    puck.on_set(P, 1000)  # IDLE: define 0 rad as count 1000
    puck.on_set(MODE, PID)
    puck.on_set(P, 1000 + 4096)  # one revolution ahead
    kp = 0.1 * I_ROTOR_1 / DT**2
    puck.values["MT"] = 10**6  # no clamp for this check
    puck.control(0.0, DT)
    assert plant.tau[0] == pytest.approx(kp * 2 * math.pi, rel=1e-6)
    assert puck.values["MODE"] == PID


def test_velocity_mode_tracks_v_in_counts_per_ms():
    puck, plant = awake(1)
    puck.on_set(V, 5)  # 5 counts/ms = 5000 counts/s
    puck.on_set(MODE, VELOCITY)
    assert get(puck, V) == 5
    loop = puck.loop
    assert loop.vel == 5000.0 and loop.goal is None
    puck.control(0.0, DT)
    assert loop.ref == pytest.approx(5.0)  # 5000 counts/s for 1 ms
    puck.on_set(MODE, IDLE)
    plant.qd[0] = 2 * math.pi  # one revolution per second = 4096 counts/s = 4 counts/ms
    assert get(puck, V) == 4


def test_trapezoid_ends_in_hold_or_idle():
    for hold, end_mode in ((1, PID), (0, IDLE)):
        puck, plant = awake(1)
        puck.on_set(HOLD, hold)
        puck.on_set(MV, 100)  # 100 counts/ms
        puck.on_set(ACCEL, 0)
        puck.on_set(E, 50)
        puck.on_set(MODE, TRAPEZOIDAL)
        assert puck.loop.goal == 50.0
        puck.control(0.0, DT)  # 100 000 counts/s × 1 ms = 100 > 50: there in one step
        assert puck.loop.ref == 50.0
        assert puck.values["MODE"] == end_mode, hold


def test_idle_brakes_and_power_off_stops_everything():
    puck, plant = awake(1)
    assert puck.braking and puck.brake_damping == 0.4
    puck.on_set(MODE, TORQUE)
    assert not puck.braking and puck.brake_damping == 0.0
    puck.on_set(T, 500)
    puck.power_off()
    assert plant.tau[0] == 0.0 and puck.values["MODE"] == IDLE and puck.values["T"] == 0
    puck2, _ = awake(1)
    puck2.on_set(MODE, 99)  # unknown modes are ignored
    assert puck2.values["MODE"] == IDLE


def test_cts_change_rescales_positions():
    puck, plant = awake(1, q=math.pi)
    assert puck.read("P") == 2048
    puck.on_set(CTS, 8192)
    assert puck.read("P") == 4096


def test_motor_loop_trapezoid_by_hand():
    loop = MotorLoop(1e-4, 0.001)
    assert loop.kp == pytest.approx(0.1 * 1e-4 / 1e-6) and loop.kd == pytest.approx(0.5 * 1e-4 / 1e-3)
    loop.move_to(100.0, vmax=1000.0, accel=1e6, start=0.0)
    assert not loop.done
    loop.advance(0.001)  # v = min(1000, sqrt(2·1e6·100) = 14142, 0 + 1e6·0.001 = 1000) = 1000
    assert loop.ref == pytest.approx(1.0) and loop.vel == pytest.approx(1000.0)
    for _ in range(200):
        loop.advance(0.001)
    assert loop.ref == 100.0 and loop.vel == 0.0 and loop.done
    loop.move_to(0.0, vmax=-50_000.0, accel=0.0, start=123.0)  # no ramp: |vmax| at once
    assert loop.ref == 100.0  # a move from a move keeps the reference
    loop.advance(0.001)
    assert loop.ref == pytest.approx(50.0) and loop.vel == pytest.approx(-50_000.0)
    loop.hold(7.0)
    assert (loop.ref, loop.vel, loop.goal, loop.done) == (7.0, 0.0, None, True)
    loop.velocity(-2000.0, start=3.0)
    assert loop.ref == 3.0
    loop.advance(0.001)
    assert loop.ref == pytest.approx(1.0)
    assert loop.torque(0.0, 0.0, 1.0) == pytest.approx(loop.kp * 1.0 + loop.kd * -2000.0)

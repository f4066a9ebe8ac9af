"""The emulated motor puck's firmware, more of it by hand (no server, no bus): the position
loop's profile limits worked out step by step, the moves' units (MV counts/ms, ACCEL
counts/ms², V counts/ms, spec §4.3), SET E / SET V / SET P while moving, packed torques beyond
MT, a power cycle, a stuck encoder, a secondary encoder's frame. Property ids are the spec's
(§3.2), typed in here."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from sim_bus.firmware.motor import ArmPuck, MotorLoop, MotorPuck, Plant, arm_defaults

STAT, MODE, T, MT, V, MV, P, E, MECH, CTS, PIDX, HOLD, ACCEL, IPNM = (
    5, 8, 42, 43, 44, 45, 48, 52, 66, 68, 70, 77, 82, 86)
IDLE, TORQUE, PID, VELOCITY, TRAPEZOIDAL = 0, 2, 3, 4, 5
DT = 0.001


def awake(puck_id=1, q=0.0, **kw):
    plant = Plant(7)
    plant.q[puck_id - 1] = q
    puck = ArmPuck(puck_id, plant=plant, physics_dt=DT, **kw)
    puck.on_set(STAT, 2)
    return puck, plant


def get(puck, prop_id):
    (_, data), = puck.on_get(prop_id)
    return int.from_bytes(data[2:], "little", signed=True)


# -- the position loop ---------------------------------------------------------------------

def test_a_fresh_loop_holds_zero():
    loop = MotorLoop(1e-4, DT)
    assert (loop.ref, loop.vel, loop.goal) == (0.0, 0.0, None) and loop.done
    assert (loop.vmax, loop.accel) == (0.0, 0.0)  # no profile yet
    loop.advance(DT)
    assert loop.ref == 0.0


def test_profile_limits_step_by_step():
    # the cruise speed binds: min(vmax 10, sqrt(2·1e9·1e6), 0 + 1e9·dt) = 10 counts/s
    loop = MotorLoop(1e-4, DT)
    loop.move_to(1e6, vmax=10.0, accel=1e9, start=0.0)
    loop.advance(DT)
    assert loop.ref == pytest.approx(0.01) and loop.vel == pytest.approx(10.0)
    # the braking distance binds: 8 counts left at 5000 counts/s, accel 1e6:
    # min(1e4, sqrt(2·1e6·8) = 4000, 5000 + 1000) = 4000 counts/s
    loop = MotorLoop(1e-4, DT)
    loop.move_to(8.0, vmax=1e4, accel=1e6, start=0.0)
    loop.vel = 5000.0
    loop.advance(DT)
    assert loop.ref == pytest.approx(4.0) and loop.vel == pytest.approx(4000.0)
    # the acceleration binds: from rest, accel 1000 counts/s², one step: 1 count/s
    loop = MotorLoop(1e-4, DT)
    loop.move_to(100.0, vmax=1e4, accel=1000.0, start=0.0)
    loop.advance(DT)
    assert loop.vel == pytest.approx(1.0) and loop.ref == pytest.approx(0.001)
    # an acceleration of 1 count/s² still ramps
    loop = MotorLoop(1e-4, DT)
    loop.move_to(100.0, vmax=1e4, accel=1.0, start=0.0)
    loop.advance(DT)
    assert loop.vel == pytest.approx(0.001)


def test_a_short_move_forward_and_landing_exactly():
    loop = MotorLoop(1e-4, DT)
    loop.move_to(0.5, vmax=100.0, accel=0.0, start=0.0)
    loop.advance(DT)  # 0.1 count of a 0.5 count move: forward, not back
    assert loop.ref == pytest.approx(0.1) and loop.vel == 100.0
    loop = MotorLoop(1e-4, DT)
    loop.move_to(1.0, vmax=1000.0, accel=0.0, start=0.0)
    loop.advance(DT)  # the step is exactly the distance: there, and stopped
    assert loop.ref == 1.0 and loop.vel == 0.0 and loop.done


def test_velocity_changes_keep_the_reference_running():
    loop = MotorLoop(1e-4, DT)
    loop.velocity(1000.0, start=0.0)
    loop.advance(DT)
    loop.velocity(2000.0, start=50.0)  # already tracking a velocity: the reference goes on
    assert loop.ref == pytest.approx(1.0) and loop.vel == 2000.0
    loop.move_to(10.0, vmax=1.0, accel=0.0, start=0.0)
    loop.velocity(-5.0, start=7.0)  # from a move: start where the motor is
    assert loop.ref == 7.0 and loop.goal is None


# -- units and settings of the modes -------------------------------------------------------

def test_trapezoid_units_and_offset():
    puck, plant = awake(1)
    puck.on_set(P, 1000)  # IDLE: the present position (raw 0) is count 1000
    puck.on_set(MV, 7)  # counts/ms
    puck.on_set(ACCEL, 2)  # counts/ms²
    puck.on_set(MODE, TRAPEZOIDAL)  # no E yet: to count 0, i.e. raw -1000
    assert puck.loop.goal == -1000.0
    assert puck.loop.vmax == 7000.0 and puck.loop.accel == 2e6
    puck.on_set(E, 1500)  # a new E while moving restarts toward it, at the same MV
    assert puck.loop.goal == 500.0 and puck.values["MODE"] == TRAPEZOIDAL
    assert puck.loop.vmax == 7000.0
    other, _ = awake(2)
    other.on_set(E, 1500)  # in IDLE, E is only stored
    assert other.loop.goal is None and other.values["E"] == 1500


def test_velocity_mode_units_and_set_v_while_moving():
    puck, plant = awake(1)
    puck.on_set(MODE, VELOCITY)  # no V set yet: standing still
    assert puck.loop.vel == 0.0 and get(puck, V) == 0
    puck.on_set(V, 3)
    assert puck.loop.vel == 3000.0
    puck.control(0.0, DT)  # the reference starts where the motor is and runs at 3 counts/ms
    assert puck.loop.ref == pytest.approx(3.0)
    puck.on_set(MODE, IDLE)
    puck.on_set(V, 9)  # outside VELOCITY, V is only stored
    assert puck.loop.vel == 3000.0
    plant.qd[0] = 5.0 * 1000.0 * 2 * math.pi / 4096  # exactly 5 counts/ms
    assert get(puck, V) == 5


def test_set_p_while_moving_switches_to_pid_at_the_new_set_point():
    puck, plant = awake(1)
    puck.on_set(V, 3)
    puck.on_set(MODE, VELOCITY)
    puck.on_set(P, 250)
    assert puck.values["MODE"] == PID and puck.loop.ref == 250.0 and puck.loop.vel == 0.0


def test_reads_of_mech_and_t_defaults():
    puck, plant = awake(1, q=4.0)
    puck.on_set(CTS, 8192)  # 4 rad = 5215 counts of 8192: MECH is within the revolution
    assert get(puck, MECH) == int(4.0 * 8192 / (2 * math.pi)) % 8192 == 5215
    plant.q[0] = 1.0
    puck.on_set(CTS, 0)  # no counts per revolution: the 4096 default scale
    assert puck.read("P") == round(1.0 * 4096 / (2 * math.pi))
    fresh, _ = awake(2)
    fresh.on_set(MT, 1000)  # no T written yet: T stays 0
    fresh.on_set(IPNM, 3000)
    assert get(fresh, T) == 0


def test_position_gets_are_counted():
    puck, _ = awake(1)
    puck.on_get(P)
    puck.on_get(P)
    assert puck.stats["gets"] == 2


# -- torques -------------------------------------------------------------------------------

def test_packed_torques_are_clamped_to_mt_both_ways_and_ipnm_zero_means_one():
    puck, plant = awake(1)
    puck.on_set(MODE, TORQUE)
    puck.on_packed_torques(1, (9000, 0, 0, 0))
    assert get(puck, T) == 4860 and plant.tau[0] == pytest.approx(4860 / 2700)
    puck.on_packed_torques(1, (-9000, 0, 0, 0))
    assert get(puck, T) == -4860 and plant.tau[0] == pytest.approx(-4860 / 2700)
    puck.values["IPNM"] = 0
    puck.on_packed_torques(1, (10, 0, 0, 0))
    assert plant.tau[0] == 10.0
    puck.on_set(T, 20)
    assert plant.tau[0] == 20.0


# -- power, wake, construction -------------------------------------------------------------

def test_a_power_cycle_forgets_the_defined_position_and_the_torque():
    puck, plant = awake(1, q=0.5)
    puck.on_set(P, 12345)
    puck.on_set(MODE, TORQUE)
    puck.on_set(T, 500)
    assert plant.tau[0] != 0.0
    puck.power_on()
    assert plant.tau[0] == 0.0 and puck.loop.ref == 0.0 and puck.offset == 0
    assert puck.read("P") == round(0.5 * 4096 / (2 * math.pi))


def test_a_reset_and_wake_leaves_the_motor_idle_and_braked():
    puck, plant = awake(1)
    puck.on_set(MODE, PID)
    assert puck.needs_control and not puck.braking
    puck.on_set(STAT, 0)  # back to the monitor
    puck.on_set(STAT, 2)
    assert puck.values["MODE"] == IDLE and not puck.needs_control and puck.braking


def test_a_motor_puck_without_brake_does_not_brake_and_default_gains():
    plant = Plant(2)
    puck = MotorPuck(5, axis=1, plant=plant, defaults=arm_defaults(5))
    puck.on_set(STAT, 2)
    assert puck.values["MODE"] == IDLE and not puck.braking and puck.brake_damping == 0.0
    assert puck.loop.kp == pytest.approx(0.1 * 1e-4 / DT**2)  # rotor 1e-4 kg·m², 1 ms
    arm = ArmPuck(1, plant=Plant(7))
    assert arm.loop.kd == pytest.approx(0.5 * 9.293e-5 / 0.001)
    slow = ArmPuck(1, plant=Plant(7), physics_dt=0.002)
    assert slow.loop.kd == pytest.approx(0.5 * 9.293e-5 / 0.002)


def test_plant_starts_at_rest():
    p = Plant(3)
    assert (p.q, p.qd, p.tau, p.version) == ([0.0] * 3, [0.0] * 3, [0.0] * 3, 0)


class Host(SimpleNamespace):
    """The few PuckHost calls a motor puck makes, scripted."""

    def __init__(self, stuck=()):
        super().__init__(wake_delay=0.0, stuck=set(stuck), invalidations=0)

    def delay_clock(self):
        return 0.0

    def invalidate_control(self):
        self.invalidations += 1

    def invalidate_routes(self):
        pass

    def encoder_stuck(self, pid):
        return pid in self.stuck

    def rng_for(self, pid):
        import numpy as np

        return np.random.default_rng(pid)


def test_a_stuck_encoder_keeps_its_count_until_released():
    host = Host(stuck={1})
    plant = Plant(7)
    puck = ArmPuck(1, plant=plant, server=host, physics_dt=DT)
    puck.on_set(STAT, 2)
    c0 = puck.read("P")
    plant.q[0] += 1.0
    assert puck.read("P") == c0  # frozen
    host.stuck.clear()
    assert puck.read("P") == c0  # still latched ...
    puck.unstick()
    assert puck.read("P") == c0 + round(4096 / (2 * math.pi))  # ... until released
    other = ArmPuck(2, plant=plant, server=host, physics_dt=DT)
    other.on_set(STAT, 2)
    c = other.read("P")
    plant.q[1] += 1.0
    assert other.read("P") != c  # only the stuck puck's encoder


def test_offsets_with_a_host_are_random_and_bounded():
    puck = ArmPuck(3, plant=Plant(7), server=Host(), physics_dt=DT)
    assert -200_000 <= puck.offset < 200_000 and puck.offset != 0
    assert -20_000 <= puck.secondary_offset < 20_000


def test_a_secondary_encoder_goes_into_a_six_byte_reply():
    class WithSecondary(MotorPuck):
        def secondary_count(self):
            return 1234

    puck = WithSecondary(1, axis=0, plant=Plant(1), defaults=arm_defaults(1))
    puck.on_set(STAT, 2)
    (_, data), = puck.on_get(P)
    assert len(data) == 6 and data[3:] == bytes([0x80, 0x04, 0xD2])  # 1234 = 0x4D2


def test_factory_values_the_spec_gives():
    # spec §3.2: OTEMP "over-temperature limit (default 60)"; TACTID -2: no tactile array
    # (libbarrett then disables tactile sensing); the arm pucks' groups (spec §2.2 layout)
    for pid in range(1, 8):
        d = arm_defaults(pid)
        assert (d["OTEMP"], d["TACTID"]) == (60, -2)
        assert (d["GRPA"], d["GRPB"], d["GRPC"]) == (0, 1 if pid <= 4 else 2, 4)


def test_every_factory_value_names_a_property_of_the_motor_table():
    # a factory value under a name the main motor firmware does not have (spec §3.2) could
    # never be read or written over the bus
    from sim_bus.firmware.motor import ARM_ROLE, MOTOR_VERSION
    from wamctl.puck.properties import table_for

    names = set(table_for(ARM_ROLE, 2, MOTOR_VERSION).names)
    for pid in range(1, 8):
        missing = [name for name in arm_defaults(pid) if name not in names]  # exact spelling
        assert missing == [], pid


def test_each_arm_puck_gets_its_own_motors_inertia_and_brake():
    from wamctl.models import config as C

    for pid in range(1, 8):
        puck, _ = awake(pid)
        assert puck.brake_damping == (0.4, 0.4, 0.4, 0.4, 0.12, 0.12, 0.01)[pid - 1]
        want = 0.5 * float(C.ARM_MOTOR_ROTOR_INERTIA[pid - 1]) / DT
        assert puck.loop.kd == pytest.approx(want, rel=1e-12)


def test_offsets_come_from_the_hosts_stream_for_this_puck():
    a = ArmPuck(3, plant=Plant(7), server=Host(), physics_dt=DT)
    b = ArmPuck(3, plant=Plant(7), server=Host(), physics_dt=DT)
    assert (a.offset, a.secondary_offset) == (b.offset, b.secondary_offset)  # reproducible

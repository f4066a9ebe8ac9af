"""Ground truth from the emulator's physics (``server.world``), not from what the pucks report:
the arm pucks' position control (MODE PID, SET P as a set-point) really holds and moves the
arm, and the driver's joint velocity is the velocity the simulated joints really have.

Tolerances come from the spec's transmission numbers (typed in below from spec §7.2, not read
from the shared tables) and from the encoder quantisation; none is tuned to observed output.
"""

from __future__ import annotations

import numpy as np
import pytest

from wamctl.puck.ids import ARM_IDS

pytestmark = pytest.mark.timeout(120)

#: spec §7.2 p2jp (joint rad per motor count, CTS 4096): the sum of |row| of each joint, i.e.
#: how far one count on every motor of that joint can move it.
P2JP_ROW_ABS_SUM = np.array(
    [3.65234e-5, 2 * 2.71501e-5, 2 * 4.56121e-5, 8.52212e-5, 2 * 7.90712e-5, 2 * 7.90712e-5,
     1.02745e-4]
)
#: spec §7.2 p2jp J1 entry: J1 rad per motor-1 count.
P2JP_J1 = -3.65234e-5
#: spec §4.3 MODE values
IDLE, TORQUE, PID = 0, 2, 3
#: the emulator's control period in lockstep: one GET P to group 4 = 2 ms (spec §5.1, 500 Hz)
PERIOD = 0.002

#: a pose whose shoulder and elbow carry a large gravity load: J2 leaned forward, J4 bent
LOADED = np.array([0.0, 0.9, 0.0, 1.2, 0.0, 0.3, 0.0])


def _arm_on(sim_server, host):
    server = sim_server(lockstep=True, seed=3, hand=False)
    h = host(server.channel)
    h.wake(list(ARM_IDS))
    h.set(10, "VL2", 0)  # the safety puck's velocity limit off: the fall test needs it
    with server.lock:
        server.world.set_arm_joint_positions(LOADED)
    server.refresh()
    return server, h


def test_pid_mode_holds_the_loaded_arm_where_it_was(sim_server, host):
    server, h = _arm_on(sim_server, host)
    h.set(4, "MODE", PID, group=True)
    q0 = server.world.arm_joint_positions().copy()
    for _ in range(500):  # 1 s of simulated time
        h.tick()
    assert server.sim_time == pytest.approx(500 * PERIOD, abs=0.05)
    q1 = server.world.arm_joint_positions()
    # Without a hold the loaded arm falls freely (TORQUE mode with T = 0 does no braking): the
    # shoulder alone sags by tenths of a radian in 1 s (checked below). A position loop holds it
    # to its stiffness: 0.02 rad is 550 counts on motor 1 and ~ 800 on motors 2/3 (spec §7.2
    # j2pp), a bound no working hold comes near and no unheld arm stays inside.
    assert np.max(np.abs(q1 - q0)) < 0.02, q1 - q0
    assert [h.get(n, "MODE") for n in ARM_IDS] == [PID] * 7


def test_without_drive_the_same_pose_falls(sim_server, host):
    """The negative control for the hold test: the bound above is not met by an undriven arm."""
    server, h = _arm_on(sim_server, host)
    h.set(4, "MODE", TORQUE, group=True)  # T = 0: no torque and no braking
    q0 = server.world.arm_joint_positions().copy()
    for _ in range(500):
        h.tick()
    q1 = server.world.arm_joint_positions()
    assert np.max(np.abs(q1 - q0)) > 0.1, q1 - q0


def test_set_p_in_pid_moves_the_joint_by_the_spec_transmission(sim_server, host):
    server, h = _arm_on(sim_server, host)
    h.set(4, "MODE", PID, group=True)
    for _ in range(50):
        h.tick()
    j1_before = server.world.arm_joint_positions()[0]
    p = h.positions()[1]
    step = 4096  # one motor revolution: J1 turns by 4096 · p2jp[0,0] = -0.1496 rad (spec §7.2)
    h.set(1, "P", p + step)
    for _ in range(1000):  # 2 s: the trapezoid-free hold reaches a new set-point quickly
        h.tick()
    moved = server.world.arm_joint_positions()[0] - j1_before
    # J1 is vertical (no gravity load): it must land within a few counts of the set-point
    assert moved == pytest.approx(step * P2JP_J1, abs=5 * abs(P2JP_J1))
    assert abs(h.positions()[1] - (p + step)) <= 5


def test_driver_joint_velocity_is_the_true_joint_velocity(robot_on, dyn):
    server, robot = robot_on(seed=4)
    wam = robot.wam
    robot.safety.ignore_next_velocity_fault()
    with server.lock:
        server.world.set_arm_joint_positions(LOADED)
    server.refresh()
    t0 = server.sim_time
    # lockstep: a reply comes once the emulator has stepped its physics; a generous wall-clock
    # wait (1 s, not the real-time tick's 1.5 ms) keeps a busy machine from dropping one
    r = wam.update(timeout=1.0, now=t0)
    q_prev = server.world.arm_joint_positions().copy()
    # hold gravity at the loaded pose and push J1 (no gravity on J1): the arm moves. Kept short
    # (0.15 s) and slow enough that the driver's jump check never rejects a reading.
    push = np.array([6.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    worst = np.zeros(7)
    true_dq = np.zeros(7)
    for k in range(1, 76):
        wam.command_torques(dyn.gravity(r.q) + push)
        r = wam.update(timeout=1.0, now=t0 + k * PERIOD)
        q = server.world.arm_joint_positions().copy()
        true_dq = (q - q_prev) / PERIOD  # the mean velocity over the tick: what a backward
        q_prev = q  # difference of exact positions gives
        if k > 1:
            worst = np.maximum(worst, np.abs(r.dq - true_dq))
    assert server.sim_time == pytest.approx(t0 + 76 * PERIOD, abs=1e-6)
    # Each reading is the joint angle rounded to whole motor counts, so each of the two
    # positions of the difference is off by at most half a count per motor (spec §2.4 /
    # §5.4): |error| ≤ Σ_j |p2jp[i, j]| / PERIOD.
    bound = P2JP_ROW_ABS_SUM / PERIOD
    assert np.all(worst <= bound * (1 + 1e-6)), (worst, bound)
    # ... and the arm really moves: J1's true velocity is many quantisation steps
    assert abs(true_dq[0]) > 10 * bound[0], true_dq
    assert np.sign(r.dq[0]) == np.sign(true_dq[0])
    assert r.n_rejected == 0 and r.n_missing == 0

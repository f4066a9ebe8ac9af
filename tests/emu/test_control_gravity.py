"""The control loop against the emulator in lockstep: gravity compensation floats, joint hold
converges, the ``wamctl gravity-comp`` command works as a user expects."""

from __future__ import annotations

import json

import numpy as np
import pytest

from wamctl.bus import Dispatcher, open_bus
from wamctl.control import (
    GravityCompensation,
    JointHold,
    LockstepClock,
    LoopRunner,
    ToolDrift,
)
from wamctl.control.apps import arm_estimator, arm_torque_limits, run_gravity_compensation
from wamctl.models import config as C
from wamctl.robot import connect

pytestmark = pytest.mark.timeout(120)

#: Lockstep: simulated time only moves with GET P, so waiting longer for a reply costs no
#: simulated time; 2 s of wall clock keeps a busy machine from turning a slow reply into a
#: "missed" one (the default 0.1 s does under load).
def lockstep():
    return LockstepClock(reply_timeout=2.0)


def random_poses(dyn, n, seed):
    """Seeded poses inside 60 % of the joint ranges with the tool well above the base."""
    rng = np.random.default_rng(seed)
    lim = np.asarray(C.JOINT_LIMITS)
    mid, half = lim.mean(axis=1), 0.5 * (lim[:, 1] - lim[:, 0])
    out = []
    while len(out) < n:
        q = mid + rng.uniform(-0.6, 0.6, 7) * half
        if dyn.tool_pose(q)[2, 3] > 0.4:
            out.append(q)
    return out


def place_at_rest(server, robot, dyn, q):
    """Put the (ACTIVE) simulated arm at rest at ``q`` with gravity torques already latched,
    as when gravity compensation takes over an arm the teacher holds still."""
    robot.safety.ignore_next_velocity_fault()  # the teleport is a position step
    with server.lock:
        server.world.set_arm_joint_positions(q)
    robot.wam.command_torques(dyn.gravity(q))


POSES = None


@pytest.mark.parametrize("k", range(5))
def test_gravity_compensation_holds_the_arm_from_random_poses(robot_on, dyn, k):
    global POSES
    if POSES is None:
        POSES = random_poses(dyn, 5, seed=2024)
    q0 = POSES[k]
    server, robot = robot_on(seed=k)
    place_at_rest(server, robot, dyn, q0)
    wam = robot.wam
    drift = ToolDrift(dyn)
    runner = LoopRunner(wam, [GravityCompensation(dyn), drift, arm_torque_limits(wam)],
                        lockstep(), estimator=arm_estimator(wam, 0.002))
    s = runner.run(seconds=10.0, timeout=100)
    assert s["ticks"] == 5000 and s["missed_replies"] == 0
    assert server.sim_time == pytest.approx(10.0, abs=0.05)
    # truth from the simulator agrees with what the encoders said
    T_true = dyn.tool_pose(server.world.arm_joint_positions())
    true_drift = np.linalg.norm(T_true[:3, 3] - dyn.tool_pose(q0)[:3, 3])
    assert drift.max_drift <= 0.005, f"pose {k}: drift {drift.max_drift * 1e3:.2f} mm"
    assert true_drift <= 0.0055
    assert runner.stopped_safely  # on_stop="idle"


def test_joint_hold_converges(robot_on, dyn):
    server, robot = robot_on(seed=11)
    q0 = random_poses(dyn, 1, seed=7)[0]
    place_at_rest(server, robot, dyn, q0)
    goal = q0 + np.array([0.05, -0.04, 0.05, 0.05, -0.1, 0.1, 0.15])  # a push away from the goal
    wam = robot.wam
    hold = JointHold(dyn, q_goal=goal)
    errs = []
    runner = LoopRunner(wam, [hold, arm_torque_limits(wam)], lockstep(),
                        estimator=arm_estimator(wam, 0.002),
                        on_tick=lambda st: errs.append(np.max(np.abs(st.q - goal))) if st.tick % 50 == 0 else None)
    runner.run(seconds=4.0, timeout=60)
    q_true = server.world.arm_joint_positions()
    assert np.max(np.abs(q_true - goal)) < 0.01, np.abs(q_true - goal)
    assert errs[-1] < 0.01 < errs[0]  # at tick 50 it is still on its way
    # it settles (friction + the integral), no oscillation at the end
    assert max(errs[-10:]) - min(errs[-10:]) < 0.003


def test_run_gravity_compensation_waits_for_activation(sim_server, dyn):
    """The loop runs while IDLE; the simulator auto-activates; 2 s of powered time follow."""
    server = sim_server(lockstep=True, seed=5)
    bus = open_bus(server.channel)
    d = Dispatcher(bus)
    try:
        robot = connect(d, wake_settle=0.05, ft=False)
        res = run_gravity_compensation(robot.wam, seconds=2.0, clock=lockstep(), dynamics=dyn)
    finally:
        d.close()
        bus.shutdown()
    assert res["active_seconds"] == pytest.approx(2.0)
    assert res["activated_after_s"] is not None and res["activated_after_s"] < 0.1
    assert res["ticks"] >= 1000 and res["missed_replies"] == 0
    assert res["tool_drift_m"] < 0.01  # home pose (includes settling on the J4 stop)


def test_cli_gravity_comp_lockstep_json(capsys):
    from wamctl.cli.main import main

    rc = main(["gravity-comp", "--sim", "--lockstep", "--seconds", "2", "--json"])
    out = capsys.readouterr().out.strip().splitlines()
    assert rc == 0 and len(out) == 1
    rep = json.loads(out[0])
    for key in ("tool_drift_m", "ticks", "late_ticks", "missed_replies", "lateness_us", "period_s",
                "sched_fifo", "mode"):
        assert key in rep
    assert rep["mode"] == "lockstep" and rep["robot"] == "wam7w"
    assert rep["active_seconds"] == pytest.approx(2.0) and rep["ticks"] >= 1000
    assert rep["late_ticks"] == 0 and rep["missed_replies"] == 0 and rep["tool_drift_m"] < 0.01
    assert set(rep["lateness_us"]) >= {"p50", "p99", "max"}


def test_cli_gravity_comp_text_and_bad_args(capsys):
    from wamctl.cli.main import main

    rc = main(["gravity-comp", "--sim", "--lockstep", "--seconds", "0.5", "--rate", "1000"])
    text = capsys.readouterr().out
    assert rc == 0 and "tool drift" in text and "1000 Hz" in text
    rc = main(["gravity-comp", "--sim", "--lockstep", "--rate", "0", "--json"])
    assert rc == 2 and "ConfigurationError" in capsys.readouterr().out

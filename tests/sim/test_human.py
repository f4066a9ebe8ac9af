"""The virtual human: the world's step hook and ground-truth accessors, and the human who
teaches by pushing the gravity-compensated arm through the real driver."""

from __future__ import annotations

import ast
import itertools
import pathlib

import numpy as np
import pytest

from sim_bus.human import (
    PALM_DOWN,
    HumanStep,
    HumanTask,
    VirtualHuman,
    pick_place_task,
    tool_ik,
)
from sim_bus.physics import make_world
from wamctl.errors import ConfigurationError


# --------------------------------------------------------------------------- step hook


def test_step_hook_runs_after_every_step_in_order_and_can_be_removed():
    w = make_world("empty", hand=False)
    calls = []

    def a(world):
        calls.append(("a", round(world.time, 6)))

    def b(world):
        calls.append(("b", round(world.time, 6)))

    w.add_step_hook(a)
    w.add_step_hook(b)
    assert w.step_hooks == (a, b)
    w.step(3)
    assert calls == [("a", 0.001), ("b", 0.001), ("a", 0.002), ("b", 0.002),
                     ("a", 0.003), ("b", 0.003)]
    with pytest.raises(ConfigurationError):
        w.add_step_hook(a)
    w.remove_step_hook(a)
    calls.clear()
    w.step(2)
    assert calls == [("b", 0.004), ("b", 0.005)]
    w.remove_step_hook(b)
    with pytest.raises(ConfigurationError):
        w.remove_step_hook(b)
    w.step(5)
    assert len(calls) == 2


def test_step_hook_wrench_moves_the_body_on_the_next_step():
    w = make_world("pick_place", hand=True)
    w.set_body_pose("object", [0.5, 0.0, 0.3])  # in the air, away from everything
    obj = w.body_id("object")
    mass = float(w.model.body_mass[obj])
    up = np.array([0.0, 0.0, mass * 9.81, 0.0, 0.0, 0.0])  # the cube's weight
    w.add_step_hook(lambda world: world.apply_external_wrench(obj, up))
    w.step(200)
    z = w.body_pose("object")[2, 3]
    v = w.body_velocity("object")
    # one step of free fall before the hook first ran: it sinks at 9.81 mm/s, no faster
    assert v[2] == pytest.approx(-0.00981, abs=2e-4)
    assert z == pytest.approx(0.3 - 0.199 * 0.00981, abs=2e-4)


def test_ground_truth_accessors():
    w = make_world("pick_place")
    T = np.empty((4, 4))
    assert w.tool_pose(T) is T
    np.testing.assert_allclose(T, w.body_pose("wam_tool"))
    np.testing.assert_allclose(T[3], [0, 0, 0, 1])
    w.set_body_pose("object", [0.4, 0.1, 0.2], [0.0, 0.0, 0.0, 1.0])
    P = w.body_pose("object")
    np.testing.assert_allclose(P[:3, 3], [0.4, 0.1, 0.2])
    np.testing.assert_allclose(P[:3, :3], np.diag([-1.0, -1.0, 1.0]), atol=1e-12)
    with pytest.raises(ConfigurationError):
        w.set_body_pose("wam_link3", [0, 0, 0])
    with pytest.raises(ConfigurationError):
        w.body_id("nobody")
    assert w.finger_inner_angles().shape == (3,)
    # a force at a point off the COM makes the matching torque
    bid = w.body_id("object")
    c = w.data.xipos[bid].copy()
    w.apply_external_wrench(bid, np.array([0, 0, 1.0, 0, 0, 0]), point=c + [0.1, 0, 0])
    np.testing.assert_allclose(w.data.xfrc_applied[bid], [0, 0, 1, 0, -0.1, 0], atol=1e-12)


# --------------------------------------------------------------------------- the human

_channels = itertools.count()


class FakeTeach:
    """Records the presses with the ground truth at that moment; replies ok. Hand keys are
    queued for the control loop, which sends them to the hand pucks (as the teach mode does)."""

    def __init__(self, world):
        self.world = world
        self.cmds: list[dict] = []
        self.tool_at: list[np.ndarray] = []
        self.q_at: list[np.ndarray] = []
        self.object_at: list[np.ndarray | None] = []
        self.hand_queue: list[str] = []

    def __call__(self, cmd: dict) -> dict:
        w = self.world
        self.cmds.append(dict(cmd))
        self.tool_at.append(w.tool_pose().copy())
        self.q_at.append(w.arm_joint_positions())
        self.object_at.append(w.body_pose("object")[:3, 3].copy()
                              if "object" in [w.model.body(i).name for i in range(w.model.nbody)]
                              else None)
        if cmd.get("cmd") == "hand":
            self.hand_queue.append(cmd["action"])
        return {"ok": True}


def teach_with_human(make_task, *, seed=0, scene="empty", seconds=60.0, hand_keys=False,
                     **human_kw):
    """The real driver in gravity compensation (lockstep, in-process ``sim:`` channel: the
    physics and the human run in the control thread, inside its GET P) + the human on the
    server's world. Returns (human, fake teach, server, runner summary)."""
    from sim_bus.server import SimServer
    from wamctl.bus import Dispatcher, open_bus
    from wamctl.control import GravityCompensation, LockstepClock, LoopRunner
    from wamctl.control.apps import arm_estimator, arm_torque_limits
    from wamctl.devices import GRASP
    from wamctl.dynamics import WamDynamics
    from wamctl.robot import connect

    server = SimServer(f"sim:human-{next(_channels)}", lockstep=True, seed=seed,
                       scene=scene).start()
    bus = open_bus(server.channel)
    d = Dispatcher(bus)
    try:
        robot = connect(d, wake_settle=0.2, ft=False)  # (wall-clock wake: margin for load)
        if hand_keys:  # HI in simulated time while the arm is IDLE (braked)
            robot.hand.tick = lambda: server.advance(1)
            robot.hand.initialize(timeout=10.0)
            robot.hand.tick = None
        robot.activate(5.0)
        dyn = WamDynamics()
        task = make_task(server.world)
        q = tool_ik(server.world, task.start, task.orientation)
        robot.safety.ignore_next_velocity_fault()  # the teleport is a position step
        with server.lock:
            server.world.set_arm_joint_positions(q)
        robot.wam.command_torques(dyn.gravity(q))
        teach = FakeTeach(server.world)
        with server.lock:
            human = VirtualHuman(server.world, task, press=teach, seed=seed,
                                 **human_kw).attach()
        wam = robot.wam
        holder = {}

        def on_tick(state):
            while teach.hand_queue:
                a = teach.hand_queue.pop(0)
                (robot.hand.close if a == "close" else robot.hand.open)(GRASP, wait=False)
            if human.done:
                holder["runner"].stop()

        runner = LoopRunner(wam, [GravityCompensation(dyn), arm_torque_limits(wam)],
                            LockstepClock(), estimator=arm_estimator(wam, 0.002),
                            on_tick=on_tick)
        holder["runner"] = runner
        summary = runner.run(seconds=seconds, timeout=600)
        with server.lock:
            human.detach()
        assert server.error is None, server.error
        assert summary["missed_replies"] == 0
        return human, teach, server, summary
    finally:
        d.close()
        bus.shutdown()
        server.stop()


def three_step_task(world):
    return HumanTask(
        [HumanStep("out", (0.50, 0.10, 0.40)),
         HumanStep("down", (0.50, 0.10, 0.30), early=False),
         HumanStep("turn", (0.42, -0.10, 0.35), twist=-0.6)],
        start=(0.42, 0.0, 0.45), demonstrations=2, goal_noise=0.01)


def _twist_of(T):
    """Angle of the tool x axis about the tool z axis, relative to PALM_DOWN (tool z down)."""
    x = T[:3, 0]
    R = np.asarray(PALM_DOWN)
    return float(np.arctan2(np.dot(x, R[:, 1]), np.dot(x, R[:, 0])))


@pytest.fixture(scope="module")
def three_step_run():
    return teach_with_human(three_step_task, seed=3)


def test_human_teaches_through_the_press_sequence(three_step_run):
    human, teach, server, _ = three_step_run
    seq = [(c["cmd"], c.get("mp")) for c in teach.cmds]
    one = [("start", None), ("mark", "out"), ("mark", "down"), ("mark", "turn"), ("stop", None)]
    assert seq == one + [("hand", None)] + one  # the hand is opened between demonstrations
    assert teach.cmds[5] == {"cmd": "hand", "action": "open"}
    assert human.done and human.demonstrations_done == 2 and human.phase == "done"
    assert human.refusals == []
    assert all(not d["timeouts"] for d in human.log), human.log


def test_human_pushes_the_tool_to_each_goal(three_step_run):
    human, teach, server, _ = three_step_run
    task = human.task
    for k, demo in enumerate(human.log):
        marks = [i for i, c in enumerate(teach.cmds) if c["cmd"] == "mark"][3 * k: 3 * k + 3]
        stop = [i for i, c in enumerate(teach.cmds) if c["cmd"] == "stop"][k]
        g = demo["goals"]
        # "out" switched early: the tool covered f of the way when "down" was marked
        f = demo["switch_fractions"][0]
        x_start = teach.tool_at[marks[0]][:3, 3]
        x_switch = teach.tool_at[marks[1]][:3, 3]
        covered = 1 - np.linalg.norm(g["out"] - x_switch) / np.linalg.norm(g["out"] - x_start)
        assert covered == pytest.approx(f, abs=0.02)
        # "down" was reached before "turn" was marked, the last goal at the stop
        assert np.linalg.norm(teach.tool_at[marks[2]][:3, 3] - g["down"]) < task.tolerance
        T_stop = teach.tool_at[stop]
        assert np.linalg.norm(T_stop[:3, 3] - g["turn"]) < task.tolerance
        # orientation: twisted -0.6 rad about the tool axis, the axis still pointing down
        assert _twist_of(T_stop) == pytest.approx(-0.6, abs=0.05)
        assert T_stop[2, 2] < -0.995
        # the goals were perturbed around the true ones
        for name, true in human.true_goals().items():
            assert 0 < np.linalg.norm(g[name] - true) < 0.05


def test_switch_fractions_are_drawn_in_range_per_activation(three_step_run):
    human, *_ = three_step_run
    fr = [d["switch_fractions"] for d in human.log]
    assert all(len(f) == 1 for f in fr)  # only "out" may switch early
    lo, hi = human.task.switch_range
    assert all(lo <= f[0] <= hi for f in fr)
    assert fr[0] != fr[1]  # redrawn


def test_human_is_deterministic_for_a_seed(three_step_run):
    human, teach, server, _ = three_step_run
    h2, t2, s2, _ = teach_with_human(three_step_task, seed=3)
    for a, b in zip(human.log, h2.log, strict=True):
        assert a["switch_fractions"] == b["switch_fractions"]
        assert a["t_start"] == b["t_start"] and a["t_stop"] == b["t_stop"]
        for name in a["goals"]:
            np.testing.assert_array_equal(a["goals"][name], b["goals"][name])
    assert teach.cmds == t2.cmds
    # on the in-process sim: channel the whole run (driver + physics + human) is bitwise
    # repeatable (on a threaded virtual: bus it differs at the 1e-6 level)
    for x, y in zip(teach.tool_at, t2.tool_at, strict=True):
        np.testing.assert_array_equal(x, y)
    h3 = VirtualHuman(make_world("empty"), three_step_task(None), press=lambda c: {"ok": True},
                      seed=4)
    h3._begin_demo(0.0)
    assert not np.array_equal(h3.log[0]["goals"]["out"], human.log[0]["goals"]["out"])


def _world_run(seed):
    """The human on a bare World whose arm floats on the exact MuJoCo gravity (no driver)."""
    from wamctl.models import config as C

    w = make_world("empty", seed=0)
    task = three_step_task(w)
    w.set_arm_joint_positions(tool_ik(w, task.start, task.orientation))
    m2jp_t = np.linalg.inv(C.J2MP_WAM7W).T
    d = w.data
    arm = [w.model.joint(n).dofadr[0] for n in C.ARM_JOINT_NAMES]
    h = VirtualHuman(w, task, press=lambda c: {"ok": True}, seed=seed).attach()
    poses = []
    while not h.done and w.time < 40.0:
        # gravity + Coriolis of the model itself (qfrc_bias of the last forward pass)
        w.set_arm_motor_torques(m2jp_t @ d.qfrc_bias[arm])
        w.step(2)
        if round(w.time * 1000) % 500 == 0:
            poses.append(w.tool_pose().copy())
    return h, poses


def test_human_alone_is_bitwise_deterministic_for_a_seed():
    h1, p1 = _world_run(7)
    h2, p2 = _world_run(7)
    assert h1.done and h2.done
    assert [c for _, c, _ in h1.presses] == [c for _, c, _ in h2.presses]
    assert [t for t, _, _ in h1.presses] == [t for t, _, _ in h2.presses]
    np.testing.assert_array_equal(np.array(p1), np.array(p2))
    h3, p3 = _world_run(8)
    assert h3.log[0]["switch_fractions"] != h1.log[0]["switch_fractions"]


def test_pick_and_place_with_the_hand_puts_the_cube_at_b():
    human, teach, server, _ = teach_with_human(
        lambda w: pick_place_task(w.scene, demonstrations=2), seed=1, scene="pick_place",
        hand_keys=True)
    names = ["reach_A", "descend_A", "carry_B", "place_B", "retreat"]
    one = ([("start", None)] + [("mark", n) for n in names[:3]] + [("hand", "close")]
           + [("mark", n) for n in names[3:]] + [("hand", "open"), ("stop", None)])
    seq = [(c["cmd"], c.get("mp", c.get("action"))) for c in teach.cmds]
    assert seq == one + [("hand", "open")] + one
    b = np.array([*server.world.scene.options["place_b"],
                  server.world.scene.options["size"] / 2])
    stops = [i for i, c in enumerate(teach.cmds) if c["cmd"] == "stop"]
    for i in stops:  # after each demonstration the cube stands at B (ground truth)
        assert np.linalg.norm(teach.object_at[i] - b) < 0.03, teach.object_at[i]
    # and was put back at A for the second one
    a = server.world.scene.start
    second_start = [i for i, c in enumerate(teach.cmds) if c["cmd"] == "start"][1]
    np.testing.assert_allclose(teach.object_at[second_start], a, atol=0.002)
    assert all(not d["timeouts"] for d in human.log), human.log


def test_human_never_imports_the_control_layer():
    src = pathlib.Path(__file__).resolve().parents[2] / "sim_bus" / "human.py"
    tree = ast.parse(src.read_text())
    mods = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            mods.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            mods.add(node.module or "")
    assert mods, "no imports found"
    allowed = ("wamctl.errors", "wamctl.models", "wamctl.puck", "wamctl.bus")
    for m in mods:
        assert not m.startswith("wamctl.control"), m
        if m.startswith("wamctl"):
            assert m.startswith(allowed), m


def test_task_validation():
    with pytest.raises(ConfigurationError):
        HumanTask([], start=(0, 0, 0.5))
    with pytest.raises(ConfigurationError):
        HumanTask([HumanStep("a", (0, 0, 0)), HumanStep("a", (0, 0, 0))], start=(0, 0, 0.5))
    with pytest.raises(ConfigurationError):
        HumanStep("a", (0, 0, 0), hand="squeeze")
    with pytest.raises(ConfigurationError):
        HumanStep("a", (0, 0, 0), switch_range=(0.5, 1.2))
    with pytest.raises(ConfigurationError):
        HumanTask([HumanStep("a", (0, 0, 0))], start=(0, 0, 0.5), orientation=np.ones((3, 3)))
    w = make_world("empty")
    with pytest.raises(ConfigurationError):
        tool_ik(w, (3.0, 0.0, 0.0))  # out of reach


def _float_world():
    from wamctl.models import config as C

    w = make_world("empty", seed=0)
    m2jp_t = np.linalg.inv(C.J2MP_WAM7W).T
    arm = [w.model.joint(n).dofadr[0] for n in C.ARM_JOINT_NAMES]

    def step(n=2):
        w.set_arm_motor_torques(m2jp_t @ w.data.qfrc_bias[arm])
        w.step(n)

    return w, step


def one_step_task(demonstrations=1):
    return HumanTask([HumanStep("go", (0.45, 0.05, 0.40))], start=(0.42, 0.0, 0.45),
                     demonstrations=demonstrations, goal_noise=0.0)


def test_refused_start_is_pressed_again_and_logged():
    w, step = _float_world()
    task = one_step_task()
    w.set_arm_joint_positions(tool_ik(w, task.start, task.orientation))
    replies = iter([{"ok": False, "error": "not in teach mode"}] * 2)

    def press(cmd):
        if cmd["cmd"] == "start":
            return next(replies, {"ok": True})
        return {"ok": True}

    h = VirtualHuman(w, task, press=press, seed=0).attach()
    while not h.done and w.time < 20:
        step()
    starts = [(t, r) for t, c, r in h.presses if c["cmd"] == "start"]
    assert [r["ok"] for _, r in starts] == [False, False, True]
    assert starts[1][0] - starts[0][0] == pytest.approx(0.5, abs=0.003)
    assert [c["cmd"] for _, c, _ in h.refusals] == ["start", "start"]
    assert h.log[0]["t_start"] == starts[2][0]
    h.detach()
    assert not w.step_hooks and np.all(w.data.xfrc_applied == 0)


def test_deferred_presses_wait_for_pump():
    w, step = _float_world()
    task = one_step_task()
    w.set_arm_joint_positions(tool_ik(w, task.start, task.orientation))
    got = []
    h = VirtualHuman(w, task, press=lambda c: got.append(c) or {"ok": True}, seed=0,
                     deferred_press=True).attach()
    while not h.done and w.time < 20:
        step()
        if w.time > 1.0 and not got and h.pump() == 0:
            pass
    assert h.done
    assert [c["cmd"] for c in got] == ["start", "mark"]  # pumped once, after 1 s
    assert h.pump() == 1 and got[-1] == {"cmd": "stop"}
    assert [c for _, c, _ in h.presses] == got

"""Every scene compiles and steps; bulb release; tracker noise; options."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_bus.physics import World, make_world
from sim_bus.physics.registry import SCENES
from wamctl.errors import ConfigurationError
from wamctl.models import config as C


def test_scene_registry():
    assert {"empty", "pick_place", "bulb", "cylinders", "bin"} <= set(SCENES)
    for cls in SCENES.values():
        text = cls.describe()
        assert "models" in text and "Does not model" in text
        assert cls.models and cls.does_not_model


@pytest.mark.parametrize("name", sorted(SCENES))
def test_scene_steps_one_second_under_random_torques(name):
    w = make_world(name, seed=7, ft=True)
    rng = np.random.default_rng(100)
    lim = 0.3 * np.asarray(C.ARM_MOTOR_CONTINUOUS_TORQUE)
    for _ in range(500):  # 500 ticks x 2 ms
        w.set_arm_motor_torques(rng.uniform(-lim, lim))
        w.set_hand_motor_torques(rng.uniform(-0.02, 0.02, 4))
        w.step(2)  # raises PhysicsDivergence on any MuJoCo warning
    assert w.time == pytest.approx(1.0)
    assert not w.data.warning.number.any()
    assert np.isfinite(w.data.qpos).all()


def test_unknown_scene_and_option():
    with pytest.raises(ConfigurationError):
        make_world("moon")
    with pytest.raises(ConfigurationError):
        make_world("bulb", scene_options={"colour": "red"})
    with pytest.raises(ConfigurationError):
        make_world("cylinders", scene_options={"length": 0.1})
    with pytest.raises(ConfigurationError):
        make_world("empty").tracker_pose()


def _unscrew(w: World, torque: float, max_ticks: int):
    scene = w.scene
    trace = []
    for _ in range(max_ticks):
        w.apply_external_wrench("bulb", [0, 0, 0, 0, 0, torque])
        w.step(2)
        trace.append(scene.state(w))
        if not scene.engaged:
            break
    return trace


def test_bulb_rises_with_the_thread_and_comes_loose():
    w = make_world("bulb", seed=3, scene_options={"release_turns": 1.25})
    scene = w.scene
    z0 = w.body_pose("bulb")[2, 3]
    trace = _unscrew(w, 0.12, 3000)
    assert not scene.engaged, "bulb never came loose"
    pitch = scene.options["pitch"]
    for s in trace[:-1]:
        assert s["rise"] == pytest.approx(pitch * s["turns"], abs=3e-4)
    assert trace[-1]["turns"] == pytest.approx(1.25, abs=0.05)
    # free now: the socket spring pushes it up, an upward pull lifts it away quickly
    w.apply_external_wrench("bulb", [0, 0, 1.0, 0, 0, 0])
    w.step(200)
    z1 = w.body_pose("bulb")[2, 3]
    assert z1 - z0 > 0.05


def test_bulb_does_not_lift_while_engaged():
    w = make_world("bulb", seed=3, scene_options={"release_turns": 3.0})
    z0 = w.body_pose("bulb")[2, 3]
    w.apply_external_wrench("bulb", [0, 0, 2.0, 0, 0, 0])  # pull up, no twist
    w.step(300)
    assert w.scene.engaged
    assert w.body_pose("bulb")[2, 3] - z0 < 2e-3


def test_bulb_release_turns_are_seeded():
    a = make_world("bulb", seed=1).scene.release_turns
    b = make_world("bulb", seed=1).scene.release_turns
    c = make_world("bulb", seed=2).scene.release_turns
    assert a == b != c
    lo, hi = SCENES["bulb"].default_options["release_range"]
    assert lo <= a <= hi


@pytest.mark.parametrize("pose, zsign", [("standing", 1), ("upside_down", -1), ("lying", 0)])
@pytest.mark.parametrize("length", [0.08, 0.16, 0.24])
def test_cylinder_poses_rest_on_table(pose, zsign, length):
    w = make_world("cylinders", seed=0, scene_options={"length": length, "pose": pose,
                                                  "rotation": 0.4})
    w.step(300)
    T = w.scene.true_pose(w)
    axis = T[:3, 2]
    if zsign:
        assert axis[2] == pytest.approx(zsign, abs=1e-3)
    else:
        assert abs(axis[2]) < 1e-2
        assert math.atan2(axis[1], axis[0]) == pytest.approx(0.4, abs=1e-2)
    assert np.linalg.norm(w.data.qvel[-6:]) < 1e-2  # at rest


def test_tracker_noise_statistics_and_seed():
    w = make_world("cylinders", seed=5)
    w.step(50)
    T = w.scene.true_pose(w)
    pos_err, rot_err = [], []
    for _ in range(2000):
        Tn = w.tracker_pose()
        pos_err.append(np.linalg.norm(Tn[:3, 3] - T[:3, 3]))
        R = Tn[:3, :3] @ T[:3, :3].T
        rot_err.append(math.degrees(math.acos(np.clip((np.trace(R) - 1) / 2, -1, 1))))
        np.testing.assert_allclose(Tn[:3, :3] @ Tn[:3, :3].T, np.eye(3), atol=1e-12)
    assert math.sqrt(np.mean(np.square(pos_err))) == pytest.approx(0.01, rel=0.1)
    assert math.sqrt(np.mean(np.square(rot_err))) == pytest.approx(0.15, rel=0.1)


def test_tracker_is_reproducible_for_a_seed():
    def first_readings(seed):
        w = make_world("cylinders", seed=seed)
        w.step(10)
        return np.array([w.tracker_pose() for _ in range(3)])

    np.testing.assert_array_equal(first_readings(9), first_readings(9))
    assert not np.array_equal(first_readings(9), first_readings(10))


def test_pick_place_object_rests_at_a():
    w = make_world("pick_place", seed=0)
    w.step(200)
    p = w.body_pose("object")[:3, 3]
    np.testing.assert_allclose(p, [0.55, -0.25, 0.03], atol=2e-3)

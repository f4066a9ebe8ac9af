"""The virtual human: the world's step hook and ground-truth accessors, and the human who
teaches by pushing the gravity-compensated arm through the real driver."""

from __future__ import annotations

import numpy as np
import pytest

from sim_bus.physics import World
from wamctl.errors import ConfigurationError


# --------------------------------------------------------------------------- step hook


def test_step_hook_runs_after_every_step_in_order_and_can_be_removed():
    w = World("empty", hand=False)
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
    w = World("pick_place", hand=True)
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
    w = World("pick_place")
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

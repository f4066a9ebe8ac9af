"""The derived cylinder channels: their maths, and that teaching data and playback agree."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wamctl.mp_library import CHANNEL_WIDTHS, channel_width
from wamctl.playback import object_features as F


def _pose(position, axis_angle_y: float = 0.0, yaw: float = 0.0) -> np.ndarray:
    """Pose (7,) whose z axis is world z pitched by ``axis_angle_y`` about y, then yawed."""
    from scipy.spatial.transform import Rotation

    r = Rotation.from_euler("ZY", [yaw, axis_angle_y])
    return np.concatenate([np.asarray(position, float), r.as_quat()])


def _ends(length: float, centre, pitch: float, yaw: float) -> tuple[np.ndarray, np.ndarray]:
    p = _pose((0, 0, 0), pitch, yaw)
    from scipy.spatial.transform import Rotation

    z = Rotation.from_quat(p[3:]).apply([0, 0, 1])
    c = np.asarray(centre, float)
    top = p.copy()
    top[:3] = c + 0.5 * length * z
    bot = p.copy()
    bot[:3] = c - 0.5 * length * z
    return top, bot


@pytest.mark.parametrize("length", [0.08, 0.16, 0.24])
def test_length_is_the_distance_of_the_end_sensors_in_decimetres(length):
    top, bot = _ends(length, (0.6, 0.0, 0.1), math.pi / 2, 0.3)
    f = F.cylinder_features(top, bot, np.zeros(3))
    assert f["cylinder_length"].shape == (1,)
    assert f["cylinder_length"][0] == pytest.approx(10 * length)


def test_inclination_standing_lying_upside_down():
    for pitch, want in ((0.0, 0.0), (math.pi / 2, math.pi / 2), (math.pi, math.pi)):
        top, bot = _ends(0.16, (0.6, 0, 0.08), pitch, 0.0)
        assert F.cylinder_features(top, bot, np.zeros(3))["cylinder_inclination"][0] == \
            pytest.approx(want, abs=1e-9)


def test_rotation_is_the_axis_direction_folded_to_half_a_turn():
    for yaw in (-1.2, -0.4, 0.0, 0.7, 1.4):
        top, bot = _ends(0.16, (0.6, 0, 0.03), math.pi / 2, yaw)
        rot = F.cylinder_features(top, bot, np.zeros(3))["cylinder_rotation"][0]
        assert rot == pytest.approx(yaw, abs=1e-9)
        # the same axis, the sensors swapped (the cap pointing the other way): same rotation
        rot2 = F.cylinder_features(bot, top, np.zeros(3))["cylinder_rotation"][0]
        assert rot2 == pytest.approx(yaw, abs=1e-9) or abs(abs(rot2 - yaw) - math.pi) < 1e-9


def test_tool_from_cylinder_is_relative_to_the_midpoint_in_decimetres():
    top, bot = _ends(0.24, (0.6, 0.1, 0.12), 0.0, 0.0)
    rel = F.cylinder_features(top, bot, np.array([0.62, 0.1, 0.40]))["tool_from_cylinder"]
    np.testing.assert_allclose(rel, [0.2, 0.0, 2.8], atol=1e-12)


def test_many_samples_equal_one_at_a_time():
    rng = np.random.default_rng(3)
    n = 20
    tops, bots, tools = [], [], []
    for _ in range(n):
        t, b = _ends(float(rng.choice([0.08, 0.16, 0.24])), rng.normal(size=3),
                     float(rng.uniform(0, math.pi)), float(rng.uniform(-3, 3)))
        tops.append(t)
        bots.append(b)
        tools.append(rng.normal(size=3))
    many = F.cylinder_features(np.array(tops), np.array(bots), np.array(tools))
    for i in range(n):
        one = F.cylinder_features(tops[i], bots[i], tools[i])
        for ch, w in F.DERIVED_WIDTHS.items():
            assert many[ch].shape == (n, w)
            np.testing.assert_allclose(many[ch][i], one[ch], atol=1e-12)


def test_library_knows_the_derived_channels_and_their_widths():
    for ch, w in F.DERIVED_WIDTHS.items():
        assert CHANNEL_WIDTHS[ch] == w == channel_width(ch)
    assert channel_width("strain_kilocounts") == 3
    np.testing.assert_allclose(F.strain_kilocounts(np.array([2000.0, 1500.0, 0.0])),
                               [2.0, 1.5, 0.0])


class _Dyn:
    nq = 7

    def tool_pose(self, q):
        T = np.eye(4)
        T[:3, 3] = q[:3]
        return T


def test_skill_block_fills_the_derived_channels_like_the_teaching_data():
    """SkillBlock._observe computes the same numbers as load_demonstration's maths."""
    from types import SimpleNamespace

    from wamctl.playback.skill_block import SkillBlock

    top, bot = _ends(0.16, (0.6, 0.0, 0.03), math.pi / 2, 0.5)
    layout = [("tool_position", 3), ("cylinder_length", 1), ("cylinder_inclination", 1),
              ("cylinder_rotation", 1), ("tool_from_cylinder", 3), ("strain_kilocounts", 3)]
    block = SkillBlock.__new__(SkillBlock)  # only the observation part
    block._slices = []
    o = 0
    for ch, w in layout:
        block._slices.append((ch, o, o + w))
        o += w
    block.obs = np.zeros(o)
    block.tool_position = np.zeros(3)
    block.tool_quaternion = np.array([0.0, 0, 0, 1])
    block._qref = np.array([0.0, 0, 0, 1])
    block.hand_q = np.zeros(4)
    block.strain = np.array([2100.0, 1900.0, 50.0])
    block.tracker = lambda: {"cylinder_top": top, "cylinder_bottom": bot}
    block.tracker_every = 1
    block.objects = {}
    T = np.eye(4)
    T[:3, 3] = [0.61, 0.01, 0.2]
    obs = block._observe(SimpleNamespace(tick=0, q=np.zeros(7)), T)
    want = F.cylinder_features(top, bot, T[:3, 3])
    np.testing.assert_allclose(obs[3:4], want["cylinder_length"])
    np.testing.assert_allclose(obs[4:5], want["cylinder_inclination"])
    np.testing.assert_allclose(obs[5:6], want["cylinder_rotation"])
    np.testing.assert_allclose(obs[6:9], want["tool_from_cylinder"])
    np.testing.assert_allclose(obs[9:12], [2.1, 1.9, 0.05])

"""The demonstration data model and the MP library."""

import numpy as np
import pytest

from learning.demonstration import Demonstration, MovementPrimitive, MPLibrary, Segment
from learning.errors import DemonstrationError, LearningTypeError


def demo():
    t = np.arange(8) * 0.002
    q = np.arange(56.0).reshape(8, 7)
    return Demonstration.from_arrays(
        t, [3, 3, 1, 1, 1, 3, 2, 2], joint_angles=q, tool_position=q[:, :3], hand=np.zeros(8)
    )


def test_segments_and_transition_points_from_per_sample_labels():
    d = demo()
    assert d.segments() == [Segment(3, 0, 2), Segment(1, 2, 5), Segment(3, 5, 6), Segment(2, 6, 8)]
    assert d.label_sequence() == [3, 1, 3, 2]
    np.testing.assert_array_equal(d.transition_points(), [2, 5, 6])
    assert d.channel("hand").shape == (8, 1)


def test_select_concatenates_channel_columns():
    d = demo()
    x = d.select([("joint_angles", (6,)), ("tool_position", None)])
    np.testing.assert_array_equal(
        x, np.column_stack((d.channel("joint_angles")[:, 6], d.channel("tool_position")))
    )


def test_channels_are_read_only_copies():
    q = np.zeros((3, 2))
    d = Demonstration(np.arange(3.0), {"q": q}, [0, 0, 1])
    q[0, 0] = 5
    assert d.channel("q")[0, 0] == 0
    with pytest.raises(ValueError):
        d.channel("q")[0, 0] = 1


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"time": [0, 1, 1]}, "strictly increasing"),
        ({"labels": [0, 1]}, "labels must have shape"),
        ({"channels": {"q": np.zeros((2, 2))}}, "channel 'q' must have shape"),
        ({"channels": {"q": [np.nan, 0, 0]}}, "NaN"),
        ({"labels": [0.5, 1.0, 1.0]}, "ints or strs"),
    ],
)
def test_malformed_demonstrations_are_rejected_naming_the_problem(kwargs, match):
    args = {"time": [0.0, 1.0, 2.0], "channels": {"q": np.zeros(3)}, "labels": [0, 0, 1]}
    args.update(kwargs)
    with pytest.raises(DemonstrationError, match=match):
        Demonstration(**args)


def test_missing_channel_error_lists_available_channels():
    with pytest.raises(DemonstrationError, match="tool_position"):
        demo().channel("object_pose")


def test_mp_library_selections_and_roundtrip():
    lib = MPLibrary(
        [
            MovementPrimitive(
                "reach", task={"tool_position": None}, features=["hand"], frame="world"
            ),
            MovementPrimitive("wrist", task=[("joint_angles", (6,))]),
            MovementPrimitive("close", goal_distance=False, features="hand"),
        ]
    )
    d = demo()
    assert lib["reach"].task_state(d).shape == (8, 3)
    assert lib["wrist"].task_state(d).shape == (8, 1)
    assert lib["reach"].feature_state(d).shape == (8, 1)
    again = MPLibrary.from_dict(lib.to_dict())
    assert again["wrist"].task_channels == (("joint_angles", (6,)),)
    assert again.labels == ["reach", "wrist", "close"]


def test_mp_library_rejects_duplicates_and_unknown_labels():
    with pytest.raises(DemonstrationError, match="twice"):
        MPLibrary([MovementPrimitive(1, task="x"), MovementPrimitive(1, task="y")])
    with pytest.raises(DemonstrationError, match="not in the library"):
        MPLibrary.uniform([1], task="x")[2]
    with pytest.raises(LearningTypeError):
        MPLibrary(["reach"])
    with pytest.raises(DemonstrationError, match="no task channels"):
        MovementPrimitive(1)

"""The MP library file: a valid file loads; each kind of mistake is refused by name."""

from __future__ import annotations

import pytest

from wamctl.errors import ConfigurationError
from wamctl.mp_library import MPLibraryFile, load_library, parse_library

GOOD = """
name = "bulb"
description = "unscrew a light bulb"

[[mp]]
name = "approach"
space = ["tool_position", "tool_orientation"]
hand = "spread"
features = ["tool_position"]

[[mp]]
name = "unscrew"
space = "tool_orientation"
force = [0, 0, 5]
features = ["tool_position", "strain", "object:bulb"]
gain = 2.5

[[mp]]
name = "close"
space = ["hand"]
hand = "close"
goal_distance = false
"""


def test_a_valid_library_loads_in_teaching_order_with_every_field():
    lib = parse_library(GOOD, source="bulb.toml")
    assert lib.names == ["approach", "unscrew", "close"]
    assert lib.name == "bulb"
    a, u, c = lib.mps
    assert a.spaces == ("tool_position", "tool_orientation") and a.hand == "spread"
    assert u.spaces == ("tool_orientation",) and u.force == (0.0, 0.0, 5.0) and u.gain == 2.5
    assert u.features == ("tool_position", "strain", "object:bulb")
    assert c.goal_distance is False and c.hand == "close"
    assert "unscrew" in lib and "nope" not in lib
    assert lib.channels() == sorted({"tool_position", "tool_orientation", "strain",
                                     "object:bulb", "hand"})


def test_the_dict_form_round_trips():
    lib = parse_library(GOOD)
    again = MPLibraryFile.from_dict(lib.to_dict())
    assert again.mps == lib.mps


def test_learning_library_has_the_spaces_as_task_channels():
    ll = parse_library(GOOD).learning_library()
    assert [c for c, _ in ll["approach"].task_channels] == ["tool_position", "tool_orientation"]
    assert [c for c, _ in ll["unscrew"].feature_channels] == ["tool_position", "strain",
                                                              "object:bulb"]


@pytest.mark.parametrize(("text", "words"), [
    ('[[mp]]\nname = "a"\nspace = "tool_position"\ncolour = 1\n', ["MP 'a'", "'colour'"]),
    ('[[mp]]\nname = "a"\nspace = "elbow"\n', ["MP 'a'", "'space'", "'elbow'"]),
    ('[[mp]]\nname = "a"\nspace = "hand"\nfeatures = ["sonar"]\n', ["MP 'a'", "'features'", "'sonar'"]),
    ('[[mp]]\nname = "a"\nspace = "hand"\nhand = "wave"\n', ["MP 'a'", "'hand'", "'wave'"]),
    ('[[mp]]\nname = "a"\nspace = "hand"\nforce = [0, 1]\n', ["MP 'a'", "'force'"]),
    ('[[mp]]\nname = "a"\nspace = "hand"\nforce = [0, "x", 1]\n', ["MP 'a'", "'force'"]),
    ('[[mp]]\nname = "a"\nspace = "hand"\ngain = -1\n', ["MP 'a'", "'gain'"]),
    ('[[mp]]\nname = "a"\nspace = "hand"\ngoal_distance = 1\n', ["MP 'a'", "'goal_distance'"]),
    ('[[mp]]\nname = "a"\n', ["MP 'a'", "'space'"]),
    ('[[mp]]\nspace = "hand"\n', ["mp[0]", "'name'"]),
    ('[[mp]]\nname = 3\nspace = "hand"\n', ["'name'"]),
    ('[[mp]]\nname = "a"\nspace = "hand"\n[[mp]]\nname = "a"\nspace = "hand"\n', ["'a'", "twice"]),
    ('title = "x"\n[[mp]]\nname = "a"\nspace = "hand"\n', ["'title'"]),
    ('version = 2\n[[mp]]\nname = "a"\nspace = "hand"\n', ["version"]),
    ('name = "empty"\n', ["no [[mp]]"]),
    ('[[mp\nname = "a"\n', ["not valid TOML"]),
    ('[[mp]]\nname = "a"\nspace = ["hand", "hand"]\n', ["'space'", "twice"]),
    ('[[mp]]\nname = "a"\nspace = "hand"\nfeatures = ["object:"]\n', ["'object:'"]),
])
def test_each_kind_of_mistake_names_the_file_the_mp_and_the_key(text, words):
    with pytest.raises(ConfigurationError) as ei:
        parse_library(text, source="lib.toml")
    msg = str(ei.value)
    assert msg.startswith("lib.toml"), msg
    for w in words:
        assert w in msg, (w, msg)


def test_a_missing_file_and_a_binary_file_are_refused_with_the_path(tmp_path):
    with pytest.raises(ConfigurationError, match="not found"):
        load_library(tmp_path / "none.toml")
    p = tmp_path / "bin.toml"
    p.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ConfigurationError, match=str(p)):
        load_library(p)


def test_the_shipped_libraries_load():
    from importlib import resources

    root = resources.files("wamctl") / "libraries"
    names = sorted(p.name for p in root.iterdir() if p.name.endswith(".toml"))
    assert names, "no shipped library"
    for n in names:
        lib = load_library(root / n)
        assert len(lib) >= 1

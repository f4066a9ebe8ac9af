"""The movement-primitive library file (TOML): what a person teaches and what a skill plays.

A library lists the MPs of a task in the order they are offered to the person teaching (the
teach mode's keys 1, 2, 3 … follow this order). Example (``bulb.toml``)::

    name = "light-bulb"                  # optional
    description = "unscrew a bulb and drop it in the bin"

    [[mp]]
    name = "approach"
    space = ["tool_position", "tool_orientation"]
    hand = "spread"                      # sent when the MP starts: open | close | spread
    features = ["tool_position"]         # what its transition classifier sees (besides its
                                         # goal-distance feature)
    description = "above the bulb, fingers spread"

    [[mp]]
    name = "unscrew"
    space = ["tool_orientation"]
    force = [0.0, 0.0, 5.0]              # constant force in the tool frame [N], while active
    features = ["tool_position", "strain"]

Keys of an ``[[mp]]`` table
---------------------------
``name`` (str, required, unique)
``space`` (str or list of str, required): one or more of :data:`SPACES`; the task variables the
    MP controls and whose goal is learned.
``hand`` (str, optional): the hand command sent when the MP starts, one of :data:`HAND_COMMANDS`.
``features`` (str or list of str, optional): observation channels, each one of
    :data:`CHANNELS` or ``object:<name>`` (a tracked object's pose); ``channel[i, j]`` takes
    only those columns (e.g. ``tool_position[2]``: the height alone).
``force`` (3 floats, optional): constant force in the tool frame [N]; ``torque`` (3 floats,
    optional): constant torque in the tool frame [N·m].
``gain`` (float, optional): the attractor rate [1/s] of this MP in playback.
``goal_distance`` (bool, default true): whether the MP contributes a goal-distance feature.
``description`` (str, optional).

Top-level keys: ``name``, ``description``, ``version`` (int, default 1) and ``mp``.

Anything else — an unknown key, space, channel or hand command, a wrong type, a duplicate
name — is a :class:`~wamctl.errors.ConfigurationError` that names the file, the MP and the key.

Channels and their widths (``learning.Demonstration`` channels written by
:func:`wamctl.record.load_demonstration`): ``tool_position`` 3 (m, base frame),
``tool_orientation`` 4 (quaternion x y z w), ``joint_angles`` 7 (rad), ``hand`` 4 (finger
angles, rad), ``strain`` 3 (strain-gauge counts), ``object:<name>`` 7 (position + quaternion);
derived from the tracked objects ``cylinder_top`` and ``cylinder_bottom``
(:mod:`wamctl.playback.object_features`): ``cylinder_length`` 1, ``cylinder_inclination`` 1,
``cylinder_rotation`` 1, ``tool_from_cylinder`` 3; ``strain_kilocounts`` 3 (``strain`` / 1000).
The task space ``hand`` is the channel ``hand``.
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any

from wamctl.errors import ConfigurationError

__all__ = [
    "CHANNELS",
    "CHANNEL_WIDTHS",
    "HAND_COMMANDS",
    "SPACES",
    "LibraryMP",
    "MPLibraryFile",
    "feature_selection",
    "load_library",
    "parse_library",
]

#: Task spaces an MP can control.
SPACES = ("tool_position", "tool_orientation", "hand")
#: Hand commands an MP can send when it starts.
HAND_COMMANDS = ("open", "close", "spread")
#: Observation channels (besides ``object:<name>``) and their widths.
CHANNEL_WIDTHS = {"tool_position": 3, "tool_orientation": 4, "joint_angles": 7, "hand": 4,
                  "strain": 3,
                  # derived from the tracked cylinder's two end sensors and the tool position
                  # (wamctl.playback.object_features): teaching data and playback alike
                  "cylinder_length": 1, "cylinder_inclination": 1, "cylinder_rotation": 1,
                  "tool_from_cylinder": 3, "strain_kilocounts": 3}
CHANNELS = tuple(CHANNEL_WIDTHS)
OBJECT_PREFIX = "object:"
OBJECT_WIDTH = 7

_MP_KEYS = {"name", "space", "hand", "features", "force", "torque", "gain", "goal_distance",
            "description"}
_TOP_KEYS = {"name", "description", "version", "mp"}


_COLUMNS = re.compile(r"^(?P<ch>[^\[\]]+)\[(?P<cols>[0-9, ]+)\]$")


def feature_selection(entry: str) -> tuple[str, tuple[int, ...] | None]:
    """A ``features`` entry as ``(channel, columns)``: ``"hand"`` -> ``("hand", None)`` (all
    columns), ``"tool_position[2]"`` -> ``("tool_position", (2,))``."""
    m = _COLUMNS.match(entry)
    if m is None:
        return entry, None
    return m["ch"].strip(), tuple(int(c) for c in m["cols"].split(",") if c.strip())


def channel_width(channel: str) -> int:
    """Width of an observation channel (``object:<name>`` is 7)."""
    if channel.startswith(OBJECT_PREFIX):
        return OBJECT_WIDTH
    return CHANNEL_WIDTHS[channel]


@dataclass(frozen=True)
class LibraryMP:
    """One MP of a library file (everything the person and the robot know but its goal).

    Attributes
    ----------
    name : str
    spaces : tuple of str
        Subset of :data:`SPACES`, in the file's order.
    hand : str or None
        One of :data:`HAND_COMMANDS`.
    features : tuple of str
        Observation channels of its transition classifier.
    force, torque : tuple of 3 floats or None
        Constant tool-frame wrench terms.
    gain : float or None
    goal_distance : bool
    description : str
    """

    name: str
    spaces: tuple[str, ...]
    hand: str | None = None
    features: tuple[str, ...] = ()
    force: tuple[float, float, float] | None = None
    torque: tuple[float, float, float] | None = None
    gain: float | None = None
    goal_distance: bool = True
    description: str = ""

    def to_dict(self) -> dict[str, Any]:
        """The TOML table's content (keys with a value only)."""
        d: dict[str, Any] = {"name": self.name, "space": list(self.spaces)}
        if self.hand is not None:
            d["hand"] = self.hand
        if self.features:
            d["features"] = list(self.features)
        if self.force is not None:
            d["force"] = list(self.force)
        if self.torque is not None:
            d["torque"] = list(self.torque)
        if self.gain is not None:
            d["gain"] = self.gain
        if not self.goal_distance:
            d["goal_distance"] = False
        if self.description:
            d["description"] = self.description
        return d

    def movement_primitive(self) -> Any:
        """The ``learning.MovementPrimitive`` of this MP (task = its spaces' channels)."""
        from learning import MovementPrimitive

        return MovementPrimitive(self.name, task=list(self.spaces),
                                 features=[feature_selection(c) for c in self.features],
                                 frame="base", goal_distance=self.goal_distance,
                                 description=self.description)


@dataclass(frozen=True)
class MPLibraryFile:
    """A parsed library file: its MPs in teaching order.

    Attributes
    ----------
    mps : tuple of LibraryMP
    name, description : str
    source : str
        The file it came from ("<string>" when parsed from text).
    """

    mps: tuple[LibraryMP, ...]
    name: str = ""
    description: str = ""
    source: str = "<string>"
    _by_name: dict[str, LibraryMP] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_by_name", {m.name: m for m in self.mps})

    def __iter__(self) -> Iterator[LibraryMP]:
        return iter(self.mps)

    def __len__(self) -> int:
        return len(self.mps)

    def __contains__(self, name: object) -> bool:
        return name in self._by_name

    def __getitem__(self, name: str) -> LibraryMP:
        try:
            return self._by_name[name]
        except KeyError:
            raise ConfigurationError(
                f"{self.source}: no MP named {name!r} (the library has {self.names})") from None

    @property
    def names(self) -> list[str]:
        return [m.name for m in self.mps]

    def channels(self) -> list[str]:
        """Every observation channel any MP uses (task spaces and features), sorted."""
        out = {s for m in self.mps for s in m.spaces} | {
            feature_selection(c)[0] for m in self.mps for c in m.features}
        return sorted(out)

    def learning_library(self) -> Any:
        """The ``learning.MPLibrary`` for :class:`learning.Skill`."""
        from learning import MPLibrary

        return MPLibrary(m.movement_primitive() for m in self.mps)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able form (stored in recordings and skill files); :func:`parse_library`
        of it gives the same library."""
        return {"name": self.name, "description": self.description, "version": 1,
                "mp": [m.to_dict() for m in self.mps]}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str = "<dict>") -> MPLibraryFile:
        return _build(d, source)


# ------------------------------------------------------------------------------ parsing

def load_library(path: str | PathLike[str]) -> MPLibraryFile:
    """Read and validate a library TOML file.

    Raises
    ------
    ConfigurationError
        Missing or unreadable file, TOML syntax, or any invalid entry (names the file, the MP
        and the key).
    """
    p = Path(path)
    try:
        text = p.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise ConfigurationError(f"{p}: MP library file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigurationError(f"{p}: cannot read the MP library ({exc})") from exc
    return parse_library(text, source=str(p))


def parse_library(text: str, *, source: str = "<string>") -> MPLibraryFile:
    """Parse library TOML text (see the module docstring for the format)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigurationError(f"{source}: not valid TOML ({exc})") from exc
    return _build(data, source)


def _build(data: Mapping[str, Any], source: str) -> MPLibraryFile:
    if not isinstance(data, Mapping):
        raise ConfigurationError(f"{source}: a library is a table, got {type(data).__name__}")
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise ConfigurationError(
            f"{source}: unknown top-level key {unknown[0]!r} (allowed: {sorted(_TOP_KEYS)})")
    version = data.get("version", 1)
    if version != 1:
        raise ConfigurationError(f"{source}: library version {version!r} is not supported (1)")
    name = _string(data.get("name", ""), source, None, "name")
    description = _string(data.get("description", ""), source, None, "description")
    entries = data.get("mp")
    if entries is None:
        raise ConfigurationError(f"{source}: no [[mp]] tables (a library needs at least one MP)")
    if not isinstance(entries, list) or not entries:
        raise ConfigurationError(f"{source}: 'mp' must be a non-empty array of tables [[mp]]")
    mps: list[LibraryMP] = []
    seen: set[str] = set()
    for i, entry in enumerate(entries):
        mp = _mp(entry, source, i)
        if mp.name in seen:
            raise ConfigurationError(f"{source}: MP {mp.name!r}: the name is used twice")
        seen.add(mp.name)
        mps.append(mp)
    return MPLibraryFile(tuple(mps), name=name, description=description, source=source)


def _where(source: str, mp: str | None) -> str:
    return f"{source}: MP {mp!r}" if mp is not None else source


def _string(v: Any, source: str, mp: str | None, key: str) -> str:
    if not isinstance(v, str):
        raise ConfigurationError(
            f"{_where(source, mp)}: key {key!r} must be a string, got {type(v).__name__}")
    return v


def _names(v: Any, source: str, mp: str, key: str) -> tuple[str, ...]:
    items = [v] if isinstance(v, str) else v
    if not isinstance(items, list) or not all(isinstance(x, str) for x in items):
        raise ConfigurationError(
            f"{source}: MP {mp!r}: key {key!r} must be a string or a list of strings")
    if len(set(items)) != len(items):
        raise ConfigurationError(f"{source}: MP {mp!r}: key {key!r} lists a name twice")
    return tuple(items)


def _vec3(v: Any, source: str, mp: str, key: str) -> tuple[float, float, float]:
    if (not isinstance(v, list) or len(v) != 3
            or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)
            or not all(math.isfinite(float(x)) for x in v)):
        raise ConfigurationError(
            f"{source}: MP {mp!r}: key {key!r} must be 3 finite numbers, got {v!r}")
    return (float(v[0]), float(v[1]), float(v[2]))


def _mp(entry: Any, source: str, index: int) -> LibraryMP:
    if not isinstance(entry, Mapping):
        raise ConfigurationError(f"{source}: mp[{index}] must be a table")
    if "name" not in entry:
        raise ConfigurationError(f"{source}: mp[{index}] has no 'name'")
    name = _string(entry["name"], source, f"mp[{index}]", "name")
    if not name.strip():
        raise ConfigurationError(f"{source}: mp[{index}]: 'name' is empty")
    unknown = sorted(set(entry) - _MP_KEYS)
    if unknown:
        raise ConfigurationError(
            f"{source}: MP {name!r}: unknown key {unknown[0]!r} (allowed: {sorted(_MP_KEYS)})")
    if "space" not in entry:
        raise ConfigurationError(f"{source}: MP {name!r}: key 'space' is required "
                                 f"(one or more of {list(SPACES)})")
    spaces = _names(entry["space"], source, name, "space")
    if not spaces:
        raise ConfigurationError(f"{source}: MP {name!r}: key 'space' is empty")
    for s in spaces:
        if s not in SPACES:
            raise ConfigurationError(
                f"{source}: MP {name!r}: key 'space': unknown space {s!r} (one of {list(SPACES)})")
    hand = entry.get("hand")
    if hand is not None:
        hand = _string(hand, source, name, "hand")
        if hand not in HAND_COMMANDS:
            raise ConfigurationError(
                f"{source}: MP {name!r}: key 'hand': unknown command {hand!r} "
                f"(one of {list(HAND_COMMANDS)})")
    features = _names(entry.get("features", []), source, name, "features")
    for entry_ in features:
        c, cols = feature_selection(entry_)
        if cols is not None and c in CHANNEL_WIDTHS and (
                not cols or len(set(cols)) != len(cols)
                or not all(0 <= k < CHANNEL_WIDTHS[c] for k in cols)):
            raise ConfigurationError(
                f"{source}: MP {name!r}: key 'features': {entry_!r} must name distinct columns "
                f"0..{CHANNEL_WIDTHS[c] - 1} of {c!r}")
        if c.startswith(OBJECT_PREFIX):
            if not c[len(OBJECT_PREFIX):]:
                raise ConfigurationError(
                    f"{source}: MP {name!r}: key 'features': {c!r} names no object")
        elif c not in CHANNEL_WIDTHS:
            raise ConfigurationError(
                f"{source}: MP {name!r}: key 'features': unknown channel {c!r} "
                f"(one of {list(CHANNELS)} or object:<name>)")
    force = _vec3(entry["force"], source, name, "force") if "force" in entry else None
    torque = _vec3(entry["torque"], source, name, "torque") if "torque" in entry else None
    gain = entry.get("gain")
    if gain is not None:
        if (isinstance(gain, bool) or not isinstance(gain, int | float)
                or not math.isfinite(gain) or gain <= 0):
            raise ConfigurationError(
                f"{source}: MP {name!r}: key 'gain' must be a positive number, got {gain!r}")
        gain = float(gain)
    gd = entry.get("goal_distance", True)
    if not isinstance(gd, bool):
        raise ConfigurationError(f"{source}: MP {name!r}: key 'goal_distance' must be true/false")
    description = _string(entry.get("description", ""), source, name, "description")
    return LibraryMP(name=name, spaces=spaces, hand=hand, features=features, force=force,
                     torque=torque, gain=gain, goal_distance=gd, description=description)

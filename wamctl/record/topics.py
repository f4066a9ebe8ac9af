"""Topic names and JSON Schemas of a wamctl recording (MCAP, JSON message encoding).

Tools outside the project read these names; do not rename them. Every channel has a
``jsonschema`` schema; log time = publish time = sample time in ns.

=====================  ==============================================================
topic                  message
=====================  ==============================================================
``/wam/joint_state``   ``{"q": [n], "dq": [n], "tau": [n]}`` (rad, rad/s, N·m), per tick
``/wam/tool_pose``     ``{"position": [3], "quaternion": [4]}`` (m, base frame; x y z w)
``/hand/state``        ``{"position": [4], "strain": [3]}``
``/teach/mp``          ``{"label": str}`` at each MP switch
``/teach/event``       ``{"event": str, ...detail}`` (``start``, ``stop``, ``hand_open``, ...)
``/can/frames``        ``{"id": int, "data": "hex", "dir": "tx" | "rx"}`` every CAN frame
``/tracker/objects``   ``{"objects": {name: {"position": [3], "quaternion": [4]}}}``
``/rec/dropped``       cumulative drop counts per kind, when they change
``/rec/status``        ``{"state": "closed" | "aborted", ...}`` as the last message
``/tf``                optional (``tf_hz``): ``foxglove.FrameTransforms``, one transform per
                       URDF joint (:mod:`wamctl.record.tf`)
=====================  ==============================================================

Metadata records: ``wamctl`` (the caller's metadata; non-string values JSON-encoded) and
``wamctl.recording`` (format, joint count, which ``wamctl`` keys are JSON, block sizes).
"""

from __future__ import annotations

import json
from typing import Any

from wamctl.record.layout import DROP_KINDS

__all__ = [
    "CAN",
    "DROPPED",
    "EVENT",
    "FORMAT",
    "HAND",
    "JOINT_STATE",
    "MP",
    "STATUS",
    "TOOL_POSE",
    "TRACKER",
    "schemas",
    "validate",
]

FORMAT = "wamctl-recording/1"
METADATA_NAME = "wamctl"
RECORDING_NAME = "wamctl.recording"

JOINT_STATE = "/wam/joint_state"
TOOL_POSE = "/wam/tool_pose"
HAND = "/hand/state"
MP = "/teach/mp"
EVENT = "/teach/event"
CAN = "/can/frames"
TRACKER = "/tracker/objects"
DROPPED = "/rec/dropped"
STATUS = "/rec/status"


def _vec(n: int | None, description: str) -> dict[str, Any]:
    s: dict[str, Any] = {"type": "array", "items": {"type": "number"}, "description": description}
    if n is not None:
        s["minItems"] = n
        s["maxItems"] = n
    return s


def _obj(title: str, props: dict[str, Any], required: list[str], extra: bool = False) -> dict:
    return {
        "$schema": "http://json-schema.org/draft-07/schema#",
        "title": title,
        "type": "object",
        "properties": props,
        "required": required,
        "additionalProperties": extra,
    }


def schemas(n_dof: int) -> dict[str, tuple[str, dict[str, Any]]]:
    """Topic → (schema name, JSON Schema) for a recording of an ``n_dof``-joint arm."""
    pose = {
        "position": _vec(3, "m, x y z"),
        "quaternion": _vec(4, "unit quaternion x y z w"),
    }
    return {
        JOINT_STATE: ("wamctl.JointState", _obj("wamctl.JointState", {
            "q": _vec(n_dof, "joint angles, rad"),
            "dq": _vec(n_dof, "joint velocities, rad/s"),
            "tau": _vec(n_dof, "commanded joint torques, N m"),
        }, ["q", "dq", "tau"])),
        TOOL_POSE: ("wamctl.ToolPose", _obj("wamctl.ToolPose", {
            "position": _vec(3, "tool position in the base frame, m"),
            "quaternion": _vec(4, "tool orientation in the base frame, x y z w"),
        }, ["position", "quaternion"])),
        HAND: ("wamctl.HandState", _obj("wamctl.HandState", {
            "position": _vec(4, "finger 1-3 and spread angles, rad"),
            "strain": _vec(3, "finger strain gauges, raw"),
        }, ["position", "strain"])),
        MP: ("wamctl.MPSwitch", _obj("wamctl.MPSwitch", {
            "label": {"type": ["string", "integer"], "description": "MP now active"},
        }, ["label"])),
        EVENT: ("wamctl.TeachEvent", _obj("wamctl.TeachEvent", {
            "event": {"type": "string", "description": "start, stop, hand_open, ..."},
        }, ["event"], extra=True)),
        CAN: ("wamctl.CanFrame", _obj("wamctl.CanFrame", {
            "id": {"type": "integer", "minimum": 0, "description": "arbitration id"},
            "data": {"type": "string", "pattern": "^([0-9a-f]{2})*$",
                     "description": "payload, hex"},
            "dir": {"type": "string", "enum": ["tx", "rx"]},
        }, ["id", "data", "dir"])),
        TRACKER: ("wamctl.TrackedObjects", _obj("wamctl.TrackedObjects", {
            "objects": {
                "type": "object",
                "additionalProperties": _obj("wamctl.ObjectPose", pose, ["position", "quaternion"]),
            },
        }, ["objects"])),
        DROPPED: ("wamctl.Dropped", _obj("wamctl.Dropped", {
            **{k: {"type": "integer", "minimum": 0} for k in DROP_KINDS},
            "total": {"type": "integer", "minimum": 0},
        }, [*DROP_KINDS, "total"])),
        STATUS: ("wamctl.RecordingStatus", _obj("wamctl.RecordingStatus", {
            "state": {"type": "string", "enum": ["closed", "aborted"]},
        }, ["state"], extra=True)),
    }


def schema_bytes(schema: dict[str, Any]) -> bytes:
    return json.dumps(schema, separators=(",", ":")).encode()


_TYPES: dict[str, Any] = {
    "object": dict,
    "array": list,
    "string": str,
    "integer": int,
    "number": (int, float),
    "boolean": bool,
    "null": type(None),
}


def _is(value: Any, typ: str) -> bool:
    if typ in ("integer", "number") and isinstance(value, bool):
        return False
    return isinstance(value, _TYPES[typ])


def validate(value: Any, schema: dict[str, Any], where: str = "$") -> None:
    """Check ``value`` against the subset of JSON Schema the recording schemas use.

    Supports ``type`` (str or list), ``properties``, ``required``, ``additionalProperties``
    (bool or schema), ``items``, ``minItems``/``maxItems``, ``enum``, ``minimum``, ``pattern``.

    Raises
    ------
    ValueError
        Naming the JSON path of the first field that does not conform.
    """
    import re

    typ = schema.get("type")
    if typ is not None:
        types = [typ] if isinstance(typ, str) else list(typ)
        if not any(_is(value, t) for t in types):
            raise ValueError(f"{where}: expected {typ}, got {type(value).__name__}")
    if "enum" in schema and value not in schema["enum"]:
        raise ValueError(f"{where}: {value!r} is not one of {schema['enum']}")
    if "minimum" in schema and _is(value, "number") and value < schema["minimum"]:
        raise ValueError(f"{where}: {value} < minimum {schema['minimum']}")
    if "pattern" in schema and isinstance(value, str) and not re.search(schema["pattern"], value):
        raise ValueError(f"{where}: {value!r} does not match {schema['pattern']!r}")
    if isinstance(value, list):
        if "minItems" in schema and len(value) < schema["minItems"]:
            raise ValueError(f"{where}: {len(value)} items < minItems {schema['minItems']}")
        if "maxItems" in schema and len(value) > schema["maxItems"]:
            raise ValueError(f"{where}: {len(value)} items > maxItems {schema['maxItems']}")
        if "items" in schema:
            for i, v in enumerate(value):
                validate(v, schema["items"], f"{where}[{i}]")
    if isinstance(value, dict):
        props = schema.get("properties", {})
        for k in schema.get("required", []):
            if k not in value:
                raise ValueError(f"{where}: missing required field {k!r}")
        extra = schema.get("additionalProperties", True)
        for k, v in value.items():
            if k in props:
                validate(v, props[k], f"{where}.{k}")
            elif extra is False:
                raise ValueError(f"{where}: unexpected field {k!r}")
            elif isinstance(extra, dict):
                validate(v, extra, f"{where}.{k}")

"""``/tf`` for Foxglove: the WAM's link transforms (``foxglove.FrameTransforms``, JSON).

Optional (``RecordingWriter(..., tf_hz=50)``), computed in the writer process from the
recorded joint angles: one transform per URDF joint, parent link → child link, with the link
names of :func:`wamctl.models.urdf_path`, so that Foxglove's 3D panel given the same URDF
shows the arm moving. The hand is drawn in the pose it is locked in by
:class:`wamctl.dynamics.WamDynamics` (fingers open).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import Any

import numpy as np

__all__ = ["TF", "LinkTransforms", "frame_transforms_schema"]

TF = "/tf"
SCHEMA_NAME = "foxglove.FrameTransforms"


def frame_transforms_schema() -> dict[str, Any]:
    """JSON Schema of Foxglove's ``FrameTransforms`` (JSON flavour)."""
    xyz = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"},
           "required": list("xyz")}
    xyzw = {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"},
            "required": list("xyzw")}
    stamp = {"type": "object",
             "properties": {"sec": {"type": "integer", "minimum": 0},
                            "nsec": {"type": "integer", "minimum": 0}},
             "required": ["sec", "nsec"]}
    transform = {
        "title": "foxglove.FrameTransform",
        "type": "object",
        "properties": {
            "timestamp": stamp,
            "parent_frame_id": {"type": "string"},
            "child_frame_id": {"type": "string"},
            "translation": xyz,
            "rotation": xyzw,
        },
        "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"],
    }
    return {
        "$schema": "http://json-schema.org/draft-07/schema#",
        "title": SCHEMA_NAME,
        "type": "object",
        "properties": {"transforms": {"type": "array", "items": transform}},
        "required": ["transforms"],
    }


class LinkTransforms:
    """Parent → child link transforms of every URDF joint, from the 7 arm joint angles."""

    def __init__(self) -> None:
        import pinocchio as pin

        from wamctl.dynamics import WamDynamics
        from wamctl.models import urdf_path

        self._pin = pin
        self.model = WamDynamics().model
        self.data = self.model.createData()
        root = ET.parse(urdf_path()).getroot()
        self.pairs: list[tuple[str, str, int, int]] = []
        for j in root.findall("joint"):
            parent, child = j.find("parent"), j.find("child")
            if parent is None or child is None:
                continue
            p, c = parent.get("link", ""), child.get("link", "")
            if self.model.existFrame(p) and self.model.existFrame(c):
                self.pairs.append((p, c, self.model.getFrameId(p), self.model.getFrameId(c)))

    def transforms(self, q: np.ndarray) -> list[tuple[str, str, list[float], list[float]]]:
        """``(parent, child, translation (3,), rotation x y z w (4,))`` per joint at ``q`` (7,)."""
        pin = self._pin
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        out = []
        for p, c, ip, ic in self.pairs:
            m = self.data.oMf[ip].actInv(self.data.oMf[ic])
            quat = pin.Quaternion(m.rotation).coeffs()  # x y z w
            out.append((p, c, m.translation.tolist(), quat.tolist()))
        return out

    def message(self, t_ns: int, q: np.ndarray) -> dict[str, Any]:
        """The ``foxglove.FrameTransforms`` message at sample time ``t_ns``."""
        stamp = {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}
        return {"transforms": [
            {"timestamp": stamp, "parent_frame_id": p, "child_frame_id": c,
             "translation": {"x": tr[0], "y": tr[1], "z": tr[2]},
             "rotation": {"x": r[0], "y": r[1], "z": r[2], "w": r[3]}}
            for p, c, tr, r in self.transforms(q)
        ]}

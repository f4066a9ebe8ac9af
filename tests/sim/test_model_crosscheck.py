"""URDF -> Pinocchio vs URDF -> MuJoCo on third-party robots (example-robot-data)."""

from __future__ import annotations

import importlib.metadata
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest


def _erd_robots() -> Path:
    dist = importlib.metadata.distribution("example-robot-data")
    p = Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))
    if not p.is_dir():  # pragma: no cover
        pytest.skip("example-robot-data robots folder not found")
    return p


def _strip_geometry(text: str) -> str:
    """Keep links, joints, inertials (drop meshes MuJoCo cannot read; dynamics unchanged)."""
    root = ET.fromstring(text)
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    for el in list(root):
        if el.tag not in ("link", "joint"):
            root.remove(el)
    mj = ET.SubElement(root, "mujoco")
    ET.SubElement(mj, "compiler", fusestatic="false", discardvisual="true")
    return ET.tostring(root, encoding="unicode")


ROBOTS = [("panda_description/urdf/panda.urdf", 7), ("ur_description/urdf/ur5_robot.urdf", 6)]


@pytest.mark.parametrize("rel, n_arm", ROBOTS)
def test_pinocchio_and_mujoco_agree_on_third_party_urdf(rel, n_arm):
    text = _strip_geometry((_erd_robots() / rel).read_text())
    pm = pin.buildModelFromXML(text)
    pd = pm.createData()
    m = mujoco.MjModel.from_xml_string(text)
    m.opt.gravity[:] = pm.gravity.linear
    d = mujoco.MjData(m)
    # map pinocchio joints -> mujoco qpos by name (both 1-DOF revolute/prismatic)
    names = [pm.names[i] for i in range(1, pm.njoints)]
    assert m.nq == pm.nq == len(names)
    qadr = np.array([m.jnt_qposadr[m.joint(n).id] for n in names])
    rng = np.random.default_rng(5)
    lo, hi = pm.lowerPositionLimit, pm.upperPositionLimit
    lo = np.where(np.isfinite(lo), lo, -np.pi)
    hi = np.where(np.isfinite(hi), hi, np.pi)
    M = np.zeros((m.nv, m.nv))
    for _ in range(8):
        q = rng.uniform(lo, hi)
        v = rng.normal(0.0, 1.0, pm.nv)
        d.qpos[qadr] = q
        d.qvel[qadr] = v
        mujoco.mj_forward(m, d)
        nle = pin.nonLinearEffects(pm, pd, q, v)
        np.testing.assert_allclose(d.qfrc_bias[qadr], nle, atol=1e-9)
        d.qvel[:] = 0
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(d.qfrc_bias[qadr],
                                   pin.computeGeneralizedGravity(pm, pd, q), atol=1e-9)
        mujoco.mj_fullM(m, d, M)
        Mp = pin.crba(pm, pd, q)
        Mp = np.triu(Mp) + np.triu(Mp, 1).T
        np.testing.assert_allclose(M[np.ix_(qadr, qadr)], Mp, atol=1e-9)

"""Generator of ``wam7w_bh8.urdf`` (kept for provenance; the URDF is the artifact).

Run ``python -m wamctl.models._generate_urdf`` to rewrite the URDF; ``tests/sim/
test_model_urdf.py`` checks the file in the tree equals this generator's output, so the
numbers below are the single place where the description is edited. Sources per number are
in ``README.md`` (tags from ``shared/spec/wam_model.md``).
"""

from __future__ import annotations

import math
from pathlib import Path

from wamctl.models import config as C

URDF_NAME = "wam7w_bh8.urdf"

# D1005 AC-02 inertials in the joint-colocated URDF link frames (wam_model §2.2 = HERB
# config/wam_params.urdf.xacro, tensor rotated into link axes). (mass, com, ixx, iyy, izz,
# ixy, ixz, iyz)
ARM_INERTIALS = [
    (10.76768767, (-0.004434, -0.000665, -0.121890),
     0.134880, 0.090463, 0.113284, -0.000125, 0.002130, -0.000686),
    (3.87493756, (-0.002370, -0.015421, 0.031056),
     0.021410, 0.015589, 0.013779, -0.000025, 0.000272, 0.001819),
    (1.80228141, (0.006741, 0.000033, 0.342492),
     0.059111, 0.059270, 0.003246, 0.000007, 0.002496, 0.000018),
    (2.40016804, (-0.040015, -0.132717, -0.000229),
     0.014917, 0.002945, 0.014829, 0.001506, 0.000017, 0.000021),
    (0.12376019, (0.000089, 0.004358, 0.294888),
     0.0000503, 0.0000627, 0.0000758, 0.0, 0.0, 0.0000036),
    (0.41797364, (-0.000123, -0.024683, -0.017032),
     0.000555, 0.000454, 0.000244, 0.0000007, 0.0000006, 0.000046),
    (0.06864753, (-0.000080, 0.000163, 0.056764),
     0.0000377, 0.0000381, 0.0000741, -0.0000002, 0.0, 0.0),
]
ARM_LINKS = ["wam_link1", "wam_link2", "wam_link3", "wam_link4", "wam_link5", "wam_link6",
             "wam_link7"]
H = math.pi / 2
# Joint origins (wam_model §1.2, HERB j1-j7 without HERB's +pi on J1 and base-mesh offset).
ARM_ORIGINS = [
    ((0, 0, C.J1_HEIGHT), (0, 0, 0)),
    ((0, 0, 0), (-H, 0, 0)),
    ((0, 0, 0), (H, 0, 0)),
    ((0.045, 0, 0.55), (-H, 0, 0)),
    ((-0.045, 0, 0), (H, 0, 0)),
    ((0, 0, 0.30), (-H, 0, 0)),
    ((0, 0, 0), (H, 0, 0)),
]
# Continuous joint torque (wam_model §1.5, DERIVED from WIKI-M stall torque via j2mp) and
# no-load joint speed at 48 V (wam_model §1.4, DERIVED).
ARM_EFFORT = [62.6, 84.2, 50.1, 26.8, 6.9, 6.9, 1.36]
ARM_VELOCITY = [2.39, 3.55, 5.96, 5.57, 19.8, 19.8, 38.1]

# Primitive collision geometry (wam_model §4.6 bounding boxes, simplified).
# (kind, xyz, rpy, size) with size = (x, y, z) for box, (r, length) for cylinder, (r,) sphere
ARM_GEOMS = {
    C.BASE_LINK: [("box", (-0.04, 0, 0.08), (0, 0, 0), (0.36, 0.28, 0.16))],
    "wam_link1": [("cylinder", (0, 0, -0.095), (0, 0, 0), (0.10, 0.17))],
    "wam_link2": [("sphere", (0, 0, 0), (0, 0, 0), (0.09,))],
    "wam_link3": [("cylinder", (0, 0, 0.30), (0, 0, 0), (0.045, 0.40))],
    "wam_link4": [("sphere", (0, 0, 0), (0, 0, 0), (0.06,)),
                  ("cylinder", (-0.045, -0.155, 0), (H, 0, 0), (0.0445, 0.21))],
    "wam_link5": [("cylinder", (0, 0, 0.27), (0, 0, 0), (0.0425, 0.05))],
    "wam_link6": [("sphere", (0, 0, 0), (0, 0, 0), (0.045,))],
    "wam_link7": [("cylinder", (0, 0, 0.024), (0, 0, 0), (0.03, 0.048)),
                  ("cylinder", (0, 0, 0.0545), (0, 0, 0), (0.0445, 0.013))],
}

# BH8-280 (wam_model §4.1, §4.5 HERB bh280_params; frames W, 1, 2, 3 joint-colocated)
PALM_INERTIAL = (0.60858, (5.0019e-5, -0.0044561, 0.037268),
                 6.986e-4, 5.0354e-4, 6.2253e-4, 2.7577e-7, -7.8138e-7, -6.44e-5)
SPREAD_INERTIAL = (0.14109, (0.030616, -7.3219e-5, -0.011201),
                   2.0672e-5, 7.4105e-5, 6.8207e-5, 2.6024e-7, 6.3481e-6, 1.7118e-8)
INNER_INERTIAL = (0.062139, (0.023133, 0.00078642, 0.00052792),
                  4.8162e-6, 4.3317e-5, 4.4441e-5, 5.7981e-7, -7.2483e-7, -2.6653e-9)
OUTER_INERTIAL = (0.04166, (0.02295, 0.0010739, 0.00041752),
                  3.1199e-6, 1.6948e-5, 1.5809e-5, 4.5115e-7, -2.9813e-7, -1.8635e-8)
AW, A1, A2, A3, D3 = 0.025, 0.05, 0.07, 0.05, 0.0095
DW = 0.0754  # HERB j00 z (aalto says 0.076; UNCONFIRMED which is official)
PHI3 = math.radians(42.0)  # Barrett's figure (WIKI-H via aalto layer)
PALM_GEOMS = [("cylinder", (0, 0, 0.04), (0, 0, 0), (0.0445, 0.08)),
              ("box", (0, 0.045, 0.0675), (0, 0, 0), (0.03, 0.04, 0.025))]
SPREAD_GEOMS = [("box", (0.025, 0, -0.0025), (0, 0, 0), (0.074, 0.0246, 0.035))]
INNER_GEOMS = [("box", (0.035, 0.001, 0), (0, 0, 0), (0.085, 0.025, 0.021))]
OUTER_GEOMS = [("box", (0.028, 0.0, 0), (0, 0, 0), (0.056, 0.018, 0.021))]


def _f(x: float) -> str:
    return f"{x:.10g}"


def _v(v) -> str:
    return " ".join(_f(float(x)) for x in v)


def _inertial(spec) -> str:
    m, com, ixx, iyy, izz, ixy, ixz, iyz = spec
    return (f'    <inertial>\n      <origin xyz="{_v(com)}" rpy="0 0 0"/>\n'
            f'      <mass value="{_f(m)}"/>\n'
            f'      <inertia ixx="{_f(ixx)}" ixy="{_f(ixy)}" ixz="{_f(ixz)}" '
            f'iyy="{_f(iyy)}" iyz="{_f(iyz)}" izz="{_f(izz)}"/>\n    </inertial>\n')


def _geoms(geoms) -> str:
    out = []
    for kind, xyz, rpy, size in geoms:
        if kind == "box":
            g = f'<box size="{_v(size)}"/>'
        elif kind == "cylinder":
            g = f'<cylinder radius="{_f(size[0])}" length="{_f(size[1])}"/>'
        else:
            g = f'<sphere radius="{_f(size[0])}"/>'
        out.append(f'    <collision>\n      <origin xyz="{_v(xyz)}" rpy="{_v(rpy)}"/>\n'
                   f'      <geometry>{g}</geometry>\n    </collision>\n')
    return "".join(out)


def _link(name, inertial=None, geoms=()) -> str:
    body = (_inertial(inertial) if inertial else "") + _geoms(geoms)
    if not body:
        return f'  <link name="{name}"/>\n'
    return f'  <link name="{name}">\n{body}  </link>\n'


def _joint(name, kind, parent, child, xyz, rpy, axis=(0, 0, 1), limit=None, mimic=None) -> str:
    s = (f'  <joint name="{name}" type="{kind}">\n    <parent link="{parent}"/>\n'
         f'    <child link="{child}"/>\n    <origin xyz="{_v(xyz)}" rpy="{_v(rpy)}"/>\n')
    if kind != "fixed":
        s += f'    <axis xyz="{_v(axis)}"/>\n'
    if limit is not None:
        lo, hi, eff, vel = limit
        s += (f'    <limit lower="{_f(lo)}" upper="{_f(hi)}" effort="{_f(eff)}" '
              f'velocity="{_f(vel)}"/>\n')
    if mimic is not None:
        s += f'    <mimic joint="{mimic[0]}" multiplier="{_f(mimic[1])}" offset="0"/>\n'
    return s + "  </joint>\n"


def build_urdf() -> str:
    """Return the URDF text of the WAM 7-DOF (wrist) + BH8-280.

    Returns
    -------
    str
    """
    parts = [
        '<?xml version="1.0"?>\n',
        "<!-- Barrett WAM 7-DOF (wam7w) + BarrettHand BH8-280, primitive geometry.\n"
        "     GENERATED by wamctl/models/_generate_urdf.py: edit the generator, not this file.\n"
        "     Dynamics: Barrett D1005 AC-02 (via HERB), kinematics: LB-7 DH. Sources: README.md\n"
        "-->\n",
        '<robot name="wam7w_bh8">\n',
        '  <mujoco>\n    <compiler discardvisual="false" fusestatic="false" '
        'balanceinertia="false" angle="radian"/>\n  </mujoco>\n',
        _link(C.BASE_LINK, (9.97059584, (0.0, 0.0, 0.08), 0.1, 0.1, 0.1, 0, 0, 0),
              ARM_GEOMS[C.BASE_LINK]),
    ]
    parent = C.BASE_LINK
    for i, (jn, ln) in enumerate(zip(C.ARM_JOINT_NAMES, ARM_LINKS, strict=True)):
        xyz, rpy = ARM_ORIGINS[i]
        lo, hi = C.JOINT_LIMITS[i]
        parts.append(_link(ln, ARM_INERTIALS[i], ARM_GEOMS[ln]))
        parts.append(_joint(jn, "revolute", parent, ln, xyz, rpy,
                            limit=(lo, hi, ARM_EFFORT[i], ARM_VELOCITY[i])))
        parent = ln
    parts.append(_link(C.TOOL_FRAME))
    parts.append(_joint("wam_tool_joint", "fixed", "wam_link7", C.TOOL_FRAME,
                        (0, 0, C.FLANGE_OFFSET), (0, 0, 0)))
    # Hand, bolted to the flange (identity mount; the rotation of the hand about J7 on a
    # real robot depends on the mounting -- UNCONFIRMED, see README).
    parts.append(_link(C.PALM_FRAME, PALM_INERTIAL, PALM_GEOMS))
    parts.append(_joint("bhand_mount_joint", "fixed", C.TOOL_FRAME, C.PALM_FRAME,
                        (0, 0, 0), (0, 0, 0)))
    parts.append(_link("bhand_grasp"))
    parts.append(_joint("bhand_grasp_joint", "fixed", C.PALM_FRAME, "bhand_grasp",
                        (0, 0, 0.12), (0, 0, 0)))
    lo_i, hi_i = C.FINGER_INNER_LIMITS
    lo_o, hi_o = C.FINGER_OUTER_LIMITS
    lo_s, hi_s = C.SPREAD_LIMITS
    coupling = C.FINGER_INNER_RATIO / C.FINGER_OUTER_RATIO
    for k in (1, 2, 3):
        f = f"bhand_f{k}"
        if k in (1, 2):
            x = -AW if k == 1 else AW
            axis = (0, 0, -1) if k == 1 else (0, 0, 1)
            parts.append(_link(f"{f}_knuckle", SPREAD_INERTIAL, SPREAD_GEOMS))
            parts.append(_joint(f"{f}_spread_joint", "revolute", C.PALM_FRAME,
                                f"{f}_knuckle", (x, 0, DW), (0, 0, -H), axis=axis,
                                limit=(lo_s, hi_s, 2.0, 2.0),
                                mimic=("bhand_f1_spread_joint", 1.0) if k == 2 else None))
            inner_parent, inner_xyz, inner_rpy = f"{f}_knuckle", (A1, 0, 0), (H, 0, 0)
        else:
            inner_parent, inner_xyz, inner_rpy = C.PALM_FRAME, (0, A1, DW), (H, 0, H)
        parts.append(_link(f"{f}_inner", INNER_INERTIAL, INNER_GEOMS))
        parts.append(_joint(f"{f}_inner_joint", "revolute", inner_parent, f"{f}_inner",
                            inner_xyz, inner_rpy, limit=(lo_i, hi_i, 4.9, 2.45)))
        parts.append(_link(f"{f}_outer", OUTER_INERTIAL, OUTER_GEOMS))
        parts.append(_joint(f"{f}_outer_joint", "revolute", f"{f}_inner", f"{f}_outer",
                            (A2, 0, 0), (0, 0, PHI3), limit=(lo_o, hi_o, 1.6, 3.3),
                            mimic=(f"{f}_inner_joint", coupling)))
        parts.append(_link(f"{f}_tip"))
        parts.append(_joint(f"{f}_tip_joint", "fixed", f"{f}_outer", f"{f}_tip",
                            (A3, D3, 0), (0, 0, 0)))
    parts.append("</robot>\n")
    return "".join(parts)


def main() -> None:
    """Write the URDF next to this module."""
    Path(__file__).with_name(URDF_NAME).write_text(build_urdf())


if __name__ == "__main__":
    main()

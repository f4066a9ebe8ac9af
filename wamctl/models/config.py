"""Mechanical constants of the Barrett WAM and BarrettHand BH8-280 -- the ONE copy.

Both the driver (``wamctl.robot``, ``wamctl.dynamics``) and the emulator (``sim_bus``)
import these numbers; nobody else types them in. Every value carries its source in a
comment; the tags (LB-7, MAN, WIKI-M, WIKI-H, PYH, p3util, HERB, ...) are those of
``shared/spec/wam_model.md`` and ``shared/spec/barrett_protocol.md`` and are explained in
``wamctl/models/README.md``.

Conventions
-----------
* Joint angles in rad, motor angles in motor rad (``counts * 2*pi / CTS``).
* ``motor = J2MP @ q`` (joint rad -> motor rad); joint torque ``tau = J2MP.T @ tau_motor``;
  motor torque ``tau_motor = inv(J2MP).T @ tau`` (barrett_protocol §5.4-5.5).
* All arrays are read-only numpy arrays (``flags.writeable = False``) so that nobody changes
  the shared copy by accident; ``.copy()`` them if you need to modify.
* Finger motor angle ``= FINGER_MOTOR_RATIO * (inner + outer)`` with ``outer`` the distal
  joint angle *relative to the inner link*; before TorqueSwitch breakaway
  ``outer = inner * FINGER_INNER_RATIO / FINGER_OUTER_RATIO = inner / 3`` so the motor
  reads ``125 * inner``. The secondary (breakaway) encoder reads
  ``BREAKAWAY_ENCODER_RATIO * inner`` (motor-encoder rad, i.e. counts*2*pi/CTS).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "ARM_DOF",
    "ARM_JOINT_NAMES",
    "ARM_LINK_MASSES_D1005",
    "ARM_MOTOR_CONTINUOUS_TORQUE",
    "ARM_MOTOR_PEAK_TORQUE",
    "ARM_MOTOR_ROTOR_INERTIA",
    "ARM_MOTOR_VISCOUS",
    "ARM_PUCK_DEFAULTS",
    "ARM_PUCK_IDS",
    "BASE_LINK",
    "BREAKAWAY_ENCODER_RATIO",
    "DH_WAM7W",
    "FINGERTIP_FRAMES",
    "FINGER_CLOSE_COUNTS",
    "FINGER_INNER_JOINTS",
    "FINGER_INNER_LIMITS",
    "FINGER_INNER_RATIO",
    "FINGER_MOTOR_RATIO",
    "FINGER_OUTER_JOINTS",
    "FINGER_OUTER_LIMITS",
    "FINGER_OUTER_RATIO",
    "FLANGE_OFFSET",
    "HAND_JOINT_NAMES",
    "HAND_MOTOR_ROTOR_INERTIA",
    "HAND_MOTOR_TORQUE_CONSTANT",
    "HAND_MOTOR_VISCOUS",
    "HAND_PUCK_DEFAULTS",
    "HAND_PUCK_IDS",
    "HOME_WAM4",
    "HOME_WAM7G",
    "HOME_WAM7W",
    "J1_HEIGHT",
    "J2MP_WAM4",
    "J2MP_WAM7G",
    "J2MP_WAM7W",
    "JOINT_LIMITS",
    "JOINT_LIMITS_WAM4",
    "M2JP_WAM7W",
    "PALM_FRAME",
    "SPREAD_CLOSE_COUNTS",
    "SPREAD_JOINTS",
    "SPREAD_LIMITS",
    "SPREAD_RATIO",
    "TOOL_FRAME",
    "WAM_VARIANTS",
    "armature_from_j2mp",
    "j2mp",
]


def _ro(a) -> np.ndarray:
    arr = np.array(a, dtype=float)
    arr.flags.writeable = False
    return arr


# --------------------------------------------------------------------------------------
# Names (JHU-style, wam_model §5 "use JHU link names"). These are the names in the URDF,
# in MuJoCo (joints) and in Pinocchio (joints/frames).
# --------------------------------------------------------------------------------------
ARM_DOF = 7
ARM_JOINT_NAMES: tuple[str, ...] = (
    "wam_base_yaw_joint",  # J1
    "wam_shoulder_pitch_joint",  # J2
    "wam_shoulder_yaw_joint",  # J3
    "wam_elbow_pitch_joint",  # J4
    "wam_wrist_yaw_joint",  # J5
    "wam_wrist_pitch_joint",  # J6
    "wam_palm_yaw_joint",  # J7
)
BASE_LINK = "wam_base"
#: Tool flange frame (URDF link / Pinocchio frame / MuJoCo body+site): DH frame 7 of LB-7,
#: d7 = 0.0609 m past the J6/J7 wrist centre along the J7 axis. The hand is mounted here.
TOOL_FRAME = "wam_tool"
#: Hand base (palm) frame: coincides with TOOL_FRAME (hand bolted to the flange).
PALM_FRAME = "bhand_palm"
FINGERTIP_FRAMES: tuple[str, ...] = ("bhand_f1_tip", "bhand_f2_tip", "bhand_f3_tip")

#: Hand joints in URDF tree order (8 joints; F3 has no spread joint).
HAND_JOINT_NAMES: tuple[str, ...] = (
    "bhand_f1_spread_joint",
    "bhand_f1_inner_joint",
    "bhand_f1_outer_joint",
    "bhand_f2_spread_joint",
    "bhand_f2_inner_joint",
    "bhand_f2_outer_joint",
    "bhand_f3_inner_joint",
    "bhand_f3_outer_joint",
)
FINGER_INNER_JOINTS: tuple[str, ...] = (
    "bhand_f1_inner_joint", "bhand_f2_inner_joint", "bhand_f3_inner_joint")
FINGER_OUTER_JOINTS: tuple[str, ...] = (
    "bhand_f1_outer_joint", "bhand_f2_outer_joint", "bhand_f3_outer_joint")
#: Spread: F1 is the driven joint, F2 mirrors it (1:1 mimic), both about the palm normal.
SPREAD_JOINTS: tuple[str, ...] = ("bhand_f1_spread_joint", "bhand_f2_spread_joint")

# --------------------------------------------------------------------------------------
# Kinematics (wam_model §1.1 / barrett_protocol §7.3, LB-7 config/wam7w.conf)
# --------------------------------------------------------------------------------------
#: Spong DH rows (a [m], alpha [rad], d [m], theta_offset [rad]) for wam7w; A_i =
#: Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i). Frame 0 is at the J1/J2 intersection.
DH_WAM7W = _ro([
    (0.0, -math.pi / 2, 0.0, 0.0),
    (0.0, +math.pi / 2, 0.0, 0.0),
    (0.045, -math.pi / 2, 0.55, 0.0),
    (-0.045, +math.pi / 2, 0.0, 0.0),
    (0.0, -math.pi / 2, 0.30, 0.0),
    (0.0, +math.pi / 2, 0.0, 0.0),
    (0.0, 0.0, 0.0609, 0.0),  # LB-7 d7 (MAN Table 5 says 0.06)
])
#: J1/J2 intersection above the base mounting plane [m] (JHU, HERB).
J1_HEIGHT = 0.346
#: Flange (TOOL_FRAME) offset past the wrist centre along the J7 axis [m] (LB-7 d7).
FLANGE_OFFSET = 0.0609

# --------------------------------------------------------------------------------------
# Transmissions (LB config/*.conf low_level.j2mp; barrett_protocol §7.2)
# --------------------------------------------------------------------------------------
J2MP_WAM7W = _ro([
    [-42.0, 0, 0, 0, 0, 0, 0],
    [0, 28.25, -16.8155, 0, 0, 0, 0],
    [0, -28.25, -16.8155, 0, 0, 0, 0],
    [0, 0, 0, -18.0, 0, 0, 0],
    [0, 0, 0, 0, 9.7, -9.7, 0],
    [0, 0, 0, 0, 9.7, 9.7, 0],
    [0, 0, 0, 0, 0, 0, -14.93],
])
J2MP_WAM7G = _ro([
    [-42.0, 0, 0, 0, 0, 0, 0],
    [0, 28.25, -16.8155, 0, 0, 0, 0],
    [0, -28.25, -16.8155, 0, 0, 0, 0],
    [0, 0, 0, -18.0, 0, 0, 0],
    [0, 0, 0, 0, 9.7, 0, 0],
    [0, 0, 0, 0, 0, -6.2, 0],
    [0, 0, 0, 0, 0, 0, 10.7],
])
J2MP_WAM4 = _ro(np.asarray(J2MP_WAM7W)[:4, :4])
M2JP_WAM7W = _ro(np.linalg.inv(J2MP_WAM7W))

WAM_VARIANTS = ("wam7w", "wam7g", "wam4")


def j2mp(variant: str = "wam7w") -> np.ndarray:
    """Return the joint-to-motor matrix of a WAM variant.

    Parameters
    ----------
    variant : {"wam7w", "wam7g", "wam4"}

    Returns
    -------
    ndarray, shape (n, n)
        Read-only; n = 7 or 4.

    Raises
    ------
    KeyError
        Unknown variant.
    """
    table = {"wam7w": J2MP_WAM7W, "wam7g": J2MP_WAM7G, "wam4": J2MP_WAM4}
    try:
        return table[variant]
    except KeyError:
        raise KeyError(f"unknown WAM variant {variant!r}; known: {WAM_VARIANTS}") from None


# Home (folded resting) poses, joint rad (LB config/calibration_data/*/zerocal.conf).
HOME_WAM7W = _ro([0.0, -2.0, 0.0, 3.13, 0.0, 0.0, 0.0])
HOME_WAM7G = _ro([0.0, -2.0, 0.0, 3.13, 0.0, 1.57, 0.0])
HOME_WAM4 = _ro([0.0, -2.0, 0.0, 3.13])

#: Joint position limits [rad], rows (lower, upper): MAN Table 6 mechanical stops
#: (= LB autotension.conf stops), except J4 upper = 3.1416 (JHU / SRL value): Barrett's own
#: HOME pose has J4 = 3.13 > 3.1, so the physical stop must lie beyond 3.13.
JOINT_LIMITS = _ro([
    (-2.6, 2.6),
    (-2.0, 2.0),
    (-2.8, 2.8),
    (-0.9, 3.1416),
    (-4.76, 1.24),
    (-1.6, 1.6),
    (-3.0, 3.0),
])
JOINT_LIMITS_WAM4 = _ro(np.asarray(JOINT_LIMITS)[:4])

# --------------------------------------------------------------------------------------
# Motors (WIKI-M "WAM Specifications: Motors"; MAN Table 9), motor side
# --------------------------------------------------------------------------------------
_RPM = 60.0 / (2.0 * math.pi)  # (N·m/rpm) -> (N·m·s/rad)
#: Rotor inertia per arm motor [kg·m²]: M1-M4, M5-M6, M7.
ARM_MOTOR_ROTOR_INERTIA = _ro([9.293e-5] * 4 + [1.472e-5] * 2 + [1.349e-6])
#: Motor viscous friction per arm motor [N·m·s/rad] (WIKI-M, given in N·m/rpm).
ARM_MOTOR_VISCOUS = _ro(np.array([7.549e-5] * 4 + [8.899e-6] * 2 + [1.259e-6]) * _RPM)
#: Max continuous ("stall") motor torque [N·m].
ARM_MOTOR_CONTINUOUS_TORQUE = _ro([1.490] * 4 + [0.356] * 2 + [0.091])
#: Peak motor torque [N·m].
ARM_MOTOR_PEAK_TORQUE = _ro([6.31] * 4 + [1.826] * 2 + [0.613])
HAND_MOTOR_ROTOR_INERTIA = 1.41e-7  # kg·m² (WIKI-M BHand motor)
HAND_MOTOR_VISCOUS = 0.674e-6 * _RPM  # N·m·s/rad (WIKI-M)
HAND_MOTOR_TORQUE_CONSTANT = 0.0177  # N·m/A (WIKI-M)


def armature_from_j2mp(j2mp_matrix: np.ndarray, rotor: np.ndarray) -> np.ndarray:
    """Reflected motor inertia at the joints, ``J2MP.T @ diag(rotor) @ J2MP``.

    Parameters
    ----------
    j2mp_matrix : ndarray, shape (n, n)
    rotor : ndarray, shape (n,)
        Per-motor rotor inertia [kg·m²] (or viscous coefficient).

    Returns
    -------
    ndarray, shape (n, n)
        Joint-side matrix (wam_model §3.5; diagonal for wam7w, off-diagonals cancel).
    """
    m = np.asarray(j2mp_matrix, dtype=float)
    return m.T @ np.diag(np.asarray(rotor, dtype=float)) @ m


# Link masses (D1005 AC-02, the data set used in the URDF; wam_model §2.2), kg.
ARM_LINK_MASSES_D1005 = _ro(
    [10.76768767, 3.87493756, 1.80228141, 2.40016804, 0.12376019, 0.41797364, 0.06864753])

# --------------------------------------------------------------------------------------
# Puck defaults (p3util via barrett_protocol §7.1 and §6.1; per-puck values are read from
# the pucks at run time on hardware -- these are the emulator's factory values)
# --------------------------------------------------------------------------------------
ARM_PUCK_IDS = (1, 2, 3, 4, 5, 6, 7)
HAND_PUCK_IDS = (11, 12, 13, 14)
#: puck id -> {"CTS", "IPNM", "MT", "POLES"} for the wam7w arm pucks.
ARM_PUCK_DEFAULTS: dict[int, dict[str, int]] = {
    pid: {"CTS": 4096, "IPNM": ipnm, "MT": mt, "POLES": poles}
    for pid, ipnm, mt, poles in zip(
        ARM_PUCK_IDS,
        (2700, 2700, 2700, 2700, 6500, 6500, 17474),
        (4860, 4860, 4860, 4320, 3900, 3900, 1600),
        (12, 12, 12, 12, 8, 8, 6),
        strict=True,
    )
}
#: puck id -> defaults for the BH8-280 pucks (11-13 fingers, 14 spread), p3util bh8Defs.
HAND_PUCK_DEFAULTS: dict[int, dict[str, int]] = {
    pid: {
        "CTS": 4096, "IPNM": 20000, "MT": 2200, "POLES": 6,
        "MV": 50 if pid == 14 else 200,
        "CT": 35950 if pid == 14 else 195000,
        "DP": 17975 if pid == 14 else 45000,
        "HOLD": 1 if pid == 14 else 0,
        "TSTOP": 150 if pid == 14 else 50,
    }
    for pid in HAND_PUCK_IDS
}

# --------------------------------------------------------------------------------------
# BarrettHand BH8-280 ratios and ranges (LB-H, WIKI-H, PYH; wam_model §4.2-4.3)
# --------------------------------------------------------------------------------------
FINGER_INNER_RATIO = 125.0  # motor rad per inner-joint rad (LB J2_RATIO)
FINGER_OUTER_RATIO = 375.0  # motor rad per outer-joint rad relative to inner (LB J3_RATIO)
BREAKAWAY_ENCODER_RATIO = 50.0  # secondary encoder rad per inner-joint rad (LB J2_ENCODER_RATIO)
SPREAD_RATIO = 17.5  # motor rad per spread rad (LB SPREAD_RATIO)
#: motor rad per rad of *absolute* outer-link angle (inner + outer_rel):
#: 1 / (1/125 + 1/375) = 93.75 (WIKI-H 16t->30t->worm->50t drivetrain).
FINGER_MOTOR_RATIO = 1.0 / (1.0 / FINGER_INNER_RATIO + 1.0 / FINGER_OUTER_RATIO)
FINGER_INNER_LIMITS = _ro((0.0, math.radians(140.0)))  # PYH BASE_LIMIT, HERB
FINGER_OUTER_LIMITS = _ro((0.0, math.radians(48.0)))  # PYH TIP_LIMIT, relative to inner
SPREAD_LIMITS = _ro((0.0, math.pi))  # PYH SPREAD_LIMIT
FINGER_CLOSE_COUNTS = 195000  # PYH CT
SPREAD_CLOSE_COUNTS = 35950  # PYH CT (spread)

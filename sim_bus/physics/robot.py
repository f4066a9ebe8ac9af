"""Build the MuJoCo robot (WAM + BH8-280) from the shared URDF via ``mujoco.MjSpec``.

The URDF (``wamctl.models.urdf_path()``) carries kinematics, rigid-body inertials, limits,
primitive geometry and the hand's mimic couplings (MuJoCo 4 turns ``<mimic>`` into joint
equalities). What URDF cannot say is added here:

* **motor-side actuators on fixed tendons**: arm tendon i has length ``sum_j J2MP[i, j] q_j``
  = motor angle i, so an actuator of gear 1 on it applies ``J2MP.T @ tau_motor`` at the
  joints (the cable differentials included). Finger tendon k has length
  ``93.75 (inner_k + outer_k)`` = finger motor angle; the spread tendon ``17.5 spread_F1``.
* **armature** = rotor inertia on those tendons (reflected as ``J2MP.T diag(J_rotor) J2MP``,
  wam_model §3.5), motor viscous friction as tendon damping, joint damping/frictionloss
  (:mod:`sim_bus.physics.params`);
* TorqueSwitch support: a (normally inactive) lock equality per inner finger joint; the
  mimic couplings are named ``bhand_f{k}_coupling`` / ``bhand_spread_coupling``;
* sensors: wrist F/T (force, torque) and accelerometer on site ``ft_site`` (when ``ft``),
  fingertip touch sensors on sites ``bhand_f{k}_tip_site``.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco
import numpy as np

from sim_bus.physics import params as P
from wamctl.models import config as C
from wamctl.models import urdf_path

__all__ = ["ARM_ACTUATORS", "HAND_ACTUATORS", "arm_only_urdf", "build_robot_spec"]

ARM_ACTUATORS = tuple(f"wam_motor{i}" for i in range(1, 8))
HAND_ACTUATORS = ("bhand_f1_motor", "bhand_f2_motor", "bhand_f3_motor", "bhand_spread_motor")


def arm_only_urdf(text: str | None = None) -> str:
    """Return the URDF text with every ``bhand_*`` link and joint removed.

    Parameters
    ----------
    text : str, optional
        URDF text; default the shared URDF.

    Returns
    -------
    str
    """
    if text is None:
        text = urdf_path().read_text()
    root = ET.fromstring(text)
    for el in list(root):
        if el.tag in ("link", "joint") and el.get("name", "").startswith("bhand_"):
            root.remove(el)
    return ET.tostring(root, encoding="unicode")


def _set_contact(geom, contype: int, conaffinity: int) -> None:
    geom.contype = contype
    geom.conaffinity = conaffinity


def build_robot_spec(*, hand: bool = True, ft: bool = False,
                     timestep: float = 0.001) -> mujoco.MjSpec:
    """Return an (uncompiled) MjSpec of the robot, base at the world origin.

    Parameters
    ----------
    hand : bool
        Include the BH8-280 (else the bare flange).
    ft : bool
        Add the wrist force/torque + accelerometer sensors (``ft_force``, ``ft_torque``,
        ``ft_accel`` on ``ft_site``). Its mass and thickness are *not* modelled.
    timestep : float
        Physics step [s].

    Returns
    -------
    mujoco.MjSpec
    """
    if hand:
        spec = mujoco.MjSpec.from_file(str(urdf_path()))
    else:
        spec = mujoco.MjSpec.from_string(arm_only_urdf())
    spec.modelname = "wam7w_bh8" if hand else "wam7w"
    opt = spec.option
    opt.timestep = timestep
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    opt.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    opt.iterations = 50
    opt.ls_iterations = 20
    # keep NaN state visible instead of auto-resetting it, so World can raise on divergence
    opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
    spec.compiler.autolimits = True

    for g in spec.geoms:
        _set_contact(g, P.ROBOT_CONTYPE, P.ROBOT_CONAFFINITY)
        g.friction = [1.0, 0.005, 0.0001]
        g.rgba = [0.75, 0.75, 0.78, 1.0] if not g.parent.name.startswith("bhand") else [
            0.3, 0.3, 0.35, 1.0]

    for j in spec.joints:
        # URDF effort -> actuatorfrcrange; our actuators are motor-side (tendons), the
        # motor limits live on the actuators, so do not clamp again at the joints.
        j.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE

    for i, name in enumerate(C.ARM_JOINT_NAMES):
        j = spec.joint(name)
        j.damping = [float(P.ARM_JOINT_DAMPING[i]), 0.0, 0.0]
        j.frictionloss = float(P.ARM_JOINT_FRICTIONLOSS[i])
        j.armature = 0.0  # rotor inertia is on the motor tendons
    j2mp = np.asarray(C.J2MP_WAM7W)
    for i, act_name in enumerate(ARM_ACTUATORS):
        t = spec.add_tendon(name=f"wam_motor{i + 1}_tendon")
        for jj in range(7):
            if j2mp[i, jj] != 0.0:
                t.wrap_joint(C.ARM_JOINT_NAMES[jj], float(j2mp[i, jj]))
        t.armature = float(P.ARM_TENDON_ARMATURE[i])
        t.damping = [float(P.ARM_TENDON_DAMPING[i]), 0.0, 0.0]
        a = spec.add_actuator(name=act_name, target=t.name,
                              trntype=mujoco.mjtTrn.mjTRN_TENDON)
        a.set_to_motor()
        a.gear[0] = 1.0
        lim = float(P.ARM_MOTOR_FORCE_LIMIT[i])
        a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.forcerange = [-lim, lim]

    tool = spec.body(C.TOOL_FRAME)
    tool.add_site(name="tool_site", size=[0.005, 0, 0])
    ft_body = spec.body(C.PALM_FRAME) if hand else tool
    ft_body.add_site(name="ft_site", size=[0.005, 0, 0])
    if ft:
        for kind, sname in ((mujoco.mjtSensor.mjSENS_FORCE, "ft_force"),
                            (mujoco.mjtSensor.mjSENS_TORQUE, "ft_torque"),
                            (mujoco.mjtSensor.mjSENS_ACCELEROMETER, "ft_accel")):
            s = spec.add_sensor(name=sname, type=kind, objtype=mujoco.mjtObj.mjOBJ_SITE,
                                objname="ft_site")
            del s

    if hand:
        _add_hand(spec)
    return spec


def _add_hand(spec: mujoco.MjSpec) -> None:
    # name the mimic equalities the URDF importer created
    for e in spec.equalities:
        if e.name1 == "bhand_f2_spread_joint":
            e.name = "bhand_spread_coupling"
        else:
            k = e.name1.split("_")[1]  # "f1"
            e.name = f"bhand_{k}_coupling"
        e.solref = list(P.COUPLING_SOLREF)
    for name in C.HAND_JOINT_NAMES:
        j = spec.joint(name)
        j.damping = [P.HAND_JOINT_DAMPING, 0.0, 0.0]
        j.solref_limit = list(P.HAND_SOLREF)
        j.solimp_limit = list(P.HAND_SOLIMP)
    for g in spec.geoms:
        if g.parent.name.startswith("bhand"):
            g.solref = list(P.HAND_SOLREF)
            g.solimp = list(P.HAND_SOLIMP)
    ratio = C.FINGER_MOTOR_RATIO
    for k in range(3):
        inner, outer = C.FINGER_INNER_JOINTS[k], C.FINGER_OUTER_JOINTS[k]
        t = spec.add_tendon(name=f"bhand_f{k + 1}_tendon")
        t.wrap_joint(inner, ratio)
        t.wrap_joint(outer, ratio)
        t.armature = P.HAND_TENDON_ARMATURE
        t.damping = [P.HAND_TENDON_DAMPING, 0.0, 0.0]
        t.frictionloss = P.FINGER_MOTOR_FRICTIONLOSS
        t.solref_friction = list(P.WORM_SOLREF_FRICTION)
        t.solimp_friction = list(P.WORM_SOLIMP_FRICTION)
        a = spec.add_actuator(name=HAND_ACTUATORS[k], target=t.name,
                              trntype=mujoco.mjtTrn.mjTRN_TENDON)
        a.set_to_motor()
        a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.forcerange = [-P.HAND_MOTOR_FORCE_LIMIT, P.HAND_MOTOR_FORCE_LIMIT]
        lock = spec.add_equality(type=mujoco.mjtEq.mjEQ_JOINT, name1=inner,
                                 objtype=mujoco.mjtObj.mjOBJ_JOINT)
        lock.name = f"bhand_f{k + 1}_inner_lock"
        lock.active = False
        lock.solref = list(P.COUPLING_SOLREF)
        tip = spec.body(f"bhand_f{k + 1}_tip")
        tip.add_site(name=f"bhand_f{k + 1}_tip_site", size=[0.012, 0, 0])
        spec.add_sensor(name=f"bhand_f{k + 1}_touch", type=mujoco.mjtSensor.mjSENS_TOUCH,
                        objtype=mujoco.mjtObj.mjOBJ_SITE, objname=f"bhand_f{k + 1}_tip_site")
    t = spec.add_tendon(name="bhand_spread_tendon")
    t.wrap_joint(C.SPREAD_JOINTS[0], C.SPREAD_RATIO)
    t.armature = P.HAND_TENDON_ARMATURE
    t.damping = [P.HAND_TENDON_DAMPING, 0.0, 0.0]
    t.frictionloss = P.SPREAD_MOTOR_FRICTIONLOSS
    t.solref_friction = list(P.WORM_SOLREF_FRICTION)
    t.solimp_friction = list(P.WORM_SOLIMP_FRICTION)
    a = spec.add_actuator(name=HAND_ACTUATORS[3], target=t.name,
                          trntype=mujoco.mjtTrn.mjTRN_TENDON)
    a.set_to_motor()
    a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    a.forcerange = [-P.HAND_MOTOR_FORCE_LIMIT, P.HAND_MOTOR_FORCE_LIMIT]

"""Simulator-only parameters: what MuJoCo knows and the driver's Pinocchio model does not.

The driver's model (:class:`wamctl.dynamics.WamDynamics`) is rigid-body only. The world adds
reflected motor inertia, viscous damping and Coulomb friction, *deliberately* so that the
driver meets an imperfect match, as on hardware. Mechanical facts (rotor inertias, ratios)
come from :mod:`wamctl.models.config`; the guesses below are marked UNCONFIRMED in
``wam_model.md`` §6.1 and are chosen inside its suggested ranges.
"""

from __future__ import annotations

import numpy as np

from wamctl.models import config as C

# ---- arm ----------------------------------------------------------------------------------
#: Per-motor rotor inertia [kg·m²] put on each motor tendon (tendon armature), so the joint
#: side sees J2MP.T diag(rotor) J2MP (wam_model §3.5: 0.164, 0.148, 0.053, 0.030, 0.0028,
#: 0.0028, 0.0003 kg·m² on the diagonal).
ARM_TENDON_ARMATURE = np.asarray(C.ARM_MOTOR_ROTOR_INERTIA)
#: Per-motor viscous friction [N·m·s/rad] on each motor tendon (WIKI-M).
ARM_TENDON_DAMPING = np.asarray(C.ARM_MOTOR_VISCOUS)
#: Extra joint-side viscous damping (cable + bearings), ≈ 30 % of the reflected motor
#: viscous term (wam_model §6.1 suggests +20-50 %). UNCONFIRMED.
ARM_JOINT_DAMPING = np.array([0.38, 0.35, 0.12, 0.07, 0.005, 0.005, 0.0008])
#: Joint Coulomb friction [N·m] (wam_model §6.1: J1-J4 0.5-1.5, J5-J7 0.05-0.2). UNCONFIRMED.
ARM_JOINT_FRICTIONLOSS = np.array([0.8, 0.8, 0.5, 0.4, 0.08, 0.08, 0.04])
#: Motor torque saturation of the actuators [N·m] = peak motor torque (WIKI-M). The pucks'
#: MT clamp is the firmware's business.
ARM_MOTOR_FORCE_LIMIT = np.asarray(C.ARM_MOTOR_PEAK_TORQUE)

# ---- hand ---------------------------------------------------------------------------------
HAND_TENDON_ARMATURE = C.HAND_MOTOR_ROTOR_INERTIA
HAND_TENDON_DAMPING = C.HAND_MOTOR_VISCOUS
#: Worm-drive stand-in: motor-side Coulomb friction of each finger [N·m motor] (≈ 0.5 N·m at
#: the inner joint). Makes the finger hard to backdrive. UNCONFIRMED.
FINGER_MOTOR_FRICTIONLOSS = 0.004
#: The BH8-280's worm drives are self-locking: a finger whose motor is not driven (puck IDLE
#: after a CLOSE that stalled on an object, TSTOP; or zero torque) cannot be backdriven and
#: keeps squeezing what it closed on. Modelled by raising that finger tendon's frictionloss
#: to this value [N·m motor, ≈ 4.7 N·m at the inner joint] while |motor torque| <
#: WORM_IDLE_TORQUE; otherwise FINGER_MOTOR_FRICTIONLOSS. Without it an IDLE finger gives
#: way to 0.375 N·m, the grip relaxes to ~4 N per finger and a carried cube slips out.
WORM_HOLD_FRICTIONLOSS = 0.05
WORM_IDLE_TORQUE = 1e-4  # N·m motor
#: Spread motor-side Coulomb friction [N·m motor]. UNCONFIRMED.
SPREAD_MOTOR_FRICTIONLOSS = 0.002
#: Hand motor torque saturation [N·m motor]: about 2.5x the continuous 0.0367 (no peak
#: figure published; the firmware clamps at MT = 2200 mA ≈ 0.039 N·m anyway).
HAND_MOTOR_FORCE_LIMIT = 0.1
#: Joint-side damping on each finger/spread joint [N·m·s/rad] (small, numerical).
HAND_JOINT_DAMPING = 0.005

# ---- TorqueSwitch (wam_model §4.7; no published number -> proposal 1-2 N·m) --------------
#: Breakaway when the drive torque at the inner joint (125 * motor torque) exceeds this
#: while the inner link is stalled for BREAKAWAY_STALL_TIME.
BREAKAWAY_TORQUE = 1.5  # N·m at the inner joint. UNCONFIRMED
BREAKAWAY_STALL_SPEED = 0.05  # rad/s
BREAKAWAY_STALL_TIME = 0.010  # s

# ---- contact bits -------------------------------------------------------------------------
#: Robot geoms: contype 2, conaffinity 1 -> no robot self-collision, collide with objects.
ROBOT_CONTYPE, ROBOT_CONAFFINITY = 2, 1
#: Objects and table: contype 1, conaffinity 3 -> collide with robot and each other.
OBJECT_CONTYPE, OBJECT_CONAFFINITY = 1, 3
#: Fixtures (sockets, ...): collide with the robot only.
FIXTURE_CONTYPE, FIXTURE_CONAFFINITY = 4, 2

#: Equality softness for the finger couplings (timeconst >= 2 dt at 1 ms).
COUPLING_SOLREF = (0.004, 1.0)
#: Stiffer limits/contacts for the light finger links (0.04-0.06 kg driven through a
#: 93.75:1 worm train): timeconst 4 ms (>= 2 dt at 1 ms), high impedance.
HAND_SOLREF = (0.004, 1.0)
HAND_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)
#: Stiff (non-creeping) Coulomb friction for the hand motor tendons: with MuJoCo's default
#: soft friction an unloaded finger creeps ~0.02 rad/s; with these < 0.001 rad/s.
WORM_SOLREF_FRICTION = (0.004, 1.0)
WORM_SOLIMP_FRICTION = (0.99, 0.999, 0.001, 0.5, 2.0)

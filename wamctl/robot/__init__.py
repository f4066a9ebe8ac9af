"""The robot layer: discovery, wake-up, transmissions, the arm's tick I/O, and start-up.

:func:`connect` brings everything up and returns a :class:`Robot`; :class:`LowLevelWam` is
the arm's per-tick device (``update`` / ``command_torques`` / ``safe_stop``), whose replies
pass the checks of :mod:`wamctl.robot.integrity`; the pieces
(:func:`discover`, :func:`wake`, :class:`ArmTransmission`) are usable on their own.
"""

from wamctl.robot.connect import Robot, connect, home_pose, joint_limits
from wamctl.robot.discovery import KNOWN_IDS, Inventory, arm_kind, discover, probe
from wamctl.robot.integrity import IntegrityStats, ReadingIntegrity
from wamctl.robot.low_level import DEFAULT_TICK_TIMEOUT, JointReading, LowLevelWam, StopReport
from wamctl.robot.transmission import ArmTransmission, default_j2mp
from wamctl.robot.wakeup import wake

__all__ = [
    "DEFAULT_TICK_TIMEOUT",
    "KNOWN_IDS",
    "ArmTransmission",
    "IntegrityStats",
    "Inventory",
    "JointReading",
    "LowLevelWam",
    "ReadingIntegrity",
    "Robot",
    "StopReport",
    "arm_kind",
    "connect",
    "default_j2mp",
    "discover",
    "home_pose",
    "joint_limits",
    "probe",
    "wake",
]

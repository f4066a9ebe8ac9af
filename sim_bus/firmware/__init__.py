"""Puck firmware of the emulator: property servers over the shared schema (``wamctl.puck``).

One :class:`~sim_bus.firmware.base.PuckFirmware` per node id, with one data store and
behaviour as read/write callbacks: :class:`~sim_bus.firmware.motor.ArmPuck` (1-7),
:class:`~sim_bus.firmware.safety.SafetyPuck` (10) and its
:class:`~sim_bus.firmware.safety.Pendant`, :class:`~sim_bus.firmware.hand.HandPuck` (11-14),
:class:`~sim_bus.firmware.ft.ForceTorquePuck` (8). The pucks never touch the physics World:
they read and write :class:`~sim_bus.firmware.motor.Plant` snapshots the server keeps.
"""

from sim_bus.firmware.base import Frame, PuckFirmware
from sim_bus.firmware.ft import ForceTorquePuck
from sim_bus.firmware.hand import HandPuck
from sim_bus.firmware.motor import ArmPuck, MotorLoop, MotorPuck, Plant
from sim_bus.firmware.safety import HEARTBEAT_TIMEOUT, Pendant, SafetyPuck

__all__ = [
    "HEARTBEAT_TIMEOUT",
    "ArmPuck",
    "ForceTorquePuck",
    "Frame",
    "HandPuck",
    "MotorLoop",
    "MotorPuck",
    "Pendant",
    "Plant",
    "PuckFirmware",
    "SafetyPuck",
]

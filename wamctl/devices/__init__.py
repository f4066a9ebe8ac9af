"""Devices on the puck bus: property clients for single pucks and the products built of them.

:class:`Puck` (GET/SET/SAVE through the puck's firmware table), :class:`PuckGroup` (one frame
to a CAN group, replies by source), :class:`SafetyModule` (puck 10), :class:`Hand`
(pucks 11-14) and :class:`ForceTorqueSensor` (puck 8). Nothing here knows about the arm's
transmission or the control loop (that is :mod:`wamctl.robot`).
"""

from wamctl.devices.ft import ForceTorqueSensor
from wamctl.devices.group import PuckGroup
from wamctl.devices.hand import F1, F2, F3, GRASP, SPREAD, WHOLE_HAND, Hand
from wamctl.devices.pendant import PendantState, decode_pendant, encode_pendant
from wamctl.devices.puck import DEFAULT_GET_RETRIES, DEFAULT_GET_TIMEOUT, Puck
from wamctl.devices.safety import SafetyLimits, SafetyModule, describe_fault

__all__ = [
    "DEFAULT_GET_RETRIES",
    "DEFAULT_GET_TIMEOUT",
    "F1",
    "F2",
    "F3",
    "GRASP",
    "SPREAD",
    "WHOLE_HAND",
    "ForceTorqueSensor",
    "Hand",
    "PendantState",
    "Puck",
    "PuckGroup",
    "SafetyLimits",
    "SafetyModule",
    "decode_pendant",
    "describe_fault",
    "encode_pendant",
]

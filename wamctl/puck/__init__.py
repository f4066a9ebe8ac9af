"""The puck protocol, pure: ids and groups, the property schema, and the byte codec."""

from wamctl.puck import codec, ids, properties
from wamctl.puck.ids import Group, can_id, split_id
from wamctl.puck.properties import MotorMode, PuckType, Role, SafetyMode, Status, table_for

__all__ = [
    "Group",
    "MotorMode",
    "PuckType",
    "Role",
    "SafetyMode",
    "Status",
    "can_id",
    "codec",
    "ids",
    "properties",
    "split_id",
    "table_for",
]

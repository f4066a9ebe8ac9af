"""Frames and property values in words: puck names, property names, enums and bit fields.

Pure (no I/O). Built on :mod:`wamctl.puck`'s tables (ids, properties, codec) and the PEN
decoder of :mod:`wamctl.devices.pendant`; nothing here is a second copy of a table.

* :func:`puck_name`, :func:`group_name`: ``3`` → ``"J3"``, group 4 → ``"WAM"``.
* :func:`access`: what a property is for a user — ``"ro"`` (identity or a measurement:
  writing it is refused by ``props set``), ``"action"`` (writing does something: MODE, CMD,
  STAT, SAVE, P...), ``"config"`` (a setting: what ``props dump``/``restore`` carry).
* :func:`describe_value`: ``(table, "MODE", 2)`` → ``"TORQUE"``; STAT, ROLE, PEN, safety MODE,
  GRPx decoded.
* :class:`FrameDecoder`: one frame → :class:`FrameInfo` (kind, source, destination, property,
  value, decoded meaning). It keeps the little state the protocol needs: which pucks are
  asleep (monitor table) from the STAT replies it has seen.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from wamctl.errors import ProtocolError, UnsupportedPropertyError
from wamctl.puck import codec
from wamctl.puck.ids import FT_ID, HOST_ID, SAFETY_ID, Group, split_id
from wamctl.puck.properties import (
    FT_TABLE,
    MONITOR_TABLE,
    MOTOR_TABLE,
    SAFETY_TABLE,
    UNIVERSAL_TABLE,
    MotorMode,
    PropertyTable,
    Role,
    RoleOption,
    SafetyMode,
    Status,
)

__all__ = ["FrameDecoder", "FrameInfo", "access", "describe_value", "group_name", "puck_name",
           "table_of_id"]

_PUCK_NAMES = {1: "J1", 2: "J2", 3: "J3", 4: "J4", 5: "J5", 6: "J6", 7: "J7", FT_ID: "F/T",
               SAFETY_ID: "safety", 11: "F1", 12: "F2", 13: "F3", 14: "spread", HOST_ID: "host"}


def puck_name(node: int) -> str:
    """A readable name for node ``node``: ``"J3"``, ``"safety"``, ``"F1"``, ``"puck 20"``."""
    return _PUCK_NAMES.get(node, f"puck {node}")


def group_name(group: int) -> str:
    """``4`` → ``"WAM"``, ``6`` → ``"OTHER"`` (the property-reply group)."""
    try:
        return Group(group).name
    except ValueError:
        return f"group {group}"


def table_of_id(node: int, *, asleep: bool = False) -> PropertyTable:
    """The table a puck with this node id answers, by the usual layout (spec §3)."""
    if asleep and node != SAFETY_ID:
        return MONITOR_TABLE
    if node == SAFETY_ID:
        return SAFETY_TABLE
    if node == FT_ID:
        return FT_TABLE
    if 1 <= node <= 7 or 11 <= node <= 14:
        return MOTOR_TABLE
    return UNIVERSAL_TABLE


# --------------------------------------------------------------------------- access classes

#: Identity and measurements: a write is refused (or ignored by the firmware).
_READ_ONLY = frozenset({
    "VERS", "ROLE", "SN", "ERROR", "TEMP", "PTEMP", "THERM", "VBUS", "IMOTOR", "VLOGIC",
    "ILOGIC", "SG", "ANA0", "ANA1", "DIG0", "DIG1", "MECH", "HALLS", "UPSECS", "PEN", "PWR",
    "SG1", "SG2", "SG3", "SG4", "SG5", "SG6", "FX", "FY", "FZ", "TX", "TY", "TZ", "AX", "AY",
    "AZ", "T1", "T2", "T3", "OV", "EN", "JP",
})
#: Writing does something now (a command, a motion, a state change): never restored.
_ACTIONS = frozenset({
    "STAT", "MODE", "CMD", "SAVE", "LOAD", "DEF", "FIND", "LOCK", "ADDR", "VALUE", "T", "P",
    "V", "E", "M", "FET0", "FET1", "ZERO", "IFAULT", "FT", "A", "ID", "BAUD", "SAFE", "LED",
    "TACT", "TACTID",
})


def access(name: str) -> str:
    """``"ro"``, ``"action"`` or ``"config"`` for property ``name`` (canonical name)."""
    n = name.upper()
    if n in _READ_ONLY:
        return "ro"
    if n in _ACTIONS:
        return "action"
    return "config"


# --------------------------------------------------------------------------- values in words


def _enum_name(enum: Any, value: int) -> str:
    try:
        return enum(value).name
    except ValueError:
        return f"? ({value})"


def _role_words(value: int) -> str:
    base = _enum_name(Role, value & 0x1F)
    opts = [o.name for o in RoleOption if value & o.value]
    return base + (" + " + " + ".join(opts) if opts else "")


def describe_value(table: PropertyTable, name: str, value: int) -> Any:
    """The meaning of ``name = value`` on a puck with ``table``, or ``None`` for a plain number.

    Returns a string for enums (MODE, STAT, ROLE, GRPx) and a dict for PEN.
    """
    n = name.upper()
    if n == "STAT":
        return _enum_name(Status, value)
    if n == "ROLE":
        return _role_words(value)
    if n == "MODE":
        if table is SAFETY_TABLE:
            return _enum_name(SafetyMode, value)
        if table is MOTOR_TABLE:
            return _enum_name(MotorMode, value)
        return None
    if n in ("GRPA", "GRPB", "GRPC"):
        return group_name(value & 0x1F)
    if n == "PEN" and table is SAFETY_TABLE:
        from wamctl.devices.pendant import decode_pendant

        try:
            return decode_pendant(value).as_dict()
        except ProtocolError as exc:
            return {"invalid": str(exc)}
    if n in ("SAVE", "LOAD", "DEF", "FIND"):
        if value == -1:
            return "all properties"
        return table.by_id(value).name if table.has_id(value) else None
    if n == "ZERO" and table is SAFETY_TABLE:
        return "zeroed" if value == 1 else "not zeroed"
    return None


# --------------------------------------------------------------------------- frames


@dataclass
class FrameInfo:
    """One frame, decoded.

    Attributes
    ----------
    kind : str
        ``"get"``, ``"set"``, ``"reply"``, ``"position"``, ``"torques"``, ``"ft"``,
        ``"tactile"``, ``"error"``, ``"remote"``, ``"unknown"`` or ``"invalid"``.
    src, dst : int or None
        Node ids (``dst`` a group number when ``to_group``).
    prop : str or None
    value : int, list or None
    meaning : Any
        Decoded enum / bit field, or a note.
    """

    timestamp: float
    arbitration_id: int
    data: str
    kind: str
    src: int | None = None
    dst: int | None = None
    to_group: bool = False
    prop: str | None = None
    value: Any = None
    meaning: Any = None
    direction: str | None = None
    note: str | None = None

    @property
    def src_name(self) -> str:
        return "?" if self.src is None else puck_name(self.src)

    @property
    def dst_name(self) -> str:
        if self.dst is None:
            return "?"
        return f"group {self.dst} {group_name(self.dst)}" if self.to_group else puck_name(self.dst)

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["id"] = f"{self.arbitration_id:#05x}"
        del d["arbitration_id"]
        d["src_name"] = self.src_name
        d["dst_name"] = self.dst_name
        return {k: v for k, v in d.items() if v is not None}

    def text(self) -> str:
        head = f"{self.timestamp:14.6f}  {self.arbitration_id:03X}  [{len(self.data) // 2}] {self.data:<16}  "
        route = f"{self.src_name:>7} → {self.dst_name:<24} "
        body = self.kind.upper()
        if self.prop is not None:
            body += f" {self.prop}"
        if self.value is not None:
            body += f" = {self.value}"
        if self.meaning is not None:
            m = self.meaning
            if isinstance(m, dict):
                m = " ".join(f"{k}={v}" for k, v in m.items() if k != "raw")
            body += f" ({m})"
        if self.note:
            body += f"  [{self.note}]"
        return head + route + body


@dataclass
class FrameDecoder:
    """Decodes frames one by one (see the module docstring). Never raises on bad bytes.

    Attributes
    ----------
    asleep : set of int
        Pucks last seen answering STAT = RESET (their replies use the monitor table).
    """

    asleep: set[int] = field(default_factory=set)

    def table(self, node: int) -> PropertyTable:
        return table_of_id(node, asleep=node in self.asleep)

    def _group_table(self, group: int) -> PropertyTable:
        if group in (Group.WAM, Group.LOWER_WAM, Group.UPPER_WAM, Group.HAND, Group.WHOLE_BUS):
            return MOTOR_TABLE
        return UNIVERSAL_TABLE

    def decode(self, msg: Any) -> FrameInfo:
        """Decode a ``can.Message`` (or anything with the same attributes)."""
        data = bytes(getattr(msg, "data", b"") or b"")
        ts = float(getattr(msg, "timestamp", 0.0) or 0.0)
        rx = getattr(msg, "is_rx", None)
        info = FrameInfo(ts, int(msg.arbitration_id), data.hex(), "unknown",
                         direction=None if rx is None else ("rx" if rx else "tx"))
        if getattr(msg, "is_error_frame", False):
            info.kind = "error"
            try:
                from wamctl.bus import decode_error_frame

                events = decode_error_frame(msg)
                info.meaning = "; ".join(f"{e.kind.name}: {e.detail}" if getattr(e, "detail", "")
                                         else e.kind.name for e in events) or "error frame"
            except Exception as exc:  # an error frame we cannot classify is still an error frame
                info.meaning = f"undecoded ({exc})"
            return info
        if getattr(msg, "is_remote_frame", False):
            info.kind = "remote"
            return info
        if getattr(msg, "is_extended_id", False) or info.arbitration_id > 0x7FF:
            info.note = "extended id: not the puck protocol"
            return info
        src, dst, to_group = split_id(info.arbitration_id)
        info.src, info.dst, info.to_group = src, dst, to_group
        try:
            if src == HOST_ID:
                self._host(info, data, dst, to_group)
            else:
                self._puck(info, data, src, dst, to_group)
        except (ProtocolError, UnsupportedPropertyError) as exc:
            info.kind = "invalid"
            info.note = str(exc)
        return info

    # host → pucks
    def _host(self, info: FrameInfo, data: bytes, dst: int, to_group: bool) -> None:
        table = self._group_table(dst) if to_group else self.table(dst)
        if not data:
            info.note = "empty frame"
            return
        if to_group and len(data) == 8 and data[0] == codec.TORQUE_HEADER:
            info.kind = "torques"
            info.value = list(codec.unpack_torques(data))
            return
        if len(data) == 1:
            info.kind = "get"
            pid = codec.decode_get(data)
            info.prop = _prop_name(table, pid)
            return
        pid, value = codec.decode_set(data)
        info.kind = "set"
        info.prop = _prop_name(table, pid)
        info.value = value
        info.meaning = _meaning(table, info.prop, value)

    # puck → host (feedback groups)
    def _puck(self, info: FrameInfo, data: bytes, src: int, dst: int, to_group: bool) -> None:
        if not to_group:
            info.note = "puck frame to a node id (pucks send to groups only)"
            return
        if dst in (Group.MOTOR_POSITION, Group.SECONDARY_POSITION) and len(data) in (3, 6):
            info.kind = "position"
            v = codec.decode_position(data)
            info.prop = "P" if dst == Group.MOTOR_POSITION else "JP"
            info.value = list(v) if isinstance(v, tuple) else v
            return
        if src == FT_ID and dst in (Group.FT_FORCE, Group.FT_TORQUE, Group.FT_ACCEL):
            info.kind = "ft"
            fn = {Group.FT_FORCE: codec.decode_ft_force, Group.FT_TORQUE: codec.decode_ft_torque,
                  Group.FT_ACCEL: codec.decode_ft_accel}[Group(dst)]
            info.prop = {Group.FT_FORCE: "force", Group.FT_TORQUE: "torque",
                         Group.FT_ACCEL: "accel"}[Group(dst)]
            info.value = [round(x, 6) for x in fn(data)]
            return
        if dst in (Group.TACT_TOP10, Group.TACT_FULL):
            info.kind = "tactile"
            if dst == Group.TACT_FULL and len(data) == 8:
                seq, cells = codec.decode_tactile_frame(data)
                info.value = list(cells)
                info.meaning = f"sequence {seq}"
            return
        if len(data) in (4, 6) and data[0] & codec.SET_FLAG:
            table = self.table(src)
            pid, value = codec.decode_set(data)
            info.kind = "reply"
            info.prop = _prop_name(table, pid)
            if info.prop == "STAT":
                if value == Status.RESET:
                    self.asleep.add(src)
                else:
                    self.asleep.discard(src)
            info.value = value
            info.meaning = _meaning(table, info.prop, value)
            return
        info.note = f"unexpected {len(data)}-byte frame on group {dst}"


def _prop_name(table: PropertyTable, pid: int) -> str:
    if table.has_id(pid):
        return table.by_id(pid).name
    if UNIVERSAL_TABLE.has_id(pid):
        return UNIVERSAL_TABLE.by_id(pid).name
    return f"#{pid}"


def _meaning(table: PropertyTable, name: str, value: int) -> Any:
    if name.startswith("#"):
        return None
    return describe_value(table, name, value)

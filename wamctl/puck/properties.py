"""The puck property schema: names, ids and widths per puck type and firmware version (spec §3).

One schema serves both sides of the bus: the driver looks up the id to send, the emulator
(``sim_bus.firmware``) builds its property stores from the same tables. There is never a
second copy of these tables.

Property ids depend on the puck type and its firmware version (spec §3.1):

* ``ROLE & 0x1F`` gives the type: SAFETY → Safety; TATER, WRAPTOR, BHAND → Motor;
  FORCE → ForceTorque; anything else → Unknown (only the universal ids 0-7).
* ``STAT = RESET`` overrides the type: a puck in its monitor firmware answers the Monitor table.
* ``VERS`` selects the range inside the type's tables. The F/T sensor always uses its single table.

Only the modern tables are here: Motor VERS ≥ 175, Safety VERS ≥ 61, Monitor, ForceTorque.
Older ranges go into :data:`FIRMWARE_TABLES` as further :class:`FirmwareRange` rows (the
lookup already walks ranges), so adding one is data, not code.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from enum import IntEnum

from wamctl.errors import UnsupportedPropertyError

__all__ = [
    "FIRMWARE_TABLES",
    "FT_TABLE",
    "MONITOR_TABLE",
    "MOTOR_TABLE",
    "SAFETY_TABLE",
    "UNIVERSAL_TABLE",
    "FirmwareRange",
    "MotorMode",
    "Property",
    "PropertyTable",
    "PuckType",
    "Role",
    "RoleOption",
    "SafetyMode",
    "Status",
    "puck_type",
    "table_for",
]


class Role(IntEnum):
    """Product role, ``ROLE & 0x1F`` (spec §4.1)."""

    TATER = 0
    GIMBALS = 1
    SAFETY = 2
    WRAPTOR = 3
    TRIGGER = 4
    BHAND = 5
    FORCE = 6


class RoleOption(IntEnum):
    """Option bits of the ROLE word (spec §4.1)."""

    MAG_ENC_ON_SERIAL = 0x0100
    MAG_ENC_ON_HALL = 0x0200
    MAG_ENC_ON_ENC = 0x0400
    STRAIN = 0x0800
    TACT = 0x1000
    IMU = 0x2000
    OPTICAL_ENC_ON_ENC = 0x4000


class Status(IntEnum):
    """STAT values (spec §4.2)."""

    RESET = 0
    ERR = 1
    READY = 2


class MotorMode(IntEnum):
    """Motor puck MODE values (spec §4.3)."""

    IDLE = 0
    DUTY = 1
    TORQUE = 2
    PID = 3
    VELOCITY = 4
    TRAPEZOIDAL = 5


class SafetyMode(IntEnum):
    """Safety puck MODE values (spec §4.3). Software may only lower it."""

    ESTOP = 0
    IDLE = 1
    ACTIVE = 2


class PuckType(IntEnum):
    """Which property table family a puck answers with."""

    MONITOR = 0
    MOTOR = 1
    SAFETY = 2
    FORCE_TORQUE = 3
    UNKNOWN = 4


@dataclass(frozen=True)
class Property:
    """One puck property.

    Attributes
    ----------
    name : str
        Canonical name (``"P"``, ``"STAT"``).
    id : int
        Property id, 0..127.
    width : int
        16 or 32 bits; a 32-bit property also occupies ``id + 1`` (its upper half).
    synonyms : tuple of str
        Other names libbarrett accepts (``"AP"`` for P, ``"TORQ"`` for T).
    meaning : str
        One line from the spec.
    """

    name: str
    id: int
    width: int = 16
    synonyms: tuple[str, ...] = ()
    meaning: str = ""

    @property
    def get_byte(self) -> int:
        """First data byte of a GET."""
        return self.id

    @property
    def set_byte(self) -> int:
        """First data byte of a SET (and of a standard reply)."""
        return 0x80 | self.id


@dataclass(frozen=True)
class PropertyTable:
    """The properties one kind of puck firmware answers, by name and by id.

    Parameters
    ----------
    name : str
        Table name ("motor>=175", ...), used in error messages.
    properties : iterable of Property
    """

    name: str
    properties: tuple[Property, ...]
    _by_name: dict[str, Property] = field(init=False, repr=False, compare=False)
    _by_id: dict[int, Property] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        by_name: dict[str, Property] = {}
        by_id: dict[int, Property] = {}
        for prop in self.properties:
            if prop.id in by_id:
                raise ValueError(f"{self.name}: id {prop.id} used twice")
            if not 0 <= prop.id <= 0x7F or prop.width not in (16, 32):
                raise ValueError(f"{self.name}: bad property {prop}")
            by_id[prop.id] = prop
            for key in (prop.name, *prop.synonyms):
                if key in by_name:
                    raise ValueError(f"{self.name}: name {key} used twice")
                by_name[key] = prop
        object.__setattr__(self, "_by_name", by_name)
        object.__setattr__(self, "_by_id", by_id)

    def __getitem__(self, name: str) -> Property:
        """Look a property up by name or synonym (case-insensitive)."""
        try:
            return self._by_name[name.upper()]
        except (KeyError, AttributeError):
            raise UnsupportedPropertyError(
                f"pucks with the {self.name} table do not have property {name!r}"
            ) from None

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and name.upper() in self._by_name

    def __iter__(self) -> Iterator[Property]:
        return iter(self.properties)

    def __len__(self) -> int:
        return len(self.properties)

    def by_id(self, prop_id: int) -> Property:
        """Look a property up by id."""
        try:
            return self._by_id[prop_id]
        except KeyError:
            raise UnsupportedPropertyError(
                f"pucks with the {self.name} table have no property with id {prop_id}"
            ) from None

    def has_id(self, prop_id: int) -> bool:
        return prop_id in self._by_id

    def id(self, name: str) -> int:
        """The id of property ``name``."""
        return self[name].id

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.properties)


def _props(rows: Iterable[tuple]) -> tuple[Property, ...]:
    out = []
    for row in rows:
        pid, name, width, *rest = row
        synonyms = rest[0] if rest else ()
        meaning = rest[1] if len(rest) > 1 else ""
        out.append(Property(name, pid, width, tuple(synonyms), meaning))
    return tuple(out)


# Ids 0-7 are the same in every table (spec §3.1).
_UNIVERSAL = [
    (0, "VERS", 16, (), "firmware version (selects the table)"),
    (1, "ROLE", 16, (), "product role in bits 0-4 plus option bits"),
    (2, "SN", 16, (), "serial number"),
    (3, "ID", 16, (), "CAN node id"),
    (4, "ERROR", 16, (), "last error"),
    (5, "STAT", 16, (), "0 RESET, 1 ERR, 2 READY; SET 2 wakes a puck"),
    (6, "ADDR", 16, (), "peek/poke address"),
    (7, "VALUE", 16, (), "peek/poke value"),
]

# Ids 8-41 shared by the main firmwares (motor, safety, F/T); MODE's meaning differs.
_COMMON = [
    (8, "MODE", 16),
    (9, "TEMP", 16),
    (10, "PTEMP", 16),
    (11, "OTEMP", 16),
    (12, "BAUD", 16),
    (13, "LOCK", 16),
    (14, "DIG0", 16),
    (15, "DIG1", 16),
    (16, "FET0", 16, ("B",)),
    (17, "FET1", 16, ("TENSION",)),
    (18, "ANA0", 16),
    (19, "ANA1", 16),
    (20, "THERM", 16),
    (21, "VBUS", 16),
    (22, "IMOTOR", 16),
    (23, "VLOGIC", 16),
    (24, "ILOGIC", 16),
    (25, "SG", 16),
    (26, "GRPA", 16),
    (27, "GRPB", 16),
    (28, "GRPC", 16),
    (29, "CMD", 16),
    (30, "SAVE", 16),
    (31, "LOAD", 16),
    (32, "DEF", 16),
    (33, "FIND", 16),
    *[(34 + i, f"X{i}", 16) for i in range(8)],
]

_MOTOR_ONLY = [
    (42, "T", 16, ("TORQ",), "torque command, puck units"),
    (43, "MT", 16, (), "torque clamp, puck units"),
    (44, "V", 16, (), "velocity, counts/ms"),
    (45, "MV", 16),
    (46, "MCV", 16),
    (47, "MOV", 16),
    (48, "P", 32, ("AP",), "motor encoder position, counts"),
    (50, "DP", 32),
    (52, "E", 32),
    (54, "OT", 32),
    (56, "CT", 32),
    (58, "M", 32),
    (60, "DS", 16),
    (61, "MOFST", 16),
    (62, "IOFST", 16),
    (63, "UPSECS", 16),
    (64, "OD", 16),
    (65, "MDS", 16),
    (66, "MECH", 32),
    (68, "CTS", 32, (), "encoder counts per motor revolution"),
    (70, "PIDX", 16, (), "slot 1-4 taken from a packed-torque frame"),
    (71, "HSG", 16),
    (72, "LSG", 16),
    (73, "IVEL", 16),
    (74, "IOFF", 32),
    (76, "MPE", 16),
    (77, "HOLD", 16),
    (78, "TSTOP", 16),
    (79, "KP", 16),
    (80, "KD", 16),
    (81, "KI", 16),
    (82, "ACCEL", 16),
    (83, "TENST", 16),
    (84, "TENSO", 16),
    (85, "JIDX", 16),
    (86, "IPNM", 16, (), "puck units per motor N·m"),
    (87, "HALLS", 16),
    (88, "HALLH", 32),
    (90, "POLES", 16),
    (91, "IKP", 16),
    (92, "IKI", 16),
    (93, "IKCOR", 16),
    (94, "EN", 32),
    (96, "JP", 32),
    (98, "JOFST", 32),
    (100, "TIE", 16),
    (101, "ECMAX", 16),
    (102, "ECMIN", 16),
    (103, "LFLAGS", 16),
    (104, "LCTC", 16),
    (105, "LCVC", 16),
    (106, "TACT", 16),
    (107, "TACTID", 16),
    (108, "IHIT", 16),
]

_SAFETY_ONLY = [
    (42, "ZERO", 16, (), "1 once the WAM has been zeroed"),
    (43, "PEN", 32, (), "pendant state bit field"),
    (44, "SAFE", 16),
    (45, "VL1", 16, (), "velocity warning, Q4.12 m/s"),
    (46, "VL2", 16, (), "velocity fault, Q4.12 m/s"),
    (47, "TL1", 16, (), "torque warning, puck units"),
    (48, "TL2", 16, (), "torque fault, puck units"),
    (49, "VOLTL1", 16),
    (50, "VOLTL2", 16),
    (51, "VOLTH1", 16),
    (52, "VOLTH2", 16),
    (53, "PWR", 16),
    (54, "MAXPWR", 16),
    (55, "IFAULT", 16, (), "ignore-fault counter"),
    (56, "VNOM", 16),
]

_FT_ONLY = [
    *[(42 + i, f"SG{i + 1}", 16) for i in range(6)],
    (48, "FX", 16),
    (49, "FY", 16),
    (50, "FZ", 16),
    (51, "TX", 16),
    (52, "TY", 16),
    (53, "TZ", 16),
    (54, "FT", 16, (), "GET sends force and torque frames; SET 0 tares"),
    (55, "AX", 16),
    (56, "AY", 16),
    (57, "AZ", 16),
    (58, "GM", 16),
    (59, "OV", 16),
    (60, "LED", 16),
    (61, "T1", 16),
    (62, "T2", 16),
    (63, "T3", 16),
    (64, "A", 16, (), "GET sends the accelerometer frame"),
]

_MONITOR_ONLY = [
    (8, "LOCK", 16),
    (9, "SAVE", 16),
    (10, "LOAD", 16),
]

UNIVERSAL_TABLE = PropertyTable("universal", _props(_UNIVERSAL))
MONITOR_TABLE = PropertyTable("monitor", _props(_UNIVERSAL + _MONITOR_ONLY))
MOTOR_TABLE = PropertyTable("motor VERS>=175", _props(_UNIVERSAL + _COMMON + _MOTOR_ONLY))
SAFETY_TABLE = PropertyTable("safety VERS>=61", _props(_UNIVERSAL + _COMMON + _SAFETY_ONLY))
FT_TABLE = PropertyTable("force-torque", _props(_UNIVERSAL + _COMMON + _FT_ONLY))


@dataclass(frozen=True)
class FirmwareRange:
    """A firmware-version range of one puck type and the table it answers with."""

    puck_type: PuckType
    min_version: int
    max_version: int | None
    table: PropertyTable

    def covers(self, version: int) -> bool:
        return version >= self.min_version and (
            self.max_version is None or version <= self.max_version
        )


#: Every known (type, version range) → table. Older firmware ranges are added here.
FIRMWARE_TABLES: tuple[FirmwareRange, ...] = (
    FirmwareRange(PuckType.MONITOR, 0, None, MONITOR_TABLE),
    FirmwareRange(PuckType.MOTOR, 175, None, MOTOR_TABLE),
    FirmwareRange(PuckType.SAFETY, 61, None, SAFETY_TABLE),
    FirmwareRange(PuckType.FORCE_TORQUE, 0, None, FT_TABLE),
    FirmwareRange(PuckType.UNKNOWN, 0, None, UNIVERSAL_TABLE),
)

_ROLE_TYPES = {
    Role.SAFETY: PuckType.SAFETY,
    Role.TATER: PuckType.MOTOR,
    Role.WRAPTOR: PuckType.MOTOR,
    Role.BHAND: PuckType.MOTOR,
    Role.FORCE: PuckType.FORCE_TORQUE,
}


def puck_type(role: int, status: int) -> PuckType:
    """The table family of a puck from its ROLE and STAT (spec §3.1 steps 2-3).

    Raises
    ------
    UnsupportedPropertyError
        For a STAT other than RESET or READY (libbarrett: "Bad STAT value").
    """
    if status == Status.RESET:
        return PuckType.MONITOR
    if status != Status.READY:
        raise UnsupportedPropertyError(f"bad STAT value {status}: no property table applies")
    return _ROLE_TYPES.get(role & 0x1F, PuckType.UNKNOWN)


def table_for(role: int, status: int, version: int) -> PropertyTable:
    """The property table of a puck with this ROLE, STAT and VERS.

    Parameters
    ----------
    role : int
        The ROLE word (option bits are ignored).
    status : int
        STAT: 0 (RESET) selects the monitor table whatever the role.
    version : int
        VERS; ignored for the F/T sensor (libbarrett always uses its single table).

    Raises
    ------
    UnsupportedPropertyError
        If no known table covers that firmware version (older ranges are not modelled yet).
    """
    kind = puck_type(role, status)
    if kind is PuckType.FORCE_TORQUE:
        version = 0
    for row in FIRMWARE_TABLES:
        if row.puck_type is kind and row.covers(version):
            return row.table
    known = ", ".join(
        f">={r.min_version}" if r.max_version is None else f"{r.min_version}-{r.max_version}"
        for r in FIRMWARE_TABLES
        if r.puck_type is kind
    )
    raise UnsupportedPropertyError(
        f"no property table for {kind.name.lower()} firmware VERS {version} (known: {known})"
    )

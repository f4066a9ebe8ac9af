"""The property server every emulated puck is built on.

One :class:`PuckFirmware` per node id keeps **one** data store (property name → int) and an
emulated EEPROM. Which ids it answers comes from the shared schema,
:func:`wamctl.puck.properties.table_for` applied to its own ROLE, STAT and VERS — the very
tables the driver uses, never a copy. Behaviour is attached as callbacks:

* ``read_callbacks[name]() -> int`` computes a value on GET (MECH, V, SG, ...);
* ``write_callbacks[name](value) -> None`` runs on SET (STAT, MODE, P, CMD, SAVE, ...); a
  property without a write callback simply stores the value.

Frames are not parsed here: the server decodes each host frame once with
:mod:`wamctl.puck.codec` and calls :meth:`PuckFirmware.on_get`, :meth:`on_set` or
:meth:`on_packed_torques` on each addressed puck. A handler returns the reply frames as a list
of ``(arbitration_id, data)`` tuples (usually zero or one); the server sends them.

A puck that is *powered off* (arm pucks in E-stop) or *dropped off the bus* (rebooting after
SET STAT := 2) ignores every frame.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from typing import TYPE_CHECKING

from wamctl.puck import codec
from wamctl.puck.ids import GROUP_FLAG, Group
from wamctl.puck.properties import Property, PropertyTable, Status, table_for

if TYPE_CHECKING:  # pragma: no cover
    from sim_bus.firmware.host import PuckHost

__all__ = ["Frame", "PuckFirmware"]

Frame = tuple[int, bytes]
"""An outgoing frame: ``(arbitration_id, data)``."""

ReadCallback = Callable[[], int]
WriteCallback = Callable[[int], None]

_GROUP_PROPS = ("GRPA", "GRPB", "GRPC")


def _to_width(value: int, width: int) -> int:
    """Wrap ``value`` to a signed register of ``width`` bits (what the puck would store)."""
    if width == 16:
        return ((int(value) + 0x8000) & 0xFFFF) - 0x8000
    return ((int(value) + 0x80000000) & 0xFFFFFFFF) - 0x80000000


class PuckFirmware:
    """A property server for one puck.

    Parameters
    ----------
    node_id : int
        CAN node id, 1..31.
    role : int
        The ROLE word (role in bits 0-4 plus option bits, spec §4.1).
    version : int
        VERS of the main firmware (selects the table when STAT = READY).
    defaults : dict of str to int
        Factory values of the main-firmware properties (also the EEPROM contents at power-up).
    status : int
        STAT at power-up: ``Status.RESET`` (monitor firmware) or ``Status.READY``.
    server : PuckHost or None
        The owning server, seen through :class:`~sim_bus.firmware.host.PuckHost` (clocks,
        randomness, event log, invalidations, the encoder fault). ``None`` for unit tests
        of a single puck.

    Attributes
    ----------
    values : dict of str to int
        The one data store, keyed by canonical property name.
    eeprom : dict of str to int
        Saved values (SAVE writes them, LOAD reads them back).
    stats : collections.Counter
        ``gets``, ``sets``, ``unknown`` (ids not in the current table), ``ignored`` (frames
        while off the bus).
    """

    #: Name of the feedback group used for ordinary replies.
    REPLY_GROUP = Group.OTHER

    def __init__(
        self,
        node_id: int,
        *,
        role: int,
        version: int,
        defaults: dict[str, int],
        status: int = Status.RESET,
        server: PuckHost | None = None,
    ):
        self.id = node_id
        self.server = server
        self.role = role
        self.version = version
        self.factory = dict(defaults)
        self.factory.update(ROLE=role, VERS=version, ID=node_id)
        self.factory.setdefault("SN", 1000 + node_id)
        self.values: dict[str, int] = {}
        self.eeprom: dict[str, int] = {}
        self.read_callbacks: dict[str, ReadCallback] = {}
        self.write_callbacks: dict[str, WriteCallback] = {
            "STAT": self._write_stat,
            "SAVE": self._write_save,
            "LOAD": self._write_load,
            "DEF": self._write_def,
            "GRPA": lambda v: self._store("GRPA", v),
            "GRPB": lambda v: self._store("GRPB", v),
            "GRPC": lambda v: self._store("GRPC", v),
            "ROLE": self._write_readonly,
            "VERS": self._write_readonly,
        }
        self.stats: Counter[str] = Counter()
        self.powered = True
        self._offline_until = 0.0
        self._reply_base = GROUP_FLAG | (node_id << 5)
        self.table: PropertyTable
        self._by_id: dict[int, Property] = {}
        self.power_on(status)

    # ------------------------------------------------------------------ power and tables

    def power_on(self, status: int = Status.RESET) -> None:
        """(Re)boot: RAM from EEPROM, STAT = ``status``. Subclasses reset their state too."""
        self.powered = True
        self._offline_until = 0.0
        if not self.eeprom:
            self.eeprom = dict(self.factory)
        self.values = dict(self.factory)
        self.values.update(self.eeprom)
        self.values["STAT"] = int(status)
        self._select_table()

    def power_off(self) -> None:
        """Lose power: the puck falls silent until :meth:`power_on`."""
        self.powered = False

    def _select_table(self) -> None:
        self.table = table_for(self.role, self.values["STAT"], self.version)
        self._by_id = {p.id: p for p in self.table}

    @property
    def status(self) -> int:
        """Current STAT."""
        return self.values["STAT"]

    @property
    def ready(self) -> bool:
        """Powered, on the bus and running the main firmware."""
        return self.online and self.values["STAT"] == Status.READY

    @property
    def online(self) -> bool:
        """Powered and not rebooting (answers frames)."""
        if not self.powered:
            return False
        if self._offline_until:
            if self._delay_now() < self._offline_until:
                return False
            self._finish_wake()
        return True

    @property
    def groups(self) -> tuple[int, int, int]:
        """The three groups this puck listens to (GRPA, GRPB, GRPC)."""
        v = self.values
        return (v.get("GRPA", 0) & 0x1F, v.get("GRPB", 0) & 0x1F, v.get("GRPC", 0) & 0x1F)

    # ------------------------------------------------------------------ wake (STAT := 2)

    def _delay_now(self) -> float:
        """Now on the host's delay clock (``PuckHost.delay_clock``; wall time without a host)."""
        return self.server.delay_clock() if self.server is not None else time.monotonic()

    def _write_stat(self, value: int) -> None:
        if value == Status.READY and self.values["STAT"] == Status.RESET:
            delay = self.server.wake_delay if self.server is not None else 0.0
            if delay > 0:
                self._offline_until = self._delay_now() + delay
            else:
                self._finish_wake()
        elif value == Status.RESET and self.values["STAT"] == Status.READY:
            # back to the monitor (a reset): reboot in STAT 0
            self.power_on(Status.RESET)
            self.on_reboot()
        # other values: ignored (STAT is not a plain register)

    def _finish_wake(self) -> None:
        self._offline_until = 0.0
        self.values["STAT"] = Status.READY
        self.values["MODE"] = 0
        self._select_table()
        self.on_wake()

    def on_wake(self) -> None:
        """Hook: the main firmware has just started (STAT READY, MODE IDLE)."""

    def on_reboot(self) -> None:
        """Hook: the puck has rebooted into the monitor."""

    # ------------------------------------------------------------------ EEPROM

    def _write_save(self, value: int) -> None:
        if value == -1:
            self.eeprom.update({k: v for k, v in self.values.items() if k != "STAT"})
            return
        prop = self._by_id.get(value)
        if prop is not None and prop.name in self.values:
            self.eeprom[prop.name] = self.values[prop.name]

    def _write_load(self, value: int) -> None:
        names = list(self.eeprom) if value == -1 else []
        prop = self._by_id.get(value)
        if prop is not None:
            names = [prop.name]
        for name in names:
            if name in self.eeprom and name != "STAT":
                self._store(name, self.eeprom[name])

    def _write_def(self, value: int) -> None:
        names = [n for n in self.factory if n != "STAT"] if value == -1 else []
        prop = self._by_id.get(value)
        if prop is not None:
            names = [prop.name]
        for name in names:
            self._store(name, self.factory.get(name, 0))

    def _store(self, name: str, value: int) -> None:
        self.values[name] = value
        if name in _GROUP_PROPS and self.server is not None:
            self.server.invalidate_routes()

    def _write_readonly(self, value: int) -> None:
        """ROLE and VERS are fixed by the firmware in this emulator (writes are ignored)."""

    # ------------------------------------------------------------------ frame handlers

    def reply(self, prop: Property, value: int) -> Frame:
        """A standard reply frame on group 6 for ``prop`` = ``value``."""
        return self._reply_base | self.REPLY_GROUP, codec.encode_reply(
            prop.id, value, width=prop.width
        )

    def read(self, name: str) -> int:
        """Current value of property ``name`` (through its read callback if any)."""
        cb = self.read_callbacks.get(name)
        if cb is not None:
            return cb()
        return self.values.get(name, 0)

    def on_get(self, prop_id: int) -> list[Frame]:
        """Handle a GET of ``prop_id``; return the reply frames."""
        prop = self._by_id.get(prop_id)
        if prop is None:
            self.stats["unknown"] += 1
            return []
        self.stats["gets"] += 1
        return [self.reply(prop, self.read(prop.name))]

    def on_set(self, prop_id: int, value: int) -> list[Frame]:
        """Handle a SET (never acknowledged, spec §2.2); return any frames it causes."""
        prop = self._by_id.get(prop_id)
        if prop is None:
            self.stats["unknown"] += 1
            return []
        self.stats["sets"] += 1
        value = _to_width(value, prop.width)
        cb = self.write_callbacks.get(prop.name)
        if cb is None:
            self.values[prop.name] = value
        else:
            cb(value)
        return []

    def on_packed_torques(self, group: int, values: tuple[int, int, int, int]) -> None:
        """Handle a packed torque frame addressed to one of this puck's groups."""

    def overhear(self, src: int, group: int, data: bytes) -> None:
        """A frame another puck sent to a group this puck belongs to (the safety puck listens)."""

    def control(self, t: float, dt: float) -> None:
        """Called before every physics step while :attr:`needs_control` is true."""

    needs_control = False

    def __repr__(self) -> str:
        state = "off" if not self.powered else Status(self.values["STAT"]).name
        return f"<{type(self).__name__} {self.id} {state}>"

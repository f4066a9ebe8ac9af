"""One puck as a property client: GET, SET and SAVE through the puck's own property table.

A puck's property ids depend on its type and firmware (spec §3.1), so every lookup goes
through :func:`wamctl.puck.properties.table_for` with the ROLE, STAT and VERS this object
last read. After a wake (STAT RESET → READY) call :meth:`Puck.refresh`: it re-reads VERS and
STAT with the universal ids and switches to the main-firmware table.

Three verbs, kept apart on purpose ("set" is not "saved"):

* :meth:`Puck.get` reads a value (the reply comes on group 6; P comes packed on group 3).
* :meth:`Puck.set` writes a value into the puck's RAM. Pucks do not acknowledge a SET; with
  ``blocking=True`` the SET is followed by a GET STAT whose reply proves the puck processed
  its receive queue (libbarrett's "blocking" set, spec §2.2).
* :meth:`Puck.save` writes SAVE := property id, which stores the RAM value in EEPROM.

Every timeout is in seconds and every retry count is explicit in the signature.
"""

from __future__ import annotations

from collections.abc import Callable

import can

from wamctl.bus import Dispatcher
from wamctl.errors import ProtocolError, PuckTimeoutError
from wamctl.puck import codec
from wamctl.puck.ids import Group
from wamctl.puck.properties import (
    UNIVERSAL_TABLE,
    Property,
    PropertyTable,
    PuckType,
    Role,
    Status,
    puck_type,
    table_for,
)

__all__ = ["DEFAULT_GET_RETRIES", "DEFAULT_GET_TIMEOUT", "Puck", "reply_matcher"]

#: Seconds one GET attempt waits for its reply (libbarrett waits up to 1 s; pucks answer in ~1 ms).
DEFAULT_GET_TIMEOUT = 0.05
#: Extra attempts after the first GET times out.
DEFAULT_GET_RETRIES = 2

_VERS, _ROLE, _STAT = 0, 1, 5  # universal ids, the same in every table (spec §3.1)
_INT16 = (-(1 << 15), (1 << 16) - 1)
_INT32 = (-(1 << 31), (1 << 32) - 1)
_matchers: dict[int, Callable[[can.Message], bool]] = {}


def reply_matcher(prop_id: int) -> Callable[[can.Message], bool]:
    """A dispatcher ``match`` that takes only standard replies for property ``prop_id``.

    Cached per id, so hot paths do not build a closure per call.
    """
    fn = _matchers.get(prop_id)
    if fn is None:
        first = codec.SET_FLAG | prop_id

        def fn(msg: can.Message, _first: int = first) -> bool:
            data = msg.data
            return len(data) >= 1 and data[0] == _first

        _matchers[prop_id] = fn
    return fn


class Puck:
    """A property client for one puck.

    Parameters
    ----------
    dispatcher : Dispatcher
        The bus's receive dispatcher (shared by every device).
    node_id : int
        CAN node id, 1..31.
    role, status, version : int, optional
        ROLE word, STAT and VERS when already known (discovery reads them). While any is
        unknown, only the universal properties (ids 0-7) can be used; call :meth:`refresh`.

    Attributes
    ----------
    id : int
    role, status, version : int or None
    """

    def __init__(
        self,
        dispatcher: Dispatcher,
        node_id: int,
        *,
        role: int | None = None,
        status: int | None = None,
        version: int | None = None,
    ):
        if not isinstance(node_id, int) or not 1 <= node_id <= 31:
            raise ProtocolError(f"puck node id must be in 1..31, got {node_id!r}")
        self.dispatcher = dispatcher
        self.id = node_id
        self.role = role
        self.status = status
        self.version = version
        self._reply_key = (node_id, int(Group.OTHER))
        self._position_key = (node_id, int(Group.MOTOR_POSITION))
        self._table: PropertyTable | None = None

    # ------------------------------------------------------------------ identity

    @property
    def table(self) -> PropertyTable:
        """The property table for the last ROLE/STAT/VERS read (universal ids while unknown)."""
        if self._table is None:
            if self.role is None or self.status is None or self.version is None:
                return UNIVERSAL_TABLE
            self._table = table_for(self.role, self.status, self.version)
        return self._table

    @property
    def type(self) -> PuckType | None:
        """Table family (MONITOR while asleep), or None while ROLE/STAT are unknown."""
        if self.role is None or self.status is None:
            return None
        return puck_type(self.role, self.status)

    @property
    def role_name(self) -> str:
        """``"TATER"``, ``"SAFETY"``, ``"BHAND"``, ... from ``ROLE & 0x1F`` (``"?"`` if unknown)."""
        if self.role is None:
            return "?"
        try:
            return Role(self.role & 0x1F).name
        except ValueError:
            return f"ROLE{self.role & 0x1F}"

    @property
    def status_name(self) -> str:
        if self.status is None:
            return "?"
        try:
            return Status(self.status).name
        except ValueError:
            return f"STAT{self.status}"

    @property
    def awake(self) -> bool:
        return self.status == Status.READY

    def has(self, name: str) -> bool:
        """Whether this puck's current table has property ``name``."""
        return name in self.table

    def prop(self, name: str) -> Property:
        """Look ``name`` up in the current table (raises UnsupportedPropertyError)."""
        return self.table[name]

    def refresh(self, *, role: bool = False, timeout: float = DEFAULT_GET_TIMEOUT,
                retries: int = DEFAULT_GET_RETRIES) -> PropertyTable:
        """Re-read VERS and STAT (and ROLE with ``role=True``) and switch property tables.

        Returns
        -------
        PropertyTable
            The table now in use.
        """
        if role or self.role is None:
            self.role = self.get_id(_ROLE, "ROLE", 16, timeout, retries)
        self.version = self.get_id(_VERS, "VERS", 16, timeout, retries)
        self.status = self.get_id(_STAT, "STAT", 16, timeout, retries)
        self._table = None
        return self.table

    # ------------------------------------------------------------------ GET

    def get(self, name: str, timeout: float = DEFAULT_GET_TIMEOUT,
            retries: int = DEFAULT_GET_RETRIES) -> int:
        """Read property ``name``.

        Parameters
        ----------
        name : str
            Name or synonym in this puck's table (case-insensitive).
        timeout : float
            Seconds each attempt waits for the reply.
        retries : int
            Further attempts after a timeout.

        Returns
        -------
        int
            The value, sign-extended (16-bit properties from DLC 4, 32-bit from DLC 6).
            ``P`` on a motor puck comes packed on group 3 and is the 22-bit motor count.

        Raises
        ------
        UnsupportedPropertyError
            If the table has no such property.
        PuckTimeoutError
            If no attempt got a reply.
        ProtocolError
            If the reply breaks the protocol.
        """
        p = self.table[name]
        if p.id == codec.PROP_P and self.type is PuckType.MOTOR:
            return self._get_position(timeout, retries)
        return self.get_id(p.id, p.name, p.width, timeout, retries)

    def get_id(self, prop_id: int, name: str = "?", width: int = 16,
               timeout: float = DEFAULT_GET_TIMEOUT, retries: int = DEFAULT_GET_RETRIES) -> int:
        """GET by raw property id (universal ids during discovery and wake); see :meth:`get`."""
        msg = codec.make_get(self.id, prop_id)
        key = self._reply_key
        match = reply_matcher(prop_id)
        for _attempt in range(max(0, int(retries)) + 1):
            try:
                frames = self.dispatcher.request(msg, [key], timeout, match=match)
            except PuckTimeoutError:
                continue
            return codec.decode_reply(bytes(frames[key].data), prop_id)
        raise PuckTimeoutError(
            f"puck {self.id} did not answer GET {name} (id {prop_id}) "
            f"in {retries + 1} attempt(s) of {timeout * 1e3:.0f} ms",
            puck=self.id,
            prop=name,
        )

    def _get_position(self, timeout: float, retries: int) -> int:
        msg = codec.make_get(self.id, codec.PROP_P)
        key = self._position_key
        for _attempt in range(max(0, int(retries)) + 1):
            try:
                frames = self.dispatcher.request(msg, [key], timeout)
            except PuckTimeoutError:
                continue
            value = codec.decode_position(bytes(frames[key].data))
            return value[0] if isinstance(value, tuple) else value
        raise PuckTimeoutError(
            f"puck {self.id} did not answer GET P in {retries + 1} attempt(s) "
            f"of {timeout * 1e3:.0f} ms",
            puck=self.id,
            prop="P",
        )

    # ------------------------------------------------------------------ SET / SAVE

    def set(self, name: str, value: int, *, blocking: bool = False,
            timeout: float = DEFAULT_GET_TIMEOUT, retries: int = DEFAULT_GET_RETRIES) -> None:
        """Write property ``name`` into the puck's RAM (not saved: see :meth:`save`).

        Sent as libbarrett sends it: 6 bytes, 32-bit little-endian value (spec §2.2).

        Parameters
        ----------
        name : str
        value : int
            Must fit the property's width (16-bit: -32768..65535).
        blocking : bool
            Follow the SET with a GET STAT and wait for its reply (the puck has then
            processed the SET). ``timeout``/``retries`` apply to that GET.

        Raises
        ------
        UnsupportedPropertyError, ProtocolError, PuckTimeoutError
        """
        p = self.table[name]
        self.dispatcher.send(self.make_set(p, value))
        if blocking:
            self.sync(timeout=timeout, retries=retries)

    def make_set(self, prop: Property | str, value: int) -> can.Message:
        """The SET frame for ``prop := value``, after checking the value fits the width."""
        p = self.table[prop] if isinstance(prop, str) else prop
        if isinstance(value, bool) or not isinstance(value, int):
            try:
                if float(value) != int(value):
                    raise ProtocolError(f"SET {p.name}: value must be an integer, got {value!r}")
                value = int(value)
            except (TypeError, ValueError, OverflowError):
                raise ProtocolError(f"SET {p.name}: value must be an integer, got {value!r}") from None
        low, high = _INT16 if p.width == 16 else _INT32
        if not low <= value <= high:
            raise ProtocolError(
                f"SET {p.name} on puck {self.id}: {value} does not fit the {p.width}-bit property"
            )
        return codec.make_set(self.id, p.id, value)

    def sync(self, *, timeout: float = DEFAULT_GET_TIMEOUT, retries: int = DEFAULT_GET_RETRIES) -> int:
        """GET STAT and wait: proves every earlier frame to this puck was processed.

        Returns the STAT value (and stores it).
        """
        self.status = self.get_id(_STAT, "STAT", 16, timeout, retries)
        return self.status

    def save(self, name: str, *, blocking: bool = True, timeout: float = DEFAULT_GET_TIMEOUT,
             retries: int = DEFAULT_GET_RETRIES) -> None:
        """Store the current RAM value of ``name`` in EEPROM (SET SAVE := property id).

        ``SAVE`` itself has different ids in the monitor and main tables; both come from the
        current table.
        """
        p = self.table[name]
        self.set("SAVE", p.id, blocking=blocking, timeout=timeout, retries=retries)

    def save_all(self, *, blocking: bool = True, timeout: float = DEFAULT_GET_TIMEOUT) -> None:
        """SET SAVE := -1: store every property in EEPROM."""
        self.set("SAVE", -1, blocking=blocking, timeout=timeout)

    def __repr__(self) -> str:
        return (
            f"Puck(id={self.id}, role={self.role_name}, status={self.status_name}, "
            f"version={self.version})"
        )

"""``wamctl props``: read, write and save puck properties.

::

    wamctl props get  ID NAME [NAME ...]     read (names from the puck's own firmware table)
    wamctl props set  ID NAME VALUE          write to RAM (not saved), then read back
    wamctl props save ID NAME                store the RAM value in EEPROM (SAVE := property id)
    wamctl props list ID                     the property names this puck's table has

Set and save are separate verbs on purpose: a set is lost at power-off, a save is not.
A puck still in its monitor firmware (STAT RESET) answers only a few properties; ``--wake``
wakes it first. JSON: ``{"id": 1, "role": "TATER", "status": "READY", "version": 175,
"values": {"CTS": 4096}}`` (``set`` adds ``"written"``, ``save`` adds ``"saved"``).
"""

from __future__ import annotations

import argparse

from wamctl.cli.common import add_bus_arguments, bus_session, emit
from wamctl.cli.discover import add_wake_argument, wake_settle
from wamctl.devices.puck import Puck
from wamctl.errors import ConfigurationError, PuckTimeoutError
from wamctl.robot.wakeup import wake

__all__ = ["register", "run"]


def _int(text: str) -> int:
    return int(text, 0)


def register(subparsers) -> None:
    p = subparsers.add_parser("props", help="get, set or save puck properties", description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    verbs = p.add_subparsers(dest="verb", metavar="VERB", required=True)
    g = verbs.add_parser("get", help="read properties")
    g.add_argument("id", type=int)
    g.add_argument("names", nargs="+", metavar="NAME")
    s = verbs.add_parser("set", help="write a property to RAM (not saved)")
    s.add_argument("id", type=int)
    s.add_argument("name")
    s.add_argument("value", type=_int, help="integer (0x.. accepted)")
    v = verbs.add_parser("save", help="store a property in EEPROM")
    v.add_argument("id", type=int)
    v.add_argument("name")
    li = verbs.add_parser("list", help="list the property names of the puck's table")
    li.add_argument("id", type=int)
    for sp in (g, s, v, li):
        sp.add_argument("--wake", action="store_true", help="wake the puck first if it is asleep")
        sp.add_argument("--timeout", type=float, default=0.05, metavar="S", help="seconds per reply")
        add_wake_argument(sp)
        add_bus_arguments(sp)
        sp.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if not 1 <= args.id <= 31:
        raise ConfigurationError(f"puck id must be 1..31, got {args.id}")
    with bus_session(args) as session:
        puck = Puck(session.dispatcher, args.id)
        try:
            puck.refresh(role=True, timeout=args.timeout)
        except PuckTimeoutError:
            raise PuckTimeoutError(f"puck {args.id} does not answer (is it on the bus?)",
                                   puck=args.id) from None
        if args.wake and not puck.awake:
            wake([puck], settle=wake_settle(args, session))
        payload: dict = {"id": puck.id, "role": puck.role_name, "status": puck.status_name,
                         "version": puck.version, "table": puck.table.name}
        if args.verb == "list":
            payload["names"] = list(puck.table.names)
            text = f"puck {puck.id} ({puck.table.name}): " + " ".join(puck.table.names)
        elif args.verb == "get":
            payload["values"] = {n.upper(): puck.get(n, timeout=args.timeout) for n in args.names}
            text = "\n".join(f"{k} = {v}" for k, v in payload["values"].items())
        elif args.verb == "set":
            name = puck.prop(args.name).name
            puck.set(name, args.value, blocking=True, timeout=args.timeout)
            readback = puck.get(name, timeout=args.timeout)
            payload["written"] = {name: args.value}
            payload["values"] = {name: readback}
            text = f"{name} := {args.value} (read back {readback}; not saved: use 'props save')"
        else:  # save
            name = puck.prop(args.name).name
            value = puck.get(name, timeout=args.timeout)
            puck.save(name, timeout=args.timeout)
            payload["saved"] = {name: value}
            payload["values"] = {name: value}
            text = f"{name} = {value} saved to EEPROM on puck {puck.id}"
        emit(args, payload, text)
    return 0

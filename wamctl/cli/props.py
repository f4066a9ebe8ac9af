"""``wamctl props``: read, write, save, dump and restore puck properties.

::

    wamctl props get  ID NAME [NAME ...]     read (names from the puck's own firmware table)
    wamctl props set  ID NAME VALUE          write to RAM (not saved), then read back
    wamctl props save ID NAME                store the RAM value in EEPROM (SAVE := property id)
    wamctl props list ID                     the property names this puck's table has
    wamctl props dump ID -o FILE.toml        every setting (writable, not a command) to a file
    wamctl props restore FILE.toml [--apply] write a dump back (dry run without --apply)

Set and save are separate verbs on purpose: a set is lost at power-off, a save is not.
``set`` refuses read-only properties (identity and measurements: VERS, ROLE, SN, TEMP, SG,
PEN, ...), reads the value back and warns (exit 1) when it differs. ``dump`` writes only
settings — not commands or state that a write would act on (MODE, CMD, STAT, P, T, SAVE,
ZERO, BAUD, ID, ...) — and ``restore`` accepts only those, checks each against the puck's
table and width before anything is sent, shows old → new, and with ``--apply`` writes the
ones that differ, reads each back and reports any that did not take (exit 1).

A puck still in its monitor firmware (STAT RESET) answers only a few properties; ``--wake``
wakes it first. JSON: ``{"id": 1, "role": "TATER", "status": "READY", "version": 175,
"values": {"CTS": 4096}}`` (``set`` adds ``"written"``, ``save`` adds ``"saved"``; ``restore``
gives ``"changes": [{"name", "old", "new", "read_back"}]`` and ``"applied"``).
"""

from __future__ import annotations

import argparse
import datetime
import os
import sys
import tempfile

from wamctl.cli import common as C
from wamctl.cli.discover import add_wake_argument, wake_settle
from wamctl.devices.describe import access, describe_value, puck_name
from wamctl.devices.puck import Puck
from wamctl.errors import ConfigurationError, PuckTimeoutError, UnsupportedPropertyError
from wamctl.robot.wakeup import wake

__all__ = ["read_dump", "register", "run", "write_dump"]

_VALUE = C.int_in(-(1 << 31), (1 << 32) - 1, name="value")
_WIDTH_RANGE = {16: (-(1 << 15), (1 << 16) - 1), 32: (-(1 << 31), (1 << 32) - 1)}
DUMP_FORMAT = 1


def register(subparsers) -> None:
    p = subparsers.add_parser("props", help="get, set, save, dump or restore puck properties",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    verbs = p.add_subparsers(dest="verb", metavar="VERB", required=True)
    g = verbs.add_parser("get", help="read properties")
    g.add_argument("id", type=C.puck_id)
    g.add_argument("names", nargs="+", metavar="NAME")
    s = verbs.add_parser("set", help="write a property to RAM (not saved), then read it back")
    s.add_argument("id", type=C.puck_id)
    s.add_argument("name")
    s.add_argument("value", type=_VALUE, help="integer (0x.. accepted)")
    v = verbs.add_parser("save", help="store a property in EEPROM")
    v.add_argument("id", type=C.puck_id)
    v.add_argument("name")
    li = verbs.add_parser("list", help="list the property names of the puck's table")
    li.add_argument("id", type=C.puck_id)
    d = verbs.add_parser("dump", help="write every setting of a puck to a TOML file")
    d.add_argument("id", type=C.puck_id)
    d.add_argument("-o", "--output", required=True, metavar="FILE.toml")
    r = verbs.add_parser("restore", help="write a dump back to its puck (dry run unless --apply)")
    r.add_argument("file", metavar="FILE.toml")
    r.add_argument("--apply", action="store_true", help="write (default: show what would change)")
    r.add_argument("--puck", dest="id", type=C.puck_id, default=None,
                   help="restore to this node instead of the one in the file")
    for sp in (g, s, v, li, d, r):
        sp.add_argument("--wake", action="store_true", help="wake the puck first if it is asleep")
        sp.add_argument("--timeout", type=C.float_in(0, 10, low_open=True, name="timeout"),
                        default=0.05, metavar="S", help="seconds per reply")
        add_wake_argument(sp)
        C.add_bus_arguments(sp)
        sp.set_defaults(func=run)


# --------------------------------------------------------------------------- dump files


def write_dump(path: str, header: dict, values: dict[str, int]) -> None:
    """Write a dump atomically (a temporary file in the same directory, then rename)."""
    lines = [f"# wamctl props dump of puck {header['id']} ({puck_name(header['id'])}), "
             f"{header['written']}", f"format = {DUMP_FORMAT}", "", "[puck]"]
    for k in ("id", "role", "role_word", "version", "table"):
        v = header[k]
        lines.append(f"{k} = {v}" if isinstance(v, int) else f'{k} = "{v}"')
    lines += ["", "[values]"]
    lines += [f"{k} = {v}" for k, v in values.items()]
    directory = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".props-", suffix=".toml", dir=directory)
    try:
        with os.fdopen(fd, "w") as f:
            f.write("\n".join(lines) + "\n")
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def read_dump(path: str) -> tuple[dict, dict[str, int]]:
    """``(header, values)`` of a dump; ``ConfigurationError`` naming the file and the field."""
    import tomllib

    C.check_readable(path, what="props file")
    try:
        with open(path, "rb") as f:
            doc = tomllib.load(f)
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigurationError(f"props file {path!r} is not valid TOML: {exc}") from None
    fmt = doc.get("format")
    if fmt != DUMP_FORMAT:
        raise ConfigurationError(f"props file {path!r}: field 'format' must be {DUMP_FORMAT}, got {fmt!r}")
    puck = doc.get("puck")
    values = doc.get("values")
    if not isinstance(puck, dict):
        raise ConfigurationError(f"props file {path!r}: table [puck] is missing")
    if not isinstance(values, dict):
        raise ConfigurationError(f"props file {path!r}: table [values] is missing")
    pid = puck.get("id")
    if not isinstance(pid, int) or isinstance(pid, bool) or not 1 <= pid <= 31:
        raise ConfigurationError(f"props file {path!r}: field 'puck.id' must be 1..31, got {pid!r}")
    for k in ("table", "role"):
        if not isinstance(puck.get(k), str):
            raise ConfigurationError(f"props file {path!r}: field 'puck.{k}' must be a string")
    for name, v in values.items():
        if not isinstance(v, int) or isinstance(v, bool):
            raise ConfigurationError(f"props file {path!r}: field 'values.{name}' must be an integer, "
                                     f"got {v!r}")
    return puck, {k.upper(): v for k, v in values.items()}


# --------------------------------------------------------------------------- run


def _open_puck(args, session, pid: int) -> Puck:
    puck = Puck(session.dispatcher, pid)
    try:
        puck.refresh(role=True, timeout=args.timeout)
    except PuckTimeoutError:
        raise PuckTimeoutError(f"puck {pid} does not answer (is it on the bus?)", puck=pid) from None
    if args.wake and not puck.awake:
        wake([puck], settle=wake_settle(args, session))
    return puck


def _check_width(puck: Puck, name: str, value: int, what: str) -> None:
    p = puck.prop(name)
    lo, hi = _WIDTH_RANGE[p.width]
    if not lo <= value <= hi:
        raise ConfigurationError(f"{what}: {value} does not fit the {p.width}-bit property {p.name}")


def run(args: argparse.Namespace) -> int:
    dump_header = dump_values = None
    if args.verb == "dump":
        C.check_writable(args.output, what="props file")
    if args.verb == "restore":
        dump_header, dump_values = read_dump(args.file)
        if args.id is None:
            args.id = dump_header["id"]
    code = C.EXIT_OK
    with C.bus_session(args) as session:
        puck = _open_puck(args, session, args.id)
        payload: dict = {"id": puck.id, "role": puck.role_name, "status": puck.status_name,
                         "version": puck.version, "table": puck.table.name}
        if args.verb == "list":
            payload["names"] = list(puck.table.names)
            payload["access"] = {n: access(n) for n in puck.table.names}
            text = f"puck {puck.id} ({puck.table.name}): " + " ".join(puck.table.names)
        elif args.verb == "get":
            payload["values"] = {}
            rows = []
            for n in args.names:
                name = puck.prop(n).name
                value = puck.get(name, timeout=args.timeout)
                payload["values"][name] = value
                meaning = describe_value(puck.table, name, value)
                rows.append(f"{name} = {value}" + (f" ({meaning})" if meaning is not None else ""))
            text = "\n".join(rows)
        elif args.verb == "set":
            name = puck.prop(args.name).name
            kind = access(name)
            if kind == "ro":
                raise ConfigurationError(
                    f"{name} is read-only on puck {puck.id} (identity or a measurement); not written")
            _check_width(puck, name, args.value, f"props set {name}")
            puck.set(name, args.value, blocking=True, timeout=args.timeout)
            try:
                readback = puck.get(name, timeout=args.timeout)
            except PuckTimeoutError:
                if kind != "action":
                    raise
                readback = None  # e.g. STAT := 2: the puck is rebooting
            payload["written"] = {name: args.value}
            payload["values"] = {name: readback}
            same = readback is not None and (readback == args.value or
                                             readback & 0xFFFF == args.value & 0xFFFF and
                                             puck.prop(name).width == 16)
            payload["read_back_matches"] = same
            text = f"{name} := {args.value} (read back {readback}; not saved: use 'props save')"
            if not same:
                note = ("it is a command, so the puck may change it" if kind == "action"
                        else "the puck did not keep the value")
                sys.stderr.write(f"wamctl props: warning: {name} read back {readback}, "
                                 f"not {args.value}: {note}\n")
                if kind != "action":
                    code = C.EXIT_FAILURE
        elif args.verb == "save":
            name = puck.prop(args.name).name
            value = puck.get(name, timeout=args.timeout)
            puck.save(name, timeout=args.timeout)
            payload["saved"] = {name: value}
            payload["values"] = {name: value}
            text = f"{name} = {value} saved to EEPROM on puck {puck.id}"
        elif args.verb == "dump":
            names = [p.name for p in puck.table if access(p.name) == "config"]
            values = {}
            with C.progress(args, total=len(names), desc=f"puck {puck.id}") as bar:
                for n in names:
                    values[n] = puck.get(n, timeout=args.timeout)
                    bar.update(1)
            header = {"id": puck.id, "role": puck.role_name, "role_word": puck.role or 0,
                      "version": puck.version, "table": puck.table.name,
                      "written": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}
            write_dump(args.output, header, values)
            payload.update(values=values, file=args.output)
            text = f"{len(values)} settings of puck {puck.id} ({puck.table.name}) written to {args.output}"
        else:  # restore
            code, text = _restore(args, puck, dump_header, dump_values, payload)
        C.emit(args, payload, text)
    return code


def _restore(args, puck: Puck, header: dict, values: dict[str, int], payload: dict) -> tuple[int, str]:
    where = f"props file {args.file!r}"
    if header["table"] != puck.table.name:
        raise ConfigurationError(
            f"{where} is for the {header['table']!r} table; puck {puck.id} now answers "
            f"{puck.table.name!r} (asleep? use --wake)")
    for name, v in values.items():  # everything is checked before anything is sent
        if name not in puck.table:
            raise UnsupportedPropertyError(f"{where}: field 'values.{name}': puck {puck.id} has no such property")
        canonical = puck.prop(name).name
        if access(canonical) != "config":
            raise ConfigurationError(f"{where}: field 'values.{name}' is not a setting "
                                     f"({access(canonical)}); restore writes settings only")
        _check_width(puck, canonical, v, f"{where}: field 'values.{name}'")
    changes = []
    for name, new in values.items():
        canonical = puck.prop(name).name
        old = puck.get(canonical, timeout=args.timeout)
        if old != new:
            changes.append({"name": canonical, "old": old, "new": new, "read_back": None})
    failed = []
    if args.apply:
        with C.progress(args, total=len(changes), desc="restore") as bar:
            for ch in changes:
                puck.set(ch["name"], ch["new"], blocking=True, timeout=args.timeout)
                ch["read_back"] = puck.get(ch["name"], timeout=args.timeout)
                if ch["read_back"] != ch["new"]:
                    failed.append(ch["name"])
                bar.update(1)
    payload.update(changes=changes, applied=bool(args.apply), failed=failed, file=args.file,
                   unchanged=len(values) - len(changes))
    rows = [f"  {c['name']}: {c['old']} → {c['new']}"
            + (f" (read back {c['read_back']})" if args.apply else "") for c in changes]
    head = (f"restored {len(changes)} of {len(values)} settings to puck {puck.id} (RAM only: "
            f"'props save' stores them)" if args.apply else
            f"dry run: {len(changes)} of {len(values)} settings of puck {puck.id} differ "
            f"(--apply writes them)")
    if failed:
        head += f"; NOT taken: {', '.join(failed)}"
    return (C.EXIT_FAILURE if failed else C.EXIT_OK), "\n".join([head, *rows])

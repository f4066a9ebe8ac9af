"""``wamctl teach``: record demonstrations by moving the gravity-compensated arm by hand.

The arm is woken (discovery, wake-up, zeroing if needed) and floats in gravity compensation
under the fixed-rate loop; the hand is initialised (HI) first unless ``--no-hand-init``. You
move the arm and mark each movement-primitive switch:

* from the terminal: single keys (listed on screen) with a live status line — demonstration,
  active MP, seconds, samples;
* from the control socket (``--socket PATH``): one JSON object per line, one JSON reply line::

      {"cmd": "start"}  {"cmd": "mark", "mp": "NAME"}  {"cmd": "hand", "action": "close"}
      {"cmd": "stop"}   {"cmd": "status"}              {"cmd": "quit"}

Every ``start`` opens a new MCAP file ``DIR/demo_<k>.mcap`` (existing files are never
overwritten); ``stop`` closes it and replies its path. ``quit``, Ctrl-C, SIGTERM or a fault
close the open file and leave the arm IDLE. With ``--sim`` the simulated WAM floats the same
way (nobody pushes it unless a script does, e.g. ``wamctl demo``).
"""

from __future__ import annotations

import argparse

from wamctl.cli import common as C
from wamctl.cli.arm_session import (
    add_loop_arguments,
    add_tracker_argument,
    bring_up,
    check_loop_arguments,
    check_socket_path,
    end_of_command,
    make_tracker,
)
from wamctl.cli.common import add_bus_arguments, bus_session, emit
from wamctl.cli.discover import add_wake_argument

__all__ = ["register", "run"]


def register(subparsers) -> None:
    p = subparsers.add_parser("teach", help="record demonstrations in gravity compensation",
                              description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--library", required=True, metavar="LIB.toml",
                   help="the MP library (TOML) whose MPs you mark")
    p.add_argument("--out", required=True, metavar="DIR", help="where the MCAP files go")
    p.add_argument("--socket", default=None, metavar="PATH", help="serve a control socket")
    p.add_argument("--prefix", default="demo", help="file name prefix (default demo)")
    p.add_argument("--no-keys", action="store_true", help="do not read keys from the terminal")
    add_tracker_argument(p)
    add_loop_arguments(p)
    add_wake_argument(p)
    add_bus_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from wamctl.mp_library import load_library
    from wamctl.session.hand_init import HandInitMode
    from wamctl.session.modes import ModeSwitch
    from wamctl.session.runner import Session
    from wamctl.teach.keys import KeyReader, StatusLine, key_command, key_help
    from wamctl.teach.mode import TeachMode

    # everything a person can get wrong is checked before the arm is touched
    period = check_loop_arguments(args)
    library = load_library(args.library)
    from pathlib import Path

    out_dir = Path(args.out)
    C.check_writable(out_dir, what="--out", directory=True)  # tried, not guessed
    if args.socket is not None:
        check_socket_path(args.socket)

    with bus_session(args) as bus:
        ctx = bring_up(args, bus, period)
        meta = {**ctx.metadata, "library_file": str(args.library)}
        status: StatusLine | None = None
        use_keys = not args.no_keys and not args.json and KeyReader.available()

        def on_event(kind: str, detail: dict) -> None:
            if status is not None and kind in ("start", "stop"):
                status.say(f"{kind}: {detail.get('file')}")

        tracker = make_tracker(args, bus)
        teach = TeachMode(ctx.dynamics, library, out_dir, hand=ctx.hand,
                          dispatcher=bus.dispatcher, metadata=meta, on_event=on_event,
                          tracker=tracker, writer_factory=_writer_factory(ctx.lockstep))
        switch = ModeSwitch(teach)
        if ctx.hand is not None and not args.no_hand_init:
            switch.mode = HandInitMode(ctx.dynamics, ctx.hand, switch, teach)
        session = Session(ctx.wam, switch, ctx.clock, period=period, socket_path=args.socket,
                          activate_timeout=args.activate_timeout)
        keys = None
        if use_keys:
            names = library.names

            def on_key(k: str) -> None:
                if k == "?":
                    status.say(key_help(names))
                    return
                cmd = key_command(k, names)
                if cmd is not None:
                    reply = session.command(cmd)
                    if not reply.get("ok"):
                        status.say(f"refused: {reply.get('error')}")

            def line() -> str:
                st = teach.status()
                rec = (f"REC demo {st['demonstration']}" if st["recording"] else "not recording")
                return (f"[{switch.mode.name}] {rec} | MP {st['mp'] or '-'} | "
                        f"{st['seconds']:.1f} s | {st['samples']} samples")

            status = StatusLine(line).start()
            status.say(key_help(names))
            keys = KeyReader(on_key).start()
        try:
            summary = session.run()
        finally:
            if keys is not None:
                keys.stop()
            if status is not None:
                status.stop()
        stopped = end_of_command(ctx)
    files = [str(p) for p in teach.files]
    payload = {"files": files, "demonstrations": len(files), "ticks": summary.get("ticks"),
               "late_ticks": summary.get("late_ticks"),
               "missed_replies": summary.get("missed_replies"),
               "interrupted": summary.get("interrupted"), "arm": "idle", "arm_stop": stopped}
    text = (f"{len(files)} demonstration(s) recorded" + "".join(f"\n  {f}" for f in files)
            + f"\n{stopped}")
    emit(args, payload, text)
    return 130 if summary.get("interrupted") else 0


def _writer_factory(lockstep: bool):
    """The recorder: in lockstep the loop may run faster than the writer process, so a full
    ring waits for it (simulated time waits too) instead of dropping records."""
    import functools

    from wamctl.record import RecordingWriter

    return functools.partial(RecordingWriter, when_full="wait") if lockstep else RecordingWriter

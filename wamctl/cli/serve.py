"""``wamctl serve``: one daemon that keeps the arm awake and switches teach ↔ play.

    wamctl serve --socket /run/wamctl/wamctl.sock [bus arguments]

The arm is woken once and held. Over the control socket (one JSON object per line)::

    {"cmd": "teach", "library": "LIB.toml", "out": "DIR"}   teach mode (gravity compensation)
    {"cmd": "play", "skill": "SKILL.npz", "autostart": true} play mode
    {"cmd": "hold"}                                          hold the current pose
    {"cmd": "status"}   {"cmd": "quit"}

and every other command goes to the active mode (teach: start, mark, hand, stop; play: start,
pause, resume, stop). A mode switch happens between two ticks — never a tick without torques,
never a re-wake; the mode being left closes its files first. ``quit``, SIGTERM or a fault
leave every puck IDLE. A systemd unit is in ``udev/wamctl.service``.
"""

from __future__ import annotations

import argparse
import threading
from pathlib import Path
from typing import Any

from wamctl.cli.arm_session import (
    add_loop_arguments,
    bring_up,
    check_loop_arguments,
    check_socket_path,
    end_of_command,
)
from wamctl.cli.common import add_bus_arguments, bus_session, emit
from wamctl.cli.discover import add_wake_argument
from wamctl.errors import WamError

__all__ = ["Daemon", "register", "run"]


def register(subparsers) -> None:
    p = subparsers.add_parser("serve", help="daemon: keep the arm awake, switch teach/play",
                              description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--socket", required=True, metavar="PATH", help="the control socket")
    add_loop_arguments(p)
    add_wake_argument(p)
    add_bus_arguments(p)
    p.set_defaults(func=run)


class Daemon:
    """The serve command's request handler: builds modes and swaps them on the switch."""

    def __init__(self, ctx: Any, switch: Any, dispatcher: Any) -> None:
        self.ctx = ctx
        self.switch = switch
        self.dispatcher = dispatcher
        self.session: Any = None
        self._lock = threading.Lock()
        self.history: list[str] = []

    def handle(self, cmd: dict[str, Any]) -> dict[str, Any]:
        from wamctl.session.modes import HoldMode, refuse

        name = cmd.get("cmd")
        if name in ("teach", "play", "hold"):
            if self.switch.pending is not None:
                return refuse("a mode switch is in progress; try again")
            if getattr(self.switch.mode, "recording", False):
                return refuse("a demonstration is being recorded: stop it first")
        try:
            if name == "teach":
                return self._teach(cmd)
            if name == "play":
                return self._play(cmd)
        except WamError as exc:
            return refuse(str(exc))
        if name == "hold":
            return self._swap(HoldMode(self.ctx.dynamics))
        if name == "quit":
            self.session.quit()
            return {"ok": True}
        if name == "status":
            st = self.switch.mode.status()
            st.pop("ok", None)
            return {"ok": True, **st, "modes": list(self.history)}
        return self.switch.mode.command(cmd)

    def _swap(self, mode: Any) -> dict[str, Any]:
        with self._lock:
            self.switch.request(mode)
            self.history.append(mode.name)
        return {"ok": True, "mode": mode.name}

    def _teach(self, cmd: dict[str, Any]) -> dict[str, Any]:
        from wamctl.mp_library import load_library
        from wamctl.session.modes import refuse
        from wamctl.teach.mode import TeachMode

        if not isinstance(cmd.get("library"), str) or not isinstance(cmd.get("out"), str):
            return refuse('teach needs "library" (a TOML path) and "out" (a directory)')
        lib = load_library(cmd["library"])
        from wamctl.cli.teach import _writer_factory

        mode = TeachMode(self.ctx.dynamics, lib, Path(cmd["out"]), hand=self.ctx.hand,
                         dispatcher=self.dispatcher,
                         metadata={**self.ctx.metadata, "library_file": cmd["library"]},
                         writer_factory=_writer_factory(self.ctx.lockstep))
        return self._swap(mode)

    def _play(self, cmd: dict[str, Any]) -> dict[str, Any]:
        from wamctl.playback.mode import PlayMode
        from wamctl.playback.train import load_trained_skill
        from wamctl.session.modes import refuse

        if not isinstance(cmd.get("skill"), str):
            return refuse('play needs "skill" (a skill file path)')
        if not Path(cmd["skill"]).is_file():
            return refuse(f"skill file {cmd['skill']!r} not found")
        skill, lib = load_trained_skill(cmd["skill"])
        mode = PlayMode(skill, self.ctx.dynamics, library=lib, hand=self.ctx.hand,
                        autostart=bool(cmd.get("autostart", False)))
        return self._swap(mode)


def run(args: argparse.Namespace) -> int:
    from wamctl.session.hand_init import HandInitMode
    from wamctl.session.modes import HoldMode, ModeSwitch
    from wamctl.session.runner import Session

    period = check_loop_arguments(args)
    check_socket_path(args.socket)
    with bus_session(args) as bus:
        ctx = bring_up(args, bus, period)
        hold = HoldMode(ctx.dynamics)
        switch = ModeSwitch(hold)
        if ctx.hand is not None and not args.no_hand_init:
            switch.mode = HandInitMode(ctx.dynamics, ctx.hand, switch, hold)
        daemon = Daemon(ctx, switch, bus.dispatcher)
        session = Session(ctx.wam, switch, ctx.clock, period=period, handler=daemon.handle,
                          socket_path=args.socket, activate_timeout=args.activate_timeout)
        daemon.session = session
        summary = session.run()
        stopped = end_of_command(ctx)
    emit(args, {"modes": daemon.history, "ticks": summary.get("ticks"),
                "interrupted": summary.get("interrupted"), "arm": "idle", "arm_stop": stopped},
         f"served {summary.get('ticks')} ticks; modes {daemon.history}\n{stopped}")
    return 130 if summary.get("interrupted") else 0

"""``wamctl play``: run a learned skill on the arm, in the fixed-rate control thread.

    wamctl play SKILL.npz [--socket PATH] [--wait-start] [bus arguments]

The arm is woken, moved in joint space to where the demonstrations began (``--here``: not),
and the skill starts at once (or on ``{"cmd": "start"}`` with
``--wait-start``) and each MP moves the spaces its library entry owns — tool position and
orientation by an attractor, the hand command on activation, constant force terms. It ends
when the skill's last MP has been active ``--final-hold`` seconds (or after ``--seconds``),
then the arm goes IDLE. Control socket: ``start``, ``pause`` (hold), ``resume``, ``stop``,
``status`` (active MP, switches, tick statistics), ``quit``. With ``--stay`` the command
keeps holding after the skill is done until ``quit`` (for scripted sessions).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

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
from wamctl.errors import ConfigurationError

__all__ = ["register", "run"]


def register(subparsers) -> None:
    p = subparsers.add_parser("play", help="run a learned skill", description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("skill", metavar="SKILL.npz")
    p.add_argument("--socket", default=None, metavar="PATH", help="serve a control socket")
    p.add_argument("--wait-start", action="store_true", help="hold until {\"cmd\": \"start\"}")
    p.add_argument("--seconds", type=float, default=120.0, metavar="S",
                   help="stop the skill after S control seconds (default 120)")
    p.add_argument("--final-hold", type=float, default=2.0, metavar="S",
                   help="seconds on the last MP before the skill is done (default 2)")
    p.add_argument("--stay", action="store_true", help="keep holding after the skill is done")
    p.add_argument("--here", action="store_true",
                   help="start from where the arm is (default: first move, in joint space, to "
                        "where the demonstrations began)")
    add_tracker_argument(p)
    add_loop_arguments(p)
    add_wake_argument(p)
    add_bus_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from wamctl.playback.mode import PlayMode
    from wamctl.playback.train import load_trained_skill, start_pose
    from wamctl.session.hand_init import HandInitMode
    from wamctl.session.modes import ModeSwitch
    from wamctl.session.runner import Session

    period = check_loop_arguments(args)
    for name in ("seconds", "final_hold"):
        v = getattr(args, name)
        if not math.isfinite(v) or v <= 0:
            raise ConfigurationError(f"--{name.replace('_', '-')} must be a positive number")
    if not Path(args.skill).is_file():
        raise ConfigurationError(f"skill file {args.skill!r} not found")
    skill, library = load_trained_skill(args.skill)
    if args.socket is not None:
        check_socket_path(args.socket)
    with bus_session(args) as bus:
        ctx = bring_up(args, bus, period)
        holder: dict = {}
        tracker = make_tracker(args, bus)
        play = PlayMode(skill, ctx.dynamics, library=library, hand=ctx.hand, tracker=tracker,
                        autostart=not args.wait_start, final_hold=args.final_hold,
                        quit_when_done=not args.stay, max_seconds=args.seconds,
                        stats=lambda: _stats(holder))
        switch = ModeSwitch(play)
        first = play
        start = None if args.here else start_pose(skill)
        if start is not None:
            from wamctl.dynamics.ik import tool_ik
            from wamctl.playback.mode import JointMoveMode

            q_start = tool_ik(ctx.dynamics, start[0], start[1])
            first = JointMoveMode(ctx.dynamics, switch, play, q_start, hand=ctx.hand,
                                  hand_action="open" if ctx.hand is not None else None)
            switch.mode = first
        if ctx.hand is not None and not args.no_hand_init:
            switch.mode = HandInitMode(ctx.dynamics, ctx.hand, switch, first)
        session = Session(ctx.wam, switch, ctx.clock, period=period, socket_path=args.socket,
                          activate_timeout=args.activate_timeout)
        holder["runner"] = session.runner
        summary = session.run()
        stopped = end_of_command(ctx)
    st = play.status()
    payload = {"skill": str(args.skill), "done": st["done"], "sequence": st["sequence"],
               "switches": [{"t_s": round(s.t, 3), "mp": str(s.label),
                             "tool_position": [round(v, 4) for v in s.tool_position]}
                            for s in play.block.switches],
               "ticks": summary.get("ticks"), "late_ticks": summary.get("late_ticks"),
               "missed_replies": summary.get("missed_replies"),
               "interrupted": summary.get("interrupted"), "arm": "idle", "arm_stop": stopped}
    text = (f"skill {'done' if st['done'] else 'not finished'}: "
            f"{' → '.join(st['sequence']) or '(no MP ran)'}\n{stopped}")
    emit(args, payload, text)
    return 130 if summary.get("interrupted") else 0


def _stats(holder: dict) -> dict:
    r = holder.get("runner")
    if r is None:
        return {}
    s = r.stats.summary()
    return {k: s.get(k) for k in ("ticks", "late_ticks", "missed_replies")}

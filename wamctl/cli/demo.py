"""``wamctl demo``: the whole stack, end to end, on the simulated WAM.

Simulated WAM + BarrettHand (MuJoCo, ``pick_place`` scene) on the other side of the CAN
protocol → connect (discovery, wake, zero, activate) → gravity compensation → hand HI /
close / open → a scripted teacher records demonstrations of a 3-MP pick-and-place task
(goal noise, early switches) through the real driver and control loop → the paper's method
learns goals, a global sequence graph and SVM transitions → the skill is saved and loaded
back → the loaded skill runs in the control loop from the start position.

Without ``--bus`` the emulator runs in this process, in lockstep (``--sim`` is implied). With
``--bus remote:ws://127.0.0.1:PORT/`` it drives ``wamctl sim serve --lockstep --scene
pick_place`` in another process (the demo needs a lockstep simulator: it pauses between its
control runs, e.g. while learning, which a real-time arm would take as a heartbeat fault).

``--quick``: 3 demonstrations instead of 6. ``--out DIR``: where the skill file goes (default
a new temporary directory). ``--json``: one JSON object (``pucks``, ``gravity_comp``,
``hand``, ``teach``, ``learn`` (``goal_errors_m`` paper vs ``mean_baseline``, ``graph``),
``skill_file``, ``reproduce`` (``sequence``, ``switches``, ``final_error_m``), ``timings``,
``loop`` (``ticks``, ``late_ticks``, ``missed_replies``)).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from wamctl.cli import common as C
from wamctl.cli.common import add_bus_arguments, bus_session, emit
from wamctl.cli.discover import add_wake_argument, wake_settle
from wamctl.errors import ConfigurationError

__all__ = ["register", "run"]


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "demo", help="simulated WAM → teach → learn → reproduce, end to end",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--quick", action="store_true", help="a shorter run (3 demonstrations)")
    p.add_argument("--demos", type=C.int_in(1, 100, name="demonstrations"), default=None, metavar="N",
                   help="number of demonstrations (default 6, --quick 3)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="directory for the learned skill file (default: a new temp dir)")
    add_wake_argument(p)
    add_bus_arguments(p, sim_default_lockstep=True)
    p.set_defaults(func=run, scene="pick_place")


def _progress(args: argparse.Namespace):
    if args.json:
        return None

    def say(step: str, out: dict[str, Any]) -> None:
        line = _STEP_LINES[step](out)
        sys.stdout.write(line + "\n")
        sys.stdout.flush()

    return say


def _mm(x: float) -> str:
    return f"{x * 1e3:.1f} mm"


def _line_connect(o):
    ids = " ".join(f"{p['id']}:{p['role']}" for p in o["pucks"])
    return f"1. connect: {o['robot']}, {len(o['pucks'])} pucks [{ids}], zeroed, activated"


def _line_gc(o):
    g = o["gravity_comp"]
    return f"2. gravity compensation {g['seconds']:.1f} s: tool drift {_mm(g['tool_drift_m'])}"


def _line_hand(o):
    h = o["hand"]
    if not h:
        return "3. hand: none"
    c, op = h["closed"], h["opened"]
    return (f"3. hand: HI, closed fingers {c['radians'][:3]} rad SG {c['strain'][:3]}, "
            f"opened {op['radians'][:3]} rad")


def _line_teach(o):
    t = o["teach"]
    fr = ", ".join("/".join(f"{f:.0%}" for f in fs) for fs in t["switch_fractions"])
    return (f"4. teach: {t['demonstrations']} demonstrations of {' → '.join(t['sequences'][0])} "
            f"({t['samples']} samples, {t['sim_seconds']:.1f} s simulated); early switches at {fr}")


def _line_learn(o):
    lines = ["5. learn (global graph, SVM): goal error  paper method | end-point mean"]
    for lab, v in o["learn"]["per_mp"].items():
        paper, mean = _mm(v["error_paper_m"]), _mm(v["error_mean_baseline_m"])
        lines.append(f"     {lab:<8} {paper:>9} | {mean:>9}")
    g = o["learn"]["graph"]
    lines.append(f"   graph: nodes {g['nodes']}, edges {g['edges']}")
    return "\n".join(lines)


def _line_save(o):
    f = o["skill_file"]
    return f"6. skill saved to {f['path']} ({f['bytes']} bytes) and loaded back"


def _line_reproduce(o):
    r = o["reproduce"]
    sw = ", ".join(f"{s['mp']} @ {s['t_s']:.2f} s" for s in r["switches"])
    ok = "matches" if r["sequence_matches"] else "DIFFERS from"
    return (f"7. reproduce (loaded skill in the control loop): {sw}; sequence {ok} the "
            f"demonstrations; final tool error {_mm(r['final_error_m'])}")


_STEP_LINES = {"connect": _line_connect, "gravity_comp": _line_gc, "hand": _line_hand,
               "teach": _line_teach, "learn": _line_learn, "save_load": _line_save,
               "reproduce": _line_reproduce}


def run(args: argparse.Namespace) -> int:
    from wamctl.demo_pipeline import DemoOptions, run_pipeline

    if args.bus is None:
        args.sim = True
    if args.sim and not args.lockstep:
        raise ConfigurationError("wamctl demo needs the lockstep simulator")
    n = args.demos if args.demos is not None else (3 if args.quick else 6)
    if args.out is not None:
        C.check_writable(args.out, what="--out", directory=True)  # before the long run
    opts = DemoOptions(n_demos=n, seed=args.seed, out_dir=args.out,
                       hand=not getattr(args, "no_hand", False))
    with bus_session(args) as session:
        if session.server is None:  # a simulator in another process: it must start IDLE
            C.check_not_active(session.dispatcher, command="the demo")
        session.guard_bus()
        result = run_pipeline(session.dispatcher, options=opts,
                              wake_settle=wake_settle(args, session), report=_progress(args))
        result["bus"] = session.spec
    result["seed"] = args.seed
    result["quick"] = bool(args.quick)
    r, lp, tm = result["reproduce"], result["loop"], result["timings"]
    text = (f"8. summary: {'OK' if r['sequence_matches'] else 'FAILED'} — "
            f"learned {len(result['learn']['per_mp'])} MP goals from {n} demonstrations "
            f"(mean error {_mm(result['learn']['mean_error_paper_m'])} vs "
            f"{_mm(result['learn']['mean_error_mean_baseline_m'])} for the end-point mean), "
            f"reproduced {' → '.join(r['sequence'])}, final error {_mm(r['final_error_m'])}; "
            f"{lp['ticks']} ticks, {lp['late_ticks']} late, {lp['missed_replies']} missed replies, "
            f"{result['sim_seconds']:.0f} s simulated in {tm['total_s']:.1f} s")
    emit(args, result, text)
    return 0 if r["sequence_matches"] else 1

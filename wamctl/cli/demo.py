"""``wamctl demo``: the day's work of a WAM lab, end to end, on the simulated arm.

Simulated WAM + BarrettHand (MuJoCo, scene ``pick_place``, lockstep, in this process) on the
other side of the CAN protocol:

1. connect (discovery, wake, zero, activate) and float the arm in gravity compensation;
2. **teach**: the teach mode records MCAP demonstrations while the simulator's virtual human
   pushes the gravity-compensated arm inside the physics and presses the keys — the cube is
   grasped at A, carried and put down at B (goals perturbed, early switches, as people do);
3. **learn** on those files (attractor goals, global sequence graph, one classifier per node
   — logistic regression by default,
   leave-one-out accuracy); the skill file is written and read back;
4. **play**: the cube back at A, the loaded skill runs in the 500 Hz control loop;
5. the scene's ground truth judges where the cube ended.

It prints where the files are. ``--json`` prints one object with ``recordings`` (MCAP
paths), ``skill`` (path), ``sequence_ok`` (the reproduced MP sequence is the taught one),
``object_final_error_m`` (ground-truth distance of the cube from its taught goal), and the
details of every step. ``--quick`` skips the leave-one-out accuracy (four more fits). With the same
``--seed`` two runs give the same numbers. Exit code 0 when the sequence is right and the
cube is within 5 cm of its goal, 1 otherwise.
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

#: The cube counts as placed within this distance of its goal [m].
PLACED_M = 0.05


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "demo", help="simulated WAM: teach by pushing → learn → play, end to end",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--quick", action="store_true", help="skip the leave-one-out accuracy")
    p.add_argument("--demos", type=C.int_in(2, 100, name="demonstrations"), default=None,
                   metavar="N",
                   help="number of demonstrations (default 4)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="directory for the recordings and the skill (default: a new temp dir)")
    # logistic regression: with four demonstrations it reproduced the whole task for 2 of seeds
    # 0-3 (SVM: 1 of 4), and for 3 of 4 from a fresh simulator (SVM: 2 of 4)
    p.add_argument("--classifier", default="lr", choices=("svm", "lr", "klr", "ivm", "gmm"),
                   help="transition classifier (default lr: see the README's figures)")
    p.add_argument("--graph", default="global", choices=("global", "local", "full"))
    add_wake_argument(p)
    add_bus_arguments(p, sim_default_lockstep=True)
    p.set_defaults(func=run, scene="pick_place")


def _mm(x: float) -> str:
    return f"{x * 1e3:.1f} mm"


def _line(step: str, o: dict[str, Any]) -> str:
    if step == "connect":
        return f"1. connect: {o['robot']}, {len(o['pucks'])} pucks, zeroed"
    if step == "gravity_comp":
        g = o["gravity_comp"]
        return f"2. gravity compensation {g['seconds']:.1f} s: tool drift {_mm(g['tool_drift_m'])}"
    if step == "teach":
        t = o["teach"]
        return (f"3. teach: the virtual human pushed the floating arm through "
                f"{' → '.join(t['taught_sequence'])} {t['demonstrations']} times "
                f"({t['sim_seconds']:.0f} s simulated); recordings:\n"
                + "\n".join(f"     {f}" for f in o["recordings"]))
    if step == "learn":
        lr = o["learn"]
        errs = ", ".join(f"{k} {_mm(v)}" for k, v in lr["goal_error_m"].items())
        loo = lr["loo"] or {}
        acc = loo.get("mean_accuracy")
        return (f"4. learn: goal errors vs the true goals: {errs}\n"
                f"   graph {len(lr['graph']['nodes'])} nodes; leave-one-out accuracy "
                f"{'n/a' if acc is None else f'{acc:.3f}'}; skill: {o['skill']}")
    if step == "play":
        p = o["play"]
        return (f"5. play: {' → '.join(p['sequence'])} ({p['sim_seconds']:.0f} s simulated); "
                f"cube ended {_mm(o['object_final_error_m'])} from its goal at B")
    return step


def run(args: argparse.Namespace) -> int:
    from wamctl.demo import DemoOptions, run_demo

    if args.bus is None:
        args.sim = True
    if not args.sim:
        raise ConfigurationError("wamctl demo runs the simulator in this process: drop --bus "
                                 "(or give --sim)")
    if not args.lockstep:
        raise ConfigurationError("wamctl demo needs the lockstep simulator")
    if getattr(args, "no_hand", False):
        raise ConfigurationError("wamctl demo picks a cube: it needs the hand (drop --no-hand)")
    n = args.demos if args.demos is not None else 4
    if args.out is not None:
        C.check_writable(args.out, what="--out", directory=True)  # before the long run
    opts = DemoOptions(n_demos=n, seed=args.seed, out_dir=args.out, graph=args.graph,
                       classifier=args.classifier, loo=not args.quick)

    def say(step: str, out: dict[str, Any]) -> None:
        if not args.json:
            sys.stdout.write(_line(step, out) + "\n")
            sys.stdout.flush()

    with bus_session(args) as session:
        session.guard_bus()
        result = run_demo(session.dispatcher, session.server, options=opts,
                          wake_settle=wake_settle(args, session), report=say)
    result["seed"] = args.seed
    ok = result["sequence_ok"] and result["object_final_error_m"] < PLACED_M
    lp, tm = result["loop"], result["timings"]
    text = (f"6. {'OK' if ok else 'FAILED'}: reproduced sequence "
            f"{'matches' if result['sequence_ok'] else 'DIFFERS from'} the taught one, cube "
            f"{_mm(result['object_final_error_m'])} from its goal; {lp['ticks']} ticks, "
            f"{lp['late_ticks']} late, {lp['missed_replies']} missed replies, "
            f"{tm['total_s']:.1f} s in all\n   files in {result['out_dir']}")
    emit(args, result, text)
    return 0 if ok else 1

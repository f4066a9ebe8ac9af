"""``wamctl learn``: learn a skill from recorded demonstrations (Manschitz et al. 2015).

    wamctl learn demo_001.mcap demo_002.mcap ... --library LIB.toml \\
        --graph global|local|full --classifier svm|lr|klr|ivm|gmm -o SKILL.npz

Prints each MP's learned attractor goal with its spread over the demonstrations (the goal
learned from each demonstration alone), the sequence graph, and a leave-one-demonstration-out
transition accuracy (fit without one demonstration, replay the skill's own decisions over it:
fraction of samples on the taught MP, and whether the MP sequence is the taught one).
``--json`` prints the same as named fields; ``--dot`` writes the graph for Graphviz. The skill
file (JSON + npz, no pickle) carries the library, so ``wamctl play SKILL.npz`` needs nothing
else. An existing output file is not overwritten unless ``--force``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from wamctl.cli.common import emit
from wamctl.errors import ConfigurationError

__all__ = ["register", "run"]


def register(subparsers) -> None:
    p = subparsers.add_parser("learn", help="learn a skill from MCAP demonstrations",
                              description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("demos", nargs="+", metavar="DEMO.mcap")
    p.add_argument("--library", required=True, metavar="LIB.toml")
    p.add_argument("--graph", default="global", choices=("global", "local", "full"))
    p.add_argument("--classifier", default="svm", choices=("svm", "lr", "klr", "ivm", "gmm"))
    p.add_argument("-o", "--output", required=True, metavar="SKILL.npz")
    p.add_argument("--dot", default=None, metavar="GRAPH.dot", help="write the graph (Graphviz)")
    p.add_argument("--every", type=int, default=5, metavar="K",
                   help="use one tick in K of the recordings (default 5: 100 Hz at 500 Hz)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-loo", action="store_true", help="skip the leave-one-out accuracy")
    p.add_argument("--force", action="store_true", help="overwrite the output file")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def _check_output(path: Path, force: bool, what: str) -> None:
    from wamctl.cli import common as C

    if path.suffix == "":
        raise ConfigurationError(f"{what} {str(path)!r} has no file extension")
    if path.exists() and not force:
        raise ConfigurationError(f"{what} {str(path)!r} exists (use --force to overwrite)")
    C.check_writable(path, what=what)  # tried with a probe file, so it holds for root too


def run(args: argparse.Namespace) -> int:
    from wamctl.mp_library import load_library
    from wamctl.playback.train import _demos, save_trained_skill, train_skill

    out = Path(args.output)
    if out.suffix != ".npz":
        raise ConfigurationError(f"-o {str(out)!r}: a skill file ends in .npz")
    _check_output(out, args.force, "-o")
    if args.dot is not None:
        _check_output(Path(args.dot), args.force, "--dot")
    if args.every < 1:
        raise ConfigurationError(f"--every must be >= 1, got {args.every}")
    for p in args.demos:
        if not Path(p).is_file():
            raise ConfigurationError(f"demonstration {p!r} not found")
    library = load_library(args.library)
    demos = _demos(args.demos, args.every)
    skill, report = train_skill(demos, library, graph=args.graph, classifier=args.classifier,
                                seed=args.seed, loo=not args.no_loo)
    path = save_trained_skill(skill, out, library, report, overwrite=args.force)
    dot = report["graph"].pop("dot")
    if args.dot is not None:
        Path(args.dot).write_text(dot)
    payload = {"skill": str(path), **report, "dot": args.dot}
    lines = [f"skill: {path} ({args.graph} graph, {args.classifier}, "
             f"{len(demos)} demonstrations, {report['samples']} samples)", "goals:"]
    for name, g in report["goals"].items():
        goal = " ".join(f"{v:+.4f}" for v in g["goal"])
        std = " ".join(f"{v:.4f}" for v in g["spread_std"])
        lines.append(f"  {name:16s} [{goal}]  spread std [{std}]  max {g['spread_max']:.4f}")
    gr = report["graph"]
    edges = ", ".join(f"{gr['nodes'][i]}→{gr['nodes'][j]}" for i, j in gr["edges"] if i != j)
    lines.append(f"graph ({gr['kind']}, {len(gr['nodes'])} nodes): {edges}")
    loo = report["loo"]
    if loo is not None:
        acc = loo["mean_accuracy"]
        lines.append(f"leave-one-out: mean accuracy "
                     f"{'n/a' if acc is None else f'{acc:.3f}'}, "
                     f"sequences right {loo['sequences_ok']}/{len(demos)}")
    emit(args, payload, "\n".join(lines))
    return 0

"""``wamctl experiment NAME``: one of the paper's three experiments, in simulation.

``moving-object`` (goal learning), ``light-bulb`` (unscrew a bulb and carry it to the bin),
``cylinders`` (grasp cylinders, recover from slips). Every demonstration is taught by the
simulator's virtual human pushing the gravity-compensated arm in teach mode (MCAP files);
every reproduction plays the learned skill in the 500 Hz control loop over the CAN protocol
(lockstep), and a judge reads the scene's ground truth.

Trials are independent and fan out over ``--workers`` local processes (default: the CPU
count) or a Ray cluster (``--ray ADDRESS``, extra ``cluster``); the results are the same for
any number of workers with the same ``--seed``. ``--json`` prints one object (see
``wamctl.experiments.report``); otherwise a markdown table is printed at the end.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from wamctl.cli import common as C
from wamctl.cli.common import emit

__all__ = ["register", "run"]


def _names(known: tuple[str, ...], what: str):
    def parse(text: str) -> tuple[str, ...]:
        items = tuple(s.strip() for s in text.split(",") if s.strip())
        bad = [s for s in items if s not in known]
        if bad or not items:
            raise argparse.ArgumentTypeError(
                f"{what}: unknown {', '.join(bad) if bad else '(empty list)'}; "
                f"choose from {','.join(known)}")
        return items

    parse.__name__ = what
    return parse


def _floats(text: str) -> tuple[float, ...]:
    try:
        items = tuple(float(s) for s in text.split(",") if s.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"--sigmas: not a list of numbers: {text!r}") from None
    if not items or any(not (0.0 <= v <= 0.1) for v in items):
        raise argparse.ArgumentTypeError(
            f"--sigmas: give metres in [0, 0.1], comma separated, not {text!r}")
    return items


def register(subparsers) -> None:
    from wamctl.experiments import CLASSIFIERS, EXPERIMENTS, GRAPHS, TRAINING

    p = subparsers.add_parser(
        "experiment", help="the paper's experiments in simulation: teach, learn, reproduce",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("name", choices=tuple(EXPERIMENTS), metavar="NAME",
                   help=f"one of {', '.join(EXPERIMENTS)}")
    p.add_argument("--demos", type=C.int_in(1, 1000, name="demonstrations"), default=None,
                   metavar="N", help="demonstrations (default: the paper's)")
    p.add_argument("--trials", type=C.int_in(1, 100000, name="trials"), default=None,
                   metavar="M", help="reproductions per graph, classifier and training set")
    p.add_argument("--seed", type=C.int_in(0, 2**31 - 1, name="seed"), default=0)
    p.add_argument("--workers", type=C.int_in(1, 512, name="workers"), default=None,
                   metavar="K", help="local worker processes (default: the CPU count)")
    p.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="run the trials on this Ray cluster ('local' starts one here)")
    p.add_argument("--graphs", type=_names(GRAPHS, "--graphs"), default=GRAPHS,
                   metavar="G[,G]", help=f"sequence graphs (default {','.join(GRAPHS)})")
    p.add_argument("--classifiers", type=_names(CLASSIFIERS, "--classifiers"),
                   default=CLASSIFIERS, metavar="C[,C]",
                   help=f"transition classifiers (default {','.join(CLASSIFIERS)})")
    p.add_argument("--training", choices=TRAINING, default="subsets",
                   help="all: train on all demonstrations only; subsets (default): also "
                        "each single one and pair (cylinders: after each demonstration)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="directory for recordings and skills (default: a new temp dir)")
    p.add_argument("--plots", default=None, metavar="DIR", help="write PNG figures here")
    p.add_argument("--repetitions", type=C.int_in(1, 1000, name="repetitions"), default=None,
                   metavar="R", help="moving-object: repetitions per goal noise σ (default: "
                                     "the paper's 20)")
    p.add_argument("--sigmas", type=_floats, default=None, metavar="S[,S]",
                   help="moving-object: goal noise std per demonstration [m] (default "
                        "0.005,0.01,0.02)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from wamctl.experiments import ExperimentOptions, JobPool, experiment_module
    from wamctl.experiments.report import markdown_table

    for what, path in (("--out", args.out), ("--plots", args.plots)):
        if path is not None:
            C.check_writable(path, what=what, directory=True)  # before the long run
    extra: dict[str, Any] = {}
    if args.repetitions is not None:
        extra["repetitions"] = args.repetitions
    if args.sigmas is not None:
        extra["sigmas"] = args.sigmas
    opts = ExperimentOptions(
        name=args.name, demos=args.demos, trials=args.trials, seed=args.seed,
        workers=args.workers, graphs=tuple(args.graphs), classifiers=tuple(args.classifiers),
        training=args.training, out_dir=None if args.out is None else Path(args.out),
        plots=None if args.plots is None else Path(args.plots), ray=args.ray,
        progress=not args.no_progress and sys.stderr.isatty(), extra=extra)
    module = experiment_module(args.name)
    t0 = time.perf_counter()
    with JobPool(opts.workers, ray_address=opts.ray, progress=opts.progress) as pool:
        report: dict[str, Any] = module.run(opts, pool)
        report.setdefault("conditions", {}).update(
            {"workers": pool.workers, "pool": pool.kind,
             "wall_s": round(time.perf_counter() - t0, 1)})
    if opts.plots is not None:
        from wamctl.experiments.plots import write_plots

        report["conditions"]["plots"] = write_plots(report, opts.plots)
    emit(args, report, markdown_table(report))
    return 0

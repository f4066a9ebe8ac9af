"""What one ``wamctl experiment`` run does, and the report's shared vocabulary."""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from pathlib import Path

from wamctl.errors import ConfigurationError

__all__ = ["CLASSIFIERS", "GRAPHS", "TRAINING", "ExperimentOptions", "training_sets"]

#: Sequence graphs, in the report's order (paper Sec. 4: global, local, fully connected).
GRAPHS = ("global", "local", "full")
#: Transition classifiers, in the report's order.
CLASSIFIERS = ("svm", "lr", "klr", "ivm", "gmm")
#: ``all``: train on all demonstrations only; ``subsets``: also every single one and pair
#: (the cylinders: the learning curve, after each demonstration).
TRAINING = ("all", "subsets")


@dataclass(frozen=True)
class ExperimentOptions:
    """One run of an experiment.

    Parameters
    ----------
    name : str
        ``moving-object``, ``light-bulb`` or ``cylinders``.
    demos : int, optional
        Demonstrations (None: the experiment's paper protocol).
    trials : int, optional
        Reproductions per (graph, classifier, training set) (None: the experiment's default).
    seed : int
        Seeds everything: the human, the scenes, the learner, the trials.
    workers : int, optional
        Local worker processes (None: the CPU count).
    graphs, classifiers : tuple of str
        What to sweep (subsets of :data:`GRAPHS`, :data:`CLASSIFIERS`).
    training : str
        ``all`` or ``subsets`` (see :data:`TRAINING`).
    out_dir : Path, optional
        Where recordings, skills and plots go (None: a new temporary directory).
    plots : Path, optional
        Write PNG figures here.
    ray : str, optional
        Ray cluster address (runs the jobs there instead of local processes).
    progress : bool
        tqdm bars on stderr.
    """

    name: str
    demos: int | None = None
    trials: int | None = None
    seed: int = 0
    workers: int | None = None
    graphs: tuple[str, ...] = GRAPHS
    classifiers: tuple[str, ...] = CLASSIFIERS
    training: str = "subsets"
    out_dir: Path | None = None
    plots: Path | None = None
    ray: str | None = None
    progress: bool = True
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        bad = [g for g in self.graphs if g not in GRAPHS]
        if bad or not self.graphs:
            raise ConfigurationError(f"--graphs: unknown {bad or 'empty list'}; known {GRAPHS}")
        bad = [c for c in self.classifiers if c not in CLASSIFIERS]
        if bad or not self.classifiers:
            raise ConfigurationError(
                f"--classifiers: unknown {bad or 'empty list'}; known {CLASSIFIERS}")
        if self.training not in TRAINING:
            raise ConfigurationError(f"--training must be one of {TRAINING}, not "
                                     f"{self.training!r}")
        for what, v in (("--demos", self.demos), ("--trials", self.trials),
                        ("--workers", self.workers)):
            if v is not None and v < 1:
                raise ConfigurationError(f"{what} must be at least 1, got {v}")


def training_sets(n_demos: int, training: str) -> list[tuple[int, ...]]:
    """Index sets of the demonstrations to train on: all of them last.

    ``subsets``: every single demonstration, every pair, then all (the paper's light-bulb
    protocol: with 3 demonstrations, 3 + 3 + 1 sets). ``all``: only all.

    >>> training_sets(3, "subsets")
    [(0,), (1,), (2,), (0, 1), (0, 2), (1, 2), (0, 1, 2)]
    """
    every = tuple(range(n_demos))
    if training == "all":
        return [every]
    sets = [c for r in (1, 2) if r < n_demos for c in itertools.combinations(every, r)]
    return [*sets, every]

"""The paper's three experiments (Manschitz et al. 2015, Sec. 5), reproduced in simulation.

Each experiment is a module with a scene, a shipped MP library, a virtual-human script (the
paper's task and its noise), the paper's protocol, and a judge that reads the scene's ground
truth. Every demonstration is taught in teach mode (gravity compensation, the virtual human
pushing) and recorded as MCAP; every reproduction plays the learned skill in the control loop
over the CAN protocol, in lockstep (:class:`~wamctl.experiments.rig.SimRig`).

An experiment module exposes::

    NAME: str                       # "moving-object", "light-bulb", "cylinders"
    DEFAULT_DEMOS: int              # the paper's number of demonstrations
    DEFAULT_TRIALS: int             # reproductions per (graph, classifier, training set)
    def run(options: ExperimentOptions, pool: JobPool) -> dict   # the report

The report's shape is documented in :mod:`wamctl.experiments.report`.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from wamctl.errors import ConfigurationError
from wamctl.experiments.options import (
    CLASSIFIERS,
    GRAPHS,
    TRAINING,
    ExperimentOptions,
    training_sets,
)
from wamctl.experiments.pool import JobPool, default_workers

__all__ = ["CLASSIFIERS", "EXPERIMENTS", "GRAPHS", "TRAINING", "ExperimentOptions", "JobPool",
           "default_workers", "experiment_module", "training_sets"]

#: Experiment name -> module (imported on use).
EXPERIMENTS = {
    "moving-object": "wamctl.experiments.moving_object",
    "light-bulb": "wamctl.experiments.light_bulb",
    "cylinders": "wamctl.experiments.cylinders",
}


def experiment_module(name: str) -> ModuleType:
    """The module of experiment ``name``.

    Raises
    ------
    ConfigurationError
        Unknown name.
    """
    if name not in EXPERIMENTS:
        raise ConfigurationError(f"unknown experiment {name!r}; known: {', '.join(EXPERIMENTS)}")
    return importlib.import_module(EXPERIMENTS[name])

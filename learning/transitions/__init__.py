"""Transition behaviour (paper §3): one classifier per graph node, and fast inference.

Split by idea:

* :mod:`~learning.transitions.estimators` — the package's own classifiers (KLR, IVM, GMM,
  constant) and :func:`make_estimator`;
* :mod:`~learning.transitions.training` — which samples train each node's classifier;
* :mod:`~learning.transitions.fast` — plain-numpy one-sample inference (:func:`compile_fast`);
* :mod:`~learning.transitions.decision` — :class:`DecisionState`, the numbers a decision
  needs (what a skill file stores);
* :mod:`~learning.transitions.state` — estimator ↔ :class:`DecisionState` and unfitted
  estimator ↔ JSON spec;
* :mod:`~learning.transitions.restored` — fitted-only SVC / linear estimators rebuilt from a
  :class:`DecisionState`.

Every name is importable from :mod:`learning.transitions` directly.
"""

from .decision import DECISION_KINDS, DecisionState
from .estimators import (
    ESTIMATORS,
    ConstantClassifier,
    GMMClassifier,
    ImportVectorMachine,
    KernelLogisticRegression,
    clone_estimator,
    make_estimator,
)
from .fast import FastClassifier, compile_fast, constant_fast, fast_from_arrays, fast_from_state
from .restored import LinearDecision, SVCDecision
from .state import (
    SPEC_CLASSES,
    decision_state,
    estimator_from_spec,
    estimator_from_state,
    estimator_spec,
)
from .training import node_training_pieces, subsample_indices

__all__ = [
    "DECISION_KINDS",
    "ESTIMATORS",
    "SPEC_CLASSES",
    "ConstantClassifier",
    "DecisionState",
    "FastClassifier",
    "GMMClassifier",
    "ImportVectorMachine",
    "KernelLogisticRegression",
    "LinearDecision",
    "SVCDecision",
    "clone_estimator",
    "compile_fast",
    "constant_fast",
    "decision_state",
    "estimator_from_spec",
    "estimator_from_state",
    "estimator_spec",
    "fast_from_arrays",
    "fast_from_state",
    "make_estimator",
    "node_training_pieces",
    "subsample_indices",
]

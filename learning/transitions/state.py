"""Public state interface of the transition classifiers (what :mod:`learning.io` stores).

* :func:`decision_state` — a fitted estimator → :class:`DecisionState` (the numbers its
  decision needs);
* :func:`estimator_from_state` — :class:`DecisionState` → a fitted, predict-compatible
  estimator (the package's own class for KLR, IVM and GMM; :class:`SVCDecision` /
  :class:`LinearDecision` for an SVC / linear model; in a ``Pipeline`` after a
  ``StandardScaler`` rebuilt from its public ``mean_``/``scale_`` when there was one);
* :func:`estimator_spec` / :func:`estimator_from_spec` — an *unfitted* estimator (a skill's
  ``classifier`` parameter) as JSON: class name and hyperparameters, for an allow-list of
  classes.

Only :func:`decision_state` looks at scikit-learn objects, and only at fitted attributes of a
live estimator (``SVC``'s resolved ``gamma`` is read from its ``_gamma`` when ``gamma`` was
``"scale"``: scikit-learn exposes it nowhere else). Nothing read back from a file depends on
scikit-learn's internals.
"""

from __future__ import annotations

import math

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.linear_model import LogisticRegression
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC
from sklearn.utils.validation import check_is_fitted

from ..errors import LearningTypeError, LearningValueError
from .decision import DecisionState
from .estimators import (
    ConstantClassifier,
    GMMClassifier,
    ImportVectorMachine,
    KernelLogisticRegression,
)
from .restored import LinearDecision, SVCDecision

__all__ = [
    "SPEC_CLASSES",
    "decision_state",
    "estimator_from_spec",
    "estimator_from_state",
    "estimator_spec",
]

# estimators a skill's ``classifier`` parameter may be (rebuilt by class name)
SPEC_CLASSES = {
    c.__name__: c
    for c in (
        SVC,
        LogisticRegression,
        StandardScaler,
        Pipeline,
        KernelLogisticRegression,
        ImportVectorMachine,
        GMMClassifier,
    )
}

# decision kind -> class restored for it (the package's own classes by their name)
_RESTORE_OWN = {
    c.__name__: c
    for c in (KernelLogisticRegression, ImportVectorMachine, GMMClassifier, ConstantClassifier)
}
_RESTORE_KIND = {"svc": SVCDecision, "linear": LinearDecision}


def _json_params(est: BaseEstimator) -> dict:
    """``get_params(deep=False)`` restricted to JSON scalars (numpy scalars converted)."""
    out = {}
    for k, v in est.get_params(deep=False).items():
        if isinstance(v, np.generic):
            v = v.item()
        if v is None or isinstance(v, bool | int | str) or (
            isinstance(v, float) and math.isfinite(v)
        ):
            out[k] = v
    return out


def _svc_gamma(est: SVC) -> float:
    g = est.gamma
    if isinstance(g, int | float) and not isinstance(g, bool):
        return float(g)
    if g == "auto":
        return 1.0 / int(est.n_features_in_)
    resolved = getattr(est, "_gamma", None)  # "scale": only scikit-learn knows the value
    if resolved is None:
        raise LearningTypeError(f"SVC(gamma={g!r}) has no resolved gamma to store")
    return float(resolved)


def decision_state(estimator) -> DecisionState:
    """The numbers a fitted estimator's decision needs.

    Parameters
    ----------
    estimator
        Fitted: ``SVC`` (kernel ``"rbf"`` or ``"linear"``, ``break_ties=False``),
        ``LogisticRegression`` (or any linear classifier with ``coef_``/``intercept_``
        whose ``predict`` is ``LinearClassifierMixin.predict``),
        :class:`~learning.transitions.KernelLogisticRegression`,
        :class:`~learning.transitions.ImportVectorMachine`,
        :class:`~learning.transitions.GMMClassifier`,
        :class:`~learning.transitions.ConstantClassifier`, the restored
        :class:`SVCDecision` / :class:`LinearDecision`, or a ``Pipeline`` of a
        ``StandardScaler`` followed by one of these.

    Returns
    -------
    DecisionState

    Raises
    ------
    LearningTypeError
        For an unsupported estimator.
    """
    scaler, names = None, None
    est = estimator
    if isinstance(est, Pipeline):
        steps = [(n, s) for n, s in est.steps if s != "passthrough"]
        if len(steps) == 2 and isinstance(steps[0][1], StandardScaler):
            sc = steps[0][1]
            check_is_fitted(sc)
            d = int(sc.n_features_in_)
            mean = sc.mean_ if sc.with_mean else np.zeros(d)
            scale = sc.scale_ if sc.with_std else np.ones(d)
            scaler = (np.array(mean, dtype=float), np.array(scale, dtype=float))
            names = (str(steps[0][0]), str(steps[1][0]))
            est = steps[1][1]
        elif len(steps) == 1:
            est = steps[0][1]
        else:
            raise LearningTypeError(
                "a Pipeline classifier must be (StandardScaler, classifier) or one classifier"
            )
    st = _bare_state(est)
    if scaler is None:
        return st
    return DecisionState(
        st.kind,
        st.classes,
        st.n_features,
        st.arrays,
        st.params,
        scaler,
        names,
        st.estimator,
        st.estimator_params,
    )


def _bare_state(est) -> DecisionState:
    if hasattr(est, "decision_state") and hasattr(type(est), "from_decision_state"):
        return est.decision_state()
    check_is_fitted(est)
    nf = int(est.n_features_in_)
    name = type(est).__name__
    if isinstance(est, SVC):
        if est.kernel not in ("rbf", "linear"):
            raise LearningTypeError(f"SVC kernel {est.kernel!r} is not supported")
        if est.break_ties and len(est.classes_) > 2:
            raise LearningTypeError("SVC(break_ties=True) is not supported")
        return DecisionState(
            "svc",
            np.asarray(est.classes_),
            nf,
            {
                "support_vectors": np.asarray(est.support_vectors_, dtype=float),
                "dual_coef": np.asarray(est.dual_coef_, dtype=float),
                "intercept": np.asarray(est.intercept_, dtype=float),
                "n_support": np.asarray(est.n_support_, dtype=np.int64),
            },
            {"kernel": str(est.kernel), "gamma": _svc_gamma(est)},
            estimator=name,
            estimator_params=_json_params(est),
        )
    if hasattr(est, "coef_") and hasattr(est, "intercept_") and hasattr(est, "classes_"):
        return DecisionState(
            "linear",
            np.asarray(est.classes_),
            nf,
            {
                "coef": np.atleast_2d(np.asarray(est.coef_, dtype=float)),
                "intercept": np.atleast_1d(np.asarray(est.intercept_, dtype=float)),
            },
            {},
            estimator=name,
            estimator_params=_json_params(est) if isinstance(est, BaseEstimator) else {},
        )
    raise LearningTypeError(f"unsupported estimator {name}")


def estimator_from_state(state: DecisionState):
    """A fitted estimator whose ``predict`` is the stored decision.

    The package's own classes come back as themselves; an SVC as :class:`SVCDecision`, a
    linear model as :class:`LinearDecision`. With a scaler, the result is a ``Pipeline`` of a
    ``StandardScaler`` (``mean_``, ``scale_``, ``var_`` set) and that estimator.
    """
    cls = _RESTORE_OWN.get(state.estimator)
    if cls is not None and state.kind == _own_kind(cls):
        est = cls.from_decision_state(state)
    elif state.kind in _RESTORE_KIND:
        est = _RESTORE_KIND[state.kind].from_decision_state(state)
    elif state.kind == "constant":
        est = ConstantClassifier.from_decision_state(state)
    else:
        raise LearningValueError(
            f"no estimator restores a {state.kind!r} decision of {state.estimator!r}"
        )
    if state.scaler is None:
        return est
    mean, scale = (np.asarray(a, dtype=float) for a in state.scaler)
    sc = StandardScaler()
    sc.mean_, sc.scale_, sc.var_ = mean.copy(), scale.copy(), scale**2
    sc.n_features_in_ = int(state.n_features)
    sc.n_samples_seen_ = 0
    names = state.step_names or ("scale", "clf")
    return Pipeline([(names[0], sc), (names[1], est)])


def _own_kind(cls) -> str:
    if issubclass(cls, KernelLogisticRegression | ImportVectorMachine):
        return "kernel_logit"
    if cls is GMMClassifier:
        return "gmm"
    return "constant"


def estimator_spec(estimator) -> dict:
    """An unfitted estimator as JSON: ``{"class": name, "params": {...}}``.

    A ``Pipeline`` is ``{"class": "Pipeline", "steps": [[name, spec or "passthrough"], ...]}``.

    Raises
    ------
    LearningTypeError
        For a class outside :data:`SPEC_CLASSES` or a hyperparameter that is not JSON.
    """
    name = type(estimator).__name__
    if SPEC_CLASSES.get(name) is not type(estimator):
        raise LearningTypeError(
            f"cannot store classifier {type(estimator).__module__}.{name}; allowed: "
            f"{', '.join(SPEC_CLASSES)}"
        )
    if isinstance(estimator, Pipeline):
        return {
            "class": "Pipeline",
            "steps": [
                [str(n), "passthrough" if s == "passthrough" else estimator_spec(s)]
                for n, s in estimator.steps
            ],
        }
    params = estimator.get_params(deep=False)
    out = _json_params(estimator)
    bad = sorted(set(params) - set(out))
    if bad:
        raise LearningTypeError(
            f"cannot store {name} hyperparameter {bad[0]!r}={params[bad[0]]!r} (not JSON)"
        )
    return {"class": name, "params": out}


def estimator_from_spec(spec) -> BaseEstimator:
    """The unfitted estimator of :func:`estimator_spec`.

    Raises
    ------
    LearningValueError
        For a malformed spec, a class outside :data:`SPEC_CLASSES` or unknown
        hyperparameters.
    """
    if not isinstance(spec, dict) or not isinstance(spec.get("class"), str):
        raise LearningValueError(f"classifier spec {spec!r} lacks a 'class' name")
    cls = SPEC_CLASSES.get(spec["class"])
    if cls is None:
        raise LearningValueError(f"classifier class {spec['class']!r} is not allowed")
    if cls is Pipeline:
        steps = spec.get("steps")
        if not isinstance(steps, list) or not steps:
            raise LearningValueError("Pipeline classifier spec lacks 'steps'")
        return Pipeline(
            [
                (str(n), "passthrough" if s == "passthrough" else estimator_from_spec(s))
                for n, s in steps
            ]
        )
    params = spec.get("params", {})
    if not isinstance(params, dict):
        raise LearningValueError(f"{spec['class']} 'params' is not an object")
    known = cls().get_params(deep=False)
    unknown = sorted(set(params) - set(known))
    if unknown:
        raise LearningValueError(f"{spec['class']} has no hyperparameter {unknown[0]!r}")
    return cls(**params)

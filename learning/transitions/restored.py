"""Estimators rebuilt from stored decision numbers, for models whose library class cannot be.

A scikit-learn ``SVC`` keeps its libsvm model in private attributes and a
``LogisticRegression``'s fitted state may change between versions, so a skill file does not
try to recreate them. :class:`SVCDecision` and :class:`LinearDecision` are fitted-only
estimators (no ``fit``) built from a :class:`~learning.transitions.decision.DecisionState`
whose ``predict`` gives the original's decisions (libsvm's one-vs-one vote; ``argmax`` of the
linear scores, ``score > 0`` for two classes). ``original_estimator_`` and
``original_params_`` name the estimator they came from; ``learning.transitions.state.
estimator_from_spec`` makes a fresh, fittable one.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.distance import cdist
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.utils.validation import validate_data

from ..errors import LearningTypeError, NotFittedError
from .decision import DecisionState, svc_pair_weights

__all__ = ["LinearDecision", "SVCDecision"]


class _Restored(ClassifierMixin, BaseEstimator):
    """Shared bookkeeping of the restored estimators."""

    _kind = "abstract"

    def _check(self, attr: str) -> None:
        if not hasattr(self, attr):
            raise NotFittedError(
                f"this {type(self).__name__} is empty; build it with from_decision_state"
            )

    def fit(self, X, y=None):
        """Not available: a restored decision has no training data.

        Raises
        ------
        LearningTypeError
            Always; fit a fresh estimator (``estimator_from_spec`` of the original) instead.
        """
        raise LearningTypeError(
            f"{type(self).__name__} is a restored decision and cannot be fitted; fit a new "
            f"{getattr(self, 'original_estimator_', 'estimator')} instead"
        )

    def __sklearn_is_fitted__(self) -> bool:
        return hasattr(self, "classes_")

    def _base_state(self, arrays: dict, params: dict) -> DecisionState:
        self._check("classes_")
        return DecisionState(
            self._kind,
            np.asarray(self.classes_),
            int(self.n_features_in_),
            arrays,
            params,
            estimator=self.original_estimator_,
            estimator_params=dict(self.original_params_),
        )

    @classmethod
    def _new(cls, state: DecisionState):
        est = cls()
        est.classes_ = np.asarray(state.classes)
        est.n_features_in_ = int(state.n_features)
        est.original_estimator_ = state.estimator or cls.__name__
        est.original_params_ = dict(state.estimator_params)
        return est


class SVCDecision(_Restored):
    """A fitted SVC's decision (RBF or linear kernel, one-vs-one vote as libsvm).

    Attributes
    ----------
    classes_ : ndarray, shape (n_classes,)
    support_vectors_ : ndarray, shape (n_sv, n_features)
    dual_coef_ : ndarray, shape (n_classes - 1, n_sv)
    intercept_ : ndarray, shape (n_classes (n_classes - 1) / 2,)
    n_support_ : ndarray, shape (n_classes,)
    kernel : str
    gamma_ : float
    original_estimator_ : str
    original_params_ : dict
    """

    _kind = "svc"

    def decision_function(self, X) -> np.ndarray:
        """libsvm's one-vs-one decision values, shape (n_samples, n_pairs).

        Pair ``(i, j)`` (``i < j``, in order) favours class ``i`` when positive — the values
        of ``SVC(decision_function_shape="ovo")`` for more than two classes; for two classes
        the negation of ``SVC.decision_function`` (shape (n_samples, 1)).
        """
        self._check("support_vectors_")
        X = validate_data(self, X, dtype=np.float64, reset=False)
        if self.kernel == "rbf":
            K = np.exp(-self.gamma_ * cdist(X, self.support_vectors_, "sqeuclidean"))
        else:
            K = X @ self.support_vectors_.T
        return K @ self._W.T + self._b

    def predict(self, X) -> np.ndarray:
        """Majority vote over the pairs, the lowest class index on ties, shape (n_samples,)."""
        dec = self.decision_function(X)
        nc = self.classes_.size
        if nc == 2:
            return self.classes_[np.where(dec[:, 0] > 0, 0, 1)]
        votes = np.zeros((dec.shape[0], nc))
        p = 0
        for i in range(nc):
            for j in range(i + 1, nc):
                pos = dec[:, p] > 0
                votes[:, i] += pos
                votes[:, j] += ~pos
                p += 1
        return self.classes_[np.argmax(votes, axis=1)]

    def decision_state(self) -> DecisionState:
        return self._base_state(
            {
                "support_vectors": self.support_vectors_,
                "dual_coef": self.dual_coef_,
                "intercept": self.intercept_,
                "n_support": self.n_support_,
            },
            {"kernel": self.kernel, "gamma": float(self.gamma_)},
        )

    @classmethod
    def from_decision_state(cls, state: DecisionState) -> SVCDecision:
        est = cls._new(state)
        a = state.arrays
        est.support_vectors_ = np.ascontiguousarray(a["support_vectors"], dtype=float)
        est.dual_coef_ = np.asarray(a["dual_coef"], dtype=float)
        est.intercept_ = np.asarray(a["intercept"], dtype=float)
        est.n_support_ = np.asarray(a["n_support"], dtype=np.int32)
        est.kernel = str(state.params["kernel"])
        est.gamma_ = float(state.params["gamma"])
        est._W, est._b = svc_pair_weights(
            est.dual_coef_, est.intercept_, est.n_support_, est.classes_.size
        )
        return est


class LinearDecision(_Restored):
    """A fitted linear classifier's decision: ``argmax(X coef^T + intercept)``.

    Attributes
    ----------
    classes_ : ndarray, shape (n_classes,)
    coef_ : ndarray, shape (1, n_features) for two classes, else (n_classes, n_features)
    intercept_ : ndarray, shape (1,) or (n_classes,)
    original_estimator_ : str
    original_params_ : dict
    """

    _kind = "linear"

    def decision_function(self, X) -> np.ndarray:
        """Scores, shape (n_samples,) for two classes, else (n_samples, n_classes)."""
        self._check("coef_")
        X = validate_data(self, X, dtype=np.float64, reset=False)
        s = X @ self.coef_.T + self.intercept_
        return s[:, 0] if s.shape[1] == 1 else s

    def predict(self, X) -> np.ndarray:
        """Class of highest score (``score > 0`` for two classes), shape (n_samples,)."""
        s = self.decision_function(X)
        if s.ndim == 1:
            return self.classes_[(s > 0).astype(np.intp)]
        return self.classes_[np.argmax(s, axis=1)]

    def decision_state(self) -> DecisionState:
        return self._base_state({"coef": self.coef_, "intercept": self.intercept_}, {})

    @classmethod
    def from_decision_state(cls, state: DecisionState) -> LinearDecision:
        est = cls._new(state)
        est.coef_ = np.asarray(state.arrays["coef"], dtype=float)
        est.intercept_ = np.asarray(state.arrays["intercept"], dtype=float)
        return est

"""The numbers a transition classifier's decision needs, independent of any library version.

A :class:`DecisionState` holds, for one fitted classifier, exactly the parameters its
``predict`` uses (support vectors, dual coefficients and intercepts of an SVC; weights of a
linear model; basis points and coefficients of the kernel logistic models; means, precision
Cholesky factors and weights of the per-class Gaussian mixtures) plus the standardisation in
front of it. The fast path (:func:`learning.transitions.fast.fast_from_state`) and a
predict-compatible estimator (:func:`learning.transitions.state.estimator_from_state`) are
both rebuilt from it, and :mod:`learning.io` stores it as JSON + arrays.

Kinds and their entries (``d`` features, ``C`` classes)::

    "svc"           arrays support_vectors (n_sv, d), dual_coef (C-1, n_sv), intercept
                    (C(C-1)/2,), n_support (C,);  params kernel ("rbf" | "linear"), gamma
    "linear"        arrays coef (1 or C, d), intercept (1 or C,)
    "kernel_logit"  arrays basis (n_b, d), coef (n_b, C), intercept (C,);  params gamma
    "gmm"           arrays means (K, d), precisions_cholesky (K, d, d) | (K, d),
                    log_weights (K,), component_class (K,), class_log_prior (C,);
                    params covariance_type ("full" | "diag")
    "constant"      nothing (one class)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..errors import LearningValueError

__all__ = ["DECISION_KINDS", "DecisionState", "svc_pair_weights"]

# kind -> (required arrays, required params)
DECISION_KINDS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "svc": (("support_vectors", "dual_coef", "intercept", "n_support"), ("kernel", "gamma")),
    "linear": (("coef", "intercept"), ()),
    "kernel_logit": (("basis", "coef", "intercept"), ("gamma",)),
    "gmm": (
        ("means", "precisions_cholesky", "log_weights", "component_class", "class_log_prior"),
        ("covariance_type",),
    ),
    "constant": ((), ()),
}


@dataclass(frozen=True, eq=False)
class DecisionState:
    """One fitted classifier as the numbers its decision needs.

    Parameters
    ----------
    kind : {"svc", "linear", "kernel_logit", "gmm", "constant"}
    classes : ndarray, shape (n_classes,)
        Integer class labels, in the classifier's order.
    n_features : int
    arrays : mapping str -> ndarray
        See the module docstring for each kind.
    params : mapping str -> JSON scalar
        Non-array decision parameters (``kernel``, ``gamma``, ``covariance_type``).
    scaler : (ndarray, ndarray) or None
        ``(mean, scale)``, each shape (n_features,), of a ``StandardScaler`` applied first.
    step_names : (str, str) or None
        Names of the ``Pipeline`` steps (scaler, classifier) when ``scaler`` is given.
    estimator : str
        Class name of the estimator the decision was taken from (``"SVC"``, ...).
    estimator_params : mapping str -> JSON value
        Its hyperparameters (``get_params(deep=False)``).
    """

    kind: str
    classes: np.ndarray
    n_features: int
    arrays: Mapping[str, np.ndarray] = field(default_factory=dict)
    params: Mapping[str, object] = field(default_factory=dict)
    scaler: tuple[np.ndarray, np.ndarray] | None = None
    step_names: tuple[str, str] | None = None
    estimator: str = ""
    estimator_params: Mapping[str, object] = field(default_factory=dict)

    def validate(self) -> DecisionState:
        """Check kinds, presence, shapes and finiteness; return ``self``.

        Raises
        ------
        LearningValueError
            Naming the first wrong field.
        """
        if self.kind not in DECISION_KINDS:
            raise LearningValueError(
                f"decision kind {self.kind!r} is not one of {tuple(DECISION_KINDS)}"
            )
        need_a, need_p = DECISION_KINDS[self.kind]
        for k in need_a:
            if k not in self.arrays:
                raise LearningValueError(f"{self.kind} decision lacks array {k!r}")
        for k in need_p:
            if k not in self.params:
                raise LearningValueError(f"{self.kind} decision lacks parameter {k!r}")
        c = np.asarray(self.classes)
        if c.ndim != 1 or c.size < 1 or c.dtype.kind not in "iu":
            raise LearningValueError(
                f"decision 'classes' must be a non-empty 1-D integer array, got {c.dtype} "
                f"shape {c.shape}"
            )
        if np.unique(c).size != c.size:
            raise LearningValueError("decision 'classes' has repeated labels")
        d = self.n_features
        if isinstance(d, bool) or not isinstance(d, int) or d < 0:
            raise LearningValueError(f"decision 'n_features' must be an int >= 0, got {d!r}")
        for k, a in self.arrays.items():
            a = np.asarray(a)
            if a.dtype.kind not in "fiu":
                raise LearningValueError(f"decision array {k!r} has dtype {a.dtype}, not numeric")
            if not np.all(np.isfinite(a)):
                raise LearningValueError(f"decision array {k!r} is not finite")
        if self.scaler is not None:
            for name, a in zip(("mean", "scale"), self.scaler, strict=True):
                a = np.asarray(a)
                if a.shape != (d,) or a.dtype.kind != "f" or not np.all(np.isfinite(a)):
                    raise LearningValueError(
                        f"decision scaler {name!r} must be {d} finite floats, got {a.dtype} "
                        f"shape {a.shape}"
                    )
            if not np.all(np.asarray(self.scaler[1]) > 0):
                raise LearningValueError("decision scaler 'scale' must be positive")
        getattr(self, f"_check_{self.kind}")(c.size, d)
        return self

    # ------------------------------------------------------------------ per kind

    def _shape(self, key: str, shape: tuple, ndim: int | None = None) -> np.ndarray:
        a = np.asarray(self.arrays[key])
        ok = a.shape == shape if ndim is None else a.ndim == ndim
        if not ok:
            want = shape if ndim is None else f"{ndim}-D"
            raise LearningValueError(
                f"{self.kind} decision array {key!r} has shape {a.shape}, expected {want}"
            )
        return a

    def _gamma(self, required: bool) -> None:
        g = self.params.get("gamma")
        if required and (
            isinstance(g, bool) or not isinstance(g, int | float) or not math.isfinite(g) or g <= 0
        ):
            raise LearningValueError(f"{self.kind} decision 'gamma' must be > 0, got {g!r}")

    def _check_svc(self, nc: int, d: int) -> None:
        if nc < 2:
            raise LearningValueError("svc decision needs >= 2 classes")
        if self.params["kernel"] not in ("rbf", "linear"):
            raise LearningValueError(
                f"svc decision 'kernel' must be 'rbf' or 'linear', got {self.params['kernel']!r}"
            )
        self._gamma(self.params["kernel"] == "rbf")
        n_sup = self._shape("n_support", (nc,))
        if n_sup.dtype.kind not in "iu" or np.any(n_sup < 0):
            raise LearningValueError("svc decision 'n_support' must be counts >= 0")
        n_sv = int(n_sup.sum())
        self._shape("support_vectors", (n_sv, d))
        self._shape("dual_coef", (nc - 1, n_sv))
        self._shape("intercept", (nc * (nc - 1) // 2,))

    def _check_linear(self, nc: int, d: int) -> None:
        if nc < 2:
            raise LearningValueError("linear decision needs >= 2 classes")
        rows = 1 if nc == 2 else nc
        self._shape("coef", (rows, d))
        self._shape("intercept", (rows,))

    def _check_kernel_logit(self, nc: int, d: int) -> None:
        self._gamma(True)
        basis = self._shape("basis", (), ndim=2)
        if basis.shape[1] != d:
            raise LearningValueError(
                f"kernel_logit decision array 'basis' has {basis.shape[1]} columns, not {d}"
            )
        self._shape("coef", (basis.shape[0], nc))
        self._shape("intercept", (nc,))

    def _check_gmm(self, nc: int, d: int) -> None:
        cov = self.params["covariance_type"]
        if cov not in ("full", "diag"):
            raise LearningValueError(
                f"gmm decision 'covariance_type' must be 'full' or 'diag', got {cov!r}"
            )
        means = self._shape("means", (), ndim=2)
        k = means.shape[0]
        if means.shape[1] != d or k < 1:
            raise LearningValueError(f"gmm decision array 'means' has shape {means.shape}")
        pc = self._shape("precisions_cholesky", (k, d, d) if cov == "full" else (k, d))
        if cov == "diag" and np.any(pc <= 0):
            raise LearningValueError("gmm decision 'precisions_cholesky' must be positive")
        if cov == "full" and np.any(np.diagonal(pc, axis1=1, axis2=2) <= 0):
            raise LearningValueError("gmm decision 'precisions_cholesky' diagonals must be > 0")
        self._shape("log_weights", (k,))
        owner = self._shape("component_class", (k,))
        if owner.dtype.kind not in "iu" or not np.array_equal(np.unique(owner), np.arange(nc)):
            raise LearningValueError(
                f"gmm decision 'component_class' must give every class 0..{nc - 1} a component"
            )
        if np.any(np.diff(owner) < 0):
            raise LearningValueError("gmm decision components must be grouped by class")
        self._shape("class_log_prior", (nc,))

    def _check_constant(self, nc: int, d: int) -> None:
        if nc != 1:
            raise LearningValueError(f"constant decision has {nc} classes, not 1")


def svc_pair_weights(dual_coef, intercept, n_support, n_classes: int):
    """libsvm's one-vs-one decision as ``dec = W k + b`` over the kernel values ``k``.

    Parameters
    ----------
    dual_coef : ndarray, shape (n_classes - 1, n_sv)
    intercept : ndarray, shape (n_pairs,)
    n_support : ndarray, shape (n_classes,)
    n_classes : int

    Returns
    -------
    W : ndarray, shape (n_pairs, n_sv)
    b : ndarray, shape (n_pairs,)
        Pair ``p = (i, j)`` (``i < j``, in order) votes for ``i`` when ``dec[p] > 0``. For a
        binary problem scikit-learn's public ``dual_coef_``/``intercept_`` are libsvm's
        negated; the negation (exact in floating point) is undone here.
    """
    dual = np.asarray(dual_coef, dtype=float)
    intercept = np.asarray(intercept, dtype=float)
    starts = np.r_[0, np.cumsum(np.asarray(n_support, dtype=np.intp))]
    pairs = [(i, j) for i in range(n_classes) for j in range(i + 1, n_classes)]
    W = np.zeros((len(pairs), dual.shape[1]))
    if n_classes == 2:
        W[0] = -dual[0]
        return W, -intercept
    for p, (i, j) in enumerate(pairs):
        W[p, starts[i] : starts[i + 1]] = dual[j - 1, starts[i] : starts[i + 1]]
        W[p, starts[j] : starts[j + 1]] = dual[i, starts[j] : starts[j + 1]]
    return W, intercept.copy()

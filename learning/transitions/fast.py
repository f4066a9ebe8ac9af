"""Fast inference of the transition classifiers: plain numpy, one sample per call.

:func:`compile_fast` turns a fitted estimator (optionally a ``Pipeline`` of a
``StandardScaler`` and one of the supported classifiers) into a :class:`FastClassifier`: plain
numpy on the fitted parameters, one sample at a time, with pre-allocated buffers. It returns
exactly the decisions of the estimator's own ``predict`` (checked by the test-suite on 10⁴
random samples for every estimator). For the SVC it replicates libsvm: RBF kernel from the
support vectors, one-vs-one decision values from ``dual_coef_``/``intercept_``, voting with
ties to the lower class index, and the sign convention scikit-learn applies to binary problems.

The parameters come from :func:`learning.transitions.state.decision_state` (the numbers each
decision needs); :func:`fast_from_state` builds the fast path from such a state, which is how
a skill file's classifiers are rebuilt without scikit-learn.
"""

from __future__ import annotations

import numpy as np

from ..errors import LearningValueError
from .decision import DecisionState, svc_pair_weights
from .state import decision_state

__all__ = [
    "FastClassifier",
    "compile_fast",
    "constant_fast",
    "fast_from_arrays",
    "fast_from_state",
]


class FastClassifier:
    """Plain-numpy, one-sample inference on a fitted estimator's parameters.

    Build with :func:`compile_fast`. ``predict_one(x)`` returns the *index* into ``classes``
    (use ``classes[k]`` for the label); ``predict(X)`` is a loop over ``predict_one`` for
    checking. Instances hold pre-allocated buffers: use one instance per thread.

    Attributes
    ----------
    kind : str
    classes : ndarray, shape (n_classes,)
    n_features : int
    params : dict of str -> ndarray or float
        Everything needed to rebuild the instance (:meth:`to_arrays`, :func:`fast_from_arrays`).
    """

    kind = "abstract"

    def __init__(self, classes, n_features: int, params: dict, scaler=None) -> None:
        self.classes = np.asarray(classes)
        self.n_features = int(n_features)
        self.params = dict(params)
        self.scaler = (
            None
            if scaler is None
            else (np.asarray(scaler[0], dtype=float), np.asarray(scaler[1], dtype=float))
        )
        self._x = np.empty(self.n_features)
        self._setup()

    def _setup(self) -> None:  # pragma: no cover - overridden
        pass

    def _index(self, x: np.ndarray) -> int:  # pragma: no cover - overridden
        raise NotImplementedError

    def predict_one(self, x) -> int:
        """Index into ``classes`` of the decision for one sample ``x``, shape (n_features,)."""
        if self.scaler is not None:
            np.subtract(x, self.scaler[0], out=self._x)
            np.divide(self._x, self.scaler[1], out=self._x)
            return self._index(self._x)
        return self._index(x)

    def predict(self, X) -> np.ndarray:
        """Labels for each row of ``X``, shape (n_samples,)."""
        X = np.asarray(X, dtype=float)
        return self.classes[np.array([self.predict_one(x) for x in X], dtype=np.intp)]

    def to_arrays(self) -> dict:
        """Parameters as arrays (for saving)."""
        out = {k: np.asarray(v) for k, v in self.params.items()}
        if self.scaler is not None:
            out["scaler_mean"], out["scaler_scale"] = self.scaler
        return out


class _FastSVC(FastClassifier):
    """libsvm's one-vs-one RBF/linear SVC decision.

    RBF kernel as ``exp(2γ sv·x - γ|sv|² - γ|x|²)`` (one matrix-vector product instead of an
    ``(n_sv, d)`` temporary; it differs from libsvm's ``exp(-γ Σ (sv - x)²)`` by rounding
    only, ~1e-16 relative). Decision values of pair ``(i, j)`` from the dual coefficients,
    votes to ``i`` when > 0 (else ``j``), the lowest class index wins ties — as libsvm.
    """

    kind = "svc"

    def _setup(self) -> None:
        p = self.params
        sv = np.ascontiguousarray(p["support_vectors"], dtype=float)
        dual = np.asarray(p["dual_coef"], dtype=float)
        intercept = np.asarray(p["intercept"], dtype=float)
        n_support = np.asarray(p["n_support"], dtype=np.intp)
        nc = self.classes.size
        pairs = [(i, j) for i in range(nc) for j in range(i + 1, nc)]
        W, b = svc_pair_weights(dual, intercept, n_support, nc)
        self._gamma = float(p["gamma"])
        self._kernel = str(p["kernel"])
        if self._kernel == "rbf":
            self._A = np.ascontiguousarray(2.0 * self._gamma * sv)
            self._c = -self._gamma * np.einsum("ij,ij->i", sv, sv)
        else:
            self._A = sv
            self._c = np.zeros(sv.shape[0])
        self._W = np.ascontiguousarray(W)
        self._b = b
        # votes = base + (dec > 0) @ D: D[p] = e_i - e_j, base = Σ_p e_j (exact small integers)
        D = np.zeros((len(pairs), nc))
        base = np.zeros(nc)
        for p_, (i, j) in enumerate(pairs):
            D[p_, i] += 1.0
            D[p_, j] -= 1.0
            base[j] += 1.0
        self._D, self._base = D, base
        self._k = np.empty(sv.shape[0])
        self._dec = np.empty(len(pairs))
        self._pos = np.empty(len(pairs))
        self._votes = np.empty(nc)
        self._nc = nc

    def _index(self, x) -> int:
        k = self._k
        np.dot(self._A, x, out=k)
        if self._kernel == "rbf":
            k += self._c
            k -= self._gamma * np.dot(x, x)
            np.exp(k, out=k)
        dec = self._dec
        np.dot(self._W, k, out=dec)
        dec += self._b
        if self._nc == 2:
            return 0 if dec[0] > 0 else 1
        np.greater(dec, 0.0, out=self._pos)
        np.dot(self._pos, self._D, out=self._votes)
        self._votes += self._base
        return int(self._votes.argmax())


class _FastLinear(FastClassifier):
    """``argmax(coef x + intercept)``; binary: ``score > 0``."""

    kind = "linear"

    def _setup(self) -> None:
        self._coef = np.ascontiguousarray(self.params["coef"], dtype=float)
        self._icpt = np.asarray(self.params["intercept"], dtype=float).ravel()
        self._s = np.empty(self._coef.shape[0])
        self._binary = self._coef.shape[0] == 1

    def _index(self, x) -> int:
        np.dot(self._coef, x, out=self._s)
        self._s += self._icpt
        if self._binary:
            return 1 if self._s[0] > 0 else 0
        return int(np.argmax(self._s))


class _FastKernelLogit(FastClassifier):
    """``argmax(K(x, basis) α + b)`` with an RBF kernel (KLR and IVM).

    The kernel is computed as in :class:`_FastSVC` (``exp(2γ B x - γ|B|² - γ|x|²)``).
    """

    kind = "kernel_logit"

    def _setup(self) -> None:
        p = self.params
        basis = np.ascontiguousarray(p["basis"], dtype=float)
        self._gamma = float(p["gamma"])
        self._A = np.ascontiguousarray(2.0 * self._gamma * basis)
        self._c = -self._gamma * np.einsum("ij,ij->i", basis, basis)
        self._coefT = np.ascontiguousarray(np.asarray(p["coef"], dtype=float).T)
        self._icpt = np.asarray(p["intercept"], dtype=float)
        self._k = np.empty(basis.shape[0])
        self._f = np.empty(self._coefT.shape[0])

    def _index(self, x) -> int:
        k = self._k
        np.dot(self._A, x, out=k)
        k += self._c
        k -= self._gamma * np.dot(x, x)
        np.exp(k, out=k)
        np.dot(self._coefT, k, out=self._f)
        self._f += self._icpt
        return int(self._f.argmax())


class _FastGMM(FastClassifier):
    """Bayes decision over per-class Gaussian mixtures (scikit-learn's score_samples).

    ``log N(x | μ_k, Σ_k) = -0.5 (d log 2π + |x P_k - μ_k P_k|²) + log det P_k`` with ``P_k``
    the precision Cholesky factor (full) or ``Σ_k (μ² p) - 2 x (μ p) + x² p`` (diag), as in
    scikit-learn; all components of all classes are evaluated with one matrix product, then a
    max-shifted log-sum-exp per class plus the class log prior.
    """

    kind = "gmm"

    def _setup(self) -> None:
        p = self.params
        self._cov = str(p["covariance_type"])
        means = np.asarray(p["means"], dtype=float)  # (K, d) all components of all classes
        pc = np.asarray(p["precisions_cholesky"], dtype=float)
        logw = np.asarray(p["log_weights"], dtype=float)  # (K,)
        owner = np.asarray(p["component_class"], dtype=np.intp)  # (K,)
        self._prior = np.asarray(p["class_log_prior"], dtype=float)
        nc = self._prior.size
        K, d = means.shape
        order = np.argsort(owner, kind="stable")
        if not np.array_equal(order, np.arange(K)):
            raise LearningValueError("GMM components must be grouped by class")
        self._starts = np.r_[0, np.cumsum(np.bincount(owner, minlength=nc))][:-1]
        self._owner = owner
        if self._cov == "full":
            # y_k = x P_k - μ_k P_k for all k at once: x @ [P_1 | P_2 | ...]
            self._P = np.ascontiguousarray(pc.transpose(1, 0, 2).reshape(d, K * d))
            self._muP = np.einsum("kd,kde->ke", means, pc).ravel()
            self._y = np.empty(K * d)
            self._sum = np.kron(np.eye(K), np.ones(d))  # (K, K d): per-component sums
            logdet = np.sum(np.log(np.diagonal(pc, axis1=1, axis2=2)), axis=1)
        else:  # diag
            prec = pc**2
            self._c0 = np.sum(means**2 * prec, axis=1)
            self._mp2 = np.ascontiguousarray(-2.0 * means * prec)
            self._prec = np.ascontiguousarray(prec)
            self._x2 = np.empty(d)
            logdet = np.sum(np.log(pc), axis=1)
        self._offset = -0.5 * d * np.log(2 * np.pi) + logdet + logw
        self._lp = np.empty(K)
        self._m = np.empty(nc)
        self._j = np.empty(nc)

    def _index(self, x) -> int:
        lp = self._lp
        if self._cov == "full":
            y = self._y
            np.dot(x, self._P, out=y)
            y -= self._muP
            y *= y
            np.dot(self._sum, y, out=lp)
        else:
            np.multiply(x, x, out=self._x2)
            np.dot(self._prec, self._x2, out=lp)
            lp += self._mp2 @ x
            lp += self._c0
        lp *= -0.5
        lp += self._offset
        m = np.maximum.reduceat(lp, self._starts)
        lp -= m[self._owner]
        np.exp(lp, out=lp)
        j = np.add.reduceat(lp, self._starts)
        np.log(j, out=j)
        j += m
        j += self._prior
        return int(j.argmax())


class _FastConstant(FastClassifier):
    """A node whose classifier has a single class."""

    kind = "constant"

    def _index(self, x) -> int:
        return 0


_FAST_KINDS = {
    c.kind: c for c in (_FastSVC, _FastLinear, _FastKernelLogit, _FastGMM, _FastConstant)
}


def fast_from_arrays(kind: str, classes, n_features: int, arrays: dict) -> FastClassifier:
    """Rebuild a :class:`FastClassifier` from :meth:`FastClassifier.to_arrays` (for io)."""
    if kind not in _FAST_KINDS:
        raise LearningValueError(f"unknown fast-classifier kind {kind!r}")
    arrays = dict(arrays)
    scaler = None
    if "scaler_mean" in arrays:
        scaler = (arrays.pop("scaler_mean"), arrays.pop("scaler_scale"))
    params = {
        k: (v.item() if isinstance(v, np.ndarray) and v.ndim == 0 else v) for k, v in arrays.items()
    }
    return _FAST_KINDS[kind](classes, n_features, params, scaler)


def fast_from_state(state: DecisionState) -> FastClassifier:
    """The :class:`FastClassifier` of a :class:`~learning.transitions.decision.DecisionState`."""
    if state.kind not in _FAST_KINDS:
        raise LearningValueError(f"unknown fast-classifier kind {state.kind!r}")
    return _FAST_KINDS[state.kind](
        state.classes, state.n_features, {**state.arrays, **state.params}, state.scaler
    )


def compile_fast(estimator) -> FastClassifier:
    """Compile a fitted estimator into a :class:`FastClassifier`.

    Supported: everything :func:`learning.transitions.state.decision_state` supports —
    ``SVC`` (kernel ``"rbf"`` or ``"linear"``, ``break_ties=False``), ``LogisticRegression``
    (and any linear classifier with ``coef_``/``intercept_`` whose ``predict`` is
    ``LinearClassifierMixin.predict``), :class:`KernelLogisticRegression`,
    :class:`ImportVectorMachine`, :class:`GMMClassifier`, the restored ``SVCDecision`` /
    ``LinearDecision``, and a ``Pipeline`` of a ``StandardScaler`` followed by one of these.

    Raises
    ------
    LearningTypeError
        For an unsupported estimator.
    """
    return fast_from_state(decision_state(estimator))


def constant_fast(label, n_features: int) -> FastClassifier:
    """A :class:`FastClassifier` that always decides ``label``."""
    return _FastConstant(np.asarray([label]), n_features, {})

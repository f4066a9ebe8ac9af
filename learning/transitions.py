"""Transition behaviour (paper §3): one classifier per graph node, and fast inference.

At node ``n`` the classes are ``n`` itself and its successors; the inputs are only the features
of the MPs involved. Training data (see :func:`node_training_pieces`): for every transition
point (TP) of every outgoing transition, the samples from the previous TP to the next TP of
that demonstration, each labelled with the node active at that sample — the first part is the
node's own activation, the second part the successor's. Classes are *node indices*, so two
successors linked to the same MP stay distinct.

Estimators (all scikit-learn compatible; ``make_estimator(name)`` builds the defaults):

``"svm"``  :class:`sklearn.svm.SVC` (RBF kernel)
``"lr"``   :class:`sklearn.linear_model.LogisticRegression`
``"klr"``  :class:`KernelLogisticRegression` (all training points as basis, L-BFGS)
``"ivm"``  :class:`ImportVectorMachine` (Zhu & Hastie 2001: sparse KLR, greedy import points)
``"gmm"``  :class:`GMMClassifier` (one :class:`~sklearn.mixture.GaussianMixture` per class,
           Bayes decision)

Fast inference
--------------
:func:`compile_fast` turns a fitted estimator (optionally a ``Pipeline`` of a
``StandardScaler`` and one of the above) into a :class:`FastClassifier`: plain numpy on the
fitted parameters, one sample at a time, with pre-allocated buffers. It returns exactly the
decisions of the estimator's own ``predict`` (checked by the test-suite on 10⁴ random samples
for every estimator). For the SVC it replicates libsvm: RBF kernel from the support vectors,
one-vs-one decision values from ``dual_coef_``/``intercept_``, voting with ties to the lower
class index, and the sign convention scikit-learn applies to binary problems.

Regularisation of the kernel models
-----------------------------------
KLR and IVM minimise ``(1/n) Σ_i -log p(y_i | x_i) + (λ/2) Σ_c α_c^T K_SS α_c`` with
``λ = 1 / (C n)`` (so ``C`` plays the role it has in scikit-learn's ``LogisticRegression``),
a symmetric softmax over all classes, and an unregularised intercept per class.
"""

from __future__ import annotations

import numbers

import numpy as np
from scipy.optimize import minimize
from scipy.spatial.distance import cdist
from scipy.special import logsumexp
from sklearn.base import BaseEstimator, ClassifierMixin, clone
from sklearn.linear_model import LogisticRegression
from sklearn.mixture import GaussianMixture
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, validate_data

from .errors import LearningTypeError, LearningValueError

__all__ = [
    "ESTIMATORS",
    "FastClassifier",
    "GMMClassifier",
    "ImportVectorMachine",
    "KernelLogisticRegression",
    "compile_fast",
    "make_estimator",
    "node_training_pieces",
    "subsample_indices",
]


# --------------------------------------------------------------------------- kernel models


def _rbf(X: np.ndarray, Y: np.ndarray, gamma: float) -> np.ndarray:
    """RBF kernel from explicit squared differences, shape (n_X, n_Y)."""
    return np.exp(-gamma * cdist(X, Y, "sqeuclidean"))


def _resolve_gamma(gamma, X: np.ndarray) -> float:
    if gamma == "scale":
        var = X.var()
        return 1.0 / (X.shape[1] * var) if var > 0 else 1.0
    if isinstance(gamma, numbers.Real) and gamma > 0:
        return float(gamma)
    raise LearningValueError(f"gamma must be 'scale' or a positive number, got {gamma!r}")


def _one_hot(y_idx: np.ndarray, n_classes: int) -> np.ndarray:
    Y = np.zeros((y_idx.size, n_classes))
    Y[np.arange(y_idx.size), y_idx] = 1.0
    return Y


class _KernelLogitBase(ClassifierMixin, BaseEstimator):
    """Shared prediction and refit of the kernel logistic models (basis ``basis_``)."""

    @staticmethod
    def _objective(params, Phi, Y, lam):
        n, r = Phi.shape
        C = Y.shape[1]
        W = params[: r * C].reshape(r, C)
        b = params[r * C :]
        F = Phi @ W + b
        lse = logsumexp(F, axis=1)
        loss = float(np.mean(lse - np.sum(F * Y, axis=1)))
        P = np.exp(F - lse[:, None])
        R = (P - Y) / n
        gW = Phi.T @ R + lam * W
        return loss + 0.5 * lam * float(np.sum(W * W)), np.concatenate((gW.ravel(), R.sum(0)))

    def _refit(self, K_nS, K_SS, Y, lam, A0, b0):
        """Minimise the regularised NLL over (α, b) for a fixed basis.

        Solved in whitened coordinates: with ``K_SS = U Λ U^T`` (eigenvalues below
        ``1e-10 Λ_max`` dropped) and ``α = U Λ^{-1/2} w``, the penalty is ``||w||^2`` and the
        problem is a well-conditioned multinomial logistic regression on ``Φ = K_nS U Λ^{-1/2}``.
        """
        ev, U = np.linalg.eigh(K_SS)
        keep = ev > 1e-10 * max(ev.max(), 1e-300)
        ev, U = ev[keep], U[:, keep]
        T = U / np.sqrt(ev)
        Phi = K_nS @ T
        C = Y.shape[1]
        W0 = (U * np.sqrt(ev)).T @ A0
        r = Phi.shape[1]
        res = minimize(
            self._objective,
            np.concatenate((W0.ravel(), b0)),
            args=(Phi, Y, lam),
            jac=True,
            method="L-BFGS-B",
            options={"maxiter": self.max_iter, "gtol": self.tol},
        )
        W = res.x[: r * C].reshape(r, C)
        return T @ W, res.x[r * C :], float(res.fun)

    def _prepare(self, X, y):
        X, y = validate_data(self, X, y, dtype=np.float64)
        check_classification_targets(y)
        self.classes_, y_idx = np.unique(y, return_inverse=True)
        if self.classes_.size < 2:
            raise LearningValueError(
                f"{type(self).__name__} needs at least 2 classes, got {self.classes_.size}"
            )
        if not (isinstance(self.C, numbers.Real) and self.C > 0):
            raise LearningValueError(f"C must be a positive number, got {self.C!r}")
        self.gamma_ = _resolve_gamma(self.gamma, X)
        return X, y_idx

    def decision_function(self, X) -> np.ndarray:
        """Class scores ``f_c(x) = K(x, basis) α_c + b_c``, shape (n_samples, n_classes)."""
        check_is_fitted(self, "coef_")
        X = validate_data(self, X, dtype=np.float64, reset=False)
        return _rbf(X, self.basis_, self.gamma_) @ self.coef_ + self.intercept_

    def predict_proba(self, X) -> np.ndarray:
        """Softmax of :meth:`decision_function`, shape (n_samples, n_classes)."""
        F = self.decision_function(X)
        return np.exp(F - logsumexp(F, axis=1, keepdims=True))

    def predict(self, X) -> np.ndarray:
        """Class of highest score (first on ties), shape (n_samples,)."""
        return self.classes_[np.argmax(self.decision_function(X), axis=1)]


class KernelLogisticRegression(_KernelLogitBase):
    """Kernel logistic regression with an RBF kernel (multinomial, L2 in the RKHS).

    Parameters
    ----------
    C : float, default 1.0
        Inverse regularisation, ``λ = 1 / (C n)``.
    gamma : {"scale"} or float, default "scale"
        RBF width; ``"scale"`` is ``1 / (n_features X.var())`` as in SVC.
    max_samples : int, default 1000
        The basis is the training set, subsampled (seeded, stratified) to at most this many
        points to bound the ``O(n^2)`` kernel.
    max_iter : int, default 500
    tol : float, default 1e-6
    random_state : int, default 0

    Attributes
    ----------
    classes_ : ndarray, shape (n_classes,)
    basis_ : ndarray, shape (n_basis, n_features)
    coef_ : ndarray, shape (n_basis, n_classes)
    intercept_ : ndarray, shape (n_classes,)
    gamma_ : float
    """

    def __init__(
        self, C=1.0, gamma="scale", max_samples=1000, max_iter=500, tol=1e-6, random_state=0
    ):
        self.C = C
        self.gamma = gamma
        self.max_samples = max_samples
        self.max_iter = max_iter
        self.tol = tol
        self.random_state = random_state

    def fit(self, X, y) -> KernelLogisticRegression:
        X, y_idx = self._prepare(X, y)
        idx = subsample_indices(y_idx, self.max_samples, self.random_state)
        X, y_idx = X[idx], y_idx[idx]
        n = X.shape[0]
        C = self.classes_.size
        K = _rbf(X, X, self.gamma_)
        Y = _one_hot(y_idx, C)
        lam = 1.0 / (self.C * n)
        prior = np.log(np.maximum(Y.mean(axis=0), 1e-12))
        A, b, self.objective_ = self._refit(K, K, Y, lam, np.zeros((n, C)), prior - prior.mean())
        self.basis_, self.coef_, self.intercept_ = X, A, b
        return self


class ImportVectorMachine(_KernelLogitBase):
    """Import vector machine (Zhu & Hastie 2001): sparse kernel logistic regression.

    Greedy forward selection of *import points* ``S`` from the training set. Each step scores
    every candidate ``x_l`` by the decrease of the regularised negative log-likelihood ``H``
    that one Newton step on its new coefficients ``α_l`` (all classes, diagonal Hessian, the
    other coefficients fixed) would give, ``Σ_c g_lc² / (2 h_lc)``, adds the best one, and
    refits all coefficients of ``S`` (L-BFGS, warm start). It stops when
    ``|H_k - H_{k-1}| / |H_k| < tol`` (Zhu & Hastie's rule with ``Δk = 1``) or at
    ``max_imports``.

    Deviation from Zhu & Hastie: they evaluate every candidate with a full (multi-step) fit;
    the one-step Newton score is an approximation of that decrease that makes each step cost
    ``O(n n_candidates n_classes)`` instead of a full fit per candidate. The decision rule and
    objective are theirs.

    Parameters
    ----------
    C : float, default 1.0
        Inverse regularisation, ``λ = 1 / (C n)``.
    gamma : {"scale"} or float, default "scale"
    max_imports : int, default 50
    tol : float, default 1e-3
        Relative change of ``H`` below which the selection stops (ε of the paper).
    n_candidates : int or None, default None
        Candidates scored per step (a seeded random subset); ``None`` scores all.
    max_samples : int, default 1000
        Training set subsampled (seeded, stratified) to at most this many points.
    max_iter : int, default 200
        L-BFGS iterations per refit.
    random_state : int, default 0

    Attributes
    ----------
    classes_, basis_ (the import points, shape (n_imports, n_features)), coef_, intercept_,
    gamma_, import_indices_ (indices into the (subsampled) training set), objective_path_
    """

    def __init__(
        self,
        C=1.0,
        gamma="scale",
        max_imports=50,
        tol=1e-3,
        n_candidates=None,
        max_samples=1000,
        max_iter=200,
        random_state=0,
    ):
        self.C = C
        self.gamma = gamma
        self.max_imports = max_imports
        self.tol = tol
        self.n_candidates = n_candidates
        self.max_samples = max_samples
        self.max_iter = max_iter
        self.random_state = random_state

    def fit(self, X, y) -> ImportVectorMachine:
        X, y_idx = self._prepare(X, y)
        if not (isinstance(self.max_imports, numbers.Integral) and self.max_imports >= 1):
            raise LearningValueError(f"max_imports must be an int >= 1, got {self.max_imports!r}")
        idx = subsample_indices(y_idx, self.max_samples, self.random_state)
        X, y_idx = X[idx], y_idx[idx]
        rng = np.random.default_rng(self.random_state)
        n = X.shape[0]
        C = self.classes_.size
        Y = _one_hot(y_idx, C)
        lam = 1.0 / (self.C * n)
        K = _rbf(X, X, self.gamma_)  # candidates are the training points
        diagK = np.ones(n)
        prior = np.log(np.maximum(Y.mean(axis=0), 1e-12))
        b = prior - prior.mean()
        S: list[int] = []
        A = np.zeros((0, C))
        F = np.broadcast_to(b, (n, C))
        H = float(np.mean(logsumexp(F, axis=1) - np.sum(F * Y, axis=1)))
        path = [H]
        remaining = np.ones(n, dtype=bool)
        for _ in range(min(self.max_imports, n)):
            P = np.exp(F - logsumexp(F, axis=1, keepdims=True))
            R = (P - Y) / n
            W = P * (1.0 - P) / n
            cand = np.flatnonzero(remaining)
            if self.n_candidates is not None and cand.size > self.n_candidates:
                cand = np.sort(rng.choice(cand, size=self.n_candidates, replace=False))
            Kc = K[:, cand]  # (n, n_cand)
            g = Kc.T @ R  # (n_cand, C)
            if S:
                g += lam * (K[np.ix_(cand, S)] @ A)
            h = (Kc * Kc).T @ W + lam * diagK[cand][:, None]
            score = np.sum(g * g / (2.0 * h), axis=1)
            best = int(np.argmax(score))
            l = int(cand[best])
            S.append(l)
            remaining[l] = False
            A0 = np.vstack((A, -g[best] / h[best]))
            K_nS = K[:, S]
            A, b, H_new = self._refit(K_nS, K[np.ix_(S, S)], Y, lam, A0, b)
            F = K_nS @ A + b
            path.append(H_new)
            if abs(H_new - H) / max(abs(H_new), 1e-300) < self.tol:
                H = H_new
                break
            H = H_new
        self.import_indices_ = np.asarray(S, dtype=np.intp)
        self.basis_ = X[S]
        self.coef_ = A
        self.intercept_ = b
        self.objective_path_ = np.asarray(path)
        self.objective_ = H
        return self


# --------------------------------------------------------------------------- GMM classifier


class GMMClassifier(ClassifierMixin, BaseEstimator):
    """One Gaussian mixture per class and the Bayes decision.

    ``predict(x) = argmax_c [log p(x | c) + log P(c)]`` with ``log p(x | c)`` the class
    mixture's ``score_samples`` and ``P(c)`` the class frequency in the training data.

    Parameters
    ----------
    n_components : int, default 2
        Components per class (reduced to the number of samples of a small class).
    covariance_type : {"full", "diag"}, default "full"
    reg_covar : float, default 1e-6
    max_iter : int, default 100
    random_state : int, default 0

    Attributes
    ----------
    classes_ : ndarray, shape (n_classes,)
    mixtures_ : list of GaussianMixture
    class_log_prior_ : ndarray, shape (n_classes,)
    """

    def __init__(
        self, n_components=2, covariance_type="full", reg_covar=1e-6, max_iter=100, random_state=0
    ):
        self.n_components = n_components
        self.covariance_type = covariance_type
        self.reg_covar = reg_covar
        self.max_iter = max_iter
        self.random_state = random_state

    def fit(self, X, y) -> GMMClassifier:
        X, y = validate_data(self, X, y, dtype=np.float64)
        check_classification_targets(y)
        if self.covariance_type not in ("full", "diag"):
            raise LearningValueError(
                f"covariance_type must be 'full' or 'diag', got {self.covariance_type!r}"
            )
        self.classes_, y_idx = np.unique(y, return_inverse=True)
        counts = np.bincount(y_idx, minlength=self.classes_.size)
        self.class_log_prior_ = np.log(counts / counts.sum())
        self.mixtures_ = []
        for c in range(self.classes_.size):
            Xc = X[y_idx == c]
            gm = GaussianMixture(
                n_components=max(1, min(self.n_components, Xc.shape[0])),
                covariance_type=self.covariance_type,
                reg_covar=self.reg_covar,
                max_iter=self.max_iter,
                random_state=self.random_state,
            )
            self.mixtures_.append(gm.fit(Xc))
        return self

    def _joint_log_likelihood(self, X) -> np.ndarray:
        check_is_fitted(self, "mixtures_")
        X = validate_data(self, X, dtype=np.float64, reset=False)
        return np.column_stack([gm.score_samples(X) for gm in self.mixtures_]) + (
            self.class_log_prior_
        )

    def predict_proba(self, X) -> np.ndarray:
        J = self._joint_log_likelihood(X)
        return np.exp(J - logsumexp(J, axis=1, keepdims=True))

    def predict(self, X) -> np.ndarray:
        return self.classes_[np.argmax(self._joint_log_likelihood(X), axis=1)]


# --------------------------------------------------------------------------- factory


ESTIMATORS = ("svm", "lr", "klr", "ivm", "gmm")


def make_estimator(name: str, random_state: int = 0, **params) -> BaseEstimator:
    """A fresh estimator by short name (``"svm" | "lr" | "klr" | "ivm" | "gmm"``).

    ``params`` override the defaults: SVC(kernel="rbf", C=10, gamma="scale"),
    LogisticRegression(C=10, max_iter=1000), KLR(C=10), IVM(C=10), GMM(n_components=2).
    """
    if not isinstance(name, str):
        raise LearningTypeError(f"classifier name must be a str, got {type(name).__name__}")
    key = name.lower()
    if key == "svm":
        return SVC(
            **{"kernel": "rbf", "C": 10.0, "gamma": "scale", "random_state": random_state, **params}
        )
    if key == "lr":
        return LogisticRegression(**{"C": 10.0, "max_iter": 1000, **params})
    if key == "klr":
        return KernelLogisticRegression(**{"C": 10.0, "random_state": random_state, **params})
    if key == "ivm":
        return ImportVectorMachine(**{"C": 10.0, "random_state": random_state, **params})
    if key == "gmm":
        return GMMClassifier(**{"n_components": 2, "random_state": random_state, **params})
    raise LearningValueError(f"unknown classifier {name!r}; choose one of {ESTIMATORS}")


# --------------------------------------------------------------------------- training data


def node_training_pieces(graph, node: int) -> list[tuple[int, int, int]]:
    """Which activations train the classifier of ``node`` (paper §3).

    For every outgoing transition ``node -> j`` observed at activation ``k`` of demonstration
    ``d`` (``walks[d][k] == node``, ``walks[d][k+1] == j``), activations ``k`` (class ``node``)
    and ``k + 1`` (class ``j``) are used: the samples from the previous to the next TP.

    Parameters
    ----------
    graph : SequenceGraph
    node : int

    Returns
    -------
    list of (demonstration, activation, class node)
        Without duplicates, in order.
    """
    out: list[tuple[int, int, int]] = []
    seen = set()
    for d, w in enumerate(graph.walks):
        for k in range(len(w) - 1):
            if w[k] == node and w[k + 1] != node:
                for piece in ((d, k, node), (d, k + 1, w[k + 1])):
                    if piece not in seen:
                        seen.add(piece)
                        out.append(piece)
    return out


def subsample_indices(y, max_samples: int | None, random_state: int = 0) -> np.ndarray:
    """Seeded, class-stratified subsample of at most ``max_samples`` indices (sorted).

    Every class keeps at least one sample; classes are reduced in proportion to their size.
    ``None`` or a large enough limit returns all indices.
    """
    y = np.asarray(y)
    n = y.size
    if max_samples is None or n <= max_samples:
        return np.arange(n)
    if max_samples < 1:
        raise LearningValueError(f"max_samples must be >= 1, got {max_samples}")
    rng = np.random.default_rng(random_state)
    keep = []
    classes = np.unique(y)
    for c in classes:
        idx = np.flatnonzero(y == c)
        k = max(1, round(max_samples * idx.size / n))
        keep.append(idx if k >= idx.size else rng.choice(idx, size=k, replace=False))
    return np.sort(np.concatenate(keep))


# --------------------------------------------------------------------------- fast inference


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
        Everything needed to rebuild the instance (used by :mod:`learning.io`).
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
        starts = np.r_[0, np.cumsum(n_support)]
        pairs = [(i, j) for i in range(nc) for j in range(i + 1, nc)]
        W = np.zeros((len(pairs), sv.shape[0]))
        if nc == 2:
            # scikit-learn negates dual_coef_/intercept_ of binary problems: libsvm's decision
            # value is the negated public one. Negation is exact in floating point.
            W[0] = -dual[0]
            b = -intercept
        else:
            for p_, (i, j) in enumerate(pairs):
                W[p_, starts[i] : starts[i + 1]] = dual[j - 1, starts[i] : starts[i + 1]]
                W[p_, starts[j] : starts[j + 1]] = dual[i, starts[j] : starts[j + 1]]
            b = intercept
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


def compile_fast(estimator) -> FastClassifier:
    """Compile a fitted estimator into a :class:`FastClassifier`.

    Supported: ``SVC`` (kernel ``"rbf"`` or ``"linear"``, ``break_ties=False``),
    ``LogisticRegression`` (and any linear classifier with ``coef_``/``intercept_`` whose
    ``predict`` is ``LinearClassifierMixin.predict``), :class:`KernelLogisticRegression`,
    :class:`ImportVectorMachine`, :class:`GMMClassifier`, and a ``Pipeline`` of a
    ``StandardScaler`` followed by one of these.

    Raises
    ------
    LearningTypeError
        For an unsupported estimator.
    """
    scaler = None
    est = estimator
    if isinstance(est, Pipeline):
        steps = [s for _, s in est.steps if s != "passthrough"]
        if len(steps) == 2 and isinstance(steps[0], StandardScaler):
            sc = steps[0]
            mean = sc.mean_ if sc.with_mean else np.zeros(sc.n_features_in_)
            scale = sc.scale_ if sc.with_std else np.ones(sc.n_features_in_)
            scaler = (mean.copy(), scale.copy())
            est = steps[1]
        elif len(steps) == 1:
            est = steps[0]
        else:
            raise LearningTypeError(
                "compile_fast supports a Pipeline of (StandardScaler, classifier) only"
            )
    check_is_fitted(est)
    nf = int(est.n_features_in_)
    if isinstance(est, SVC):
        if est.kernel not in ("rbf", "linear"):
            raise LearningTypeError(f"compile_fast: SVC kernel {est.kernel!r} is not supported")
        if est.break_ties and len(est.classes_) > 2:
            raise LearningTypeError("compile_fast: SVC(break_ties=True) is not supported")
        params = {
            "support_vectors": est.support_vectors_,
            "dual_coef": est.dual_coef_,
            "intercept": est.intercept_,
            "n_support": est.n_support_,
            "gamma": float(est._gamma),  # resolved value of gamma="scale"/"auto"
            "kernel": est.kernel,
        }
        return _FastSVC(est.classes_, nf, params, scaler)
    if isinstance(est, _KernelLogitBase):
        params = {
            "basis": est.basis_,
            "coef": est.coef_,
            "intercept": est.intercept_,
            "gamma": est.gamma_,
        }
        return _FastKernelLogit(est.classes_, nf, params, scaler)
    if isinstance(est, GMMClassifier):
        means, pcs, logw, owner = [], [], [], []
        for c, gm in enumerate(est.mixtures_):
            means.append(gm.means_)
            pcs.append(gm.precisions_cholesky_)
            logw.append(np.log(gm.weights_))
            owner.append(np.full(gm.means_.shape[0], c))
        params = {
            "covariance_type": est.covariance_type,
            "means": np.concatenate(means),
            "precisions_cholesky": np.concatenate(pcs),
            "log_weights": np.concatenate(logw),
            "component_class": np.concatenate(owner),
            "class_log_prior": est.class_log_prior_,
        }
        return _FastGMM(est.classes_, nf, params, scaler)
    if hasattr(est, "coef_") and hasattr(est, "intercept_") and hasattr(est, "classes_"):
        params = {"coef": np.atleast_2d(est.coef_), "intercept": np.atleast_1d(est.intercept_)}
        return _FastLinear(est.classes_, nf, params, scaler)
    raise LearningTypeError(f"compile_fast: unsupported estimator {type(est).__name__}")


def constant_fast(label, n_features: int) -> FastClassifier:
    """A :class:`FastClassifier` that always decides ``label``."""
    return _FastConstant(np.asarray([label]), n_features, {})


def clone_estimator(est):
    """``sklearn.base.clone`` (re-exported for the skill)."""
    return clone(est)

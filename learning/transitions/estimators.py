"""Transition classifiers (paper §3): the package's own estimators and the factory.

Estimators (all scikit-learn compatible; ``make_estimator(name)`` builds the defaults):

``"svm"``  :class:`sklearn.svm.SVC` (RBF kernel)
``"lr"``   :class:`sklearn.linear_model.LogisticRegression`
``"klr"``  :class:`KernelLogisticRegression` (all training points as basis, L-BFGS)
``"ivm"``  :class:`ImportVectorMachine` (Zhu & Hastie 2001: sparse KLR, greedy import points)
``"gmm"``  :class:`GMMClassifier` (one :class:`~sklearn.mixture.GaussianMixture` per class,
           Bayes decision)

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
from sklearn.svm import SVC
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, validate_data

from ..errors import LearningTypeError, LearningValueError
from .decision import DecisionState
from .training import subsample_indices

__all__ = [
    "ESTIMATORS",
    "ConstantClassifier",
    "GMMClassifier",
    "ImportVectorMachine",
    "KernelLogisticRegression",
    "clone_estimator",
    "make_estimator",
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

    def decision_state(self) -> DecisionState:
        """The numbers :meth:`predict` uses (kind ``"kernel_logit"``)."""
        check_is_fitted(self, "coef_")
        return DecisionState(
            "kernel_logit",
            np.asarray(self.classes_),
            int(self.n_features_in_),
            {"basis": self.basis_, "coef": self.coef_, "intercept": self.intercept_},
            {"gamma": float(self.gamma_)},
            estimator=type(self).__name__,
            estimator_params=self.get_params(deep=False),
        )

    @classmethod
    def from_decision_state(cls, state: DecisionState):
        """A fitted instance whose :meth:`predict` is the stored decision.

        Fit diagnostics (``objective_``, IVM's ``import_indices_`` and ``objective_path_``)
        are not part of the decision and are not restored.
        """
        est = cls(**state.estimator_params)
        a = state.arrays
        est.classes_ = np.asarray(state.classes)
        est.n_features_in_ = int(state.n_features)
        est.basis_ = np.asarray(a["basis"], dtype=float)
        est.coef_ = np.asarray(a["coef"], dtype=float)
        est.intercept_ = np.asarray(a["intercept"], dtype=float)
        est.gamma_ = float(state.params["gamma"])
        return est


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
    class_log_prior_ : ndarray, shape (n_classes,)
    means_ : ndarray, shape (n_components_total, n_features)
        Every component of every class, grouped by class.
    precisions_cholesky_ : ndarray, shape (n_components_total, n_features, n_features) or
        (n_components_total, n_features) for ``"diag"``
    log_weights_ : ndarray, shape (n_components_total,)
        Log mixture weight of each component within its class.
    component_class_ : ndarray, shape (n_components_total,)
        Class index of each component.
    mixtures_ : list of GaussianMixture
        The fitted mixtures (only after :meth:`fit` in this process; a classifier restored
        with :meth:`from_decision_state` has the arrays above, which are all ``predict``
        uses).

    Notes
    -----
    ``log p(x | c)`` is computed from the arrays above in numpy, with scikit-learn's
    formulas (``GaussianMixture.score_samples``), so a restored classifier decides exactly as
    the fitted one without depending on scikit-learn's internals.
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
        self.means_ = np.concatenate([gm.means_ for gm in self.mixtures_])
        self.precisions_cholesky_ = np.concatenate(
            [gm.precisions_cholesky_ for gm in self.mixtures_]
        )
        self.log_weights_ = np.concatenate([np.log(gm.weights_) for gm in self.mixtures_])
        self.component_class_ = np.concatenate(
            [np.full(gm.means_.shape[0], c, dtype=np.intp) for c, gm in enumerate(self.mixtures_)]
        )
        return self

    def _joint_log_likelihood(self, X) -> np.ndarray:
        """``log p(x | c) + log P(c)``, shape (n_samples, n_classes)."""
        check_is_fitted(self, "means_")
        X = validate_data(self, X, dtype=np.float64, reset=False)
        means, pc = self.means_, self.precisions_cholesky_
        n_comp, d = means.shape
        if self.covariance_type == "full":
            log_prob = np.empty((X.shape[0], n_comp))
            for k in range(n_comp):
                y = X @ pc[k] - means[k] @ pc[k]
                log_prob[:, k] = np.sum(np.square(y), axis=1)
            log_det = np.sum(np.log(pc.reshape(n_comp, -1)[:, :: d + 1]), axis=1)
        else:
            prec = pc**2
            log_prob = (
                np.sum(means**2 * prec, 1) - 2.0 * (X @ (means * prec).T) + (X**2 @ prec.T)
            )
            log_det = np.sum(np.log(pc), axis=1)
        weighted = -0.5 * (d * np.log(2 * np.pi) + log_prob) + log_det + self.log_weights_
        J = np.empty((X.shape[0], self.classes_.size))
        for c in range(self.classes_.size):
            J[:, c] = logsumexp(weighted[:, self.component_class_ == c], axis=1)
        return J + self.class_log_prior_

    def predict_proba(self, X) -> np.ndarray:
        J = self._joint_log_likelihood(X)
        return np.exp(J - logsumexp(J, axis=1, keepdims=True))

    def predict(self, X) -> np.ndarray:
        return self.classes_[np.argmax(self._joint_log_likelihood(X), axis=1)]

    def decision_state(self) -> DecisionState:
        """The numbers :meth:`predict` uses (kind ``"gmm"``)."""
        check_is_fitted(self, "means_")
        return DecisionState(
            "gmm",
            np.asarray(self.classes_),
            int(self.n_features_in_),
            {
                "means": self.means_,
                "precisions_cholesky": self.precisions_cholesky_,
                "log_weights": self.log_weights_,
                "component_class": self.component_class_,
                "class_log_prior": self.class_log_prior_,
            },
            {"covariance_type": str(self.covariance_type)},
            estimator=type(self).__name__,
            estimator_params=self.get_params(deep=False),
        )

    @classmethod
    def from_decision_state(cls, state: DecisionState) -> GMMClassifier:
        """A fitted instance (without ``mixtures_``) whose :meth:`predict` is the decision."""
        params = dict(state.estimator_params)
        params["covariance_type"] = state.params["covariance_type"]
        est = cls(**params)
        a = state.arrays
        est.classes_ = np.asarray(state.classes)
        est.n_features_in_ = int(state.n_features)
        est.means_ = np.asarray(a["means"], dtype=float)
        est.precisions_cholesky_ = np.asarray(a["precisions_cholesky"], dtype=float)
        est.log_weights_ = np.asarray(a["log_weights"], dtype=float)
        est.component_class_ = np.asarray(a["component_class"], dtype=np.intp)
        est.class_log_prior_ = np.asarray(a["class_log_prior"], dtype=float)
        return est


class ConstantClassifier(ClassifierMixin, BaseEstimator):
    """The classifier of a node whose training data has a single class.

    Parameters
    ----------
    label : int
        The only class.
    n_features : int, default 0
        Inputs expected (for :meth:`decision_state`).
    """

    def __init__(self, label=0, n_features=0):
        self.label = label
        self.n_features = n_features

    @property
    def classes_(self) -> np.ndarray:
        return np.asarray([self.label])

    def fit(self, X, y=None) -> ConstantClassifier:
        return self

    def predict(self, X) -> np.ndarray:
        """``label`` for every row, shape (n_samples,)."""
        return np.full(np.asarray(X).shape[0], self.label)

    def decision_state(self) -> DecisionState:
        return DecisionState(
            "constant",
            self.classes_,
            int(self.n_features),
            estimator=type(self).__name__,
            estimator_params=self.get_params(deep=False),
        )

    @classmethod
    def from_decision_state(cls, state: DecisionState) -> ConstantClassifier:
        return cls(int(np.asarray(state.classes)[0]), int(state.n_features))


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


def clone_estimator(est):
    """``sklearn.base.clone`` (re-exported for the skill)."""
    return clone(est)

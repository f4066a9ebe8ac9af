"""Decision states: every classifier as the numbers its decision needs, and back."""

import json

import numpy as np
import pytest
from scipy.special import logsumexp
from sklearn.linear_model import LogisticRegression
from sklearn.pipeline import Pipeline, make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC

from learning.errors import LearningTypeError, LearningValueError
from learning.transitions import (
    ESTIMATORS,
    DecisionState,
    GMMClassifier,
    LinearDecision,
    SVCDecision,
    compile_fast,
    decision_state,
    estimator_from_spec,
    estimator_from_state,
    estimator_spec,
    fast_from_state,
    make_estimator,
)


def blobs(n_classes, n=300, d=3, seed=0, spread=1.0):
    rng = np.random.default_rng(seed)
    centres = rng.normal(0, 2.0, (n_classes, d))
    y = rng.integers(0, n_classes, n)
    return centres[y] + rng.normal(0, spread, (n, d)), y * 2 + 3


def _fitted(name, n_classes, seed):
    X, y = blobs(n_classes, seed=seed)
    est = make_estimator(name, max_samples=300) if name in ("klr", "ivm") else make_estimator(name)
    return est.fit(X, y)


@pytest.mark.parametrize("n_classes", [2, 3, 4])
@pytest.mark.parametrize("name", ESTIMATORS)
def test_restored_estimator_and_fast_path_decide_as_the_original(name, n_classes):
    est = _fitted(name, n_classes, seed=n_classes)
    state = decision_state(est).validate()
    restored = estimator_from_state(state)
    Xt = np.random.default_rng(20 + n_classes).normal(0, 3.0, (10_000, 3))
    expected = est.predict(Xt)
    assert len(np.unique(expected)) == n_classes
    np.testing.assert_array_equal(restored.predict(Xt), expected)
    np.testing.assert_array_equal(fast_from_state(state).predict(Xt), expected)
    # a restored estimator gives the same state back
    again = decision_state(restored)
    assert again.kind == state.kind and again.estimator == state.estimator
    for k in state.arrays:
        np.testing.assert_array_equal(again.arrays[k], state.arrays[k])


def test_sklearn_classes_come_back_as_restored_decisions_and_cannot_be_refitted():
    X, y = blobs(3)
    svc = estimator_from_state(decision_state(SVC(C=3.0, kernel="linear").fit(X, y)))
    lr = estimator_from_state(decision_state(LogisticRegression().fit(X, y)))
    assert isinstance(svc, SVCDecision) and svc.original_params_["C"] == 3.0
    assert isinstance(lr, LinearDecision) and lr.original_estimator_ == "LogisticRegression"
    with pytest.raises(LearningTypeError, match="cannot be fitted"):
        svc.fit(X, y)
    Xt = np.random.default_rng(1).normal(0, 3, (2000, 3))
    np.testing.assert_array_equal(svc.predict(Xt), SVC(C=3.0, kernel="linear").fit(X, y).predict(Xt))


def test_restored_pipeline_keeps_scaler_and_step_names():
    X, y = blobs(3, seed=5)
    X = X * [100.0, 0.01, 1.0] + 50
    pipe = make_pipeline(StandardScaler(), SVC(C=3.0)).fit(X, y)
    restored = estimator_from_state(decision_state(pipe))
    assert isinstance(restored, Pipeline)
    assert [n for n, _ in restored.steps] == ["standardscaler", "svc"]
    Xt = np.random.default_rng(6).normal(50, [300, 0.03, 3], (10_000, 3))
    np.testing.assert_array_equal(restored.predict(Xt), pipe.predict(Xt))
    np.testing.assert_array_equal(compile_fast(restored).predict(Xt), pipe.predict(Xt))


@pytest.mark.parametrize("cov", ["full", "diag"])
def test_gmm_numpy_likelihood_equals_the_mixtures_score_samples(cov):
    X, y = blobs(3, seed=11)
    est = GMMClassifier(covariance_type=cov, n_components=3).fit(X, y)
    Xt = np.random.default_rng(12).normal(0, 4, (5000, 3))
    J = np.column_stack([gm.score_samples(Xt) for gm in est.mixtures_]) + est.class_log_prior_
    P = np.exp(J - logsumexp(J, axis=1, keepdims=True))
    np.testing.assert_allclose(est.predict_proba(Xt), P, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(est.predict(Xt), est.classes_[np.argmax(J, axis=1)])


def _svc_state():
    X, y = blobs(3)
    return decision_state(SVC().fit(X, y))


def _with(state, **changes):
    f = {k: getattr(state, k) for k in DecisionState.__dataclass_fields__}
    f.update(changes)
    return DecisionState(**f)


@pytest.mark.parametrize(
    "change, match",
    [
        ({"kind": "tree"}, "kind 'tree'"),
        ({"classes": np.array([1.5, 2.5, 3.5])}, "'classes' must be"),
        ({"classes": np.array([1, 1, 2])}, "repeated"),
        ({"n_features": -1}, "'n_features'"),
        ({"params": {"kernel": "poly", "gamma": 1.0}}, "'kernel'"),
        ({"params": {"kernel": "rbf", "gamma": 0.0}}, "'gamma' must be > 0"),
        ({"params": {"kernel": "rbf"}}, "lacks parameter 'gamma'"),
        ({"scaler": (np.zeros(3), np.zeros(3))}, "'scale' must be positive"),
        ({"scaler": (np.zeros(2), np.ones(2))}, "scaler 'mean'"),
    ],
)
def test_validate_names_the_wrong_field(change, match):
    with pytest.raises(LearningValueError, match=match):
        _with(_svc_state(), **change).validate()


@pytest.mark.parametrize("key", ["support_vectors", "dual_coef", "intercept", "n_support"])
def test_validate_names_a_missing_or_misshapen_array(key):
    st = _svc_state()
    arrays = dict(st.arrays)
    del arrays[key]
    with pytest.raises(LearningValueError, match=f"lacks array '{key}'"):
        _with(st, arrays=arrays).validate()
    arrays = dict(st.arrays, **{key: np.zeros((1, 1, 1))})
    with pytest.raises(LearningValueError, match=f"'{key}' has shape"):
        _with(st, arrays=arrays).validate()
    arrays = dict(st.arrays, **{key: np.full(st.arrays[key].shape, np.nan)})
    with pytest.raises(LearningValueError, match=f"'{key}'"):
        _with(st, arrays=arrays).validate()


def test_estimator_spec_round_trips_as_json():
    for est in (
        SVC(C=3.0, gamma=0.2),
        LogisticRegression(C=0.5, max_iter=50),
        make_estimator("ivm", max_imports=7),
        GMMClassifier(covariance_type="diag"),
        Pipeline([("s", StandardScaler(with_mean=False)), ("c", make_estimator("klr"))]),
    ):
        spec = json.loads(json.dumps(estimator_spec(est)))
        back = estimator_from_spec(spec)
        assert type(back) is type(est)
        assert repr(back) == repr(est)


def test_estimator_spec_refuses_unknown_classes_and_non_json_params():
    from sklearn.tree import DecisionTreeClassifier

    with pytest.raises(LearningTypeError, match="cannot store classifier .*DecisionTreeClassifier"):
        estimator_spec(DecisionTreeClassifier())
    with pytest.raises(LearningTypeError, match="hyperparameter 'class_weight'"):
        estimator_spec(SVC(class_weight={0: 2.0}))
    with pytest.raises(LearningValueError, match="not allowed"):
        estimator_from_spec({"class": "DecisionTreeClassifier", "params": {}})
    with pytest.raises(LearningValueError, match="no hyperparameter 'bogus'"):
        estimator_from_spec({"class": "SVC", "params": {"bogus": 1}})

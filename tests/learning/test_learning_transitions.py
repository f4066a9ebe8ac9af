"""Transition classifiers: estimators, fast inference path, training data selection."""

import numpy as np
import pytest
from sklearn.linear_model import LogisticRegression
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC

from learning.errors import LearningTypeError, LearningValueError
from learning.graph import global_graph
from learning.transitions import (
    ESTIMATORS,
    GMMClassifier,
    ImportVectorMachine,
    KernelLogisticRegression,
    compile_fast,
    fast_from_arrays,
    make_estimator,
    node_training_pieces,
    subsample_indices,
)


def blobs(n_classes, n=300, d=3, seed=0, spread=1.0):
    rng = np.random.default_rng(seed)
    centres = rng.normal(0, 2.0, (n_classes, d))
    y = rng.integers(0, n_classes, n)
    X = centres[y] + rng.normal(0, spread, (n, d))
    return X, y * 2 + 3  # labels that are not 0..k-1


@pytest.mark.parametrize("n_classes", [2, 3, 4])
@pytest.mark.parametrize("name", ESTIMATORS)
def test_fast_path_equals_predict_on_random_samples(name, n_classes):
    X, y = blobs(n_classes, seed=n_classes)
    est = make_estimator(name, max_samples=300) if name in ("klr", "ivm") else make_estimator(name)
    est.fit(X, y)
    fast = compile_fast(est)
    rng = np.random.default_rng(10 + n_classes)
    Xt = rng.normal(0, 3.0, (10_000, X.shape[1]))
    expected = est.predict(Xt)
    np.testing.assert_array_equal(fast.predict(Xt), expected)
    assert len(np.unique(expected)) > 1  # the check exercises more than one decision


def test_fast_path_handles_standard_scaler_pipeline():
    X, y = blobs(3, seed=5)
    X = X * [100.0, 0.01, 1.0] + 50
    pipe = make_pipeline(StandardScaler(), SVC(C=3.0)).fit(X, y)
    fast = compile_fast(pipe)
    Xt = np.random.default_rng(6).normal(50, [300, 0.03, 3], (10_000, 3))
    np.testing.assert_array_equal(fast.predict(Xt), pipe.predict(Xt))


def test_fast_svc_with_linear_kernel_and_diag_gmm():
    X, y = blobs(3, seed=7)
    Xt = np.random.default_rng(8).normal(0, 3, (5000, 3))
    for est in (SVC(kernel="linear").fit(X, y), GMMClassifier(covariance_type="diag").fit(X, y)):
        np.testing.assert_array_equal(compile_fast(est).predict(Xt), est.predict(Xt))


def test_fast_svc_reproduces_ovo_votes_with_ties():
    # 3 classes in a symmetric layout: the centre has tied votes; libsvm picks the lowest index
    X = np.array([[0, 1], [0.87, -0.5], [-0.87, -0.5]] * 5, dtype=float)
    X += np.random.default_rng(0).normal(0, 0.05, X.shape)
    y = np.array([0, 1, 2] * 5)
    est = SVC(kernel="rbf", gamma=0.5).fit(X, y)
    grid = np.random.default_rng(1).uniform(-3, 3, (20000, 2))
    np.testing.assert_array_equal(compile_fast(est).predict(grid), est.predict(grid))


def test_fast_path_roundtrip_through_arrays():
    X, y = blobs(3, seed=9)
    for name in ESTIMATORS:
        est = make_estimator(name).fit(X, y)
        f = compile_fast(est)
        g = fast_from_arrays(f.kind, f.classes, f.n_features, f.to_arrays())
        Xt = np.random.default_rng(2).normal(0, 3, (2000, 3))
        np.testing.assert_array_equal(g.predict(Xt), f.predict(Xt))


def test_ivm_separates_a_separable_problem_with_few_import_points():
    rng = np.random.default_rng(0)
    X = np.r_[rng.normal([-2, -2], 0.5, (150, 2)), rng.normal([2, 2], 0.5, (150, 2))]
    y = np.r_[np.zeros(150, int), np.ones(150, int)]
    ivm = ImportVectorMachine(C=10.0).fit(X, y)
    assert (ivm.predict(X) == y).all()
    assert 1 <= ivm.basis_.shape[0] <= 15
    # the objective decreases along the greedy path
    assert np.all(np.diff(ivm.objective_path_) < 0)
    # probabilities are calibrated-ish: confident far from the boundary
    assert ivm.predict_proba([[3.0, 3.0]])[0, 1] > 0.9


def test_ivm_is_sparser_than_klr_at_similar_accuracy():
    X, y = blobs(3, n=400, seed=11)
    ivm = ImportVectorMachine(C=10.0).fit(X, y)
    klr = KernelLogisticRegression(C=10.0).fit(X, y)
    assert ivm.basis_.shape[0] < klr.basis_.shape[0] / 5
    assert ivm.score(X, y) >= klr.score(X, y) - 0.05


def test_ivm_candidate_subset_is_seeded():
    X, y = blobs(2, seed=12)
    a = ImportVectorMachine(n_candidates=20, random_state=3).fit(X, y)
    b = ImportVectorMachine(n_candidates=20, random_state=3).fit(X, y)
    np.testing.assert_array_equal(a.import_indices_, b.import_indices_)


def test_gmm_classifier_uses_bayes_decision_with_priors():
    rng = np.random.default_rng(0)
    # same class-conditional density, unequal priors: the frequent class wins everywhere
    X = rng.normal(0, 1, (400, 1))
    y = np.r_[np.zeros(300, int), np.ones(100, int)]
    gmm = GMMClassifier(n_components=1).fit(X, y)
    assert (gmm.predict(np.linspace(-1, 1, 11)[:, None]) == 0).all()
    np.testing.assert_allclose(np.exp(gmm.class_log_prior_), [0.75, 0.25])


def test_estimators_need_two_classes():
    with pytest.raises(LearningValueError, match="2 classes"):
        ImportVectorMachine().fit(np.zeros((5, 2)), np.zeros(5))


def test_make_estimator_rejects_unknown_names():
    with pytest.raises(LearningValueError, match="unknown classifier"):
        make_estimator("tree")
    with pytest.raises(LearningTypeError):
        make_estimator(3)


def test_compile_fast_rejects_unsupported_estimators():
    X, y = blobs(2)
    with pytest.raises(LearningTypeError, match="kernel"):
        compile_fast(SVC(kernel="poly").fit(X, y))
    from sklearn.neighbors import KNeighborsClassifier

    with pytest.raises(LearningTypeError, match="unsupported"):
        compile_fast(KNeighborsClassifier().fit(X, y))


def test_fast_lr_binary_and_multiclass_match_predict():
    for k in (2, 5):
        X, y = blobs(k, seed=20 + k)
        lr = LogisticRegression().fit(X, y)
        Xt = np.random.default_rng(3).normal(0, 3, (10_000, 3))
        np.testing.assert_array_equal(compile_fast(lr).predict(Xt), lr.predict(Xt))


def test_node_training_pieces_span_previous_to_next_transition_point():
    g = global_graph([[1, 2, 3], [1, 2, 4]])
    n2 = g.nodes_of(2)[0]
    pieces = node_training_pieces(g, n2)
    # own activation (class n2) and the successor's activation of both demonstrations
    assert pieces == [(0, 1, n2), (0, 2, g.walks[0][2]), (1, 1, n2), (1, 2, g.walks[1][2])]
    assert node_training_pieces(g, g.walks[0][2]) == []  # final node: no outgoing transition


def test_subsample_is_stratified_seeded_and_keeps_every_class():
    y = np.r_[np.zeros(1000, int), np.ones(10, int), [2]]
    idx = subsample_indices(y, 100, random_state=1)
    assert len(idx) <= 102
    assert set(y[idx]) == {0, 1, 2}
    np.testing.assert_array_equal(idx, subsample_indices(y, 100, random_state=1))

"""Skill files of format v1 (written by the code before v2) still load and decide as before.

The files under ``data/`` were written once by ``data/make_v1_skills.py`` with the v1 writer
(scikit-learn 1.9.1); ``skill_v1_expected.npz`` holds the decisions the skills made then.
"""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from learning.io import load_skill, save_skill
from learning.transitions import compile_fast

DATA = Path(__file__).resolve().parent / "data"
_spec = importlib.util.spec_from_file_location("make_v1_skills", DATA / "make_v1_skills.py")
make_v1 = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(make_v1)


@pytest.fixture(scope="module")
def expected():
    with np.load(DATA / "skill_v1_expected.npz", allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _header(path):
    with np.load(path, allow_pickle=False) as z:
        return json.loads(z["header"].tobytes())


@pytest.mark.parametrize("name", list(make_v1.CONFIGS))
def test_v1_file_loads_and_decides_as_when_it_was_written(name, expected, recwarn):
    path = DATA / f"skill_v1_{name}.npz"
    assert _header(path)["version"] == 1
    skill = load_skill(path)
    assert not [w for w in recwarn.list if issubclass(w.category, UserWarning)]
    assert skill.metadata_ == {}
    run = skill.runner().run(make_v1.probe_observations())
    np.testing.assert_array_equal(run, expected[f"{name}/run"])
    checked = 0
    for n, est in enumerate(skill.estimators_):
        if est is None:
            continue
        X = make_v1.probe_features(skill.n_features_per_node_[n], n)
        np.testing.assert_array_equal(est.predict(X), expected[f"{name}/node{n}"])
        # the rebuilt estimator and the rebuilt fast path agree, and recompile alike
        np.testing.assert_array_equal(skill.fast_[n].predict(X), est.predict(X))
        np.testing.assert_array_equal(compile_fast(est).predict(X), est.predict(X))
        checked += 1
    assert checked >= 4


@pytest.mark.parametrize("name", list(make_v1.CONFIGS))
def test_v1_file_resaved_is_v2_and_decides_the_same(name, expected, tmp_path):
    skill = load_skill(DATA / f"skill_v1_{name}.npz")
    p = save_skill(skill, tmp_path / "v2.npz", metadata={"from": "v1"})
    h = _header(p)
    assert h["version"] == 2 and h["metadata"] == {"from": "v1"}
    again = load_skill(p)
    run = again.runner().run(make_v1.probe_observations())
    np.testing.assert_array_equal(run, expected[f"{name}/run"])
    for n, est in enumerate(again.estimators_):
        if est is not None:
            X = make_v1.probe_features(again.n_features_per_node_[n], n)
            np.testing.assert_array_equal(est.predict(X), expected[f"{name}/node{n}"])


def test_v1_classifier_names_and_hyperparameters_survive(expected):
    svm = load_skill(DATA / "skill_v1_svm.npz")
    est = next(e for e in svm.estimators_ if e is not None)
    assert type(est).__name__ == "SVCDecision" and est.original_estimator_ == "SVC"
    assert est.original_params_["C"] == 10.0 and est.kernel == "rbf"
    lr = load_skill(DATA / "skill_v1_lr_std.npz")
    pipe = next(e for e in lr.estimators_ if e is not None)
    assert [n for n, _ in pipe.steps] == ["scale", "clf"]
    assert pipe.steps[1][1].original_params_["max_iter"] == 1000
    ivm = load_skill(DATA / "skill_v1_ivm.npz")
    assert type(next(e for e in ivm.estimators_ if e is not None)).__name__ == (
        "ImportVectorMachine"
    )
    gmm = load_skill(DATA / "skill_v1_gmm_full.npz")
    shared = [e for e in gmm.estimators_ if e is not None]
    assert all(e is shared[0] for e in shared)  # one classifier for every node of the full graph
    assert type(shared[0]).__name__ == "GMMClassifier"

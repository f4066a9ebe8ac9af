"""Versioned, pickle-free save/load of a fitted skill."""

import json
import zipfile

import numpy as np
import pytest

from learning.errors import SkillFileError
from learning.io import FORMAT_NAME, load_skill, save_skill
from learning.skill import Skill
from learning.transitions import ESTIMATORS


@pytest.mark.parametrize("classifier", ESTIMATORS)
@pytest.mark.parametrize("graph", ["global", "full"])
def test_save_load_gives_the_same_decisions(tmp_path, branching_demos, library, classifier, graph):
    skill = Skill(
        graph=graph, classifier=classifier, standardize=classifier == "lr", max_samples_per_node=500
    ).fit(branching_demos, library)
    loaded = load_skill(save_skill(skill, tmp_path / "skill.npz"))
    for demo in branching_demos[:2]:
        obs = skill.observations(demo)
        assert skill.runner().run(obs) == loaded.runner().run(obs)
    rng = np.random.default_rng(0)
    for n, est in enumerate(skill.estimators_):
        if est is None:
            continue
        X = rng.uniform(0, 1, (3000, skill.n_features_per_node_[n]))
        np.testing.assert_array_equal(loaded.estimators_[n].predict(X), est.predict(X))
    assert loaded.graph_.to_dict() == skill.graph_.to_dict()
    for lab in skill.goals_:
        np.testing.assert_array_equal(loaded.goals_[lab], skill.goals_[lab])


def test_skill_file_contains_no_pickles(tmp_path, branching_demos, library):
    path = save_skill(Skill().fit(branching_demos, library), tmp_path / "s.npz")
    with np.load(path, allow_pickle=False) as z:
        for k in z.files:
            assert z[k].dtype != object
        header = json.loads(z["header"].tobytes())
    assert header["format"] == FORMAT_NAME and header["version"] == 2


def _rewrite_header(src, dst, change):
    with np.load(src, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(arrays["header"].tobytes())
    change(header, arrays)
    arrays["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    np.savez(dst, **arrays)
    return dst


@pytest.fixture
def saved(tmp_path, branching_demos, library):
    return save_skill(Skill(classifier="lr").fit(branching_demos, library), tmp_path / "s.npz")


def test_foreign_format_is_named(saved, tmp_path):
    p = _rewrite_header(saved, tmp_path / "f.npz", lambda h, a: h.update(format="other"))
    with pytest.raises(SkillFileError, match=r"foreign file.*'other'"):
        load_skill(p)


def test_newer_version_is_rejected(saved, tmp_path):
    p = _rewrite_header(saved, tmp_path / "v.npz", lambda h, a: h.update(version=99))
    with pytest.raises(SkillFileError, match=r"unsupported .* version 99"):
        load_skill(p)


def test_missing_array_is_named(saved, tmp_path):
    p = _rewrite_header(saved, tmp_path / "m.npz", lambda h, a: a.pop("goals/0"))
    with pytest.raises(SkillFileError, match="lacks array 'goals/0'"):
        load_skill(p)


def test_wrong_goal_shape_is_named(saved, tmp_path):
    p = _rewrite_header(saved, tmp_path / "g.npz", lambda h, a: a.update({"goals/0": np.zeros(5)}))
    with pytest.raises(SkillFileError, match="task dimensions"):
        load_skill(p)


def test_not_a_zip_and_truncated_file_and_no_header(saved, tmp_path):
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"hello, not a skill")
    with pytest.raises(SkillFileError, match="not an npz/zip"):
        load_skill(junk)
    data = saved.read_bytes()
    trunc = tmp_path / "trunc.npz"
    trunc.write_bytes(data[: len(data) // 2])
    with pytest.raises(SkillFileError):
        load_skill(trunc)
    other = tmp_path / "other.npz"
    np.savez(other, x=np.zeros(3))
    with pytest.raises(SkillFileError, match="no 'header'"):
        load_skill(other)
    with pytest.raises(SkillFileError, match="no such"):
        load_skill(tmp_path / "missing.npz")


def test_corrupted_byte_is_detected(saved, tmp_path):
    data = bytearray(saved.read_bytes())
    with zipfile.ZipFile(saved) as z:
        info = z.getinfo("header.npy")
    # flip a byte in the middle of the compressed header payload (after the local header,
    # whose length is 30 + file-name length + extra-field length)
    off = info.header_offset
    n_name = int.from_bytes(data[off + 26 : off + 28], "little")
    n_extra = int.from_bytes(data[off + 28 : off + 30], "little")
    data[off + 30 + n_name + n_extra + info.compress_size // 2] ^= 0xFF
    bad = tmp_path / "bad.npz"
    bad.write_bytes(bytes(data))
    with pytest.raises(SkillFileError):
        load_skill(bad)


def test_bad_json_header_is_named(saved, tmp_path):
    with np.load(saved, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["header"] = np.frombuffer(b"{not json", dtype=np.uint8)
    np.savez(tmp_path / "j.npz", **arrays)
    with pytest.raises(SkillFileError, match="not valid UTF-8 JSON"):
        load_skill(tmp_path / "j.npz")


def test_disallowed_classifier_class_is_rejected(tmp_path, branching_demos, library):
    from sklearn.svm import SVC

    saved = save_skill(Skill(classifier=SVC(C=3.0)).fit(branching_demos, library), tmp_path / "c")

    def change(h, a):
        h["params"]["classifier"]["estimator"]["class"] = "os.system"

    p = _rewrite_header(saved, tmp_path / "e.npz", change)
    with pytest.raises(SkillFileError, match=r"e\.npz: params\.classifier: .*'os\.system' is not allowed"):
        load_skill(p)


# --------------------------------------------------------------------------- metadata, overwrite


def test_metadata_round_trips_as_json(tmp_path, branching_demos, library):
    skill = Skill(classifier="lr").fit(branching_demos, library)
    md = {
        "library": {"hand": ["open", "close"], "spaces": {"0": "task"}},
        "summary": {"n_demos": np.int64(6), "accuracy": np.float64(0.975), "w": np.arange(3)},
        "note": None,
        "ok": True,
    }
    loaded = load_skill(save_skill(skill, tmp_path / "m.npz", metadata=md))
    assert loaded.metadata_ == {
        "library": {"hand": ["open", "close"], "spaces": {"0": "task"}},
        "summary": {"n_demos": 6, "accuracy": 0.975, "w": [0, 1, 2]},
        "note": None,
        "ok": True,
    }
    # a reloaded skill keeps its metadata when saved again
    again = load_skill(save_skill(loaded, tmp_path / "m2.npz"))
    assert again.metadata_ == loaded.metadata_
    assert load_skill(save_skill(skill, tmp_path / "none.npz")).metadata_ == {}


@pytest.mark.parametrize(
    "bad, match",
    [
        ([1, 2], "must be a dict"),
        ({1: "x"}, "key 1 is not a str"),
        ({"a": {"b": float("nan")}}, r"metadata\['a'\]\['b'\]: non-finite"),
        ({"a": [object()]}, r"metadata\['a'\]\[0\]: object cannot"),
    ],
)
def test_non_json_metadata_is_refused_before_writing(tmp_path, saved, bad, match):
    from learning.errors import LearningTypeError

    skill = load_skill(saved)
    with pytest.raises(LearningTypeError, match=match):
        save_skill(skill, tmp_path / "x.npz", metadata=bad)
    assert not (tmp_path / "x.npz").exists()


def test_save_refuses_to_overwrite_unless_asked(tmp_path, saved):
    skill = load_skill(saved)
    before = saved.read_bytes()
    with pytest.raises(SkillFileError, match="exists; pass overwrite=True"):
        save_skill(skill, saved, metadata={"x": 1})
    assert saved.read_bytes() == before
    assert load_skill(save_skill(skill, saved, metadata={"x": 1}, overwrite=True)).metadata_ == {
        "x": 1
    }
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.npz"]  # no temporary left


def test_save_to_a_missing_folder_is_a_skill_file_error(tmp_path, saved):
    with pytest.raises(SkillFileError, match="cannot write skill file"):
        save_skill(load_skill(saved), tmp_path / "no" / "such" / "dir" / "s.npz")


def test_suffix_is_appended(tmp_path, saved):
    p = save_skill(load_skill(saved), tmp_path / "plain")
    assert p == tmp_path / "plain.npz" and p.is_file()


def test_metadata_that_is_not_an_object_is_named(saved, tmp_path):
    p = _rewrite_header(saved, tmp_path / "md.npz", lambda h, a: h.update(metadata=[1]))
    with pytest.raises(SkillFileError, match=r"md\.npz: header\.metadata is a list"):
        load_skill(p)


def test_a_file_from_another_scikit_learn_version_loads_without_warning(saved, tmp_path, recwarn):
    def change(h, a):
        h["library_versions"] = {"numpy": "9.0", "scikit-learn": "99.0"}

    p = _rewrite_header(saved, tmp_path / "other.npz", change)
    a, b = load_skill(saved), load_skill(p)
    assert not [w for w in recwarn.list if issubclass(w.category, UserWarning)]
    rng = np.random.default_rng(3)
    for n, est in enumerate(a.estimators_):
        if est is not None:
            X = rng.uniform(0, 1, (2000, a.n_features_per_node_[n]))
            np.testing.assert_array_equal(b.estimators_[n].predict(X), est.predict(X))
            np.testing.assert_array_equal(b.fast_[n].predict(X), est.predict(X))


def test_file_stores_decision_numbers_not_estimator_internals(tmp_path, branching_demos, library):
    skill = Skill(classifier="svm", standardize=True).fit(branching_demos, library)
    path = save_skill(skill, tmp_path / "s.npz")
    with np.load(path, allow_pickle=False) as z:
        names = set(z.files)
        header = json.loads(z["header"].tobytes())
    node = next(n for n in header["nodes"] if n is not None)
    dec = node["decision"]
    assert dec["kind"] == "svc" and dec["estimator"] == "SVC"
    assert set(dec["arrays"]) == {"support_vectors", "dual_coef", "intercept", "n_support"}
    assert dec["params"]["kernel"] == "rbf" and dec["params"]["gamma"] > 0
    assert dec["step_names"] == ["scale", "clf"] and dec["scaler"] is not None
    assert not [k for k in names if k.endswith("_") or "/_" in k]  # no vars() of estimators

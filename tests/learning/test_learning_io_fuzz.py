"""Skill-file loader fed truncated, random, wrong-type and wrong-version files.

Every failure must be a SkillFileError whose message starts with the file's path and names
what is wrong; nothing else may escape, and loading never writes anything.
"""

import copy
import json

import numpy as np
import pytest

from learning.errors import SkillFileError
from learning.io import load_skill, save_skill
from learning.skill import Skill

WRONG = [None, True, -1, 2.5, "x", [], {}, [None], {"x": 1}]


def _paths(obj, prefix=(), depth=6):
    """Every (path, value) of a JSON document, depth-first."""
    yield prefix, obj
    if depth == 0:
        return
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _paths(v, (*prefix, k), depth - 1)
    elif isinstance(obj, list):
        for i, v in enumerate(obj[:3]):
            yield from _paths(v, (*prefix, i), depth - 1)


def _set(doc, path, value):
    for k in path[:-1]:
        doc = doc[k]
    doc[path[-1]] = value


def _write(dst, arrays, header):
    out = dict(arrays)
    out["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    np.savez(dst, **out)


@pytest.fixture(scope="module")
def saved(tmp_path_factory, branching_demos, library):
    d = tmp_path_factory.mktemp("fuzz")
    skill = Skill(classifier="svm", standardize=True, max_samples_per_node=200).fit(
        branching_demos, library
    )
    path = save_skill(skill, d / "s.npz", metadata={"k": [1, 2]})
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(arrays.pop("header").tobytes())
    return path, arrays, header, skill.observations(branching_demos[0])


def _load_ok_or_named(path, obs):
    try:
        skill = load_skill(path)
    except SkillFileError as exc:
        msg = str(exc)
        assert msg.startswith(str(path)) and "\n" not in msg, msg
        return False
    skill.runner().run(obs[:50])  # a file that loads must also run
    return True


def test_every_header_field_with_a_wrong_type_is_a_named_error(saved, tmp_path):
    path, arrays, header, obs = saved
    dst = tmp_path / "w.npz"
    n_err = n_ok = 0
    for p, v in list(_paths(header)):
        if not p:
            continue
        for bad in WRONG:
            if type(bad) is type(v) and bad == v:
                continue
            h = copy.deepcopy(header)
            _set(h, p, bad)
            _write(dst, arrays, h)
            if _load_ok_or_named(dst, obs):
                n_ok += 1
            else:
                n_err += 1
    assert n_err > 500  # most fields matter


def test_every_array_with_a_wrong_shape_or_type_is_a_named_error(saved, tmp_path):
    path, arrays, header, obs = saved
    dst = tmp_path / "a.npz"
    for key, a in arrays.items():
        for bad in (np.zeros(0), np.zeros((2, 2, 2)), a.astype(str), np.full(a.shape, np.nan)):
            if bad.dtype == a.dtype and bad.shape == a.shape and a.dtype.kind != "f":
                continue
            _write(dst, {**arrays, key: bad}, header)
            _load_ok_or_named(dst, obs)
        rest = {k: v for k, v in arrays.items() if k != key}
        _write(dst, rest, header)
        with pytest.raises(SkillFileError, match=f"lacks array '{key}'"):
            load_skill(dst)


@pytest.mark.parametrize("version", [0, 3, -1, "2", 2.0, None, True])
def test_wrong_versions_are_refused(saved, tmp_path, version):
    path, arrays, header, obs = saved
    h = dict(header, version=version)
    _write(tmp_path / "v.npz", arrays, h)
    with pytest.raises(SkillFileError, match=r"v\.npz: (unsupported|version field)"):
        load_skill(tmp_path / "v.npz")


def test_v2_header_labelled_v1_is_a_named_error(saved, tmp_path):
    path, arrays, header, obs = saved
    _write(tmp_path / "v1.npz", arrays, dict(header, version=1))
    with pytest.raises(SkillFileError, match=r"v1\.npz: .*'table_order'"):
        load_skill(tmp_path / "v1.npz")


def test_truncated_and_random_files_are_named_errors(saved, tmp_path):
    path = saved[0]
    data = path.read_bytes()
    rng = np.random.default_rng(0)
    dst = tmp_path / "t.npz"
    for cut in sorted({*rng.integers(0, len(data), 40).tolist(), 0, 1, 4, len(data) - 1}):
        dst.write_bytes(data[:cut])
        with pytest.raises(SkillFileError, match=r"^.*t\.npz: "):
            load_skill(dst)
    for i in range(40):
        buf = bytearray(data)
        for pos in rng.integers(0, len(buf), 1 + i % 5):
            buf[pos] = int(rng.integers(0, 256))
        dst.write_bytes(bytes(buf))
        _load_ok_or_named(dst, saved[3])
    for n in (0, 10, 1000):
        dst.write_bytes(rng.integers(0, 256, n, dtype=np.uint8).tobytes())
        with pytest.raises(SkillFileError, match=r"t\.npz: "):
            load_skill(dst)


def test_loading_writes_nothing(saved, tmp_path):
    path, arrays, header, obs = saved
    dst = tmp_path / "x.npz"
    _write(dst, arrays, dict(header, version=99))
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    with pytest.raises(SkillFileError):
        load_skill(dst)
    load_skill(path)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before

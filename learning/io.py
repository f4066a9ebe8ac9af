"""Versioned, pickle-free save and load of a fitted :class:`~learning.skill.Skill`.

File format ``learning.skill``, version 1
-----------------------------------------
One ``.npz`` archive (a zip of ``.npy`` files, written with ``numpy.savez_compressed`` and read
with ``numpy.load(allow_pickle=False)``):

* ``header`` — a ``uint8`` array holding UTF-8 JSON::

      {"format": "learning.skill", "version": 1, "library_versions": {...},
       "params": {...Skill hyperparameters...}, "mp_library": {...}, "layout": [...],
       "goals": [{"label": L, "goal": "<key>", "sigma": "<key>"}, ...],
       "graph": {...SequenceGraph.to_dict()...},
       "nodes": [{"inputs": [...], "n_features": k,
                  "fast": {"kind": ..., "classes": "<key>", "arrays": {name: "<key>"}},
                  "estimator": <estimator state>} | null, ...]}

* every other entry is a numeric array referenced by key from the header.

Why JSON + npz and not skops or pickle: the control thread needs only the fast-path parameters
(support vectors, dual coefficients, means and precision factors ...), which are plain arrays;
JSON + npz stores exactly those, can be read by anything that reads zip and ``.npy``, and
cannot execute code on load. The scikit-learn estimators are reconstructed from an explicit
state (hyperparameters as JSON, fitted arrays as npz entries) for an allow-list of classes
only (SVC, LogisticRegression, StandardScaler, Pipeline, GaussianMixture and the package's
own KLR, IVM and GMM classifiers), so no skops dependency is needed. Estimator states are
tied to the scikit-learn version that wrote them (recorded in ``library_versions``); if that
version differs, the estimators are still restored but a :class:`UserWarning` says that their
``predict`` is unverified — the fast path, which the control thread uses, does not depend on
scikit-learn internals.

A corrupted or foreign file raises :class:`~learning.errors.SkillFileError` naming what is
wrong (not a zip, no header, bad JSON, other format, unsupported version, missing or malformed
array, inconsistent shapes).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import warnings
import zipfile
from os import PathLike
from pathlib import Path

import numpy as np
import sklearn
from sklearn.linear_model import LogisticRegression
from sklearn.mixture import GaussianMixture
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC

from .demonstration import MPLibrary, _selection
from .errors import LearningTypeError, SkillFileError
from .graph import SequenceGraph
from .transitions import (
    GMMClassifier,
    ImportVectorMachine,
    KernelLogisticRegression,
    fast_from_arrays,
)

__all__ = ["FORMAT_NAME", "FORMAT_VERSION", "load_skill", "save_skill"]

FORMAT_NAME = "learning.skill"
FORMAT_VERSION = 1

_ALLOWED = {
    c.__name__: c
    for c in (
        SVC,
        LogisticRegression,
        StandardScaler,
        Pipeline,
        GaussianMixture,
        KernelLogisticRegression,
        ImportVectorMachine,
        GMMClassifier,
    )
}


# --------------------------------------------------------------------------- estimator state


class _Writer:
    def __init__(self) -> None:
        self.arrays: dict[str, np.ndarray] = {}

    def put(self, key: str, value) -> str:
        a = np.asarray(value)
        if a.dtype == object:
            raise SkillFileError(f"cannot store {key!r}: object arrays are not allowed")
        if key in self.arrays:
            raise SkillFileError(f"duplicate array key {key!r}")
        self.arrays[key] = a
        return key


def _is_json_scalar(v) -> bool:
    return v is None or isinstance(v, bool | int | float | str)


def _estimator_state(est, prefix: str, w: _Writer) -> dict:
    from .skill import _Constant

    if isinstance(est, _Constant):
        return {"type": "_Constant", "label": int(est.label)}
    name = type(est).__name__
    if name not in _ALLOWED or type(est) is not _ALLOWED[name]:
        raise SkillFileError(f"cannot save estimator of type {type(est).__module__}.{name}")
    attrs: dict = {}
    for k, v in vars(est).items():
        key = f"{prefix}/{k}"
        if isinstance(v, np.ndarray):
            attrs[k] = {"array": w.put(key, v)}
        elif isinstance(v, np.generic):
            attrs[k] = {"scalar": w.put(key, v)}
        elif _is_json_scalar(v):
            attrs[k] = {"json": v}
        elif isinstance(v, tuple) and all(_is_json_scalar(x) for x in v):
            attrs[k] = {"tuple": list(v)}
        elif isinstance(v, list) and all(_is_json_scalar(x) for x in v):
            attrs[k] = {"json": v}
        elif isinstance(v, list) and all(type(x).__name__ in _ALLOWED for x in v):
            attrs[k] = {
                "estimators": [_estimator_state(x, f"{key}/{i}", w) for i, x in enumerate(v)]
            }
        elif k == "steps" and isinstance(est, Pipeline):
            attrs[k] = {
                "steps": [
                    [
                        n,
                        "passthrough"
                        if s == "passthrough"
                        else _estimator_state(s, f"{key}/{i}", w),
                    ]
                    for i, (n, s) in enumerate(v)
                ]
            }
        else:
            raise SkillFileError(f"cannot save attribute {k!r} of {name} (type {type(v).__name__})")
    return {"type": name, "attrs": attrs}


def _get(arrays, key: str) -> np.ndarray:
    if not isinstance(key, str):
        raise SkillFileError(f"array reference {key!r} is not a string")
    try:
        return arrays[key]
    except KeyError:
        raise SkillFileError(f"skill file lacks array {key!r}") from None


def _estimator_from_state(state: dict, arrays):
    from .skill import _Constant

    if not isinstance(state, dict) or "type" not in state:
        raise SkillFileError("malformed estimator state")
    if state["type"] == "_Constant":
        return _Constant(int(state["label"]))
    cls = _ALLOWED.get(state["type"])
    if cls is None:
        raise SkillFileError(f"estimator type {state['type']!r} is not allowed in a skill file")
    est = cls.__new__(cls)
    for k, spec in state["attrs"].items():
        if "array" in spec:
            v = _get(arrays, spec["array"])
        elif "scalar" in spec:
            v = _get(arrays, spec["scalar"])[()]
        elif "json" in spec:
            v = spec["json"]
        elif "tuple" in spec:
            v = tuple(spec["tuple"])
        elif "estimators" in spec:
            v = [_estimator_from_state(s, arrays) for s in spec["estimators"]]
        elif "steps" in spec:
            v = [
                (n, s if s == "passthrough" else _estimator_from_state(s, arrays))
                for n, s in spec["steps"]
            ]
        else:
            raise SkillFileError(f"malformed attribute {k!r} of {state['type']}")
        setattr(est, k, v)
    return est


# --------------------------------------------------------------------------- save / load


def _label(x):
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, bool) or not isinstance(x, int | str):
        raise SkillFileError(f"MP label {x!r} must be int or str to be saved")
    return x


def _json_metadata(value, where: str = "metadata"):
    """``value`` as plain JSON (numpy scalars and arrays converted), or LearningTypeError."""
    if isinstance(value, np.ndarray):
        if value.dtype == object:
            raise LearningTypeError(f"{where}: object arrays cannot be stored in skill metadata")
        value = value.tolist()
    elif isinstance(value, np.generic):
        value = value.item()
    if value is None or isinstance(value, bool | int | str):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise LearningTypeError(f"{where}: non-finite number {value!r} is not JSON")
        return value
    if isinstance(value, list | tuple):
        return [_json_metadata(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise LearningTypeError(f"{where}: key {k!r} is not a str (JSON object keys are)")
            out[k] = _json_metadata(v, f"{where}[{k!r}]")
        return out
    raise LearningTypeError(
        f"{where}: {type(value).__name__} cannot be stored in skill metadata (JSON values only)"
    )


def _npz_path(path: Path) -> Path:
    return path if path.suffix == ".npz" else path.with_name(path.name + ".npz")


def _write_atomic(path: Path, arrays: dict, overwrite: bool) -> None:
    """Write the archive to a temporary file beside ``path``, then rename it into place.

    A failed save leaves no partial file and never damages an existing one.
    """
    if path.exists() and not overwrite:
        raise SkillFileError(f"{path}: file exists; pass overwrite=True to replace it")
    if path.is_dir():
        raise SkillFileError(f"{path}: is a directory")
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "wb") as f:
            np.savez_compressed(f, **arrays)
        os.replace(tmp, path)
        tmp = None
    except OSError as exc:
        raise SkillFileError(f"{path}: cannot write skill file ({exc.strerror or exc})") from exc
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass


def save_skill(
    skill, path: str | PathLike, *, metadata: dict | None = None, overwrite: bool = False
) -> Path:
    """Save a fitted skill (format ``learning.skill``, see module docstring).

    Parameters
    ----------
    skill : Skill
        Fitted.
    path : str or path-like
        ``.npz`` is appended if missing; the returned path is the file actually written.
    metadata : dict, optional
        Free-form JSON (str keys; str, int, finite float, bool, None, lists, dicts; numpy
        scalars and arrays are converted to lists/numbers). Given back by :func:`load_skill`
        as ``skill.metadata_``. Default: the skill's own ``metadata_`` if it has one, else
        ``{}``.
    overwrite : bool, default False
        Replace an existing file. The file is written to a temporary name and renamed, so a
        failed save never leaves a partial or damaged file.

    Returns
    -------
    Path

    Raises
    ------
    SkillFileError
        The file exists (and not ``overwrite``) or cannot be written.
    LearningTypeError
        ``metadata`` is not JSON.
    """
    if metadata is None:
        metadata = getattr(skill, "metadata_", None) or {}
    if not isinstance(metadata, dict):
        raise LearningTypeError(f"metadata must be a dict, got {type(metadata).__name__}")
    metadata = _json_metadata(metadata)
    path = _npz_path(Path(path))
    skill._check_fitted()
    w = _Writer()
    params = skill.get_params()
    clf = params["classifier"]
    if not isinstance(clf, str):
        params["classifier"] = {"estimator": _estimator_state(clf, "params/classifier", w)}
    params["shared_features"] = [
        [c, None if d is None else list(d)] for c, d in skill.shared_features_
    ]
    goals = []
    for i, (lab, g) in enumerate(skill.goals_.items()):
        goals.append(
            {
                "label": _label(lab),
                "goal": w.put(f"goals/{i}", g),
                "sigma": w.put(f"sigmas/{i}", skill.sigmas_[lab]),
            }
        )
    nodes = []
    for n in range(skill.graph_.n_nodes):
        f = skill.fast_[n]
        if f is None:
            nodes.append(None)
            continue
        fa = {k: w.put(f"nodes/{n}/fast/{k}", v) for k, v in f.to_arrays().items()}
        est = skill.estimators_[n]
        shared = next((m for m in range(n) if skill.estimators_[m] is est), None)
        nodes.append(
            {
                "inputs": [_label(x) for x in skill.node_inputs_[n]],
                "n_features": int(skill.n_features_per_node_[n]),
                "fast": {
                    "kind": f.kind,
                    "classes": w.put(f"nodes/{n}/fast_classes", f.classes),
                    "n_features": int(f.n_features),
                    "arrays": fa,
                },
                "estimator": (
                    {"same_as_node": shared}
                    if shared is not None
                    else _estimator_state(est, f"nodes/{n}/estimator", w)
                ),
            }
        )
    header = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "library_versions": {"numpy": np.__version__, "scikit-learn": sklearn.__version__},
        "params": params,
        "mp_library": skill.mp_library_.to_dict(),
        "layout": [[c, int(wd)] for c, wd in skill.layout_],
        "table_order": [_label(x) for x in skill._table_order_],
        "table_cols": [
            [None if k is None else _label(k), list(map(int, v))]
            for k, v in skill._table_cols_.items()
        ],
        "goals": goals,
        "graph": skill.graph_.to_dict(),
        "nodes": nodes,
        "metadata": metadata,
    }
    text = json.dumps(header, allow_nan=True)
    w.arrays["header"] = np.frombuffer(text.encode("utf-8"), dtype=np.uint8)
    _write_atomic(path, w.arrays, overwrite)
    return path


def _read(path: Path) -> tuple[dict, dict]:
    if not path.is_file():
        raise SkillFileError(f"{path}: no such skill file")
    if not zipfile.is_zipfile(path):
        raise SkillFileError(f"{path}: not a skill file (not an npz/zip archive)")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise SkillFileError(f"{path}: corrupted archive ({exc})") from exc
    except ValueError as exc:  # object arrays, bad .npy headers
        raise SkillFileError(f"{path}: malformed array entry ({exc})") from exc
    if "header" not in arrays:
        raise SkillFileError(f"{path}: no 'header' entry; not a {FORMAT_NAME} file")
    h = arrays.pop("header")
    if h.dtype != np.uint8 or h.ndim != 1:
        raise SkillFileError(f"{path}: 'header' is not a uint8 byte array")
    try:
        header = json.loads(h.tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SkillFileError(f"{path}: header is not valid UTF-8 JSON ({exc})") from exc
    if not isinstance(header, dict):
        raise SkillFileError(f"{path}: header is not a JSON object")
    fmt = header.get("format")
    if fmt != FORMAT_NAME:
        raise SkillFileError(f"{path}: foreign file (format {fmt!r}, expected {FORMAT_NAME!r})")
    ver = header.get("version")
    if not isinstance(ver, int) or isinstance(ver, bool):
        raise SkillFileError(f"{path}: version field {ver!r} is not an integer")
    if ver > FORMAT_VERSION or ver < 1:
        raise SkillFileError(
            f"{path}: unsupported {FORMAT_NAME} version {ver} (this code reads 1..{FORMAT_VERSION})"
        )
    return header, arrays


def load_skill(path: str | PathLike):
    """Load a skill saved by :func:`save_skill`.

    Returns
    -------
    Skill
        Fitted: ``goals_``, ``sigmas_``, ``graph_``, ``fast_`` and ``estimators_`` restored;
        ``metadata_`` is the dict given to :func:`save_skill` (``{}`` when absent).

    Raises
    ------
    SkillFileError
        For a corrupted, foreign or unsupported file.
    """
    from .skill import Skill

    path = Path(path)
    header, arrays = _read(path)
    try:
        return _build(Skill, header, arrays, path)
    except SkillFileError:
        raise
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
        raise SkillFileError(
            f"{path}: malformed skill description ({type(exc).__name__}: {exc})"
        ) from exc


def _build(Skill, header: dict, arrays: dict, path: Path):
    params = dict(header["params"])
    if isinstance(params.get("classifier"), dict):
        params["classifier"] = _estimator_from_state(params["classifier"]["estimator"], arrays)
    skill = Skill(**params)
    skill.mp_library_ = MPLibrary.from_dict(header["mp_library"])
    skill.shared_features_ = _selection(
        [(c, d) for c, d in params["shared_features"]], "shared_features"
    )
    skill.layout_ = [(str(c), int(wd)) for c, wd in header["layout"]]
    skill._table_order_ = list(header["table_order"])
    skill._table_cols_ = {k: list(v) for k, v in header["table_cols"]}
    widths = dict(skill.layout_)
    skill.goals_, skill.sigmas_ = {}, {}
    for g in header["goals"]:
        lab = g["label"]
        goal = np.asarray(_get(arrays, g["goal"]), dtype=float)
        sigma = np.asarray(_get(arrays, g["sigma"]), dtype=float)
        mp = skill.mp_library_[lab]
        n_dims = sum(widths[c] if d is None else len(d) for c, d in mp.task_channels)
        if goal.shape != (n_dims,) or sigma.shape != (n_dims,):
            raise SkillFileError(
                f"{path}: goal/sigma of MP {lab!r} have shapes {goal.shape}/{sigma.shape}, "
                f"the MP has {n_dims} task dimensions"
            )
        if not np.all(np.isfinite(goal)) or not np.all(sigma > 0):
            raise SkillFileError(f"{path}: goal or sigma of MP {lab!r} is not finite/positive")
        skill.goals_[lab], skill.sigmas_[lab] = goal, sigma
    skill.graph_ = SequenceGraph.from_dict(header["graph"])
    m = skill.graph_.n_nodes
    nodes = header["nodes"]
    if len(nodes) != m:
        raise SkillFileError(f"{path}: {len(nodes)} node entries for a graph of {m} nodes")
    skill.node_inputs_, skill.fast_, skill.estimators_, skill.n_features_per_node_ = [], [], [], []
    versions_match = header.get("library_versions", {}).get("scikit-learn") == sklearn.__version__
    for n, spec in enumerate(nodes):
        if spec is None:
            mps = tuple(
                dict.fromkeys(
                    [
                        skill.graph_.nodes[n],
                        *(skill.graph_.nodes[j] for j in skill.graph_.successors(n)),
                    ]
                )
            )
            skill.node_inputs_.append(mps)
            skill.n_features_per_node_.append(len(skill._columns(mps)))
            skill.fast_.append(None)
            skill.estimators_.append(None)
            continue
        inputs = tuple(spec["inputs"])
        nf = int(spec["n_features"])
        if len(skill._columns(inputs)) != nf:
            raise SkillFileError(
                f"{path}: node {n} declares {nf} features, its inputs give "
                f"{len(skill._columns(inputs))}"
            )
        fs = spec["fast"]
        fa = {k: _get(arrays, v) for k, v in fs["arrays"].items()}
        fast = fast_from_arrays(fs["kind"], _get(arrays, fs["classes"]), int(fs["n_features"]), fa)
        if fast.n_features != nf:
            raise SkillFileError(
                f"{path}: node {n} fast classifier expects {fast.n_features} "
                f"features, the node has {nf}"
            )
        if not set(int(c) for c in fast.classes) <= set(range(m)):
            raise SkillFileError(f"{path}: node {n} classifier decides nodes outside 0..{m - 1}")
        est_spec = spec["estimator"]
        if isinstance(est_spec, dict) and "same_as_node" in est_spec:
            est = skill.estimators_[int(est_spec["same_as_node"])]
        else:
            est = _estimator_from_state(est_spec, arrays)
        skill.node_inputs_.append(inputs)
        skill.n_features_per_node_.append(nf)
        skill.fast_.append(fast)
        skill.estimators_.append(est)
    if not versions_match:
        warnings.warn(
            f"{path} was written with scikit-learn "
            f"{header.get('library_versions', {}).get('scikit-learn')!r}, this is "
            f"{sklearn.__version__}: the restored estimators' predict is unverified (the fast "
            "path is unaffected)",
            UserWarning,
            stacklevel=3,
        )
    md = header.get("metadata", {})
    if not isinstance(md, dict):
        raise SkillFileError(f"{path}: 'metadata' is a {type(md).__name__}, not a JSON object")
    skill.metadata_ = md
    skill._build_runtime()
    return skill

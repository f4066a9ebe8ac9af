"""Versioned, pickle-free save and load of a fitted :class:`~learning.skill.Skill`.

File format ``learning.skill``, version 2 (written); versions 1 and 2 are read
----------------------------------------------------------------------------------
One ``.npz`` archive (a zip of ``.npy`` files, written with ``numpy.savez_compressed`` and read
with ``numpy.load(allow_pickle=False)``):

* ``header`` — a ``uint8`` array holding UTF-8 JSON::

      {"format": "learning.skill", "version": 2, "library_versions": {...},
       "params": {...Skill hyperparameters; "classifier": name | {"estimator": spec}...},
       "mp_library": {...}, "layout": [[channel, width], ...], "mp_order": [label, ...],
       "goals": [{"label": L, "goal": "<key>", "sigma": "<key>"}, ...],
       "graph": {...SequenceGraph.to_dict()...},
       "nodes": [null
                 | {"inputs": [...], "n_features": k, "same_as_node": j}
                 | {"inputs": [...], "n_features": k,
                    "decision": {"kind": ..., "classes": "<key>", "n_features": k,
                                 "arrays": {name: "<key>"}, "params": {...},
                                 "scaler": null | {"mean": "<key>", "scale": "<key>"},
                                 "step_names": null | [scaler, classifier],
                                 "estimator": class name, "estimator_params": {...}}}, ...],
       "metadata": {...free-form JSON...}}

* every other entry is a numeric array referenced by key from the header.

Each node's classifier is stored as the numbers its decision needs
(:class:`~learning.transitions.DecisionState`: support vectors, dual coefficients,
intercepts and kernel parameters of an SVC; weights of a linear model; basis points and
coefficients of KLR / IVM; means, precision Cholesky factors and weights of the GMM
classifier's mixtures) plus the estimator's class name and JSON hyperparameters. From them
the loader rebuilds the fast path and a predict-compatible estimator
(:func:`~learning.transitions.estimator_from_state`) — nothing depends on the internals of
the scikit-learn version that wrote the file. The skill's ``classifier`` parameter, when it is
an estimator, is stored as a class name and hyperparameters (an allow-list of classes).

Version 1 (written until this version) stored ``vars(estimator)`` of every estimator; it also
stored the fast-path arrays, which are the same decision numbers, so a v1 file is read through
those (its ``vars`` are used only for class names and hyperparameters).

Why JSON + npz and not skops or pickle: everything is plain arrays and JSON, readable by
anything that reads zip and ``.npy``, and nothing is executed on load.

A corrupted, foreign or inconsistent file raises :class:`~learning.errors.SkillFileError`
naming the file and the field that is wrong. :func:`save_skill` writes to a temporary file and
renames it, and does not replace an existing file unless asked.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import zipfile
import zlib
from os import PathLike
from pathlib import Path

import numpy as np
import sklearn

from .demonstration import MPLibrary
from .errors import LearningError, LearningTypeError, SkillFileError
from .graph import SequenceGraph
from .skill import NodeState, Skill, SkillState
from .transitions import (
    SPEC_CLASSES,
    DecisionState,
    estimator_from_spec,
    estimator_spec,
)

__all__ = ["FORMAT_NAME", "FORMAT_VERSION", "READ_VERSIONS", "load_skill", "save_skill"]

FORMAT_NAME = "learning.skill"
FORMAT_VERSION = 2
READ_VERSIONS = (1, 2)


class _Bad(Exception):
    """A malformed field (message names it); turned into SkillFileError with the path."""


# --------------------------------------------------------------------------- JSON values


def _json_value(value, where: str):
    """``value`` as plain JSON (numpy scalars and arrays converted), or LearningTypeError."""
    if isinstance(value, np.ndarray):
        if value.dtype == object:
            raise LearningTypeError(f"{where}: object arrays cannot be stored in a skill file")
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
        return [_json_value(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise LearningTypeError(f"{where}: key {k!r} is not a str (JSON object keys are)")
            out[k] = _json_value(v, f"{where}[{k!r}]")
        return out
    raise LearningTypeError(
        f"{where}: {type(value).__name__} cannot be stored in a skill file (JSON values only)"
    )


def _label(x, where: str):
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, bool) or not isinstance(x, int | str):
        raise LearningTypeError(f"{where}: MP label {x!r} must be int or str to be saved")
    return x


# --------------------------------------------------------------------------- save


class _Writer:
    def __init__(self) -> None:
        self.arrays: dict[str, np.ndarray] = {}

    def put(self, key: str, value) -> str:
        a = np.asarray(value)
        if a.dtype == object:
            raise LearningTypeError(f"cannot store {key!r}: object arrays are not allowed")
        if key in self.arrays:
            raise LearningTypeError(f"duplicate array key {key!r}")
        self.arrays[key] = a
        return key


def _decision_entry(dec: DecisionState, prefix: str, w: _Writer) -> dict:
    return {
        "kind": dec.kind,
        "classes": w.put(f"{prefix}/classes", np.asarray(dec.classes, dtype=np.int64)),
        "n_features": int(dec.n_features),
        "arrays": {k: w.put(f"{prefix}/{k}", v) for k, v in dec.arrays.items()},
        "params": _json_value(dict(dec.params), f"{prefix}.params"),
        "scaler": None
        if dec.scaler is None
        else {
            "mean": w.put(f"{prefix}/scaler_mean", dec.scaler[0]),
            "scale": w.put(f"{prefix}/scaler_scale", dec.scaler[1]),
        },
        "step_names": None if dec.step_names is None else list(dec.step_names),
        "estimator": dec.estimator,
        "estimator_params": _json_value(dict(dec.estimator_params), f"{prefix}.estimator_params"),
    }


def _npz_path(path: Path) -> Path:
    return path if path.suffix == ".npz" else path.with_name(path.name + ".npz")


def _write_atomic(path: Path, arrays: dict, overwrite: bool) -> None:
    """Write the archive to a temporary file beside ``path``, then rename it into place.

    A failed save leaves no partial file and never damages an existing one.
    """
    if path.is_dir():
        raise SkillFileError(f"{path}: is a directory")
    if path.exists() and not overwrite:
        raise SkillFileError(f"{path}: file exists; pass overwrite=True to replace it")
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
    """Save a fitted skill (format ``learning.skill`` v2, see module docstring).

    Parameters
    ----------
    skill : Skill
        Fitted.
    path : str or path-like
        ``.npz`` is appended if missing; the returned path is the file actually written.
    metadata : dict, optional
        Free-form JSON (str keys; str, int, finite float, bool, None, lists, dicts; numpy
        scalars and arrays are converted to numbers and lists). Given back by
        :func:`load_skill` as ``skill.metadata_``. Default: the skill's own ``metadata_``
        (``{}`` after ``fit``).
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
        ``metadata`` or a parameter is not JSON, or a classifier cannot be stored.
    NotFittedError
        The skill is not fitted.
    """
    if metadata is not None and not isinstance(metadata, dict):
        raise LearningTypeError(f"metadata must be a dict, got {type(metadata).__name__}")
    state = skill.fitted_state()
    md = _json_value(state.metadata if metadata is None else metadata, "metadata")
    path = _npz_path(Path(path))
    w = _Writer()
    params = dict(state.params)
    clf = params["classifier"]
    params["classifier"] = clf if isinstance(clf, str) else {"estimator": estimator_spec(clf)}
    params["shared_features"] = [
        [c, None if d is None else list(d)] for c, d in state.shared_features
    ]
    params = _json_value(params, "params")
    goals = []
    for i, lab in enumerate(state.goals):
        goals.append(
            {
                "label": _label(lab, "goals"),
                "goal": w.put(f"goals/{i}", state.goals[lab]),
                "sigma": w.put(f"sigmas/{i}", state.sigmas[lab]),
            }
        )
    nodes = []
    for n, ns in enumerate(state.nodes):
        if ns is None:
            nodes.append(None)
            continue
        entry = {
            "inputs": [_label(x, f"nodes[{n}].inputs") for x in ns.inputs],
            "n_features": int(ns.n_features),
        }
        if ns.same_as is not None:
            entry["same_as_node"] = int(ns.same_as)
        else:
            entry["decision"] = _decision_entry(ns.decision, f"nodes/{n}", w)
        nodes.append(entry)
    header = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "library_versions": {"numpy": np.__version__, "scikit-learn": sklearn.__version__},
        "params": params,
        "mp_library": state.mp_library.to_dict(),
        "layout": [[c, int(wd)] for c, wd in state.layout],
        "mp_order": [_label(x, "mp_order") for x in state.mp_order],
        "goals": goals,
        "graph": state.graph.to_dict(),
        "nodes": nodes,
        "metadata": md,
    }
    text = json.dumps(header, allow_nan=False)
    w.arrays["header"] = np.frombuffer(text.encode("utf-8"), dtype=np.uint8)
    _write_atomic(path, w.arrays, overwrite)
    return path


# --------------------------------------------------------------------------- read


def _read(path: Path) -> tuple[dict, dict]:
    if not path.is_file():
        raise SkillFileError(f"{path}: no such skill file")
    if not zipfile.is_zipfile(path):
        raise SkillFileError(f"{path}: not a skill file (not an npz/zip archive)")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, OSError, EOFError, zlib.error, NotImplementedError) as exc:
        # NotImplementedError: zipfile's answer to a corrupted version or compression field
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
    if ver not in READ_VERSIONS:
        raise SkillFileError(
            f"{path}: unsupported {FORMAT_NAME} version {ver} (this code reads "
            f"{', '.join(map(str, READ_VERSIONS))})"
        )
    return header, arrays


def _field(obj, key: str, types, where: str):
    """``obj[key]`` checked to be of ``types`` (a bool is not an int), or _Bad naming it."""
    if not isinstance(obj, dict):
        raise _Bad(f"{where} is not a JSON object")
    if key not in obj:
        raise _Bad(f"{where} lacks field {key!r}")
    v = obj[key]
    ts = types if isinstance(types, tuple) else (types,)
    if not isinstance(v, ts) or (isinstance(v, bool) and bool not in ts):
        names = {dict: "an object", list: "a list", str: "a string", int: "an integer"}
        want = " or ".join(names.get(t, t.__name__) for t in ts)
        raise _Bad(f"{where}.{key} is a {type(v).__name__}, not {want}")
    return v


def _array(arrays: dict, key, where: str) -> np.ndarray:
    if not isinstance(key, str):
        raise _Bad(f"{where}: array reference {key!r} is not a string")
    try:
        return arrays[key]
    except KeyError:
        raise _Bad(f"{where}: skill file lacks array {key!r}") from None


def _int(v, where: str) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise _Bad(f"{where} is {v!r}, not an integer")
    return v


def _common(header: dict, arrays: dict) -> dict:
    """Fields read the same way in v1 and v2."""
    lib = _field(header, "mp_library", dict, "header")
    graph = _field(header, "graph", dict, "header")
    goals, sigmas = {}, {}
    for i, g in enumerate(_field(header, "goals", list, "header")):
        where = f"goals[{i}]"
        lab = _field(g, "label", (int, str), where)
        goals[lab] = np.asarray(_array(arrays, _field(g, "goal", str, where), where), dtype=float)
        sigmas[lab] = np.asarray(
            _array(arrays, _field(g, "sigma", str, where), where), dtype=float
        )
    layout = []
    for i, e in enumerate(_field(header, "layout", list, "header")):
        if not isinstance(e, list) or len(e) != 2:
            raise _Bad(f"layout[{i}] is not [channel, width]")
        layout.append((e[0], e[1]))
    try:
        mp_library = MPLibrary.from_dict(lib)
    except (LearningError, KeyError, TypeError, ValueError) as exc:
        raise _Bad(f"mp_library: {exc}") from None
    try:
        seq_graph = SequenceGraph.from_dict(graph)
    except (LearningError, KeyError, TypeError, ValueError) as exc:
        raise _Bad(f"graph: {exc}") from None
    return {
        "mp_library": mp_library,
        "graph": seq_graph,
        "goals": goals,
        "sigmas": sigmas,
        "layout": layout,
    }


def _params(header: dict, classifier_spec) -> tuple[dict, list]:
    params = dict(_field(header, "params", dict, "header"))
    clf = params.get("classifier", "svm")
    if isinstance(clf, dict):
        est = _field(clf, "estimator", dict, "params.classifier")
        try:
            params["classifier"] = estimator_from_spec(classifier_spec(est))
        except (LearningError, TypeError) as exc:
            raise _Bad(f"params.classifier: {exc}") from None
    elif not isinstance(clf, str):
        raise _Bad(f"params.classifier is a {type(clf).__name__}, not a name or an estimator")
    shared = _field(params, "shared_features", list, "params")
    sel = []
    for i, e in enumerate(shared):
        if not isinstance(e, list) or len(e) != 2:
            raise _Bad(f"params.shared_features[{i}] is not [channel, dims]")
        sel.append((e[0], e[1]))
    return params, sel


def _decision_v2(d: dict, arrays: dict, where: str) -> DecisionState:
    kind = _field(d, "kind", str, where)
    classes = _array(arrays, _field(d, "classes", str, where), f"{where}.classes")
    nf = _int(_field(d, "n_features", int, where), f"{where}.n_features")
    refs = _field(d, "arrays", dict, where)
    arr = {k: _array(arrays, v, f"{where}.arrays.{k}") for k, v in refs.items()}
    scaler = d.get("scaler")
    if scaler is not None:
        scaler = (
            _array(arrays, _field(scaler, "mean", str, f"{where}.scaler"), f"{where}.scaler"),
            _array(arrays, _field(scaler, "scale", str, f"{where}.scaler"), f"{where}.scaler"),
        )
    names = d.get("step_names")
    if names is not None and (
        not isinstance(names, list) or len(names) != 2 or not all(isinstance(n, str) for n in names)
    ):
        raise _Bad(f"{where}.step_names is not two strings")
    return DecisionState(
        kind,
        classes,
        nf,
        arr,
        _field(d, "params", dict, where),
        scaler,
        None if names is None else tuple(names),
        _field(d, "estimator", str, where),
        _estimator_params(_field(d, "estimator", str, where),
                          _field(d, "estimator_params", dict, where), where),
    )


def _estimator_params(name: str, params: dict, where: str) -> dict:
    """Hyperparameters the named class knows (unknown class: none kept)."""
    cls = SPEC_CLASSES.get(name)
    if cls is None:
        return {}
    known = cls().get_params(deep=False)
    unknown = sorted(set(params) - set(known))
    if unknown:
        raise _Bad(f"{where}.estimator_params: {name} has no hyperparameter {unknown[0]!r}")
    return dict(params)


def _nodes(header: dict, arrays: dict, decision) -> list:
    out = []
    for n, spec in enumerate(_field(header, "nodes", list, "header")):
        where = f"nodes[{n}]"
        if spec is None:
            out.append(None)
            continue
        inputs = tuple(_field(spec, "inputs", list, where))
        nf = _int(_field(spec, "n_features", int, where), f"{where}.n_features")
        shared = decision(spec, arrays, where)
        if isinstance(shared, int):
            out.append(NodeState(inputs, nf, same_as=shared))
        else:
            out.append(NodeState(inputs, nf, shared))
    return out


def _node_v2(spec: dict, arrays: dict, where: str):
    if "same_as_node" in spec:
        return _int(spec["same_as_node"], f"{where}.same_as_node")
    return _decision_v2(_field(spec, "decision", dict, where), arrays, f"{where}.decision")


def _state_v2(header: dict, arrays: dict) -> SkillState:
    params, shared = _params(header, lambda spec: spec)
    md = _field(header, "metadata", dict, "header") if "metadata" in header else {}
    return SkillState(
        params=params,
        shared_features=shared,
        mp_order=list(_field(header, "mp_order", list, "header")),
        nodes=_nodes(header, arrays, _node_v2),
        metadata=md,
        **_common(header, arrays),
    )


# --------------------------------------------------------------------------- version 1


def _v1_spec(state: dict) -> dict:
    """A v1 ``vars`` estimator state as an estimator spec (class name + hyperparameters)."""
    name = _field(state, "type", str, "estimator")
    attrs = _field(state, "attrs", dict, f"{name} state")
    cls = SPEC_CLASSES.get(name)
    if cls is None:
        raise _Bad(f"estimator type {name!r} is not allowed in a skill file")
    if name == "Pipeline":
        steps = _field(_field(attrs, "steps", dict, "Pipeline"), "steps", list, "Pipeline")
        return {
            "class": "Pipeline",
            "steps": [[n, s if s == "passthrough" else _v1_spec(s)] for n, s in steps],
        }
    known = cls().get_params(deep=False)
    params = {}
    for k, spec in attrs.items():
        if k in known and isinstance(spec, dict):
            if "json" in spec:
                params[k] = spec["json"]
            elif "tuple" in spec:
                params[k] = tuple(spec["tuple"])
    return {"class": name, "params": params}


def _node_v1(spec: dict, arrays: dict, where: str):
    est = _field(spec, "estimator", dict, where)
    if "same_as_node" in est:
        return _int(est["same_as_node"], f"{where}.estimator.same_as_node")
    fast = _field(spec, "fast", dict, where)
    fw = f"{where}.fast"
    kind = _field(fast, "kind", str, fw)
    classes = _array(arrays, _field(fast, "classes", str, fw), f"{fw}.classes")
    nf = _int(_field(fast, "n_features", int, fw), f"{fw}.n_features")
    arr, params = {}, {}
    for k, key in _field(fast, "arrays", dict, fw).items():
        a = _array(arrays, key, f"{fw}.arrays.{k}")
        if a.ndim == 0:
            params[k] = a.item()
        else:
            arr[k] = a
    scaler = None
    if "scaler_mean" in arr or "scaler_scale" in arr:
        if "scaler_mean" not in arr or "scaler_scale" not in arr:
            raise _Bad(f"{fw}.arrays: scaler_mean and scaler_scale come together")
        scaler = (arr.pop("scaler_mean"), arr.pop("scaler_scale"))
    etype = _field(est, "type", str, f"{where}.estimator")
    names = None
    if etype == "_Constant":
        ename, eparams = "ConstantClassifier", {}
    else:
        s = _v1_spec(est)
        if s["class"] == "Pipeline":
            inner = [(n, st) for n, st in s["steps"] if st != "passthrough"]
            if scaler is not None and len(inner) == 2:
                names = (str(inner[0][0]), str(inner[1][0]))
            s = inner[-1][1]
        ename, eparams = s["class"], s["params"]
    return DecisionState(kind, classes, nf, arr, params, scaler, names, ename, eparams)


def _state_v1(header: dict, arrays: dict) -> SkillState:
    params, shared = _params(header, _v1_spec)
    return SkillState(
        params=params,
        shared_features=shared,
        mp_order=list(_field(header, "table_order", list, "header")),
        nodes=_nodes(header, arrays, _node_v1),
        metadata=_field(header, "metadata", dict, "header") if "metadata" in header else {},
        **_common(header, arrays),
    )


# --------------------------------------------------------------------------- load


def load_skill(path: str | PathLike) -> Skill:
    """Load a skill saved by :func:`save_skill` (format v2, or v1 of earlier versions).

    Returns
    -------
    Skill
        Fitted: ``goals_``, ``sigmas_``, ``graph_``, ``fast_`` and ``estimators_`` rebuilt
        from the stored decision numbers (estimators: see
        :func:`learning.transitions.estimator_from_state`); ``metadata_`` is the dict given to
        :func:`save_skill` (``{}`` when absent).

    Raises
    ------
    SkillFileError
        For a missing, corrupted, foreign, unsupported or inconsistent file; the message names
        the file and the field.
    """
    path = Path(path)
    header, arrays = _read(path)
    try:
        state = (_state_v1 if header["version"] == 1 else _state_v2)(header, arrays)
        return Skill.from_fitted_state(state)
    except _Bad as exc:
        raise SkillFileError(f"{path}: {exc}") from None
    except LearningError as exc:
        raise SkillFileError(f"{path}: {exc}") from exc
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
        raise SkillFileError(
            f"{path}: malformed skill description ({type(exc).__name__}: {exc})"
        ) from exc

"""Loaders for the external demonstration data in ``../shared/datasets`` (see its README).

The folder is found through ONE setting: the environment variable ``WAMCTL_DATASETS``; if it
is unset, ``<repository root>/../shared/datasets``. The files are never copied into the
repository.

* :func:`load_carrot_grating` — EPFL LASA, KUKA LWR, 12 demonstrations, labels 1 reach,
  2 grate, 3 back. Channels ``"position"`` (x, y, z [m]) and ``"orientation"``
  (qi, qj, qk, qw).
* :func:`load_zucchini_peeling` — EPFL LASA, bimanual, 2 demonstrations, labels 1-5. Channels
  per arm ``"arm{1,2}_position"`` (3), ``"arm{1,2}_orientation"`` (4), ``"arm{1,2}_force"`` (3),
  ``"arm{1,2}_torque"`` (3), rows 0-12 and 13-25 of the (26, T) arrays in that order.
* :func:`load_peeling_label_sequences` — per-sample labels of three further peeling demos.
* :func:`load_lasa_handwriting` — one shape of the LASA handwriting set, 7 demonstrations with
  ``"position"`` (2) and ``"velocity"`` (2), time stamps from the file; every demonstration ends
  at the origin and is labelled with a single MP (label ``0``).

The EPFL files carry no time stamps; their ``time`` is the sample index divided by
``sample_rate`` (default 1.0, i.e. time in samples), which only matters to the attractor-fit
extension. Licences and citations: see the datasets README.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .demonstration import Demonstration
from .errors import DatasetError

__all__ = [
    "DATASETS_ENV",
    "datasets_root",
    "lasa_shapes",
    "load_carrot_grating",
    "load_lasa_handwriting",
    "load_peeling_label_sequences",
    "load_zucchini_peeling",
]

DATASETS_ENV = "WAMCTL_DATASETS"


def datasets_root() -> Path:
    """The external-data folder: ``$WAMCTL_DATASETS`` or ``<repo root>/../shared/datasets``."""
    env = os.environ.get(DATASETS_ENV)
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[1].parent / "shared" / "datasets"


def _file(root, *parts) -> Path:
    root = datasets_root() if root is None else Path(root)
    p = root.joinpath(*parts)
    if not p.is_file():
        raise DatasetError(f"data file {p} not found (set {DATASETS_ENV} to the datasets folder)")
    return p


def _loadmat(path: Path, **kw) -> dict:
    from scipy.io import loadmat

    try:
        return loadmat(path, **kw)
    except (ValueError, OSError, TypeError) as exc:
        raise DatasetError(f"{path}: cannot read as a MATLAB file ({exc})") from exc


def _need(m: dict, key: str, path: Path):
    if key not in m:
        have = sorted(k for k in m if not k.startswith("__"))
        raise DatasetError(f"{path}: variable {key!r} missing (has {have})")
    return m[key]


def _labels(x, n: int, where: str) -> np.ndarray:
    lab = np.asarray(x).ravel()
    if lab.shape != (n,):
        raise DatasetError(f"{where}: {lab.shape[0]} labels for {n} samples")
    if not np.all(np.isfinite(lab.astype(float))) or np.any(lab != np.round(lab)):
        raise DatasetError(f"{where}: labels are not integers")
    return lab.astype(np.int64)


def load_carrot_grating(root=None, sample_rate: float = 1.0) -> list[Demonstration]:
    """The 12 carrot-grating demonstrations (``CarrotGrating_robot.mat``).

    Returns
    -------
    list of Demonstration
        Channels ``"position"`` (n, 3) and ``"orientation"`` (n, 4); labels 1, 2, 3.
    """
    path = _file(root, "epfl_lasa", "CarrotGrating_robot.mat")
    m = _loadmat(path, squeeze_me=True)
    data, states = _need(m, "Data", path), _need(m, "True_states", path)
    if len(data) != len(states):
        raise DatasetError(f"{path}: {len(data)} demonstrations but {len(states)} label arrays")
    out = []
    for i, (d, s) in enumerate(zip(data, states, strict=True)):
        d = np.asarray(d, dtype=float)
        if d.ndim != 2 or d.shape[1] != 7:
            raise DatasetError(f"{path}: Data[{i}] has shape {d.shape}, expected (T, 7)")
        n = d.shape[0]
        out.append(
            Demonstration(
                np.arange(n) / sample_rate,
                {"position": d[:, :3], "orientation": d[:, 3:7]},
                _labels(s, n, f"{path}: True_states[{i}]"),
                name=f"carrot_grating_{i}",
                meta={"source": "EPFL LASA ICSC-HMM test data", "robot": "KUKA LWR"},
            )
        )
    return out


def load_zucchini_peeling(root=None, sample_rate: float = 1.0) -> list[Demonstration]:
    """The 2 bimanual zucchini-peeling demonstrations (``proc-data-noObj.mat``).

    Returns
    -------
    list of Demonstration
        Channels ``arm{1,2}_{position,orientation,force,torque}``; labels 1-5.
    """
    path = _file(root, "epfl_lasa", "proc-data-noObj.mat")
    m = _loadmat(path, squeeze_me=True)
    data, states = _need(m, "Data_noObj", path), _need(m, "True_states_noObj", path)
    if len(data) != len(states):
        raise DatasetError(f"{path}: {len(data)} demonstrations but {len(states)} label arrays")
    out = []
    for i, (d, s) in enumerate(zip(data, states, strict=True)):
        d = np.asarray(d, dtype=float)
        if d.ndim != 2 or d.shape[0] != 26:
            raise DatasetError(f"{path}: Data_noObj[{i}] has shape {d.shape}, expected (26, T)")
        x = d.T
        ch = {}
        for a, off in (("arm1", 0), ("arm2", 13)):
            ch[f"{a}_position"] = x[:, off : off + 3]
            ch[f"{a}_orientation"] = x[:, off + 3 : off + 7]
            ch[f"{a}_force"] = x[:, off + 7 : off + 10]
            ch[f"{a}_torque"] = x[:, off + 10 : off + 13]
        n = x.shape[0]
        out.append(
            Demonstration(
                np.arange(n) / sample_rate,
                ch,
                _labels(s, n, f"{path}: True_states_noObj[{i}]"),
                name=f"zucchini_peeling_{i}",
                meta={"source": "EPFL LASA ICSC-HMM test data", "robot": "2x KUKA LWR"},
            )
        )
    return out


def load_peeling_label_sequences(root=None) -> list[np.ndarray]:
    """Per-sample labels of the three further peeling demonstrations (``proc-labels.mat``)."""
    path = _file(root, "epfl_lasa", "proc-labels.mat")
    m = _loadmat(path, squeeze_me=True)
    states = _need(m, "True_states", path)
    return [
        _labels(s, np.asarray(s).size, f"{path}: True_states[{i}]") for i, s in enumerate(states)
    ]


def lasa_shapes(root=None) -> list[str]:
    """Names of the LASA handwriting shapes present."""
    root = datasets_root() if root is None else Path(root)
    folder = root / "lasa_handwriting"
    if not folder.is_dir():
        raise DatasetError(f"{folder} not found (set {DATASETS_ENV} to the datasets folder)")
    return sorted(p.stem for p in folder.glob("*.mat"))


def load_lasa_handwriting(shape: str, root=None) -> list[Demonstration]:
    """The 7 demonstrations of one LASA handwriting shape (e.g. ``"Angle"``).

    Returns
    -------
    list of Demonstration
        Channels ``"position"`` (1000, 2) and ``"velocity"`` (1000, 2), ``time`` from the
        file, all samples labelled ``0``. Every demonstration ends at the origin.
    """
    path = _file(root, "lasa_handwriting", f"{shape}.mat")
    m = _loadmat(path)
    demos = _need(m, "demos", path)
    out = []
    try:
        for k in range(demos.shape[1]):
            rec = demos[0][k][0][0]
            pos = np.asarray(rec["pos"], dtype=float).T
            vel = np.asarray(rec["vel"], dtype=float).T
            t = np.asarray(rec["t"], dtype=float).ravel()
            out.append(
                Demonstration(
                    t,
                    {"position": pos, "velocity": vel},
                    np.zeros(t.size, dtype=np.int64),
                    name=f"lasa_{shape}_{k}",
                    meta={"source": "LASA handwriting dataset"},
                )
            )
    except (IndexError, KeyError, ValueError, TypeError) as exc:
        raise DatasetError(f"{path}: unexpected layout of 'demos' ({exc})") from exc
    return out

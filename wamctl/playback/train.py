"""From recordings to a skill file: what ``wamctl learn`` does, as functions.

:func:`train_skill` loads MCAP demonstrations (:func:`wamctl.record.load_demonstration`),
fits :class:`learning.Skill` with the MP library's task spaces and features, and returns the
skill with a report: each MP's learned goal and its spread over demonstrations (the goal
learned from each demonstration alone: the standard deviation per dimension and the largest
distance from the goal learned from all), the sequence graph, and a leave-one-demonstration-
out transition accuracy (fit on all demonstrations but one, run the skill's own runner over
the held-out one's observations: the fraction of samples whose active MP is the taught one,
and whether the MP sequence is the taught sequence).

:func:`save_trained_skill` writes the skill (``learning.io``, no pickle) with the MP library
and the report as metadata, so ``wamctl play`` knows each MP's spaces, hand command and
force terms from the file alone; :func:`load_trained_skill` reads it back.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np

from wamctl.errors import ConfigurationError
from wamctl.mp_library import MPLibraryFile

__all__ = ["align_orientations", "load_trained_skill", "save_trained_skill", "train_skill"]

GRAPHS = ("global", "local", "full")
#: Smallest standard deviation of a task dimension in an MP's goal-distance Σ, per space: what
#: the playback controllers can hold (≈ 1 cm; ≈ 0.06 rad of orientation in quaternion
#: components; 0.1 rad of a finger). See ``learning.Skill(sigma_floor=...)``.
SIGMA_FLOOR = {"tool_position": 0.03, "tool_orientation": 0.03, "hand": 0.1}
CLASSIFIERS = ("svm", "lr", "klr", "ivm", "gmm")


def _demos(paths: Sequence[str | PathLike[str]], every: int) -> list[Any]:
    from wamctl.record import load_demonstration

    if not paths:
        raise ConfigurationError("no demonstrations given")
    return [load_demonstration(p, every=every, name=Path(p).stem) for p in paths]


def align_orientations(demos: Sequence[Any], channel: str = "tool_orientation") -> list[Any]:
    """The demonstrations with every quaternion series in one hemisphere.

    ``q`` and ``-q`` are the same orientation. Each recording is continuous (its first sample
    chooses the sign), but two recordings that start near a 180° rotation (w ≈ 0, e.g. the
    tool palm down) can start on opposite sides, and then the goal learned per component is
    the mean of two opposite quaternions. The reference is the first sample of the first
    demonstration; a demonstration whose first sample points away from it is returned negated
    whole (a new ``Demonstration``; the others are returned as they are). The playback
    observes in the same hemisphere (:class:`~wamctl.playback.SkillBlock` chooses the sign
    nearer the skill's goals).
    """
    from learning import Demonstration

    ref = None
    out = []
    for d in demos:
        q = d.channels.get(channel)
        if q is None or len(q) == 0:
            out.append(d)
            continue
        if ref is None:
            ref = np.array(q[0], dtype=float)
        if float(np.dot(q[0], ref)) < 0.0:
            chans = {**d.channels, channel: -np.asarray(q)}
            d = Demonstration.from_arrays(d.time, d.labels, name=d.name, **chans)
        out.append(d)
    return out


def _check_channels(demos: list[Any], library: MPLibraryFile) -> None:
    need = library.channels()
    for d in demos:
        have = set(d.channels) if hasattr(d, "channels") else set()
        for ch in need:
            if have and ch not in have:
                raise ConfigurationError(
                    f"demonstration {d.name!r} has no channel {ch!r}, which the library uses "
                    f"(it has {sorted(have)})")
        for lab in d.label_sequence():
            if lab not in library:
                raise ConfigurationError(
                    f"demonstration {d.name!r} marks MP {lab!r}, which is not in the library "
                    f"{library.source} ({library.names})")


def train_skill(demos: Sequence[Any], library: MPLibraryFile, *, graph: str = "global",
                classifier: str = "svm", seed: int = 0, loo: bool = True,
                classifier_params: dict[str, Any] | None = None,
                standardize: bool = False,
                goal_method: str = "paper") -> tuple[Any, dict[str, Any]]:
    """Fit a skill on demonstrations and describe it.

    Parameters
    ----------
    demos : sequence of learning.Demonstration
        E.g. ``[load_demonstration(p) for p in paths]``.
    library : MPLibraryFile
    graph : {"global", "local", "full"}
    classifier : {"svm", "lr", "klr", "ivm", "gmm"}
    seed : int
    loo : bool
        Compute the leave-one-demonstration-out accuracy (one more fit per demonstration).
    standardize : bool
        Scale each classifier's inputs (``learning.Skill(standardize=True)``): raw feature
        channels in metres (e.g. ``tool_position``) are otherwise invisible to an RBF kernel
        beside goal-distance features in [0, 1].
    goal_method : {"paper", "attractor", "mean", "last"}
        How each MP's goal is learned (``learning.Skill(goal_method=...)``; default the
        paper's).

    Returns
    -------
    skill : learning.Skill
    report : dict
        ``goals`` (per MP: ``goal``, ``spread_std``, ``spread_max``, ``demonstrations``),
        ``graph`` (kind, nodes, edges, dot), ``loo`` (per held-out demonstration and mean),
        ``demonstrations``, ``samples``.
    """
    from learning import Skill

    if graph not in GRAPHS:
        raise ConfigurationError(f"graph must be one of {list(GRAPHS)}, got {graph!r}")
    if classifier not in CLASSIFIERS:
        raise ConfigurationError(
            f"classifier must be one of {list(CLASSIFIERS)}, got {classifier!r}")
    demos = list(demos)
    if not demos:
        raise ConfigurationError("no demonstrations given")
    _check_channels(demos, library)
    demos = align_orientations(demos)
    lib = library.learning_library()

    def fit(ds: list[Any]) -> Any:
        return Skill(graph=graph, classifier=classifier, classifier_params=classifier_params,
                     sigma_floor=dict(SIGMA_FLOOR), standardize=standardize,
                     goal_method=goal_method, random_state=seed).fit(ds, lib)

    skill = fit(demos)
    report: dict[str, Any] = {
        "start": _start_pose(demos),
        "demonstrations": [d.name for d in demos],
        "samples": int(sum(len(d) for d in demos)),
        "graph_kind": graph, "classifier": classifier, "seed": seed,
        "goals": _goal_report(skill, demos, lib),
        "graph": _graph_report(skill.graph_),
    }
    if loo and len(demos) >= 2:
        rows = []
        for i, held in enumerate(demos):
            rest = demos[:i] + demos[i + 1:]
            try:
                s = fit(rest)
                rows.append(_replay_accuracy(s, held))
            except Exception as exc:  # a training set that lacks an MP: counted, named
                rows.append({"demonstration": held.name, "accuracy": None,
                             "sequence_ok": False, "error": f"{type(exc).__name__}: {exc}"})
        accs = [r["accuracy"] for r in rows if r["accuracy"] is not None]
        report["loo"] = {"per_demonstration": rows,
                         "mean_accuracy": float(np.mean(accs)) if accs else None,
                         "sequences_ok": int(sum(bool(r["sequence_ok"]) for r in rows))}
    else:
        report["loo"] = None
    return skill, report


def _start_pose(demos: list[Any]) -> dict[str, Any] | None:
    """Where the demonstrations began: mean first tool position, and the first orientation
    (quaternions averaged in one hemisphere and normalised)."""
    try:
        p = np.mean([d.channel("tool_position")[0] for d in demos], axis=0)
    except Exception:  # a skill without tool positions: no start pose
        return None
    out: dict[str, Any] = {"position": [float(v) for v in p]}
    try:
        q = np.mean([d.channel("tool_orientation")[0] for d in demos], axis=0)
        out["quaternion"] = [float(v) for v in q / np.linalg.norm(q)]
    except Exception:
        pass
    return out


def start_pose(skill: Any) -> tuple[np.ndarray, np.ndarray | None] | None:
    """The start pose stored by :func:`save_trained_skill`: position (3,) and orientation
    (3, 3) or None; None for a skill without one."""
    from wamctl.dynamics.rotations import matrix_from_quaternion

    meta = getattr(skill, "metadata_", None) or {}
    st = (meta.get("training") or {}).get("start")
    if not st:
        return None
    q = st.get("quaternion")
    return (np.asarray(st["position"], dtype=float),
            None if q is None else matrix_from_quaternion(np.asarray(q, dtype=float)))


def _goal_report(skill: Any, demos: list[Any], lib: Any) -> dict[str, Any]:
    from learning.goals import learn_goals

    out: dict[str, Any] = {}
    for lab, goal in skill.goals_.items():
        mp = lib[lab]
        per_demo = []
        for d in demos:
            pieces = [mp.task_state(d)[seg.slice] for seg in d.segments() if seg.label == lab]
            pieces = [p for p in pieces if len(p) >= 2]
            if pieces:
                per_demo.append(np.asarray(learn_goals(pieces), dtype=float))
        g = np.asarray(goal, dtype=float)
        if per_demo:
            P = np.vstack(per_demo)
            std = P.std(axis=0)
            far = float(np.max(np.linalg.norm(P - g, axis=1)))
        else:
            std, far = np.full(g.shape, np.nan), float("nan")
        out[str(lab)] = {"goal": [float(v) for v in g], "spread_std": [float(v) for v in std],
                         "spread_max": far, "demonstrations": len(per_demo),
                         "spaces": [c for c, _ in mp.task_channels]}
    return out


def _graph_report(g: Any) -> dict[str, Any]:
    return {"kind": g.kind, "nodes": [str(x) for x in g.nodes],
            "edges": [[int(i), int(j)] for i, j in sorted(g.edges)],
            "initial": [int(i) for i in g.initial_nodes()], "dot": g.to_dot()}


def _replay_accuracy(skill: Any, demo: Any) -> dict[str, Any]:
    obs = skill.observations(demo)
    pred = skill.runner().run(obs)
    labels = list(demo.labels)
    acc = float(np.mean([p == t for p, t in zip(pred, labels, strict=True)]))
    seq = [pred[0]] + [b for a, b in itertools.pairwise(pred) if b != a]
    return {"demonstration": demo.name, "accuracy": acc,
            "sequence": [str(s) for s in seq],
            "sequence_ok": seq == list(demo.label_sequence())}


def save_trained_skill(skill: Any, path: str | PathLike[str], library: MPLibraryFile,
                       report: dict[str, Any] | None = None, *, overwrite: bool = False) -> Path:
    """Write the skill with the library (and the training report) as metadata; an existing
    file is replaced only with ``overwrite`` (the write is atomic either way)."""
    from learning.io import save_skill

    p = Path(path)
    if p.suffix != ".npz":
        raise ConfigurationError(f"{p}: a skill file ends in .npz")
    meta = {"wamctl_library": library.to_dict(),
            "training": {k: v for k, v in (report or {}).items() if k != "graph"}}
    return Path(save_skill(skill, p, metadata=meta, overwrite=overwrite))


def load_trained_skill(path: str | PathLike[str]) -> tuple[Any, MPLibraryFile | None]:
    """Read a skill file; the library is None for a skill saved without one."""
    from learning.io import load_skill

    skill = load_skill(path)
    meta = getattr(skill, "metadata_", None) or {}
    lib = meta.get("wamctl_library")
    return skill, (MPLibraryFile.from_dict(lib, source=str(path)) if lib else None)

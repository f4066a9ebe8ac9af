"""PNG figures of an experiment report (matplotlib, Agg backend: no display needed).

One function per figure, each taking the report (or a part of it) and a path, so every
experiment's report gets the figures its keys allow; :func:`write_plots` writes all that
apply:

* :func:`plot_goals` — the goal figure (like the paper's Fig. 3/9): the demonstrated tool
  paths, the true goals, the goals the human aimed at, and the learned goals (report key
  ``goal_figure``: ``paths`` list of (n, 3), ``true``/``aimed``/``learned`` name -> (3,));
* :func:`plot_goal_errors` — ``e`` against the number of demonstrations, per σ and method
  (report keys ``error``, ``error_end_point_mean``, ``error_last_sample``,
  ``error_attractor_fit``, ``error_oracle``);
* :func:`plot_success` — transition and task success per classifier, one group per graph
  (``results``);
* :func:`plot_graph` — a learned sequence graph (``learned_graph``: graph kind ->
  ``{"nodes": [...], "edges": [[i, j], ...]}``, or one such dict).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from wamctl.errors import ConfigurationError

__all__ = ["plot_goal_errors", "plot_goals", "plot_graph", "plot_success", "write_plots"]

_METHOD_KEYS = (("error", "paper (eqs. 1-10)"), ("error_end_point_mean", "mean of end points"),
                ("error_last_sample", "DMP last sample"),
                ("error_attractor_fit", "attractor fit (ext.)"),
                ("error_oracle", "mean of aimed goals (oracle)"))


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: str | Path) -> str:
    p = Path(path)
    fig.savefig(p, dpi=110, bbox_inches="tight")
    _plt().close(fig)
    return str(p)


def plot_goals(figure: dict[str, Any], path: str | Path) -> str:
    """Tool paths (x-y and x-z views) with true, aimed and learned goals; the PNG's path."""
    import numpy as np

    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for ax, (i, j), lab in ((axes[0], (1, 0), ("y [m]", "x [m]")),
                            (axes[1], (1, 2), ("y [m]", "z [m]"))):
        for k, p in enumerate(figure.get("paths", [])):
            p = np.asarray(p, dtype=float)
            ax.plot(p[:, i], p[:, j], lw=0.8, color="0.6", label="demonstrations" if k == 0
                    else None)
        for key, style in (("aimed", dict(marker=".", color="tab:orange", s=18)),
                           ("true", dict(marker="x", color="k", s=60)),
                           ("learned", dict(marker="o", facecolors="none",
                                            edgecolors="tab:blue", s=70))):
            goals = figure.get(key) or {}
            pts = [np.asarray(v, dtype=float) for v in goals.values()]
            if key == "aimed":  # name -> list of per-demonstration goals
                pts = [q for v in pts for q in np.atleast_2d(v)]
            if pts:
                P = np.vstack(pts)
                ax.scatter(P[:, i], P[:, j], label=f"{key} goals", **style)
        ax.set_xlabel(lab[0])
        ax.set_ylabel(lab[1])
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="best")
    sig = figure.get("sigma")
    fig.suptitle("demonstrations and goals" + ("" if sig is None else f" (σ = {sig * 100:g} cm)"))
    return _save(fig, path)


def plot_goal_errors(report: dict[str, Any], path: str | Path) -> str:
    """``e`` [cm] after 1..N demonstrations, one panel per σ, one line per method."""
    errs = report.get("error")
    if not errs:
        raise ConfigurationError("the report has no 'error' (goal-learning) key")
    plt = _plt()
    sigmas = list(errs)
    fig, axes = plt.subplots(1, len(sigmas), figsize=(4.2 * len(sigmas), 3.8), squeeze=False)
    for ax, s in zip(axes[0], sigmas, strict=True):
        for key, label in _METHOD_KEYS:
            ys = (report.get(key) or {}).get(s)
            if ys is None:
                continue
            xs = range(1, len(ys) + 1)
            ys = [math.nan if y is None else 100 * y for y in ys]
            ax.plot(xs, ys, marker="o", ms=3, label=label)
        exp = (report.get("error_expected_oracle") or {}).get(s)
        if exp:
            ax.plot(range(1, len(exp) + 1), [100 * y for y in exp], "k:", lw=1,
                    label="3σ·sqrt(2/(πk))")
        ax.set_title(f"σ = {float(s) * 100:g} cm")
        ax.set_xlabel("demonstrations")
        ax.set_ylabel("e [cm]")
        ax.set_yscale("log")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7)
    return _save(fig, path)


def plot_success(report: dict[str, Any], path: str | Path) -> str:
    """Grouped bars: transition and task success [%] per classifier, per graph."""
    res = report.get("results")
    if not res:
        raise ConfigurationError("the report has no 'results'")
    plt = _plt()
    graphs = list(res)
    fig, axes = plt.subplots(1, len(graphs), figsize=(4.5 * len(graphs), 3.6), squeeze=False,
                             sharey=True)
    for ax, g in zip(axes[0], graphs, strict=True):
        clfs = list(res[g])
        x = range(len(clfs))
        w = 0.38
        for off, key, label in ((-w / 2, "transition_success", "transitions"),
                                (w / 2, "task_success", "task")):
            ys = [100 * (res[g][c].get(key) or 0.0) for c in clfs]
            ax.bar([i + off for i in x], ys, width=w, label=label)
        papers = [res[g][c].get("paper") for c in clfs]
        for i, p in enumerate(papers):
            if p is not None:
                ax.plot([i - w, i + w], [100 * p] * 2, "k--", lw=1)
        ax.set_xticks(list(x), clfs)
        ax.set_ylim(0, 105)
        ax.set_title(f"{g} graph")
        ax.grid(axis="y", alpha=0.3)
    axes[0][0].set_ylabel("success [%]")
    axes[0][0].legend(fontsize=8, loc="lower left")
    fig.suptitle(f"{report.get('experiment', '')}: reproduction (dashed: paper)")
    return _save(fig, path)


def plot_graph(graph: dict[str, Any], path: str | Path, title: str = "") -> str:
    """A sequence graph: nodes on a circle, edges as arrows (self-loops not drawn)."""
    nodes = [str(n) for n in graph.get("nodes", [])]
    if not nodes:
        raise ConfigurationError("the graph has no nodes")
    plt = _plt()
    n = len(nodes)
    angles = [math.pi / 2 - 2 * math.pi * k / n for k in range(n)]
    pos = [(math.cos(a), math.sin(a)) for a in angles]
    fig, ax = plt.subplots(figsize=(6, 6))
    for i, j in graph.get("edges", []):
        if i == j:
            continue
        (x0, y0), (x1, y1) = pos[i], pos[j]
        ax.annotate("", xy=(x1, y1), xytext=(x0, y0),
                    arrowprops=dict(arrowstyle="-|>", lw=1.0, color="0.3", shrinkA=18,
                                    shrinkB=18, connectionstyle="arc3,rad=0.12"))
    initial = set(graph.get("initial", []))
    for k, (x, y) in enumerate(pos):
        ax.scatter([x], [y], s=900, color="tab:green" if k in initial else "tab:blue",
                   alpha=0.25, zorder=2)
        ax.text(x, y, f"{k}\n{nodes[k]}", ha="center", va="center", fontsize=8, zorder=3)
    ax.set_xlim(-1.4, 1.4)
    ax.set_ylim(-1.4, 1.4)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title(title or f"{graph.get('kind', '')} graph")
    return _save(fig, path)


def write_plots(report: dict[str, Any], out_dir: str | Path) -> list[str]:
    """Every figure ``report`` has the keys for, as ``<experiment>_<figure>.png`` in
    ``out_dir`` (created); the paths written."""
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    stem = str(report.get("experiment", "experiment")).replace("/", "_")
    written = []
    if report.get("goal_figure"):
        written.append(plot_goals(report["goal_figure"], d / f"{stem}_goals.png"))
    if report.get("error"):
        written.append(plot_goal_errors(report, d / f"{stem}_goal_error.png"))
    if report.get("results"):
        written.append(plot_success(report, d / f"{stem}_success.png"))
    graphs = report.get("learned_graph") or {}
    if "nodes" in graphs:
        graphs = {graphs.get("kind", "learned"): graphs}
    for kind, g in graphs.items():
        written.append(plot_graph(g, d / f"{stem}_graph_{kind}.png",
                                  title=f"{stem}: learned {kind} graph"))
    return written

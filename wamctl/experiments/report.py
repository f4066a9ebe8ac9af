"""The report of an experiment run: its shape, and the markdown table printed at the end.

The JSON report (``wamctl experiment NAME --json``) is one object::

    {"experiment": str, "seed": int, "demos": int, "trials": int,
     "results": {graph: {classifier: {"transition_success": float | None,
                                      "task_success": float | None,
                                      "paper": float | None, ...}}},
     "by_training_set": {label: {graph: {classifier: {...}}}},   # single demos, pairs, ...
     ...experiment-specific keys (cylinders: "slips_injected", "slips_recovered";
        moving object: "error", "error_end_point_mean", "error_attractor_fit")...,
     "conditions": {...}}

``results`` holds the figures after training on all ``demos`` demonstrations; fractions are
in [0, 1]; ``paper`` is the paper's figure for that cell where it gives one, else null.
"""

from __future__ import annotations

from typing import Any

__all__ = ["cell", "goal_error_table", "markdown_table"]


def cell(transition_success: float | None, task_success: float | None,
         paper: float | None = None, **extra: Any) -> dict[str, Any]:
    """One ``results[graph][classifier]`` entry."""
    return {"transition_success": transition_success, "task_success": task_success,
            "paper": paper, **extra}


def _pct(x: float | None) -> str:
    return "—" if x is None else f"{100.0 * x:.1f} %"


def markdown_table(report: dict[str, Any]) -> str:
    """The ``results`` of ``report`` as a markdown table (graph × classifier)."""
    rows = ["| graph | classifier | transitions | task | paper |",
            "|---|---|---|---|---|"]
    for graph, by_clf in report.get("results", {}).items():
        for clf, c in by_clf.items():
            rows.append(f"| {graph} | {clf} | {_pct(c.get('transition_success'))} | "
                        f"{_pct(c.get('task_success'))} | {_pct(c.get('paper'))} |")
    errors = report.get("error")
    if errors:
        rows += ["", goal_error_table(report)]
    return "\n".join(rows)


def goal_error_table(report: dict[str, Any]) -> str:
    """The moving object's goal errors: ``e`` [cm] per σ after 1, 2, 4, ..., N demonstrations
    (one row per σ and method)."""
    methods = (("error", "paper"), ("error_end_point_mean", "end-point mean"),
               ("error_last_sample", "last sample (DMP)"),
               ("error_attractor_fit", "attractor fit"), ("error_oracle", "oracle"),
               ("error_expected_oracle", "3σ√(2/πk)"))
    first = next(iter(report["error"].values()))
    n = len(first)
    ks = sorted({k for k in (1, 2, 4, 8, n) if k <= n})
    rows = ["| σ [cm] | method | " + " | ".join(f"e after {k} [cm]" for k in ks) + " |",
            "|---|---|" + "---|" * len(ks)]
    for s in report["error"]:
        for key, label in methods:
            ys = (report.get(key) or {}).get(s)
            if ys is None:
                continue
            vals = " | ".join("—" if ys[k - 1] is None else f"{100 * ys[k - 1]:.2f}" for k in ks)
            rows.append(f"| {100 * float(s):g} | {label} | {vals} |")
    return "\n".join(rows)

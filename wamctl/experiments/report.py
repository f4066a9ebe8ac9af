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

__all__ = ["cell", "markdown_table"]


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
    return "\n".join(rows)

"""Shared bits of the benchmarks: run conditions and the target-field format."""

from __future__ import annotations

import os
import platform
import sys
from importlib import metadata
from typing import Any


def target(
    value: float, limit: float, *, higher_is_better: bool = False, unit: str = ""
) -> dict[str, Any]:
    """One target field: ``{"value", "target", "ok"}`` (plus the unit and direction)."""
    ok = value >= limit if higher_is_better else value <= limit
    out: dict[str, Any] = {"value": round(float(value), 6), "target": limit, "ok": bool(ok)}
    if unit:
        out["unit"] = unit
    out["better"] = "higher" if higher_is_better else "lower"
    return out


def conditions(**settings: Any) -> dict[str, Any]:
    """Machine, versions and the run's settings."""
    versions = {}
    for pkg in (
        "numpy",
        "python-can",
        "python-can-remote",
        "mujoco",
        "pin",
        "scikit-learn",
        "scipy",
    ):
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = None
    try:
        load = os.getloadavg()
    except OSError:
        load = None
    return {
        "machine": platform.machine(),
        "platform": platform.platform(),
        "cpu_count": os.cpu_count(),
        "python": sys.version.split()[0],
        "loadavg": load,
        "versions": versions,
        "settings": settings,
    }

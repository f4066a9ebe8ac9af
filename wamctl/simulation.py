"""The one seam between the ``wamctl`` applications and the simulator (``sim_bus``).

Applications (``cli``, ``teach``, ``playback``, ``demo``, ``experiments``) never import
``sim_bus`` themselves; they import what they need from here, so the dependency on the
simulator is one module deep and visible in one place. The core (``errors`` … ``control``)
never imports this module. Everything is imported lazily: a host without MuJoCo can run the
driver against a real WAM, and only a command that asks for the simulator pays the import.
"""

from __future__ import annotations

from typing import Any

__all__ = ["RemoteBridge", "SimServer", "scene_names", "sim_module"]


def sim_module(name: str) -> Any:
    """Import ``sim_bus.<name>`` (e.g. ``"human"``, ``"faults"``) and return the module."""
    import importlib

    return importlib.import_module(f"sim_bus.{name}")


def __getattr__(name: str) -> Any:  # PEP 562: lazy re-exports
    if name in ("SimServer", "RemoteBridge"):
        from sim_bus import server

        return getattr(server, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def scene_names() -> list[str]:
    """Names of the simulator's scenes."""
    from sim_bus.physics import scenes

    return sorted(getattr(scenes, "SCENES", {}) or [])

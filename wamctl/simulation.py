"""The one seam between the ``wamctl`` applications and the simulator (``sim_bus``).

Applications (``cli``, ``teach``, ``playback``, ``demo``, ``experiments``) never import
``sim_bus`` themselves; they import what they need from here, so the dependency on the
simulator is one module deep and visible in one place. The core (``errors`` … ``control``)
never imports this module. Everything is imported lazily: a host without MuJoCo can run the
driver against a real WAM, and only a command that asks for the simulator pays the import.
"""

from __future__ import annotations

from typing import Any

# SimServer and RemoteBridge are lazy re-exports (module __getattr__ below)
__all__ = ["TRACKED", "RemoteBridge", "SimServer", "sim_module", "sim_tracker"]  # noqa: F822


def sim_module(name: str) -> Any:
    """Import ``sim_bus.<name>`` (e.g. ``"human"``, ``"faults"``) and return the module."""
    import importlib

    return importlib.import_module(f"sim_bus.{name}")


def __getattr__(name: str) -> Any:  # PEP 562: lazy re-exports
    if name in ("SimServer", "RemoteBridge"):
        from sim_bus import server

        return getattr(server, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


#: Name of the simulator's tracked object in observation channels (``object:tracked``).
TRACKED = "tracked"


def sim_tracker(server: Any) -> Any:
    """A tracker for the teach and play modes: the scene's noisy magnetic tracker.

    Returns ``tracker() -> {"tracked": array (7,)}`` (position, quaternion x y z w, world
    frame), a channel fed from outside the control loop as on the robot. Only for the
    in-process lockstep simulator: there the world is stepped in the control thread, so the
    read is on the thread that owns it (a real-time world belongs to its physics thread).

    Raises
    ------
    ConfigurationError
        No in-process lockstep simulator, or its scene has no tracker.
    """
    import numpy as np

    from wamctl.dynamics.rotations import quaternion_from_matrix
    from wamctl.errors import ConfigurationError

    if server is None or not getattr(server, "lockstep", False):
        raise ConfigurationError("--tracker sim needs the in-process lockstep simulator "
                                 "(--sim --lockstep)")
    world = server.world
    world.tracker_pose()  # raises ConfigurationError for a scene without a tracker
    pose = np.zeros(7)

    def tracker() -> dict[str, Any]:
        T = world.tracker_pose()
        pose[:3] = T[:3, 3]
        quaternion_from_matrix(T[:3, :3], out=pose[3:])
        return {TRACKED: pose}

    return tracker

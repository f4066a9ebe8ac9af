"""Driver-side dynamics: Pinocchio on the shared URDF (:class:`WamDynamics`)."""

from __future__ import annotations

from wamctl.dynamics.wam import WamDynamics

__all__ = ["WamDynamics"]

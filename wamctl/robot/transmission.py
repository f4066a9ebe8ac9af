"""Cable transmissions of the arm: counts ↔ joint angles, joint torques → puck units (spec §5.4-5.5).

Given the joint-to-motor matrix ``j2mp`` (motor rad per joint rad), each puck's encoder
resolution CTS (counts per motor revolution) and IPNM (puck units per motor N·m)::

    m2jp = inv(j2mp)                 motor rad  → joint rad
    j2mt = m2jp.T                    joint N·m  → motor N·m
    j2pp = diag(CTS/2π) · j2mp       joint rad  → counts
    p2jp = m2jp · diag(2π/CTS)       counts     → joint rad
    j2pt = diag(IPNM) · j2mt         joint N·m  → puck torque units

All per-tick methods take an optional ``out`` array and allocate nothing when it is given.
"""

from __future__ import annotations

import math

import numpy as np

from wamctl.errors import ConfigurationError

__all__ = ["ArmTransmission", "default_j2mp"]


def default_j2mp(kind: str = "wam7w") -> np.ndarray:
    """The joint-to-motor matrix of a WAM model, from :mod:`wamctl.models.config`.

    Parameters
    ----------
    kind : {"wam7w", "wam7g", "wam4", "wam3"}

    Returns
    -------
    ndarray, shape (n, n)
    """
    if kind == "wam3":  # not in the shared config: libbarrett config/wam3.conf (spec §7.2)
        return np.array([[-8.51, 15.19643, 0.0], [8.51, 15.19643, 0.0], [0.0, 0.0, 9.57]])
    from wamctl.models.config import j2mp

    try:
        return np.array(j2mp(kind), dtype=float)
    except KeyError as exc:
        raise ConfigurationError(str(exc.args[0])) from None


class ArmTransmission:
    """The arm's transmission matrices for one set of pucks.

    Parameters
    ----------
    j2mp : array_like, shape (n, n)
        Joint → motor position (motor rad per joint rad), invertible.
    cts : array_like, shape (n,)
        Encoder counts per motor revolution of each puck (CTS).
    ipnm : array_like, shape (n,)
        Puck torque units per motor N·m of each puck (IPNM).

    Attributes
    ----------
    n : int
    j2mp, m2jp, j2mt, j2pp, p2jp, j2pt, pt2jt : ndarray, shape (n, n)
        ``pt2jt`` is the inverse of ``j2pt`` (puck units → joint N·m).
    """

    def __init__(self, j2mp, cts, ipnm):
        j2mp = np.array(j2mp, dtype=float)
        if j2mp.ndim != 2 or j2mp.shape[0] != j2mp.shape[1]:
            raise ConfigurationError(f"j2mp must be square, got shape {j2mp.shape}")
        n = j2mp.shape[0]
        cts = np.broadcast_to(np.asarray(cts, dtype=float), (n,)).copy()
        ipnm = np.broadcast_to(np.asarray(ipnm, dtype=float), (n,)).copy()
        if np.any(cts <= 0) or np.any(ipnm <= 0):
            raise ConfigurationError(f"CTS and IPNM must be positive, got CTS {cts}, IPNM {ipnm}")
        if not np.isfinite(np.linalg.cond(j2mp)) or abs(np.linalg.det(j2mp)) < 1e-12:
            raise ConfigurationError("j2mp is singular")
        self.n = n
        self.cts = cts
        self.ipnm = ipnm
        self.j2mp = j2mp
        self.m2jp = np.linalg.inv(j2mp)
        self.j2mt = self.m2jp.T.copy()
        self.cpr = cts / (2 * math.pi)
        self.rpc = (2 * math.pi) / cts
        self.j2pp = self.cpr[:, None] * j2mp
        self.p2jp = self.m2jp * self.rpc[None, :]
        self.j2pt = ipnm[:, None] * self.j2mt
        self.pt2jt = np.linalg.inv(self.j2pt)
        for m in (self.j2mp, self.m2jp, self.j2mt, self.j2pp, self.p2jp, self.j2pt, self.pt2jt):
            m.flags.writeable = False

    # ------------------------------------------------------------------ positions

    def counts_to_joint(self, counts, out=None) -> np.ndarray:
        """Joint angles [rad], shape (n,), from motor counts, shape (n,)."""
        return np.dot(self.p2jp, counts, out=out)

    def joint_to_counts(self, q, out=None) -> np.ndarray:
        """Motor counts (float, not rounded), shape (n,), from joint angles [rad]."""
        return np.dot(self.j2pp, q, out=out)

    def joint_to_motor(self, q, out=None) -> np.ndarray:
        """Motor angles [motor rad] from joint angles."""
        return np.dot(self.j2mp, q, out=out)

    def motor_to_joint(self, motor, out=None) -> np.ndarray:
        """Joint angles from motor angles [motor rad]."""
        return np.dot(self.m2jp, motor, out=out)

    # ------------------------------------------------------------------ torques

    def joint_torque_to_motor(self, jt, out=None) -> np.ndarray:
        """Motor torques [N·m] from joint torques [N·m]."""
        return np.dot(self.j2mt, jt, out=out)

    def joint_torque_to_puck(self, jt, out=None) -> np.ndarray:
        """Puck torque units (float, before saturation and floor), shape (n,)."""
        return np.dot(self.j2pt, jt, out=out)

    def puck_to_joint_torque(self, pt, out=None) -> np.ndarray:
        """Joint torques [N·m] from puck torque units (inverse of :meth:`joint_torque_to_puck`)."""
        return np.dot(self.pt2jt, pt, out=out)

    def __repr__(self) -> str:
        return f"ArmTransmission(n={self.n}, cts={self.cts.tolist()}, ipnm={self.ipnm.tolist()})"

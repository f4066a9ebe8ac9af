"""Driver-side rigid-body dynamics of the WAM (Pinocchio on the shared URDF).

The model is built ONCE per :class:`WamDynamics`; every control loop gets its own
``pinocchio.Data`` from :meth:`WamDynamics.new_data` (Pinocchio's rule: one Data per thread).
The methods take ``data=None`` for convenience (then a Data owned by the object is used --
not thread-safe).

Hand handling: the arm model has exactly 7 DOF. The 8 hand joints of the URDF are *locked*
(``pinocchio.buildReducedModel``) at a reference hand configuration (default: open, spread
0), so the hand's 1.2 kg is lumped rigidly into link 7 at that pose and appears in the
gravity torques. :meth:`WamDynamics.set_hand_configuration` re-locks at another pose (a few
ms: not for the 500 Hz loop; the difference between open and closed is < 0.05 N·m at J2).
The driver's model knows no friction, no armature and no motor viscous terms (those live only
in the simulator), as on a real robot.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from wamctl.errors import ConfigurationError
from wamctl.models import config as C
from wamctl.models import urdf_path

__all__ = ["WamDynamics"]


def _vec(x: Any, n: int, what: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != (n,):
        raise ConfigurationError(f"{what}: expected shape ({n},), got {a.shape}")
    if not math.isfinite(float(a @ a)):
        raise ConfigurationError(f"{what}: non-finite value in {a!r}")
    return a


class WamDynamics:
    """Gravity, forward kinematics and Jacobians of the 7-DOF WAM (+ locked BH8-280).

    Parameters
    ----------
    urdf : str or pathlib.Path, optional
        URDF file; default :func:`wamctl.models.urdf_path`.
    payload_mass : float
        Payload at the tool [kg].
    payload_com : array_like, shape (3,), optional
        Payload centre of mass in the TOOL_FRAME [m]; default the flange centre.
    hand : bool
        Keep the hand links (locked). ``False`` removes every ``bhand_*`` link (bare arm).
    hand_q : array_like, shape (8,), optional
        Hand joint angles (``config.HAND_JOINT_NAMES`` order) at which the hand is locked.
    gravity : array_like, shape (3,)
        Gravity in the base frame [m/s²].

    Attributes
    ----------
    model : pinocchio.Model
        The reduced 7-DOF model (``nq == nv == 7``).
    tool_frame_id : int
        Frame id of ``config.TOOL_FRAME``.
    nq : int
        7.

    Raises
    ------
    ConfigurationError
        Bad payload, hand pose, or a URDF without the 7 WAM joints / tool frame.
    """

    def __init__(self, urdf: str | Path | None = None, *, payload_mass: float = 0.0,
                 payload_com: Any = None, hand: bool = True, hand_q: Any = None,
                 gravity: Any = (0.0, 0.0, -9.81)) -> None:
        path = Path(urdf) if urdf is not None else urdf_path()
        try:
            text = path.read_text()
            root = ET.fromstring(text)  # a malformed file fails here, with the line
        except FileNotFoundError:
            raise ConfigurationError(f"URDF {path}: file not found") from None
        except (OSError, UnicodeDecodeError, ET.ParseError) as exc:
            raise ConfigurationError(f"URDF {path}: cannot be read as XML ({exc})") from exc
        if root.tag != "robot":
            raise ConfigurationError(f"URDF {path}: the root element is <{root.tag}>, not <robot>")
        if not hand:
            for el in list(root):
                if el.tag in ("link", "joint") and el.get("name", "").startswith("bhand_"):
                    root.remove(el)
            text = ET.tostring(root, encoding="unicode")
        try:
            self._full = pin.buildModelFromXML(text)
        except (ValueError, RuntimeError) as exc:
            raise ConfigurationError(f"URDF {path}: Pinocchio cannot build it ({exc})") from exc
        for n in C.ARM_JOINT_NAMES:
            if not self._full.existJointName(n):
                raise ConfigurationError(f"URDF {path} has no joint {n!r}")
        self._hand_names = [n for n in C.HAND_JOINT_NAMES if self._full.existJointName(n)]
        self._gravity = _vec(gravity, 3, "gravity")
        self._hand_q = np.zeros(len(self._hand_names))
        self._payload_mass = 0.0
        self._payload_com = np.zeros(3)
        self._build(hand_q)
        self.set_payload(payload_mass, payload_com)

    # ------------------------------------------------------------------ building
    def _build(self, hand_q: Any) -> None:
        if hand_q is not None:
            self._hand_q = _vec(hand_q, len(self._hand_names), "hand_q")
        full = self._full
        q_ref = pin.neutral(full)
        lock = []
        for n, v in zip(self._hand_names, self._hand_q, strict=True):
            jid = full.getJointId(n)
            q_ref[full.joints[jid].idx_q] = v
            lock.append(jid)
        model = pin.buildReducedModel(full, lock, q_ref) if lock else full.copy()
        if model.nq != C.ARM_DOF:
            raise ConfigurationError(f"arm model has nq={model.nq}, expected 7")
        model.gravity.linear = self._gravity
        self.model = model
        if not model.existFrame(C.TOOL_FRAME):
            raise ConfigurationError(f"URDF has no frame {C.TOOL_FRAME!r}")
        self.tool_frame_id = model.getFrameId(C.TOOL_FRAME)
        self._j7 = model.frames[self.tool_frame_id].parentJoint
        self._tool_in_j7 = model.frames[self.tool_frame_id].placement.copy()
        self._base_inertia7 = model.inertias[self._j7].copy()
        self._data = model.createData()
        self._J = np.zeros((6, 7))

    @property
    def nq(self) -> int:
        """Number of arm joints (7)."""
        return int(self.model.nq)

    def new_data(self) -> pin.Data:
        """Return a fresh ``pinocchio.Data`` for one loop/thread.

        Returns
        -------
        pinocchio.Data
        """
        return self.model.createData()

    def set_payload(self, mass: float, com: Any = None) -> None:
        """Set the payload at the tool (replaces the previous one).

        Parameters
        ----------
        mass : float
            [kg], >= 0.
        com : array_like, shape (3,), optional
            COM in TOOL_FRAME [m]; default (0, 0, 0). Modelled as a point mass.

        Raises
        ------
        ConfigurationError
            Negative or non-finite mass, bad COM.
        """
        mass = float(mass)
        if not (math.isfinite(mass) and mass >= 0.0):
            raise ConfigurationError(f"payload mass must be finite and >= 0, got {mass}")
        c = np.zeros(3) if com is None else _vec(com, 3, "payload_com")
        self._payload_mass, self._payload_com = mass, c.copy()
        payload = pin.Inertia(mass, c, np.zeros((3, 3)))
        self.model.inertias[self._j7] = self._base_inertia7 + self._tool_in_j7.act(payload)

    @property
    def payload(self) -> tuple[float, np.ndarray]:
        """(mass [kg], COM in TOOL_FRAME (3,) [m])."""
        return self._payload_mass, self._payload_com.copy()

    def set_hand_configuration(self, hand_q: Any) -> None:
        """Re-lock the hand at another pose (rebuilds the reduced model; slow, ~ms).

        Data objects from :meth:`new_data` stay valid (same structure).

        Parameters
        ----------
        hand_q : array_like, shape (8,)
            ``config.HAND_JOINT_NAMES`` order [rad].
        """
        mass, com = self._payload_mass, self._payload_com
        self._build(hand_q)
        self.set_payload(mass, com)

    # ------------------------------------------------------------------ algorithms
    def _q(self, q: Any) -> np.ndarray:
        a = np.asarray(q, dtype=float)
        if a.shape != (7,):
            raise ConfigurationError(f"q must have shape (7,), got {a.shape}")
        return a

    def gravity(self, q: Any, data: pin.Data | None = None,
                out: np.ndarray | None = None) -> np.ndarray:
        """Joint torques that hold the arm (with hand and payload) against gravity.

        Parameters
        ----------
        q : array_like, shape (7,)
            Joint angles [rad].
        data : pinocchio.Data, optional
            Per-loop data (:meth:`new_data`).
        out : ndarray, shape (7,), optional
            Preallocated output.

        Returns
        -------
        ndarray, shape (7,)
            [N·m]; a copy (or ``out``), never Pinocchio's internal buffer.
        """
        g = pin.computeGeneralizedGravity(self.model, data or self._data, self._q(q))
        if out is None:
            return np.array(g)
        out[:] = g
        return out

    def inverse_dynamics(self, q: Any, qd: Any, qdd: Any,
                         data: pin.Data | None = None) -> np.ndarray:
        """RNEA torques (rigid body only), shape (7,)."""
        return np.array(pin.rnea(self.model, data or self._data, self._q(q), self._q(qd),
                                 self._q(qdd)))

    def mass_matrix(self, q: Any, data: pin.Data | None = None) -> np.ndarray:
        """Joint-space mass matrix (rigid body only, no armature), shape (7, 7)."""
        M = pin.crba(self.model, data or self._data, self._q(q))
        return np.triu(M) + np.triu(M, 1).T

    def frame_pose(self, q: Any, frame: str, data: pin.Data | None = None) -> np.ndarray:
        """Pose of any model frame (base <- frame), shape (4, 4)."""
        d = data or self._data
        fid = self.model.getFrameId(frame)
        if fid >= self.model.nframes:
            raise ConfigurationError(f"no frame {frame!r}")
        pin.forwardKinematics(self.model, d, self._q(q))
        return pin.updateFramePlacement(self.model, d, fid).homogeneous.copy()

    def tool_pose(self, q: Any, data: pin.Data | None = None) -> np.ndarray:
        """Pose of TOOL_FRAME in the base frame.

        Parameters
        ----------
        q : array_like, shape (7,)
        data : pinocchio.Data, optional

        Returns
        -------
        ndarray, shape (4, 4)
            Homogeneous transform base <- tool.
        """
        d = data or self._data
        pin.forwardKinematics(self.model, d, self._q(q))
        return pin.updateFramePlacement(self.model, d, self.tool_frame_id).homogeneous.copy()

    def jacobian(self, q: Any, data: pin.Data | None = None) -> np.ndarray:
        """Geometric Jacobian of TOOL_FRAME, LOCAL_WORLD_ALIGNED (origin at the tool).

        Parameters
        ----------
        q : array_like, shape (7,)
        data : pinocchio.Data, optional

        Returns
        -------
        ndarray, shape (6, 7)
            Rows (vx, vy, vz, wx, wy, wz) in base axes.
        """
        return np.array(pin.computeFrameJacobian(
            self.model, data or self._data, self._q(q), self.tool_frame_id,
            pin.ReferenceFrame.LOCAL_WORLD_ALIGNED))

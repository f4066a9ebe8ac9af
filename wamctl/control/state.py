"""What the blocks see each tick, and what the loop expects of the robot.

A block is any object with ``update(state) -> command``; it may also have ``reset(state)``,
called on the first tick of a run (e.g. :class:`~wamctl.control.blocks.JointHold` takes the
current pose as its goal there). Blocks run in order; each one gets ``state.command`` = the
previous block's output (zeros for the first) and returns the new command. Controllers *add*
their torque to it, so a list of controllers sums; filters (limits) transform it.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = [
    "SAFETY_ACTIVE", "SAFETY_ESTOP", "SAFETY_IDLE", "Block", "ControlState", "JointReadingLike",
    "RobotIO",
]

#: Safety puck MODE values (barrett_protocol §4.5).
SAFETY_ESTOP = 0
SAFETY_IDLE = 1
SAFETY_ACTIVE = 2


class JointReadingLike(Protocol):
    """What :meth:`RobotIO.update` returns (``wamctl.robot.JointReading``)."""

    q: np.ndarray  # (n,) joint rad
    n_missing: int
    safety_mode: int | None


@runtime_checkable
class RobotIO(Protocol):
    """The part of ``wamctl.robot.LowLevelWam`` the loop uses.

    ``update(timeout)`` sends the tick's GET P (and, when configured, the safety MODE
    poll) and collects the replies within ``timeout`` seconds; missing joints keep their last
    value and are counted in ``n_missing``. ``command_torques(jt)`` packs joint torques (N·m)
    to the pucks. ``safe_stop()`` sends zero torques and MODE IDLE.
    """

    n_dof: int

    def update(self, timeout: float) -> Any: ...

    def command_torques(self, jt: np.ndarray) -> None: ...

    def safe_stop(self) -> None: ...


class Block(Protocol):
    def update(self, state: ControlState) -> np.ndarray: ...


class ControlState:
    """The loop's view of the robot in one tick (one instance per run, updated in place).

    Attributes
    ----------
    n : int
        Number of joints.
    tick : int
        Tick index since the start of the run (0 on the first tick).
    t : float
        Control time since the start (s): the tick's deadline relative to the first one, so
        simulated seconds in lockstep.
    period : float
        Nominal control period (s).
    q : ndarray, shape (n,)
        Measured joint positions (rad), as read this tick.
    q_filtered : ndarray, shape (n,)
        Estimator's position (rad).
    dq : ndarray, shape (n,)
        Estimated joint velocities (rad/s).
    command : ndarray, shape (n,)
        The command so far in the block chain (N·m).
    n_missing : int
        Position replies missing this tick.
    safety_mode : int or None
        Safety puck MODE read this tick, if polled.
    lateness : float
        Wake time minus deadline (s).
    reading : object
        The raw reading returned by the robot io.
    armed : bool
        The safety module has been seen ACTIVE in this run (always True without polling).
    armed_tick, armed_t : int, float
        Tick and control time at which it was first seen ACTIVE (-1, 0 before).
    """

    def __init__(self, n: int, period: float) -> None:
        self.n = int(n)
        self.period = float(period)
        self.q = np.zeros(self.n)
        self.q_filtered = np.zeros(self.n)
        self.dq = np.zeros(self.n)
        self.command = np.zeros(self.n)
        self.zeros = np.zeros(self.n)
        self.zeros.flags.writeable = False
        self.tick = 0
        self.t = 0.0
        self.n_missing = 0
        self.safety_mode: int | None = None
        self.lateness = 0.0
        self.reading: Any = None
        self.armed = False
        self.armed_tick = -1
        self.armed_t = 0.0

    def __repr__(self) -> str:
        q = np.array2string(self.q, precision=3)
        return (f"ControlState(tick={self.tick}, t={self.t:.4f}, q={q}, "
                f"n_missing={self.n_missing}, safety_mode={self.safety_mode})")

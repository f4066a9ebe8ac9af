"""The control layer: fixed-rate loop, clocks, watchdog, control blocks, velocity estimation.

* :class:`LoopRunner` runs blocks at a fixed rate in its own thread with a
  :class:`RealTimeClock` (absolute deadlines, hybrid sleep + spin, optional SCHED_FIFO / CPU
  affinity, garbage collector frozen) or a :class:`LockstepClock` (driven by the simulator:
  each GET P advances it one period, nothing sleeps). :class:`ManualRunner` steps ticks by
  hand. Timing goes into :class:`TickStats` (preallocated ring buffers); the
  :class:`Watchdog` stops the arm after N missed replies or N late ticks in a row.
* Blocks (``update(state) -> command``): :class:`GravityCompensation`, :class:`JointHold`,
  :class:`JointTrajectory`, :class:`TaskSpaceAttractor`, :class:`TorqueLimits`, and the probe
  :class:`ToolDrift`.
* :mod:`wamctl.control.estimation`: velocity from quantised positions (steady-state Kalman).

Errors (after the arm was put to zero torque + IDLE): :class:`~wamctl.errors.WatchdogError`,
:class:`~wamctl.errors.SafetyFault`, :class:`~wamctl.errors.ControlError`, and whatever the
bus raised.
"""

from wamctl.control.blocks import (
    CONTINUOUS_TORQUE_WAM7W,
    CONTROL_SIGNAL_LIMIT_WAM7W,
    KD_WAM7W,
    KI_WAM7W,
    KP_WAM7W,
    GravityCompensation,
    JointHold,
    JointTrajectory,
    TaskSpaceAttractor,
    ToolDrift,
    TorqueLimits,
    rotation_vector,
)
from wamctl.control.clock import Clock, LockstepClock, ManualClock, RealTimeClock
from wamctl.control.estimation import (
    FiniteDifference,
    LowPassDifference,
    SteadyStateVelocityFilter,
    VelocityFilterDesign,
    design_velocity_filter,
    joint_resolution,
)
from wamctl.control.loop import LoopRunner, ManualRunner
from wamctl.control.state import SAFETY_ACTIVE, SAFETY_ESTOP, SAFETY_IDLE, ControlState, RobotIO
from wamctl.control.stats import TickStats, Watchdog

__all__ = [
    "CONTINUOUS_TORQUE_WAM7W",
    "CONTROL_SIGNAL_LIMIT_WAM7W",
    "KD_WAM7W",
    "KI_WAM7W",
    "KP_WAM7W",
    "SAFETY_ACTIVE",
    "SAFETY_ESTOP",
    "SAFETY_IDLE",
    "Clock",
    "ControlState",
    "FiniteDifference",
    "GravityCompensation",
    "JointHold",
    "JointTrajectory",
    "LockstepClock",
    "LoopRunner",
    "LowPassDifference",
    "ManualClock",
    "ManualRunner",
    "RealTimeClock",
    "RobotIO",
    "SteadyStateVelocityFilter",
    "TaskSpaceAttractor",
    "TickStats",
    "ToolDrift",
    "TorqueLimits",
    "VelocityFilterDesign",
    "Watchdog",
    "design_velocity_filter",
    "joint_resolution",
    "rotation_vector",
]

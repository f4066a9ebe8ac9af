"""The one exception tree of wamctl.

Every error the driver raises on purpose is a :class:`WamError`. Where a builtin exception
means the same thing, the class subclasses it too, so callers that only know the builtins
still catch the right thing (``except TimeoutError`` catches a puck that did not answer).
The original exception, where there is one, is kept in the ``from`` chain.

::

    WamError
     ├── BusError                      the transport failed: closed socket, dead receive thread,
     │    │                            websocket gone, bus-off; nothing more can be sent or read
     │    └── BusOffError              the CAN controller reported bus-off
     ├── PuckTimeoutError(TimeoutError) a puck did not answer in time (names puck and property)
     ├── ProtocolError(ValueError)     bytes that break the puck protocol (bad DLC, flag, property)
     ├── UnsupportedPropertyError(KeyError)
     │                                 a property this puck's firmware table does not have
     ├── ConfigurationError(ValueError) an impossible setting (period, bus spec, matrix shape)
     ├── WakeError                     a puck did not come back READY after SET STAT := 2
     ├── DiscoveryError                the pucks found do not make a robot the driver knows
     ├── SafetyFault                   the safety puck faulted or E-stopped; ``reason`` says why
     ├── WatchdogError                 the control loop stopped the arm (missed replies, late ticks)
     ├── SensorFault                   an encoder reading is impossible (jump) or frozen (stuck);
     │                                 ``code`` and ``puck`` say which
     ├── ControlError(ValueError)      a controller produced an unusable command (NaN, wrong shape)
     └── RecordingError(ValueError)    a recording file that cannot be read (not MCAP, bad field)

``SafetyFault``, ``WatchdogError`` and ``SensorFault`` are raised to the caller of the control loop after the
arm has been put in a safe state (zero torque, MODE IDLE).
"""

from __future__ import annotations

__all__ = [
    "BusError",
    "BusOffError",
    "ConfigurationError",
    "ControlError",
    "DiscoveryError",
    "ProtocolError",
    "PuckTimeoutError",
    "RecordingError",
    "SafetyFault",
    "SensorFault",
    "UnsupportedPropertyError",
    "WakeError",
    "WamError",
    "WatchdogError",
]


class WamError(Exception):
    """Base of every error wamctl raises on purpose."""


class BusError(WamError):
    """The transport failed (socket closed, receive thread died, remote server gone)."""


class BusOffError(BusError):
    """The CAN controller went bus-off; frames can no longer be sent."""


class PuckTimeoutError(WamError, TimeoutError):
    """A puck did not answer a request in time.

    Parameters
    ----------
    message : str
        What was asked and of whom.
    puck : int or None
        The node id that stayed silent, when known.
    prop : str or None
        The property that was asked for, when known.
    """

    def __init__(self, message: str, *, puck: int | None = None, prop: str | None = None):
        super().__init__(message)
        self.puck = puck
        self.prop = prop


class ProtocolError(WamError, ValueError):
    """Bytes that do not follow the puck protocol."""


class UnsupportedPropertyError(WamError, KeyError):
    """A property that the puck's firmware table (role, status, version) does not have."""

    def __str__(self) -> str:  # KeyError quotes its argument; a sentence reads better
        return str(self.args[0]) if self.args else ""


class ConfigurationError(WamError, ValueError):
    """A setting that cannot work (bus spec, control period, matrix shape, ...)."""


class WakeError(WamError):
    """A puck did not report STAT = READY after being woken."""


class DiscoveryError(WamError):
    """The pucks on the bus do not form a product the driver knows."""


class SafetyFault(WamError):
    """The safety module faulted, E-stopped, or refused to be active.

    Parameters
    ----------
    reason : str
        A readable reason ("torque fault on the safety puck", "E-stop pressed", ...).
    code : str or None
        A short machine-readable tag: ``"torque"``, ``"velocity"``, ``"heartbeat"``,
        ``"estop"``, ``"idle"``, ``"voltage"``, ``"other"``.
    """

    def __init__(self, reason: str, *, code: str | None = None):
        super().__init__(reason)
        self.reason = reason
        self.code = code


class WatchdogError(WamError):
    """The control loop's watchdog stopped the arm (missed replies or late ticks in a row)."""


class SensorFault(WamError):
    """A position sensor cannot be believed: samples jump beyond physics, or a count is stuck.

    Parameters
    ----------
    reason : str
    code : str or None
        ``"jump"`` (rejected samples in a row) or ``"stuck"`` (no motion under torque).
    puck : int or None
        The puck whose encoder is at fault, when it is one.
    """

    def __init__(self, reason: str, *, code: str | None = None, puck: int | None = None):
        super().__init__(reason)
        self.reason = reason
        self.code = code
        self.puck = puck


class ControlError(WamError, ValueError):
    """A control block produced an unusable command (NaN, infinite or misshapen torques)."""


class RecordingError(WamError, ValueError):
    """A recording file that is not a readable wamctl MCAP (names the file and the topic/field)."""

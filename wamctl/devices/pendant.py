"""The safety puck's PEN bit field, decoded (spec §4.5), and readable fault reasons.

=======  ==================================================================
bits     content
=======  ==================================================================
0-2      VELOCITY status, one-hot: bit 0 SAFE, bit 1 WARNING, bit 2 FAULT
3-5      TORQUE status
6-8      VOLTAGE status
9-11     HEARTBEAT status
12-14    OTHER status
16-23    7-segment display pattern
24 / 25  Idle light / Activate light
26-27    button pressed: (b27, b26) = 00 E-STOP, 01 ACTIVATE, 10 IDLE, 11 NONE
=======  ==================================================================
"""

from __future__ import annotations

from dataclasses import dataclass

from wamctl.errors import ProtocolError

__all__ = ["CHECKS", "PendantState", "decode_pendant", "encode_pendant"]

CHECKS: tuple[str, ...] = ("velocity", "torque", "voltage", "heartbeat", "other")
_LEVELS = {1: "SAFE", 2: "WARNING", 4: "FAULT"}
_LEVEL_BITS = {v: k for k, v in _LEVELS.items()}
_SEGMENTS = {
    0x3F: "0", 0x06: "1", 0x5B: "2", 0x4F: "3", 0x66: "4", 0x6D: "5", 0x7D: "6", 0x07: "7",
    0x77: "A", 0x79: "E", 0x76: "H", 0x38: "L",
}
_BUTTONS = {0: "ESTOP", 1: "ACTIVATE", 2: "IDLE", 3: "NONE"}


@dataclass(frozen=True)
class PendantState:
    """What the pendant shows.

    Attributes
    ----------
    velocity, torque, voltage, heartbeat, other : str
        ``"SAFE"``, ``"WARNING"`` or ``"FAULT"``.
    display : str
        The 7-segment character (``"?"`` for an unknown pattern).
    idle_light, activate_light : bool
    button : str
        ``"ESTOP"``, ``"ACTIVATE"``, ``"IDLE"`` or ``"NONE"`` (the button held down).
    raw : int
        The PEN word.
    """

    velocity: str
    torque: str
    voltage: str
    heartbeat: str
    other: str
    display: str
    idle_light: bool
    activate_light: bool
    button: str
    raw: int

    @property
    def faults(self) -> tuple[str, ...]:
        """Names of the checks in FAULT."""
        return tuple(c for c in CHECKS if getattr(self, c) == "FAULT")

    @property
    def warnings(self) -> tuple[str, ...]:
        return tuple(c for c in CHECKS if getattr(self, c) == "WARNING")

    def as_dict(self) -> dict[str, object]:
        return {
            **{c: getattr(self, c) for c in CHECKS},
            "display": self.display,
            "idle_light": self.idle_light,
            "activate_light": self.activate_light,
            "button": self.button,
            "raw": self.raw,
        }


def decode_pendant(pen: int) -> PendantState:
    """Decode a PEN word.

    Raises
    ------
    ProtocolError
        If a 3-bit status group does not have exactly one bit set (libbarrett throws too).
    """
    pen = int(pen) & 0xFFFFFFFF
    levels = []
    for k, name in enumerate(CHECKS):
        bits = (pen >> (3 * k)) & 0x7
        if bits not in _LEVELS:
            raise ProtocolError(
                f"PEN {pen:#010x}: {name} status bits {bits:03b} are not one-hot"
            )
        levels.append(_LEVELS[bits])
    return PendantState(
        *levels,
        display=_SEGMENTS.get((pen >> 16) & 0xFF, "?"),
        idle_light=bool(pen >> 24 & 1),
        activate_light=bool(pen >> 25 & 1),
        button=_BUTTONS[(pen >> 26) & 0x3],
        raw=pen,
    )


def encode_pendant(
    *,
    velocity: str = "SAFE",
    torque: str = "SAFE",
    voltage: str = "SAFE",
    heartbeat: str = "SAFE",
    other: str = "SAFE",
    display: str = "0",
    idle_light: bool = False,
    activate_light: bool = False,
    button: str = "NONE",
) -> int:
    """Build a PEN word (tests, fakes)."""
    pen = 0
    for k, level in enumerate((velocity, torque, voltage, heartbeat, other)):
        pen |= _LEVEL_BITS[level] << (3 * k)
    seg = {v: k for k, v in _SEGMENTS.items()}[display]
    pen |= seg << 16
    pen |= int(idle_light) << 24 | int(activate_light) << 25
    pen |= {v: k for k, v in _BUTTONS.items()}[button] << 26
    return pen

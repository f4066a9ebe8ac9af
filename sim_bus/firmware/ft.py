"""Force/torque sensor puck (node 8) on the wrist, from the World's MuJoCo sensors (spec §2.7).

* Boots in STAT RESET like the other pucks (wake it with SET STAT := 2); ROLE FORCE (0x0006).
* GET FT (54) sends two frames: force on group 10 (N x 256) and torque on group 11
  (N·m x 4096), three little-endian int16 each, after subtracting the tare.
* GET A (64) sends the accelerometer frame on group 12 (m/s² x 1024; the unit on a real
  sensor is UNCONFIRMED).
* SET FT := 0 tares: the current wrench becomes the zero.
* FX..TZ and AX..AZ read back the same scaled values as 16-bit properties.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sim_bus.firmware.base import Frame, PuckFirmware
from wamctl.puck import codec
from wamctl.puck.ids import Group
from wamctl.puck.properties import Role, Status

if TYPE_CHECKING:  # pragma: no cover
    from sim_bus.firmware.host import PuckHost

__all__ = ["FT_VERSION", "ForceTorquePuck"]

FT_VERSION = 1
_PROP_A = 64


class ForceTorquePuck(PuckFirmware):
    """The wrist F/T sensor.

    Parameters
    ----------
    wrench : list of float
        (fx, fy, fz, tx, ty, tz) [N, N·m], refreshed by the server after each step.
    accel : list of float
        (ax, ay, az), refreshed by the server.
    """

    def __init__(self, *, wrench: list[float], accel: list[float], server: PuckHost | None = None):
        self.wrench = wrench
        self.accel = accel
        self.bias = [0.0] * 6
        super().__init__(
            8,
            role=Role.FORCE,
            version=FT_VERSION,
            defaults={
                "MODE": 0,
                "GRPA": 0,
                "GRPB": 0,
                "GRPC": 0,
                "TEMP": 30,
                "T1": 30,
                "T2": 30,
                "T3": 30,
            },
            status=Status.RESET,
            server=server,
        )
        self.write_callbacks.update(FT=self._write_ft)
        for k, name in enumerate(("FX", "FY", "FZ")):
            self.read_callbacks[name] = self._scaled(k, 256.0)
        for k, name in enumerate(("TX", "TY", "TZ")):
            self.read_callbacks[name] = self._scaled(k + 3, 4096.0)
        for k, name in enumerate(("AX", "AY", "AZ")):
            self.read_callbacks[name] = self._accel_scaled(k)
        self._base = self._reply_base

    def _scaled(self, k: int, scale: float):
        return lambda: max(-32768, min(32767, round((self.wrench[k] - self.bias[k]) * scale)))

    def _accel_scaled(self, k: int):
        return lambda: max(-32768, min(32767, round(self.accel[k] * 1024.0)))

    def _write_ft(self, value: int) -> None:
        if value == 0:
            self.bias = list(self.wrench)

    def tared(self) -> list[float]:
        """The wrench the sensor reports (after the tare)."""
        return [w - b for w, b in zip(self.wrench, self.bias, strict=True)]

    def on_get(self, prop_id: int) -> list[Frame]:
        if self.values["STAT"] == Status.READY:
            if prop_id == codec.PROP_FT:
                w = self.tared()
                self.stats["gets"] += 1
                return [
                    (self._base | Group.FT_FORCE, codec.encode_ft_force(w[:3])),
                    (self._base | Group.FT_TORQUE, codec.encode_ft_torque(w[3:])),
                ]
            if prop_id == _PROP_A:
                self.stats["gets"] += 1
                return [(self._base | Group.FT_ACCEL, codec.encode_ft_accel(self.accel))]
        return super().on_get(prop_id)

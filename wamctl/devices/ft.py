"""The 6-axis force/torque sensor (puck 8, spec §2.7).

GET FT makes the sensor send two frames, force on group 10 and torque on group 11; GET A
sends the accelerometer frame on group 12. SET FT := 0 tares. libbarrett always uses the
single F/T property table whatever VERS says.
"""

from __future__ import annotations

import numpy as np

from wamctl.devices.puck import DEFAULT_GET_RETRIES, DEFAULT_GET_TIMEOUT, Puck
from wamctl.errors import PuckTimeoutError
from wamctl.puck import codec
from wamctl.puck.ids import Group

__all__ = ["ForceTorqueSensor"]


class ForceTorqueSensor:
    """Client for the F/T sensor.

    Parameters
    ----------
    puck : Puck
        Puck 8, READY.
    """

    def __init__(self, puck: Puck):
        self.puck = puck
        self.dispatcher = puck.dispatcher
        self._ft_id = puck.prop("FT").id
        self._a_id = puck.prop("A").id
        self._keys = [(puck.id, int(Group.FT_FORCE)), (puck.id, int(Group.FT_TORQUE))]
        self._accel_key = (puck.id, int(Group.FT_ACCEL))

    def tare(self) -> None:
        """SET FT := 0 (zero the current reading), then wait for the puck to process it."""
        self.puck.set("FT", 0, blocking=True)

    def read(self, timeout: float = DEFAULT_GET_TIMEOUT, retries: int = DEFAULT_GET_RETRIES) -> np.ndarray:
        """Force [N] and torque [N·m] in the sensor frame.

        Returns
        -------
        ndarray, shape (6,)
            ``(fx, fy, fz, tx, ty, tz)``.
        """
        msg = codec.make_get(self.puck.id, self._ft_id)
        for _ in range(max(0, retries) + 1):
            try:
                got = self.dispatcher.request(msg, self._keys, timeout)
            except PuckTimeoutError:
                continue
            force = codec.decode_ft_force(bytes(got[self._keys[0]].data))
            torque = codec.decode_ft_torque(bytes(got[self._keys[1]].data))
            return np.array(force + torque, dtype=float)
        raise PuckTimeoutError(
            f"F/T sensor (puck {self.puck.id}) did not send force/torque frames "
            f"in {retries + 1} attempt(s) of {timeout * 1e3:.0f} ms",
            puck=self.puck.id,
            prop="FT",
        )

    def accel(self, timeout: float = DEFAULT_GET_TIMEOUT) -> np.ndarray:
        """Accelerometer reading, shape (3,) (raw / 1024; unit UNCONFIRMED, spec §2.7)."""
        got = self.dispatcher.request(codec.make_get(self.puck.id, self._a_id), [self._accel_key], timeout)
        return np.array(codec.decode_ft_accel(bytes(got[self._accel_key].data)), dtype=float)

    def __repr__(self) -> str:
        return f"ForceTorqueSensor(puck={self.puck!r})"

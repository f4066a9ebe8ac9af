"""What teach, play and the daemon share: modes run by one control loop, and a control socket.

* :mod:`wamctl.session.modes` — a *mode* is what the arm does (hold, teach, play); a
  :class:`~wamctl.session.modes.ModeSwitch` is the loop's one controller block and swaps modes
  between ticks, so switching never leaves a tick without torques.
* :mod:`wamctl.session.control_socket` — a Unix socket speaking one JSON object per line.
* :mod:`wamctl.session.runner` — connect, wake and run a mode (or several, one after another)
  in the fixed-rate loop until asked to quit; the arm ends IDLE whatever happens.
"""

from wamctl.session.control_socket import ControlSocket, request
from wamctl.session.modes import HoldMode, Mode, ModeSwitch

__all__ = ["ControlSocket", "HoldMode", "Mode", "ModeSwitch", "request"]

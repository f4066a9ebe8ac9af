"""Teach mode: gravity compensation, recording and movement-primitive labels.

:class:`TeachMode` is the mode (see :mod:`wamctl.session.modes`); :mod:`wamctl.teach.keys` the
terminal keys; ``wamctl teach`` (:mod:`wamctl.cli.teach`) the command.
"""

from wamctl.teach.mode import TeachMode, next_free_path, send_hand_command

__all__ = ["TeachMode", "next_free_path", "send_hand_command"]

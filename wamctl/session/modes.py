"""Modes of the arm and the block that swaps them between ticks.

A *mode* is one thing the arm does under the fixed-rate loop — hold its pose, float in gravity
compensation while a demonstration is recorded (:class:`wamctl.teach.TeachMode`), run a learned
skill (:class:`wamctl.playback.PlayMode`). The loop runs exactly one block chain for its whole
life::

    ModeSwitch (the active mode's torques) → TorqueLimits

and :class:`ModeSwitch` changes the active mode only at the start of a tick, so a switch never
produces a tick without torques and never wakes or re-zeroes the arm. Work that needs the bus
(hand commands, hand reads) or a file (recording) runs in :meth:`Mode.after_tick`, right after
the tick's torques went out, in the control thread.

Commands (the control socket's JSON objects) reach a mode through :meth:`Mode.command`, which
any thread may call: it validates at once and replies; what must happen in the control thread
is queued and done at the next tick.
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np

from wamctl.control.blocks import JointHold
from wamctl.control.state import ControlState

__all__ = ["HoldMode", "Mode", "ModeSwitch", "refuse"]


def refuse(error: str, **extra: Any) -> dict[str, Any]:
    """A refused command's reply."""
    return {"ok": False, "error": error, **extra}


class Mode:
    """Base class: what a mode implements (all methods but :meth:`update` are optional).

    Attributes
    ----------
    name : str
    finished : bool
        Set by the mode when it is done (e.g. a skill reached its end and the caller asked to
        quit then); the session then leaves the loop or returns to holding.
    """

    name = "mode"
    finished = False

    def enter(self, state: ControlState) -> None:
        """First tick in this mode (control thread)."""

    def update(self, state: ControlState) -> np.ndarray:
        """This tick's joint torques, shape (n,) (control thread)."""
        raise NotImplementedError

    def after_tick(self, state: ControlState) -> None:
        """After the torques went out: bus work, recording (control thread)."""

    def exit(self) -> None:
        """The mode is swapped out or the loop ended: close what it opened."""

    def command(self, cmd: dict[str, Any]) -> dict[str, Any]:
        """Handle one command (any thread); the reply has ``"ok"``."""
        return refuse(f"{self.name} mode has no command {cmd.get('cmd')!r}")

    def status(self) -> dict[str, Any]:
        return {"mode": self.name}


class HoldMode(Mode):
    """Hold the pose the arm has when the mode starts (joint PID + gravity)."""

    name = "hold"

    def __init__(self, dynamics: Any) -> None:
        self.block = JointHold(dynamics)

    def enter(self, state: ControlState) -> None:
        self.block.hold_here(state)

    def update(self, state: ControlState) -> np.ndarray:
        return self.block.update(state)

    def command(self, cmd: dict[str, Any]) -> dict[str, Any]:
        if cmd.get("cmd") == "status":
            return {"ok": True, **self.status()}
        return super().command(cmd)


class ModeSwitch:
    """The loop's controller block: the active mode's torques; modes swapped between ticks.

    Parameters
    ----------
    mode : Mode
        The mode of the first tick.

    Attributes
    ----------
    mode : Mode
        The active mode.
    switches : int
        Modes entered so far (the first included).
    """

    def __init__(self, mode: Mode) -> None:
        self.mode = mode
        self._pending: Mode | None = None
        self._entered = False
        self._lock = threading.Lock()
        self.switches = 0
        self.tick_of_switch = -1

    def request(self, mode: Mode) -> None:
        """Make ``mode`` active from the next tick on (any thread)."""
        with self._lock:
            self._pending = mode

    @property
    def pending(self) -> Mode | None:
        return self._pending

    def reset(self, state: ControlState) -> None:
        """First tick of the loop: enter the initial mode."""
        self._enter(self.mode, state)

    def _enter(self, mode: Mode, state: ControlState) -> None:
        self.mode = mode
        mode.enter(state)
        self._entered = True
        self.switches += 1
        self.tick_of_switch = state.tick

    def update(self, state: ControlState) -> np.ndarray:
        if self._pending is not None:
            with self._lock:
                new, self._pending = self._pending, None
            if new is not None and new is not self.mode:
                old = self.mode
                old.exit()
                self._enter(new, state)
        elif not self._entered:
            self._enter(self.mode, state)
        return self.mode.update(state)

    def after_tick(self, state: ControlState) -> None:
        self.mode.after_tick(state)

    def close(self) -> None:
        """The loop ended: the active mode closes what it opened."""
        self.mode.exit()

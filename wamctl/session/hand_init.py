"""A mode that initialises the BarrettHand (HI) while the arm is held, then hands over.

The hand must find its encoder index (command HI) after power-up before it obeys open/close.
HI takes a few seconds, so it runs under the loop: the arm is held (:class:`HoldMode`), the
three fingers are initialised, then the spread, ``done_moving`` is polled every ``poll_ticks``
ticks, and when the hand is ready the :class:`ModeSwitch` moves on to ``then``. The sequence
counts ticks, so in lockstep it is deterministic.
"""

from __future__ import annotations

from typing import Any

from wamctl.control.state import ControlState
from wamctl.errors import PuckTimeoutError
from wamctl.session.modes import HoldMode, Mode, ModeSwitch

__all__ = ["HandInitMode"]


class HandInitMode(HoldMode):
    """Hold the arm, run HI on the hand (fingers, then spread), then switch to ``then``.

    Parameters
    ----------
    dynamics : WamDynamics
    hand : Hand
    switch : ModeSwitch
        The loop's switch (``then`` is requested on it when the hand is ready).
    then : Mode
    poll_ticks, timeout_ticks : int
    """

    name = "hand_init"

    def __init__(self, dynamics: Any, hand: Any, switch: ModeSwitch, then: Mode, *,
                 poll_ticks: int = 50, timeout_ticks: int = 10000) -> None:
        super().__init__(dynamics)
        self.hand = hand
        self.switch = switch
        self.then = then
        self.poll_ticks = int(poll_ticks)
        self.timeout_ticks = int(timeout_ticks)
        self._step = -1
        self._since = 0
        self.done = False

    def enter(self, state: ControlState) -> None:
        super().enter(state)
        self._step = -1
        self._since = state.tick

    def after_tick(self, state: ControlState) -> None:
        from wamctl.devices.hand import CMD_HI, GRASP, SPREAD

        if self.done:
            return
        if self._step >= 0:
            if (state.tick - self._since) % self.poll_ticks:
                return
            digits = GRASP if self._step == 0 else SPREAD
            if not self.hand.done_moving(digits):
                if state.tick - self._since > self.timeout_ticks:
                    raise PuckTimeoutError(
                        f"hand initialisation (HI) still running after {self.timeout_ticks} "
                        "ticks", prop="MODE")
                return
        self._step += 1
        self._since = state.tick
        if self._step == 0:
            for p in self.hand.pucks[:3]:
                p.set("CMD", CMD_HI)
        elif self._step == 1:
            self.hand.pucks[3].set("CMD", CMD_HI)
        else:
            self.done = True
            self.switch.request(self.then)

    def command(self, cmd: dict[str, Any]) -> dict[str, Any]:
        if cmd.get("cmd") == "status":
            return {"ok": True, **self.status(), "next": self.then.name}
        # everything else waits for the hand: the next mode answers once it is active
        return {"ok": False, "error": "the hand is initialising (HI); try again in a few seconds"}

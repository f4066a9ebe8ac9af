"""Run modes under one fixed-rate loop on a connected arm, until asked to quit.

:func:`run_session` is what ``wamctl teach``, ``wamctl play`` and ``wamctl serve`` share: the
loop (``ModeSwitch`` → torque limits), started while the safety module may still be IDLE (the
mode's torques are already running when the person presses Shift+Activate, so the arm never
drops), the control socket, and the end: quit, Ctrl-C, SIGTERM or a fault all leave the loop
with the arm stopped (zero torques, every puck IDLE) and the active mode's files closed.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

from wamctl.control import LoopRunner
from wamctl.control.apps import arm_estimator, arm_torque_limits
from wamctl.control.clock import Clock
from wamctl.control.state import ControlState
from wamctl.errors import WamError
from wamctl.session.control_socket import ControlSocket
from wamctl.session.modes import ModeSwitch

__all__ = ["Session"]


class Session:
    """One loop for the life of a command: a :class:`ModeSwitch` and its control socket.

    Parameters
    ----------
    wam : LowLevelWam
    switch : ModeSwitch
    clock : Clock
        Real time or lockstep.
    period : float
        Control period [s].
    handler : callable, optional
        ``handler(cmd) -> reply`` of the control socket and :meth:`command`; default: the
        active mode's ``command``, with ``quit`` ending the session.
    socket_path : str or Path, optional
        Serve the control socket there.
    activate_timeout : float or None
        Control seconds to wait for Shift+Activate (None: wait for ever).
    on_tick : callable, optional
        ``on_tick(state)`` after every tick, after the mode's ``after_tick``.
    """

    def __init__(self, wam: Any, switch: ModeSwitch, clock: Clock | None, *,
                 period: float = 0.002,
                 handler: Callable[[dict[str, Any]], dict[str, Any]] | None = None,
                 socket_path: Any = None, activate_timeout: float | None = 60.0,
                 on_tick: Callable[[ControlState], None] | None = None,
                 reply_fraction: float = 0.75) -> None:
        self.wam = wam
        self.switch = switch
        self.period = float(period)
        self.handler = handler or self.mode_command
        self.socket_path = socket_path
        self.on_tick = on_tick
        self._quit = threading.Event()
        self.runner = LoopRunner(
            wam, [switch, arm_torque_limits(wam)], clock, period=period,
            estimator=arm_estimator(wam, period), require_active=False,
            activate_timeout=activate_timeout, on_tick=self._tick, on_stop="idle",
            reply_fraction=reply_fraction)
        self.socket: ControlSocket | None = None

    # -------------------------------------------------------------------- commands
    def mode_command(self, cmd: dict[str, Any]) -> dict[str, Any]:
        """The default handler: the active mode answers; ``quit`` also ends the session."""
        reply = self.switch.mode.command(cmd)
        if cmd.get("cmd") == "quit" and reply.get("ok"):
            self.quit()
        return reply

    def command(self, cmd: dict[str, Any]) -> dict[str, Any]:
        """Handle one command as the control socket would (any thread)."""
        return self.handler(cmd)

    def quit(self) -> None:
        """End the session after the current tick (any thread)."""
        self._quit.set()
        self.runner.stop()

    # -------------------------------------------------------------------- loop
    def _tick(self, state: ControlState) -> None:
        self.switch.after_tick(state)
        if self.on_tick is not None:
            self.on_tick(state)
        if self.switch.mode.finished and getattr(self.switch.mode, "quit_requested", False):
            self.quit()

    def run(self) -> dict[str, Any]:
        """Run until quit; returns the loop summary (with ``"interrupted"``).

        Raises
        ------
        SafetyFault, WatchdogError, ControlError, BusError
            After the arm was stopped and the mode's files closed.
        """
        if self.socket_path is not None:
            self.socket = ControlSocket(self.socket_path, self.handler).start()
        interrupted = False
        try:
            self.runner.start()
            try:
                summary = self.runner.join()
            except KeyboardInterrupt:
                interrupted = True
                self.runner.stop()
                summary = self.runner.join(5.0)
        except WamError:
            raise
        finally:
            try:
                self.switch.close()
            finally:
                if self.socket is not None:
                    self.socket.close()
        summary["interrupted"] = interrupted
        return summary

"""``wamsim``: an in-process CAN channel on which the emulator answers in the sender's thread.

python-can's ``virtual`` bus hands every frame to a receiving thread: a GET P from the driver
wakes the emulator's receive thread, whose replies wake the driver's reader again — two thread
hand-offs (and GIL switches) per control tick, which cost more than the emulated pucks and
the physics together. On a ``wamsim`` channel the emulator registers a *handler* instead of
reading: a frame sent by any other bus on the channel is given to the handler synchronously,
in the sender's thread, and the frames the handler sends back are queued for every other bus
on the channel before ``send()`` returns. Nothing else changes: the driver still opens a
python-can bus (``open_bus("sim:NAME")``, or ``can.Bus(interface="wamsim", channel=NAME)``
from any python-can tool, through the ``can.interface`` entry point), frames are still
``can.Message`` objects with the same ids and bytes, and a bus without a handler on the
channel (a logger, a second host) sees all traffic as on ``virtual``.

Semantics, as ``virtual``: frames go to every *other* bus on the channel (``receive_own_messages``
adds the sender), stamped with ``time.time()`` at send; receive queues are unbounded; a closed
bus raises :class:`can.CanOperationError`. What is different: a frame to a handler is
processed before ``send()`` returns (so lockstep is fully deterministic), and a handler's
exception propagates to the sender (a bug in the emulator is never silent).

Used for lockstep runs in one process (the default of ``--sim``) and behind the
python-can-remote server of ``wamctl sim serve``, where it saves the emulator process one
thread hand-off per frame.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable, Iterable

import can

from wamctl.puck.codec import data_frame

__all__ = ["DirectBus", "Handler"]

Handler = Callable[[can.Message], None]


class _Channel:
    __slots__ = ("buses", "lock")

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.buses: tuple[DirectBus, ...] = ()


_channels: dict[str, _Channel] = {}
_channels_lock = threading.Lock()


def _channel(name: str) -> _Channel:
    with _channels_lock:
        ch = _channels.get(name)
        if ch is None:
            ch = _channels[name] = _Channel()
        return ch


class DirectBus(can.BusABC):
    """One node on an in-process ``wamsim`` channel.

    Parameters
    ----------
    channel : str
        Channel name; every bus opened with the same name in this process is on the same bus.
    receive_own_messages : bool
        Also queue this bus's own frames for itself.
    """

    def __init__(self, channel: str = "wamsim", receive_own_messages: bool = False, **kwargs):
        self.channel_id = str(channel)
        self.channel_info = f"wamsim in-process channel {self.channel_id!r}"
        self._receive_own = bool(receive_own_messages)
        self._queue: deque[can.Message] = deque()
        self._cond = threading.Condition(threading.Lock())
        self._handler: Handler | None = None
        self._open = True
        self._ch = _channel(self.channel_id)
        with self._ch.lock:
            self._ch.buses = (*self._ch.buses, self)
        super().__init__(channel=self.channel_id, **kwargs)

    # ------------------------------------------------------------------ handler side

    def set_handler(self, handler: Handler | None) -> None:
        """Process frames from other buses synchronously with ``handler`` instead of queueing them."""
        self._handler = handler

    def _deliver(self, msg: can.Message) -> None:
        handler = self._handler
        if handler is not None:
            handler(msg)
            return
        with self._cond:
            self._queue.append(msg)
            self._cond.notify()

    def _deliver_many(self, msgs: list[can.Message]) -> None:
        handler = self._handler
        if handler is not None:
            for m in msgs:
                handler(m)
            return
        with self._cond:
            self._queue.extend(msgs)
            self._cond.notify()

    # ------------------------------------------------------------------ python-can API

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Put ``msg`` on the channel; handlers process it before this returns."""
        if not self._open:
            raise can.CanOperationError("Cannot operate on a closed bus")
        ts = time.time()
        plain = not (msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame)
        for bus in self._ch.buses:
            if bus is self and not self._receive_own:
                continue
            if plain and msg.dlc == len(msg.data):
                bus._deliver(
                    data_frame(
                        msg.arbitration_id, msg.data, timestamp=ts, channel=self.channel_id,
                        is_rx=bus is not self,
                    )
                )
                continue
            bus._deliver(
                can.Message(
                    timestamp=ts,
                    arbitration_id=msg.arbitration_id,
                    is_extended_id=msg.is_extended_id,
                    is_remote_frame=msg.is_remote_frame,
                    is_error_frame=msg.is_error_frame,
                    dlc=msg.dlc,
                    data=bytes(msg.data),
                    channel=self.channel_id,
                    is_rx=bus is not self,
                    check=False,
                )
            )

    def send_frames(self, frames: Iterable[tuple[int, bytes]]) -> int:
        """Send several standard frames ``(arbitration_id, data)`` at once (one wake-up per receiver).

        Returns the number of frames sent.
        """
        if not self._open:
            raise can.CanOperationError("Cannot operate on a closed bus")
        frames = list(frames)
        ts = time.time()
        chan = self.channel_id
        for bus in self._ch.buses:
            if bus is self and not self._receive_own:
                continue
            rx = bus is not self
            bus._deliver_many(
                [data_frame(aid, d, timestamp=ts, channel=chan, is_rx=rx) for aid, d in frames]
            )
        return len(frames)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """:meth:`can.BusABC.recv`; a queued frame on a bus without filters is returned at once.

        The same result as the base class (which is used whenever filters are set or the
        queue is empty), without its per-call logging and filter pass.
        """
        q = self._queue
        if self._filters is None:
            if q:
                try:
                    return q.popleft()
                except IndexError:  # taken by another reader meanwhile
                    pass
            elif timeout == 0 and self._open:
                return None  # a drain's poll: nothing queued, nothing to wait for
        return super().recv(timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        q = self._queue
        if q:
            return q.popleft(), False
        with self._cond:
            if not q:
                if timeout is None:
                    while not q and self._open:
                        self._cond.wait(0.1)
                else:
                    self._cond.wait(timeout)
            if q:
                return q.popleft(), False
        if not self._open:
            raise can.CanOperationError("Cannot operate on a closed bus")
        return None, False

    def shutdown(self) -> None:
        if not self._open:
            return
        self._open = False
        with self._ch.lock:
            self._ch.buses = tuple(b for b in self._ch.buses if b is not self)
        with self._cond:
            self._cond.notify_all()
        super().shutdown()

    @staticmethod
    def _detect_available_configs() -> list[dict]:
        return []

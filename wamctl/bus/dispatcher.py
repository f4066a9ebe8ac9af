"""The one receive dispatcher: a single reader thread that routes puck frames to their waiters.

Pucks never send to a node id; every puck frame goes to a feedback group, so a reply is named
by the pair ``(source node, group)`` — its *key*. A caller says which keys it expects before
it sends (:meth:`Dispatcher.expect`), sends, and waits for all of them with one deadline
(:meth:`Waiter.wait`). :meth:`Dispatcher.request` does the three in one call.

* Frames nobody waits for (late replies, the safety board's 0x540 broadcasts, foreign traffic)
  are counted in :attr:`Dispatcher.unsolicited`, never queued: nothing grows without bound.
* A waiter keeps at most ``depth`` frames per key; more are counted in
  :attr:`Dispatcher.overflowed` (the oldest is dropped).
* CAN error frames become :class:`~wamctl.bus.events.BusEvent` objects in
  :attr:`Dispatcher.events` (bounded); bus-off makes the next send and every pending wait raise
  :class:`~wamctl.errors.BusOffError` until a RESTARTED event arrives.
* :meth:`Dispatcher.inline` lets one thread (the control loop) read the bus itself while it
  runs: its waits pump the socket directly, with no thread hand-off; frames for other threads'
  waiters are still routed.
* :meth:`Dispatcher.set_tap` installs one callback that sees every frame sent and received
  (the recorder's hook); unset, it costs one ``is not None`` check per frame.
* If the reader thread dies (server gone, socket closed), every pending wait and every later
  call raises :class:`~wamctl.errors.BusError`, with the transport's exception chained. It never
  dies silently and never leaves a caller hanging.
"""

from __future__ import annotations

import threading
import time
from collections import Counter, deque
from collections.abc import Callable, Iterable, Iterator, Mapping
from contextlib import contextmanager

import can

from wamctl.bus.events import BusEvent, BusEventKind, decode_error_frame
from wamctl.bus.transport import close_bus
from wamctl.errors import BusError, BusOffError, PuckTimeoutError
from wamctl.puck.ids import FROM_MASK, GROUP_FLAG, NODE_ID_MASK

__all__ = ["Dispatcher", "Key", "Waiter"]

Key = tuple[int, int]
"""``(source node id, feedback group)`` of a puck frame."""

Match = Callable[[can.Message], bool]


def _key_of(msg: can.Message) -> Key | None:
    aid = msg.arbitration_id
    if msg.is_extended_id or msg.is_remote_frame or not aid & GROUP_FLAG or aid > 0x7FF:
        return None
    src = (aid & FROM_MASK) >> 5
    if src == 0:  # a host frame (ours echoed, or another host's): the host filter drops these
        return None
    return src, aid & NODE_ID_MASK


class _Flag:
    """A :class:`threading.Event` for a waiter of the inline reader (set and read in its thread).

    The inline thread pumps the bus itself and only asks :meth:`is_set`; creating a real
    Event (a Condition and a lock) for every tick's request costs more than routing the
    replies. Another thread may still :meth:`set` it (close, a reader failure): the pump sees
    the flag on its next check, as it would see the Event. :meth:`wait` (only reached if the
    waiter is waited on after its thread stopped being the inline reader) polls.
    """

    __slots__ = ("_set",)

    def __init__(self) -> None:
        self._set = False

    def set(self) -> None:
        self._set = True

    def is_set(self) -> bool:
        return self._set

    def wait(self, timeout: float | None = None) -> bool:
        deadline = None if timeout is None else time.monotonic() + timeout
        while not self._set:
            if deadline is not None and time.monotonic() >= deadline:
                break
            time.sleep(0.0005)
        return self._set


class Waiter:
    """Frames expected on a set of keys, collected until a deadline.

    Created by :meth:`Dispatcher.expect`; do not build one directly.
    """

    __slots__ = ("_dispatcher", "_done", "_match", "depth", "frames", "needed", "outstanding")

    def __init__(
        self,
        dispatcher: Dispatcher,
        needed: dict[Key, int],
        match: Match | None,
        depth: int,
        inline: bool = False,
    ):
        self._dispatcher = dispatcher
        self.needed = needed
        self.frames: dict[Key, list[can.Message]] = {k: [] for k in needed}
        self.outstanding = sum(needed.values())
        self._match = match
        self._done: threading.Event | _Flag = _Flag() if inline else threading.Event()
        self.depth = depth
        if self.outstanding == 0:
            self._done.set()

    # called by the reader thread with the dispatcher lock held
    def _offer(self, key: Key, msg: can.Message) -> bool:
        if self._match is not None and not self._match(msg):
            return False
        got = self.frames[key]
        n = len(got)
        need = self.needed[key]
        if n >= need and n >= self.depth:
            del got[0]
            self._dispatcher.overflowed[key] += 1
            n -= 1
        got.append(msg)
        if n < need:
            self.outstanding -= 1
            if self.outstanding == 0:
                self._done.set()
        return True

    def wait(self, timeout: float, *, partial: bool = False) -> dict[Key, list[can.Message]]:
        """Wait until every expected frame has arrived or ``timeout`` seconds have passed.

        Parameters
        ----------
        timeout : float
            Seconds from now.
        partial : bool
            Return what arrived instead of raising when frames are missing.

        Returns
        -------
        dict
            key → frames received on it (in arrival order).

        Raises
        ------
        PuckTimeoutError
            If frames are missing and ``partial`` is false; ``exc.missing`` lists their keys
            and ``exc.received`` holds what did arrive.
        BusError
            If the reader thread died or the dispatcher was closed while waiting.
        BusOffError
            If the controller went bus-off while waiting.
        """
        d = self._dispatcher
        try:
            if d._inline_owner == threading.get_ident():
                d._pump_until(self._done, timeout)
            else:
                self._done.wait(timeout)
            d._check()
        finally:
            d._release(self)
        if self.outstanding and not partial:
            missing = [k for k, n in self.needed.items() if len(self.frames[k]) < n]
            pucks = sorted({k[0] for k in missing})
            exc = PuckTimeoutError(
                f"no reply within {timeout * 1e3:.1f} ms from puck(s) {pucks} "
                f"(expected on (source, group) {missing})",
                puck=pucks[0] if len(pucks) == 1 else None,
            )
            exc.missing = missing  # type: ignore[attr-defined]
            exc.received = self.frames  # type: ignore[attr-defined]
            raise exc
        return self.frames

    def cancel(self) -> None:
        """Stop collecting (the frames already received stay in :attr:`frames`)."""
        self._dispatcher._release(self)


class Dispatcher:
    """Owns the bus's receive side: one reader thread, frames routed by (source, group).

    Parameters
    ----------
    bus : can.BusABC
        An open bus; the dispatcher is its only reader. It does not close the bus unless
        ``own_bus`` is true.
    depth : int
        Frames kept per key per waiter before the oldest is dropped.
    event_depth : int
        Bus events kept.
    poll : float
        Reader thread's receive timeout in seconds (how fast :meth:`close` returns).
    own_bus : bool
        Shut the bus down in :meth:`close`.
    """

    def __init__(
        self,
        bus: can.BusABC,
        *,
        depth: int = 16,
        event_depth: int = 256,
        poll: float = 0.05,
        own_bus: bool = False,
        name: str = "wamctl-rx",
    ):
        self.bus = bus
        self.depth = depth
        self._poll = poll
        self._own_bus = own_bus
        self._lock = threading.Lock()
        self._waiters: dict[Key, list[Waiter]] = {}
        self._error: BaseException | None = None
        self._closed = False
        self._stop = threading.Event()
        self.bus_off = False
        self.unsolicited: Counter[Key | str] = Counter()
        self.overflowed: Counter[Key] = Counter()
        self.frames_received = 0
        self.events: deque[BusEvent] = deque(maxlen=event_depth)
        self._event_listeners: list[Callable[[BusEvent], None]] = []
        self._read_lock = threading.Lock()  # held by whichever thread reads the bus
        self._inline_owner: int | None = None
        self._inline_requested = False
        self._background_may_read = threading.Event()
        self._background_may_read.set()
        self._tap: Callable[[float, can.Message, str], None] | None = None
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ reader thread

    def _run(self) -> None:
        bus = self.bus
        poll = self._poll
        while not self._stop.is_set():
            if self._inline_requested:
                self._background_may_read.wait(poll)
                continue
            with self._read_lock:
                if self._inline_requested:
                    continue
                try:
                    msg = bus.recv(timeout=poll)
                except BaseException as exc:
                    if not self._stop.is_set():
                        self._fail(exc)
                    return
            if msg is not None:
                self._route(msg)

    def _fail(self, exc: BaseException) -> None:
        with self._lock:
            self._error = exc
            waiters = [w for ws in self._waiters.values() for w in ws]
        for w in waiters:
            w._done.set()

    def _pump_until(self, done: threading.Event | _Flag, timeout: float) -> None:
        """Read the bus on the calling (inline) thread until ``done`` is set or time runs out.

        Frames already queued when the time is up are still read (without waiting): they
        arrived before the deadline. So a thread preempted past its deadline (a loaded host)
        still takes the replies that are there — in lockstep on the in-process channel they
        always are — instead of missing them for a reason that is not the bus's.
        """
        bus = self.bus
        deadline = time.monotonic() + timeout
        while not done.is_set() and self._error is None:
            remaining = deadline - time.monotonic()
            try:
                msg = bus.recv(timeout=remaining if remaining > 0 else 0.0)
            except BaseException as exc:
                self._fail(exc)
                return
            if msg is not None:
                self._route(msg)
            elif remaining <= 0:
                return

    def drain(self) -> int:
        """Route every frame already queued on the socket, without waiting (inline reader only).

        The control loop calls this before it sends a tick's request: frames that arrived
        since the last tick (late replies) are routed now, with nobody waiting for them, so
        they are counted as unsolicited instead of being taken as answers to the new request.
        Called from a thread that is not the inline reader it does nothing (the reader thread
        routes frames as they come).

        Returns
        -------
        int
            Frames routed.
        """
        if self._inline_owner != threading.get_ident():
            return 0
        bus = self.bus
        n = 0
        while self._error is None:
            try:
                msg = bus.recv(timeout=0.0)
            except BaseException as exc:
                self._fail(exc)
                break
            if msg is None:
                break
            self._route(msg)
            n += 1
        return n

    @contextmanager
    def inline(self) -> Iterator[Dispatcher]:
        """Make the calling thread the bus reader while the block runs.

        The control loop uses this: its waits then read the socket directly instead of being
        woken by the reader thread, which saves a thread hand-off (and a GIL switch) per tick
        (in-process ``virtual``: about 90 µs instead of 260 µs for one GET P and its seven
        replies). Frames for waiters of other threads are routed by the inline thread when it
        reads, that is, within a tick. Entering waits at most one ``poll`` interval for the
        reader thread's current receive to return.
        """
        me = threading.get_ident()
        if self._inline_owner == me:
            yield self
            return
        self._check()
        self._inline_requested = True
        self._background_may_read.clear()
        self._read_lock.acquire()
        self._inline_owner = me
        try:
            yield self
        finally:
            self._inline_owner = None
            self._inline_requested = False
            self._read_lock.release()
            self._background_may_read.set()

    def _route(self, msg: can.Message) -> None:
        self.frames_received += 1
        if self._tap is not None:
            self._tap(time.monotonic(), msg, "rx")
        if msg.is_error_frame:
            self._on_error_frame(msg)
            return
        key = _key_of(msg)
        if key is None:
            self.unsolicited["foreign"] += 1
            return
        with self._lock:
            waiters = self._waiters.get(key)
            taken = False
            if waiters:
                if len(waiters) == 1:
                    taken = waiters[0]._offer(key, msg)
                else:
                    for w in waiters:
                        taken = w._offer(key, msg) or taken
            if not taken:
                self.unsolicited[key] += 1

    def _on_error_frame(self, msg: can.Message) -> None:
        events = decode_error_frame(msg)
        wake = False
        with self._lock:
            for ev in events:
                self.events.append(ev)
                if ev.kind is BusEventKind.BUS_OFF:
                    self.bus_off = True
                    wake = True
                elif ev.kind is BusEventKind.RESTARTED:
                    self.bus_off = False
            waiters = [w for ws in self._waiters.values() for w in ws] if wake else []
            listeners = list(self._event_listeners)
        for w in waiters:
            w._done.set()
        for ev in events:
            for fn in listeners:
                fn(ev)

    # ------------------------------------------------------------------ caller side

    def _check(self) -> None:
        if self._error is not None:
            exc = self._error
            raise BusError(f"bus receive thread died: {type(exc).__name__}: {exc}") from exc
        if self._closed:
            raise BusError("dispatcher is closed")
        if self.bus_off:
            raise BusOffError("CAN controller is bus-off (restart the interface to recover)")

    def _release(self, waiter: Waiter) -> None:
        waiters = self._waiters
        with self._lock:
            for key in waiter.needed:
                ws = waiters.get(key)
                if ws:
                    if len(ws) == 1:  # the common case: this waiter alone on the key
                        if ws[0] is waiter:
                            del waiters[key]
                    elif waiter in ws:
                        ws.remove(waiter)

    def set_tap(self, fn: Callable[[float, can.Message, str], None] | None) -> None:
        """See every frame: ``fn(t, msg, direction)`` for each frame sent and received.

        ``t`` is ``time.monotonic()`` (s) when the dispatcher handled the frame, ``direction``
        ``"tx"`` (after a successful send, in the sending thread) or ``"rx"`` (in whichever
        thread reads the bus: the reader thread or the inline control thread). ``fn`` must be
        cheap and must not raise (it runs inside the receive path). ``None`` removes the tap.
        """
        self._tap = fn

    def on_event(self, callback: Callable[[BusEvent], None]) -> None:
        """Call ``callback(event)`` from the reader thread for every bus event."""
        with self._lock:
            self._event_listeners.append(callback)

    def expect(
        self,
        keys: Iterable[Key] | Mapping[Key, int],
        *,
        match: Match | None = None,
        depth: int | None = None,
    ) -> Waiter:
        """Start collecting frames on ``keys`` (before sending what they answer).

        Parameters
        ----------
        keys : iterable of (src, group), or mapping key → number of frames
            What to wait for; a plain iterable expects one frame per key.
        match : callable, optional
            Frames for which ``match(msg)`` is false are not taken (e.g. a reply to another
            property on the same key); they count as unsolicited if nobody else takes them.
        """
        self._check()
        if keys.__class__ is dict:
            needed = dict(keys)
        else:
            needed = dict(keys) if isinstance(keys, Mapping) else dict.fromkeys(keys, 1)
        w = Waiter(
            self,
            needed,
            match,
            self.depth if depth is None else depth,
            inline=self._inline_owner is not None and self._inline_owner == threading.get_ident(),
        )
        with self._lock:
            for key in needed:
                self._waiters.setdefault(key, []).append(w)
        return w

    def send(self, msg: can.Message, timeout: float | None = 0.1) -> None:
        """Send one frame.

        Raises
        ------
        BusOffError
            While the controller is bus-off.
        BusError
            If the transport refuses the frame (buffer full, socket closed, server gone).
        """
        self._check()
        try:
            self.bus.send(msg, timeout=timeout)
        except (can.CanError, OSError) as exc:
            raise BusError(f"send of {msg.arbitration_id:#05x} failed: {exc}") from exc
        except Exception as exc:  # python-can-remote: WebsocketClosed and friends
            raise BusError(
                f"send of {msg.arbitration_id:#05x} failed: {type(exc).__name__}: {exc}"
            ) from exc
        if self._tap is not None:
            self._tap(time.monotonic(), msg, "tx")

    def request(
        self,
        msg: can.Message,
        expect: Iterable[Key],
        timeout: float = 1.0,
        *,
        match: Match | None = None,
        partial: bool = False,
    ) -> dict[Key, can.Message]:
        """Send ``msg`` and wait for one frame on each expected key, with one deadline.

        Returns
        -------
        dict
            key → the first frame that arrived on it (missing keys absent when ``partial``).

        Raises
        ------
        PuckTimeoutError, BusError
            As :meth:`Waiter.wait`.
        """
        waiter = self.expect(expect, match=match)
        try:
            self.send(msg)
        except BaseException:
            waiter.cancel()
            raise
        frames = waiter.wait(timeout, partial=partial)
        return {k: v[0] for k, v in frames.items() if v}

    def request_frames(
        self,
        msgs: can.Message | Iterable[can.Message],
        expect: Mapping[Key, int],
        timeout: float = 1.0,
        *,
        match: Match | None = None,
        partial: bool = False,
    ) -> dict[Key, list[can.Message]]:
        """Send one or more frames, then wait for ``expect[key]`` frames on each key."""
        waiter = self.expect(expect, match=match)
        try:
            for m in [msgs] if isinstance(msgs, can.Message) else msgs:
                self.send(m)
        except BaseException:
            waiter.cancel()
            raise
        return waiter.wait(timeout, partial=partial)

    @property
    def alive(self) -> bool:
        """Whether the reader thread runs and has not failed."""
        return self._thread.is_alive() and self._error is None and not self._closed

    def stats(self) -> dict[str, object]:
        """Counters for diagnostics (JSON-friendly)."""
        with self._lock:
            return {
                "frames_received": self.frames_received,
                "unsolicited": sum(self.unsolicited.values()),
                "overflowed": sum(self.overflowed.values()),
                "events": [e.kind.value for e in self.events],
                "bus_off": self.bus_off,
                "alive": self.alive,
            }

    def close(self) -> None:
        """Stop the reader thread (and shut the bus down if the dispatcher owns it)."""
        if self._closed:
            return
        self._stop.set()
        self._thread.join(timeout=max(1.0, 4 * self._poll))
        with self._lock:
            self._closed = True
            waiters = [w for ws in self._waiters.values() for w in ws]
        for w in waiters:
            w._done.set()
        if self._own_bus:
            close_bus(self.bus)

    def __enter__(self) -> Dispatcher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def wait_idle(self, seconds: float) -> None:
        """Sleep ``seconds`` while still surfacing a dead reader (helper for pauses in sequences)."""
        time.sleep(seconds)
        self._check()

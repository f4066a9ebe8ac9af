"""Teach mode: the arm floats in gravity compensation while a person moves it; recorded.

The person (or, in simulation, :mod:`sim_bus.human` pushing inside the physics) moves the arm
and marks each movement-primitive switch. Nothing in this mode drives the arm: its torques
are gravity compensation only. Commands (:meth:`TeachMode.command`, from keys, the control
socket or an in-process caller)::

    {"cmd": "start"}                       begin demonstration k: a new MCAP file in out_dir
    {"cmd": "mark", "mp": NAME}            NAME (from the library) is active from the next tick
    {"cmd": "hand", "action": "close"}     open | close | spread: sent to the hand, recorded
    {"cmd": "stop"}                        end the demonstration; reply "file": the path written
    {"cmd": "status"}                      "recording", "mp", "samples", "seconds", ...

``mark`` with a name that is not in the library, ``mark``/``stop`` while not recording and
``start`` while recording are refused with an error reply and change nothing. Files are
``<prefix>_<k:03d>.mcap`` with the first free k: an existing file is never overwritten.

What a demonstration records (topics of :mod:`wamctl.record`): per tick the joint state (q,
dq and the commanded τ) and the tool pose (forward kinematics of the measured q); the hand's
finger angles and strain gauges every ``hand_every`` ticks (one GET each, alternating, from
the control thread after the tick's torques); each MP switch at the tick it took effect;
events (start, stop, hand commands); every CAN frame through the dispatcher's tap (stamped
with the control time of the last completed tick: a tick's replies carry the previous tick's
time); tracked object poses when a tracker is given.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from wamctl.control.blocks import GravityCompensation
from wamctl.control.state import ControlState
from wamctl.dynamics.rotations import quaternion_from_matrix
from wamctl.errors import ConfigurationError, WamError
from wamctl.mp_library import HAND_COMMANDS, MPLibraryFile
from wamctl.session.modes import Mode, refuse

__all__ = ["TeachMode", "next_free_path", "send_hand_command"]


def next_free_path(out_dir: Path, prefix: str, suffix: str = ".mcap") -> tuple[Path, int]:
    """The first ``out_dir/<prefix>_<k:03d><suffix>`` that does not exist, and its k (k ≥ 1)."""
    k = 1
    while True:
        p = out_dir / f"{prefix}_{k:03d}{suffix}"
        if not p.exists():
            return p, k
        k += 1


def send_hand_command(hand: Any, action: str) -> None:
    """One hand command without waiting: ``open``/``close`` move the three fingers,
    ``spread`` closes the spread (fingers 1 and 2 swing around the palm)."""
    from wamctl.devices.hand import GRASP, SPREAD

    if action == "close":
        hand.close(GRASP, wait=False)
    elif action == "open":
        hand.open(GRASP, wait=False)
    elif action == "spread":
        hand.close(SPREAD, wait=False)
    else:
        raise ConfigurationError(f"unknown hand action {action!r} (one of {list(HAND_COMMANDS)})")


class TeachMode(Mode):
    """Gravity compensation + recording + MP labels.

    Parameters
    ----------
    dynamics : WamDynamics
    library : MPLibraryFile
        The MPs that may be marked.
    out_dir : str or Path
        Where the demonstrations go (created if missing; must be writable).
    hand : Hand, optional
        The BarrettHand (hand commands and hand state); without it ``hand`` is refused.
    dispatcher : Dispatcher, optional
        Its tap records every CAN frame while a demonstration is recorded.
    metadata : dict, optional
        Stored in every file (robot, firmware, zero offsets, software version); the library
        and the demonstration number are added.
    hand_every : int
        Ticks between hand reads (positions and strain alternate).
    prefix : str
        File name prefix.
    tracker : callable, optional
        ``tracker() -> {name: array (7,)}``: object poses (position, quaternion x y z w),
        read every ``hand_every`` ticks and recorded.
    writer_factory : callable, optional
        ``writer_factory(path, metadata)`` → a recording writer (default
        :class:`wamctl.record.RecordingWriter`).
    on_event : callable, optional
        ``on_event(kind, detail)`` after each accepted command (the status line).
    """

    name = "teach"

    def __init__(self, dynamics: Any, library: MPLibraryFile, out_dir: str | Path, *,
                 hand: Any = None, dispatcher: Any = None,
                 metadata: Mapping[str, Any] | None = None, hand_every: int = 25,
                 prefix: str = "demo", tracker: Callable[[], Mapping[str, Any]] | None = None,
                 writer_factory: Callable[..., Any] | None = None,
                 on_event: Callable[[str, dict[str, Any]], None] | None = None) -> None:
        self.dynamics = dynamics
        self.library = library
        self.out_dir = Path(out_dir)
        check_writable_dir(self.out_dir)
        self.hand = hand
        self.dispatcher = dispatcher
        self.metadata = dict(metadata or {})
        self.hand_every = max(2, int(hand_every))
        self.prefix = str(prefix)
        self.tracker = tracker
        if writer_factory is None:
            from wamctl.record import RecordingWriter

            writer_factory = RecordingWriter
        self.writer_factory = writer_factory
        self.on_event = on_event
        self.block = GravityCompensation(dynamics)
        self.data = dynamics.new_data() if hasattr(dynamics, "new_data") else None
        self._lock = threading.RLock()
        self._writer: Any = None
        self._path: Path | None = None
        self._k = 0
        self._pending_mark: str | None = None
        self._pending_events: list[tuple[str, dict[str, Any]]] = []
        self._pending_hand: list[str] = []
        self.active_mp: str | None = None
        self.samples = 0
        self._t = 0.0
        self._t_start: float | None = None
        self.files: list[Path] = []
        self.hand_errors = 0
        self._pos = np.zeros(3)
        self._quat = np.zeros(4)
        self._hand_q = np.zeros(4)
        self._strain = np.zeros(3)
        self.quit_requested = False

    # ------------------------------------------------------------------ control thread
    def update(self, state: ControlState) -> np.ndarray:
        return self.block.update(state)

    def after_tick(self, state: ControlState) -> None:
        self._t = t = float(state.t)
        hand_actions: list[str] = []
        with self._lock:
            if self._pending_hand:
                hand_actions, self._pending_hand = self._pending_hand, []
            w = self._writer
            if w is not None:
                if self._t_start is None:
                    self._t_start = t
                for kind, detail in self._pending_events:
                    w.event(t, kind, **detail)
                self._pending_events.clear()
                if self._pending_mark is not None:
                    self.active_mp, self._pending_mark = self._pending_mark, None
                    w.mp(t, self.active_mp)
                T = (self.dynamics.tool_pose(state.q, self.data) if self.data is not None
                     else self.dynamics.tool_pose(state.q))
                self._pos[:] = T[:3, 3]
                quaternion_from_matrix(T[:3, :3], out=self._quat)
                w.tick(t, state.q, state.dq, state.command, self._pos, self._quat)
                self.samples += 1
        for action in hand_actions:
            self._hand_action(action)
        if self.hand is not None and self._writer is not None:
            phase = state.tick % self.hand_every
            if phase == 0 or phase == self.hand_every // 2:
                self._read_hand(t, phase == 0)
        if self.tracker is not None and self._writer is not None \
                and state.tick % self.hand_every == 0:
            objects = self.tracker()
            with self._lock:
                if self._writer is not None and objects:
                    self._writer.tracker(t, objects)

    def _hand_action(self, action: str) -> None:
        try:
            send_hand_command(self.hand, action)
        except WamError:
            self.hand_errors += 1  # counted and shown; the arm is unaffected

    def _read_hand(self, t: float, positions: bool) -> None:
        try:
            if positions:
                self._hand_q[:] = self.hand.positions()
            else:
                self._strain[:] = self.hand.strain_gauges()[:3]
        except WamError:
            self.hand_errors += 1
            return
        if not positions:
            with self._lock:
                if self._writer is not None:
                    self._writer.hand(t, self._hand_q, self._strain)

    def _tap(self, t: float, msg: Any, direction: str) -> None:
        w = self._writer
        if w is not None:
            w.can_frame(self._t, msg.arbitration_id, bytes(msg.data), direction)

    def exit(self) -> None:
        """Close an open demonstration (the loop ended or the mode was swapped out)."""
        if self._writer is not None:
            self._stop("mode_exit")

    # ------------------------------------------------------------------ commands
    def command(self, cmd: dict[str, Any]) -> dict[str, Any]:
        name = cmd.get("cmd")
        if name == "start":
            return self._start()
        if name == "mark":
            return self._mark(cmd.get("mp"))
        if name == "hand":
            return self._hand(cmd.get("action"))
        if name == "stop":
            if self._writer is None:
                return refuse("not recording: nothing to stop")
            return self._stop("stop")
        if name == "status":
            return {"ok": True, **self.status()}
        if name == "quit":
            if self._writer is not None:
                self._stop("quit")
            self.quit_requested = True
            self.finished = True
            return {"ok": True, "files": [str(p) for p in self.files]}
        return refuse(f"unknown command {name!r} (start, mark, hand, stop, status, quit)")

    def _event(self, kind: str, **detail: Any) -> None:
        if self.on_event is not None:
            self.on_event(kind, detail)

    def _start(self) -> dict[str, Any]:
        if self._writer is not None:
            return refuse(f"already recording demonstration {self._k} ({self._path}): stop first")
        path, k = next_free_path(self.out_dir, self.prefix)
        meta = {**self.metadata, "demonstration": k, "library": self.library.to_dict()}
        try:
            writer = self.writer_factory(path, meta)
        except WamError as exc:
            return refuse(f"cannot start a recording: {exc}")
        with self._lock:
            self._writer, self._path, self._k = writer, path, k
            self._pending_events = [("start", {"demonstration": k})]
            self._pending_mark = None
            self.active_mp = None
            self.samples = 0
            self._t_start = None
        if self.dispatcher is not None:
            self.dispatcher.set_tap(self._tap)
        self._event("start", file=str(path), demonstration=k)
        return {"ok": True, "file": str(path), "demonstration": k}

    def _mark(self, mp: Any) -> dict[str, Any]:
        if not isinstance(mp, str) or mp not in self.library:
            return refuse(f"{mp!r} is not an MP of the library (one of {self.library.names})")
        with self._lock:
            if self._writer is None:
                return refuse("not recording: send start first")
            self._pending_mark = mp
        self._event("mark", mp=mp)
        return {"ok": True, "mp": mp}

    def _hand(self, action: Any) -> dict[str, Any]:
        if action not in HAND_COMMANDS:
            return refuse(f"hand action {action!r} unknown (one of {list(HAND_COMMANDS)})")
        if self.hand is None:
            return refuse("no hand on this robot")
        with self._lock:
            self._pending_hand.append(action)
            if self._writer is not None:
                self._pending_events.append((f"hand_{action}", {}))
        self._event("hand", action=action)
        return {"ok": True, "action": action}

    def _stop(self, why: str) -> dict[str, Any]:
        with self._lock:
            w, path = self._writer, self._path
            self._writer = None
            samples = self.samples
            seconds = self.seconds
            if w is not None:
                for kind, detail in self._pending_events:
                    w.event(self._t, kind, **detail)
                self._pending_events.clear()
                w.event(self._t, "stop", reason=why)
        if self.dispatcher is not None:
            self.dispatcher.set_tap(None)
        summary = w.close() if w is not None else {}
        if path is not None:
            self.files.append(path)
        self._event("stop", file=str(path), samples=samples)
        return {"ok": True, "file": str(path), "samples": samples, "seconds": seconds,
                "dropped": int((summary or {}).get("dropped_total", getattr(w, "dropped", 0)))}

    # ------------------------------------------------------------------ status
    @property
    def recording(self) -> bool:
        return self._writer is not None

    @property
    def seconds(self) -> float:
        return 0.0 if self._t_start is None else max(0.0, self._t - self._t_start)

    def status(self) -> dict[str, Any]:
        return {"mode": self.name, "recording": self.recording, "mp": self.active_mp,
                "samples": self.samples, "seconds": round(self.seconds, 3),
                "demonstration": self._k if self.recording else None,
                "file": str(self._path) if self.recording else None,
                "files": [str(p) for p in self.files], "hand_errors": self.hand_errors}


def check_writable_dir(path: Path) -> None:
    """Create ``path`` if missing and check that files can be created in it (tried with a
    probe file, not guessed from permission bits: root passes ``os.access`` on a read-only
    mount)."""
    import os
    import tempfile

    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigurationError(f"cannot create the output directory {str(path)!r}: {exc}") \
            from exc
    if not path.is_dir():
        raise ConfigurationError(f"output path {str(path)!r} is not a directory")
    try:
        fd, probe = tempfile.mkstemp(prefix=".wamctl-probe-", dir=path)
    except OSError as exc:
        raise ConfigurationError(f"output directory {str(path)!r} is not writable: "
                                 f"{exc.strerror or exc}") from None
    os.close(fd)
    os.unlink(probe)

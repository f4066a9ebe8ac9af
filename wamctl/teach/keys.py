"""Single-key control of a teach session from the terminal, and its live status line.

Keys (listed on screen when the session starts)::

    s  start a demonstration        x  stop it (the file is written)
    1…9  mark MP 1…9 of the library (in the library's order)
    c  close the hand   o  open it   p  spread
    q  quit (the arm goes IDLE)     ?  list the keys again

The terminal is put in cbreak mode (keys arrive one by one, no echo) and restored on exit,
even after an error. Without a terminal on stdin (a pipe, a service) no key reader starts;
the control socket is the way in.
"""

from __future__ import annotations

import contextlib
import os
import select
import sys
import threading
from collections.abc import Callable
from typing import Any, TextIO

__all__ = ["KeyReader", "StatusLine", "key_command", "key_help"]


def key_command(key: str, mp_names: list[str]) -> dict[str, Any] | None:
    """The teach command of one key, or None for a key without one."""
    simple = {"s": {"cmd": "start"}, "x": {"cmd": "stop"}, "q": {"cmd": "quit"},
              "c": {"cmd": "hand", "action": "close"}, "o": {"cmd": "hand", "action": "open"},
              "p": {"cmd": "hand", "action": "spread"}}
    if key in simple:
        return simple[key]
    if key.isdigit() and key != "0":
        i = int(key) - 1
        if i < len(mp_names):
            return {"cmd": "mark", "mp": mp_names[i]}
    return None


def key_help(mp_names: list[str]) -> str:
    mps = "  ".join(f"{i + 1} {n}" for i, n in enumerate(mp_names[:9]))
    return ("keys: s start  x stop  c close hand  o open  p spread  q quit  ? help\n"
            f"  MPs: {mps}")


class KeyReader:
    """Read single keys from a terminal in a thread and call ``on_key(key)``."""

    def __init__(self, on_key: Callable[[str], None], stream: TextIO | None = None) -> None:
        self.on_key = on_key
        self.stream = stream or sys.stdin
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._saved: Any = None

    @staticmethod
    def available(stream: TextIO | None = None) -> bool:
        s = stream or sys.stdin
        try:
            return s.isatty()
        except (AttributeError, ValueError):
            return False

    def start(self) -> KeyReader:
        import termios
        import tty

        fd = self.stream.fileno()
        self._saved = termios.tcgetattr(fd)
        tty.setcbreak(fd)
        self._thread = threading.Thread(target=self._run, name="wamctl-keys", daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        fd = self.stream.fileno()
        while not self._stop.is_set():
            r, _, _ = select.select([fd], [], [], 0.2)
            if not r:
                continue
            data = os.read(fd, 1)
            if not data:
                return
            self.on_key(data.decode(errors="replace"))

    def stop(self) -> None:
        import termios

        self._stop.set()
        if self._thread is not None:
            self._thread.join(1.0)
        if self._saved is not None:
            with contextlib.suppress(termios.error, OSError, ValueError):
                termios.tcsetattr(self.stream.fileno(), termios.TCSADRAIN, self._saved)
            self._saved = None

    def __enter__(self) -> KeyReader:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


class StatusLine:
    """Rewrite one status line on a terminal every ``interval`` seconds (a daemon thread)."""

    def __init__(self, text: Callable[[], str], stream: TextIO | None = None,
                 interval: float = 0.25) -> None:
        self.text = text
        self.stream = stream or sys.stderr
        self.interval = float(interval)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    def start(self) -> StatusLine:
        self._thread = threading.Thread(target=self._run, name="wamctl-status", daemon=True)
        self._thread.start()
        return self

    def say(self, line: str) -> None:
        """Print a line above the status line."""
        with self._lock, contextlib.suppress(OSError, ValueError):
            self.stream.write("\r\033[K" + line + "\n")
            self.stream.flush()

    def _run(self) -> None:
        while not self._stop.wait(self.interval):
            with self._lock, contextlib.suppress(OSError, ValueError):
                self.stream.write("\r\033[K" + self.text())
                self.stream.flush()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(1.0)
        with contextlib.suppress(OSError, ValueError):
            self.stream.write("\r\033[K")
            self.stream.flush()

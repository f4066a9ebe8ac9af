"""A control socket: a Unix stream socket, one JSON object per line in, one JSON line out.

Every reply has ``"ok"`` (bool); a refused or failed command has ``"error"`` (a sentence).
A line that is not a JSON object is answered with an error reply, never a dropped connection.
The server runs in one daemon thread and hands every request to ``handler(cmd) -> dict``; the
handler must be thread-safe (the control loop runs in another thread) and return quickly.

The socket file is created with mode 0660 (its owner and group — `wamcan` under the systemd
unit — may command the arm, nobody else). A socket path
that already exists is refused if a server answers there, and replaced if it is stale (a dead
daemon's left-over file); a path that exists and is not a socket is never touched.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import stat
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from wamctl.errors import ConfigurationError

__all__ = ["ControlSocket", "request"]

_MAX_LINE = 65536


def _reply_bytes(reply: dict[str, Any]) -> bytes:
    return (json.dumps(reply, default=str) + "\n").encode()


class ControlSocket:
    """Serve ``handler`` on the Unix socket ``path``.

    Parameters
    ----------
    path : str or Path
    handler : callable
        ``handler(cmd: dict) -> dict`` (a reply with ``"ok"``); an exception in it becomes an
        error reply naming it.
    """

    def __init__(self, path: str | os.PathLike[str],
                 handler: Callable[[dict[str, Any]], dict[str, Any]]) -> None:
        self.path = Path(path)
        self.handler = handler
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._closed = threading.Event()
        self._conns: set[socket.socket] = set()
        self._lock = threading.Lock()

    def start(self) -> ControlSocket:
        p = self.path
        if len(os.fsencode(p)) > 100:
            raise ConfigurationError(f"socket path {str(p)!r} is too long for a Unix socket")
        if not p.parent.is_dir():
            raise ConfigurationError(f"socket path {str(p)!r}: directory {str(p.parent)!r} "
                                     "does not exist")
        if p.exists() or p.is_symlink():
            if not stat.S_ISSOCK(os.lstat(p).st_mode):
                raise ConfigurationError(f"socket path {str(p)!r} exists and is not a socket")
            if _alive(p):
                raise ConfigurationError(f"socket path {str(p)!r} is in use by a running daemon")
            p.unlink()
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        old = os.umask(0o117)
        try:
            s.bind(str(p))
        except OSError as exc:
            s.close()
            raise ConfigurationError(f"cannot create the socket {str(p)!r}: {exc}") from exc
        finally:
            os.umask(old)
        s.listen(4)
        s.settimeout(0.2)
        self._sock = s
        self._thread = threading.Thread(target=self._serve, name="wamctl-socket", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._closed.set()
        with self._lock:
            conns = list(self._conns)
        for c in conns:
            with contextlib.suppress(OSError):
                c.shutdown(socket.SHUT_RDWR)
        if self._thread is not None:
            self._thread.join(2.0)
        if self._sock is not None:
            self._sock.close()
            self._sock = None
            with contextlib.suppress(FileNotFoundError):
                self.path.unlink()

    def __enter__(self) -> ControlSocket:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---------------------------------------------------------------------------- internals
    def _serve(self) -> None:
        assert self._sock is not None
        while not self._closed.is_set():
            try:
                conn, _ = self._sock.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            threading.Thread(target=self._client, args=(conn,), name="wamctl-socket-client",
                             daemon=True).start()

    def _client(self, conn: socket.socket) -> None:
        with self._lock:
            self._conns.add(conn)
        buf = b""
        try:
            conn.settimeout(None)
            while not self._closed.is_set():
                try:
                    chunk = conn.recv(4096)
                except OSError:
                    return
                if not chunk:
                    return
                buf += chunk
                while b"\n" in buf:
                    line, buf = buf.split(b"\n", 1)
                    if line.strip():
                        conn.sendall(_reply_bytes(self.answer(line)))
                if len(buf) > _MAX_LINE:
                    conn.sendall(_reply_bytes({"ok": False, "error": "line too long"}))
                    return
        except OSError:
            return
        finally:
            with self._lock:
                self._conns.discard(conn)
            conn.close()

    def answer(self, line: bytes | str) -> dict[str, Any]:
        """The reply to one request line (also usable without a socket)."""
        try:
            cmd = json.loads(line)
        except (ValueError, UnicodeDecodeError) as exc:
            return {"ok": False, "error": f"not a JSON line: {exc}"}
        if not isinstance(cmd, dict):
            return {"ok": False, "error": "a command is a JSON object like {\"cmd\": \"status\"}"}
        if not isinstance(cmd.get("cmd"), str):
            return {"ok": False, "error": "the command has no \"cmd\" string"}
        try:
            reply = self.handler(cmd)
        except Exception as exc:  # a handler bug must not kill the daemon's socket
            return {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
        if not isinstance(reply, dict) or "ok" not in reply:
            return {"ok": False, "error": "internal: the handler gave no reply"}
        return reply


def _alive(path: Path) -> bool:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.settimeout(0.5)
    try:
        s.connect(str(path))
        return True
    except OSError:
        return False
    finally:
        s.close()


def request(path: str | os.PathLike[str], cmd: dict[str, Any], *,
            timeout: float = 5.0) -> dict[str, Any]:
    """Send one command to a control socket and return its reply (a client helper).

    Raises
    ------
    ConfigurationError
        Nothing listens at ``path``, or no reply within ``timeout``.
    """
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.settimeout(timeout)
    try:
        try:
            s.connect(str(path))
        except OSError as exc:
            raise ConfigurationError(f"no daemon at {str(path)!r}: {exc}") from exc
        s.sendall((json.dumps(cmd) + "\n").encode())
        buf = b""
        while b"\n" not in buf:
            try:
                chunk = s.recv(4096)
            except TimeoutError:
                raise ConfigurationError(
                    f"{str(path)!r} did not answer within {timeout} s") from None
            if not chunk:
                raise ConfigurationError(f"{str(path)!r} closed the connection without a reply")
            buf += chunk
        return json.loads(buf.split(b"\n", 1)[0])
    finally:
        s.close()

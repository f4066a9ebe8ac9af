"""The simulator's control interface: one JSON request, one JSON answer, on 127.0.0.1.

It rides on the HTTP server the :class:`~sim_bus.server.RemoteBridge` already runs for
python-can-remote, so a ``wamctl sim serve --port N`` has one port for everything: websocket
upgrades carry CAN frames as before, and a ``POST /sim`` with a JSON body is a control request
(``GET /sim`` = ``{"cmd": "status"}``, handy for ``curl``). The answer is one JSON line.

Requests
--------
``{"cmd": "status"}``
    :meth:`SimServer.status` under ``"status"``.
``{"cmd": "pendant", "button": "activate" | "idle" | "estop" | "reset"}``
    :meth:`SimServer.press_pendant` under ``"pendant"``.

Every answer has ``"ok"``; a refused request has ``"ok": false`` and a one-line ``"error"``.
There is no authentication (as for python-can-remote): the bridge binds loopback only.
"""

from __future__ import annotations

import json
from typing import Any

from can_remote.server import ClientRequestHandler

__all__ = ["ControlRequestHandler", "MAX_REQUEST_BYTES", "PATH", "handle_request"]

PATH = "/sim"
MAX_REQUEST_BYTES = 4096


def handle_request(server: Any, request: Any) -> dict[str, Any]:
    """Answer one control request for ``server`` (a :class:`~sim_bus.server.SimServer`).

    Parameters
    ----------
    server : SimServer
    request : dict
        ``{"cmd": ..., ...}`` as documented in the module docstring.

    Returns
    -------
    dict
        ``{"ok": True, ...}`` or ``{"ok": False, "error": "one line"}``; never raises.
    """
    if not isinstance(request, dict):
        return {"ok": False, "error": f"a request is a JSON object, got {type(request).__name__}"}
    cmd = request.get("cmd")
    try:
        if cmd == "status":
            return {"ok": True, "status": server.status()}
        if cmd == "pendant":
            button = request.get("button")
            if not isinstance(button, str):
                return {"ok": False, "error": "pendant request needs a \"button\" string"}
            return {"ok": True, "pendant": server.press_pendant(button)}
    except ValueError as exc:
        return {"ok": False, "error": str(exc)}
    return {"ok": False, "error": f"unknown command {cmd!r}; use \"status\" or \"pendant\""}


class ControlRequestHandler(ClientRequestHandler):
    """python-can-remote's handler plus ``/sim`` (``server.sim`` is the SimServer)."""

    def _answer(self, payload: dict[str, Any], code: int = 200) -> None:
        body = (json.dumps(payload) + "\n").encode()
        self.send_response(code)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def do_GET(self) -> None:  # noqa: N802 (http.server naming)
        if self.path.rstrip("/") == PATH and "websocket" not in self.headers.get(
            "Upgrade", ""
        ).lower():
            self._answer(handle_request(self.server.sim, {"cmd": "status"}))
            return
        super().do_GET()

    def do_POST(self) -> None:  # noqa: N802
        if self.path.rstrip("/") != PATH:
            self._answer({"ok": False, "error": f"no such path {self.path!r}; use {PATH}"}, 404)
            return
        try:
            n = int(self.headers.get("Content-Length", "0"))
        except ValueError:
            n = -1
        if not 0 < n <= MAX_REQUEST_BYTES:
            self._answer({"ok": False, "error": f"body must be 1..{MAX_REQUEST_BYTES} bytes"}, 400)
            return
        try:
            request = json.loads(self.rfile.read(n))
        except ValueError as exc:
            self._answer({"ok": False, "error": f"body is not JSON: {exc}"}, 400)
            return
        self._answer(handle_request(self.server.sim, request))

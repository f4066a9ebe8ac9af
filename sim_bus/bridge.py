"""The remote bridge: an embedded python-can-remote server that lets other processes reach
an in-process simulated bus (``wamctl sim serve``), and the control interface beside it.

Split from :mod:`sim_bus.server` (which re-exports :class:`RemoteBridge`): the server binds
pucks to a bus; this module only puts that bus on a loopback port.
"""

from __future__ import annotations

import errno
import threading
from typing import TYPE_CHECKING

from wamctl.errors import BusError

if TYPE_CHECKING:  # pragma: no cover
    from sim_bus.server import SimServer

__all__ = ["RemoteBridge"]


class RemoteBridge:
    """An embedded python-can-remote server on 127.0.0.1 for a ``virtual`` or ``wamsim`` channel.

    Other processes then reach the simulated bus with
    ``open_bus("remote:ws://127.0.0.1:PORT/")``. python-can-remote has no authentication:
    only loopback is allowed here.

    Parameters
    ----------
    channel : str
        The channel name (without ``virtual:`` / ``sim:``).
    interface : {"virtual", "wamsim"}
        The in-process bus type the pucks are on.
    port : int
        TCP port, 0 for a free one (see :attr:`port`).
    host : str
        Must be a loopback address.
    sim : SimServer, optional
        Also answer the control interface (``POST /sim``, :mod:`sim_bus.control`) for it.

    Raises
    ------
    BusError
        If the port is busy (or cannot be bound), in one line.
    """

    def __init__(
        self,
        channel: str,
        port: int = 0,
        host: str = "127.0.0.1",
        *,
        interface: str = "virtual",
        sim: SimServer | None = None,
    ):
        if interface not in ("virtual", "wamsim"):
            raise ValueError(
                f"the remote bridge serves a virtual or wamsim channel, not {interface!r}"
            )
        if host not in ("127.0.0.1", "localhost", "::1"):
            raise ValueError(f"the remote bridge only binds loopback addresses, got {host!r}")
        from can_remote import RemoteServer

        try:
            self._server = RemoteServer(host, port, interface=interface, channel=channel)
        except OSError as exc:
            why = "port busy" if exc.errno == errno.EADDRINUSE else (exc.strerror or str(exc))
            raise BusError(f"cannot serve on {host}:{port}: {why}") from None
        if sim is not None:
            from sim_bus.control import ControlRequestHandler

            self._server.RequestHandlerClass = ControlRequestHandler
            self._server.sim = sim
        self.host = host
        self.port = int(self._server.server_address[1])
        self._thread = threading.Thread(
            target=self._server.serve_forever, name="sim-remote", daemon=True
        )

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}/"

    def start(self) -> RemoteBridge:
        self._thread.start()
        return self

    def close(self) -> None:
        self._server.shutdown()
        self._server.server_close()
        for client in list(getattr(self._server, "clients", [])):
            try:
                client.running = False
            except Exception:
                pass
        self._thread.join(timeout=2.0)

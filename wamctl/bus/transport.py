"""Open a python-can bus from one spec string.

=====================================  =============================================================
spec                                   transport
=====================================  =============================================================
``virtual:NAME``                       python-can's in-process ``virtual`` bus (tests, demo)
``socketcan:IFACE``                    a SocketCAN interface (``can0``, ``wamcan0``, ``vcan0``)
``remote:ws://127.0.0.1:PORT/``        python-can-remote across processes (the simulator's server)
``sim:NAME``                           the simulator's in-process ``wamsim`` channel: the emulated
                                       pucks answer in the sender's thread (``sim_bus.direct``;
                                       python-can finds it through its ``can.interface`` entry point)
=====================================  =============================================================

python-can-remote has no authentication, so a remote spec must point at a loopback address
unless the caller opts in with ``allow_non_loopback=True``.
"""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass
from urllib.parse import urlparse

import can

from wamctl.errors import BusError, ConfigurationError

__all__ = ["BusSpec", "close_bus", "open_bus", "parse_bus_spec"]

_KINDS = ("virtual", "socketcan", "remote", "sim")


@dataclass(frozen=True)
class BusSpec:
    """A parsed bus spec: ``kind`` is virtual, socketcan or remote; ``channel`` what follows."""

    kind: str
    channel: str

    def __str__(self) -> str:
        return f"{self.kind}:{self.channel}"


def _is_loopback(host: str) -> bool:
    if host in ("localhost",):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def parse_bus_spec(spec: str, *, allow_non_loopback: bool = False) -> BusSpec:
    """Parse ``"virtual:NAME"``, ``"socketcan:IFACE"`` or ``"remote:ws://HOST:PORT/"``.

    Raises
    ------
    ConfigurationError
        For an empty, unknown or malformed spec, or a remote host that is not loopback.
    """
    if not isinstance(spec, str) or ":" not in spec:
        raise ConfigurationError(
            f"bus spec must look like 'virtual:NAME', 'socketcan:IFACE', "
            f"'remote:ws://127.0.0.1:PORT/' or 'sim:NAME', got {spec!r}"
        )
    kind, _, channel = spec.partition(":")
    kind = kind.strip().lower()
    channel = channel.strip()
    if kind not in _KINDS:
        raise ConfigurationError(f"unknown bus kind {kind!r} in {spec!r}; use one of {_KINDS}")
    if not channel:
        raise ConfigurationError(f"bus spec {spec!r} names no channel")
    if kind == "remote":
        url = urlparse(channel if "://" in channel else "ws://" + channel)
        if url.scheme not in ("ws", "wss") or not url.hostname or url.port is None:
            raise ConfigurationError(f"remote bus needs ws://HOST:PORT/, got {channel!r}")
        if not allow_non_loopback and not _is_loopback(url.hostname):
            raise ConfigurationError(
                f"remote bus host {url.hostname!r} is not loopback: python-can-remote has no "
                "authentication, so it is only for simulated buses on 127.0.0.1"
            )
        channel = url.geturl()
    return BusSpec(kind, channel)


def open_bus(spec: str | BusSpec, *, allow_non_loopback: bool = False, **kwargs) -> can.BusABC:
    """Open the bus a spec names.

    Parameters
    ----------
    spec : str or BusSpec
        See the module docstring.
    allow_non_loopback : bool
        Allow a remote server that is not on a loopback address.
    **kwargs
        Passed to :class:`can.Bus`.

    Raises
    ------
    ConfigurationError
        For a malformed spec.
    BusError
        If the transport cannot be opened (no such interface, server not reachable); the
        original error is chained.
    """
    parsed = (
        spec
        if isinstance(spec, BusSpec)
        else parse_bus_spec(spec, allow_non_loopback=allow_non_loopback)
    )
    try:
        if parsed.kind == "virtual":
            kwargs.setdefault("receive_own_messages", False)
            return can.Bus(interface="virtual", channel=parsed.channel, **kwargs)
        if parsed.kind == "socketcan":
            return can.Bus(interface="socketcan", channel=parsed.channel, **kwargs)
        if parsed.kind == "sim":
            return can.Bus(interface="wamsim", channel=parsed.channel, **kwargs)
        return can.Bus(interface="remote", channel=parsed.channel, **kwargs)
    except (OSError, can.CanError, ImportError) as exc:
        raise BusError(f"cannot open bus {parsed}: {exc}") from exc
    except Exception as exc:  # python-can-remote raises its own types (WebsocketClosed, ...)
        raise BusError(f"cannot open bus {parsed}: {type(exc).__name__}: {exc}") from exc


def close_bus(bus: can.BusABC) -> None:
    """Shut a bus down, even one whose transport already died.

    python-can-remote's ``shutdown`` raises ``OSError`` once the server is gone, and would
    raise again from ``__del__``; this marks the bus shut down either way.
    """
    try:
        bus.shutdown()
    except Exception:  # the transport is already gone: nothing left to flush or close
        can.BusABC.shutdown(bus)

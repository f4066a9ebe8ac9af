"""Transport: open a bus from a spec string, and the single receive dispatcher."""

from wamctl.bus.dispatcher import Dispatcher, Key, Waiter
from wamctl.bus.events import BusEvent, BusEventKind, decode_error_frame, make_error_frame
from wamctl.bus.transport import BusSpec, close_bus, open_bus, parse_bus_spec

__all__ = [
    "BusEvent",
    "BusEventKind",
    "BusSpec",
    "Dispatcher",
    "Key",
    "Waiter",
    "close_bus",
    "decode_error_frame",
    "make_error_frame",
    "open_bus",
    "parse_bus_spec",
]

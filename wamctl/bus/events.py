"""CAN error frames decoded into typed bus events.

SocketCAN reports controller trouble only as error frames (``is_error_frame=True``): the class
bits are in the arbitration id (0x040 bus-off, 0x100 restarted, 0x004 controller problem, ...),
the controller status in ``data[1]`` (0x04 RX warning, 0x08 TX warning, 0x10 RX passive,
0x20 TX passive, 0x40 back to error-active). ``bus.state`` is always ACTIVE on socketcan, so a
driver must decode these itself (see ``shared/notes/transport_and_timing.md``).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import can

__all__ = ["BusEvent", "BusEventKind", "decode_error_frame", "make_error_frame"]

# linux/can/error.h
CAN_ERR_TX_TIMEOUT = 0x001
CAN_ERR_LOSTARB = 0x002
CAN_ERR_CRTL = 0x004
CAN_ERR_PROT = 0x008
CAN_ERR_TRX = 0x010
CAN_ERR_ACK = 0x020
CAN_ERR_BUSOFF = 0x040
CAN_ERR_BUSERROR = 0x080
CAN_ERR_RESTARTED = 0x100

CAN_ERR_CRTL_RX_OVERFLOW = 0x01
CAN_ERR_CRTL_TX_OVERFLOW = 0x02
CAN_ERR_CRTL_RX_WARNING = 0x04
CAN_ERR_CRTL_TX_WARNING = 0x08
CAN_ERR_CRTL_RX_PASSIVE = 0x10
CAN_ERR_CRTL_TX_PASSIVE = 0x20
CAN_ERR_CRTL_ACTIVE = 0x40


class BusEventKind(Enum):
    """What an error frame said."""

    BUS_OFF = "bus_off"
    RESTARTED = "restarted"
    ERROR_PASSIVE = "error_passive"
    ERROR_WARNING = "error_warning"
    ERROR_ACTIVE = "error_active"
    OVERFLOW = "overflow"
    TX_TIMEOUT = "tx_timeout"
    NO_ACK = "no_ack"
    PROTOCOL = "protocol_violation"
    OTHER = "other"


@dataclass(frozen=True)
class BusEvent:
    """One decoded condition from an error frame."""

    kind: BusEventKind
    timestamp: float
    detail: str = ""


def decode_error_frame(msg: can.Message) -> list[BusEvent]:
    """All the conditions an error frame reports, most severe first.

    Returns an empty list for a frame that is not an error frame.
    """
    if not msg.is_error_frame:
        return []
    cls = msg.arbitration_id
    data = bytes(msg.data) + bytes(8)
    ts = msg.timestamp
    out: list[BusEvent] = []
    if cls & CAN_ERR_BUSOFF:
        out.append(BusEvent(BusEventKind.BUS_OFF, ts, "controller is bus-off"))
    if cls & CAN_ERR_RESTARTED:
        out.append(BusEvent(BusEventKind.RESTARTED, ts, "controller restarted"))
    if cls & CAN_ERR_CRTL:
        ctrl = data[1]
        if ctrl & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE):
            side = "/".join(
                s
                for s, bit in (("rx", CAN_ERR_CRTL_RX_PASSIVE), ("tx", CAN_ERR_CRTL_TX_PASSIVE))
                if ctrl & bit
            )
            out.append(BusEvent(BusEventKind.ERROR_PASSIVE, ts, f"{side} error-passive"))
        if ctrl & (CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING):
            out.append(BusEvent(BusEventKind.ERROR_WARNING, ts, f"controller status {ctrl:#04x}"))
        if ctrl & (CAN_ERR_CRTL_RX_OVERFLOW | CAN_ERR_CRTL_TX_OVERFLOW):
            out.append(BusEvent(BusEventKind.OVERFLOW, ts, f"controller status {ctrl:#04x}"))
        if ctrl & CAN_ERR_CRTL_ACTIVE:
            out.append(BusEvent(BusEventKind.ERROR_ACTIVE, ts, "back to error-active"))
    if cls & CAN_ERR_TX_TIMEOUT:
        out.append(BusEvent(BusEventKind.TX_TIMEOUT, ts, "transmit timed out"))
    if cls & CAN_ERR_ACK:
        out.append(
            BusEvent(BusEventKind.NO_ACK, ts, "no ACK on transmission (no node on the bus?)")
        )
    if cls & (CAN_ERR_PROT | CAN_ERR_BUSERROR | CAN_ERR_LOSTARB | CAN_ERR_TRX):
        out.append(BusEvent(BusEventKind.PROTOCOL, ts, f"error class {cls:#05x}"))
    if not out:
        out.append(BusEvent(BusEventKind.OTHER, ts, f"error class {cls:#05x}"))
    return out


def make_error_frame(kind: BusEventKind, *, timestamp: float = 0.0) -> can.Message:
    """An error frame as SocketCAN would deliver it (for the emulator's fault injection)."""
    data = bytearray(8)
    if kind is BusEventKind.BUS_OFF:
        cls = CAN_ERR_BUSOFF
    elif kind is BusEventKind.RESTARTED:
        cls = CAN_ERR_RESTARTED
    elif kind is BusEventKind.ERROR_PASSIVE:
        cls = CAN_ERR_CRTL
        data[1] = CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE
    elif kind is BusEventKind.ERROR_WARNING:
        cls = CAN_ERR_CRTL
        data[1] = CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING
    elif kind is BusEventKind.ERROR_ACTIVE:
        cls = CAN_ERR_CRTL
        data[1] = CAN_ERR_CRTL_ACTIVE
    else:
        raise ValueError(f"no error frame for {kind}")
    return can.Message(
        arbitration_id=cls,
        is_error_frame=True,
        is_extended_id=False,
        data=bytes(data),
        timestamp=timestamp,
    )

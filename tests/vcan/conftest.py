"""The vcan tier: runs only where SocketCAN exists and the operator asked for it.

Gate: ``WAMCTL_VCAN=1`` *and* a raw CAN socket bound to ``WAMCTL_VCAN_IFACE`` (default
``vcan0``) opens. Set the interface up with ``sudo tools/setup-vcan.sh``.
"""

import os
import socket

import pytest

IFACE = os.environ.get("WAMCTL_VCAN_IFACE", "vcan0")


def vcan_unavailable_reason() -> str | None:
    if os.environ.get("WAMCTL_VCAN") != "1":
        return "vcan tier not requested (set WAMCTL_VCAN=1 after tools/setup-vcan.sh)"
    try:
        with socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW) as s:
            s.bind((IFACE,))
    except (OSError, AttributeError) as exc:
        return f"no SocketCAN interface {IFACE} on this host ({exc})"
    return None


@pytest.fixture
def vcan_iface() -> str:
    reason = vcan_unavailable_reason()
    if reason:
        pytest.skip(reason)
    return IFACE

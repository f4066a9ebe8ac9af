"""The dispatcher on a real SocketCAN (vcan) interface: the same round trips as on virtual."""

import threading

import can
import pytest

from wamctl.bus import Dispatcher, open_bus
from wamctl.puck import codec
from wamctl.puck.ids import can_id

pytestmark = pytest.mark.vcan


def test_group_get_positions_round_trip_on_vcan(vcan_iface):
    host = open_bus(f"socketcan:{vcan_iface}")
    peer = open_bus(f"socketcan:{vcan_iface}")
    stop = threading.Event()

    def respond():
        while not stop.is_set():
            msg = peer.recv(0.05)
            if msg is not None and msg.arbitration_id == 0x404:
                for i in range(1, 8):
                    peer.send(
                        can.Message(
                            arbitration_id=can_id(i, 3, group=True),
                            data=codec.encode_position(i),
                            is_extended_id=False,
                        )
                    )

    t = threading.Thread(target=respond, daemon=True)
    t.start()
    try:
        with Dispatcher(host) as d:
            for _ in range(100):
                replies = d.request(
                    codec.make_get_positions(), [(i, 3) for i in range(1, 8)], timeout=0.5
                )
                assert {k[0]: codec.decode_position(v.data) for k, v in replies.items()} == {
                    i: i for i in range(1, 8)
                }
    finally:
        stop.set()
        t.join(1)
        host.shutdown()
        peer.shutdown()

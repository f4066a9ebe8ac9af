"""A stand-in puck on the far side of python-can-remote, for the transport tests.

Run as ``python peer_process.py [PORT]``: owns a ``virtual`` bus, serves it on 127.0.0.1:PORT
(default 0: the OS picks a free port, so there is no race between choosing a port and binding
it), and answers GET P on group 4 with seven packed positions (puck i reports 100·i) and GET
STAT to node n with READY. Prints ``ready PORT`` once it listens. Not an emulator (that is sim_bus):
just enough of a peer to test the transport.
"""

import os
import sys
import threading

import can
from can_remote.server import RemoteServer

from wamctl.puck import codec
from wamctl.puck.ids import can_id


def main() -> None:
    port = int(sys.argv[1]) if len(sys.argv) > 1 else 0
    channel = f"peer-{os.getpid()}"
    server = RemoteServer("127.0.0.1", port, interface="virtual", channel=channel)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    bus = can.Bus(interface="virtual", channel=channel)
    print(f"ready {server.server_port}", flush=True)
    while True:
        msg = bus.recv(1.0)
        if msg is None:
            continue
        if msg.arbitration_id == 0x404 and bytes(msg.data) == b"\x30":
            for i in range(1, 8):
                bus.send(
                    can.Message(
                        arbitration_id=can_id(i, 3, group=True),
                        data=codec.encode_position(100 * i),
                        is_extended_id=False,
                    )
                )
        elif msg.arbitration_id < 0x20 and bytes(msg.data) == b"\x05":
            n = msg.arbitration_id
            bus.send(
                can.Message(
                    arbitration_id=can_id(n, 6, group=True),
                    data=codec.encode_reply(5, 2),
                    is_extended_id=False,
                )
            )


if __name__ == "__main__":
    main()

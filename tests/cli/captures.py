"""Real captures for the diagnostic commands, made with python-can's own writers.

A lockstep simulator on a ``virtual`` channel, a host that discovers, wakes, zeroes and runs
a few control ticks through the driver (``connect``), and a third bus instance on the same
channel feeding :class:`can.Logger` — the same frames ``python -m can.logger`` would record.
"""

from __future__ import annotations

import itertools
import os

import can

from wamctl.bus import Dispatcher, close_bus, open_bus

_n = itertools.count(1)


def record_session(path: str, *, ticks: int = 50, error_frames: int = 0) -> int:
    """Write a capture of a short lockstep session to ``path`` (.log/.asc/.blf); returns frames."""
    from wamctl.robot.connect import connect
    from wamctl.simulation import SimServer

    channel = f"capture-{os.getpid()}-{next(_n)}"
    server = SimServer(f"virtual:{channel}", lockstep=True, seed=0)
    server.start()
    tap = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    logger = can.Logger(path)
    bus = open_bus(f"virtual:{channel}")
    d = Dispatcher(bus)
    try:
        # a virtual channel answers from the server's thread: a wide probe window under load
        robot = connect(d, hand=False, ft=False, wake_settle=0.08, probe_window=0.2)
        for _ in range(ticks):
            robot.wam.update(timeout=0.05)
            robot.wam.zero_torques()
        robot.safety.puck.get("PEN")
        for k in range(error_frames):
            bus.send(can.Message(arbitration_id=0x040, is_error_frame=True,
                                 data=bytes(8), is_extended_id=False))
    finally:
        d.close()
        close_bus(bus)
        server.stop()
        # the tap's queue holds every frame of the session: log them all, in order
        while (msg := tap.recv(0.2)) is not None:
            logger(msg)
        logger.stop()
        tap.shutdown()
    return sum(1 for _ in can.LogReader(path))

"""Fixtures for the application tests: a lockstep simulated WAM behind a connected driver.

``arm(scene="empty", seed=0, hand=True)`` starts :class:`sim_bus.server.SimServer` in lockstep
on a private in-process ``sim:`` channel, opens the bus with a dispatcher, runs
``wamctl.robot.connect`` (discovery, wake, zero) and returns an :class:`Arm` with the
server, dispatcher, robot, dynamics and a :class:`~wamctl.control.LockstepClock`. Everything
is closed at teardown.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import pytest

_ids = itertools.count()


@dataclass
class Arm:
    server: Any
    bus: Any
    dispatcher: Any
    robot: Any
    dynamics: Any

    @property
    def wam(self):
        return self.robot.wam

    @property
    def hand(self):
        return self.robot.hand

    def clock(self):
        from wamctl.control import LockstepClock

        return LockstepClock()


@pytest.fixture
def arm() -> Iterator:
    from wamctl.bus import Dispatcher, close_bus, open_bus
    from wamctl.dynamics import WamDynamics
    from wamctl.robot import connect
    from wamctl.simulation import SimServer

    made: list[Arm] = []

    def make(scene: str = "empty", seed: int = 0, hand: bool = True, **kw) -> Arm:
        spec = f"sim:apps-{os.getpid()}-{next(_ids)}"
        server = SimServer(spec, scene=scene, lockstep=True, seed=seed, hand=hand, ft=False,
                           **kw).start()
        bus = open_bus(spec)
        d = Dispatcher(bus)
        robot = connect(d, wake_settle=max(0.02, 2.0 * float(server.wake_delay)), ft=False,
                        hand=hand)
        a = Arm(server, bus, d, robot, WamDynamics(hand=robot.hand is not None))
        made.append(a)
        return a

    yield make
    from wamctl.bus import close_bus  # noqa: F811

    for a in made:
        a.dispatcher.close()
        close_bus(a.bus)
        a.server.stop()

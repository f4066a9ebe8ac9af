"""A rig connects when the dispatcher's reader thread is descheduled (a loaded host).

In lockstep on the in-process channel a present puck's answer is queued before the probe's
send returns; what could still lose it is the reader thread not running within the wait's
window (discovery's 10 ms probe, the 50 ms reads). At load 13 the hand once missed
discovery that way. The rig connects with the dispatcher inline (its own thread reads, and
takes what is queued even past a deadline), so a stalled reader thread cannot lose a reply.
"""

from __future__ import annotations

import threading
import time

import pytest

from wamctl.bus import dispatcher as dispatcher_module
from wamctl.errors import WamError
from wamctl.experiments.rig import SimRig
from wamctl.robot.connect import connect

#: How long the patched reader thread stalls before routing each frame [s]: more than two of
#: discovery's 10 ms probe windows (a probe and its retry).
STALL = 0.03


@pytest.fixture
def stalled_reader(monkeypatch):
    """The dispatcher's *reader thread* sleeps STALL before routing any frame."""
    route = dispatcher_module.Dispatcher._route

    def slow_route(self, msg):
        if threading.current_thread().name == "wamctl-rx":
            time.sleep(STALL)
        return route(self, msg)

    monkeypatch.setattr(dispatcher_module.Dispatcher, "_route", slow_route)


def test_a_rig_connects_behind_a_stalled_reader_thread(stalled_reader):
    with SimRig("empty") as rig:
        assert rig.robot.hand is not None
        assert rig.robot.wam is not None and rig.robot.wam.n_dof == 7


def test_the_same_stall_breaks_a_connect_through_the_reader_thread(stalled_reader):
    # the check above is worth something only if this stall really breaks a connect that
    # waits on the reader thread (what the rig did before)
    from wamctl.bus import Dispatcher
    from wamctl.bus.transport import open_bus
    from wamctl.simulation import SimServer

    spec = f"sim:stalled-reader-{id(object())}"
    with SimServer(spec, lockstep=True, hand=True) as _server:
        bus = open_bus(spec)
        d = Dispatcher(bus)
        try:
            # a puck taken for absent (its answer still queued behind the stall)
            with pytest.raises(WamError, match="answer"):
                robot = connect(d, hand=True, ft=False, wake_settle=0.06)
                if robot.hand is None:
                    raise WamError("the hand did not answer")
        finally:
            d.close()
            bus.shutdown()

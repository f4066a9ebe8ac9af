"""The emulator's delays on simulated time (``SimServer(delays="simulated")``): a lockstep
wake completes as the driver ticks, with the wall clock frozen and nothing sleeping."""

from __future__ import annotations

import time

import pytest

from sim_bus.server import SimServer
from wamctl.bus import open_bus
from wamctl.puck import codec
from wamctl.puck.ids import Group, reply_id

pytestmark = pytest.mark.timeout(60)

STAT = 5


def _stat_replies(bus, node: int) -> list[int]:
    """GET STAT to ``node``; on the sim: channel the replies are queued before send returns."""
    bus.send(codec.make_get(node, STAT))
    out = []
    while (m := bus.recv(timeout=0)) is not None:
        if m.arbitration_id == reply_id(node, Group.OTHER):
            out.append(codec.decode_reply(bytes(m.data), STAT))
    return out


@pytest.fixture
def frozen_wall_clock(monkeypatch):
    """time.monotonic stands still: any delay counted on it would never end."""
    now = time.monotonic()
    monkeypatch.setattr(time, "monotonic", lambda: now)
    return now


@pytest.mark.parametrize("how", ["advance", "ticks"])
def test_lockstep_wake_completes_on_simulated_time_with_the_wall_clock_frozen(
    frozen_wall_clock, how
):
    spec = f"sim:delays-{how}"
    with SimServer(spec, lockstep=True, seed=1, hand=False, delays="simulated",
                   wake_delay=0.030) as server:
        bus = open_bus(spec)
        try:
            assert _stat_replies(bus, 3) == [0]  # monitor firmware: STAT RESET
            bus.send(codec.make_set(3, STAT, 2))
            assert _stat_replies(bus, 3) == []  # rebooting: off the bus
            # 28 ms of simulated time (14 control periods): still off the bus
            if how == "advance":
                server.advance(14)
            else:
                for _ in range(14):
                    bus.send(codec.make_get_positions())
            assert server.sim_time == pytest.approx(0.028)
            assert _stat_replies(bus, 3) == []
            # past 30 ms: back, READY, although no wall-clock time has passed at all
            if how == "advance":
                server.advance(2)
            else:
                for _ in range(2):
                    bus.send(codec.make_get_positions())
            assert _stat_replies(bus, 3) == [2]
            assert _stat_replies(bus, 4) == [0]  # the others still sleep
        finally:
            bus.shutdown()


def test_wall_clock_delays_do_not_move_with_simulated_time(frozen_wall_clock):
    """The default (``delays="wall"``): simulated time alone does not end the drop-off."""
    spec = "sim:delays-wall"
    with SimServer(spec, lockstep=True, seed=1, hand=False, wake_delay=0.030) as server:
        bus = open_bus(spec)
        try:
            bus.send(codec.make_set(3, STAT, 2))
            server.advance(50)  # 100 ms simulated
            assert _stat_replies(bus, 3) == []
        finally:
            bus.shutdown()


def test_delays_must_name_a_clock():
    with pytest.raises(ValueError, match="delays"):
        SimServer("sim:delays-bad", lockstep=True, hand=False, delays="cpu")

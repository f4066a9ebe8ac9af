"""Injected faults: drops, latency, silent puck, stuck encoder, garbage and error frames."""

from __future__ import annotations

import time

import pytest

from sim_bus.faults import FaultInjector
from wamctl.bus import BusEventKind
from wamctl.puck import codec
from wamctl.puck.ids import ARM_IDS, Group

pytestmark = pytest.mark.timeout(60)


@pytest.fixture
def woken(sim_server, host):
    def make(**kw):
        server = sim_server(lockstep=True, **kw)
        h = host(server.channel)
        h.wake(list(ARM_IDS))
        return server, h

    return make


def test_drop_rate_loses_replies(woken):
    server, h = woken(seed=1)
    server.faults.drop_rate = 0.3
    lost = 0
    for _ in range(40):
        r = h.dispatcher.request(
            codec.make_get_positions(), [(n, 3) for n in ARM_IDS], timeout=0.05, partial=True
        )
        lost += 7 - len(r)
    # the emulator drops binomial(280, 0.3) replies: 84 ± 7.7, so 40..140 is ±5 σ
    dropped = server.faults.dropped
    assert 40 < dropped < 140
    # every dropped reply is missed; on a busy machine a reply slower than the 50 ms wait is
    # missed too, so the host can only see more losses than the drops, never fewer
    assert lost >= dropped
    server.faults.drop_rate = 0.0
    assert len(h.positions()) == 7


def test_latency_and_jitter_delay_replies(woken):
    server, h = woken()
    server.faults.latency = 0.02
    server.faults.jitter = 0.005
    t = time.perf_counter()
    h.positions()
    assert time.perf_counter() - t >= 0.02
    server.faults.latency = server.faults.jitter = 0.0
    assert len(h.positions()) == 7


def test_silent_puck(woken):
    server, h = woken()
    server.faults.silent.add(5)
    with pytest.raises(TimeoutError) as exc:
        h.positions(timeout=0.1)
    assert exc.value.missing == [(5, Group.MOTOR_POSITION)]
    server.faults.silent.discard(5)
    assert len(h.positions()) == 7


def test_stuck_encoder(woken):
    server, h = woken()
    h.set(10, "VL2", 0)
    h.set(4, "MODE", 2, group=True)
    server.faults.stuck.add(1)
    frozen = h.positions()[1]
    for _ in range(50):
        h.tick([2000, 0, 0, 0, 0, 0, 0])
    assert h.positions()[1] == frozen
    server.faults.stuck.discard(1)
    assert h.positions()[1] != frozen


def test_garbage_frames_do_not_break_anything(woken):
    server, h = woken(seed=4)
    server.faults.inject_garbage(50)
    server.faults.garbage_rate = 0.5
    for _ in range(20):
        assert len(h.tick()) == 7
    assert server.faults.garbage_sent > 50
    assert server.stats["handler_errors"] == 0
    # and garbage *to* the pucks is survived too
    rng = FaultInjector(seed=9)
    for _ in range(300):
        h.dispatcher.send(rng.garbage_frame())
    h.get(1, "STAT")
    assert server.stats["handler_errors"] == 0
    assert len(h.tick()) == 7


def test_error_frames_reach_the_host(woken):
    server, h = woken()
    server.faults.error_frame("error_passive")
    server.faults.error_frame("bus_off")
    deadline = time.monotonic() + 1.0
    while not h.dispatcher.bus_off and time.monotonic() < deadline:
        time.sleep(0.01)
    assert h.dispatcher.bus_off
    server.faults.error_frame(BusEventKind.RESTARTED)
    deadline = time.monotonic() + 1.0
    while h.dispatcher.bus_off and time.monotonic() < deadline:
        time.sleep(0.01)
    kinds = [e.kind for e in h.dispatcher.events]
    assert (
        BusEventKind.ERROR_PASSIVE in kinds
        and BusEventKind.BUS_OFF in kinds
        and BusEventKind.RESTARTED in kinds
    )
    with pytest.raises(ValueError):
        server.faults.error_frame("meltdown")


def test_faults_are_seeded():
    a, b = FaultInjector(seed=3, drop_rate=0.5), FaultInjector(seed=3, drop_rate=0.5)
    assert [a.drop() for _ in range(50)] == [b.drop() for _ in range(50)]
    assert a.garbage_frame().data == b.garbage_frame().data


def test_slipping_object(sim_server):
    server = sim_server(lockstep=True, scene="pick_place")
    changed = server.faults.slip(0.1)
    assert changed == ["object"]
    with server.lock:
        g = server.world.model.geom("object_geom").id
        assert server.world.model.geom_friction[g][0] == pytest.approx(0.08)
    server.faults.slip(1.0)
    with server.lock:
        assert server.world.model.geom_friction[g][0] == pytest.approx(0.8)

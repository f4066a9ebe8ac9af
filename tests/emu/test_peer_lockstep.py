"""Lockstep clock: one control period per GET P to group 4, determinism, period checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_bus.server import SimServer, check_period
from wamctl.models import config as C
from wamctl.puck import codec
from wamctl.puck.ids import ARM_IDS

pytestmark = pytest.mark.timeout(90)


def _trace(h, ticks: int = 300) -> list[tuple[int, ...]]:
    """Wake, zero, and run a joint-space PD on counts with the codec only; the count trace."""
    h.wake(list(ARM_IDS))
    out = [tuple(h.positions()[n] for n in ARM_IDS)]  # before zeroing: the random offsets
    h.set(10, "IFAULT", 5)
    home = C.J2MP_WAM7W @ np.asarray(C.HOME_WAM7W) * 4096 / (2 * math.pi)
    for n, c in zip(ARM_IDS, home, strict=True):
        h.set(n, "P", math.floor(c))
    h.set(10, "ZERO", 1)
    target = home + np.array([800, -300, 300, 400, 200, -200, 300])
    prev = None
    for _ in range(ticks):
        pos = h.positions()
        c = np.array([pos[n] for n in ARM_IDS], dtype=float)
        v = np.zeros(7) if prev is None else c - prev
        prev = c
        cmd = np.clip(2.0 * (target - c) - 20.0 * v, -1500, 1500)
        h.torques([math.floor(x) for x in cmd])
        out.append(tuple(int(x) for x in c))
    return out


def test_same_seed_same_trace(peer):
    a = _trace(peer(seed=11).host)
    b = _trace(peer(seed=11).host)
    assert a == b
    assert len(set(a)) > 10  # the arm did move
    c = _trace(peer(seed=12).host)
    assert c[0] != a[0]  # another seed: other encoder offsets before zeroing ...
    assert c[1:] == a[1:]  # ... and (empty scene, arm at home) the same physics after


def test_one_period_per_tick(peer):
    p = peer()
    server = p.require_server()
    h = p.host
    h.wake([1])
    for k in range(1, 6):
        h.dispatcher.send(codec.make_get_positions())
        h.get(1, "STAT")  # processed in order: the tick has happened
        assert server.sim_time == pytest.approx(0.002 * k, abs=1e-12)
    server.advance(3)
    assert server.sim_time == pytest.approx(0.016, abs=1e-12)


@pytest.mark.parametrize(
    ("period", "dt", "n"),
    [
        (0.002, 0.001, 2),
        (0.003, 0.001, 3),
        (0.001, 0.001, 1),
        (0.01, 0.0005, 20),
        (0.0035, 0.0005, 7),
    ],
)
def test_check_period_accepts_integer_multiples(period, dt, n):
    assert check_period(period, dt) == n


@pytest.mark.parametrize(
    ("period", "dt"), [(0.0025, 0.001), (0.0005, 0.001), (0.002, 0.0), (math.nan, 0.001)]
)
def test_check_period_refuses_the_rest(period, dt):
    with pytest.raises(ValueError):
        check_period(period, dt)


def test_server_refuses_a_bad_period():
    with pytest.raises(ValueError, match="integer multiple"):
        SimServer("virtual:never-started", control_period=0.0025, physics_dt=0.001)

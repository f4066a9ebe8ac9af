"""Fuzzing in CI: 10⁵ frames through the driver's tick (tools/fuzz.py's harness), 10⁵ random
byte strings through the decoders, and random frames into the emulator."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))

import fuzz  # noqa: E402 - tools/fuzz.py

from sim_bus.faults import FaultInjector  # noqa: E402
from wamctl.puck.ids import ARM_IDS  # noqa: E402

pytestmark = pytest.mark.timeout(300)


def test_1e5_frames_through_the_tick_give_only_typed_errors():
    out = fuzz.fuzz_tick(100_000, seed=1)
    assert out["frames"] >= 100_000 and out["garbage_frames"] > 20_000
    ig = out["integrity"]
    # garbage was seen and handled on every path: ignored, rejected, late, surplus
    assert ig["garbage"] > 0 and ig["rejected"] > 0 and ig["extra"] > 0
    assert set(out["typed_errors"]) <= {"SensorFault:jump"}
    assert out["ticks"] > 5_000


def test_replies_lost_for_several_ticks_keep_the_jump_bound():
    # A busy machine closes the 0.2 ms reply window early: replies go missing for several
    # ticks in a row, which the bus's drop rate reproduces without timing. A motor then may
    # have moved several ticks' worth, and the harness checks each accepted count against the
    # motor's last accepted one and the time since (a check of two ticks' motion against the
    # previous reading fails here on 6 ticks with seed 1: that was the harness, not the driver).
    out = fuzz.fuzz_tick(100_000, seed=1, drop=0.3)
    ig = out["integrity"]
    assert ig["written_off"] > 1_000 and ig["rejected"] > 0  # gaps happened, garbage was refused
    assert set(out["typed_errors"]) <= {"SensorFault:jump"}


def test_1e5_random_byte_strings_into_the_decoders():
    out = fuzz.fuzz_decode(100_000, seed=2)
    assert out["protocol_errors"] > 50_000  # most random strings are refused, typed


def test_random_frames_into_the_emulator(sim_server, host):
    server = sim_server(lockstep=True, seed=3)
    h = host(server.channel)
    h.wake(list(ARM_IDS))
    rng = FaultInjector(seed=5)
    for _ in range(20_000):
        h.dispatcher.send(rng.garbage_frame())
    h.get(1, "STAT")  # the emulator still answers, in order
    assert server.stats["handler_errors"] == 0
    assert len(h.tick()) == 7

#!/usr/bin/env python3
"""Benchmark: the arm's per-tick I/O on its own — ``LowLevelWam.update`` + ``command_torques``.

Prints ONE JSON object. The arm reads an in-memory bus whose 7 pucks and safety puck answer
at once (no emulator, no physics, no thread hand-off: the dispatcher is used inline, as the
control loop uses it), so what is timed is the driver's own work per tick: the request, the
reply routing, the integrity checks, counts → joint angles, the torque frames. The figure is
the *minimum* over ``--repeats`` runs of the mean per tick (the VM is noisy; the minimum is
what the code costs, the rest is other tenants).

* ``tick_io_us``: µs per tick, target ≤ 150 (the whole tick's budget share of the I/O).

Usage::

    python tools/bench/tick_io.py [--ticks 20000] [--repeats 7]
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import can
import numpy as np
from _common import conditions, target

from wamctl.puck import codec
from wamctl.puck.ids import Group, can_id


class EchoArm(can.BusABC):
    """7 arm pucks + the safety puck answering GET P / GET MODE at once, in order."""

    def __init__(self) -> None:
        self.queue: collections.deque[can.Message] = collections.deque()
        self.counts = [0] * 7
        self.channel_info = "echo"
        self._get_p = can_id(0, int(Group.WAM), group=True)
        self._pos = [can_id(i, int(Group.MOTOR_POSITION), group=True) for i in range(1, 8)]
        self._mode = can_id(10, int(Group.OTHER), group=True)
        self._t = 0.0
        super().__init__(channel="echo")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        aid = msg.arbitration_id
        if aid == self._get_p:
            for i in range(7):
                self.counts[i] += 1 + i
                self._t += 1e-6
                self.queue.append(can.Message(
                    arbitration_id=self._pos[i], is_extended_id=False, timestamp=self._t,
                    data=codec.encode_position(codec.wrap_position(self.counts[i]))))
        elif aid == 10:
            self._t += 1e-6
            self.queue.append(can.Message(arbitration_id=self._mode, is_extended_id=False,
                                          timestamp=self._t, data=codec.encode_reply(8, 2)))

    def _recv_internal(self, timeout):
        return (self.queue.popleft() if self.queue else None), False


def run(ticks: int) -> float:
    from wamctl.bus import Dispatcher
    from wamctl.devices.puck import Puck
    from wamctl.devices.safety import SafetyModule
    from wamctl.robot import ArmTransmission, LowLevelWam, default_j2mp

    bus = EchoArm()
    d = Dispatcher(bus, poll=0.01)
    try:
        tr = ArmTransmission(default_j2mp("wam7w"), [4096] * 7, [2700] * 7)
        safety = SafetyModule(Puck(d, 10, role=2, status=2, version=150))
        wam = LowLevelWam(d, [Puck(d, i) for i in range(1, 8)], tr, safety=safety,
                          poll_safety=True)
        tau = np.zeros(7)
        with d.inline():
            for k in range(200):
                wam.update(0.01, now=k * 0.002)
                wam.command_torques(tau)
            t0 = time.perf_counter()
            for k in range(200, 200 + ticks):
                r = wam.update(0.01, now=k * 0.002)
                wam.command_torques(tau)
            dt = time.perf_counter() - t0
        assert r.n_missing == 0
    finally:
        d.close()
        bus.shutdown()
    return dt / ticks * 1e6


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ticks", type=int, default=20_000)
    p.add_argument("--repeats", type=int, default=7)
    args = p.parse_args(argv)
    runs = [run(args.ticks) for _ in range(args.repeats)]
    print(json.dumps({
        "tick_io_us": target(min(runs), 150.0, unit="us"),
        "runs_us": [round(x, 2) for x in runs],
        "conditions": conditions(ticks=args.ticks, repeats=args.repeats,
                                 bus="in-memory, 7 pucks + safety MODE polled, inline"),
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main())

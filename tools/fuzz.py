#!/usr/bin/env python3
"""Fuzz the driver's receive path: random frames into the tick, and into the decoders.

Prints ONE JSON object. Two harnesses, both seeded:

* ``tick``: a :class:`~wamctl.robot.LowLevelWam` (7 pucks, safety MODE polled) reads an
  in-memory bus (:class:`FuzzBus`) whose arm answers every GET P in order, while random
  frames are mixed into the replies: any 11-bit id with DLC 0-8 and random bytes, half of
  them on the arm's own reply ids (0x423 … 0x4E3) and the safety reply id 0x546 (with a
  MODE byte 0x88 half of the time), plus lost and duplicated replies. Every tick may only
  raise a :class:`~wamctl.errors.WamError` (a ``SensorFault`` after garbage positions three
  ticks in a row is expected; the harness then announces a position step and goes on), and
  the counts that reach the controller never move more than the jump bound allows.
* ``decode``: random byte strings into every decoder of :mod:`wamctl.puck.codec`; only
  :class:`~wamctl.errors.ProtocolError` may come out.

Usage::

    python tools/fuzz.py [--frames 1000000] [--decodes 1000000] [--seed 0]

``tests/reliability/test_fuzz.py`` runs the same harnesses with 10⁵ frames.
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import can
import numpy as np

from wamctl.errors import ProtocolError, SensorFault, WamError
from wamctl.puck import codec
from wamctl.puck.ids import GROUP_FLAG, Group, can_id

ARM = tuple(range(1, 8))
SAFETY = 10
POS_IDS = tuple(can_id(i, int(Group.MOTOR_POSITION), group=True) for i in ARM)
SAFETY_REPLY = can_id(SAFETY, int(Group.OTHER), group=True)


class FuzzBus(can.BusABC):
    """An in-memory bus: a 7-puck arm + safety MODE that answers in order, plus garbage.

    Parameters
    ----------
    rng : numpy.random.Generator
    garbage : float
        Mean number of random frames mixed into each tick's replies.
    drop, duplicate : float
        Probability that a reply is lost / sent twice.
    """

    def __init__(self, rng, *, garbage: float = 4.0, drop: float = 0.01, duplicate: float = 0.01):
        self.rng = rng
        self.garbage = garbage
        self.drop = drop
        self.duplicate = duplicate
        self.queue: collections.deque[can.Message] = collections.deque()
        self.counts = np.zeros(7)
        self.velocity = np.zeros(7)
        self.fed = 0
        self.garbage_fed = 0
        self.channel_info = "fuzz"
        self._t = 0.0
        super().__init__(channel="fuzz")

    def _frame(self, aid: int, data: bytes) -> can.Message:
        self._t += 1e-6
        self.fed += 1
        return can.Message(arbitration_id=aid, data=data, is_extended_id=False, check=False,
                           timestamp=self._t)

    def _garbage(self) -> can.Message:
        rng = self.rng
        dlc = int(rng.integers(0, 9))
        data = bytearray(rng.integers(0, 256, size=dlc, dtype=np.uint8).tobytes())
        pick = rng.random()
        if pick < 0.35:
            aid = POS_IDS[int(rng.integers(0, 7))]
        elif pick < 0.5:
            aid = SAFETY_REPLY
            if dlc and rng.random() < 0.5:
                data[0] = 0x88
        else:
            aid = int(rng.integers(0, 0x800))
        self.garbage_fed += 1
        return self._frame(aid, bytes(data))

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        rng = self.rng
        aid = msg.arbitration_id
        out = []
        tick = False
        if aid == can_id(0, int(Group.WAM), group=True) and bytes(msg.data) == bytes([codec.PROP_P]):
            tick = True
            self.velocity += rng.normal(0.0, 2.0, 7)
            np.clip(self.velocity, -60.0, 60.0, out=self.velocity)  # counts per tick
            self.counts += self.velocity
            for i, aid_i in enumerate(POS_IDS):
                data = codec.encode_position(codec.wrap_position(int(self.counts[i])))
                out.append(self._frame(aid_i, data))
        elif aid == SAFETY and len(msg.data) == 1 and msg.data[0] == 8:
            out.append(self._frame(SAFETY_REPLY, codec.encode_reply(8, 2)))
        elif aid & GROUP_FLAG and len(msg.data) == 1 and msg.data[0] == 8:  # GET MODE group 4
            out += [self._frame(can_id(i, int(Group.OTHER), group=True), codec.encode_reply(8, 0))
                    for i in ARM]
        for f in out:
            r = rng.random()
            if r < self.drop:
                continue
            self.queue.append(f)
            if r > 1.0 - self.duplicate:
                self.queue.append(self._frame(f.arbitration_id, bytes(f.data)))
        for _ in range(int(rng.poisson(self.garbage)) if tick else 0):
            self.queue.insert(int(rng.integers(0, len(self.queue) + 1)), self._garbage())

    def _recv_internal(self, timeout):
        if self.queue:
            return self.queue.popleft(), False
        return None, False

    def shutdown(self) -> None:
        super().shutdown()


def fuzz_tick(frames: int, seed: int = 0, *, drop: float = 0.01) -> dict:
    """Feed about ``frames`` frames through LowLevelWam.update; return counts.

    ``drop`` is the probability that a reply is lost (a busy machine whose 0.2 ms reply
    window closes early looks the same to the tick: replies missing for several ticks).

    Raises
    ------
    AssertionError
        If a non-WamError escapes a tick, or a count beyond the jump bound is used.
    """
    from wamctl.bus import Dispatcher
    from wamctl.devices.puck import Puck
    from wamctl.devices.safety import SafetyModule
    from wamctl.robot import ArmTransmission, LowLevelWam, default_j2mp

    rng = np.random.default_rng(seed)
    bus = FuzzBus(rng, drop=drop)
    d = Dispatcher(bus, poll=0.01)
    errors: collections.Counter[str] = collections.Counter()
    ticks = 0
    try:
        tr = ArmTransmission(default_j2mp("wam7w"), [4096] * 7, [2700] * 7)
        safety = SafetyModule(Puck(d, SAFETY, role=2, status=2, version=150))
        wam = LowLevelWam(d, [Puck(d, i) for i in ARM], tr, safety=safety, poll_safety=True)
        ig = wam.integrity
        # The jump bound, recomputed here per motor: a count may differ from the motor's last
        # accepted count by what the motor can turn in the time since that acceptance (not
        # since the previous tick: a motor whose replies were lost or rejected for k ticks
        # may have moved k ticks' worth meanwhile), plus the quantisation margin.
        acc = np.zeros(7)
        acc_t = np.zeros(7)
        have = np.zeros(7, dtype=bool)
        t = 0.0
        with d.inline():
            while bus.fed < frames:
                t += 0.002
                try:
                    r = wam.update(timeout=0.0002, now=t)
                except SensorFault as exc:
                    errors[f"SensorFault:{exc.code}"] += 1
                    ig.reset_reference()  # as after a position step: start over
                    have[:] = False
                    continue
                except WamError as exc:  # typed: counted
                    errors[type(exc).__name__] += 1
                    continue
                except Exception as exc:  # noqa: BLE001 - this is what the fuzzer hunts
                    raise AssertionError(f"untyped {type(exc).__name__} from a tick: {exc}") from exc
                ticks += 1
                assert np.isfinite(r.q).all()
                fresh = ~r.missing & ~r.rejected
                step = np.abs(r.counts - acc)
                bound = ig.count_speed * (t - acc_t) + ig.count_margin + 1
                bad = fresh & have & (step > bound)
                if bad.any():
                    i = int(np.flatnonzero(bad)[0])
                    raise AssertionError(
                        f"a jump of {step[i]:.0f} counts on motor {i + 1} reached the reading, "
                        f"{t - acc_t[i]:.3f} s after its last accepted count "
                        f"(bound {bound[i]:.0f})")
                acc[fresh] = r.counts[fresh]
                acc_t[fresh] = t
                have |= fresh
                if r.safety_mode is not None:
                    assert r.safety_mode in (0, 1, 2)
                wam.command_torques(np.zeros(7))
            report = wam.safe_stop(confirm_timeout=0.0005)
    finally:
        d.close()
        bus.shutdown()
    return {
        "frames": bus.fed, "garbage_frames": bus.garbage_fed, "ticks": ticks,
        "typed_errors": dict(errors), "integrity": wam.integrity.as_dict(),
        "stop_sent": bool(report),
    }


def fuzz_decode(n: int, seed: int = 0) -> dict:
    """``n`` random byte strings into every codec decoder; only ProtocolError may escape."""
    rng = np.random.default_rng(seed)
    decoders = [
        ("decode_position", codec.decode_position),
        ("decode_get", codec.decode_get),
        ("decode_set", codec.decode_set),
        ("unpack_torques", codec.unpack_torques),
        ("decode_ft_force", codec.decode_ft_force),
        ("decode_tactile_frame", codec.decode_tactile_frame),
    ]
    raised: collections.Counter[str] = collections.Counter()
    for k in range(n):
        data = rng.integers(0, 256, size=int(rng.integers(0, 9)), dtype=np.uint8).tobytes()
        if k % 7 == 6:
            name, fn = "decode_reply", (lambda b, p=int(rng.integers(-2, 130)): codec.decode_reply(b, p))
        else:
            name, fn = decoders[k % len(decoders)]
        try:
            fn(data)
        except ProtocolError:
            raised[name] += 1
        except Exception as exc:  # noqa: BLE001
            raise AssertionError(f"{name}({data.hex()}) raised {type(exc).__name__}: {exc}") from exc
    return {"decodes": n, "protocol_errors": sum(raised.values())}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=1_000_000)
    p.add_argument("--decodes", type=int, default=1_000_000)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    tick = fuzz_tick(args.frames, args.seed)
    t1 = time.perf_counter()
    dec = fuzz_decode(args.decodes, args.seed)
    t2 = time.perf_counter()
    print(json.dumps({
        "tick": {**tick, "seconds": t1 - t0},
        "decode": {**dec, "seconds": t2 - t1},
        "untyped_errors": {"value": 0, "target": 0, "ok": True},
        "conditions": {"seed": args.seed, "frames": args.frames, "decodes": args.decodes,
                       "python": sys.version.split()[0]},
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main())

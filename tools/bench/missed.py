#!/usr/bin/env python3
"""Missed replies across two processes: where each late reply's time went, and the VM's floor.

Prints one JSON object. A 500 Hz host loop (GET P to group 4, seven replies, two packed torque
frames, the reply deadline ``--reply-fraction`` of the period after the send) runs for
``--seconds`` against

* ``emulator``: ``wamctl sim serve`` in its own process (real time, physics on its own
  thread), over python-can-remote, woken, zeroed and ACTIVE;
* ``floor``: a *reply-only peer* (``--peer``): the same transport (python-can-remote server on
  an in-process wamsim channel) answering GET P with seven fixed position replies, no physics,
  no pucks. What it misses is what this VM and the transport miss by themselves.

The two runs alternate in ``--rounds`` slices so a change of the VM's load hits both alike.

Per missed reply (a position reply not there by the deadline), from three wall-clock stamps
on the same machine (``time.time()``: host send, the emulator's send of the reply — the
wamsim channel stamps it — and the host's receipt in the dispatcher's reader thread):
``to_peer_ms`` (host send → the reply leaves the peer: the request's transport, the peer's
wait for the interpreter, its handling and physics) and ``back_ms`` (reply sent → received:
the reply's transport and the host's reader). A reply that never came counts as ``lost``.

Figures: ``missed_replies_per_1e4`` (emulator, target 0), ``floor_missed_per_1e4``,
``missed_vs_floor_ratio`` (target ≤ 1.2; (ours + 1) / (floor + 1) per 10⁴ so that two zeros
give 1), and ``where`` (per run: how many missed replies were late mostly on the way in /
back, their medians, the host loop's own lateness at those ticks).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

if not os.environ.get("PYTHONPATH"):
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import conditions, target

from wamctl.puck import codec
from wamctl.puck.ids import ARM_IDS, Group, reply_id

KEYS = [(n, Group.MOTOR_POSITION) for n in ARM_IDS]


# --------------------------------------------------------------------------- the floor peer


def run_peer() -> int:
    """The reply-only peer: python-can-remote on a wamsim channel, seven fixed replies per GET P."""
    from can_remote import RemoteServer

    from sim_bus.direct import DirectBus

    channel = f"floor-{os.getpid()}"
    bus = DirectBus(channel)
    get_p = codec.make_get_positions()
    frames = [(reply_id(n, Group.MOTOR_POSITION), codec.encode_position(1000 * n))
              for n in ARM_IDS]

    def handle(msg) -> None:
        if msg.arbitration_id == get_p.arbitration_id and bytes(msg.data) == bytes(get_p.data):
            bus.send_frames(frames)

    bus.set_handler(handle)
    server = RemoteServer("127.0.0.1", 0, interface="wamsim", channel=channel)
    t = threading.Thread(target=server.serve_forever, daemon=True)
    t.start()
    print(json.dumps({"url": f"remote:ws://127.0.0.1:{server.server_address[1]}/"}), flush=True)
    try:
        sys.stdin.read()  # until the parent closes our stdin
    finally:
        server.shutdown()
    return 0


def _spawn(cmd: list[str]) -> tuple[subprocess.Popen, dict]:
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)
    line = proc.stdout.readline()
    if not line:
        proc.kill()
        raise RuntimeError(f"{cmd} did not start")
    return proc, json.loads(line)


def _stop(proc: subprocess.Popen) -> None:
    try:
        proc.stdin.close()
    except Exception:
        pass
    proc.terminate()
    try:
        proc.wait(5)
    except subprocess.TimeoutExpired:
        proc.kill()


# --------------------------------------------------------------------------- the probe


class Probe:
    """The 500 Hz host loop with per-reply stamps (dispatcher reader thread: receipt times)."""

    def __init__(self, url: str):
        from wamctl.bus import Dispatcher, open_bus

        self.bus = open_bus(url)
        self.d = Dispatcher(self.bus)
        self.get_p = codec.make_get_positions()
        self.rx: dict[int, list[tuple[float, float]]] = {}  # reply id -> [(receipt, stamp)]
        self._ids = {reply_id(n, Group.MOTOR_POSITION) for n in ARM_IDS}
        self.d.set_tap(self._tap)

    def _tap(self, t: float, msg, direction: str) -> None:
        if direction == "rx" and msg.arbitration_id in self._ids:
            self.rx.setdefault(msg.arbitration_id, []).append((time.time(), msg.timestamp))

    def bring_up(self) -> None:
        from sim import RawHost  # the sim bench's bring-up (wake, zero, ACTIVE)

        h = RawHost.__new__(RawHost)
        h.bus, h.d, h.get_p, h.prev = self.bus, self.d, self.get_p, None
        h.bring_up()

    def run(self, seconds: float, period: float, reply_fraction: float) -> dict:
        d = self.d
        n = int(seconds / period)
        misses: list[dict] = []
        sends: list[tuple[float, float, float]] = []  # (wall send, lateness, tick)
        missed = 0
        torque_lo = codec.make_packed_torques(Group.LOWER_WAM, [0, 0, 0, 0])
        torque_hi = codec.make_packed_torques(Group.UPPER_WAM, [0, 0, 0])
        deadline = time.monotonic() + period
        for k in range(n):
            now = time.monotonic()
            if deadline > now:
                time.sleep(deadline - now)
            wake = time.monotonic()
            late = wake - deadline
            w = d.expect(KEYS)
            t_send = time.time()
            d.send(self.get_p)
            got = w.wait(max(0.0, reply_fraction * period - late), partial=True)
            for key in KEYS:
                if not got.get(key):
                    missed += 1
                    misses.append({"tick": k, "id": reply_id(*key), "send": t_send,
                                   "late_ms": late * 1e3,
                                   "budget_ms": max(0.0, reply_fraction * period - late) * 1e3})
            d.send(torque_lo)
            d.send(torque_hi)
            sends.append((t_send, late, k))
            deadline += period
            if deadline < time.monotonic() - 10 * period:
                deadline = time.monotonic() + period  # far behind: do not sprint
        time.sleep(0.2)  # let stragglers arrive
        # match each miss with the first reply on its id received after its send
        for m in misses:
            cand = [r for r in self.rx.get(m["id"], []) if r[0] >= m["send"]]
            if cand:
                receipt, stamp = min(cand)
                m["to_peer_ms"] = (stamp - m["send"]) * 1e3
                m["back_ms"] = (receipt - stamp) * 1e3
            else:
                m["lost"] = True
        return {"ticks": n, "missed": missed, "misses": misses}

    def close(self) -> None:
        self.d.close()
        try:
            self.bus.shutdown()
        except Exception:
            pass


def summarize(misses: list[dict]) -> dict:
    import numpy as np

    arrived = [m for m in misses if not m.get("lost")]
    inn = [m for m in arrived if m["to_peer_ms"] >= m["back_ms"]]
    back = [m for m in arrived if m["to_peer_ms"] < m["back_ms"]]

    def med(xs: list[float]) -> float | None:
        return round(float(np.median(xs)), 3) if xs else None

    return {
        "missed": len(misses),
        "lost": len(misses) - len(arrived),
        "mostly_on_the_way_in": len(inn),
        "mostly_on_the_way_back": len(back),
        "median_to_peer_ms": med([m["to_peer_ms"] for m in arrived]),
        "median_back_ms": med([m["back_ms"] for m in arrived]),
        "median_budget_ms": med([m["budget_ms"] for m in misses]),
        "median_host_lateness_ms": med([m["late_ms"] for m in misses]),
        "ticks_with_a_miss": len({m["tick"] for m in misses}),
        # the host itself woke after the reply deadline: no transport could have made it
        "host_woke_after_deadline": sum(1 for m in misses if m["budget_ms"] <= 0.0),
        "examples": [{k: (round(v, 3) if isinstance(v, float) else v)
                      for k, v in m.items() if k != "send"} for m in misses[:5]],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--peer", action="store_true", help="run as the reply-only peer")
    ap.add_argument("--seconds", type=float, default=60.0, help="per target, in total")
    ap.add_argument("--rounds", type=int, default=4, help="alternating slices per target")
    ap.add_argument("--rate", type=float, default=500.0)
    ap.add_argument("--reply-fraction", type=float, default=0.9)
    ap.add_argument("--quick", action="store_true", help="10 s per target")
    args = ap.parse_args(argv)
    if args.peer:
        return run_peer()
    seconds = 10.0 if args.quick else args.seconds
    period = 1.0 / args.rate
    emu_proc, emu = _spawn([sys.executable, "-m", "wamctl", "sim", "serve", "--port", "0",
                            "--json"])
    peer_proc, peer = _spawn([sys.executable, str(Path(__file__).resolve()), "--peer"])
    load0 = os.getloadavg()
    res = {"emulator": {"ticks": 0, "misses": []}, "floor": {"ticks": 0, "misses": []}}
    probes = {}
    try:
        probes["emulator"] = Probe(emu["url"])
        probes["emulator"].bring_up()
        probes["floor"] = Probe(peer["url"])
        for _ in range(args.rounds):
            for name in ("emulator", "floor"):
                r = probes[name].run(seconds / args.rounds, period, args.reply_fraction)
                res[name]["ticks"] += r["ticks"]
                res[name]["misses"] += r["misses"]
    finally:
        for p in probes.values():
            p.close()
        _stop(emu_proc)
        _stop(peer_proc)
    ours = 1e4 * len(res["emulator"]["misses"]) / max(1, res["emulator"]["ticks"])
    floor = 1e4 * len(res["floor"]["misses"]) / max(1, res["floor"]["ticks"])
    ratio = (ours + 1.0) / (floor + 1.0)
    out = {
        "missed_replies_per_1e4": target(ours, 0, unit="per 1e4 ticks"),
        "floor_missed_per_1e4": round(floor, 3),
        "missed_vs_floor_ratio": target(ratio, 1.2, unit="(ours+1)/(floor+1) per 1e4"),
        "where": {k: summarize(v["misses"]) for k, v in res.items()},
        "ticks": {k: v["ticks"] for k, v in res.items()},
        "conditions": conditions(
            seconds_per_target=seconds, rounds=args.rounds, rate_hz=args.rate,
            reply_fraction=args.reply_fraction, loadavg_before=load0,
            transport="python-can-remote (websocket) to a wamsim channel in the peer process",
            host="GET P 0x404 + 2 packed torque frames per tick, dispatcher reader thread",
        ),
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())

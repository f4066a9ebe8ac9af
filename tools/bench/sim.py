#!/usr/bin/env python3
"""Benchmark: the emulator's lockstep speed and its CPU share in real time.

Prints one JSON object.

* ``lockstep_realtime_factor``: simulated seconds per wall second of an in-process lockstep
  SimServer (arm + hand, 500 Hz control, 1 kHz physics) driven by a minimal raw-frame host
  loop that does a full control cycle each tick: GET P to 0x404 through a
  :class:`wamctl.bus.Dispatcher`, the seven replies, two packed torque frames (a joint PD on
  counts, in plain floats). The arm is woken, zeroed and ACTIVE (TORQUE mode) as in normal
  use. Target ≥ 20x. Also reported: across two processes (``wamctl sim serve --lockstep`` over
  python-can-remote), and ``driver_lockstep_factor``, the real driver's loop (connect,
  LoopRunner with a LockstepClock, JointHold + torque limits + the velocity filter).
* ``tick_budget_us`` / ``driver_tick_budget_us``: where a tick's time goes, µs per stage
  (physics, emulator decode/dispatch, firmware, transport, host codec, dispatcher, and for the
  driver its update/command path, estimator, blocks, dynamics), from one instrumented run.
* ``realtime_cpu_share``: CPU time of a real-time ``wamctl sim serve`` process divided by wall
  time, idle and while a host in this process runs a 500 Hz control cycle against it
  (reported, no target; it includes python-can-remote's threads).

The median of ``--repeats`` runs is taken; the VM is noisy (see
``shared/notes/transport_and_timing.md``). ``--quick`` shortens everything.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

if not os.environ.get("PYTHONPATH"):  # PYTHONPATH picks the tree (main's, for a side by side)
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
from _common import conditions, target

from wamctl.bus import Dispatcher, open_bus
from wamctl.models import config as C
from wamctl.puck import codec
from wamctl.puck.ids import ARM_IDS, Group, reply_id

KEYS = [(n, Group.MOTOR_POSITION) for n in ARM_IDS]
HOME = C.J2MP_WAM7W @ np.asarray(C.HOME_WAM7W) * 4096 / (2 * math.pi)
HOME_L = [float(x) for x in HOME]


class RawHost:
    """Wake, zero, activate, then full control cycles, with the codec and a Dispatcher only."""

    def __init__(self, spec: str):
        self.bus = open_bus(spec)
        self.d = Dispatcher(self.bus)
        self.get_p = codec.make_get_positions()
        self.prev = None

    def get(self, node: int, prop: int) -> int:
        r = self.d.request(
            codec.make_get(node, prop),
            [(node, Group.OTHER)],
            timeout=1.0,
            match=lambda m: m.data[0] == 0x80 | prop,
        )
        return codec.decode_reply(r[(node, Group.OTHER)].data, prop)

    def bring_up(self) -> None:
        for n in ARM_IDS:
            self.d.send(codec.make_set(n, 5, 2))
            time.sleep(0.01)
        deadline = time.monotonic() + 3.0
        for n in ARM_IDS:
            while True:
                try:
                    if self.get(n, 5) == 2:
                        break
                except TimeoutError:
                    pass
                if time.monotonic() > deadline:
                    raise RuntimeError(f"puck {n} did not wake")
        self.d.send(codec.make_set(10, 55, 5))  # IFAULT
        for n, c in zip(ARM_IDS, HOME, strict=True):
            self.d.send(codec.make_set(n, 48, math.floor(c)))
        self.d.send(codec.make_set(10, 42, 1))  # ZERO
        # auto-activation follows a few position cycles; in real time on a loaded VM it can
        # take longer than ten back-to-back ticks: keep ticking (paced) for up to 3 s
        deadline = time.monotonic() + 3.0
        for _ in range(10):
            self.tick()
        while self.get(10, 8) != 2:
            if time.monotonic() > deadline:
                raise RuntimeError("the simulated WAM did not become ACTIVE")
            for _ in range(10):
                self.tick()
                time.sleep(0.002)

    def tick(self) -> None:
        # the joint PD on counts in plain floats (7 values: cheaper than numpy, and the
        # bench measures the emulator and the bus path, not the host's arithmetic)
        r = self.d.request(self.get_p, KEYS, timeout=1.0)
        c = [codec.decode_position(r[k].data) for k in KEYS]
        prev = self.prev if self.prev is not None else c
        self.prev = c
        t = []
        for h, x, p in zip(HOME_L, c, prev, strict=True):
            u = 1.0 * (h - x) - 10.0 * (x - p)
            t.append(math.floor(1500.0 if u > 1500.0 else (-1500.0 if u < -1500.0 else u)))
        self.d.send(codec.make_packed_torques(Group.LOWER_WAM, t[:4]))
        self.d.send(codec.make_packed_torques(Group.UPPER_WAM, t[4:]))

    def close(self) -> None:
        self.d.close()
        try:
            self.bus.shutdown()
        except Exception:
            pass


def lockstep_in_process(ticks: int, repeats: int, transport: str = "sim") -> dict:
    """Lockstep speed in one process on ``transport`` ("sim": the wamsim channel, "virtual")."""
    from sim_bus.server import SimServer

    factors = []
    cpu = []
    for r in range(repeats):
        spec = f"{transport}:bench-sim-{os.getpid()}-{r}"
        with SimServer(spec, lockstep=True, seed=r, hand=True) as server:
            host = RawHost(spec)
            try:
                host.bring_up()
                t_sim0 = server.sim_time
                with host.d.inline():  # the host reads the bus itself, as the control loop does
                    t0 = time.perf_counter()
                    c0 = time.thread_time()
                    for _ in range(ticks):
                        host.tick()
                    wall = time.perf_counter() - t0
                    c = time.thread_time() - c0
                factors.append((server.sim_time - t_sim0) / wall)
                cpu.append((server.sim_time - t_sim0) / c)
            finally:
                host.close()
    return {
        "median": float(np.median(factors)),
        "runs": [round(f, 2) for f in factors],
        "cpu_median": float(np.median(cpu)),
    }


def lockstep_ceiling(ticks: int, repeats: int) -> dict:
    """What bounds the lockstep factor: the physics alone and the host alone, side by side.

    * physics alone: the emulator's MuJoCo model, from the state of an activated arm holding
      its pose, stepped two 1 ms steps per 2 ms tick (one ``mj_step(m, d, 2)`` call, as the
      server's lockstep advance makes it), with no bus, no firmware and no Python per step;
    * host alone: the same :class:`RawHost` tick (GET P, seven replies through the
      Dispatcher, two packed torque frames) against a *reply-only peer* on a ``wamsim``
      channel: a handler that answers GET P to group 4 with seven pre-encoded position frames
      and ignores everything else (no physics, no firmware, no decoding);
    * ``ceiling``: ``1 / (1/physics + 1/host)``, the factor with an emulator whose Python
      costs nothing -- the most the lockstep factor can reach with this model, this driver
      code and this machine (the two run serially in one thread, as in lockstep).

    Each run measures the two back to back; the medians are returned, in wall time and in
    the thread's CPU time (``*_cpu_factor``: less sensitive to a loaded VM; compare with
    ``lockstep_cpu_factor``).
    """
    import mujoco

    from sim_bus.direct import DirectBus
    from sim_bus.server import SimServer

    spec = f"sim:bench-ceiling-{os.getpid()}"
    with SimServer(spec, lockstep=True, seed=0, hand=True) as server:
        host = RawHost(spec)
        try:
            host.bring_up()
            with host.d.inline():
                for _ in range(200):
                    host.tick()
            m, d = server.world.model, server.world.data
            state = mujoco.MjData(m)
            mujoco.mj_copyData(state, m, d)
        finally:
            host.close()

    replies = [
        (reply_id(n, Group.MOTOR_POSITION), codec.encode_position(codec.wrap_position(int(c))))
        for n, c in zip(ARM_IDS, HOME, strict=True)
    ]
    physics, hosts, physics_cpu, hosts_cpu = [], [], [], []
    for r in range(repeats):
        d2 = mujoco.MjData(m)
        mujoco.mj_copyData(d2, m, state)
        t0, c0 = time.perf_counter(), time.thread_time()
        for _ in range(ticks):
            mujoco.mj_step(m, d2, 2)
        physics.append(ticks * 0.002 / (time.perf_counter() - t0))
        physics_cpu.append(ticks * 0.002 / (time.thread_time() - c0))

        channel = f"bench-replyonly-{os.getpid()}-{r}"
        peer = DirectBus(channel)
        get_p = bytes(codec.make_get_positions().data)
        group_wam = codec.make_get_positions().arbitration_id

        def answer(msg, peer=peer, get_p=get_p, group_wam=group_wam):
            if msg.arbitration_id == group_wam and bytes(msg.data) == get_p:
                peer.send_frames(replies)

        peer.set_handler(answer)
        host = RawHost(f"sim:{channel}")
        try:
            with host.d.inline():
                for _ in range(50):
                    host.tick()
                t0, c0 = time.perf_counter(), time.thread_time()
                for _ in range(ticks):
                    host.tick()
                hosts.append(ticks * 0.002 / (time.perf_counter() - t0))
                hosts_cpu.append(ticks * 0.002 / (time.thread_time() - c0))
        finally:
            host.close()
            peer.shutdown()
    p, h = float(np.median(physics)), float(np.median(hosts))
    pc, hc = float(np.median(physics_cpu)), float(np.median(hosts_cpu))
    return {
        "physics_only_factor": round(p, 2),
        "host_only_factor": round(h, 2),
        "ceiling_factor": round(1.0 / (1.0 / p + 1.0 / h), 2),
        "physics_only_cpu_factor": round(pc, 2),
        "host_only_cpu_factor": round(hc, 2),
        "ceiling_cpu_factor": round(1.0 / (1.0 / pc + 1.0 / hc), 2),
        "physics_runs": [round(x, 2) for x in physics],
        "host_runs": [round(x, 2) for x in hosts],
    }


def lockstep_budget(ticks: int) -> dict:
    """µs per tick by stage for the raw host (one instrumented run, see _tick_budget)."""
    from _tick_budget import Budget, emulator_stages, host_stages

    from sim_bus.server import SimServer

    spec = f"sim:bench-budget-{os.getpid()}"
    with SimServer(spec, lockstep=True, seed=0, hand=True):
        host = RawHost(spec)
        try:
            host.bring_up()
            with host.d.inline(), Budget({**emulator_stages(), **host_stages()}) as b:
                t0 = time.perf_counter()
                for _ in range(ticks):
                    host.tick()
                wall = time.perf_counter() - t0
        finally:
            host.close()
    out = b.per_tick_us(wall, ticks)
    out["host_control"] = out.pop("other")
    return out


def driver_lockstep(ticks: int, budget: bool = False) -> dict:
    """The real driver in lockstep: connect, JointHold + torque limits + the arm estimator.

    ``wamctl.control.LoopRunner`` with a ``LockstepClock`` on the ``sim:`` channel, arm + hand
    (as the experiments run). Returns the factor, or with ``budget`` the µs per tick by stage.
    """
    from _tick_budget import Budget, driver_stages, emulator_stages, host_stages

    from sim_bus.server import SimServer
    from wamctl.control import JointHold, LockstepClock, LoopRunner
    from wamctl.control.apps import arm_estimator, arm_torque_limits
    from wamctl.dynamics import WamDynamics
    from wamctl.robot import connect

    dyn = WamDynamics()
    spec = f"sim:bench-driver-{os.getpid()}-{int(budget)}"
    with SimServer(spec, lockstep=True, seed=0, hand=True) as server:
        bus = open_bus(spec)
        d = Dispatcher(bus)
        try:
            robot = connect(d, wake_settle=0.05, ft=False)
            robot.activate(5.0)
            wam = robot.wam
            goal = np.asarray(C.HOME_WAM7W) + 0.05
            runner = LoopRunner(wam, [JointHold(dyn, q_goal=goal), arm_torque_limits(wam)],
                                LockstepClock(), estimator=arm_estimator(wam, 0.002))
            stages = {**emulator_stages(), **host_stages(), **driver_stages()} if budget else {}
            with Budget(stages) as b:
                t_sim0 = server.sim_time
                t0 = time.perf_counter()
                runner.run(ticks=ticks, timeout=600)
                wall = time.perf_counter() - t0
            factor = (server.sim_time - t_sim0) / wall
        finally:
            d.close()
            bus.shutdown()
    if budget:
        out = b.per_tick_us(wall, ticks)
        out["loop_other"] = out.pop("other")
        return out
    return {"factor": factor}


def _spawn(*args: str) -> tuple[subprocess.Popen, dict]:
    cmd = [sys.executable, "-m", "wamctl", "sim", "serve", "--port", "0", "--json", *args]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    line = proc.stdout.readline()
    if not line:
        proc.kill()
        raise RuntimeError("wamctl sim serve did not start")
    return proc, json.loads(line)


def _cpu_seconds(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def lockstep_two_processes(ticks: int) -> float:
    proc, info = _spawn("--lockstep")
    try:
        host = RawHost(info["url"])
        try:
            host.bring_up()
            t0 = time.perf_counter()
            for _ in range(ticks):
                host.tick()
            wall = time.perf_counter() - t0
        finally:
            host.close()
        return ticks * 0.002 / wall
    finally:
        proc.terminate()
        proc.wait(5)


def realtime_cpu(seconds: float) -> dict:
    proc, info = _spawn()
    try:
        time.sleep(1.0)  # let imports and the first steps settle
        c0, t0 = _cpu_seconds(proc.pid), time.perf_counter()
        time.sleep(seconds)
        idle = (_cpu_seconds(proc.pid) - c0) / (time.perf_counter() - t0)
        host = RawHost(info["url"])
        try:
            host.bring_up()
            period = 0.002
            n = int(seconds / period)
            late = 0
            c0, t0 = _cpu_seconds(proc.pid), time.perf_counter()
            deadline = time.perf_counter()
            for _ in range(n):
                host.tick()
                deadline += period
                wait = deadline - time.perf_counter()
                if wait > 0:
                    time.sleep(wait)
                else:
                    late += 1
            serving = (_cpu_seconds(proc.pid) - c0) / (time.perf_counter() - t0)
        finally:
            host.close()
        return {
            "idle": round(idle, 4),
            "serving_500hz": round(serving, 4),
            "late_ticks": late,
            "ticks": n,
        }
    finally:
        proc.terminate()
        proc.wait(5)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short runs")
    parser.add_argument(
        "--ticks", type=int, default=None, help="lockstep ticks per run (default 2500, quick 500)"
    )
    parser.add_argument(
        "--repeats", type=int, default=None, help="lockstep runs (default 3, quick 1)"
    )
    args = parser.parse_args(argv)
    ticks = args.ticks or (500 if args.quick else 2500)
    repeats = args.repeats or (1 if args.quick else 3)
    seconds = 1.0 if args.quick else 3.0

    inproc = lockstep_in_process(ticks, repeats, "sim")
    inproc_virtual = lockstep_in_process(ticks, repeats, "virtual")
    budget = lockstep_budget(ticks)
    driver = driver_lockstep(ticks)
    driver_budget = driver_lockstep(ticks, budget=True)
    two = lockstep_two_processes(ticks)
    cpu = realtime_cpu(seconds)
    ceiling = lockstep_ceiling(ticks, repeats)
    f = inproc["median"]
    out = {
        "lockstep_realtime_factor": target(f, 20, higher_is_better=True, unit="sim s / wall s"),
        "lockstep_runs": inproc["runs"],
        "lockstep_cpu_factor": round(inproc["cpu_median"], 2),
        "lockstep_us_per_tick": round(0.002 / f * 1e6, 1),
        "tick_budget_us": budget,
        "lockstep_ceiling": ceiling,
        "lockstep_vs_ceiling_ratio": round(f / ceiling["ceiling_factor"], 3),
        "lockstep_cpu_vs_ceiling_cpu_ratio": round(
            inproc["cpu_median"] / ceiling["ceiling_cpu_factor"], 3),
        "ceiling_above_target": ceiling["ceiling_factor"] >= 20,
        "lockstep_virtual_bus_factor": round(inproc_virtual["median"], 2),
        "lockstep_virtual_bus_runs": inproc_virtual["runs"],
        "driver_lockstep_factor": round(driver["factor"], 2),
        "driver_tick_budget_us": driver_budget,
        "lockstep_two_process_factor": round(two, 2),
        "realtime_cpu_share": cpu,
        "conditions": conditions(
            ticks=ticks,
            repeats=repeats,
            control_period=0.002,
            physics_dt=0.001,
            hand=True,
            host="raw frames, Dispatcher (inline reader): GET P 0x404, 7 replies, 2 packed "
            "torque frames per tick, a joint PD on counts in plain floats",
            driver="wamctl.robot.connect + LoopRunner(LockstepClock): JointHold + torque "
            "limits + the arm's velocity filter",
            budget="µs per tick by stage, exclusive, from one instrumented run (the wrappers "
            "add ~1 µs per call); total is that run's; the factor comes from the timed runs",
            cpu_factor="simulated s per CPU s of the thread: less sensitive to a loaded VM",
            transport="target on the in-process wamsim channel (sim:NAME, the default of --sim); "
            "python-can virtual reported beside it",
            realtime_window_s=seconds,
            quick=args.quick,
        ),
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())

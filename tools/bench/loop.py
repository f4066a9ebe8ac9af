"""Benchmark: the 500 Hz control loop in real time against ``wamctl sim serve`` in its own process.

Prints ONE JSON object. The control loop runs gravity compensation over python-can-remote
(``remote:ws://127.0.0.1:PORT/``) against the emulator in a separate process (real time, its
physics on its own paced thread). Next to it, in the same run and under the same load (the
emulator process stays up and steps its physics throughout), a *bare* loop runs the same
:class:`~wamctl.control.LoopRunner` and :class:`~wamctl.control.RealTimeClock` (same
sleeping strategy) with a robot io that does nothing. The bare loop is measured half before
and half after the control loop, so slow drifts of the VM's steal time hit both alike.

Figures (targets from the issue):

* ``p99_lateness_ratio``: control p99 lateness / bare p99 lateness, target ≤ 1.2;
* ``missed_replies_per_1e4``: missing position replies per 10⁴ ticks, target 0;
* ``cpu_us_per_tick``: process CPU (control thread + bus reader thread + spin) per tick,
  next to the bare loop's (the spin alone) and the control thread's share;
* ``max_joint_drift_rad``: max over joints of |q_end − q_start| of the floating arm, target
  ≤ 0.02 rad (issue 12: the wrist must not turn about the tool point, which the tool drift
  would hide);
* ``stretch_1khz``: the same at 1 kHz (shorter run), reported, not a target;
* ``recording_p99_lateness_ratio``: a second 500 Hz run with the teach-mode recorder on
  (:class:`wamctl.record.RecordingWriter` fed every tick from ``on_tick`` and every CAN frame
  through ``Dispatcher.set_tap``), its control p99 lateness / its own bare p99, target ≤ 1.2;
* ``recording_dropped_samples``: records the recorder dropped in that run (all kinds),
  target 0. ``recording`` holds the details (samples, frames, bytes, writer-process CPU),
  and ``recording.bare_loop_with_recorder``: the bare loop feeding the recorder a tick and
  twelve frames per tick against the bare loop alone (the recorder's own effect, without the
  simulator's and the transport's noise; informational).

Lateness is wake-up time minus deadline (hybrid sleep + spin; see
``shared/notes/transport_and_timing.md``). This VM's host steals CPU: trust the ratio, not
the absolute tails.

Usage::

    python tools/bench/loop.py [--seconds 60] [--quick] [--no-1khz] [--no-record]
                               [--no-sched-fifo] [--cpu N]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import subprocess
import sys
import time
from typing import Any

import numpy as np


class NullIO:
    """A robot io that does no work: the bare loop's stand-in for LowLevelWam."""

    class _Reading:
        def __init__(self, n: int) -> None:
            self.q = np.zeros(n)
            self.dq = np.zeros(n)
            self.n_missing = 0
            self.safety_mode = None

    def __init__(self, n: int = 7) -> None:
        self.n_dof = n
        self._r = self._Reading(n)

    def update(self, timeout: float) -> Any:
        return self._r

    def command_torques(self, jt: np.ndarray) -> None:
        pass

    def safe_stop(self) -> bool:
        return True


def start_sim(seed: int, sched_fifo: bool = False) -> tuple[subprocess.Popen, dict]:
    cmd = [sys.executable, "-m", "wamctl", "sim", "serve", "--port", "0", "--json", "--seed", str(seed)]
    if sched_fifo:  # the emulator stands in for hardware, which a loaded host does not stall
        cmd.append("--sched-fifo")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    line = proc.stdout.readline()
    if not line:
        err = proc.stderr.read() if proc.stderr else ""
        proc.kill()
        raise RuntimeError(f"wamctl sim serve did not start: {err[-2000:]}")
    return proc, json.loads(line)


def stop_sim(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


def make_clock(args: argparse.Namespace):
    from wamctl.control import RealTimeClock

    return RealTimeClock(spin=args.spin_us * 1e-6, sched_fifo=not args.no_sched_fifo, cpu=args.cpu)


def bare_run(args: argparse.Namespace, period: float, seconds: float,
             on_tick: Any = None) -> dict[str, Any]:
    from wamctl.control import LoopRunner, Watchdog

    runner = LoopRunner(NullIO(), [], make_clock(args), period=period,
                        watchdog=Watchdog(max_missed=10**9, max_late=10**9), on_stop="none",
                        stats_capacity=int(seconds / period) + 16, on_tick=on_tick)
    c0 = time.process_time()
    s = runner.run(seconds=seconds, timeout=seconds + 30)
    s["process_cpu_s"] = time.process_time() - c0
    s["lateness_raw"] = runner.stats.lateness[runner.stats.window()].copy()
    return s


def _proc_cpu_s(pid: int) -> float | None:
    """utime + stime of a process (s) from /proc, None if unavailable."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(") ", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


class _Recorder:
    """The recording run's hooks: every tick and (via the dispatcher tap) every CAN frame.

    The tool pose is not computed here (forward kinematics is the teach session's cost, not
    the recorder's): the same fixed pose is recorded every tick.
    """

    def __init__(self, path: str, period: float, capacity: int) -> None:
        from wamctl.record import RecordingWriter

        self.writer = RecordingWriter(path, {"bench": "tools/bench/loop.py", "period_s": period})
        self.position = np.zeros(3)
        self.quaternion = np.array([0.0, 0.0, 0.0, 1.0])
        self.cpu0 = _proc_cpu_s(self.writer.writer_pid)
        # cost of each recorder call (ns, with the perf_counter_ns pair around it)
        self.tick_ns = np.zeros(capacity, dtype=np.int64)
        self.tap_ns = np.zeros(16 * capacity, dtype=np.int64)
        self.n_tick = 0
        self.n_tap = 0

    def on_tick(self, st: Any) -> None:
        a = time.perf_counter_ns()
        self.writer.tick(st.t, st.q, st.dq, st.command, self.position, self.quaternion)
        if self.n_tick < self.tick_ns.size:
            self.tick_ns[self.n_tick] = time.perf_counter_ns() - a
            self.n_tick += 1

    def tap(self, t: float, msg: Any, direction: str) -> None:
        a = time.perf_counter_ns()
        self.writer.can_tap(t, msg, direction)
        if self.n_tap < self.tap_ns.size:
            self.tap_ns[self.n_tap] = time.perf_counter_ns() - a
            self.n_tap += 1

    @staticmethod
    def _us(a: np.ndarray) -> dict[str, float] | None:
        if a.size == 0:
            return None
        return {"p50": float(np.percentile(a, 50)) / 1e3, "p99": float(np.percentile(a, 99)) / 1e3,
                "max": float(a.max()) / 1e3, "n": int(a.size)}

    def close(self, wall_s: float) -> dict[str, Any]:
        w = self.writer
        cpu1 = _proc_cpu_s(w.writer_pid)
        summary = w.close()
        try:
            from wamctl.record import recording_info

            info = recording_info(summary["path"])
            frames = info["topics"].get("/can/frames", {}).get("count", 0)
        except Exception as exc:  # report, never hide the loop figures
            frames, summary["read_error"] = None, f"{type(exc).__name__}: {exc}"
        cpu = None if self.cpu0 is None or cpu1 is None else cpu1 - self.cpu0
        return {**summary, "can_frames": frames,
                "tick_call_us": self._us(self.tick_ns[: self.n_tick]),
                "can_tap_call_us": self._us(self.tap_ns[: self.n_tap]),
                "writer_cpu_s": cpu,
                "writer_cpu_percent": None if cpu is None else 100.0 * cpu / max(wall_s, 1e-9)}


def recorder_bare_run(args: argparse.Namespace, period: float, seconds: float,
                      path: str) -> dict[str, Any]:
    """The recorder alone, without the simulator's noise: bare/4 + bare-with-recorder/2 + bare/4.

    The bare loop's ``on_tick`` feeds the recorder one tick and twelve CAN frames (through
    ``can_tap``, as the dispatcher would) per tick. Returns the two lateness summaries.
    """
    import can

    rec = _Recorder(path, period, int(seconds / period) + 64)
    msgs = [can.Message(arbitration_id=0x403 + 0x20 * j, data=bytes(range(6)),
                        is_extended_id=False) for j in range(12)]

    def on_tick(st: Any) -> None:
        rec.on_tick(st)
        t = time.monotonic()
        for m in msgs:
            rec.tap(t, m, "rx")

    b1 = bare_run(args, period, seconds / 4)
    w0 = time.monotonic()
    r = bare_run(args, period, seconds / 2, on_tick=on_tick)
    wall = time.monotonic() - w0
    b2 = bare_run(args, period, seconds / 4)
    writer = rec.close(wall)
    lat_b = np.concatenate([b1.pop("lateness_raw"), b2.pop("lateness_raw")]) * 1e6
    lat_r = r.pop("lateness_raw") * 1e6
    p99_b, p99_r = float(np.percentile(lat_b, 99)), float(np.percentile(lat_r, 99))
    return {
        "p99_lateness_ratio": p99_r / max(p99_b, 1e-3),
        "p99_lateness_us": {"with_recorder": p99_r, "bare": p99_b},
        "p50_lateness_us": {"with_recorder": float(np.percentile(lat_r, 50)),
                            "bare": float(np.percentile(lat_b, 50))},
        "cpu_us_per_tick": {"with_recorder": r["process_cpu_s"] / max(1, r["ticks"]) * 1e6,
                            "bare": (b1["process_cpu_s"] + b2["process_cpu_s"])
                            / max(1, b1["ticks"] + b2["ticks"]) * 1e6},
        "ticks": r["ticks"],
        "writer": {k: writer.get(k) for k in (
            "samples", "dropped_total", "max_backlog_blocks", "writer_cpu_percent",
            "tick_call_us", "can_tap_call_us", "error")},
    }


def control_run(args: argparse.Namespace, period: float, seconds: float, seed: int,
                record: str | None = None) -> tuple[dict, dict]:
    """Start the emulator process, connect, bare/2 + gravity comp + bare/2. Returns (control, bare).

    With ``record`` (a file path), the gravity-comp part is recorded (``res["recording"]``).
    """
    from wamctl.bus import Dispatcher, open_bus
    from wamctl.control import Watchdog
    from wamctl.control.apps import run_gravity_compensation
    from wamctl.dynamics import WamDynamics
    from wamctl.errors import WamError
    from wamctl.robot import connect

    proc, info = start_sim(seed, sched_fifo=not args.no_sched_fifo)
    try:
        bus = open_bus(info["url"])
        d = Dispatcher(bus)
        try:
            robot = connect(d, wake_settle=0.1, ft=False)
            dyn = WamDynamics()
            bare1 = bare_run(args, period, seconds / 2)
            recorder = _Recorder(record, period, int((seconds + 12) / period)) if record else None
            if recorder is not None:
                d.set_tap(recorder.tap)
            c0 = time.process_time()
            w0 = time.monotonic()
            try:
                res = run_gravity_compensation(
                    robot.wam, seconds=seconds, clock=make_clock(args), dynamics=dyn, period=period,
                    # the watchdog stays on (default 5 missed in a row); lateness is measured,
                    # not policed, so that the bare and the control loop are compared alike
                    watchdog=Watchdog(max_missed=args.max_missed, max_late=10**6),
                    activate_timeout=10.0, stats_capacity=int((seconds + 12) / period),
                    reply_fraction=args.reply_fraction,
                    on_tick=None if recorder is None else recorder.on_tick,
                )
                res["error"] = None
            except WamError as exc:
                res = dict(getattr(exc, "summary", {}))
                res["error"] = f"{type(exc).__name__}: {exc}"
            res["process_cpu_s"] = time.process_time() - c0
            if recorder is not None:
                d.set_tap(None)
                res["recording"] = recorder.close(time.monotonic() - w0)
            bare2 = bare_run(args, period, seconds / 2)
        finally:
            d.close()
            bus.shutdown()
    finally:
        stop_sim(proc)
    lat = np.concatenate([bare1.pop("lateness_raw"), bare2.pop("lateness_raw")]) * 1e6
    bare = {
        "ticks": bare1["ticks"] + bare2["ticks"],
        "late_ticks": bare1["late_ticks"] + bare2["late_ticks"],
        "skipped_deadlines": bare1["skipped_deadlines"] + bare2["skipped_deadlines"],
        "lateness_us": {
            "p50": float(np.percentile(lat, 50)), "p90": float(np.percentile(lat, 90)),
            "p99": float(np.percentile(lat, 99)), "p999": float(np.percentile(lat, 99.9)),
            "max": float(lat.max()),
        },
        "cpu_us_per_tick": (bare1["process_cpu_s"] + bare2["process_cpu_s"])
        / max(1, bare1["ticks"] + bare2["ticks"]) * 1e6,
        "p99_first_half_us": bare1["lateness_us"]["p99"],
        "p99_second_half_us": bare2["lateness_us"]["p99"],
        "clock": bare1["clock"],
    }
    return res, bare


def figures(res: dict, bare: dict, period: float) -> dict[str, Any]:
    ticks = max(1, res.get("ticks", 0))
    lat = res.get("lateness_us") or {"p99": float("nan")}
    ratio = lat["p99"] / max(bare["lateness_us"]["p99"], 1e-3)
    missed = res.get("missed_replies", 0) / ticks * 1e4
    failed = res.get("error") is not None
    return {
        "p99_lateness_ratio": {"value": ratio, "target": 1.2, "ok": bool(ratio <= 1.2 and not failed)},
        "missed_replies_per_1e4": {"value": missed, "target": 0,
                                   "ok": bool(res.get("missed_replies", 0) == 0 and not failed)},
        "max_joint_drift_rad": {"value": res.get("max_joint_drift_rad"), "target": 0.02,
                                "ok": bool(not failed and res.get("max_joint_drift_rad", 1) <= 0.02)},
        "completed": {"value": not failed, "error": res.get("error")},
        "p99_lateness_us": {"control": lat["p99"], "bare": bare["lateness_us"]["p99"],
                            "excess": lat["p99"] - bare["lateness_us"]["p99"]},
        "cpu_us_per_tick": {"value": res["process_cpu_s"] / ticks * 1e6,
                            "bare_loop": bare["cpu_us_per_tick"],
                            "control_thread": res.get("cpu_us_per_tick")},
        "control": {"period_s": period, **{k: res.get(k) for k in (
            "ticks", "active_seconds", "late_ticks", "missed_replies", "missed_reply_ticks",
            "skipped_deadlines", "lateness_us", "work_us", "period_measured_s", "rate_hz",
            "tool_drift_m", "max_joint_drift_rad")}},
        "bare": {k: v for k, v in bare.items() if k != "clock"},
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds", type=float, default=60.0, help="control-loop seconds at 500 Hz (default 60)")
    p.add_argument("--quick", action="store_true", help="10 s instead")
    p.add_argument("--no-1khz", action="store_true", help="skip the 1 kHz stretch run")
    p.add_argument("--no-record", action="store_true",
                   help="skip the 500 Hz run with the MCAP recorder on")
    p.add_argument("--no-sched-fifo", action="store_true", help="do not ask for SCHED_FIFO")
    p.add_argument("--cpu", type=int, default=None, help="pin the control thread to this CPU")
    p.add_argument("--spin-us", type=float, default=350.0, help="spin margin before each deadline (µs)")
    p.add_argument("--reply-fraction", type=float, default=0.9,
                   help="replies must arrive within this fraction of the period (default 0.9: the "
                        "python-can-remote round trip to another process has a p99 of 2-5 ms here)")
    p.add_argument("--max-missed", type=int, default=5,
                   help="watchdog: missed-reply ticks in a row that stop the run (default 5)")
    args = p.parse_args(argv)
    seconds = 10.0 if args.quick else float(args.seconds)

    import can
    import mujoco
    import pinocchio

    import wamctl

    t0 = time.time()
    res, bare = control_run(args, 0.002, seconds, seed=0)
    out: dict[str, Any] = figures(res, bare, 0.002)
    if not args.no_record:
        import tempfile

        with tempfile.TemporaryDirectory(prefix="wamctl-bench-rec-") as tmp:
            rr, rb = control_run(args, 0.002, seconds, seed=0,
                                 record=os.path.join(tmp, "bench.mcap"))
            alone = recorder_bare_run(args, 0.002, seconds, os.path.join(tmp, "bare.mcap"))
        fr = figures(rr, rb, 0.002)
        rec = rr.get("recording") or {}
        ratio = fr["p99_lateness_ratio"]["value"]
        dropped = int((rec.get("dropped") or {}).get("total", -1)) if rec else -1
        failed = rr.get("error") is not None or bool(rec.get("error")) or not rec
        out["recording_p99_lateness_ratio"] = {
            "value": ratio, "target": 1.2, "ok": bool(ratio <= 1.2 and not failed)}
        out["recording_dropped_samples"] = {
            "value": dropped, "target": 0, "ok": bool(dropped == 0 and not failed)}
        out["recording"] = {
            "completed": fr["completed"],
            "missed_replies_per_1e4": fr["missed_replies_per_1e4"],
            "p99_lateness_us": fr["p99_lateness_us"],
            "cpu_us_per_tick": fr["cpu_us_per_tick"],
            "writer": {k: rec.get(k) for k in (
                "samples", "can_frames", "messages", "bytes", "duration_s", "dropped", "state",
                "max_backlog_blocks", "ring_blocks",
                "error", "writer_cpu_s", "writer_cpu_percent", "tick_call_us",
                "can_tap_call_us")},
            # the recorder in the bare loop (no simulator, no transport): its own cost
            "bare_loop_with_recorder": alone,
            # the same run's control p99 over the plain run's (both noisy; informational)
            "p99_vs_plain_control": fr["p99_lateness_us"]["control"]
            / max(out["p99_lateness_us"]["control"], 1e-3),
            "control": fr["control"],
            "bare": fr["bare"],
        }
    if not args.no_1khz:
        try:
            r1, b1 = control_run(args, 0.001, max(5.0, seconds / 3), seed=1)
            f1 = figures(r1, b1, 0.001)
            out["stretch_1khz"] = {
                "p99_lateness_ratio": f1["p99_lateness_ratio"],
                "missed_replies_per_1e4": f1["missed_replies_per_1e4"],
                "cpu_us_per_tick": f1["cpu_us_per_tick"],
                "control": f1["control"],
                "bare": f1["bare"],
            }
        except Exception as exc:  # a stretch goal: report the failure, keep the 500 Hz figures
            out["stretch_1khz"] = {"error": f"{type(exc).__name__}: {exc}"}
    clock = res.get("clock", {})
    try:
        load = os.getloadavg()
    except OSError:  # pragma: no cover
        load = None
    out["conditions"] = {
        "machine": platform.machine(),
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "versions": {"wamctl": wamctl.__version__, "python-can": can.__version__,
                     "mujoco": mujoco.__version__, "pinocchio": pinocchio.__version__,
                     "numpy": np.__version__},
        "transport": "python-can-remote over 127.0.0.1, emulator in its own process (real time)",
        "controller": "gravity compensation (Pinocchio) + tool drift probe + torque limits, "
                      "steady-state Kalman velocity filter",
        "period_s": 0.002,
        "seconds": seconds,
        "bare_loop": "same LoopRunner + RealTimeClock, robot io without work, half before and half after",
        "sched_fifo_requested": not args.no_sched_fifo,  # control thread and emulator process
        "sched_fifo_granted": bool(clock.get("sched_fifo", False)),
        "cpu_pinned": clock.get("cpu"),
        "timer_slack_ns": clock.get("timer_slack_ns"),
        "gc_frozen": bool(clock.get("gc_frozen", False)),
        "spin_us": args.spin_us,
        "recording_run": "off" if args.no_record else (
            "RecordingWriter (writer process, shared-memory ring, flush every 50 ms) fed by "
            "on_tick and Dispatcher.set_tap; fixed tool pose (no FK); own bare loop"),
        "watchdog_max_missed": args.max_missed,
        "reply_fraction": args.reply_fraction,
        "loadavg": load,
        "wall_s": time.time() - t0,
    }
    json.dump(out, sys.stdout)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

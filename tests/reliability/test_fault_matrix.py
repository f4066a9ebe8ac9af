"""The fault matrix: each fault injected into a lockstep run at a known tick; each row asserts
the tick it is detected at, the typed error, and that every arm puck ends IDLE with zero
torque (and the safety module IDLE or ESTOP).

| fault                    | detected                          | error                  |
| ------------------------ | --------------------------------- | ---------------------- |
| all replies dropped      | 5th tick after (watchdog)         | WatchdogError          |
| delayed replies 0.5-3.5ms| never used late; watchdog         | WatchdogError          |
| silent puck              | 5th tick after                    | WatchdogError          |
| stuck encoder under push | stuck_ticks after the push        | SensorFault("stuck")   |
| garbage, every DLC       | counted; 3 jumps in a row → stop  | SensorFault("jump")    |
| bus-off                  | next tick                         | BusOffError            |
| error-passive/warning    | seen within 1 tick, run goes on   | none                   |
| safety GRPA/TL2 wrong    | at connect                        | repaired / Config.Err. |
| control thread dies      | the tick it dies                  | the block's error      |
"""

from __future__ import annotations

import time

import can
import numpy as np
import pytest

from wamctl.bus import BusEventKind, Dispatcher, open_bus
from wamctl.control import GravityCompensation, LockstepClock, LoopRunner, Watchdog
from wamctl.control.apps import arm_estimator, arm_torque_limits
from wamctl.errors import BusOffError, ConfigurationError, SafetyFault, SensorFault, WatchdogError
from wamctl.puck import codec
from wamctl.puck.ids import Group, can_id
from wamctl.puck.properties import MotorMode, SafetyMode
from wamctl.robot import connect

pytestmark = pytest.mark.timeout(180)

AT = 100  # the tick every fault is injected at


# --------------------------------------------------------------------------- helpers


class Push:
    """Adds ``tau`` [N·m] from tick ``at`` on (a person or a controller pushing)."""

    def __init__(self, tau, at: int) -> None:
        self.tau = np.asarray(tau, dtype=float)
        self.at = at

    def update(self, state):
        return state.command + self.tau if state.tick >= self.at else state.command


class Die:
    """Raises on tick ``at`` (a bug in a block kills the control thread)."""

    def __init__(self, at: int) -> None:
        self.at = at

    def update(self, state):
        if state.tick == self.at:
            raise RuntimeError("block crashed")
        return state.command


def make_runner(wam, dyn, *extra, reply_timeout=0.02, watchdog=None, on_tick=None, limits=True):
    return LoopRunner(
        wam, [GravityCompensation(dyn), *extra, *([arm_torque_limits(wam)] if limits else [])],
        LockstepClock(reply_timeout=reply_timeout), estimator=arm_estimator(wam, 0.002),
        watchdog=watchdog or Watchdog(max_missed=5), on_tick=on_tick,
    )


def at_tick(server, tick, action):
    """An on_tick hook that runs ``action()`` once, after tick ``tick``."""
    def hook(st):
        if st.tick == tick:
            action()
    return hook


def assert_arm_safe(server):
    """Every arm puck IDLE (or unpowered) with zero torque; the safety module not ACTIVE."""
    with server.lock:
        modes = server.arm_modes()
        tau = list(server.arm_plant.tau)
        safety = int(server.safety.values["MODE"])
    assert all(m == MotorMode.IDLE for m in modes), modes
    assert tau == [0.0] * 7, tau
    assert safety in (SafetyMode.IDLE, SafetyMode.ESTOP)


def record_replies(server):
    """Ground truth: the data of every position reply each arm puck produced, in order."""
    truth = {p.id: [] for p in server.arm_pucks}
    for p in server.arm_pucks:
        original = p.position_frame

        def wrapped(_orig=original, _pid=p.id):
            frame = _orig()
            truth[_pid].append(frame[1])
            return frame

        p.position_frame = wrapped
    return truth


# --------------------------------------------------------------------------- rows


def test_drop_all_replies_watchdog_after_five_ticks(robot_on, dyn):
    server, robot = robot_on(seed=11)
    runner = make_runner(robot.wam, dyn,
                         on_tick=at_tick(server, AT, lambda: setattr(server.faults, "drop_rate", 1.0)))
    with pytest.raises(WatchdogError, match="missing position replies"):
        runner.run(seconds=5.0, timeout=120)
    assert runner.state.tick == AT + 5  # ticks AT..AT+4 missing: the 5th raises
    assert runner.stopped_safely
    assert_arm_safe(server)


def test_late_replies_are_never_used_for_a_later_tick(robot_on, dyn):
    """0.5-3.5 ms delays with a 1.5 ms deadline: most replies are late. Not one is used."""
    server, robot = robot_on(seed=12)
    wam = robot.wam
    truth = record_replies(server)
    g0 = wam.reading.tick  # updates (= GET P) the driver made before the recording began
    stale = []
    used = [0]

    def on_tick(st):
        if st.tick == AT:
            server.faults.latency, server.faults.jitter = 0.0005, 0.003
        r = st.reading
        j = r.tick - g0 - 1  # this update's GET P is the j-th the pucks answered since then
        for i, pid in enumerate(wam.ids):
            if not r.missing[i]:
                used[0] += 1
                if j >= len(truth[pid]):  # the puck has not even answered this tick's request
                    stale.append((st.tick, pid, "unanswered"))
                elif int(r.counts[i]) != codec.decode_position(truth[pid][j]) and not r.rejected[i]:
                    stale.append((st.tick, pid, int(r.counts[i]), wam.integrity.owed_counts()))

    runner = make_runner(wam, dyn, Push([1.5, 0, 0, 0, 0, 0, 0], at=0), reply_timeout=0.0015,
                         watchdog=Watchdog(max_missed=10**6, max_late=10**6), on_tick=on_tick)
    runner.run(ticks=AT + 400, timeout=120)
    wam.safe_stop()
    st = wam.integrity.stats
    assert stale == [], (stale[:6], st.as_dict())  # no reply used for a tick it did not answer
    assert server.faults.delayed > 1000
    assert st.late > 300  # the replies that arrived after their tick
    assert used[0] > 100  # and the check saw plenty of used replies
    assert_arm_safe(server)


def test_delayed_replies_trip_the_watchdog(robot_on, dyn):
    """Every reply 30 ms late with a 20 ms deadline: five missing ticks, then the stop."""
    server, robot = robot_on(seed=13)
    runner = make_runner(robot.wam, dyn,
                         on_tick=at_tick(server, AT, lambda: setattr(server.faults, "latency", 0.03)))
    with pytest.raises(WatchdogError):
        runner.run(seconds=5.0, timeout=120)
    assert runner.state.tick == AT + 5
    assert robot.wam.integrity.stats.late >= 7 * 3  # the late ones came, and were dropped
    server.faults.latency = server.faults.jitter = 0.0
    assert_arm_safe(server)


def test_silent_puck_is_stopped_by_the_safety_module(robot_on, dyn):
    server, robot = robot_on(seed=14)
    wam = robot.wam
    runner = make_runner(wam, dyn, on_tick=at_tick(server, AT, lambda: server.faults.silent.add(5)))
    with pytest.raises(WatchdogError):
        runner.run(seconds=5.0, timeout=120)
    assert runner.state.tick == AT + 5  # the 5th tick without puck 5's reply
    assert_arm_safe(server)  # puck 5 too: the safety module went IDLE and idled it
    report = wam.safe_stop()
    assert report and not report.ok and report.unconfirmed == [5]
    assert "[5]" in report.summary()


def test_stuck_encoder_under_a_push_is_a_sensor_fault(robot_on, dyn):
    server, robot = robot_on(seed=15)
    wam = robot.wam
    n = wam.integrity.stuck_ticks
    runner = make_runner(wam, dyn, Push([6.0, 0, 0, 0, 0, 0, 0], at=AT),
                         on_tick=at_tick(server, AT - 1, lambda: server.faults.stuck.add(1)))
    with pytest.raises(SensorFault) as ei:
        runner.run(seconds=5.0, timeout=120)
    assert ei.value.code == "stuck" and ei.value.puck == 1
    # the push reaches the puck after tick AT; the count is frozen from there
    assert AT + n <= runner.state.tick <= AT + n + 2
    assert wam.integrity.stats.stuck == 1
    server.faults.stuck.clear()
    assert_arm_safe(server)


def test_a_held_arm_is_not_stuck(robot_on, dyn):
    """No false positive: gravity compensation floating still, then a JointHold."""
    server, robot = robot_on(seed=16)
    wam = robot.wam
    runner = make_runner(wam, dyn)
    runner.run(ticks=3 * wam.integrity.stuck_ticks, timeout=120)
    st = wam.integrity.stats
    assert (st.stuck, st.rejected, st.garbage, st.extra) == (0, 0, 0, 0)  # late: host load


def corrupt_replies(wam, pid, make_data):
    """Replace puck ``pid``'s position replies on their way into the driver while
    ``flag["on"]``: corruption between the puck and the host (the safety puck never sees it)."""
    bus = wam.dispatcher.bus
    original = bus.recv
    aid = can_id(pid, int(Group.MOTOR_POSITION), group=True)
    flag = {"on": False, "done": 0}

    def recv(timeout=None):
        msg = original(timeout)
        if msg is not None and flag["on"] and msg.arbitration_id == aid:
            flag["done"] += 1
            msg = can.Message(arbitration_id=aid, data=make_data(), is_extended_id=False,
                              check=False)
        return msg

    bus.recv = recv
    return flag


@pytest.mark.parametrize("dlc", range(9))
def test_garbage_reply_of_every_length_never_reaches_the_controller(robot_on, dyn, dlc):
    """Puck 3's reply of tick AT arrives as random bytes of length ``dlc`` (0-8)."""
    server, robot = robot_on(seed=20 + dlc)
    wam = robot.wam
    rng = np.random.default_rng(dlc)
    flag = corrupt_replies(wam, 3, lambda: bytes(rng.integers(0, 256, size=dlc, dtype=np.uint8)))
    steps = []
    prev: list = []

    def on_tick(st):
        flag["on"] = st.tick == AT
        steps.append(np.abs(st.q - prev[0]).max() if prev else 0.0)
        prev[:] = [st.q.copy()]

    runner = make_runner(wam, dyn, on_tick=on_tick)
    runner.run(ticks=AT + 50, timeout=120)
    wam.safe_stop()
    st = wam.integrity.stats
    assert flag["done"] == 1
    if dlc in (3, 6):  # a valid length: decoded, then rejected as a jump
        assert (st.rejected, st.garbage) == (1, 0)
    else:  # not a position reply at all: ignored, the joint counts as missing
        assert (st.rejected, st.garbage) == (0, 1)
        assert runner.stats.missed_replies >= 1
    assert max(steps) < 0.01  # no jump ever reached the controller
    assert_arm_safe(server)


def test_garbage_positions_in_a_row_stop_the_arm(robot_on, dyn):
    server, robot = robot_on(seed=30)
    wam = robot.wam
    rng = np.random.default_rng(3)
    flag = corrupt_replies(
        wam, 3, lambda: codec.encode_position(int(rng.integers(-(1 << 21), 1 << 21))))

    def on_tick(st):
        flag["on"] = st.tick >= AT

    runner = make_runner(wam, dyn, on_tick=on_tick)
    with pytest.raises(SensorFault) as ei:
        runner.run(seconds=5.0, timeout=120)
    assert ei.value.code == "jump" and ei.value.puck == 3
    assert runner.state.tick == AT + 2  # the third rejected sample in a row
    assert wam.integrity.stats.rejected == 3
    assert_arm_safe(server)


def test_bus_off_stops_the_loop_and_the_arm(robot_on, dyn):
    server, robot = robot_on(seed=31)
    runner = make_runner(robot.wam, dyn,
                         on_tick=at_tick(server, AT, lambda: server.faults.error_frame("bus_off")))
    with pytest.raises(BusOffError):
        runner.run(seconds=5.0, timeout=120)
    assert runner.state.tick <= AT + 2
    assert runner.stopped_safely
    # the stop frames were still offered to the transport; nothing confirms them while
    # bus-off, so give the emulator's receive thread the time to handle them
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and any(m != MotorMode.IDLE for m in server.arm_modes()):
        time.sleep(0.01)
    assert_arm_safe(server)


@pytest.mark.parametrize("kind", ["error_passive", "error_warning"])
def test_error_frames_are_seen_and_the_run_goes_on(robot_on, dyn, kind):
    server, robot = robot_on(seed=32)
    wam = robot.wam
    seen = []
    wam.dispatcher.on_event(lambda ev: seen.append((runner.state.tick, ev.kind)))
    runner = make_runner(wam, dyn, on_tick=at_tick(server, AT, lambda: server.faults.error_frame(kind)))
    runner.run(ticks=AT + 20, timeout=120)
    wam.safe_stop()
    assert seen and seen[0][1] is BusEventKind(kind) and seen[0][0] <= AT + 2
    assert_arm_safe(server)


def _raw_connect(server, **kw):
    bus = open_bus(server.channel)
    d = Dispatcher(bus)
    return bus, d, kw


def test_stray_grpa_on_the_safety_puck_is_repaired_at_connect(sim_server, dyn):
    server = sim_server(lockstep=True, seed=33)
    with server.lock:
        server.safety.values["GRPA"] = 7  # one stray SET GRPA: the torque check is off
        server.invalidate_routes()
    bus = open_bus(server.channel)
    d = Dispatcher(bus)
    try:
        robot = connect(d, wake_settle=0.05, ft=False)
        assert any("GRPA was 7, set to 1" in line for line in robot.safety_notes)
        with server.lock:
            assert server.safety.values["GRPA"] == 1
        robot.activate(5.0)
        wam = robot.wam
        tl2 = robot.safety.puck.get("TL2")
        pt = np.zeros(7)
        pt[0] = tl2 + 500
        runner = make_runner(wam, dyn, Push(wam.transmission.pt2jt @ pt, at=AT), limits=False)
        with pytest.raises(SafetyFault) as ei:  # the torque check works again
            runner.run(seconds=5.0, timeout=120)
        assert ei.value.code == "torque" and runner.state.tick <= AT + 2
        assert_arm_safe(server)
    finally:
        d.close()
        bus.shutdown()


def test_stray_grpa_refused_without_repair(sim_server):
    server = sim_server(lockstep=True, seed=34)
    with server.lock:
        server.safety.values["GRPB"] = 0
        server.invalidate_routes()
    bus = open_bus(server.channel)
    d = Dispatcher(bus)
    try:
        with pytest.raises(ConfigurationError, match="GRPB = 0"):
            connect(d, wake_settle=0.05, ft=False, repair_safety=False)
        assert_arm_safe(server)
    finally:
        d.close()
        bus.shutdown()


@pytest.mark.parametrize(("name", "value"), [("TL2", 0), ("VL2", 0), ("TL2", 9000)])
def test_switched_off_safety_limit_is_refused_at_connect(sim_server, name, value):
    server = sim_server(lockstep=True, seed=35)
    with server.lock:  # saved in EEPROM: connect's DEF + LOAD brings it back
        server.safety.values[name] = value
        server.safety.eeprom[name] = value
    bus = open_bus(server.channel)
    d = Dispatcher(bus)
    try:
        with pytest.raises(ConfigurationError, match=f"{name} = {value}"):
            connect(d, wake_settle=0.05, ft=False)
        assert_arm_safe(server)
    finally:
        d.close()
        bus.shutdown()


def test_control_thread_death_stops_the_arm(robot_on, dyn):
    server, robot = robot_on(seed=36)
    runner = make_runner(robot.wam, dyn, Die(at=AT))
    with pytest.raises(RuntimeError, match="block crashed"):
        runner.run(seconds=5.0, timeout=120)
    assert runner.state.tick == AT and runner.stopped_safely
    assert_arm_safe(server)


def test_a_safe_stop_lowers_the_safety_module_a_clean_end_does_not(robot_on, dyn):
    server, robot = robot_on(seed=37)
    runner = make_runner(robot.wam, dyn)
    runner.run(ticks=50, timeout=60)  # clean end: arm IDLE, safety left ACTIVE for the next run
    with server.lock:
        assert server.arm_modes() == [MotorMode.IDLE] * 7
        assert int(server.safety.values["MODE"]) == SafetyMode.ACTIVE
    report = robot.wam.safe_stop()
    assert report.ok and report.confirmed == list(range(1, 8))
    assert report.safety_mode == SafetyMode.IDLE
    assert_arm_safe(server)
    assert "IDLE" in report.summary()

"""The emulated safety board's firmware on its own (no server, no bus): MODE rules, the pendant,
PEN as spec §4.5 lays it out (bits and the worked example 0x0D3F1249, typed in here), the
torque and velocity checks against TL/VL in their spec units, IFAULT, the heartbeat and the
auto-activate policies, with scripted arm pucks and a scripted host (simulated time)."""

from __future__ import annotations

import math

import pytest

from sim_bus.firmware.safety import (
    Pendant,
    SafetyPuck,
    auto_activate_policy,
    four_dof_points,
    safety_defaults,
)

ESTOP, IDLE, ACTIVE = 0, 1, 2
MODE, ZERO, IFAULT, PEN, TL1, TL2, VL1, VL2 = 8, 42, 55, 43, 47, 48, 45, 46
M_IDLE, M_TORQUE = 0, 2
PEN_IDLE_SAFE = 0x0D3F1249  # spec §4.5: all SAFE, display '0', Idle light, no button


class ArmPk:
    """An arm puck as the board sees it: ready, MODE, power."""

    def __init__(self):
        self.ready = True
        self.values = {"MODE": M_IDLE}
        self.powered = True
        self.boots = []

    def _set_mode(self, mode):
        self.values["MODE"] = int(mode)

    def power_off(self):
        self.powered = False
        self.ready = False

    def power_on(self, status):
        self.powered = True
        self.boots.append(int(status))

    def on_reboot(self):
        pass


class Host:
    def __init__(self, lockstep=True):
        self.sim_time = 0.0
        self.arm_pucks = [ArmPk() for _ in range(7)]
        self.logged = []
        self.lockstep = lockstep
        self.wake_delay = 0.0

    def log_event(self, kind, detail):
        self.logged.append((kind, detail))

    def delay_clock(self):
        return self.sim_time

    def invalidate_routes(self):
        pass

    def invalidate_control(self):
        pass


def board(auto=False):
    host = Host()
    s = SafetyPuck(server=host, auto_activate=auto)
    return s, host


def active(**kw):
    s, host = board(**kw)
    s.press("shift_activate")
    assert s.mode == ACTIVE
    return s, host


def raw_pos(count):
    c = count & 0x3FFFFF
    return bytes([0x80 | (c >> 16), (c >> 8) & 0xFF, c & 0xFF])


def cycle(s, host, counts, dt=0.002):
    """One GET P cycle: time passes, then the seven replies are overheard in order."""
    host.sim_time += dt
    for i, c in enumerate(counts):
        s.overhear(i + 1, 3, raw_pos(int(c)))


# -- defaults and policies -----------------------------------------------------------------

def test_power_up_values_are_the_spec_defaults():
    d = safety_defaults()
    assert (d["VL1"], d["VL2"], d["TL1"], d["TL2"]) == (2048, 4096, 4731, 5204)
    assert (d["VOLTL1"], d["VOLTL2"], d["VOLTH1"], d["VOLTH2"]) == (36, 30, 54, 57)
    assert (d["MODE"], d["ZERO"], d["GRPA"], d["GRPB"], d["GRPC"]) == (IDLE, 0, 1, 2, 3)
    s, _ = board()
    assert s.values["STAT"] == 2 and s.version == 150 and s.mode == IDLE


def test_auto_activate_policies_are_named():
    assert auto_activate_policy(True) == "per-session"
    assert auto_activate_policy(False) == "off" and auto_activate_policy(None) == "off"
    assert auto_activate_policy("per-zeroing") == "per-zeroing"
    with pytest.raises(ValueError, match=r"^unknown auto-activate policy 'sometimes'; use one of \('per-session', 'per-zeroing', 'off'\)$"):
        auto_activate_policy("sometimes")
    assert not board()[0].auto_activate and board(auto=True)[0].auto_activate


# -- MODE and the pendant ------------------------------------------------------------------

def test_software_may_only_lower_the_mode():
    s, host = board()
    s.on_set(MODE, ACTIVE)
    assert s.mode == IDLE  # raising is ignored
    s.on_set(MODE, -1)
    assert s.mode == IDLE
    s.press("shift_activate")
    assert all(p.values["MODE"] == M_TORQUE for p in host.arm_pucks)  # Shift+Activate: TORQUE
    s.on_set(MODE, IDLE)
    assert s.mode == IDLE and all(p.values["MODE"] == M_IDLE for p in host.arm_pucks)
    s.on_set(MODE, ESTOP)
    assert s.mode == ESTOP and not any(p.powered for p in host.arm_pucks)
    assert host.logged[-1] == ("estop", "software MODE := ESTOP")


def test_estop_clears_zero_and_shift_idle_powers_the_arm_in_reset():
    s, host = active()
    s.on_set(ZERO, 1)
    s.press("estop")
    assert s.mode == ESTOP and s.values["ZERO"] == 0 and s.auto_hold
    s.press("shift_activate")  # from E-stop: shift-idle first
    assert s.mode == ESTOP
    s.press("shift_idle")
    assert s.mode == IDLE and all(p.boots == [0] for p in host.arm_pucks)
    assert not s.auto_hold  # a person pressed a button


def test_reset_releases_an_estop_and_lowers_active():
    s, host = board()
    s.estop("test")
    s.press("reset")
    assert s.mode == IDLE and all(p.boots == [0] for p in host.arm_pucks)
    s.press("shift_activate")
    s.press("reset")
    assert s.mode == IDLE and all(p.values["MODE"] == M_IDLE for p in host.arm_pucks)
    with pytest.raises(ValueError, match=r"^unknown pendant button 'go'; use one of \('shift_idle', 'shift_activate', 'estop', 'reset'\)$"):
        s.press("go")


def test_pendant_verbs_and_lights():
    s, host = board()
    pendant = Pendant(s)
    pendant.press("activate")
    assert pendant.mode == ACTIVE
    pendant.press("idle")
    assert pendant.mode == IDLE
    with pytest.raises(ValueError, match=r"^unknown pendant button 'go'; use one of \('activate', 'idle', 'estop', 'reset'\)$"):
        pendant.press("go")
    import threading

    locked = Pendant(s, threading.Lock())
    locked.press("estop")
    assert locked.mode == ESTOP


# -- PEN -----------------------------------------------------------------------------------

def test_pen_of_an_idle_safe_board_is_the_spec_example():
    s, host = board()
    assert s.read("PEN") == PEN_IDLE_SAFE
    s.press("shift_activate")
    host.sim_time += 1.0  # the button shows for 0.2 s only
    assert s.read("PEN") == (PEN_IDLE_SAFE & ~(1 << 24)) | (1 << 25)


def test_pen_shows_the_button_being_pressed():
    s, host = board()
    s.press("shift_idle")
    assert (s.read("PEN") >> 26) & 0b11 == 0b10
    host.sim_time += 0.1
    s.press("shift_activate")
    assert (s.read("PEN") >> 26) & 0b11 == 0b01
    s.press("estop")
    assert (s.read("PEN") >> 26) & 0b11 == 0b00
    assert (s.read("PEN") >> 16) & 0xFF == 0x79  # 'E'
    assert not s.read("PEN") & (3 << 24)  # neither light in E-stop
    host.sim_time += 0.25
    assert (s.read("PEN") >> 26) & 0b11 == 0b11


# -- torque ----------------------------------------------------------------------------------

def test_torque_warning_above_tl1_and_fault_above_tl2_while_active():
    s, host = active()
    s.on_packed_torques(1, (0, 4731, 0, 0))  # at TL1: no warning
    assert (s.read("PEN") >> 3) & 0b111 == 0b001
    s.on_packed_torques(2, (0, 0, -4732, 0))
    assert (s.read("PEN") >> 3) & 0b111 == 0b010 and s.max_torque == 4732
    s.on_packed_torques(2, (0, 0, 0, 0))  # warnings are live, per group
    assert (s.read("PEN") >> 3) & 0b111 == 0b001
    s.on_packed_torques(1, (5204, 0, 0, 0))  # at TL2: no fault
    assert s.mode == ACTIVE
    s.on_packed_torques(1, (0, 0, 0, 5205))
    assert s.mode == IDLE and (s.read("PEN") >> 3) & 0b111 == 0b100
    assert (s.read("PEN") >> 16) & 0xFF == 0x38  # 'L'
    assert host.logged[-1] == ("fault", "torque: |T| = 5205 > TL2 = 5204 on group 1")
    assert s.state()["latched_faults"] == ["torque"]
    s.press("shift_idle")  # a press clears the latch and the peak
    assert s.state()["latched_faults"] == [] and s.max_torque == 0


def test_torque_checks_only_groups_1_and_2_and_not_while_idle():
    s, host = board()
    s.on_packed_torques(1, (9000, 0, 0, 0))  # IDLE: a warning, no fault
    assert s.mode == IDLE and (s.read("PEN") >> 3) & 0b111 == 0b010
    s2, _ = active()
    s2.on_packed_torques(3, (9000, 0, 0, 0))
    assert s2.mode == ACTIVE and s2.max_torque == 0
    s2.on_set(TL1, 0)  # 0 disables the warning, and TL2 = 0 the fault
    s2.on_set(TL2, 0)
    s2.on_packed_torques(1, (9000, 0, 0, 0))
    assert s2.mode == ACTIVE and (s2.read("PEN") >> 3) & 0b111 == 0b001


# -- velocity ------------------------------------------------------------------------------

BENT = [0.0, 1.0, 0.0, 1.2]  # shoulder and elbow bent: the points are off the J1 axis


def counts(q4):
    """Motor counts of joints q4 (+ zeros) through the shared transmission, CTS 4096."""
    from wamctl.models import config as C

    q = list(q4) + [0.0] * (7 - len(q4))
    return [round(sum(C.J2MP_WAM7W[m][j] * q[j] for j in range(7)) * 4096 / (2 * math.pi))
            for m in range(7)]


def turned(dq1, base=BENT):
    return counts([base[0] + dq1, *base[1:]])


def joints_of(c):
    """Joints 1-4 as the board gets them from counts (m2jp, CTS 4096): quantised."""
    from wamctl.models import config as C

    m = [x * 2 * math.pi / 4096 for x in c]
    return [sum(C.M2JP_WAM7W[j][k] * m[k] for k in range(7)) for j in range(4)]


def speed_of(dq1, dt=0.002, base=BENT):
    """The faster of the two points' speeds for a J1 turn of dq1 in dt (the board's rule)."""
    a = four_dof_points(joints_of(turned(dq1, base)))
    b = four_dof_points(joints_of(counts(base)))
    return max(math.dist(a[0], b[0]), math.dist(a[1], b[1])) / dt


def test_velocity_is_the_faster_point_over_simulated_time():
    s, host = active()
    cycle(s, host, counts(BENT))
    cycle(s, host, counts(BENT))
    assert s.speed == 0.0
    cycle(s, host, turned(0.0015))  # about 0.7 m/s: above VL1, so computed exactly
    assert s.speed == pytest.approx(speed_of(0.0015), rel=1e-9) and s.mode == ACTIVE


def test_velocity_fault_above_vl2_and_escalation_after_half_a_second():
    s, host = active()
    cycle(s, host, counts(BENT))
    cycle(s, host, turned(0.01))
    assert s.mode == IDLE and s.state()["latched_faults"] == ["velocity"]
    assert (s.read("PEN") & 0b111) == 0b100 and host.logged[-1][0] == "fault"
    assert s.speed * 4096 > 4096
    k = 0.01
    for _ in range(250):  # still too fast 0.5 s later: E-stop
        k += 0.01
        cycle(s, host, turned(k))
        if s.mode == ESTOP:
            break
    assert s.mode == ESTOP and host.logged[-1] == (
        "estop", "velocity still above VL2 0.5 s after the fault")
    assert host.sim_time == pytest.approx(0.002 * 2 + 0.5, abs=0.0021)


def test_a_velocity_fault_that_slows_down_does_not_escalate():
    s, host = active()
    cycle(s, host, counts(BENT))
    cycle(s, host, turned(0.01))
    assert s.mode == IDLE
    for _ in range(300):
        cycle(s, host, turned(0.01))  # standing still
    assert s.mode == IDLE


def test_velocity_warning_between_vl1_and_vl2():
    s, host = active()
    cycle(s, host, counts(BENT))
    cycle(s, host, turned(0.0015))
    assert 2048 < s.speed * 4096 < 4096
    assert s.mode == ACTIVE and (s.read("PEN") & 0b111) == 0b010
    cycle(s, host, turned(0.0015))
    assert (s.read("PEN") & 0b111) == 0b001  # live: gone when it stops
    s.on_set(VL1, 0)  # VL1 = 0: no warning; VL2 = 0: never a fault
    s.on_set(VL2, 0)
    cycle(s, host, turned(0.05))
    assert s.mode == ACTIVE and (s.read("PEN") & 0b111) == 0b001


def test_ifault_skips_the_next_samples():
    s, host = active()
    cycle(s, host, counts(BENT))
    s.on_set(IFAULT, 2)
    cycle(s, host, turned(0.05))
    cycle(s, host, counts(BENT))
    assert s.mode == ACTIVE and s.values["IFAULT"] == 0
    cycle(s, host, turned(0.05))
    assert s.mode == IDLE
    s.on_set(IFAULT, -3)
    assert s.values["IFAULT"] == 0


def test_no_time_no_sample_and_a_partial_cycle_waits():
    s, host = active()
    cycle(s, host, counts(BENT))
    cycle(s, host, turned(0.05), dt=0.0)  # no simulated time passed: ignored
    assert s.mode == ACTIVE
    s.overhear(1, 3, raw_pos(0))
    assert s.between_samples
    s.overhear(1, 6, raw_pos(0))  # another group / a bad length: not a position
    s.overhear(8, 3, raw_pos(0))
    s.overhear(2, 3, b"\x80\x00")
    assert s.overheard == 15


def test_overhearing_all_seven_at_once_equals_one_by_one():
    a, ha = active()
    b, hb = active()
    for k in range(1, 4):
        counts = [k * 10, -k * 20, k * 30, 0, 0, 0, (1 << 21) - 5 + k]
        cycle(a, ha, counts)
        hb.sim_time += 0.002
        b.overhear_arm_positions([((c + (1 << 21)) & 0x3FFFFF) - (1 << 21) for c in counts])
    assert a._unwrapped == b._unwrapped and a.speed == b.speed and a.overheard == b.overheard
    assert a._unwrapped[6] == (1 << 21) - 5 + 3  # across the 22-bit wrap, unwrapped


# -- heartbeat -----------------------------------------------------------------------------

def test_heartbeat_fault_after_50_ms_without_positions_while_active():
    s, host = active()
    s.tick(1.0)  # nothing heard yet: not armed
    assert s.mode == ACTIVE
    cycle(s, host, [0] * 7)
    host.arm_pucks[0].values["MODE"] = M_TORQUE
    s.tick(host.sim_time + 0.050)
    assert s.mode == ACTIVE
    s.tick(host.sim_time + 0.051)
    assert s.mode == IDLE and s.state()["latched_faults"] == ["heartbeat"]
    assert (s.read("PEN") >> 16) & 0xFF == 0x76  # 'H'
    assert host.logged[-1] == ("fault", "heartbeat: no position replies for 51 ms")


def test_per_session_end_when_positions_stop_with_the_arm_idle():
    s, host = active(auto=True)
    cycle(s, host, [0] * 7)
    for p in host.arm_pucks:
        p.values["MODE"] = M_IDLE
    s.tick(host.sim_time + 0.1)
    assert s.mode == IDLE and s.state()["latched_faults"] == [] and not s.auto_hold
    assert ("session_end", "position replies stopped with every arm puck IDLE") in host.logged


# -- auto-activate -------------------------------------------------------------------------

def test_per_session_presses_after_five_cycles_with_zero_set():
    s, host = board(auto=True)
    s.on_set(ZERO, 1)
    assert s.sessions == 1 and s.state()["pendant"]["waiting_cycles"] == 5
    for _ in range(4):
        cycle(s, host, [0] * 7)
    assert s.mode == IDLE and s.state()["pendant"]["waiting_cycles"] == 1
    cycle(s, host, [0] * 7)
    assert s.mode == ACTIVE and s.last_press[1:] == ("shift_activate", "auto")
    assert ("auto_activate", "after 5 cycles with ZERO = 1") in host.logged


def test_per_session_reading_zero_starts_a_session_and_a_fault_holds():
    s, host = board(auto=True)
    s.values["ZERO"] = 1
    assert s.read("ZERO") == 1 and s.sessions == 1
    s2, h2 = active(auto=True)
    s2.fault("torque", "test")
    assert s2.auto_hold
    s2.on_set(ZERO, 1)
    assert s2.sessions == 0 and h2.logged[-1][0] == "session"
    for _ in range(6):
        cycle(s2, h2, [0] * 7)
    assert s2.mode == IDLE  # no automatic press after a fault


def test_per_session_in_lockstep_ends_an_idle_active_session_first():
    s, host = active(auto=True)
    for p in host.arm_pucks:
        p.values["MODE"] = M_IDLE
    s.on_set(ZERO, 1)  # board ACTIVE, every arm puck IDLE: the last session ended
    assert ("session_end", "board ACTIVE, every arm puck IDLE") in host.logged
    assert s.mode == IDLE and s.sessions == 1


def test_per_zeroing_presses_once_per_zeroing():
    s, host = board(auto="per-zeroing")
    s.on_set(ZERO, 1)
    for _ in range(5):
        cycle(s, host, [0] * 7)
    assert s.mode == ACTIVE
    s.press("shift_idle")
    s.on_set(ZERO, 1)  # already 1: not a new zeroing
    for _ in range(6):
        cycle(s, host, [0] * 7)
    assert s.mode == IDLE


# -- the rest ------------------------------------------------------------------------------

def test_simulator_signature_and_clock_code():
    s, host = board()
    assert s.read("X6") == 0x5753 and s.read("X7") == 2  # lockstep
    host.lockstep = False
    assert s.read("X7") == 1
    s.on_set(PEN, 0)  # read-only
    assert s.read("PEN") == PEN_IDLE_SAFE


def test_state_view():
    s, host = board(auto=True)
    st = s.state()
    assert st["mode"] == "IDLE" and st["zero"] == 0
    assert st["status"] == dict.fromkeys(("velocity", "torque", "voltage", "heartbeat", "other"), "safe")
    assert st["pendant"]["display"] == "0" and st["pendant"]["idle_light"]
    assert not st["pendant"]["activate_light"] and st["pendant"]["auto_activate"] == "per-session"
    assert st["pendant"]["waiting_cycles"] is None and st["pendant"]["last_press"] is None
    host.sim_time = 3.0
    s.press("shift_activate")
    assert s.state()["pendant"]["last_press"] == {"t": 3.0, "button": "shift_activate", "by": "person"}


def test_four_dof_points_at_zero_are_the_dh_chain():
    from wamctl.models import config as C

    elbow, end = four_dof_points([0.0, 0.0, 0.0, 0.0])
    assert len(elbow) == 3 and len(end) == 3
    assert math.dist(elbow, end) == pytest.approx(
        math.dist(four_dof_points([0.0, 0.0, 0.0, 0.0])[0], end))
    # turning joint 1 turns both points about the base z axis: heights and radii stay
    e2, n2 = four_dof_points([0.7, 0.0, 0.0, 0.0])
    assert e2[2] == pytest.approx(elbow[2]) and n2[2] == pytest.approx(end[2])
    assert math.hypot(*n2[:2]) == pytest.approx(math.hypot(*end[:2]))
    assert C.DH_WAM7W is not None


# -- more by hand (round-2 survivors) ------------------------------------------------------

def dh_points(q):
    """Elbow and end point from the DH rows with 4×4 matrices (numpy), spec §4.5's points."""
    import numpy as np

    from wamctl.models import config as C

    T = np.eye(4)
    elbow = None
    for i in range(4):
        a, alpha, d, off = (float(x) for x in C.DH_WAM7W[i])
        th = q[i] + off
        Rz = np.array([[math.cos(th), -math.sin(th), 0, 0], [math.sin(th), math.cos(th), 0, 0],
                       [0, 0, 1, 0], [0, 0, 0, 1]])
        Tz = np.eye(4)
        Tz[2, 3] = d
        Tx = np.eye(4)
        Tx[0, 3] = a
        Rx = np.array([[1, 0, 0, 0], [0, math.cos(alpha), -math.sin(alpha), 0],
                       [0, math.sin(alpha), math.cos(alpha), 0], [0, 0, 0, 1]])
        T = T @ Rz @ Tz @ Tx @ Rx
        if i == 2:
            elbow = T[:3, 3].copy()
    end = T[:3, 3] + 0.35 * T[:3, 2]
    return elbow, end


def test_four_dof_points_equal_the_dh_chain_with_matrices():
    import numpy as np

    rng = np.random.default_rng(5)
    for q in [[0.0] * 4, *rng.uniform(-2.0, 2.0, size=(20, 4)).tolist()]:
        e, n = four_dof_points(q)
        e2, n2 = dh_points(q)
        assert e == pytest.approx(tuple(e2), abs=1e-12) and n == pytest.approx(tuple(n2), abs=1e-12)
    e, n = four_dof_points([0.0] * 4)
    assert e == pytest.approx((0.045, 0.0, 0.55), abs=1e-12)  # spec: a3 = 0.045, d3 = 0.55


def test_the_cheap_bound_never_underestimates_the_speed():
    import numpy as np

    rng = np.random.default_rng(9)
    s, host = active()
    s.on_set(VL2, 0)  # never a fault: every sample is judged
    base = [0.3, 1.0, -0.4, 1.2]
    cycle(s, host, counts(base))
    prev = joints_of(counts(base))
    for _ in range(40):
        q = [b + d for b, d in zip(base, rng.normal(0.0, 0.0004, 4), strict=True)]
        cycle(s, host, counts(q))
        now = joints_of(counts(q))
        a, b = four_dof_points(now), four_dof_points(prev)
        true = max(math.dist(a[0], b[0]), math.dist(a[1], b[1])) / 0.002
        assert s.speed >= true * (1 - 1e-9)
        prev = now


def test_each_of_the_first_four_joints_can_fault():
    for j in range(4):
        s, host = active()
        base = [0.3, 1.0, -0.4, 1.2]
        cycle(s, host, counts(base))
        q = list(base)
        q[j] += 0.01  # several m/s at one of the points
        cycle(s, host, counts(q))
        assert s.mode == IDLE, j
        kind, detail = host.logged[-1]
        assert kind == "fault" and detail.startswith("velocity: ") and detail.endswith(
            " m/s > VL2 = 1.000 m/s")


def test_velocity_thresholds_are_exclusive_and_q412():
    s, host = active()
    cycle(s, host, counts(BENT))
    cycle(s, host, turned(0.0015))
    v = s.speed
    s2, h2 = active()
    s2.on_set(VL1, int(v * 4096) + 1)  # just above the speed: no warning
    s2.on_set(VL2, int(v * 4096) + 2)
    cycle(s2, h2, counts(BENT))
    cycle(s2, h2, turned(0.0015))
    assert s2.mode == ACTIVE and (s2.read("PEN") & 0b111) == 0b001
    s3, h3 = active()
    s3.on_set(VL1, 1)  # a limit of 1 (1/4096 m/s) still counts
    s3.on_set(VL2, 1)
    cycle(s3, h3, counts(BENT))
    cycle(s3, h3, turned(0.0015))
    assert s3.mode == IDLE


def test_escalation_at_exactly_half_a_second():
    s, host = active()
    cycle(s, host, counts(BENT))
    cycle(s, host, turned(0.01))
    t_fault = host.sim_time
    k = 0.01
    while host.sim_time < t_fault + 0.5 - 1e-9:
        k += 0.01
        cycle(s, host, turned(k), dt=0.0025)
        if host.sim_time < t_fault + 0.5 - 1e-9:
            assert s.mode == IDLE
    assert s.mode == ESTOP and host.sim_time == pytest.approx(t_fault + 0.5)


def test_events_name_who_pressed_what():
    s, host = board(auto=True)
    s.press("shift_activate")
    s.press("shift_idle", by="auto")
    s.estop()
    s.press("reset")
    s.press("estop")
    assert [(k, d) for _, k, d in s.events] == [
        ("pendant", "shift_activate"), ("pendant", "shift_idle (auto)"), ("estop", "E-stop"),
        ("pendant", "reset"), ("pendant", "estop"), ("estop", "pendant E-stop")]
    assert host.logged == [(k, d) for _, k, d in s.events]
    assert s.auto_hold  # a person's E-stop holds the automatic presses
    s.press("shift_idle")
    assert not s.auto_hold
    assert s.last_press == (0.0, "shift_idle", "person")


def test_reset_shows_as_idle_on_the_pendant_and_disarms_auto():
    s, host = board(auto=True)
    s.on_set(ZERO, 1)
    assert s.state()["pendant"]["waiting_cycles"] == 5
    s.press("reset")
    assert (s.read("PEN") >> 26) & 0b11 == 0b10
    assert s.state()["pendant"]["waiting_cycles"] is None
    host.sim_time = 0.2  # exactly when the button stops showing
    assert (s.read("PEN") >> 26) & 0b11 == 0b11


def test_session_events_and_reading_zero_only_when_set():
    s, host = board(auto=True)
    assert s.read("ZERO") == 0 and s.sessions == 0  # ZERO 0: no session
    s.on_set(ZERO, 1)
    assert host.logged[-1] == ("session", "zeroed (ZERO := 1)") and s.sessions == 1
    s.on_set(ZERO, 1)  # a second announcement restarts the count of this session
    for _ in range(3):
        cycle(s, host, [0] * 7)
    s.read("ZERO")
    assert s.state()["pendant"]["waiting_cycles"] == 5 and s.sessions == 1
    s2, h2 = board(auto=True)
    s2.values["ZERO"] = 1
    s2.read("ZERO")
    assert h2.logged[-1] == ("session", "found ZERO = 1")
    s3, h3 = active(auto=True)
    s3.fault("torque", "x")
    s3.on_set(ZERO, 1)
    assert h3.logged[-1] == ("session", "zeroed (ZERO := 1); waiting for a pendant press after a fault or E-stop")
    s4, h4 = active(auto=True)
    for p in h4.arm_pucks:
        p.values["MODE"] = M_IDLE
    s4.on_set(ZERO, 1)
    assert s4.last_press[1:] == ("shift_idle", "auto")
    s5, h5 = board(auto=True)  # IDLE board, arm idle: a plain session start, no press
    s5.on_set(ZERO, 1)
    assert s5.last_press is None and s5.sessions == 1


def test_heartbeat_messages_and_policy_off_faults_with_the_arm_idle():
    s, host = active()  # policy off
    cycle(s, host, [0] * 7)
    s.tick(host.sim_time + 0.0605)
    assert s.mode == IDLE and host.logged[-1] == ("fault", "heartbeat: no position replies for 60 ms")
    assert (s.read("PEN") >> 9) & 0b111 == 0b100
    s.tick(host.sim_time + 1.0)  # disarmed: no second fault
    assert [k for k, _ in host.logged].count("fault") == 1
    a, ha = active(auto=True)
    for p in ha.arm_pucks:
        p.values["MODE"] = M_IDLE  # the driver's clean stop
    ha.sim_time += 0.002
    a.overhear_arm_positions([0] * 7)
    a.tick(ha.sim_time + 0.1)
    assert a.last_press[1:] == ("shift_idle", "auto") and a.mode == IDLE


def test_heartbeat_is_armed_by_the_one_pass_path_and_disarmed_by_activation():
    s, host = active()
    host.arm_pucks[0].values["MODE"] = M_TORQUE
    host.sim_time += 0.002
    s.overhear_arm_positions([0] * 7)
    assert s.overheard == 7 and not s.between_samples
    s.tick(host.sim_time + 0.051)
    assert s.mode == IDLE
    s2, h2 = active()
    cycle(s2, h2, [0] * 7)
    s2.press("shift_idle")
    s2.press("shift_activate")
    s2.tick(h2.sim_time + 1.0)  # no positions since the new activation: not armed
    assert s2.mode == ACTIVE
    s3, h3 = board()  # IDLE: positions do not arm the heartbeat
    h3.sim_time += 0.002
    s3.overhear_arm_positions([0] * 7)
    s3.press("shift_activate")
    s3.tick(h3.sim_time + 1.0)
    assert s3.mode == ACTIVE


def test_overhear_parses_six_byte_and_odd_counts_and_unwraps():
    s, host = active()
    s.on_set(VL2, 0)
    host.sim_time += 0.002
    for i in range(7):
        s.overhear(i + 1, 3, raw_pos(5) + raw_pos(0))  # a 6-byte reply: the motor count first
    assert s._unwrapped == [5] * 7 and not s.between_samples
    top = (1 << 21) - 3
    cycle(s, host, [top] * 7)
    cycle(s, host, [top + 6] * 7)  # wraps to -2^21 + 3 in 22 bits
    assert s._unwrapped == [top + 6] * 7


def test_estop_forgets_the_samples_and_recovers():
    s, host = active()
    cycle(s, host, counts(BENT))
    s.overhear(1, 3, raw_pos(0))
    s.estop()
    assert not s.between_samples
    s.press("shift_idle")
    s.press("shift_activate")
    cycle(s, host, turned(0.05))  # the first sample after the E-stop has no predecessor
    assert s.mode == ACTIVE
    cycle(s, host, turned(0.05))
    assert s.mode == ACTIVE


def test_torque_slots_and_small_limits():
    s, host = active()
    s.on_packed_torques(1, (0, 4732, 0, 0))  # slot 2 counts too
    assert (s.read("PEN") >> 3) & 0b111 == 0b010
    s.on_set(TL1, 1)
    s.on_set(TL2, 1)
    s.on_packed_torques(2, (0, 2, 0, 0))
    assert s.mode == IDLE


def test_fresh_board_state_and_software_mode_edges():
    s, host = board()
    st = s.state()
    assert (st["speed_m_s"], st["max_torque"], st["zero"]) == (0.0, 0, 0) and not s.between_samples
    assert st["pendant"]["auto_hold"] is False and st["pendant"]["sessions"] == 0
    assert not s.auto_hold
    s.press("shift_activate")
    s.on_set(MODE, ACTIVE)  # the same mode: ignored, not an IDLE
    assert s.mode == ACTIVE
    assert SafetyPuck().id == 10 and SafetyPuck().auto_policy == "off"
    assert SafetyPuck().read("X7") == 1  # no host: real time


def test_safety_factory_values_name_safety_properties():
    from wamctl.puck.properties import Role, table_for

    names = set(table_for(int(Role.SAFETY), 2, 150).names)
    assert [n for n in safety_defaults() if n not in names] == []  # exact spelling
    assert safety_defaults()["OTEMP"] == 60  # spec §3.2 default


def test_a_board_without_host_works_at_time_zero():
    s = SafetyPuck()
    s.press("shift_activate")  # no arm pucks to set
    s.press("estop")
    assert s.mode == ESTOP and [t for t, _, _ in s.events] == [0.0, 0.0, 0.0]

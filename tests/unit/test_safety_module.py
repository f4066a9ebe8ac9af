"""The driver's SafetyModule against an in-memory safety puck: the property writes it makes
(spec §4.5 examples), the SI conversions, the configuration checks and the fault reasons,
with exact messages."""

from __future__ import annotations

import gc

import pytest

from wamctl.devices.pendant import decode_pendant, encode_pendant
from wamctl.devices.safety import SafetyModule, describe_fault
from wamctl.errors import BusError, ConfigurationError, SafetyFault
from wamctl.puck.properties import SAFETY_TABLE, SafetyMode

DEFAULTS = {"MODE": 1, "ZERO": 0, "VL1": 2048, "VL2": 4096, "TL1": 4731, "TL2": 5204,
            "PEN": 0x0D3F1249, "GRPA": 1, "GRPB": 2, "GRPC": 3, "STAT": 2}


class MemoryPuck:
    """Puck 10 as a dict: ``get``/``set`` as :class:`wamctl.devices.Puck` has them."""

    id = 10

    def __init__(self, **values):
        self.values = {**DEFAULTS, **values}
        self.writes: list[tuple[str, int, bool]] = []
        self.fail: set[str] = set()
        self.stuck: set[str] = set()

    def has(self, name):
        return name in SAFETY_TABLE

    def prop(self, name):
        return SAFETY_TABLE[name]

    def get(self, name, timeout=None, retries=None):
        if name in self.fail:
            raise BusError(f"no reply for {name}")
        return self.values[name]

    def set(self, name, value, blocking=False):
        self.writes.append((name, value, blocking))
        if name not in self.stuck:
            self.values[name] = value


def module(**values):
    p = MemoryPuck(**values)
    return SafetyModule(p, config_spacing=0.0), p


# ------------------------------------------------------------------ faults


def pen(**kw):
    return decode_pendant(encode_pendant(**kw))


@pytest.mark.parametrize(
    ("mode", "pendant", "limits", "code", "message"),
    [
        (0, None, None, "estop", "E-stop: the safety module is in ESTOP and the arm pucks are unpowered (release the E-stop, Shift+Idle, then start again)"),
        (1, pen(torque="FAULT"), {"TL2": 5204}, "torque", "torque fault: a commanded motor torque exceeded the safety limit (TL2 = 5204 puck units ≈ 1.93 N·m at IPNM 2700); the safety module dropped the arm to IDLE"),
        (1, pen(torque="FAULT"), None, "torque", "torque fault: a commanded motor torque exceeded the safety limit; the safety module dropped the arm to IDLE"),
        (1, pen(velocity="FAULT"), {"VL2": 6144}, "velocity", "velocity fault: the arm moved faster than the safety limit (VL2 = 1.50 m/s); the safety module dropped the arm to IDLE"),
        (1, pen(velocity="FAULT"), {}, "velocity", "velocity fault: the arm moved faster than the safety limit; the safety module dropped the arm to IDLE"),
        (1, pen(heartbeat="FAULT"), None, "heartbeat", "heartbeat fault: the safety module stopped seeing position replies (the control loop stalled or stopped polling)"),
        (1, pen(voltage="FAULT"), None, "voltage", "voltage fault: motor supply voltage out of range"),
        (1, pen(other="FAULT"), None, "other", "safety module reports a fault of class OTHER"),
        (1, pen(), None, "idle", "the safety module is IDLE (Shift+Idle pressed, or a fault without a flagged cause); torques are not applied"),
        (1, None, None, "idle", "the safety module is IDLE (Shift+Idle pressed, or a fault without a flagged cause); torques are not applied"),
    ],
)
def test_fault_reasons(mode, pendant, limits, code, message):
    f = describe_fault(mode, pendant, limits)
    assert isinstance(f, SafetyFault) and f.code == code and str(f) == message


def test_torque_fault_takes_precedence_over_velocity():
    assert describe_fault(1, pen(torque="FAULT", velocity="FAULT"), None).code == "torque"
    assert describe_fault(1, pen(velocity="FAULT", heartbeat="FAULT"), None).code == "velocity"
    assert describe_fault(1, pen(heartbeat="FAULT", voltage="FAULT"), None).code == "heartbeat"
    assert describe_fault(1, pen(voltage="FAULT", other="FAULT"), None).code == "voltage"


def test_fault_reads_pen_and_limits_and_tolerates_failures():
    sm, p = module(PEN=encode_pendant(torque="FAULT"))
    f = sm.fault()
    assert f.code == "torque" and "TL2 = 5204" in str(f)
    p.fail = {"PEN"}
    assert sm.fault(1).code == "idle"
    p.fail = {"TL2"}
    f = sm.fault(1)
    assert f.code == "torque" and "TL2" not in str(f)
    p.values["MODE"] = 0
    p.fail = set()
    assert sm.fault().code == "estop"


def test_check_active():
    sm, p = module(MODE=2)
    sm.check_active()
    p.values["MODE"] = 1
    p.values["PEN"] = encode_pendant(velocity="FAULT")
    with pytest.raises(SafetyFault) as ei:
        sm.check_active()
    assert ei.value.code == "velocity"


# ------------------------------------------------------------------ modes


def test_set_mode_only_lowers():
    sm, p = module(MODE=2)
    with pytest.raises(ConfigurationError, match=r"^software can only lower the safety mode; press Shift\+Activate on the pendant$"):
        sm.set_mode(SafetyMode.ACTIVE)
    assert p.writes == []
    sm.set_mode(SafetyMode.IDLE)
    assert p.writes == [("MODE", 1, True)]
    sm.set_mode(0)
    assert p.writes[-1] == ("MODE", 0, True)
    assert sm.mode() is SafetyMode.ESTOP and sm.id == 10
    assert sm.mode_prop_id == 8


def test_wait_for_mode_returns_or_names_the_mode():
    sm, p = module(MODE=2)
    assert sm.wait_for_mode(SafetyMode.ACTIVE, 0.0) is SafetyMode.ACTIVE
    p.values["MODE"] = 1
    with pytest.raises(SafetyFault, match=r"^safety module is IDLE, not ACTIVE, after 0\.0 s: press Shift\+Activate$") as ei:
        sm.wait_for_mode(2, 0.0)
    assert ei.value.code == "idle"
    p.values["MODE"] = 0
    with pytest.raises(SafetyFault, match=r"^safety module is ESTOP, not IDLE, after 0\.0 s: press Shift\+Idle$") as ei:
        sm.wait_for_mode(1, 0.0)
    assert ei.value.code == "estop"


def test_wait_for_mode_polls_until_the_mode_comes():
    sm, p = module(MODE=1)
    reads = []
    real_get = p.get

    def get(name, timeout=None, retries=None):
        reads.append(name)
        if len(reads) == 3:
            p.values["MODE"] = 2
        return real_get(name)

    p.get = get
    assert sm.wait_for_mode(2, 5.0, poll=0.0) is SafetyMode.ACTIVE
    assert len(reads) == 3  # the first read, then one per poll until it came


# ------------------------------------------------------------------ limits


def test_limits_in_si_units():
    sm, _ = module()
    lim = sm.limits()
    assert (lim.velocity_warning, lim.velocity_fault) == (0.5, 1.0)
    assert lim.torque_warning == pytest.approx(4731 / 2700) and lim.torque_fault == pytest.approx(5204 / 2700)
    assert lim.raw == {"VL1": 2048, "VL2": 4096, "TL1": 4731, "TL2": 5204} and lim.ipnm == 2700
    sm2 = SafetyModule(MemoryPuck(), config_spacing=0.0, ipnm=1000)
    assert sm2.limits().torque_fault == pytest.approx(5.204) and sm2.limits().ipnm == 1000


def test_set_velocity_limit_writes_the_spec_example():
    sm, p = module()
    sm.set_velocity_limit(1.5)  # spec §4.5: VL2 6144, VL1 5529
    assert p.writes == [("VL2", 6144, False), ("VL1", 5529, True)]
    sm.set_velocity_limit(1.0, 0.25)
    assert p.writes[-2:] == [("VL2", 4096, False), ("VL1", 1024, True)]
    sm.set_velocity_limit(0.0)  # 0 = never fault
    assert p.writes[-2:] == [("VL2", 0, False), ("VL1", 0, True)]
    sm.set_velocity_limit(0.0, 1.0)  # a warning with the fault off is allowed
    assert p.writes[-1] == ("VL1", 4096, True)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((-0.1,), r"^velocity fault limit -0\.1 m/s outside 0\.\.8 m/s$"),
        ((8.0,), r"^velocity fault limit 8\.0 m/s outside 0\.\.8 m/s$"),
        ((1.0, 8.5), r"^velocity warning limit 8\.5 m/s outside 0\.\.8 m/s$"),
        ((1.0, 1.5), r"^velocity warning 1\.5 m/s above the fault 1\.0 m/s$"),
    ],
)
def test_set_velocity_limit_refuses(args, message):
    sm, p = module()
    with pytest.raises(ConfigurationError, match=message):
        sm.set_velocity_limit(*args)
    assert p.writes == []


def test_velocity_limit_just_below_8_is_allowed():
    sm, p = module()
    sm.set_velocity_limit(32767 / 4096, 0.0)
    assert p.writes[0] == ("VL2", 32767, False)


def test_set_torque_limit_writes_the_spec_example():
    sm, p = module()
    sm.set_torque_limit(3.0)  # spec §4.5: TL2 8100, TL1 7290
    assert p.writes == [("TL2", 8100, False), ("TL1", 7290, True)]
    sm.set_torque_limit(2.0, 1.0, ipnm=1000)
    assert p.writes[-2:] == [("TL2", 2000, False), ("TL1", 1000, True)]
    sm.set_torque_limit(1.0, 1.0)  # warning = fault is allowed
    assert p.writes[-1] == ("TL1", 2700, True)


@pytest.mark.parametrize(
    ("args", "kw", "message"),
    [
        ((-1.0,), {}, r"^torque fault limit -1\.0 N·m × IPNM 2700 does not fit TL1/TL2 \(16-bit\)$"),
        ((13.0,), {}, r"^torque fault limit 13\.0 N·m × IPNM 2700 does not fit TL1/TL2 \(16-bit\)$"),
        ((1.0, 20.0), {}, r"^torque warning limit 20\.0 N·m × IPNM 2700 does not fit TL1/TL2 \(16-bit\)$"),
        ((40.0,), {"ipnm": 1000}, r"^torque fault limit 40\.0 N·m × IPNM 1000 does not fit TL1/TL2 \(16-bit\)$"),
        ((1.0, 1.5), {}, r"^torque warning 1\.5 N·m above the fault 1\.0 N·m$"),
    ],
)
def test_set_torque_limit_refuses(args, kw, message):
    sm, p = module()
    with pytest.raises(ConfigurationError, match=message):
        sm.set_torque_limit(*args, **kw)
    assert p.writes == []


def test_configuration_spacing_is_slept_between_writes(monkeypatch):
    slept = []
    monkeypatch.setattr("wamctl.devices.safety.time.sleep", slept.append)
    sm = SafetyModule(MemoryPuck(), config_spacing=0.01)
    sm.set_velocity_limit(1.0)
    assert slept == [0.01, 0.01]
    SafetyModule(MemoryPuck(), config_spacing=0.0).set_velocity_limit(1.0)
    assert slept == [0.01, 0.01]


# ------------------------------------------------------------------ configuration


def test_verify_configuration_accepts_a_right_board():
    sm, p = module()
    assert sm.verify_configuration() == [] and p.writes == []


def test_verify_configuration_repairs_groups_and_warnings():
    sm, p = module(GRPA=0, TL1=6000, VL1=0)
    notes = sm.verify_configuration()
    assert p.values["GRPA"] == 1 and p.values["TL1"] == int(0.9 * 5204) and p.values["VL1"] == int(0.9 * 4096)
    assert notes == [
        "safety puck GRPA was 0, set to 1 (the safety module must hear groups 1, 2 and 3)",
        "safety puck TL1 was 6000, set to 4683 (the warning must be in 1..TL2 = 5204)",
        "safety puck VL1 was 0, set to 3686 (the warning must be in 1..VL2 = 4096)",
    ]
    assert ("GRPA", 1, True) in p.writes


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"GRPC": 4}, r"^safety puck GRPC = 4, needed 3: the safety module must hear groups 1, 2 and 3$"),
        ({"TL1": 0}, r"^safety puck TL1 = 0, needed 4683: the warning must be in 1\.\.TL2 = 5204$"),
    ],
)
def test_verify_configuration_without_repair_refuses(values, message):
    sm, p = module(**values)
    with pytest.raises(ConfigurationError, match=message):
        sm.verify_configuration(repair=False)
    assert p.writes == []


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"TL2": 0}, r"^safety puck TL2 = 0: the torque fault is off or can never trip \(needed 1\.\.8191\); set one with SafetyModule\.set_torque_limit\(\)$"),
        ({"TL2": 8192}, r"^safety puck TL2 = 8192: the torque fault is off or can never trip"),
        ({"VL2": 0}, r"^safety puck VL2 = 0: the velocity fault is off \(needed 1\.\.32767\); set one with SafetyModule\.set_velocity_limit\(\)$"),
        ({"VL2": 32768}, r"^safety puck VL2 = 32768: the velocity fault is off"),
        ({"MODE": 3}, r"^safety puck MODE = 3: not ESTOP, IDLE or ACTIVE$"),
    ],
)
def test_verify_configuration_refuses_what_it_cannot_choose(values, message):
    sm, _ = module(**values)
    with pytest.raises(ConfigurationError, match=message):
        sm.verify_configuration()


def test_verify_configuration_edges_are_accepted():
    sm, _ = module(TL2=8191, VL2=32767, TL1=8191, VL1=1, MODE=0)
    assert sm.verify_configuration() == []
    sm, _ = module(TL2=1, VL2=1, TL1=1, VL1=1, MODE=2)
    assert sm.verify_configuration() == []


def test_verify_configuration_refuses_a_repair_that_does_not_stick():
    sm, p = module(GRPB=7)
    p.stuck = {"GRPB"}
    with pytest.raises(ConfigurationError, match=r"^safety puck GRPB = 7 after writing 2 \(the safety module must hear groups 1, 2 and 3\); refusing to run$"):
        sm.verify_configuration()


def test_load_default_limits_def_then_load_each():
    sm, p = module()
    sm.load_default_limits()
    ids = {"VL1": 45, "VL2": 46, "TL1": 47, "TL2": 48}  # spec §3.3
    want = []
    for name in ("VL1", "VL2", "TL1", "TL2"):
        want += [("DEF", ids[name], False), ("LOAD", ids[name], True)]
    assert p.writes == want


# ------------------------------------------------------------------ zeroing


def test_zeroing_flag_and_position_step_listeners():
    sm, p = module()
    assert not sm.is_zeroed()
    sm.set_zeroed()
    assert p.writes == [("ZERO", 1, True)] and sm.is_zeroed()
    p.values["ZERO"] = 2
    assert not sm.is_zeroed()

    class Listener:
        def __init__(self):
            self.n = 0

        def step(self):
            self.n += 1

    a, b = Listener(), Listener()
    sm.on_position_step(a.step)
    sm.on_position_step(b.step)
    sm.ignore_next_velocity_fault()
    assert p.writes[-1] == ("IFAULT", 5, True) and (a.n, b.n) == (1, 1)
    del b
    gc.collect()
    sm.ignore_next_velocity_fault()
    assert a.n == 2 and len(sm._step_listeners) == 1  # the dead listener is dropped
    assert repr(sm).startswith("SafetyModule(puck=")


def test_mode_property_id_comes_from_the_puck_table():
    class OtherTable(MemoryPuck):
        def prop(self, name):
            from types import SimpleNamespace

            return SimpleNamespace(id=99)

    assert SafetyModule(OtherTable(), config_spacing=0.0).mode_prop_id == 99

    class NoTable(MemoryPuck):
        def has(self, name):
            return False

    assert SafetyModule(NoTable(), config_spacing=0.0).mode_prop_id == 8  # spec §3.3 MODE


def test_mode_passes_timeout_and_retries_on():
    sm, p = module()
    seen = []

    def get(name, timeout=None, retries=None):
        seen.append((name, timeout, retries))
        return 2

    p.get = get
    assert sm.mode(0.3, 4) is SafetyMode.ACTIVE
    assert seen == [("MODE", 0.3, 4)]


def test_check_active_reports_the_mode_it_read():
    sm, p = module()
    modes = iter([1, 0, 0])  # IDLE when checked, E-stop by the time the reason is read
    real_get = p.get
    p.get = lambda name, timeout=None, retries=None: next(modes) if name == "MODE" else real_get(name)
    with pytest.raises(SafetyFault) as ei:
        sm.check_active()
    assert ei.value.code == "idle"


def test_fault_quotes_the_velocity_limit():
    sm, _ = module(PEN=encode_pendant(velocity="FAULT"), VL2=6144)
    assert "(VL2 = 1.50 m/s)" in str(sm.fault(1))


def test_limit_boundaries():
    sm, p = module()
    sm.set_torque_limit(0.0001, 0.0)  # 0.27 puck units: small, but a limit
    assert p.writes[0] == ("TL2", 0, False)
    sm.set_torque_limit(0.0)
    with pytest.raises(ConfigurationError, match=r"^torque fault limit 32768\.0 N·m × IPNM 1 does not fit"):
        sm.set_torque_limit(32768.0, 0.0, ipnm=1)
    sm.set_torque_limit(32767.0, 0.0, ipnm=1)
    assert p.writes[-2] == ("TL2", 32767, False)
    sm.set_velocity_limit(1.0, 1.0)  # a warning equal to the fault is allowed
    assert p.writes[-2:] == [("VL2", 4096, False), ("VL1", 4096, True)]

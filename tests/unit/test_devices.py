"""Device layer against a tiny scripted puck responder on a private virtual bus.

The responder (:class:`FakeBus`) is deliberately dumb: a property store per puck, answering
GETs by node id or group with the shared codec and property tables, storing SETs. It lets
these tests check the exact frames the driver sends without the emulator.
"""

from __future__ import annotations

import itertools
import threading
import time

import can
import numpy as np
import pytest

from wamctl.bus import Dispatcher
from wamctl.devices import (
    Hand,
    Puck,
    PuckGroup,
    SafetyModule,
    decode_pendant,
    encode_pendant,
)
from wamctl.devices.ft import ForceTorqueSensor
from wamctl.errors import (
    ConfigurationError,
    ControlError,
    DiscoveryError,
    ProtocolError,
    PuckTimeoutError,
    SafetyFault,
    UnsupportedPropertyError,
    WakeError,
)
from wamctl.puck import codec
from wamctl.puck.ids import Group, split_id
from wamctl.puck.properties import table_for
from wamctl.robot import ArmTransmission, LowLevelWam, arm_kind, default_j2mp, discover, wake

_counter = itertools.count()


class FakePuck:
    def __init__(self, pid, role, version, status, groups, **values):
        self.id, self.role, self.version, self.status = pid, role, version, status
        self.groups = set(groups)
        self.values = {"ROLE": role, "VERS": version, "STAT": status, **values}
        self.sets: list[tuple[str, int]] = []
        self.silent = False

    @property
    def table(self):
        return table_for(self.role, self.status, self.version)


class FakeBus:
    """Answers GET/SET from the host on a virtual channel (thread)."""

    def __init__(self, channel, pucks):
        self.pucks = {p.id: p for p in pucks}
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.log: list[can.Message] = []
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self):
        while not self._stop.is_set():
            msg = self.bus.recv(0.02)
            if msg is None:
                continue
            self.log.append(msg)
            src, dst, is_group = split_id(msg.arbitration_id)
            if src != 0:
                continue
            targets = [p for p in self.pucks.values() if (dst in p.groups if is_group else p.id == dst)]
            for p in targets:
                if p.silent:
                    continue
                self._handle(p, bytes(msg.data))

    def _handle(self, p, data):
        if len(data) == 8:  # packed torques
            p.values["_torques"] = codec.unpack_torques(data)
            return
        table = p.table
        if data[0] & 0x80:
            pid, value = codec.decode_set(data)
            if not table.has_id(pid):
                return
            name = table.by_id(pid).name
            p.sets.append((name, value))
            if name == "STAT" and value == 2:
                p.status = 2
            p.values[name] = value
            if name == "P":
                p.values["P"] = value
            return
        pid = data[0]
        if not table.has_id(pid):
            return
        prop = table.by_id(pid)
        if prop.name == "P" and p.status == 2 and (p.role & 0x1F) != 2:
            out = codec.encode_position(int(p.values.get("P", 0)))
            self._send(p.id, Group.MOTOR_POSITION, out)
            return
        if prop.name == "FT" and (p.role & 0x1F) == 6:
            self._send(p.id, Group.FT_FORCE, codec.encode_ft_force((1.0, -2.0, 10.0)))
            self._send(p.id, Group.FT_TORQUE, codec.encode_ft_torque((0.1, -0.2, 0.5)))
            return
        value = p.values.get(prop.name, 0)
        if prop.name == "STAT":
            value = p.status
        self._send(p.id, Group.OTHER, codec.encode_reply(pid, int(value), width=prop.width))

    def _send(self, src, group, data):
        self.bus.send(can.Message(arbitration_id=0x400 | src << 5 | int(group), data=data, is_extended_id=False))

    def settle(self, seconds=0.5):
        """Wait until the responder has drained what the host sent."""
        end = time.monotonic() + seconds
        n = -1
        while time.monotonic() < end and n != len(self.log):
            n = len(self.log)
            time.sleep(0.01)

    def host_frames(self, arbitration_id=None):
        return [m for m in self.log if arbitration_id is None or m.arbitration_id == arbitration_id]

    def close(self):
        self._stop.set()
        self._t.join(1)
        self.bus.shutdown()


def _wam_pucks(status=0, hand=True, ft=False, poles7=6):
    safety = FakePuck(10, 0x0002, 61, 2, (1, 2, 3), MODE=1, ZERO=0, VL1=2048, VL2=4096, TL1=4731,
                      TL2=5204, PEN=0x0D3F1249)
    ipnm = [2700, 2700, 2700, 2700, 6500, 6500, 17474]
    poles = [12, 12, 12, 12, 8, 8, poles7]
    arm = [FakePuck(i, 0x0100, 175, status, (0, 1 if i <= 4 else 2, 4), CTS=4096, IPNM=ipnm[i - 1],
                    POLES=poles[i - 1], MODE=0, P=0, PIDX=i if i <= 4 else i - 4)
           for i in range(1, 8)]
    out = [safety, *arm]
    if hand:
        out += [FakePuck(i, 0x0805, 175, status, (0, 7, 5), CTS=4096, IPNM=20000, HOLD=int(i == 14),
                         MODE=0, SG=2000, P=0) for i in range(11, 15)]
    if ft:
        out.append(FakePuck(8, 0x0006, 1, 2, (), FT=0))
    return out


@pytest.fixture
def rig():
    channel = f"test-devices-{next(_counter)}"
    fake = FakeBus(channel, _wam_pucks())
    bus = can.Bus(interface="virtual", channel=channel)
    d = Dispatcher(bus)
    yield fake, d
    d.close()
    bus.shutdown()
    fake.close()


def test_pendant_decode_example():
    s = decode_pendant(0x0D3F1249)
    assert s.faults == () and s.display == "0" and s.idle_light and not s.activate_light
    assert s.button == "NONE"
    pen = encode_pendant(torque="FAULT", display="E", button="IDLE")
    assert decode_pendant(pen).faults == ("torque",)
    assert decode_pendant(pen).display == "E"
    with pytest.raises(ProtocolError):
        decode_pendant(0)  # no bit set in any group


def test_puck_get_set_save_and_tables(rig):
    fake, d = rig
    p = Puck(d, 1)
    assert p.table.name == "universal"
    p.refresh(role=True)
    assert (p.role, p.status, p.version) == (0x0100, 0, 175)
    assert p.table.name == "monitor"
    with pytest.raises(UnsupportedPropertyError):
        p.get("CTS")
    wake([p], settle=0.0)
    assert p.awake and p.table.name.startswith("motor")
    assert p.get("CTS") == 4096
    assert p.get("IPNM") == 2700
    p.set("MT", 4000, blocking=True)
    assert fake.pucks[1].values["MT"] == 4000
    p.save("MT")
    assert fake.pucks[1].sets[-1] == ("SAVE", 43)
    with pytest.raises(ProtocolError):
        p.set("MT", 70000)  # 16-bit property
    assert p.get("P") == 0


def test_set_sends_six_bytes_like_libbarrett(rig):
    fake, d = rig
    p = Puck(d, 10)
    p.refresh(role=True)
    p.set("IFAULT", 5, blocking=True)
    frames = [bytes(m.data).hex(" ").upper() for m in fake.host_frames(0x00A)]
    assert "B7 00 05 00 00 00" in frames
    # the blocking set is followed by GET STAT
    assert frames[frames.index("B7 00 05 00 00 00") + 1] == "05"


def test_get_timeout_names_puck_and_property(rig):
    fake, d = rig
    p = Puck(d, 10)
    p.refresh(role=True)
    fake.pucks[10].silent = True
    with pytest.raises(PuckTimeoutError) as ei:
        p.get("MODE", timeout=0.005, retries=1)
    assert ei.value.puck == 10 and ei.value.prop == "MODE"
    assert "2 attempt" in str(ei.value)


def test_discovery_one_id_at_a_time_safety_first(rig):
    fake, d = rig
    inv = discover(d, window=0.01)
    assert list(inv.pucks) == [10, 1, 2, 3, 4, 5, 6, 7, 11, 12, 13, 14]
    assert inv.safety and inv.hand and not inv.ft
    # never a broadcast: every probe went to a node id, the first to the safety puck
    first = fake.host_frames()[0]
    assert first.arbitration_id == 0x00A and bytes(first.data) == b"\x05"
    assert not any(m.arbitration_id & 0x400 for m in fake.host_frames())
    assert arm_kind(inv, wake_one=lambda p: wake([p], settle=0.0)) == "wam7w"
    assert inv.pucks[7].awake and not inv.pucks[6].awake
    assert inv.as_dict()["pucks"][0] == {"id": 10, "role": "SAFETY", "role_word": 2,
                                         "status": "READY", "version": 61}


def test_gimbals_and_bad_arm():
    channel = f"test-devices-{next(_counter)}"
    pucks = [p for p in _wam_pucks(poles7=8, hand=False)]
    fake = FakeBus(channel, pucks)
    bus = can.Bus(interface="virtual", channel=channel)
    d = Dispatcher(bus)
    try:
        inv = discover(d)
        assert arm_kind(inv, wake_one=lambda p: wake([p], settle=0.0)) == "wam7g"
        del inv.pucks[5]
        with pytest.raises(DiscoveryError):
            arm_kind(inv)
    finally:
        d.close()
        bus.shutdown()
        fake.close()


def test_wake_error_when_a_puck_stays_down(rig):
    fake, d = rig
    p = Puck(d, 2)
    p.refresh(role=True)
    fake.pucks[2].silent = True
    with pytest.raises(WakeError, match="puck 2"):
        wake([p], settle=0.0, check_window=0.005)


def test_wake_spacing_one_at_a_time(rig):
    fake, d = rig
    pucks = [Puck(d, i) for i in (1, 2, 3)]
    for p in pucks:
        p.refresh(role=True)
    t0 = time.monotonic()
    wake(pucks, spacing=0.01, settle=0.02)
    assert time.monotonic() - t0 >= 0.05
    wakes = [m for m in fake.host_frames() if bytes(m.data) == codec.encode_set(5, 2)]
    assert [m.arbitration_id for m in wakes] == [1, 2, 3]
    assert all(p.awake for p in pucks)


def test_safety_limits_si_and_startup(rig):
    fake, d = rig
    p = Puck(d, 10)
    p.refresh(role=True)
    s = SafetyModule(p, config_spacing=0.0)
    lim = s.limits()
    assert lim.velocity_fault == 1.0 and lim.velocity_warning == 0.5
    assert lim.torque_fault == pytest.approx(5204 / 2700)
    s.set_velocity_limit(1.5)
    s.set_torque_limit(3.0)
    frames = [bytes(m.data).hex(" ").upper() for m in fake.host_frames(0x00A)]
    for f in ("AE 00 00 18 00 00", "AD 00 99 15 00 00", "B0 00 A4 1F 00 00", "AF 00 7A 1C 00 00"):
        assert f in frames
    s.load_default_limits()
    sets = fake.pucks[10].sets[-8:]
    assert sets == [("DEF", 45), ("LOAD", 45), ("DEF", 46), ("LOAD", 46),
                    ("DEF", 47), ("LOAD", 47), ("DEF", 48), ("LOAD", 48)]
    with pytest.raises(ConfigurationError):
        s.set_mode(2)
    assert s.mode() == 1
    assert not s.is_zeroed()


def test_safety_fault_reasons(rig):
    fake, d = rig
    p = Puck(d, 10)
    p.refresh(role=True)
    s = SafetyModule(p)
    fake.pucks[10].values["PEN"] = encode_pendant(torque="FAULT", idle_light=True)
    f = s.fault(1)
    assert isinstance(f, SafetyFault) and f.code == "torque" and "TL2 = 5204" in f.reason
    assert s.fault(0).code == "estop"
    fake.pucks[10].values["PEN"] = encode_pendant()
    assert s.fault(1).code == "idle"


def _arm(d, fake, poll_safety=True):
    pucks = [Puck(d, i) for i in range(1, 8)]
    for p in pucks:
        p.refresh(role=True)
    wake(pucks, settle=0.0)
    sp = Puck(d, 10)
    sp.refresh(role=True)
    safety = SafetyModule(sp, config_spacing=0.0)
    tr = ArmTransmission(default_j2mp("wam7w"), [p.get("CTS") for p in pucks], [p.get("IPNM") for p in pucks])
    return LowLevelWam(d, pucks, tr, safety=safety, poll_safety=poll_safety, home=[0, -2, 0, 3.13, 0, 0, 0])


def test_low_level_define_position_and_read_home(rig):
    fake, d = rig
    wam = _arm(d, fake)
    counts = wam.define_position(wam.home)
    assert counts.tolist() == [0, -36833, 36832, -36728, 0, 0, 0]
    # the SET P frames of spec §5.6, each to its node id
    setp = {m.arbitration_id: bytes(m.data).hex(" ").upper() for m in fake.host_frames()
            if len(m.data) == 6 and m.data[0] == 0xB0 and m.arbitration_id <= 7}
    assert setp[2] == "B0 00 1F 70 FF FF" and setp[3] == "B0 00 E0 8F 00 00"
    assert setp[4] == "B0 00 88 70 FF FF"
    s_sets = [n for n, _ in fake.pucks[10].sets]
    assert s_sets[-2:] == ["IFAULT", "ZERO"]
    assert ("MODE", 0) in fake.pucks[1].sets
    r = wam.update(timeout=0.05)
    assert r.n_missing == 0 and r.safety_mode == 1
    one_count = np.abs(wam.transmission.p2jp).sum(axis=1)
    assert np.all(np.abs(r.q - wam.home) <= one_count)


def test_low_level_torque_frames_and_nan(rig):
    fake, d = rig
    wam = _arm(d, fake)
    wam.command_torques(np.array([0, 5, 0, 2, 0, 0, 0.5]))
    fake.settle()
    f1 = [bytes(m.data).hex(" ").upper() for m in fake.host_frames(0x401)][-1]
    f2 = [bytes(m.data).hex(" ").upper() for m in fake.host_frames(0x402)][-1]
    assert f1 == "AA 00 00 0E EF C4 7E D4" and f2 == "AA 00 00 00 0F 6D 80 00"
    assert wam.last_puck_torques.tolist() == [0, 238, -239, -300, 0, 0, -586]
    n = len(fake.host_frames(0x401))
    with pytest.raises(ControlError):
        wam.command_torques(np.array([0, np.nan, 0, 0, 0, 0, 0]))
    with pytest.raises(ControlError):
        wam.command_torques(np.zeros(6))
    fake.settle()
    assert len(fake.host_frames(0x401)) == n


def test_low_level_missing_joint_keeps_value_and_safety_check(rig):
    fake, d = rig
    wam = _arm(d, fake)
    fake.pucks[3].values["P"] = 1000
    r = wam.update(timeout=0.05)
    q3 = r.q.copy()
    fake.pucks[3].silent = True
    fake.pucks[3].values["P"] = 5000
    r = wam.update(timeout=0.01)
    assert r.n_missing == 1 and r.missing[2] and r.counts[2] == 1000
    assert np.array_equal(r.q, q3)
    fake.pucks[3].silent = False
    # ACTIVE then IDLE with a torque fault → SafetyFault from check_safety
    fake.pucks[10].values["MODE"] = 2
    wam.check_safety(wam.update(timeout=0.05))
    assert wam.armed
    fake.pucks[10].values["MODE"] = 1
    fake.pucks[10].values["PEN"] = encode_pendant(torque="FAULT")
    with pytest.raises(SafetyFault) as ei:
        wam.check_safety(wam.update(timeout=0.05))
    assert ei.value.code == "torque"
    assert wam.safe_stop()


def test_group_get_and_verify(rig):
    fake, d = rig
    pucks = [Puck(d, i) for i in range(1, 8)]
    for p in pucks:
        p.refresh(role=True)
    wake(pucks, settle=0.0)
    g = PuckGroup(4, pucks)
    assert g.get("CTS") == {i: 4096 for i in range(1, 8)}
    g.verify(("P", "T"))
    fake.pucks[5].silent = True
    with pytest.raises(PuckTimeoutError, match=r"\[5\]"):
        g.get("MODE", timeout=0.005, retries=0)


def test_hand_commands(rig):
    fake, d = rig
    pucks = [Puck(d, i) for i in range(11, 15)]
    for p in pucks:
        p.refresh(role=True)
    wake(pucks, settle=0.0)
    h = Hand(pucks, poll=0.001)
    assert h.has_strain
    assert h.counts_per_rad[0] == pytest.approx(81487.3, abs=0.1)
    assert h.counts_per_rad[3] == pytest.approx(11408.2, abs=0.1)
    h.close(wait=False)
    fake.settle()
    assert [bytes(m.data).hex(" ").upper() for m in fake.host_frames(0x405)][-1] == "9D 00 12 00 00 00"
    h.open(digits=1, wait=True, timeout=1.0)  # fake pucks stay IDLE: done at once
    assert fake.pucks[11].sets[-1] == ("CMD", 20)
    h.move_to([1.0, 1.0, 1.0, 0.5], wait=False)
    fake.settle()
    assert fake.pucks[11].values["E"] == 81487 and fake.pucks[14].values["E"] == 5704
    assert h.strain_gauges().tolist() == [2000] * 4
    fake.pucks[12].values["P"] = 81487
    assert h.positions()[1] == pytest.approx(1.0, abs=1e-4)
    h.command_torques([1.0, 0, 0, 0])
    fake.settle()
    assert codec.unpack_torques(bytes(fake.host_frames(0x405)[-1].data))[0] == 160
    with pytest.raises(ControlError):
        h.command_torques([np.nan, 0, 0, 0])


def test_ft_sensor():
    channel = f"test-devices-{next(_counter)}"
    fake = FakeBus(channel, _wam_pucks(ft=True, hand=False))
    bus = can.Bus(interface="virtual", channel=channel)
    d = Dispatcher(bus)
    try:
        p = Puck(d, 8)
        p.refresh(role=True)
        ft = ForceTorqueSensor(p)
        ft.tare()
        assert fake.pucks[8].sets[-1] == ("FT", 0)
        assert ft.read() == pytest.approx([1.0, -2.0, 10.0, 0.1, -0.2, 0.5], abs=1e-3)
    finally:
        d.close()
        bus.shutdown()
        fake.close()

"""The dispatcher tap sees every frame; a lockstep gravity-comp session recorded end to end."""

from __future__ import annotations

import itertools
import os

import can
import numpy as np
import pytest

from wamctl.bus import Dispatcher, open_bus
from wamctl.record import RecordingWriter, read_recording
from wamctl.record import topics as T

pytestmark = pytest.mark.timeout(120)

_n = itertools.count()


def _channel() -> str:
    return f"tap-{os.getpid()}-{next(_n)}"


def test_tap_sees_every_frame_sent_and_received_in_both_read_modes():
    ch = _channel()
    bus = can.Bus(interface="virtual", channel=ch, receive_own_messages=False)
    peer = can.Bus(interface="virtual", channel=ch)
    d = Dispatcher(bus, poll=0.01)
    seen = []
    try:
        d.set_tap(lambda t, msg, direction: seen.append((t, msg.arbitration_id, bytes(msg.data),
                                                         direction)))
        d.send(can.Message(arbitration_id=0x001, data=b"\x01", is_extended_id=False))
        assert peer.recv(1.0).arbitration_id == 0x001
        # a reply to a waiter (reader thread) and an unsolicited frame (counted, still tapped)
        w = d.expect([(1, 3)])
        peer.send(can.Message(arbitration_id=0x423, data=b"\x02\x03", is_extended_id=False))
        w.wait(1.0)
        peer.send(can.Message(arbitration_id=0x540, data=b"\x04", is_extended_id=False))
        with d.inline():  # the control thread reads the bus itself
            w = d.expect([(2, 3)])
            d.send(can.Message(arbitration_id=0x004, data=b"", is_extended_id=False))
            peer.send(can.Message(arbitration_id=0x443, data=b"\x05", is_extended_id=False))
            w.wait(1.0)
        for _ in range(100):
            if len(seen) >= 5:
                break
            d.wait_idle(0.01)
        assert [(s[1], s[2], s[3]) for s in seen] == [
            (0x001, b"\x01", "tx"), (0x423, b"\x02\x03", "rx"), (0x540, b"\x04", "rx"),
            (0x004, b"", "tx"), (0x443, b"\x05", "rx")]
        assert all(isinstance(s[0], float) for s in seen)
        assert [s[0] for s in seen] == sorted(s[0] for s in seen)
        d.set_tap(None)
        d.send(can.Message(arbitration_id=0x002, data=b"", is_extended_id=False))
        peer.send(can.Message(arbitration_id=0x463, data=b"", is_extended_id=False))
        d.wait_idle(0.05)
        assert len(seen) == 5
    finally:
        d.close()
        bus.shutdown()
        peer.shutdown()


def test_failed_sends_are_not_tapped():
    class Refusing(can.BusABC):
        def __init__(self):
            super().__init__(channel="x")

        def send(self, msg, timeout=None):
            raise can.CanOperationError("Transmit buffer full")

        def _recv_internal(self, timeout):
            return None, False

    from wamctl.errors import BusError

    d = Dispatcher(Refusing(), poll=0.01)
    seen = []
    d.set_tap(lambda *a: seen.append(a))
    try:
        with pytest.raises(BusError):
            d.send(can.Message(arbitration_id=1, data=b""))
        assert seen == []
    finally:
        d.close()


def test_lockstep_gravity_comp_recorded_with_every_can_frame(tmp_path):
    from wamctl.control import LockstepClock
    from wamctl.control.apps import run_gravity_compensation
    from wamctl.dynamics import WamDynamics
    from wamctl.robot import connect
    from wamctl.simulation import SimServer

    server = SimServer(f"virtual:{_channel()}", lockstep=True, seed=2).start()
    bus = open_bus(server.channel)
    d = Dispatcher(bus)
    dyn = WamDynamics()
    path = tmp_path / "gc.mcap"
    try:
        robot = connect(d, wake_settle=0.05, ft=False)
        w = RecordingWriter(path, {"robot": robot.kind})
        frames_before = d.frames_received
        d.set_tap(w.can_tap)
        quat = np.array([0.0, 0.0, 0.0, 1.0])

        def on_tick(st):
            pose = dyn.tool_pose(st.q)
            w.tick(st.t, st.q, st.dq, st.command, pose[:3, 3], quat)

        res = run_gravity_compensation(robot.wam, seconds=0.5, clock=LockstepClock(),
                                       dynamics=dyn, on_tick=on_tick)
        d.set_tap(None)
        rx = d.frames_received - frames_before
        summary = w.close()
    finally:
        d.close()
        bus.shutdown()
        server.stop()
    assert summary["dropped"]["total"] == 0 and summary["samples"] == res["ticks"]
    rec = read_recording(path)
    assert rec.n_samples == res["ticks"] and not rec.truncated
    np.testing.assert_allclose(np.diff(rec.times), 0.002, atol=1e-9)
    tx = int(rec.can.tx.sum())
    assert len(rec.can) - tx == rx  # every received frame
    assert tx >= 3 * res["ticks"]  # GET P, (MODE poll,) two torque frames per tick
    assert rec.metadata["robot"] == "wam7w"
    assert rec.counts[T.TOOL_POSE] == rec.n_samples
    assert np.all(np.abs(rec.position[:, 2]) > 0)  # forward kinematics reached the file

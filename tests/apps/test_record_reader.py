"""Reading recordings: bad files, torn files, load_demonstration, ``wamctl record info``."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from mcap.writer import CompressionType, Writer

from wamctl.errors import RecordingError, WamError
from wamctl.record import RecordingWriter, load_demonstration, read_recording, recording_info
from wamctl.record import topics as T

pytestmark = pytest.mark.timeout(120)


def _quat_z(angle):
    return np.array([0.0, 0.0, np.sin(angle / 2), np.cos(angle / 2)])


@pytest.fixture(scope="module")
def demo_file(tmp_path_factory):
    """0.0-1.0 s at 500 Hz; start at 0.1, MP marks at 0.2 (reach) and 0.5 (grasp), stop at 0.8;
    hand at 50 Hz from 0.3 s; a tracked box from 0.0 s; the quaternion's sign flips every tick."""
    path = tmp_path_factory.mktemp("demo") / "demo.mcap"
    w = RecordingWriter(path, {"robot": "wam7w"})
    for k in range(501):
        t = k * 0.002
        q = np.full(7, t)
        quat = _quat_z(t) * (-1) ** k
        w.tick(t, q, q, q, np.array([t, 0, 0]), quat)
        if k == 50:
            w.event(t, "start")
        if k == 100:
            w.mp(t, "reach")
        if k == 250:
            w.mp(t, "grasp")
        if k == 400:
            w.event(t, "stop")
        if k >= 150 and k % 10 == 0:
            w.hand(t, np.full(4, t), np.full(3, -t))
        if k % 5 == 0:
            w.tracker(t, {"box": np.r_[t, 1.0, 2.0, 0, 0, 0, 1]})
    w.close()
    return path


def test_load_demonstration_labels_and_channels(demo_file):
    d = load_demonstration(demo_file)
    t = d.time
    # the start … stop span, samples before the first MP mark dropped
    assert t[0] == pytest.approx(0.2) and t[-1] == pytest.approx(0.8)
    assert d.n_samples == 301
    assert d.label_sequence() == ["reach", "grasp"]
    assert t[d.transition_points()[0]] == pytest.approx(0.5)  # the MP at or before the sample
    assert set(d.channels) == {"tool_position", "tool_orientation", "joint_angles", "hand",
                               "strain", "object:box"}
    np.testing.assert_allclose(d.channel("tool_position")[:, 0], t)
    np.testing.assert_allclose(d.channel("joint_angles"), np.repeat(t[:, None], 7, axis=1))
    quat = d.channel("tool_orientation")
    assert np.all(np.einsum("ij,ij->i", quat[1:], quat[:-1]) > 0)  # sign made continuous
    np.testing.assert_allclose(np.abs(quat), np.abs(np.array([_quat_z(x) for x in t])))
    hand = d.channel("hand")[:, 0]
    held = np.maximum(np.floor(np.round(t / 0.002) / 10) * 10 * 0.002, 0.3)  # hold; first before
    np.testing.assert_allclose(hand, held, atol=1e-12)
    np.testing.assert_allclose(d.channel("strain")[:, 0], -held, atol=1e-12)
    box = d.channel("object:box")
    np.testing.assert_allclose(box[:, 0], np.floor(np.round(t / 0.002) / 5) * 5 * 0.002)
    assert box.shape == (301, 7)
    assert d.name == "demo" and d.meta["complete"] and not d.meta["truncated"]


def test_load_demonstration_decimates_and_names(demo_file):
    d = load_demonstration(demo_file, every=4, name="trial")
    # ticks 50..400 in the span, every 4th from the start (50, 54, ...), those from 0.2 s kept (102, ...)
    assert d.name == "trial" and d.n_samples == 75 and d.time[0] == pytest.approx(0.204)
    assert np.allclose(np.diff(d.time), 0.008)
    assert d.label_sequence() == ["reach", "grasp"]
    with pytest.raises(RecordingError, match="every"):
        load_demonstration(demo_file, every=0)
    with pytest.raises(RecordingError, match="demonstration 1"):
        load_demonstration(demo_file, index=1)


def test_load_demonstration_needs_start_and_labels(tmp_path):
    q = np.zeros(7)
    p = tmp_path / "nostart.mcap"
    with RecordingWriter(p, {}) as w:
        for k in range(10):
            w.tick(k * 0.002, q, q, q, np.zeros(3), np.array([0, 0, 0, 1.0]))
        w.mp(0.0, "a")
    with pytest.raises(RecordingError, match=r"nostart\.mcap.*'start'"):
        load_demonstration(p)
    p2 = tmp_path / "nolabel.mcap"
    with RecordingWriter(p2, {}) as w:
        w.event(0.0, "start")
        for k in range(10):
            w.tick(k * 0.002, q, q, q, np.zeros(3), np.array([0, 0, 0, 1.0]))
    with pytest.raises(RecordingError, match=r"nolabel\.mcap.*/teach/mp"):
        load_demonstration(p2)
    d = None
    p3 = tmp_path / "nohand.mcap"
    with RecordingWriter(p3, {}) as w:
        w.event(0.0, "start")
        w.mp(0.0, 3)
        for k in range(10):
            w.tick(k * 0.002, q, q, q, np.zeros(3), np.array([0, 0, 0, 1.0]))
    d = load_demonstration(p3)  # no stop: to the end; no hand topic: no hand channels
    assert d.n_samples == 10 and not d.meta["complete"]
    assert set(d.channels) == {"tool_position", "tool_orientation", "joint_angles"}
    assert d.label_sequence() == [3]


def _torn_copy(src, dst, fraction):
    data = src.read_bytes()
    dst.write_bytes(data[: int(len(data) * fraction)])
    return dst


def test_a_torn_file_reads_up_to_its_last_whole_record(demo_file, tmp_path):
    full = read_recording(demo_file)
    torn = read_recording(_torn_copy(demo_file, tmp_path / "torn.mcap", 0.5))
    assert torn.truncated and torn.torn and torn.state is None
    assert 0 < torn.n_samples < full.n_samples
    np.testing.assert_array_equal(torn.q, full.q[: torn.n_samples])
    assert torn.duration_s == pytest.approx(full.times[torn.n_samples - 1])
    info = recording_info(tmp_path / "torn.mcap")
    assert info["truncated"] and info["topics"][T.JOINT_STATE]["count"] == torn.n_samples


def _write_mcap(path, topic, messages, *, encoding="json", schema_name=None):
    with open(path, "wb") as f:
        w = Writer(f, use_chunking=False, compression=CompressionType.NONE)
        w.start()
        name, schema = T.schemas(7)[topic]
        sid = w.register_schema(schema_name or name, "jsonschema", T.schema_bytes(schema))
        cid = w.register_channel(topic, encoding, sid)
        for k, m in enumerate(messages):
            w.add_message(cid, k * 2_000_000, json.dumps(m).encode(), k * 2_000_000)
        w.finish()
    return path


GOOD_JS = {"q": [0.0] * 7, "dq": [0.0] * 7, "tau": [0.0] * 7}


@pytest.mark.parametrize("make, match", [
    (lambda p: p.write_bytes(b""), "empty"),
    (lambda p: p.write_bytes(np.random.default_rng(3).bytes(4096)), "not an MCAP"),
    (lambda p: p.write_bytes(b"\x89MCAP0\r\n"), "not an MCAP"),
    (lambda p: p.write_text("timestamp,q0\n0,1\n"), "not an MCAP"),
    (lambda p: _write_mcap(p, T.JOINT_STATE, [GOOD_JS, {"q": [0.0] * 7, "tau": [0.0] * 7}]),
     r"/wam/joint_state message 1 has no field 'dq'"),
    (lambda p: _write_mcap(p, T.JOINT_STATE, [{"q": [0.0] * 6, "dq": [0.0] * 6, "tau": [0] * 7}]),
     r"/wam/joint_state field 'q'|different lengths"),
    (lambda p: _write_mcap(p, T.TOOL_POSE, [{"position": [0, 0], "quaternion": [0, 0, 0, 1]}]),
     r"/wam/tool_pose field 'position' has shape"),
    (lambda p: _write_mcap(p, T.CAN, [{"id": 1, "data": "zz", "dir": "tx"}]), r"/can/frames"),
    (lambda p: _write_mcap(p, T.CAN, [{"id": 1, "data": "00", "dir": "up"}]), r"'dir'"),
    (lambda p: _write_mcap(p, T.MP, [{"label": None}]), r"/teach/mp message 0 field 'label'"),
    (lambda p: _write_mcap(p, T.EVENT, [{"name": "start"}]), r"/teach/event.*'event'"),
    (lambda p: _write_mcap(p, T.JOINT_STATE, [GOOD_JS], encoding="cbor"), r"encoding 'cbor'"),
    (lambda p: _write_mcap(p, T.JOINT_STATE, [GOOD_JS], schema_name="other.Type"),
     r"schema 'other.Type'"),
])
def test_bad_files_raise_recording_error_naming_the_file(tmp_path, make, match):
    p = tmp_path / "bad_input.mcap"
    make(p)
    with pytest.raises(RecordingError, match=match) as ei:
        read_recording(p)
    assert "bad_input.mcap" in str(ei.value)
    assert isinstance(ei.value, WamError) and isinstance(ei.value, ValueError)


def test_missing_file_is_a_recording_error(tmp_path):
    with pytest.raises(RecordingError, match="nothing.mcap"):
        recording_info(tmp_path / "nothing.mcap")


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "wamctl", "record", *args],
                          capture_output=True, text=True, timeout=60)


def test_cli_record_info(demo_file, tmp_path):
    r = _cli("info", str(demo_file), "--json")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["truncated"] is False and info["topics"][T.JOINT_STATE]["count"] == 501
    assert info["topics"][T.JOINT_STATE]["rate_hz"] == pytest.approx(500.0)
    assert info["metadata"] == {"robot": "wam7w"}
    torn = _torn_copy(demo_file, tmp_path / "torn.mcap", 0.4)
    r = _cli("info", str(torn))
    assert r.returncode == 0, r.stderr
    assert "TRUNCATED" in r.stdout and "/wam/joint_state" in r.stdout
    r = _cli("info", str(torn), "--json")
    info = json.loads(r.stdout)
    assert info["truncated"] is True and 0 < info["duration_s"] < 1.0
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not a recording at all")
    r = _cli("info", str(junk))
    assert r.returncode == 3 and r.stdout == ""
    assert r.stderr.count("\n") == 1 and "junk.mcap" in r.stderr and "Traceback" not in r.stderr
    r = _cli("info", str(junk), "--json")
    assert r.returncode == 3 and json.loads(r.stdout)["error"] == "RecordingError"

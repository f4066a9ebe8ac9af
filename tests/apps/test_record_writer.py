"""RecordingWriter → MCAP → read_recording: every topic and field, schemas, refusals, drops."""

from __future__ import annotations

import json
import os
import signal
import time

import numpy as np
import pytest
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from wamctl.errors import ConfigurationError
from wamctl.record import RecordingWriter, read_recording, recording_info
from wamctl.record import topics as T

pytestmark = pytest.mark.timeout(120)

META = {
    "robot": {"kind": "wam7w", "pucks": [1, 2, 3, 4, 5, 6, 7], "firmware": {"1": 175}},
    "zero_offsets": np.arange(7) * 0.5,
    "mp_library": {"primitives": [{"label": "reach"}]},
    "software": "wamctl 0.1.0",
    "note": "3",  # a string that looks like JSON stays a string
}


def _script(rng: np.random.Generator, n: int = 300):
    """What the fake session records: arrays and rare records, with exact expected values."""
    t = np.arange(n) * 0.002 + 1.0
    q, dq, tau = rng.normal(size=(3, n, 7))
    pos = rng.normal(size=(n, 3))
    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    hand_t = t[::10]
    hand_p, hand_s = rng.normal(size=(len(hand_t), 4)), rng.normal(size=(len(hand_t), 3))
    can = [(t[k] + 0.0001 * j, int(rng.integers(0, 0x800)),
            bytes(rng.integers(0, 256, size=int(rng.integers(0, 9)), dtype=np.uint8)),
            "tx" if j % 3 == 0 else "rx") for k in range(n) for j in range(4)]
    tracker_t = t[::20]
    box = rng.normal(size=(len(tracker_t), 7))
    cup = rng.normal(size=(len(tracker_t), 7))
    return dict(t=t, q=q, dq=dq, tau=tau, pos=pos, quat=quat, hand_t=hand_t, hand_p=hand_p,
                hand_s=hand_s, can=can, tracker_t=tracker_t, box=box, cup=cup)


def _stop(pid):
    """SIGSTOP ``pid`` and wait until the kernel reports it stopped (state T)."""
    os.kill(pid, signal.SIGSTOP)
    for _ in range(2000):
        with open(f"/proc/{pid}/stat") as f:
            if f.read().rsplit(") ", 1)[1].startswith(("T", "t")):
                return
        time.sleep(0.001)
    raise AssertionError(f"process {pid} did not stop")


def _record(path, s, **kw):
    w = RecordingWriter(path, META, **kw)
    w.event(s["t"][0], "start", user="tester", trial=1)
    ci = 0
    for k, t in enumerate(s["t"]):
        while ci < len(s["can"]) and s["can"][ci][0] < t + 0.002 - 1e-9:
            w.can_frame(*s["can"][ci])
            ci += 1
        w.tick(t, s["q"][k], s["dq"][k], s["tau"][k], s["pos"][k], s["quat"][k])
        if k == 0:
            w.mp(t, "reach")
        if k == 150:
            w.mp(t, "grasp")
            w.event(t, "hand_close", force=[1.0, 2.0])
        if k % 10 == 0:
            w.hand(t, s["hand_p"][k // 10], s["hand_s"][k // 10])
        if k % 20 == 0:
            w.tracker(t, {"box": s["box"][k // 20], "cup": s["cup"][k // 20]})
    w.event(s["t"][-1], "stop")
    return w, w.close()


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "session.mcap"
    s = _script(np.random.default_rng(7))
    _, summary = _record(path, s)
    return path, s, summary


def test_round_trip_every_topic_and_field(recorded):
    path, s, summary = recorded
    assert summary["state"] == "closed" and summary["error"] is None
    assert summary["samples"] == 300 and summary["dropped"]["total"] == 0
    assert summary["duration_s"] == pytest.approx(s["t"][-1] - s["t"][0])
    assert summary["bytes"] == os.path.getsize(path)
    r = read_recording(path)
    assert not r.truncated and r.state == "closed" and not r.torn
    np.testing.assert_array_equal(r.times, np.round(s["t"] * 1e9) / 1e9)
    for a, b in ((r.q, s["q"]), (r.dq, s["dq"]), (r.tau, s["tau"]), (r.position, s["pos"]),
                 (r.quaternion, s["quat"]), (r.hand_position, s["hand_p"]),
                 (r.hand_strain, s["hand_s"])):
        np.testing.assert_array_equal(a, b)  # JSON floats round-trip exactly
    np.testing.assert_array_equal(r.pose_times, r.times)
    np.testing.assert_allclose(r.hand_times, s["hand_t"], atol=1e-9)
    assert [lab for _, lab in r.mp] == ["reach", "grasp"]
    assert r.mp[1][0] == pytest.approx(s["t"][150])
    assert [(e[1], e[2]) for e in r.events] == [
        ("start", {"user": "tester", "trial": 1}), ("hand_close", {"force": [1.0, 2.0]}),
        ("stop", {})]
    assert len(r.can) == len(s["can"])
    order = np.argsort([c[0] for c in s["can"]], kind="stable")
    want = [s["can"][i] for i in order]
    got = sorted(zip(r.can.times, r.can.ids, r.can.data, r.can.tx, strict=True),
                 key=lambda x: x[0])
    for (t, aid, data, d), (gt, gid, gdata, gtx) in zip(want, got, strict=True):
        assert gt == pytest.approx(t, abs=1e-9)
        assert (gid, gdata, gtx) == (aid, data, d == "tx")
    assert sorted(r.tracker) == ["box", "cup"]
    np.testing.assert_array_equal(r.tracker["box"][1], s["box"])
    np.testing.assert_array_equal(r.tracker["cup"][1], s["cup"])
    np.testing.assert_allclose(r.tracker["cup"][0], s["tracker_t"], atol=1e-9)
    assert r.metadata == {**META, "zero_offsets": (np.arange(7) * 0.5).tolist()}
    assert r.info["format"] == T.FORMAT and r.info["n_dof"] == 7
    assert r.counts[T.JOINT_STATE] == r.counts[T.TOOL_POSE] == 300


def test_file_layout_log_times_and_metadata_first(recorded):
    """Stock stream reader: metadata before any message, log = publish = sample time, json."""
    path, s, _ = recorded
    seen_message = False
    metadata_names = []
    channels = {}
    times: dict[str, list[int]] = {}
    with open(path, "rb") as f:
        for rec in StreamReader(f).records:
            if isinstance(rec, Metadata):
                assert not seen_message
                metadata_names.append(rec.name)
            elif isinstance(rec, Channel):
                channels[rec.id] = rec
                assert rec.message_encoding == "json"
            elif isinstance(rec, Message):
                seen_message = True
                assert rec.log_time == rec.publish_time
                times.setdefault(channels[rec.channel_id].topic, []).append(rec.log_time)
    assert metadata_names[:2] == ["wamctl", "wamctl.recording"]
    assert times[T.JOINT_STATE] == [round(t * 1e9) for t in s["t"]]
    assert set(times) >= {T.JOINT_STATE, T.TOOL_POSE, T.HAND, T.MP, T.EVENT, T.CAN, T.TRACKER,
                          T.STATUS}


_KEYWORDS = {"$schema", "title", "type", "properties", "required", "additionalProperties",
             "items", "minItems", "maxItems", "description", "enum", "minimum", "pattern"}
_TYPES = {"object", "array", "string", "integer", "number", "boolean", "null"}


def _check_schema(s, where="$"):
    """The JSON Schema (draft-07) rules the recording schemas rely on, checked structurally."""
    assert isinstance(s, dict), where
    assert set(s) <= _KEYWORDS, (where, set(s) - _KEYWORDS)
    if "type" in s:
        types = [s["type"]] if isinstance(s["type"], str) else s["type"]
        assert types and set(types) <= _TYPES, where
    for k in ("minItems", "maxItems"):
        if k in s:
            assert isinstance(s[k], int) and s[k] >= 0, where
    if "required" in s:
        assert len(set(s["required"])) == len(s["required"])
        assert set(s["required"]) <= set(s.get("properties", {})), where
    for k, sub in s.get("properties", {}).items():
        _check_schema(sub, f"{where}.{k}")
    if isinstance(s.get("additionalProperties"), dict):
        _check_schema(s["additionalProperties"], f"{where}.*")
    if "items" in s:
        _check_schema(s["items"], f"{where}[]")
    if "pattern" in s:
        import re

        re.compile(s["pattern"])


def test_schemas_are_json_schema_and_every_message_conforms(recorded):
    path, _, _ = recorded
    schemas, channels, n = {}, {}, 0
    with open(path, "rb") as f:
        for rec in StreamReader(f).records:
            if isinstance(rec, Schema):
                assert rec.encoding == "jsonschema"
                schemas[rec.id] = json.loads(rec.data)
                assert schemas[rec.id]["$schema"].startswith("http://json-schema.org/draft-07")
                _check_schema(schemas[rec.id])
                assert rec.name == schemas[rec.id]["title"]
            elif isinstance(rec, Channel):
                assert rec.schema_id in schemas
                channels[rec.id] = schemas[rec.schema_id]
            elif isinstance(rec, Message):
                T.validate(json.loads(rec.data), channels[rec.channel_id])
                n += 1
    assert n > 1500


def test_the_schema_check_rejects_bad_messages():
    sch = T.schemas(7)
    T.validate({"q": [0.0] * 7, "dq": [0.0] * 7, "tau": [0] * 7}, sch[T.JOINT_STATE][1])
    bad = [
        (T.JOINT_STATE, {"q": [0.0] * 6, "dq": [0.0] * 7, "tau": [0.0] * 7}, "minItems"),
        (T.JOINT_STATE, {"q": [0.0] * 7, "dq": [0.0] * 7}, "tau"),
        (T.CAN, {"id": 5, "data": "0g", "dir": "tx"}, "match"),
        (T.CAN, {"id": 5, "data": "00", "dir": "up"}, "one of"),
        (T.MP, {"label": True}, "expected"),
        (T.TRACKER, {"objects": {"box": {"position": [0, 0, 0]}}}, "quaternion"),
        (T.TOOL_POSE, {"position": [0, 0, 0], "quaternion": [0, 0, 0, 1], "x": 1}, "unexpected"),
    ]
    for topic, msg, why in bad:
        with pytest.raises(ValueError, match=why):
            T.validate(msg, sch[topic][1])


def test_refuses_to_overwrite_and_reports_bad_directories(tmp_path):
    p = tmp_path / "exists.mcap"
    p.write_bytes(b"precious")
    with pytest.raises(ConfigurationError, match="exists.mcap"):
        RecordingWriter(p, {})
    assert p.read_bytes() == b"precious"
    with pytest.raises(ConfigurationError, match="no_such_dir"):
        RecordingWriter(tmp_path / "no_such_dir" / "x.mcap", {})
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if os.access(ro, os.W_OK):  # root ignores the mode bits
            pytest.skip("running as root: a read-only directory is writable")
        with pytest.raises(ConfigurationError, match="ro"):
            RecordingWriter(ro / "x.mcap", {})
    finally:
        ro.chmod(0o700)


def test_metadata_and_events_must_be_json(tmp_path):
    with pytest.raises(ConfigurationError, match="'robot'"):
        RecordingWriter(tmp_path / "a.mcap", {"robot": object()})
    assert not (tmp_path / "a.mcap").exists() or (tmp_path / "a.mcap").stat().st_size == 0
    with RecordingWriter(tmp_path / "b.mcap", {}) as w:
        with pytest.raises(ConfigurationError, match="bad"):
            w.event(0.0, "bad", what=object())


def test_drops_are_counted_never_blocking_and_written(tmp_path):
    """The writer process stopped (SIGSTOP): ticks are dropped and counted, the file says so."""
    p = tmp_path / "drops.mcap"
    w = RecordingWriter(p, {}, capacity_ticks=16, block_ticks=4)  # 4 slots of 4 ticks
    q = np.zeros(7)
    _stop(w.writer_pid)
    try:
        for k in range(100):
            w.tick(k * 0.002, q, q, q, np.zeros(3), np.array([0, 0, 0, 1.0]))
            w.can_frame(k * 0.002, 0x10, b"\x01", "tx")
    finally:
        os.kill(w.writer_pid, signal.SIGCONT)
    assert w.samples == 16 and w.dropped_by_kind["tick"] == 84
    assert w.dropped_by_kind["can"] > 0
    for _ in range(2000):  # wait (on a condition, not a time) for the ring to drain
        if w.flushed_samples == 16:
            break
        time.sleep(0.005)
    for k in range(100, 110):  # the ring drains again: recording resumes
        w.tick(k * 0.002, q, q, q, np.zeros(3), np.array([0, 0, 0, 1.0]))
    summary = w.close()
    assert summary["dropped"]["tick"] == 84 and summary["dropped"]["total"] == w.dropped
    assert summary["dropped_total"] == w.dropped
    r = read_recording(p)
    assert r.n_samples + 84 == 110
    assert r.dropped["tick"] == 84
    info = recording_info(p)
    assert info["dropped"]["tick"] == 84 and info["topics"][T.DROPPED]["count"] >= 1


def test_a_dead_writer_process_is_reported_not_raised(tmp_path):
    w = RecordingWriter(tmp_path / "dead.mcap", {}, capacity_ticks=16, block_ticks=4)
    os.kill(w.writer_pid, signal.SIGKILL)
    q = np.zeros(7)
    for k in range(50):
        w.tick(k * 0.002, q, q, q, np.zeros(3), np.array([0, 0, 0, 1.0]))
    summary = w.close()
    assert summary["error"] and w.dropped > 0


def test_drops_after_the_last_block_reach_the_file(tmp_path):
    """Ring still full at close: the final counts travel with the close request."""
    p = tmp_path / "late_drops.mcap"
    w = RecordingWriter(p, {}, capacity_ticks=16, block_ticks=4)
    q = np.zeros(7)
    _stop(w.writer_pid)
    try:
        for k in range(40):
            w.tick(k * 0.002, q, q, q, np.zeros(3), np.array([0, 0, 0, 1.0]))
    finally:
        os.kill(w.writer_pid, signal.SIGCONT)
    summary = w.close()
    assert summary["dropped"]["tick"] == 24
    r = read_recording(p)
    assert r.dropped["tick"] == 24 and r.status["dropped"]["tick"] == 24
    assert r.n_samples == 16


def test_when_full_wait_never_drops(tmp_path):
    p = tmp_path / "wait.mcap"
    w = RecordingWriter(p, {}, capacity_ticks=16, block_ticks=4, when_full="wait")
    q = np.zeros(7)
    for k in range(3000):
        w.tick(k * 0.002, q, q, q, np.zeros(3), np.array([0, 0, 0, 1.0]))
        w.can_frame(k * 0.002, 0x20, b"\x00" * 8, "rx")
    summary = w.close()
    assert summary["dropped"]["total"] == 0 and summary["samples"] == 3000
    assert read_recording(p).counts[T.CAN] == 3000
    with pytest.raises(ConfigurationError, match="when_full"):
        RecordingWriter(tmp_path / "x.mcap", {}, when_full="block")


def test_misshapen_samples_are_configuration_errors(tmp_path):
    with RecordingWriter(tmp_path / "shape.mcap", {}, n_dof=4) as w:
        with pytest.raises(ConfigurationError, match=r"\(4,\)"):
            w.tick(0.0, np.zeros(7), np.zeros(7), np.zeros(7), np.zeros(3), np.zeros(4))
        w.tick(0.0, np.zeros(4), np.zeros(4), np.zeros(4), np.zeros(3), np.array([0, 0, 0, 1.0]))
        with pytest.raises(ConfigurationError, match="hand"):
            w.hand(0.0, np.zeros(3), np.zeros(3))
        with pytest.raises(ConfigurationError, match="'box'"):
            w.tracker(0.0, {"box": np.zeros(6)})
    r = read_recording(tmp_path / "shape.mcap")
    assert r.q.shape == (1, 4) and r.info["n_dof"] == 4


def test_flush_hands_a_partial_block_off_and_the_writer_reports_it(tmp_path):
    w = RecordingWriter(tmp_path / "flush.mcap", {}, flush_interval=10.0)
    q = np.zeros(7)
    for k in range(5):
        w.tick(k * 0.002, q, q, q, np.zeros(3), np.array([0, 0, 0, 1.0]))
    assert w.alive and w.flushed_samples == 0  # 5 ticks wait in the control-side block
    w.flush()
    for _ in range(2000):
        if w.flushed_samples == 5:
            break
        time.sleep(0.005)
    assert w.flushed_samples == 5
    assert read_recording(tmp_path / "flush.mcap").n_samples == 5  # readable while recording
    w.close()
    assert not w.alive and w.close()["samples"] == 5  # close twice: the same summary


def test_optional_tf_is_foxglove_frame_transforms_matching_forward_kinematics(tmp_path):
    from wamctl.dynamics import WamDynamics

    dyn = WamDynamics()
    rng = np.random.default_rng(11)
    p = tmp_path / "tf.mcap"
    qs = rng.uniform(-1, 1, size=(100, 7))
    with RecordingWriter(p, {}, tf_hz=50.0) as w:
        for k, q in enumerate(qs):
            w.tick(k * 0.002, q, q, q, np.zeros(3), np.array([0, 0, 0, 1.0]))
    msgs, schema = [], None
    with open(p, "rb") as f:
        channels = {}
        for rec in StreamReader(f).records:
            if isinstance(rec, Schema) and rec.name == "foxglove.FrameTransforms":
                schema = json.loads(rec.data)
                _check_schema(schema["properties"]["transforms"]["items"] | {"title": "x"})
            elif isinstance(rec, Channel):
                channels[rec.id] = rec.topic
            elif isinstance(rec, Message) and channels[rec.channel_id] == "/tf":
                msgs.append((rec.log_time, json.loads(rec.data)))
    assert schema is not None and len(msgs) == 10  # 0.2 s at 50 Hz
    for t_ns, m in msgs:
        T.validate(m, schema)
        k = round(t_ns / 2e6)
        assert k % 10 == 0
        tf = {x["child_frame_id"]: x for x in m["transforms"]}
        assert tf[next(iter(tf))]["timestamp"] == {"sec": t_ns // 10**9, "nsec": t_ns % 10**9}
        # compose wam_base -> ... -> wam_tool and compare with the dynamics' tool pose
        from scipy.spatial.transform import Rotation

        pose, frame = np.eye(4), "wam_tool"
        while frame in tf:
            x = tf[frame]
            h = np.eye(4)
            h[:3, :3] = Rotation.from_quat([x["rotation"][c] for c in "xyzw"]).as_matrix()
            h[:3, 3] = [x["translation"][c] for c in "xyz"]
            pose = h @ pose
            frame = x["parent_frame_id"]
        assert frame == "wam_base"
        np.testing.assert_allclose(pose, dyn.tool_pose(qs[k]), atol=1e-9)
    assert read_recording(p).counts["/tf"] == 10
    with pytest.raises(ConfigurationError, match="n_dof"):
        RecordingWriter(tmp_path / "tf4.mcap", {}, n_dof=4, tf_hz=50.0)

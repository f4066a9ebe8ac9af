"""The generated DBC decodes a candump capture exactly as wamctl.puck.codec does."""

import importlib.util
from pathlib import Path

import can
import numpy as np
import pytest

cantools = pytest.importorskip("cantools")

from wamctl.puck import codec  # noqa: E402
from wamctl.puck.ids import can_id, split_id  # noqa: E402
from wamctl.puck.properties import MOTOR_TABLE, SAFETY_TABLE  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def load_gen_dbc():
    spec = importlib.util.spec_from_file_location("gen_dbc", ROOT / "tools" / "gen_dbc.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def db():
    return cantools.database.load_string(load_gen_dbc().build_dbc(), database_format="dbc")


def capture(path: Path, rng: np.random.Generator) -> list[can.Message]:
    """A candump .log of random but valid WAM traffic, written by python-can's writer."""
    frames = []
    t = 1_700_000_000.0
    for _ in range(200):
        t += 0.002
        torques = [int(x) for x in rng.integers(-8191, 8192, size=7)]
        frames.append(codec.make_packed_torques(1, torques[:4]))
        frames.append(codec.make_packed_torques(2, torques[4:]))
        for puck in range(1, 8):
            frames.append(
                can.Message(
                    arbitration_id=can_id(puck, 3, group=True),
                    data=codec.encode_position(int(rng.integers(-(1 << 21), 1 << 21))),
                    is_extended_id=False,
                )
            )
        hand = int(rng.integers(11, 15))
        frames.append(
            can.Message(
                arbitration_id=can_id(hand, 3, group=True),
                data=codec.encode_position(
                    int(rng.integers(0, 200000)), int(rng.integers(0, 5000))
                ),
                is_extended_id=False,
            )
        )
        prop = MOTOR_TABLE.properties[int(rng.integers(len(MOTOR_TABLE)))]
        lo, hi = (-(1 << 15), 1 << 15) if prop.width == 16 else (-(1 << 31), 1 << 31)
        frames.append(
            can.Message(
                arbitration_id=can_id(int(rng.integers(1, 8)), 6, group=True),
                data=codec.encode_reply(prop.id, int(rng.integers(lo, hi)), width=prop.width),
                is_extended_id=False,
            )
        )
        sprop = SAFETY_TABLE["PEN"] if rng.random() < 0.5 else SAFETY_TABLE["MODE"]
        frames.append(
            can.Message(
                arbitration_id=can_id(10, 6, group=True),
                data=codec.encode_reply(sprop.id, int(rng.integers(0, 3)), width=sprop.width),
                is_extended_id=False,
            )
        )
        frames.append(
            can.Message(
                arbitration_id=can_id(8, 10, group=True),
                data=codec.encode_ft_force([float(x) for x in rng.uniform(-100, 100, 3)]),
                is_extended_id=False,
            )
        )
    with can.CanutilsLogWriter(str(path), channel="wamcan0") as writer:
        for i, f in enumerate(frames):
            f.timestamp = t + i * 1e-5
            writer.on_message_received(f)
    return frames


def test_dbc_decodes_candump_capture_like_the_codec(tmp_path, db):
    path = tmp_path / "wam.log"
    written = capture(path, np.random.default_rng(7))
    read = list(can.CanutilsLogReader(str(path)))
    assert len(read) == len(written)
    checked = 0
    for msg in read:
        data = bytes(msg.data)
        decoded = db.decode_message(
            msg.arbitration_id, data, allow_truncated=True, decode_choices=False
        )
        src, dst, group = split_id(msg.arbitration_id)
        if src == 0:  # packed torques
            assert tuple(decoded[f"T{i}"] for i in range(1, 5)) == codec.unpack_torques(data)
        elif dst == 3:
            pos = codec.decode_position(data)
            if isinstance(pos, tuple):
                assert (decoded["P"], decoded["JP"]) == pos
            else:
                assert decoded["P"] == pos and decoded["FLAG7"] == 1
        elif dst == 6:
            prop_id = data[0] & 0x7F
            table = SAFETY_TABLE if src == 10 else MOTOR_TABLE
            assert decoded[table.by_id(prop_id).name] == codec.decode_reply(data, prop_id)
        elif dst == 10:
            assert tuple(decoded[a] for a in "XYZ") == pytest.approx(codec.decode_ft_force(data))
        checked += 1
    assert checked == len(written)


def test_dbc_lists_every_puck_reply(db):
    names = {m.name for m in db.messages}
    assert {f"REPLY_P{i}" for i in (*range(1, 9), 10, 11, 12, 13, 14)} <= names
    assert {"PACKED_TORQUE_G1", "PACKED_TORQUE_G2", "PACKED_TORQUE_G5"} <= names

"""The driver against the hand-written spec vectors (tests/vectors/barrett_frames.toml).

The vectors are typed in from barrett_protocol.md, not produced by the project's codec, tables
or config; the emulator's side is tests/emu/test_vectors_emulator.py. A mistake in a shared
table (a property id, a width, a puck default, the transmission) fails here even when the
driver and the emulator agree with each other.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from wamctl.models import config as C
from wamctl.puck import codec
from wamctl.puck.ids import can_id, reply_id, split_id
from wamctl.puck.properties import FT_TABLE, MONITOR_TABLE, MOTOR_TABLE, SAFETY_TABLE
from wamctl.robot.transmission import ArmTransmission, default_j2mp

VECTORS = tomllib.loads((Path(__file__).parents[1] / "vectors" / "barrett_frames.toml").read_text())
TABLES = {"motor": MOTOR_TABLE, "safety": SAFETY_TABLE, "ft": FT_TABLE, "monitor": MONITOR_TABLE}


def h(s: str) -> bytes:
    return bytes.fromhex(s)


def _name(v: dict) -> str:
    return v.get("what", str(v.get("values", "")))


@pytest.mark.parametrize("table", VECTORS["property"], ids=lambda t: t["table"])
def test_property_ids_and_widths_are_the_spec_tables(table):
    tab = TABLES[table["table"]]
    for name, pid in table["ids"].items():
        assert tab[name].id == pid, (table["table"], name)
        assert tab.by_id(pid).name == tab[name].name
    for name in table["wide"]:
        assert tab[name].width == 32, name
    for name in table["narrow"]:
        assert tab[name].width == 16, name


@pytest.mark.parametrize("v", VECTORS["set"], ids=_name)
def test_set_frames(v):
    pid = TABLES[v["table"]][v["prop"]].id
    msg = codec.make_set(v["dst"], pid, v["value"], group=v["group"])
    assert (msg.arbitration_id, bytes(msg.data)) == (v["id"], h(v["data"]))
    assert codec.decode_set(h(v["data"])) == (pid, v["value"])


@pytest.mark.parametrize("v", VECTORS["get"], ids=_name)
def test_get_frames(v):
    pid = TABLES[v["table"]][v["prop"]].id
    msg = codec.make_get(v["dst"], pid, group=v["group"])
    assert (msg.arbitration_id, bytes(msg.data)) == (v["id"], h(v["data"]))
    assert codec.decode_get(h(v["data"])) == pid


@pytest.mark.parametrize("v", VECTORS["reply"], ids=_name)
def test_reply_frames(v):
    prop = TABLES[v["table"]][v["prop"]]
    assert reply_id(v["puck"], 6) == v["id"]
    assert split_id(v["id"])[0] == v["puck"]
    assert codec.decode_reply(h(v["data"]), prop.id) == v["value"]
    assert codec.encode_reply(prop.id, v["value"], width=prop.width) == h(v["data"])


@pytest.mark.parametrize(("count", "field"), VECTORS["position"][0]["fields"])
def test_position_fields(count, field):
    assert codec.encode_position(count) == h(field)
    assert codec.decode_position(h(field)) == count
    # drivers mask the two flag bits (spec §2.4): the same field with bit 7 clear decodes alike
    assert codec.decode_position(bytes([h(field)[0] & 0x3F]) + h(field)[1:]) == count


def test_position_reply_ids_are_group_3():
    for puck, cid in VECTORS["position"][0]["ids"].items():
        assert reply_id(int(puck), 3) == cid
        assert can_id(int(puck), 3, group=True) == cid


def test_six_byte_position():
    v = VECTORS["position6"][0]
    assert codec.encode_position(v["primary"], v["secondary"]) == h(v["data"])
    assert codec.decode_position(h(v["data"])) == (v["primary"], v["secondary"])


@pytest.mark.parametrize("v", VECTORS["torques"], ids=_name)
def test_packed_torque_frames(v):
    group = v["id"] & 0x1F
    msg = codec.make_packed_torques(group, v["values"])
    assert (msg.arbitration_id, bytes(msg.data)) == (v["id"], h(v["data"]))
    assert codec.unpack_torques(h(v["data"])) == tuple(v["values"])


@pytest.mark.parametrize("v", VECTORS["ft"], ids=lambda v: v["kind"])
def test_ft_frames(v):
    enc = {"force": codec.encode_ft_force, "torque": codec.encode_ft_torque}[v["kind"]]
    dec = {"force": codec.decode_ft_force, "torque": codec.decode_ft_torque}[v["kind"]]
    assert enc(v["values"]) == h(v["data"])
    # one LSB of the scale (force /256, torque /4096)
    lsb = 1 / 256 if v["kind"] == "force" else 1 / 4096
    assert dec(h(v["data"])) == pytest.approx(v["values"], abs=lsb)


def _spec_transmission() -> ArmTransmission:
    p = VECTORS["arm_pucks"]
    return ArmTransmission(default_j2mp("wam7w"), p["cts"], p["ipnm"])


def test_torque_example_of_5_5():
    v = VECTORS["torque_example"]
    pt = _spec_transmission().joint_torque_to_puck(np.array(v["jt"]))
    assert pt == pytest.approx(v["pt"], abs=0.01)  # the spec prints two decimals
    for (cid, data), values, slots in zip(v["frames"], v["decoded"], (pt[:4], pt[4:]), strict=True):
        msg = codec.make_packed_torques(cid & 0x1F, list(slots))
        assert (msg.arbitration_id, bytes(msg.data)) == (cid, h(data))
        assert codec.unpack_torques(h(data)) == tuple(values)


def test_zeroing_example_of_5_6():
    v = VECTORS["zeroing_example"]
    counts = _spec_transmission().joint_to_counts(np.array(v["home"]))
    assert [math.floor(c) for c in counts] == v["counts"]
    for puck, (c, data, reply) in enumerate(zip(v["counts"], v["set_p"], v["replies"], strict=True), 1):
        msg = codec.make_set(puck, MOTOR_TABLE["P"].id, c)
        assert (msg.arbitration_id, bytes(msg.data)) == (puck, h(data))
        assert codec.encode_position(c) == h(reply)


def test_shared_config_has_the_spec_puck_defaults_and_home():
    p = VECTORS["arm_pucks"]
    for i, puck in enumerate(C.ARM_PUCK_IDS):
        d = C.ARM_PUCK_DEFAULTS[puck]
        assert (d["CTS"], d["IPNM"], d["MT"], d["POLES"]) == (
            p["cts"][i], p["ipnm"][i], p["mt"][i], p["poles"][i]), puck
    assert list(C.HOME_WAM7W) == pytest.approx(p["home"])

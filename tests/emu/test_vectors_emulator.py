"""The emulator against the hand-written spec vectors (tests/vectors/barrett_frames.toml).

Frames go out as the raw bytes of the vector file and replies are compared byte for byte with
bytes built here from the spec's numbers, so neither side goes through wamctl.puck's codec or
property tables: a mistake that the driver and the emulator share (both use those) fails here.
The driver's side is tests/unit/test_vectors.py.
"""

from __future__ import annotations

import time
import tomllib
from pathlib import Path

import can
import pytest

VECTORS = tomllib.loads((Path(__file__).parents[1] / "vectors" / "barrett_frames.toml").read_text())
IDS = {t["table"]: t["ids"] for t in VECTORS["property"]}
ARM = (1, 2, 3, 4, 5, 6, 7)

pytestmark = pytest.mark.timeout(60)


def h(s: str) -> bytes:
    return bytes.fromhex(s)


def reply_bytes(prop_id: int, value: int, width: int = 16) -> bytes:
    """A standard reply written out from spec §2.3 (not by the codec)."""
    n = width // 8
    return bytes([0x80 | prop_id, 0x00]) + (value & ((1 << width) - 1)).to_bytes(n, "little")


def send(hst, cid: int, data: bytes) -> None:
    hst.dispatcher.send(can.Message(arbitration_id=cid, data=data, is_extended_id=False))


def ask(hst, cid: int, data: bytes, keys, timeout: float = 1.0) -> dict:
    """Send raw bytes; the replies on ``keys`` ((source puck, group) pairs) as raw bytes."""
    msg = can.Message(arbitration_id=cid, data=data, is_extended_id=False)
    got = hst.dispatcher.request(msg, list(keys), timeout=timeout)
    return {k: (m.arbitration_id, bytes(m.data)) for k, m in got.items()}


def raw_get(hst, puck: int, prop_id: int) -> tuple[int, bytes]:
    return ask(hst, puck, bytes([prop_id]), [(puck, 6)])[(puck, 6)]


def wake_raw(hst, pucks, timeout: float = 5.0) -> None:
    """SET STAT := 2 as the spec's byte example, then GET STAT until the READY reply bytes."""
    stat = IDS["monitor"]["STAT"]
    for p in pucks:
        send(hst, p, bytes([0x80 | stat, 0, 2, 0, 0, 0]))
    deadline = time.monotonic() + timeout
    for p in pucks:
        while True:
            try:
                if raw_get(hst, p, stat)[1] == reply_bytes(stat, 2):
                    break
            except TimeoutError:
                pass  # asleep (dropped off the bus while it boots, spec §4.4)
            assert time.monotonic() < deadline, f"puck {p} did not wake"


@pytest.fixture
def emu(sim_server, host):
    server = sim_server(lockstep=True, seed=2, hand=True)
    hst = host(server.channel)
    return server, hst


def test_wake_frame_of_the_spec_wakes_puck_1(emu):
    _, hst = emu
    v = next(s for s in VECTORS["set"] if s["what"].startswith("wake puck 1"))
    send(hst, v["id"], h(v["data"]))
    wake_raw(hst, [1])


@pytest.mark.parametrize("v", [r for r in VECTORS["reply"] if r["emulator"]], ids=lambda v: v["what"])
def test_reply_bytes_are_the_spec_examples(emu, v):
    _, hst = emu
    if v["puck"] == 10:
        # the board activates once a session has zeroed and run 5 position cycles (the
        # emulator's pendant person); ZERO := 1 is the spec's own frame
        wake_raw(hst, ARM)
        zero = next(s for s in VECTORS["set"] if s["prop"] == "ZERO")
        send(hst, zero["id"], h(zero["data"]))
        for _ in range(6):
            ask(hst, 0x404, h("30"), [(p, 3) for p in ARM])
    else:
        wake_raw(hst, [v["puck"]])
    pid = IDS[v["table"]][v["prop"]]
    assert raw_get(hst, v["puck"], pid) == (v["id"], h(v["data"]))


def test_arm_puck_factory_values_are_the_spec_table(emu):
    _, hst = emu
    wake_raw(hst, ARM)
    p = VECTORS["arm_pucks"]
    m = IDS["motor"]
    for i, puck in enumerate(ARM):
        want = {
            "IPNM": p["ipnm"][i], "MT": p["mt"][i], "PIDX": p["pidx"][i], "JIDX": p["jidx"][i],
            "POLES": p["poles"][i], "GRPA": p["grp"][i][0], "GRPB": p["grp"][i][1],
            "GRPC": p["grp"][i][2],
        }
        for name, value in want.items():
            assert raw_get(hst, puck, m[name]) == (0x406 | puck << 5, reply_bytes(m[name], value)), (
                puck, name)
        assert raw_get(hst, puck, m["CTS"]) == (0x406 | puck << 5, reply_bytes(m["CTS"], p["cts"][i], 32))


def test_safety_puck_defaults_are_the_spec_values(emu):
    _, hst = emu
    s = IDS["safety"]
    for name, value in VECTORS["safety_defaults"].items():
        if name == "spec":
            continue
        assert raw_get(hst, 10, s[name]) == (0x546, reply_bytes(s[name], value)), name


def test_zeroing_frames_of_5_6_give_the_spec_position_replies(emu):
    server, hst = emu
    wake_raw(hst, ARM)  # awake pucks are IDLE: SET P defines the position (spec §2.6)
    v = VECTORS["zeroing_example"]
    for puck, data in zip(ARM, v["set_p"], strict=True):
        send(hst, puck, h(data))
    ids = VECTORS["position"][0]["ids"]
    got = ask(hst, 0x404, h("30"), [(p, 3) for p in ARM])  # GET P to group 4 (spec §5.2)
    # The arm rests at home braked (IDLE), so it moves far less than a count in one period
    # (the lockstep GET P advances the physics by 2 ms).
    for puck, reply in zip(ARM, v["replies"], strict=True):
        assert got[(puck, 3)] == (ids[str(puck)], h(reply)), puck
    assert server.sim_time > 0


def test_packed_torque_frames_of_2_5_reach_each_puck_by_pidx(emu):
    _, hst = emu
    wake_raw(hst, ARM)
    m = IDS["motor"]
    send(hst, 0x404, bytes([0x80 | m["MODE"], 0, 2, 0, 0, 0]))  # TORQUE (spec §4.3)
    mt = VECTORS["arm_pucks"]["mt"]
    for v in VECTORS["torques"]:
        if max(abs(x) for x in v["values"]) > VECTORS["safety_defaults"]["TL2"]:
            continue  # would trip the safety puck's torque fault (spec §4.5), not this test
        send(hst, v["id"], h(v["data"]))
        pucks = (1, 2, 3, 4) if v["id"] == 0x401 else (5, 6, 7)
        for slot, puck in enumerate(pucks):
            want = max(-mt[puck - 1], min(mt[puck - 1], v["values"][slot]))  # clamped to MT
            assert raw_get(hst, puck, m["T"]) == (0x406 | puck << 5, reply_bytes(m["T"], want)), (
                v["data"], puck)

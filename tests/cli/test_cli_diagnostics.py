"""The diagnostic commands (issue 10 item 4) on real captures and the lockstep simulator."""

from __future__ import annotations

import os
import threading
import time

import can
import pytest

from tests.cli.conftest import SIM

pytestmark = pytest.mark.timeout(120)


# --------------------------------------------------------------------------- dump


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf", ".mcap"])
def test_dump_reads_every_capture_format(cli, captures, suffix):
    r = cli("dump", "--file", captures[suffix], "--json")
    assert r.code == 0, r.err
    rows = r.json_lines()
    path = captures[suffix]
    n_frames = len(captures["frames"]) if suffix == ".mcap" else sum(1 for _ in can.LogReader(path))
    assert len(rows) == n_frames > 500
    kinds = {row["kind"] for row in rows}
    assert {"get", "set", "reply", "position", "torques"} <= kinds
    # the first frame of the session: the driver asks the safety puck for STAT, by name
    first = rows[0]
    assert first["kind"] == "get" and first["dst_name"] == "safety" and first["prop"] == "STAT"
    # enums and bit fields decoded
    stat = next(x for x in rows if x["kind"] == "reply" and x["prop"] == "STAT" and x["src"] == 1)
    assert stat["meaning"] == "RESET"  # J1 asleep at first
    pen = next(x for x in rows if x["kind"] == "reply" and x["prop"] == "PEN")
    assert pen["meaning"]["velocity"] == "SAFE" and pen["meaning"]["button"] in ("NONE", "ACTIVATE", "IDLE")
    mode = [x for x in rows if x["kind"] == "set" and x["prop"] == "MODE" and x.get("dst") == 4]
    assert mode and mode[0]["meaning"] == "IDLE" and mode[0]["dst_name"] == "group 4 WAM"
    defs = [x for x in rows if x["kind"] == "set" and x["prop"] == "DEF"]
    assert [d["meaning"] for d in defs][:4] == ["VL1", "VL2", "TL1", "TL2"]
    pos = next(x for x in rows if x["kind"] == "position")
    assert pos["prop"] == "P" and isinstance(pos["value"], int) and pos["src_name"].startswith("J")
    assert not [x for x in rows if x["kind"] in ("invalid", "unknown")]


def test_dump_text_and_filters(cli, captures):
    r = cli("dump", "--file", captures[".log"], "--puck", "10")
    assert r.code == 0
    lines = r.out.splitlines()
    assert lines and all("safety" in ln for ln in lines)
    assert any("REPLY MODE" in ln and "(IDLE)" in ln for ln in lines)
    r = cli("dump", "--file", captures[".log"], "--id", "0x404", "--count", "500", "--json")
    rows = r.json_lines()
    assert rows and {x["id"] for x in rows} == {"0x404"}
    assert sum(x["prop"] == "P" for x in rows) > len(rows) - 5  # GET P each tick; MODE/STAT at start


def test_dump_error_frames(cli, captures):
    rows = cli("dump", "--file", captures[".log"], "--json").json_lines()
    assert sum(1 for x in rows if x["kind"] == "error") == 2


def test_dump_torn_recording_keeps_whole_records(cli, captures):
    r = cli("dump", "--file", captures["torn.mcap"], "--json")
    assert r.code == 0, r.err
    n = len(r.json_lines())
    assert len(captures["frames"]) - 2 <= n <= len(captures["frames"])


def test_dump_live(cli, sim_channel):
    channel, server = sim_channel
    host = can.Bus(interface="virtual", channel=channel)
    stop = threading.Event()

    def poll():  # a host asking the safety puck for its MODE, as a driver would
        while not stop.is_set():
            host.send(can.Message(arbitration_id=0x00A, data=b"\x08", is_extended_id=False))
            stop.wait(0.002)

    t = threading.Thread(target=poll, daemon=True)
    t.start()
    try:
        r = cli("dump", "--bus", f"virtual:{channel}", "--count", "20", "--json")
    finally:
        stop.set()
        t.join(2)
        host.shutdown()
    rows = r.json_lines()
    assert r.code == 0 and len(rows) == 20
    assert any(x["kind"] == "reply" and x["prop"] == "MODE" and x["meaning"] == "IDLE" for x in rows)


def test_bus_stats_live(cli, sim_channel):
    channel, server = sim_channel
    host = can.Bus(interface="virtual", channel=channel)
    stop = threading.Event()

    def poll():
        # stop-and-wait: the next GET only once the last one's reply is on the bus, so at
        # most one GET is in flight at either edge of the window however late the emulator
        # answers on a loaded host (a GET every 5 ms regardless left several in flight
        # under load: 55 GETs against 58 replies counted)
        while not stop.is_set():
            host.send(can.Message(arbitration_id=0x00A, data=b"\x08", is_extended_id=False))
            deadline = time.monotonic() + 1.0
            while not stop.is_set() and time.monotonic() < deadline:
                m = host.recv(0.05)
                if m is not None and m.arbitration_id == 0x546:
                    break
            stop.wait(0.005)

    t = threading.Thread(target=poll, daemon=True)
    t.start()
    try:
        r = cli("bus-stats", "--bus", f"virtual:{channel}", "--seconds", "0.3", "--json")
    finally:
        stop.set()
        t.join(2)
        host.shutdown()
    (rep,) = r.json_lines()
    assert r.code == 0 and rep["seconds"] == 0.3
    # each GET MODE to the safety puck (0x00A) is answered on 0x546
    n_get, n_reply = rep["per_id"]["0x00a"]["frames"], rep["per_id"]["0x546"]["frames"]
    # (stop-and-wait: a few GETs even on a loaded host, each reply counted with its GET)
    assert n_get >= 5 and abs(n_get - n_reply) <= 1
    assert set(rep["per_puck"]) == {"host→safety", "safety"}


@pytest.fixture
def sim_channel():
    from wamctl.simulation import SimServer

    channel = f"cli-live-{os.getpid()}-{threading.get_ident()}"
    server = SimServer(f"virtual:{channel}", lockstep=True, seed=0, hand=False)
    server.start()
    yield channel, server
    server.stop()


# --------------------------------------------------------------------------- bus-stats


def test_bus_stats_from_capture(cli, captures):
    r = cli("bus-stats", "--file", captures[".log"], "--json")
    assert r.code == 0, r.err
    (rep,) = r.json_lines()
    frames = captures["frames"]
    assert rep["frames"] == len(frames) + 2 and rep["error_frames"] == 2
    span = frames[-1].timestamp - frames[0].timestamp
    assert rep["seconds"] == pytest.approx(span, abs=0.01)
    # every tick: GET P to group 4 and one packed position from each of J1..J7
    get_p = sum(1 for m in frames if m.arbitration_id == 0x404 and bytes(m.data) == b"\x30")
    assert rep["per_id"]["0x423"]["frames"] == get_p
    assert rep["per_puck"]["J1"]["frames"] > rep["per_id"]["0x404"]["frames"]
    bits = sum(47 + 8 * len(m.data) for m in frames) + 2 * (47 + 8 * 8)
    assert rep["bus_load_pct"] == pytest.approx(100 * bits / (rep["seconds"] * 1e6), rel=0.02)
    r = cli("bus-stats", "--file", captures[".log"], "--start", "0", "--end", "0.05", "--json")
    (part,) = r.json_lines()
    assert 0 < part["frames"] < rep["frames"] and part["seconds"] == pytest.approx(0.05)


# --------------------------------------------------------------------------- safety


def test_safety_reports_mode_limits_pendant(cli):
    r = cli("safety", "--json", "--sim", "--lockstep")
    assert r.code == 0, r.err
    (obj,) = r.json_lines()
    assert obj["mode"] == "IDLE" and obj["zeroed"] is False
    assert obj["limits"]["raw"] == {"VL1": 2048, "VL2": 4096, "TL1": 4731, "TL2": 5204}
    assert obj["limits"]["velocity_fault_m_s"] == 1.0
    assert obj["pendant"]["display"] == "0" and obj["faults"] == []
    r = cli("safety", "--watch", "--all", "--count", "3", "--interval", "0.01", "--json",
            "--sim", "--lockstep")
    assert r.code == 0 and len(r.json_lines()) == 3


# --------------------------------------------------------------------------- props


def test_props_set_reads_back_and_refuses_read_only(cli):
    r = cli("props", "set", "1", "MT", "4000", "--wake", "--json", *SIM)
    (obj,) = r.json_lines()
    assert r.code == 0 and obj["read_back_matches"] is True and obj["values"] == {"MT": 4000}
    r = cli("props", "set", "10", "PEN", "1", "--json", *SIM)
    assert r.code == 2 and "read-only" in r.json_lines()[0]["message"]


def test_props_set_warns_when_the_read_back_differs(cli):
    # ROLE on a motor puck: "ro"; a write the emulator ignores is easiest on a config
    # property the firmware owns: the safety puck's MODE cannot be raised by software
    r = cli("props", "set", "10", "MODE", "2", "--json", *SIM)
    (obj,) = r.json_lines()
    assert obj["read_back_matches"] is False and obj["values"] == {"MODE": 1}
    assert "warning" in r.err and "MODE read back 1" in r.err
    assert r.code == 0  # MODE is a command: a difference is reported, not a failure


def test_props_dump_restore_roundtrip(cli, tmp_path):
    out = str(tmp_path / "j3.toml")
    r = cli("props", "dump", "3", "-o", out, "--wake", "--json", *SIM)
    assert r.code == 0, r.err
    (obj,) = r.json_lines()
    values = obj["values"]
    assert "CTS" in values and "MODE" not in values and "P" not in values and "VERS" not in values
    text = open(out).read()
    assert "format = 1" in text and "[values]" in text
    # edit two settings: the dry run shows them and sends nothing
    edited = text.replace(f"MT = {values['MT']}", "MT = 1234").replace(f"KP = {values['KP']}", "KP = 77")
    edited_path = tmp_path / "j3-edited.toml"
    edited_path.write_text(edited)
    r = cli("props", "restore", str(edited_path), "--wake", "--json", *SIM)
    (dry,) = r.json_lines()
    assert r.code == 0 and dry["applied"] is False
    assert {c["name"]: (c["old"], c["new"]) for c in dry["changes"]} == {
        "MT": (values["MT"], 1234), "KP": (values["KP"], 77)}
    # applied (in one simulator session: the values are then read back from the puck)
    r = cli("props", "restore", str(edited_path), "--apply", "--wake", "--json", *SIM)
    (done,) = r.json_lines()
    assert r.code == 0 and done["applied"] and done["failed"] == []
    assert [c["read_back"] for c in done["changes"]] == [c["new"] for c in done["changes"]]


def test_props_dump_leaves_nothing_on_a_failed_run(cli, tmp_path):
    out = tmp_path / "x.toml"
    out.write_text("keep me\n")
    r = cli("props", "dump", "1", "-o", str(out), "--bus", f"virtual:nobody-{os.getpid()}",
            "--timeout", "0.01")
    assert r.code == 3 and out.read_text() == "keep me\n"
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".")]


def test_safety_explains_an_estop(cli, sim_channel):
    channel, server = sim_channel
    server.pendant.press("estop")
    r = cli("safety", "--bus", f"virtual:{channel}", "--json")
    (obj,) = r.json_lines()
    assert r.code == 0 and obj["mode"] == "ESTOP" and obj["pendant"]["display"] == "E"
    assert "E-stop" in obj["reason"]

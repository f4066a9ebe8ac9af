"""The driver's CLI commands against the in-process emulator (``--sim --lockstep``)."""

from __future__ import annotations

import json

import pytest

from wamctl.cli.main import main

pytest.importorskip("sim_bus.server")
SIM = ["--sim", "--lockstep", "--wake-settle", "0.08", "--json"]


def _run(capsys, *argv) -> tuple[int, list[dict]]:
    code = main(list(argv))
    out = capsys.readouterr().out
    return code, [json.loads(line) for line in out.splitlines() if line.strip()]


def test_discover_json_fields(capsys):
    code, (obj,) = _run(capsys, "discover", *SIM)
    assert code == 0
    assert obj["robot"] == "wam7w" and obj["hand"] is True and obj["ft"] is False
    ids = [p["id"] for p in obj["pucks"]]
    assert sorted(ids) == [1, 2, 3, 4, 5, 6, 7, 10, 11, 12, 13, 14]
    first = obj["pucks"][ids.index(1)]
    assert set(first) >= {"id", "role", "role_word", "status", "version"}
    assert first["role"] == "TATER" and first["role_word"] == 256


def test_props_get_set_save(capsys):
    code, (obj,) = _run(capsys, "props", "get", "10", "TL2", "VL2", *SIM)
    assert code == 0 and obj["values"] == {"TL2": 5204, "VL2": 4096}
    code, (obj,) = _run(capsys, "props", "set", "1", "MT", "4000", "--wake", *SIM)
    assert code == 0 and obj["values"] == {"MT": 4000} and obj["written"] == {"MT": 4000}
    code, (obj,) = _run(capsys, "props", "save", "1", "MT", "--wake", *SIM)
    assert code == 0 and "saved" in obj
    # a sleeping puck has only the monitor table: a readable error, exit code 2
    code, (err,) = _run(capsys, "props", "get", "1", "CTS", *SIM)
    assert code == 2 and err["error"] == "UnsupportedPropertyError" and "monitor" in err["message"]


def test_zero_then_monitor(capsys):
    code, (obj,) = _run(capsys, "zero", *SIM)
    assert code == 0 and obj["zeroed"] and obj["counts"] == [0, -36833, 36832, -36728, 0, 0, 0]
    code, samples = _run(capsys, "monitor", "--count", "3", "--rate", "200", *SIM)
    assert code == 0 and len(samples) == 3
    assert set(samples[0]) >= {"t", "q", "dq", "torque", "safety", "n_missing"}
    assert len(samples[0]["q"]) == 7
    code, (summary,) = _run(capsys, "monitor", "--count", "5", "--rate", "200", "--summary", *SIM)
    assert summary["samples"] == 5 and summary["robot"] == "wam7w"


def test_monitor_needs_an_end(capsys):
    code, (err,) = _run(capsys, "monitor", *SIM)
    assert code == 2 and err["error"] == "ConfigurationError"


def test_hand_init_then_move(capsys):
    """The CLI's hand commands (each is a fresh --sim session); that HI then CLOSE really
    closes the fingers is tests/emu/test_hand_close_truth.py, against the simulated joints."""
    code, (obj,) = _run(capsys, "hand", "init", *SIM)
    assert code == 0 and all(abs(c) < 2000 for c in obj["counts"])
    code, (obj,) = _run(capsys, "hand", "move", "--radians", "1", "1", "1", "0", "--digits", "grasp", *SIM)
    assert code == 0
    # a fresh --sim session: the hand pucks start over, so only the command's own move counts
    assert obj["command"] == "move" and len(obj["strain"]) == 4

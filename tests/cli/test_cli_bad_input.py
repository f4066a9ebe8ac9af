"""Every command with bad input of every class: one line on stderr, the documented exit code,
no traceback, no hang (issue 10 item 3). In process (``main([...])``), each with a timeout."""

from __future__ import annotations

import os

import pytest

from tests.cli.conftest import SIM

pytestmark = pytest.mark.timeout(60)

USAGE, ROBOT = 2, 3

# (argv, exit code, a word the one-line message must contain)
PARSE_ERRORS = [
    # non-finite and out-of-range numbers, refused by argparse before anything runs
    (["monitor", "--count", "3", "--rate", "nan"], "finite"),
    (["monitor", "--seconds", "inf"], "finite"),
    (["monitor", "--seconds", "-1"], "seconds"),
    (["monitor", "--count", "0"], "count"),
    (["monitor", "--count", "2", "--seed", "-1"], "seed"),
    (["gravity-comp", "--seconds", "nan"], "finite"),
    (["gravity-comp", "--rate", "0"], "rate"),
    (["gravity-comp", "--rate", "1e9"], "rate"),
    (["gravity-comp", "--payload-mass", "-1"], "payload"),
    (["gravity-comp", "--payload-com", "0", "0", "nan"], "finite"),
    (["gravity-comp", "--cpu", "-1"], "CPU"),
    (["gravity-comp", "--max-missed", "0"], "count"),
    (["hand", "move", "--radians", "nan", "0", "0", "0"], "finite"),
    (["hand", "close", "--timeout", "inf"], "finite"),
    (["hand", "close", "--digits", "f9"], "digit"),
    (["discover", "--window", "0"], "seconds"),
    (["discover", "--wake-settle", "nan"], "finite"),
    (["props", "get", "0", "VERS"], "puck id"),
    (["props", "get", "32", "VERS"], "puck id"),
    (["props", "get", "1", "VERS", "--timeout", "nan"], "finite"),
    (["props", "set", "1", "MT", "1.5"], "integer"),
    (["props", "set", "1", "MT", "99999999999"], "value"),
    (["props", "restore"], "required"),
    (["zero", "--home", "nan", "0", "0", "0", "0", "0", "0"], "finite"),
    (["demo", "--demos", "0"], "demonstrations"),
    (["sim", "serve", "--port", "70000"], "port"),
    (["sim", "serve", "--port", "-1"], "port"),
    (["sim", "serve", "--control-period", "nan"], "finite"),
    (["sim", "serve", "--bus", "remote:ws://127.0.0.1:5/x"], "remote"),
    (["safety", "--interval", "0"], "interval"),
    (["dump", "--count", "0"], "count"),
    (["dump", "--id", "0xZZ"], "integer"),
    (["bus-stats", "--bitrate", "nan"], "finite"),
    # bus specs and ports
    (["monitor", "--count", "1", "--bus", "remote:ws://127.0.0.1:99999/"], "Port out of range"),
    (["monitor", "--count", "1", "--bus", "remote:ws://10.1.2.3:5000/"], "loopback"),
    (["monitor", "--count", "1", "--bus", "bogus"], "bus spec"),
    (["discover", "--bus", "carrier-pigeon:1"], "unknown bus kind"),
    (["no-such-command"], "invalid choice"),
]


@pytest.mark.parametrize("argv,word", PARSE_ERRORS, ids=[" ".join(a) for a, _ in PARSE_ERRORS])
def test_parse_errors_are_one_line_exit_2(cli, argv, word):
    r = cli(*argv)
    assert r.code == USAGE, r
    assert len(r.err_lines) == 1, r.err
    assert word.lower() in r.err.lower(), r.err
    assert "Traceback" not in r.err + r.out
    assert r.out == ""  # no --json here: nothing on stdout


@pytest.fixture
def bad_files(tmp_path):
    p = {}
    p["dir"] = str(tmp_path)
    p["txt"] = str(tmp_path / "frames.txt")
    open(p["txt"], "w").write("hello\n")
    p["blf"] = str(tmp_path / "garbage.blf")
    open(p["blf"], "wb").write(os.urandom(300))
    p["log"] = str(tmp_path / "garbage.log")
    open(p["log"], "w").write("(1.0) vcan0 12G#zz\nnot a frame at all\n")
    p["mcap"] = str(tmp_path / "garbage.mcap")
    open(p["mcap"], "wb").write(b"\x89MCAP0\r\n" + os.urandom(64))
    p["toml"] = str(tmp_path / "bad.toml")
    open(p["toml"], "w").write("this is = = not toml\n")
    p["v9"] = str(tmp_path / "v9.toml")
    open(p["v9"], "w").write('format = 9\n[puck]\nid = 3\ntable = "x"\nrole = "TATER"\n[values]\n')
    p["action"] = str(tmp_path / "action.toml")
    open(p["action"], "w").write('format = 1\n[puck]\nid = 3\ntable = "motor VERS>=175"\n'
                                 'role = "TATER"\n[values]\nMODE = 2\n')
    p["wrongtype"] = str(tmp_path / "wrongtype.toml")
    open(p["wrongtype"], "w").write('format = 1\n[puck]\nid = 3\ntable = "motor VERS>=175"\n'
                                    'role = "TATER"\n[values]\nKP = "high"\n')
    p["toowide"] = str(tmp_path / "toowide.toml")
    open(p["toowide"], "w").write('format = 1\n[puck]\nid = 3\ntable = "motor VERS>=175"\n'
                                  'role = "TATER"\n[values]\nKP = 100000\n')
    return p


RUN_ERRORS = [
    # (argv template, code, word); {name} is replaced by bad_files[name]
    (["monitor", *SIM], USAGE, "--seconds"),
    (["hand", "move", "--radians", "9", "0", "0", "0", *SIM], USAGE, "range"),
    (["hand", "move", "--radians", "0", "0", "0", "4", *SIM], USAGE, "SPREAD"),
    (["hand", "move", "--counts", "-5000", "0", "0", "0", *SIM], USAGE, "counts"),
    (["hand", "open", "--radians", "1", "1", "1", "1", *SIM], USAGE, "hand move"),
    (["hand", "move", *SIM], USAGE, "--radians"),
    (["zero", "--home", "0", "-2", "0", "5", "0", "0", "0", *SIM], USAGE, "limits"),
    (["zero", "--home", "0", "1", "2", *SIM], USAGE, "7 values"),
    (["props", "dump", "3", "-o", "/nonexistent-dir/x.toml", *SIM], USAGE, "does not exist"),
    (["props", "dump", "3", "-o", "{dir}", *SIM], USAGE, "directory"),
    (["demo", "--out", "/proc/wamctl-nope"], USAGE, "cannot be created"),
    (["dump", "--file", "/nonexistent.log"], USAGE, "does not exist"),
    (["dump", "--file", "{txt}"], USAGE, "unknown format"),
    (["dump", "--file", "{dir}"], USAGE, "directory"),
    (["dump", "--file", "{blf}"], USAGE, "capture"),
    (["dump", "--file", "{log}"], USAGE, "capture"),
    (["dump", "--file", "{mcap}"], USAGE, "capture"),
    (["dump", "--file", "{txt}", "--seconds", "1"], USAGE, "live"),
    (["bus-stats", "--file", "{blf}"], USAGE, "capture"),
    (["bus-stats", "--start", "1"], USAGE, "--file"),
    (["bus-stats", "--file", "{txt}", "--start", "5", "--end", "1"], USAGE, "--end"),
    (["props", "restore", "{toml}", *SIM], USAGE, "TOML"),
    (["props", "restore", "{v9}", *SIM], USAGE, "format"),
    (["props", "restore", "{wrongtype}", *SIM], USAGE, "values.KP"),
    (["props", "restore", "{action}", "--wake", *SIM], USAGE, "values.MODE"),
    (["props", "restore", "{toowide}", "--wake", *SIM], USAGE, "16-bit"),
    (["props", "restore", "/nonexistent.toml"], USAGE, "does not exist"),
    (["props", "set", "1", "VERS", "3", "--wake", *SIM], USAGE, "read-only"),
    (["props", "set", "1", "MT", "99999", "--wake", *SIM], USAGE, "16-bit"),
    (["props", "get", "1", "NOPE", "--wake", *SIM], USAGE, "NOPE"),
    (["gravity-comp", "--cpu", "0", *SIM], USAGE, "--lockstep"),
    (["gravity-comp", "--cpu", "4000", *SIM], USAGE, "CPUs"),
    (["safety", "--count", "3", "--sim", "--lockstep"], USAGE, "--watch"),
    (["monitor", "--count", "1", "--scene", "no-such-scene", *SIM], USAGE, "no-such-scene"),
    # the robot or the bus
    (["props", "get", "1", "VERS", "--bus", "virtual:nobody-{pid}", "--timeout", "0.01"], ROBOT,
     "does not answer"),
    (["safety", "--bus", "virtual:nobody-{pid}", "--timeout", "0.01"], ROBOT, "does not answer"),
    (["monitor", "--count", "1", "--bus", "socketcan:wamctl-no-such-if"], ROBOT, "BusError"),
    (["discover", "--bus", "socketcan:wamctl-no-such-if"], ROBOT, "BusError"),
    (["monitor", "--count", "1", "--bus", "remote:ws://127.0.0.1:1/"], ROBOT, "refused"),
    (["props", "list", "1", "--bus", "remote:ws://127.0.0.1:1/"], ROBOT, "refused"),
    (["hand", "state", "--bus", "socketcan:wamctl-no-such-if"], ROBOT, "BusError"),
    (["zero", "--yes", "--bus", "socketcan:wamctl-no-such-if"], ROBOT, "BusError"),
    (["gravity-comp", "--bus", "socketcan:wamctl-no-such-if"], ROBOT, "BusError"),
    (["dump", "--bus", "socketcan:wamctl-no-such-if"], ROBOT, "BusError"),
    (["bus-stats", "--bus", "socketcan:wamctl-no-such-if", "--seconds", "1"], ROBOT, "BusError"),
]


@pytest.mark.parametrize("argv,code,word", RUN_ERRORS, ids=[" ".join(a[:4]) for a, _, _ in RUN_ERRORS])
def test_run_errors_are_one_line(cli, bad_files, argv, code, word):
    argv = [a.format(pid=os.getpid(), **bad_files) for a in argv]
    r = cli(*argv)
    assert r.code == code, r
    assert len(r.err_lines) == 1, r.err
    assert word.lower() in r.err.lower(), r.err
    assert "Traceback" not in r.err + r.out


def test_sim_serve_reports_a_busy_port(cli):
    import socket

    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen()
    try:
        r = cli("sim", "serve", "--port", str(s.getsockname()[1]))
    finally:
        s.close()
    assert r.code == USAGE and len(r.err_lines) == 1 and "already in use" in r.err


def test_json_parse_error_object(cli):
    r = cli("monitor", "--rate", "nan", "--json")
    (obj,) = r.json_lines()
    assert r.code == 2 and obj["error"] == "ConfigurationError" and "finite" in obj["message"]
    assert len(r.err_lines) == 1


def test_json_error_object(cli):
    r = cli("hand", "move", "--radians", "9", "0", "0", "0", "--json", *SIM)
    (obj,) = r.json_lines()
    assert r.code == 2 and obj["error"] == "ConfigurationError" and obj["exit_code"] == 2
    assert "range" in obj["message"]


def test_help_documents_exit_codes(cli):
    for argv in (["--help"], ["monitor", "--help"], ["props", "set", "--help"], ["dump", "--help"]):
        r = cli(*argv)
        assert r.code == 0
        for code in ("2  usage", "3  robot or bus", "4  safety", "130  interrupted"):
            assert code in r.out, (argv, r.out[-600:])

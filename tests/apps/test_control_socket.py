"""The control socket: one JSON line in, one out; bad lines answered, paths guarded."""

from __future__ import annotations

import json
import os
import socket
import stat

import pytest

from wamctl.errors import ConfigurationError
from wamctl.session.control_socket import ControlSocket, request


def _echo(cmd):
    if cmd["cmd"] == "boom":
        raise RuntimeError("handler bug")
    if cmd["cmd"] == "noreply":
        return None
    return {"ok": True, "echo": cmd}


@pytest.fixture
def sock_path(tmp_path):
    return tmp_path / "w.sock"


def test_a_command_gets_its_reply_and_the_socket_is_owner_and_group_only(sock_path):
    with ControlSocket(sock_path, _echo):
        assert request(sock_path, {"cmd": "status", "x": 1}) == {
            "ok": True, "echo": {"cmd": "status", "x": 1}}
        mode = stat.S_IMODE(os.stat(sock_path).st_mode)
        assert mode & 0o007 == 0, oct(mode)
    assert not sock_path.exists()


def test_several_lines_on_one_connection_each_get_a_reply_in_order(sock_path):
    with ControlSocket(sock_path, _echo):
        s = socket.socket(socket.AF_UNIX)
        s.settimeout(5)
        s.connect(str(sock_path))
        s.sendall(b'{"cmd": "a"}\n{"cmd": "b"}\nnot json\n[1]\n{"x": 1}\n{"cmd": "boom"}\n'
                  b'{"cmd": "noreply"}\n')
        buf = b""
        while buf.count(b"\n") < 7:
            buf += s.recv(4096)
        s.close()
    replies = [json.loads(x) for x in buf.splitlines()]
    assert [r["ok"] for r in replies] == [True, True, False, False, False, False, False]
    assert replies[0]["echo"]["cmd"] == "a" and replies[1]["echo"]["cmd"] == "b"
    assert "JSON" in replies[2]["error"]
    assert "handler bug" in replies[5]["error"]
    assert all("error" in r for r in replies[2:])


def test_a_live_socket_is_not_taken_over_and_a_stale_one_is_replaced(sock_path):
    with ControlSocket(sock_path, _echo):
        with pytest.raises(ConfigurationError, match="in use"):
            ControlSocket(sock_path, _echo).start()
    stale = socket.socket(socket.AF_UNIX)
    stale.bind(str(sock_path))
    stale.close()  # the file stays, nobody listens
    with ControlSocket(sock_path, _echo):
        assert request(sock_path, {"cmd": "x"})["ok"]


def test_a_regular_file_at_the_path_is_never_touched(sock_path):
    sock_path.write_text("precious")
    with pytest.raises(ConfigurationError, match="not a socket"):
        ControlSocket(sock_path, _echo).start()
    assert sock_path.read_text() == "precious"


def test_request_to_nobody_is_a_typed_error(sock_path):
    with pytest.raises(ConfigurationError, match="no daemon"):
        request(sock_path, {"cmd": "status"}, timeout=0.5)

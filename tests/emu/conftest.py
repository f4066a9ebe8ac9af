"""Shared fixtures for tests against the emulator (sim_bus), for the emulator's own peer tests
and for the driver's tests.

Fixtures
--------
``sim_server``
    Factory: ``server = sim_server(lockstep=True, seed=1, ...)`` starts a
    :class:`sim_bus.server.SimServer` on a fresh ``virtual`` channel (``server.channel`` is its
    ``"virtual:NAME"`` spec) and stops it at teardown. Keyword arguments go to ``SimServer``.
``host``
    Factory: ``h = host(spec)`` opens a plain bus on ``spec`` with a
    :class:`wamctl.bus.Dispatcher` (``h.bus``, ``h.dispatcher``) and raw-frame helpers built on
    :mod:`wamctl.puck.codec` only (``h.get``, ``h.set``, ``h.positions``, ``h.torques``,
    ``h.wake``, ``h.tick``); closed at teardown. It is not a driver.
``sim_process``
    Factory: ``proc = sim_process("--lockstep", "--seed", "3")`` runs ``wamctl sim serve --port 0
    --json ...`` in a subprocess, waits for its ready line and returns a :class:`SimProcess`
    (``proc.spec`` = ``"remote:ws://127.0.0.1:PORT/"``, ``proc.info`` = the JSON line). SIGTERM
    at teardown (then kill after 5 s).
``peer``
    Parametrised over ``virtual`` (in process), ``remote`` (python-can-remote, two processes)
    and ``vcan`` (SocketCAN, skipped unless ``WAMCTL_VCAN=1`` and a CAN socket opens):
    ``p = peer(lockstep=True, seed=0)`` returns a :class:`Peer` with ``p.host`` (a host as
    above), ``p.server`` (the in-process SimServer, or ``None`` across processes) and
    ``p.kind``. Tests that need the server's internals call ``p.require_server()`` (skips for
    ``remote``).

Helpers: :func:`vcan_available` (with the reason), :func:`free_port`.
"""

from __future__ import annotations

import itertools
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

import can
import pytest

from wamctl.bus import Dispatcher, open_bus
from wamctl.puck import codec
from wamctl.puck.ids import ARM_IDS, HAND_IDS, Group
from wamctl.puck.properties import FT_TABLE, MONITOR_TABLE, MOTOR_TABLE, SAFETY_TABLE, PropertyTable

_counter = itertools.count(1)
ARM_POSITION_KEYS = [(i, Group.MOTOR_POSITION) for i in ARM_IDS]
HAND_POSITION_KEYS = [(i, Group.MOTOR_POSITION) for i in HAND_IDS]


def unique_channel(prefix: str = "emu") -> str:
    """A ``virtual:`` spec no other test uses."""
    return f"virtual:{prefix}-{os.getpid()}-{next(_counter)}"


def free_port() -> int:
    """A free TCP port on 127.0.0.1."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def vcan_available() -> tuple[bool, str]:
    """Whether vcan tests may run here, and why not."""
    if os.environ.get("WAMCTL_VCAN") != "1":
        return False, "vcan tests are off: set WAMCTL_VCAN=1 on a host with a vcan0 interface"
    try:
        s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)  # type: ignore[attr-defined]
    except (OSError, AttributeError) as exc:
        return False, f"no SocketCAN here (CAN socket: {exc})"
    try:
        s.bind((os.environ.get("WAMCTL_VCAN_IFACE", "vcan0"),))
    except OSError as exc:
        return False, f"cannot bind the vcan interface: {exc}"
    finally:
        s.close()
    return True, ""


# --------------------------------------------------------------------------- raw host


class Host:
    """A raw-frame host: a bus, a Dispatcher, and codec helpers (not a driver).

    Property names are looked up in the shared schema; ``table`` says which (default: the
    motor table; pass ``MONITOR_TABLE`` for sleeping pucks, ``SAFETY_TABLE`` for puck 10).
    """

    def __init__(self, spec: str):
        self.spec = spec
        self.bus = open_bus(spec)
        self.dispatcher = Dispatcher(self.bus)

    @staticmethod
    def table_for(node: int) -> PropertyTable:
        return SAFETY_TABLE if node == 10 else (FT_TABLE if node == 8 else MOTOR_TABLE)

    def prop(self, node: int, name: str, table: PropertyTable | None = None):
        return (table or self.table_for(node))[name]

    def get(
        self, node: int, name: str, *, table: PropertyTable | None = None, timeout: float = 0.5
    ) -> int:
        """GET property ``name`` of puck ``node``; the decoded value."""
        p = self.prop(node, name, table)
        r = self.dispatcher.request(
            codec.make_get(node, p.id),
            [(node, Group.OTHER)],
            timeout=timeout,
            match=lambda m: m.data[0] == (0x80 | p.id),
        )
        return codec.decode_reply(r[(node, Group.OTHER)].data, p.id)

    def get_raw(self, node: int, prop_id: int, *, timeout: float = 0.5) -> can.Message:
        r = self.dispatcher.request(
            codec.make_get(node, prop_id), [(node, Group.OTHER)], timeout=timeout
        )
        return r[(node, Group.OTHER)]

    def get_group(
        self, group: int, name: str, nodes: Sequence[int], *, timeout: float = 0.5
    ) -> dict[int, int]:
        p = MOTOR_TABLE[name]
        r = self.dispatcher.request(
            codec.make_get(group, p.id, group=True),
            [(n, Group.OTHER) for n in nodes],
            timeout=timeout,
            match=lambda m: m.data[0] == (0x80 | p.id),
        )
        return {k[0]: codec.decode_reply(v.data, p.id) for k, v in r.items()}

    def set(
        self,
        node: int,
        name: str,
        value: int,
        *,
        table: PropertyTable | None = None,
        group: bool = False,
        width: int = 32,
    ) -> None:
        """SET property ``name`` (never acknowledged)."""
        tab = table or (MOTOR_TABLE if group else self.table_for(node))
        self.dispatcher.send(codec.make_set(node, tab[name].id, value, group=group, width=width))

    def set_blocking(self, node: int, name: str, value: int, **kw) -> None:
        """SET then GET STAT (the SET has been processed when the reply comes, spec §2.2)."""
        self.set(node, name, value, **kw)
        self.get(node, "STAT")

    def wake(
        self,
        nodes: Sequence[int],
        *,
        spacing: float = 0.01,
        settle: float = 0.2,
        timeout: float = 2.0,
    ) -> None:
        """libbarrett-style wake (SET STAT := 2 one at a time), then poll STAT until READY."""
        for n in nodes:
            self.dispatcher.send(codec.make_set(n, MONITOR_TABLE["STAT"].id, 2))
            time.sleep(spacing)
        time.sleep(settle)
        deadline = time.monotonic() + timeout
        for n in nodes:
            while True:
                try:
                    if self.get(n, "STAT", table=MONITOR_TABLE, timeout=0.05) == 2:
                        break
                except TimeoutError:
                    pass
                if time.monotonic() > deadline:
                    raise TimeoutError(f"puck {n} did not wake")

    def positions(
        self, group: int = Group.WAM, nodes: Sequence[int] = ARM_IDS, timeout: float = 0.5
    ) -> dict[int, int | tuple[int, int]]:
        """GET P to ``group``: node → decoded count (or (primary, secondary))."""
        keys = [(n, Group.MOTOR_POSITION) for n in nodes]
        r = self.dispatcher.request(codec.make_get_positions(group), keys, timeout=timeout)
        return {k[0]: codec.decode_position(v.data) for k, v in r.items()}

    def torques(self, arm_values: Sequence[float]) -> None:
        """Two packed torque frames (groups 1 and 2) for pucks 1-7."""
        self.dispatcher.send(codec.make_packed_torques(Group.LOWER_WAM, list(arm_values[:4])))
        self.dispatcher.send(codec.make_packed_torques(Group.UPPER_WAM, list(arm_values[4:7])))

    def tick(self, arm_values: Sequence[float] = (0,) * 7) -> dict[int, int | tuple[int, int]]:
        """One control cycle: GET P to group 4, seven replies, two packed torque frames."""
        pos = self.positions()
        self.torques(arm_values)
        return pos

    def close(self) -> None:
        self.dispatcher.close()
        try:
            self.bus.shutdown()
        except Exception:
            pass


@pytest.fixture
def host() -> Iterator:
    made: list[Host] = []

    def make(spec: str) -> Host:
        h = Host(spec)
        made.append(h)
        return h

    yield make
    for h in made:
        h.close()


@pytest.fixture
def sim_server() -> Iterator:
    from sim_bus.server import SimServer

    made = []

    def make(bus: str | can.BusABC | None = None, **kw) -> SimServer:
        server = SimServer(bus if bus is not None else unique_channel(), **kw)
        made.append(server)
        return server.start()

    yield make
    for s in made:
        s.stop()


# --------------------------------------------------------------------------- subprocess server


@dataclass
class SimProcess:
    """A ``wamctl sim serve`` subprocess."""

    proc: subprocess.Popen
    info: dict = field(default_factory=dict)

    @property
    def spec(self) -> str:
        return self.info["url"]

    def stop(self, timeout: float = 5.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout)
        return self.proc.returncode


def spawn_sim_serve(*args: str, timeout: float = 30.0) -> SimProcess:
    """Start ``wamctl sim serve --port 0 --json ARGS`` and wait for its ready line."""
    cmd = [sys.executable, "-m", "wamctl", "sim", "serve", "--port", "0", "--json", *args]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    sp = SimProcess(proc)
    deadline = time.monotonic() + timeout
    assert proc.stdout is not None
    line = ""
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if line:
            break
        if proc.poll() is not None:
            break
    if not line:
        sp.stop()
        err = proc.stderr.read() if proc.stderr else ""
        raise RuntimeError(f"wamctl sim serve did not start: {err[-2000:]}")
    sp.info = json.loads(line)
    return sp


@pytest.fixture
def sim_process() -> Iterator:
    made: list[SimProcess] = []

    def make(*args: str) -> SimProcess:
        sp = spawn_sim_serve(*args)
        made.append(sp)
        return sp

    yield make
    for sp in made:
        sp.stop()


# --------------------------------------------------------------------------- transports


@dataclass
class Peer:
    """A host connected to an emulator over one transport."""

    kind: str
    host: Host
    server: object | None = None
    process: SimProcess | None = None

    def require_server(self):
        if self.server is None:
            pytest.skip(f"needs the emulator's internals, not reachable over {self.kind}")
        return self.server


TRANSPORTS = ("virtual", "remote", "vcan")


@pytest.fixture(params=TRANSPORTS)
def peer(request, sim_server, sim_process, host) -> Iterator:
    kind = request.param
    if kind == "vcan":
        ok, why = vcan_available()
        if not ok:
            pytest.skip(why)

    def make(
        *,
        lockstep: bool = True,
        seed: int = 0,
        hand: bool = True,
        ft: bool = False,
        auto_activate: bool = True,
        scene: str = "empty",
    ) -> Peer:
        if kind in ("virtual", "vcan"):
            spec = (
                (f"socketcan:{os.environ.get('WAMCTL_VCAN_IFACE', 'vcan0')}",)
                if kind == "vcan"
                else ()
            )
            server = sim_server(
                *spec,
                lockstep=lockstep,
                seed=seed,
                hand=hand,
                ft=ft,
                auto_activate=auto_activate,
                scene=scene,
            )
            return Peer(kind, host(server.channel), server)
        args = ["--seed", str(seed), "--scene", scene]
        if lockstep:
            args.append("--lockstep")
        if not hand:
            args.append("--no-hand")
        if ft:
            args.append("--ft")
        if not auto_activate:
            args.append("--no-auto-activate")
        sp = sim_process(*args)
        return Peer(kind, host(sp.spec), None, sp)

    yield make


# ------------------------------------------------------------------ driver-level fixtures


@pytest.fixture(scope="module")
def dyn():
    """The driver's Pinocchio model (built once per module)."""
    from wamctl.dynamics import WamDynamics

    return WamDynamics()


@pytest.fixture
def robot_on(sim_server):
    """Factory: ``(server, robot) = robot_on(seed=.., lockstep=.., activate=..)``.

    An emulator on its own channel and a driver connected to it through ``wamctl.robot.connect``
    (woken, zeroed and, unless ``activate=False``, ACTIVE). Closed at teardown.
    """
    from wamctl.bus import Dispatcher, open_bus
    from wamctl.robot import connect

    opened = []

    def make(seed: int = 0, *, lockstep: bool = True, activate: bool = True, **kw):
        server = sim_server(lockstep=lockstep, seed=seed, **kw)
        bus = open_bus(server.channel)
        d = Dispatcher(bus)
        opened.append((d, bus))
        robot = connect(d, wake_settle=0.05, ft=False)
        if activate:
            robot.activate(5.0)
        return server, robot

    yield make
    for d, bus in opened:
        d.close()
        bus.shutdown()

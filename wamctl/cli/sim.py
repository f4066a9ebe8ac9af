"""``wamctl sim serve``: run the simulated WAM + BarrettHand as its own process.

::

    wamctl sim serve [--lockstep] [--scene NAME] [--port N] [--bus SPEC] [--seed N]
                     [--ft] [--no-hand] [--json]

The emulator owns an in-process bus — by default a ``wamsim`` channel (``sim:NAME``), on which
the pucks answer in the thread that delivers the frame, so the python-can-remote server's
receive thread hands each host frame straight to the emulated pucks; ``--bus virtual:NAME``
puts them on a python-can ``virtual`` channel instead — and serves it to other processes through an
embedded python-can-remote server on 127.0.0.1 (``--port``, default 54701, 0 = any free port);
drivers connect with ``--bus remote:ws://127.0.0.1:PORT/``. With ``--bus socketcan:vcan0``
(where SocketCAN exists) the pucks sit on that interface instead and no remote server is
started unless ``--port`` is given explicitly.

Once everything listens, one line is printed (a JSON object with ``--json``) so that a parent
process can wait for it::

    {"url": "remote:ws://127.0.0.1:54701/", "bus": "sim:wamctl-sim-1234", "lockstep": true, ...}

SIGTERM and SIGINT stop the server cleanly (exit code 0).
"""

from __future__ import annotations

import argparse
import gc
import os
import signal
import threading

from wamctl.cli import common as C
from wamctl.cli.common import emit

__all__ = ["DEFAULT_PORT", "register", "run"]

DEFAULT_PORT = 54701


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``sim`` with its ``serve`` verb."""
    parser = subparsers.add_parser("sim", help="the simulated WAM + BarrettHand (emulated pucks)")
    verbs = parser.add_subparsers(dest="sim_command", metavar="VERB")
    serve = verbs.add_parser("serve", help="run the emulator as its own process on 127.0.0.1")
    serve.add_argument(
        "--lockstep", action="store_true", help="advance one control period per GET P to group 4"
    )
    serve.add_argument("--scene", default="empty", help="scene name (default: empty)")
    serve.add_argument(
        "--port",
        type=C.port_arg(allow_zero=True),
        default=None,
        help=f"remote server port (default {DEFAULT_PORT}; 0 = any free port)",
    )
    serve.add_argument(
        "--bus",
        default=None,
        type=C.bus_spec_arg,
        metavar="SPEC",
        help="bus for the pucks (default: a private virtual channel)",
    )
    serve.add_argument("--seed", type=C.int_in(0, 2**32 - 1, name="seed"), default=0,
                       help="random seed (default 0)")
    serve.add_argument("--ft", action="store_true", help="add the wrist F/T sensor (puck 8)")
    serve.add_argument("--no-hand", action="store_true", help="no BarrettHand (pucks 11-14)")
    serve.add_argument(
        "--no-auto-activate", action="store_true", help="never press Shift+Activate automatically"
    )
    serve.add_argument(
        "--control-period",
        type=C.float_in(0, 0.1, low_open=True, name="control period"),
        default=0.002,
        help="lockstep control period [s] (default 0.002)",
    )
    serve.add_argument(
        "--physics-dt", type=C.float_in(0, 0.01, low_open=True, name="physics dt"), default=0.001, help="physics step [s] (default 0.001)"
    )
    serve.add_argument("--json", action="store_true", help="print the ready line as JSON")
    serve.set_defaults(func=run)
    parser.set_defaults(func=_help(parser))


def _help(parser: argparse.ArgumentParser):
    def show(args: argparse.Namespace) -> int:
        parser.print_help()
        return 1

    return show


def run(args: argparse.Namespace) -> int:
    """Serve until SIGTERM/SIGINT. Returns the exit code."""
    from wamctl.simulation import RemoteBridge, SimServer
    from wamctl.bus import parse_bus_spec
    from wamctl.errors import ConfigurationError

    spec = args.bus or f"sim:wamctl-sim-{os.getpid()}"
    parsed = parse_bus_spec(spec)
    if parsed.kind == "remote":
        raise ConfigurationError(
            "wamctl sim serve puts the pucks on a virtual or socketcan bus, not a remote one"
        )
    port = args.port
    in_process = parsed.kind in ("virtual", "sim")
    if port is None and in_process:
        port = DEFAULT_PORT
    if port is not None and not in_process:
        raise ConfigurationError(
            "--port serves an in-process channel; with socketcan, connect to the interface directly"
        )
    if port is not None:
        C.check_port_free(port)  # before the (slow) simulator starts
    try:
        server = SimServer(
            spec,
            scene=args.scene,
            lockstep=args.lockstep,
            control_period=args.control_period,
            physics_dt=args.physics_dt,
            seed=args.seed,
            hand=not args.no_hand,
            ft=args.ft,
            auto_activate=not args.no_auto_activate,
        )
    except ValueError as exc:
        raise ConfigurationError(str(exc)) from exc
    stop = threading.Event()

    def _on_signal(signum, frame):
        stop.set()

    old = {s: signal.signal(s, _on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    bridge = None
    server.start()
    # Everything built so far (MuJoCo model, pucks, imports: ~10⁵ objects) is long-lived:
    # move it out of the collector's reach, so that a collection never walks it and stalls
    # the replies of a real-time host for tens of milliseconds (transport_and_timing.md).
    gc.collect()
    gc.freeze()
    try:
        if port is not None:
            interface = "wamsim" if parsed.kind == "sim" else "virtual"
            bridge = RemoteBridge(parsed.channel, port, interface=interface).start()
        url = f"remote:{bridge.url}" if bridge is not None else spec
        payload = {
            "url": url,
            "bus": spec,
            "port": bridge.port if bridge is not None else None,
            "lockstep": server.lockstep,
            "scene": args.scene,
            "seed": args.seed,
            "hand": server.has_hand,
            "ft": server.has_ft,
            "control_period": server.control_period,
            "physics_dt": server.physics_dt,
            "pid": os.getpid(),
        }
        mode = "lockstep" if server.lockstep else "real time"
        emit(
            args,
            payload,
            f"wamctl sim: serving {url} ({mode}, scene {args.scene}, seed {args.seed})",
        )
        while not stop.wait(0.2):
            if server.error is not None and not server.running:
                break
    finally:
        if bridge is not None:
            bridge.close()
        server.stop()
        for s, h in old.items():
            signal.signal(s, h)
    return 0

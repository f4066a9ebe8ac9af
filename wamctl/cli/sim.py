"""``wamctl sim serve|pendant|status``: the simulated WAM + BarrettHand as its own process.

::

    wamctl sim serve [--lockstep] [--scene NAME] [--port N] [--bus SPEC] [--seed N]
                     [--ft] [--no-hand] [--auto-activate per-session|per-zeroing|off] [--json]
    wamctl sim pendant activate|idle|estop|reset [--port N] [--json]
    wamctl sim status [--port N] [--json]

``serve`` runs the simulator until SIGTERM/SIGINT; ``pendant`` and ``status`` talk to a running
one through its control interface (``POST /sim`` on the same port, 127.0.0.1 only; see
``sim_bus/control.py``): press the pendant as a person at the robot would, or see the clock,
scene, seed, simulated time, safety mode and pendant, every puck's STAT and MODE, active
faults and the frame counters. With the default ``--auto-activate per-session`` the simulated
person presses Shift+Activate for each new driver session (after it zeroed or found ZERO = 1
and ran 5 position cycles), but not after a fault or an E-stop: then ``wamctl sim pendant
activate`` (or ``reset``, which also releases an E-stop) is the press.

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

__all__ = ["DEFAULT_PORT", "PENDANT_VERBS", "control_request", "register", "run", "run_pendant",
           "run_status"]

DEFAULT_PORT = 54701
#: ``wamctl sim pendant`` verbs (the simulator maps them to its buttons).
PENDANT_VERBS = ("activate", "idle", "estop", "reset")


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
        "--auto-activate",
        choices=("per-session", "per-zeroing", "off"),
        default="per-session",
        help="when the simulated person presses Shift+Activate (default per-session)",
    )
    serve.add_argument(
        "--no-auto-activate", action="store_true", help="same as --auto-activate off"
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
    serve.add_argument(
        "--sched-fifo", type=int, nargs="?", const=40, default=None, metavar="PRIO",
        help="ask for SCHED_FIFO (default priority 40) for the simulator's threads: a real-time "
        "peer then keeps its pace on a loaded host (requested and reported, never required)",
    )
    serve.add_argument("--json", action="store_true", help="print the ready line as JSON")
    serve.set_defaults(func=run)

    pendant = verbs.add_parser(
        "pendant", help="press the pendant of a running simulator (as a person would)"
    )
    pendant.add_argument("button", choices=PENDANT_VERBS, help="what to press")
    _add_client_arguments(pendant)
    pendant.set_defaults(func=run_pendant)

    status = verbs.add_parser("status", help="show the state of a running simulator")
    _add_client_arguments(status)
    status.set_defaults(func=run_status)
    parser.set_defaults(func=_help(parser))


def _add_client_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--port", type=int, default=DEFAULT_PORT,
        help=f"the simulator's port on 127.0.0.1 (default {DEFAULT_PORT})",
    )
    p.add_argument("--timeout", type=float, default=5.0, help="seconds to wait (default 5)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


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
            auto_activate="off" if args.no_auto_activate else args.auto_activate,
        )
    except ValueError as exc:
        raise ConfigurationError(str(exc)) from exc
    stop = threading.Event()

    def _on_signal(signum, frame):
        stop.set()

    old = {s: signal.signal(s, _on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    bridge = None
    # before any thread starts: Linux threads inherit the policy of the thread that made them
    fifo = _sched_fifo(args.sched_fifo) if args.sched_fifo is not None else None
    server.start()
    # Everything built so far (MuJoCo model, pucks, imports: ~10⁵ objects) is long-lived:
    # move it out of the collector's reach, so that a collection never walks it and stalls
    # the replies of a real-time host for tens of milliseconds (transport_and_timing.md).
    gc.collect()
    gc.freeze()
    try:
        if port is not None:
            interface = "wamsim" if parsed.kind == "sim" else "virtual"
            bridge = RemoteBridge(parsed.channel, port, interface=interface, sim=server).start()
        url = f"remote:{bridge.url}" if bridge is not None else spec
        payload = {
            "url": url,
            "bus": spec,
            "port": bridge.port if bridge is not None else None,
            "lockstep": server.lockstep,
            "clock": "lockstep" if server.lockstep else "realtime",
            "control": f"http://127.0.0.1:{bridge.port}/sim" if bridge is not None else None,
            "auto_activate": server.safety.auto_policy,
            "sched_fifo": fifo,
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


def _sched_fifo(priority: int) -> str | bool:
    """SCHED_FIFO at ``priority`` for this thread (and the threads it starts): True or why not."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
    except (AttributeError, OSError, ValueError) as exc:
        return f"not granted: {exc}"
    return True


# --------------------------------------------------------------------------- control clients


def control_request(port: int, request: dict, *, timeout: float = 5.0) -> dict:
    """Send one control request to the simulator on 127.0.0.1:``port``; its JSON answer.

    Raises
    ------
    BusError
        Nobody answers there, or the answer is not the simulator's.
    ConfigurationError
        The simulator refused the request (its one-line reason).
    """
    import http.client
    import json

    from wamctl.errors import BusError, ConfigurationError

    body = json.dumps(request).encode()
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=timeout)
    try:
        conn.request("POST", "/sim", body, {"Content-Type": "application/json",
                                             "Connection": "close"})
        resp = conn.getresponse()
        raw = resp.read()
    except (OSError, http.client.HTTPException) as exc:
        raise BusError(
            f"no simulator on 127.0.0.1:{port} ({exc}); start one with "
            f"`wamctl sim serve --port {port}`"
        ) from None
    finally:
        conn.close()
    try:
        answer = json.loads(raw)
    except ValueError:
        answer = None
    if not isinstance(answer, dict) or "ok" not in answer:
        raise BusError(
            f"127.0.0.1:{port} answered HTTP {resp.status} without a simulator reply "
            "(an older `wamctl sim serve`, or another server)"
        )
    if not answer["ok"]:
        raise ConfigurationError(f"the simulator refused: {answer.get('error')}")
    return answer


def run_pendant(args: argparse.Namespace) -> int:
    """``wamctl sim pendant VERB``: press the pendant; prints the safety MODE before/after."""
    answer = control_request(args.port, {"cmd": "pendant", "button": args.button},
                             timeout=args.timeout)["pendant"]
    emit(args, answer, f"wamctl sim: pressed {args.button} ({answer['button']}): "
                       f"safety {answer['mode_before']} -> {answer['mode']}")
    return 0


def run_status(args: argparse.Namespace) -> int:
    """``wamctl sim status``: the simulator's clock, safety, pendant, pucks and counters."""
    st = control_request(args.port, {"cmd": "status"}, timeout=args.timeout)["status"]
    emit(args, st, _status_text(st))
    return 0


def _status_text(st: dict) -> str:
    clock = st["clock"]
    rate = clock.get("sim_seconds_per_wall_second")
    kind = "lockstep" if clock["kind"] == "lockstep" else "real time"
    saf = st["safety"]
    pen = saf["pendant"]
    last = pen.get("last_press")
    pucks = ", ".join(
        f"{pid} {p['stat']}" + (f"/{p['mode']}" if "mode" in p else "")
        for pid, p in st["pucks"].items()
    )
    c = st["counters"]
    lines = [
        f"clock      {kind}, physics {clock['physics_dt'] * 1e3:g} ms, control period "
        f"{clock['control_period'] * 1e3:g} ms"
        + (f", {rate:.3f} simulated s per wall s" if rate is not None else ""),
        f"scene      {st['scene']} (seed {st['seed']}), simulated time {st['sim_time']:.3f} s"
        + (", arm resting" if st.get("arm_resting") else ""),
        f"safety     {saf['mode']}, ZERO {saf['zero']}, display '{pen['display']}', "
        f"latched faults: {', '.join(saf['latched_faults']) or 'none'}",
        f"pendant    auto-activate {pen['auto_activate']}"
        + (", HOLD (waiting for a press after a fault or E-stop)" if pen["auto_hold"] else "")
        + (f", activating in {pen['waiting_cycles']} cycles" if pen["waiting_cycles"] else "")
        + (f", last press {last['button']} by {last['by']} at {last['t']:.3f} s" if last else ""),
        f"pucks      {pucks}",
        f"faults     {', '.join(f'{k}={v}' for k, v in st['faults'].items()) or 'none'}",
        f"counters   frames in {c['frames_in']}, out {c['frames_out']}, bad {c['bad_frames']}, "
        f"ticks {c['ticks']}",
    ]
    if st.get("error"):
        lines.append(f"error      {st['error']}")
    return "\n".join(lines)

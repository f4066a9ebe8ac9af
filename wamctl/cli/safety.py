"""``wamctl safety``: the safety module's mode, limits, faults, zero state and pendant.

Reads the safety puck (node 10) only: MODE (ESTOP / IDLE / ACTIVE), the limits VL1/VL2 (m/s)
and TL1/TL2 (N·m at IPNM 2700, and raw), ZERO, and PEN decoded (the five checks SAFE /
WARNING / FAULT, the display character, the lamps, the button held). Nothing is written.
``--watch`` repeats every ``--interval`` seconds (a line per change, or every reading with
``--all``) until Ctrl-C, ``--count`` or ``--seconds``.

JSON: ``{"mode": "IDLE", "zeroed": true, "limits": {"velocity_warning_m_s", ...,
"raw": {"VL1": ...}}, "pendant": {"velocity": "SAFE", ..., "display": "0", "button": "NONE"},
"faults": [], "warnings": []}`` (one per reading with ``--watch``).
"""

from __future__ import annotations

import argparse
import time

from wamctl.cli import common as C
from wamctl.devices.puck import Puck
from wamctl.devices.safety import SafetyModule
from wamctl.errors import PuckTimeoutError, WamError
from wamctl.puck.ids import SAFETY_ID

__all__ = ["read_safety", "register", "run"]


def register(subparsers) -> None:
    p = subparsers.add_parser("safety", help="safety module: mode, limits, faults, zero, pendant",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--watch", action="store_true", help="keep reading until Ctrl-C")
    p.add_argument("--interval", type=C.float_in(0.01, 3600, name="interval"), default=0.25,
                   help="seconds between readings with --watch (default 0.25)")
    p.add_argument("--count", type=C.int_in(1, 10**9, name="count"), default=None,
                   help="with --watch: stop after N readings")
    p.add_argument("--seconds", type=C.seconds_arg(allow_zero=False), default=None,
                   help="with --watch: stop after N seconds")
    p.add_argument("--all", action="store_true", help="with --watch: print every reading, not only changes")
    p.add_argument("--timeout", type=C.float_in(0, 10, low_open=True, name="timeout"), default=0.05,
                   help="seconds per reply (default 0.05)")
    C.add_bus_arguments(p)
    p.set_defaults(func=run)


def read_safety(safety: SafetyModule, timeout: float = 0.05) -> dict:
    """One reading of the safety module as a dict (see the module docstring)."""
    mode = safety.mode(timeout=timeout)
    lim = safety.limits()
    out: dict = {
        "mode": mode.name,
        "zeroed": safety.is_zeroed(),
        "limits": {"velocity_warning_m_s": lim.velocity_warning, "velocity_fault_m_s": lim.velocity_fault,
                   "torque_warning_nm": lim.torque_warning, "torque_fault_nm": lim.torque_fault,
                   "ipnm": lim.ipnm, "raw": lim.raw},
    }
    try:
        pen = safety.pendant_state()
        out["pendant"] = pen.as_dict()
        out["faults"] = list(pen.faults)
        out["warnings"] = list(pen.warnings)
    except WamError as exc:  # a PEN that is not one-hot is worth showing, not fatal
        out["pendant"] = {"invalid": str(exc)}
        out["faults"], out["warnings"] = [], []
    out["reason"] = None
    if mode.name == "ESTOP" or out["faults"]:
        from wamctl.devices.safety import describe_fault

        pen = None if "invalid" in out["pendant"] else safety.pendant_state()
        out["reason"] = describe_fault(int(mode), pen, lim.raw).reason
    return out


def _text(r: dict) -> str:
    lim = r["limits"]
    p = r["pendant"]
    pend = ("PEN invalid: " + p["invalid"]) if "invalid" in p else (
        " ".join(f"{k}={p[k]}" for k in ("velocity", "torque", "voltage", "heartbeat", "other"))
        + f" display '{p['display']}' lights {'I' if p['idle_light'] else '-'}"
        f"{'A' if p['activate_light'] else '-'} button {p['button']}")
    return (f"mode {r['mode']}  {'zeroed' if r['zeroed'] else 'NOT zeroed'}  "
            f"velocity warn/fault {lim['velocity_warning_m_s']:.3f}/{lim['velocity_fault_m_s']:.3f} m/s  "
            f"torque warn/fault {lim['torque_warning_nm']:.2f}/{lim['torque_fault_nm']:.2f} N·m "
            f"(TL1 {lim['raw']['TL1']}, TL2 {lim['raw']['TL2']})\n  pendant: {pend}"
            + (f"\n  FAULTS: {', '.join(r['faults'])}" if r["faults"] else "")
            + (f"\n  reason: {r['reason']}" if r["reason"] else "")
            + (f"\n  warnings: {', '.join(r['warnings'])}" if r["warnings"] else ""))


def run(args: argparse.Namespace) -> int:
    if not args.watch and (args.count is not None or args.seconds is not None or args.all):
        raise C.ConfigurationError("--count, --seconds and --all go with --watch")
    with C.bus_session(args) as session:
        puck = Puck(session.dispatcher, SAFETY_ID)
        try:
            puck.refresh(role=True, timeout=args.timeout)
        except PuckTimeoutError:
            raise PuckTimeoutError(f"the safety puck (node {SAFETY_ID}) does not answer: is the WAM "
                                   "powered and the bus right?", puck=SAFETY_ID) from None
        safety = SafetyModule(puck, config_spacing=0.0)
        if not args.watch:
            r = read_safety(safety, args.timeout)
            C.emit(args, r, _text(r))
            return C.EXIT_OK
        t_end = None if args.seconds is None else time.monotonic() + args.seconds
        n = 0
        last = None
        try:
            while (args.count is None or n < args.count) and (t_end is None or time.monotonic() < t_end):
                r = read_safety(safety, args.timeout)
                n += 1
                key = (r["mode"], r["zeroed"], str(r["pendant"]), str(r["limits"]["raw"]))
                if args.all or key != last:
                    r["t"] = round(time.monotonic(), 3)
                    C.emit(args, r, time.strftime("%H:%M:%S ") + _text(r))
                    last = key
                time.sleep(args.interval)
        except KeyboardInterrupt:
            import sys

            sys.stderr.write(f"wamctl safety: {C.note_interrupt(f'{n} readings')}\n")
            return C.EXIT_INTERRUPTED
    return C.EXIT_OK

"""Per-tick time budget of a lockstep run, by stage (physics, emulator, firmware, host, ...).

:class:`Budget` wraps named functions with timers for one instrumented pass and attributes
each call's time to its stage *exclusively* (a stage's time excludes the stages it calls: the
dispatcher's send excludes the emulator it runs on the ``sim:`` channel, the emulator
excludes the physics). What no stage claims is ``other`` (the host loop itself). The wrappers
add about a microsecond per call, so the instrumented pass is slower than the timed one: the
budget says where the time goes, the uninstrumented factor says how much there is.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Callable, Iterable
from typing import Any

Target = tuple[Any, str]
_MISSING = object()


class Budget:
    """Exclusive time per stage over an instrumented pass.

    Parameters
    ----------
    stages : dict of str to iterable of (owner, attribute name)
        The functions that belong to each stage (methods on classes, functions on modules).
    """

    def __init__(self, stages: dict[str, Iterable[Target]]):
        self.stages = {k: list(v) for k, v in stages.items()}
        self.exclusive: dict[str, float] = dict.fromkeys(self.stages, 0.0)
        self._stack: list[list[float]] = []
        self._saved: list[tuple[Any, str, Any]] = []

    def _wrap(self, stage: str, fn: Callable) -> Callable:
        pc = time.perf_counter
        stack = self._stack
        excl = self.exclusive

        def timed(*a: Any, **k: Any) -> Any:
            frame = [0.0]  # time spent in nested stages
            stack.append(frame)
            t0 = pc()
            try:
                return fn(*a, **k)
            finally:
                dt = pc() - t0
                stack.pop()
                excl[stage] += dt - frame[0]
                if stack:
                    stack[-1][0] += dt

        return timed

    def __enter__(self) -> Budget:
        for stage, targets in self.stages.items():
            for owner, name in targets:
                saved = owner.__dict__.get(name, _MISSING) if isinstance(owner, type) else (
                    getattr(owner, name))
                self._saved.append((owner, name, saved))
                setattr(owner, name, self._wrap(stage, getattr(owner, name)))
        return self

    def __exit__(self, *exc: object) -> None:
        for owner, name, orig in reversed(self._saved):
            if orig is _MISSING:
                delattr(owner, name)
            else:
                setattr(owner, name, orig)
        self._saved.clear()

    def per_tick_us(self, total_s: float, ticks: int) -> dict[str, float]:
        """µs per tick for each stage and ``other`` (= total - stages), plus ``total``."""
        out = {k: round(v / ticks * 1e6, 1) for k, v in self.exclusive.items()}
        out["other"] = round((total_s - sum(self.exclusive.values())) / ticks * 1e6, 1)
        out["total"] = round(total_s / ticks * 1e6, 1)
        return out


def emulator_stages() -> dict[str, list[Target]]:
    """The emulator's side of a lockstep tick, on the in-process ``sim:`` channel."""
    from sim_bus.direct import DirectBus
    from sim_bus.firmware.base import PuckFirmware
    from sim_bus.firmware.motor import MotorPuck
    from sim_bus.firmware.safety import SafetyPuck
    from sim_bus.physics.world import World
    from sim_bus.server import SimServer

    return {
        "physics": [(World, "step")],
        "emulator_decode_dispatch": [(SimServer, "_handle"), (SimServer, "_advance")],
        "firmware": [
            (MotorPuck, "on_packed_torques"),
            (SafetyPuck, "on_packed_torques"),
            (SafetyPuck, "overhear_arm_positions"),
            (SafetyPuck, "overhear"),
            (SafetyPuck, "tick"),
            (PuckFirmware, "on_get"),
            (MotorPuck, "on_get"),
            (PuckFirmware, "on_set"),
            (MotorPuck, "control"),
        ],
        "transport": [(DirectBus, "send"), (DirectBus, "send_frames"), (DirectBus, "recv")],
    }


def host_stages() -> dict[str, list[Target]]:
    """The host's side: codec, dispatcher (the raw host and the driver share these)."""
    from wamctl.bus.dispatcher import Dispatcher, Waiter
    from wamctl.puck import codec

    return {
        "host_codec": [
            (codec, "decode_position"),
            (codec, "make_packed_torques"),
            (codec, "pack_torques"),
            (codec, "decode_reply"),
        ],
        "dispatcher": [
            (Dispatcher, "request"),
            (Dispatcher, "expect"),
            (Dispatcher, "send"),
            (Dispatcher, "drain"),
            (Waiter, "wait"),
        ],
    }


def driver_stages() -> dict[str, list[Target]]:
    """The driver's per-tick path above the dispatcher: update, estimator, blocks, dynamics."""
    from wamctl.control import JointHold, TorqueLimits
    from wamctl.control.estimation import SteadyStateVelocityFilter
    from wamctl.dynamics import WamDynamics
    from wamctl.robot.low_level import LowLevelWam

    dyn = [(WamDynamics, n) for n, v in vars(WamDynamics).items()
           if inspect.isfunction(v) and not n.startswith("_")]
    return {
        "driver_update_command": [(LowLevelWam, "update"), (LowLevelWam, "command_torques")],
        "estimator": [(SteadyStateVelocityFilter, "update")],
        "blocks": [(JointHold, "update"), (TorqueLimits, "update")],
        "dynamics": dyn,
    }

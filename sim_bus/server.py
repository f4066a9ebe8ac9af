"""The emulator's server: binds the emulated pucks to a CAN bus, with one of two clocks.

::

    with SimServer("virtual:wam", lockstep=True, seed=1) as server:
        ...  # a driver on virtual:wam discovers, wakes, zeroes and torques the simulated WAM

Receive path
    One thread reads the bus. Each host frame is decoded once with :mod:`wamctl.puck.codec`
    and dispatched through precomputed tables (node id → puck, group → member pucks, rebuilt
    only when a GRPA/B/C changes). Replies go out on the same bus; frames a puck sends to a
    group are also *overheard* by the other members of that group (the safety puck listens to
    group 3), as on a real bus. Pucks never send unasked frames. The tick's GET P to group 4
    is answered in one pass over the arm pucks (``_tick_frames``: the same bytes and state
    changes as the per-puck path, which takes over whenever a fault or an unusual group makes
    the one pass not apply).

Clocks
    *Real time* (``lockstep=False``): physics runs on its own thread, one step per
    ``physics_dt`` to absolute deadlines, sleeping in between (a busy thread would ruin the
    driver's timing, see ``shared/notes/transport_and_timing.md``). *Lockstep*
    (``lockstep=True``): **each GET P addressed to group 4 first advances physics by exactly
    one control period with the torques latched so far, then the pucks answer** (INTERFACES.md
    "LOCKSTEP RULE"). Simulated time then moves only with the driver's ticks: deterministic,
    as fast as the CPU allows, in one process or across two.

Threads and the World
    Only one thread ever steps the World (the physics thread in real time, the receive thread
    — or whoever calls :meth:`SimServer.advance` — in lockstep; ownership is handed over
    explicitly). The pucks never touch the World: after each step the server copies the
    motor-side state into small :class:`~sim_bus.firmware.motor.Plant` objects, and before the
    next step it applies the torques the pucks left there. Everything that touches pucks or the
    World holds :attr:`SimServer.lock`, briefly.

Firmware and faults
    The firmware sees the server only through :class:`~sim_bus.firmware.host.PuckHost`; the
    fault injector only through public hooks (:meth:`SimServer.put_frame`,
    :meth:`SimServer.release_encoder`, :meth:`SimServer.encoder_stuck`, and the World's
    :meth:`~sim_bus.physics.World.scale_friction`).

Timing rules (documented for the drivers, see ``sim_bus/README.md``)
    * Wake: after SET STAT := 2 a puck drops off the bus for :attr:`SimServer.wake_delay`
      (default 30 ms), then answers READY. The firmware's delays (this one and the pendant's
      lights) run on :meth:`SimServer.delay_clock`: wall-clock time by default, in both modes
      (``delays="wall"``: a driver that sleeps through the wake, as libbarrett and
      ``wamctl.robot.connect`` do, finds its pucks back); with ``delays="simulated"`` on
      simulated time, so in lockstep a wake completes only as the driver ticks (or
      :meth:`SimServer.advance` runs), however long or short the wall-clock waits are.
    * Safety velocity, heartbeat, escalation and the auto-activate count use *simulated* time.

The arm at rest
    From power-up until an arm puck first drives its motor (Shift+Activate → TORQUE, or a
    puck-side position mode), the arm *rests* in its home pose, as the arm a person zeroes
    does (spec §4.4 step 6: "the arm must be resting in it"): every arm motor gets
    :data:`REST_DAMPING` instead of the resistive braking, so the unpowered wrist does not sink
    in the wall-clock seconds before the first session (in real time it sank 0.5 rad in 9 s,
    and the driver then zeroed a pose that was not home: its gravity model was wrong by that
    much, and the wrist turned in gravity compensation). After the first drive the idle arm
    brakes resistively as before. ``pendant reset`` after an E-stop puts the arm back in the
    home pose to rest again (the person who re-zeroes it does).

Control interface
    :class:`RemoteBridge` also answers one JSON request per HTTP POST on ``/sim`` of its port
    (127.0.0.1 only): ``{"cmd": "status"}``, ``{"cmd": "pendant", "button": "activate"}``; see
    :mod:`sim_bus.control`.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import Counter
from typing import Any

import can
import numpy as np

from sim_bus.faults import DelayedSender, FaultInjector
from sim_bus.firmware.base import Frame, PuckFirmware
from sim_bus.firmware.ft import ForceTorquePuck
from sim_bus.firmware.hand import HandPuck
from sim_bus.firmware.motor import ArmPuck, Plant
from sim_bus.firmware.safety import Pendant, SafetyPuck
from wamctl.bus import open_bus
from wamctl.errors import ProtocolError
from wamctl.puck import codec
from wamctl.puck.ids import (
    ARM_IDS,
    FROM_MASK,
    GROUP_FLAG,
    HAND_IDS,
    NODE_ID_MASK,
    NODE_ID_WIDTH,
    SAFETY_ID,
    Group,
)
from wamctl.puck.properties import MotorMode, SafetyMode, Status

__all__ = ["DEFAULT_WAKE_DELAY", "REST_DAMPING", "RemoteBridge", "SimServer", "check_period"]

log = logging.getLogger(__name__)

#: Wall-clock time a puck stays off the bus after SET STAT := 2 [s].
DEFAULT_WAKE_DELAY = 0.030
#: Motor-side damping that keeps the resting arm in its pose before it is first driven
#: [N·m·s/rad] (implicit tendon damping: stable at any value; < 3e-6 rad in 10 s at J1-J7).
REST_DAMPING = 1e5
_PROP_P = codec.PROP_P
_TORQUE_HEADER = codec.TORQUE_HEADER
_LIBBARRETT_HAND_HEADER = 0xFB  # spec §6.7


def check_period(control_period: float, physics_dt: float) -> int:
    """Physics steps per control period; the period must be an integer multiple of the step.

    Tolerates float rounding (0.003 / 0.001 = 2.9999999999999996 → 3), nothing more.

    Raises
    ------
    ValueError
        If either is not positive and finite, or the ratio is not an integer.
    """
    for name, v in (("control_period", control_period), ("physics_dt", physics_dt)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a positive number of seconds, got {v!r}")
    ratio = control_period / physics_dt
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-9 * max(1.0, ratio):
        raise ValueError(
            f"control_period {control_period!r} s is not an integer multiple of physics_dt "
            f"{physics_dt!r} s (ratio {ratio!r})"
        )
    return int(n)


class SimServer:
    """The simulated WAM + BarrettHand on a CAN bus.

    Parameters
    ----------
    bus : str or can.BusABC
        ``"virtual:NAME"`` (or any :func:`wamctl.bus.open_bus` spec) — the server opens and
        closes it — or an open bus, which the server uses but does not close.
    scene : str
        Scene name for :class:`sim_bus.physics.World`.
    lockstep : bool
        Lockstep clock (see the module docstring) instead of real time.
    control_period : float
        Simulated time one GET P to group 4 advances in lockstep [s].
    physics_dt : float
        Physics step [s]; ``control_period`` must be an integer multiple of it.
    seed : int
        Seeds the World, the encoder offsets and the fault injector.
    hand : bool
        Emulate the BH8-280 (pucks 11-14).
    ft : bool
        Emulate the wrist F/T sensor (puck 8).
    auto_activate : bool or str
        The pendant policy: ``"per-session"`` (``True``, the default) presses Shift+Activate
        for every driver session once it is zeroed (or finds ZERO = 1) and runs its loop;
        ``"per-zeroing"`` once per zeroing; ``"off"`` (``False``) never (rules in
        :mod:`sim_bus.firmware.safety`).
    faults : FaultInjector, optional
        Default: a fresh, inactive injector seeded from ``seed``.
    wake_delay : float
        Drop-off after SET STAT := 2 [s], on :meth:`delay_clock`.
    delays : {"wall", "simulated"}
        The clock of the firmware's delays (wake drop-off, pendant lights): wall-clock time
        (the default) or simulated time (:attr:`sim_time`).
    world : object, optional
        A ready World (or a stand-in with the same motor-side API) instead of building one.

    Raises
    ------
    ValueError
        If ``control_period`` is not an integer multiple of ``physics_dt``.

    Attributes
    ----------
    world : sim_bus.physics.World
    pucks : dict of int to PuckFirmware
    safety : SafetyPuck
    pendant : Pendant
    faults : FaultInjector
    lock : threading.RLock
        Held while pucks or the World are touched; hold it to inspect them from a test.
    events : list of tuple
        ``(sim_time, kind, detail)``: faults, E-stops, pendant presses, auto-activation.
    stats : collections.Counter
        ``frames_in``, ``frames_out``, ``ticks``, ``bad_frames``, ``handler_errors``, ...
    """

    def __init__(
        self,
        bus: str | can.BusABC = "virtual:wamctl-sim",
        *,
        scene: str = "empty",
        lockstep: bool = False,
        control_period: float = 0.002,
        physics_dt: float = 0.001,
        seed: int = 0,
        hand: bool = True,
        ft: bool = False,
        auto_activate: bool | str = True,
        faults: FaultInjector | None = None,
        wake_delay: float = DEFAULT_WAKE_DELAY,
        world: Any = None,
        delays: str = "wall",
    ):
        if delays not in ("wall", "simulated"):
            raise ValueError(f"delays must be 'wall' or 'simulated', got {delays!r}")
        self.delays = delays
        self.substeps = check_period(control_period, physics_dt)
        self.control_period = float(control_period)
        self.physics_dt = float(physics_dt)
        self.lockstep = bool(lockstep)
        self.seed = int(seed)
        self.scene = scene
        self.has_hand = bool(hand)
        self.has_ft = bool(ft)
        self.wake_delay = float(wake_delay)
        self.lock = threading.RLock()
        self.events: list[tuple[float, str, str]] = []
        self.stats: Counter[str] = Counter()
        self.error: BaseException | None = None
        self._bus_spec = bus if isinstance(bus, str) else None
        self._bus: can.BusABC | None = None if isinstance(bus, str) else bus
        self._owns_bus = isinstance(bus, str)
        self._power_cycles: Counter[int] = Counter()
        self._steps = 0
        self._owner: int | None = None
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._started = False
        self._delayed: DelayedSender | None = None
        self._direct = False
        self._rest = True  # the arm rests in its pose until first driven (module docstring)
        self._wall0: float | None = None
        self._sim0 = 0.0

        if world is None:
            from sim_bus.physics.registry import make_world

            world = make_world(scene, seed=seed, timestep=physics_dt, hand=hand, ft=ft)
        self.world = world

        # motor-side snapshots the pucks read and write
        self.arm_plant = Plant(7)
        self.hand_plant = Plant(4)
        self.secondary_plant = Plant(3)
        self.strain = [0.0, 0.0, 0.0]
        self.ft_wrench = [0.0] * 6
        self.ft_accel = [0.0] * 3
        self._buf7 = np.empty(7)
        self._buf7v = np.empty(7)
        self._buf4 = np.empty(4)
        self._buf3 = np.empty(3)
        self._buf6 = np.empty(6)
        self._hand_prev: list[float] | None = None
        self._hand_prev_t = 0.0

        self.faults = faults if faults is not None else FaultInjector(seed=self.seed + 7919)
        self.faults.attach(self)

        pucks: dict[int, PuckFirmware] = {}
        self.arm_pucks: tuple[ArmPuck, ...] = tuple(
            ArmPuck(i, plant=self.arm_plant, server=self, physics_dt=physics_dt) for i in ARM_IDS
        )
        for p in self.arm_pucks:
            pucks[p.id] = p
        self.safety = SafetyPuck(server=self, auto_activate=auto_activate)
        pucks[SAFETY_ID] = self.safety
        self.hand_pucks: tuple[HandPuck, ...] = ()
        if hand:
            self.hand_pucks = tuple(
                HandPuck(
                    i,
                    plant=self.hand_plant,
                    secondary=self.secondary_plant,
                    strain=self.strain,
                    server=self,
                    physics_dt=physics_dt,
                )
                for i in HAND_IDS
            )
            for p in self.hand_pucks:
                pucks[p.id] = p
        self.ft_puck: ForceTorquePuck | None = None
        if ft:
            self.ft_puck = ForceTorquePuck(wrench=self.ft_wrench, accel=self.ft_accel, server=self)
            pucks[8] = self.ft_puck
        self.pucks = dict(sorted(pucks.items()))
        self.pendant = Pendant(self.safety, self.lock)

        self._nodes: dict[int, tuple[PuckFirmware, ...]] = {}
        self._tick_group: tuple[PuckFirmware, ...] | None = None
        self._tick_listeners_ok = False
        self._members: list[tuple[PuckFirmware, ...]] = [()] * 32
        self._routes_dirty = True
        self._aux_ids = frozenset(pid for pid in self.pucks if pid in HAND_IDS or pid == 8)
        self._aux_groups: frozenset[int] = frozenset()
        self._aux_stale = False
        self._controlled: tuple[PuckFirmware, ...] = ()
        self._arm_tau_sent: list[float] | None = None
        self._hand_tau_sent: list[float] | None = None
        self._control_dirty = True
        self._refresh_state()

    # ------------------------------------------------------------------ public API

    @property
    def sim_time(self) -> float:
        """Simulated time [s] (physics steps x physics_dt)."""
        return self._steps * self.physics_dt

    @property
    def bus(self) -> can.BusABC | None:
        """The bus the pucks are on (``None`` before :meth:`start` when given a spec)."""
        return self._bus

    @property
    def channel(self) -> str | None:
        """The bus spec given (``"virtual:NAME"``), if any."""
        return self._bus_spec

    def start(self) -> SimServer:
        """Open the bus (if given a spec) and start the receive (and physics) threads."""
        if self._started:
            return self
        if self._bus is None:
            assert self._bus_spec is not None
            self._bus = open_bus(self._bus_spec)
        # the one seam: a bus that takes a handler (the wamsim channel, sim_bus.direct) has
        # its frames processed in the sender's thread; any other python-can bus is read by a
        # receive thread
        self._direct = callable(getattr(self._bus, "set_handler", None)) and callable(
            getattr(self._bus, "send_frames", None)
        )
        self._stop.clear()
        self._threads = []
        if self._direct:
            # wamsim channel: frames are handled in the sender's thread, no receive thread
            self._bus.set_handler(self._handle_guarded)
        else:
            self._threads.append(threading.Thread(target=self._rx_loop, name="sim-rx", daemon=True))
        if not self.lockstep:
            self._threads.append(
                threading.Thread(target=self._physics_loop, name="sim-physics", daemon=True)
            )
        self._started = True
        self._wall0, self._sim0 = time.monotonic(), self.sim_time
        for t in self._threads:
            t.start()
        return self

    def stop(self) -> None:
        """Stop the threads and close the bus if the server opened it. Idempotent."""
        if not self._started:
            return
        self._stop.set()
        if self._direct and self._bus is not None:
            self._bus.set_handler(None)
        for t in self._threads:
            if t is not threading.current_thread():
                t.join(timeout=2.0)
        self._threads = []
        if self._delayed is not None:
            self._delayed.close()
            self._delayed = None
        if self._owns_bus and self._bus is not None:
            try:
                self._bus.shutdown()
            except Exception:  # already closed / remote gone
                pass
            self._bus = None
        self._started = False

    def __enter__(self) -> SimServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def running(self) -> bool:
        return self._started and all(t.is_alive() for t in self._threads)

    def check(self) -> None:
        """Re-raise the error that stopped the simulation (physics divergence, dead bus)."""
        if self.error is not None:
            raise self.error

    def advance(self, periods: int = 1) -> None:
        """Advance physics by ``periods`` control periods now (lockstep helper for tests).

        The pucks' controllers and the safety timers run as for a GET P tick, but no frame is
        sent or answered.
        """
        with self.lock:
            for _ in range(int(periods)):
                self._advance(self.substeps)

    def delay_clock(self) -> float:
        """Now on the clock of the firmware's delays [s] (see ``delays``)."""
        if self.delays == "simulated":
            return self.sim_time
        return time.monotonic()

    def encoder_stuck(self, puck_id: int) -> bool:
        """The stuck-encoder fault holds puck ``puck_id``'s count (the firmware asks)."""
        return puck_id in self.faults.stuck

    def release_encoder(self, puck_id: int) -> None:
        """End the stuck-encoder fault of puck ``puck_id`` (the fault injector calls this)."""
        p = self.pucks.get(puck_id)
        if p is not None and hasattr(p, "unstick"):
            with self.lock:
                p.unstick()

    def put_frame(self, msg: can.Message) -> None:
        """Put ``msg`` on the bus now, as a device on it would (garbage and error frames)."""
        self._raw_send(msg)

    def log_event(self, kind: str, detail: str = "") -> None:
        """Record an event (the firmware calls this)."""
        self.events.append((self.sim_time, kind, detail))
        log.info("sim t=%.3f %s %s", self.sim_time, kind, detail)

    def rng_for(self, puck_id: int) -> np.random.Generator:
        """A generator for puck ``puck_id``'s next power-up (seeded, distinct per power cycle)."""
        n = self._power_cycles[puck_id]
        self._power_cycles[puck_id] += 1
        return np.random.default_rng(np.random.SeedSequence([self.seed, puck_id, n]))

    def invalidate_routes(self) -> None:
        """A GRPA/B/C changed: rebuild the group tables before the next frame."""
        self._routes_dirty = True

    def invalidate_control(self) -> None:
        """A puck's need for per-step control changed."""
        self._control_dirty = True

    def snapshot(self) -> dict[str, Any]:
        """A JSON-friendly summary (modes, counts, safety state)."""
        with self.lock:
            return {
                "sim_time": self.sim_time,
                "lockstep": self.lockstep,
                "safety_mode": SafetyMode(self.safety.values["MODE"]).name,
                "zero": self.safety.values.get("ZERO", 0),
                "pucks": {
                    pid: {
                        "stat": Status(p.values["STAT"]).name if p.powered else "OFF",
                        "mode": p.values.get("MODE", 0),
                    }
                    for pid, p in self.pucks.items()
                },
                "stats": dict(self.stats),
            }

    # ------------------------------------------------------------------ routing tables

    def _build_routes(self) -> None:
        members: list[list[PuckFirmware]] = [[] for _ in range(32)]
        nodes: dict[int, tuple[PuckFirmware, ...]] = {}
        for pid, p in self.pucks.items():
            nodes[pid] = (p,)
            for g in sorted(set(p.groups)):
                members[g].append(p)
        self._members = [tuple(m) for m in members]
        self._nodes = nodes
        # the one-pass tick (_tick_frames): group 4 is exactly the arm pucks, which have no
        # secondary encoder, and only the safety puck listens to their replies
        arm = self._members[Group.WAM]
        plain = arm == self.arm_pucks and all(
            getattr(type(p), "secondary_count", None) is ArmPuck.secondary_count
            and type(p).on_get is ArmPuck.on_get
            for p in arm
        )
        self._tick_group = arm if plain else None
        self._tick_listeners_ok = self._members[Group.MOTOR_POSITION] == (self.safety,)
        self._aux_groups = frozenset(
            g for g, m in enumerate(self._members) if any(p.id in self._aux_ids for p in m)
        )
        self._routes_dirty = False

    def _build_control(self) -> None:
        self._controlled = tuple(p for p in self.pucks.values() if p.needs_control)
        if hasattr(self.world, "set_arm_motor_braking"):
            self.world.set_arm_motor_braking(self._arm_braking())
        self._control_dirty = False

    def _push_torques(self) -> None:
        arm = self.arm_plant.tau
        if arm != self._arm_tau_sent:
            self.world.set_arm_motor_torques(arm)
            self._arm_tau_sent = list(arm)
        if self.has_hand:
            hand = self.hand_plant.tau
            if hand != self._hand_tau_sent:
                self.world.set_hand_motor_torques(hand)
                self._hand_tau_sent = list(hand)

    # ------------------------------------------------------------------ physics

    def refresh(self) -> None:
        """Copy the World's state into the pucks' plants now (after moving the world by hand)."""
        with self.lock:
            self._refresh_state()

    def _refresh_state(self) -> None:
        self._refresh_arm()
        self._refresh_aux()

    def _refresh_arm(self) -> None:
        w = self.world
        ap = self.arm_plant
        ap.q = w.arm_motor_positions(out=self._buf7).tolist()
        ap.qd = w.arm_motor_velocities(out=self._buf7v).tolist()
        ap.version += 1

    def _refresh_aux(self) -> None:
        """Hand and F/T state: refreshed lazily, when a frame for those pucks arrives."""
        self._aux_stale = False
        w = self.world
        if self.has_hand:
            hp = self.hand_plant
            q = w.hand_motor_positions(out=self._buf4).tolist()
            t = self.sim_time
            prev = self._hand_prev
            if prev is not None and t > self._hand_prev_t:
                inv = 1.0 / (t - self._hand_prev_t)
                hp.qd = [(a - b) * inv for a, b in zip(q, prev, strict=True)]
            self._hand_prev, self._hand_prev_t = q, t
            hp.q = q
            hp.version += 1
            self.secondary_plant.q = w.hand_secondary_positions(out=self._buf3).tolist()
            self.strain[:] = w.fingertip_torques(out=self._buf3).tolist()
        if self.has_ft:
            self.ft_wrench[:] = w.ft_wrench(out=self._buf6).tolist()
            self.ft_accel[:] = w.ft_accel(out=self._buf3).tolist()

    def _advance(self, n: int) -> None:
        """``n`` physics steps (caller holds the lock)."""
        if self.error is not None:
            return
        ident = threading.get_ident()
        if self._owner != ident:
            if hasattr(self.world, "bind_thread"):
                self.world.bind_thread()
            self._owner = ident
        if self._control_dirty:
            self._build_control()
        w = self.world
        dt = self.physics_dt
        try:
            controlled = self._controlled
            if not controlled:
                self._push_torques()
                w.step(n)
                self._steps += n
                self._refresh_arm()
                self._aux_stale = bool(self._aux_ids)
            else:
                for _ in range(n):
                    t = self.sim_time
                    for p in controlled:
                        p.control(t, dt)
                    self._push_torques()
                    w.step(1)
                    self._steps += 1
                    self._refresh_state()
                    if self._control_dirty:
                        self._build_control()
                        controlled = self._controlled
            self.safety.tick(self.sim_time)
        except Exception as exc:  # PhysicsDivergence and friends: stop the world, keep the error
            self.error = exc
            self.log_event("error", f"{type(exc).__name__}: {exc}")
            log.error("simulation stopped: %s", exc)

    def _physics_loop(self) -> None:
        dt = self.physics_dt
        deadline = time.monotonic()
        sleep = time.sleep
        monotonic = time.monotonic
        while not self._stop.is_set():
            with self.lock:
                self._advance(1)
            deadline += dt
            now = monotonic()
            wait = deadline - now
            if wait > 0:
                sleep(wait)
            else:
                # behind: still let the interpreter go after every step, so a frame waiting
                # in the bus threads is answered now, not after the catch-up (a catch-up
                # that never sleeps holds it for a whole switch interval, 5 ms)
                sleep(0)
                if wait < -0.05:  # far behind (host stall): drop the lost time, don't sprint
                    self.stats["physics_overruns"] += 1
                    deadline = now

    # ------------------------------------------------------------------ receive path

    def _rx_loop(self) -> None:
        bus = self._bus
        assert bus is not None
        stop = self._stop
        handle = self._handle
        while not stop.is_set():
            try:
                msg = bus.recv(timeout=0.05)
            except Exception as exc:
                if not stop.is_set():
                    self.error = exc
                    log.error("sim receive thread stopped: %s", exc)
                return
            if msg is None:
                continue
            self._handle_guarded(msg, handle)

    def _handle_guarded(self, msg: can.Message, handle: Any = None) -> None:
        """Handle one frame; a bug in a handler is recorded and logged, never kills the bus."""
        try:
            (handle or self._handle)(msg)
        except Exception as exc:
            self.stats["handler_errors"] += 1
            self.error = self.error or exc
            log.exception("sim: handler failed on %s", msg)

    def _handle(self, msg: can.Message) -> None:
        self.stats["frames_in"] += 1
        if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id:
            self.stats["ignored_frames"] += 1
            return
        aid = msg.arbitration_id
        if aid > 0x7FF:
            self.stats["bad_frames"] += 1
            return
        if self._routes_dirty:
            self._build_routes()
        src = (aid & FROM_MASK) >> NODE_ID_WIDTH
        dst = aid & NODE_ID_MASK
        is_group = aid & GROUP_FLAG
        data = msg.data
        faults = self.faults
        if src != 0:
            # a frame from a puck (another emulator, garbage): group members overhear it
            if is_group:
                with self.lock:
                    for p in self._members[dst]:
                        if p.id != src and p.online:
                            p.overhear(src, dst, bytes(data))
            return
        targets = self._members[dst] if is_group else self._nodes.get(dst, ())
        if self._aux_stale and (dst in self._aux_groups if is_group else dst in self._aux_ids):
            with self.lock:
                self._refresh_aux()
        n = len(data)
        out: list[Frame] = []
        silent = faults.silent
        with self.lock:
            if n == 1:
                prop = data[0]
                if prop & 0x80:
                    self.stats["bad_frames"] += 1
                    return
                if is_group and dst == Group.WAM and prop == _PROP_P:
                    self.stats["ticks"] += 1
                    if self.lockstep:
                        self._advance(self.substeps)
                    fast = self._tick_frames(targets)
                    if fast is not None:
                        self._send_frames(fast)
                        if faults.garbage_rate and faults.maybe_garbage():
                            faults.inject_garbage(1)
                        return
                for p in targets:
                    if p.online and p.id not in silent:
                        out += p.on_get(prop)
            elif n == 8 and data[0] == _TORQUE_HEADER:
                if is_group:
                    values = codec.unpack_torques(data)
                    for p in targets:
                        if p.online and (not silent or p.id not in silent):
                            p.on_packed_torques(dst, values)
                else:
                    self.stats["bad_frames"] += 1
            elif n == 4 or n == 6:
                try:
                    prop, value = codec.decode_set(bytes(data))
                except ProtocolError:
                    self.stats["bad_frames"] += 1
                    return
                for p in targets:
                    if p.online and p.id not in silent:
                        out += p.on_set(prop, value)
            else:
                if n == 8 and data[0] == _LIBBARRETT_HAND_HEADER:
                    self.stats["bad_torque_header"] += 1
                else:
                    self.stats["bad_frames"] += 1
                return
            if out:
                out = self._overhear_all(out)
        if out:
            self._send_frames(out)
        if faults.garbage_rate and faults.maybe_garbage():
            faults.inject_garbage(1)

    def _tick_frames(self, targets: tuple[PuckFirmware, ...]) -> list[Frame] | None:
        """The seven position replies of a GET P to group 4 in one pass (lock held).

        The common case of every tick: the group is exactly the arm pucks, all READY and on the
        bus, no fault is active, no puck's ``position_frame`` is replaced on the instance (a
        test that records every reply), and the safety puck is the only listener of the replies
        and not in the middle of a cycle. Then the counts are encoded here and the safety puck
        overhears them in one call (:meth:`SafetyPuck.overhear_arm_positions`) — the same
        bytes and the same state changes as the per-puck path. Returns ``None`` (nothing done)
        when the case does not hold, and the caller takes the per-puck path.
        """
        if targets is not self._tick_group or not self._tick_listeners_ok:
            return None
        faults = self.faults
        if faults.silent or faults.stuck or faults.drop_rate:
            return None
        safety = self.safety
        if safety.between_samples or not safety.online:
            return None
        frames: list[Frame] = []
        raws: list[int] = []
        ready = Status.READY
        encode = codec.encode_position
        for p in targets:
            if (
                not p.online
                or p.values["STAT"] != ready
                or "position_frame" in p.__dict__  # replaced on the instance (a test records)
            ):
                return None
            raw = p.wrapped_count()  # what position_frame sends, through the one codec
            raws.append(raw)
            frames.append((p.position_reply_id, encode(raw)))
        for p in targets:
            p.stats["gets"] += 1
        safety.overhear_arm_positions(raws)
        return frames

    def _overhear_all(self, frames: list[Frame]) -> list[Frame]:
        """Apply the drop fault, let group members overhear what is really sent (lock held)."""
        faults = self.faults
        kept = frames
        if faults.drop_rate:
            kept = [f for f in frames if not faults.drop()]
        members = self._members
        for aid, data in kept:
            src = (aid & FROM_MASK) >> NODE_ID_WIDTH
            g = aid & NODE_ID_MASK
            for p in members[g]:
                if p.id != src and p.online:
                    p.overhear(src, g, data)
        return kept

    def _send_frames(self, frames: list[Frame]) -> None:
        faults = self.faults
        delayed = faults.latency or faults.jitter
        if self._direct and not delayed:
            try:
                self.stats["frames_out"] += self._bus.send_frames(frames)
            except Exception as exc:
                if not self._stop.is_set():
                    self.stats["send_errors"] += 1
                    log.warning("sim: send failed: %s", exc)
            return
        for aid, data in frames:
            msg = can.Message(arbitration_id=aid, data=data, is_extended_id=False, check=False)
            if delayed:
                if self._delayed is None:
                    self._delayed = DelayedSender(self._raw_send)
                faults.delayed += 1
                self._delayed.submit(msg, faults.delay())
            else:
                self._raw_send(msg)

    def _raw_send(self, msg: can.Message) -> None:
        bus = self._bus
        if bus is None:
            return
        try:
            bus.send(msg, timeout=0.1)
            self.stats["frames_out"] += 1
        except Exception as exc:
            if not self._stop.is_set():
                self.stats["send_errors"] += 1
                log.warning("sim: send of %#05x failed: %s", msg.arbitration_id, exc)

    # ------------------------------------------------------------------ the resting arm

    @property
    def resting(self) -> bool:
        """The arm still rests in its pose (no arm puck has driven its motor since power-up)."""
        return self._rest

    def _arm_braking(self) -> list[float]:
        """Motor-side damping per arm motor now: rest, resistive braking, or none (lock held)."""
        brakes = [p.brake_damping for p in self.arm_pucks]
        if self._rest:
            if all(p.braking for p in self.arm_pucks):
                return [REST_DAMPING] * len(brakes)
            self._rest = False
            self.log_event("arm_released", "an arm puck drives its motor: the arm left its rest")
        return brakes

    def rest_at_home(self) -> None:
        """Put the arm back in the home pose, at rest until it is next driven (a person does)."""
        from wamctl.models import config as C

        with self.lock:
            if hasattr(self.world, "set_arm_joint_positions"):
                self.world.set_arm_joint_positions(C.HOME_WAM7W)
            self._rest = True
            self._control_dirty = True
            self._refresh_state()
            self.log_event("arm_rest", "arm placed in the home pose")

    # ------------------------------------------------------------------ pendant and status

    def press_pendant(self, verb: str) -> dict[str, Any]:
        """Press the pendant as a person: ``activate``, ``idle``, ``estop`` or ``reset``.

        ``reset`` from E-stop also puts the arm back in its home pose (:meth:`rest_at_home`),
        ready to be woken and zeroed again.

        Returns
        -------
        dict
            ``{"button", "mode_before", "mode"}`` (safety MODE names).

        Raises
        ------
        ValueError
            For an unknown verb.
        """
        from sim_bus.firmware.safety import PENDANT_VERBS

        button = PENDANT_VERBS.get(verb, verb)
        with self.lock:
            before = SafetyMode(self.safety.values["MODE"])
            self.pendant.press(button)
            if button == "reset" and before == SafetyMode.ESTOP:
                self.rest_at_home()
            return {
                "button": button,
                "mode_before": before.name,
                "mode": SafetyMode(self.safety.values["MODE"]).name,
            }

    def status(self) -> dict[str, Any]:
        """Everything ``wamctl sim status`` shows, JSON-friendly.

        Returns
        -------
        dict
            ``clock`` (kind, physics_dt, control_period, measured simulated seconds per wall
            second), ``scene``, ``seed``, ``sim_time``, ``safety`` (mode, statuses, latched
            faults, pendant), ``pucks`` (id → stat, mode), ``faults`` (the injector's active
            faults), ``arm_resting``, ``counters`` (frames in/out, bad frames, ...),
            ``error``, ``events`` (the last 20).
        """
        with self.lock:
            wall = None if self._wall0 is None else time.monotonic() - self._wall0
            rate = (self.sim_time - self._sim0) / wall if wall else None
            f = self.faults
            faults: dict[str, Any] = {}
            for name in ("drop_rate", "latency", "jitter", "garbage_rate"):
                v = getattr(f, name, 0.0)
                if v:
                    faults[name] = v
            for name in ("silent", "stuck"):
                ids = sorted(getattr(f, name, ()) or ())
                if ids:
                    faults[name] = ids
            pucks = {}
            for pid, p in self.pucks.items():
                entry: dict[str, Any] = {
                    "stat": Status(p.values["STAT"]).name if p.powered else "OFF",
                }
                if pid != SAFETY_ID:
                    mode = p.values.get("MODE", 0)
                    try:
                        entry["mode"] = MotorMode(mode).name
                    except ValueError:
                        entry["mode"] = int(mode)
                pucks[str(pid)] = entry
            counters = {
                k: int(self.stats.get(k, 0))
                for k in ("frames_in", "frames_out", "bad_frames", "ticks")
            }
            counters.update({k: int(v) for k, v in self.stats.items() if k not in counters})
            return {
                "clock": {
                    "kind": "lockstep" if self.lockstep else "realtime",
                    "physics_dt": self.physics_dt,
                    "control_period": self.control_period,
                    "sim_seconds_per_wall_second": rate,
                    "wall_seconds": wall,
                },
                "scene": self.scene,
                "seed": self.seed,
                "hand": self.has_hand,
                "ft": self.has_ft,
                "sim_time": self.sim_time,
                "safety": self.safety.state(),
                "arm_resting": self._rest,
                "pucks": pucks,
                "faults": faults,
                "counters": counters,
                "error": (
                    None if self.error is None else f"{type(self.error).__name__}: {self.error}"
                ),
                "events": [list(e) for e in self.events[-20:]],
            }

    # ------------------------------------------------------------------ conveniences for tests

    def arm_ready(self) -> bool:
        """All arm pucks READY."""
        return all(p.ready for p in self.arm_pucks)

    def arm_modes(self) -> list[int]:
        """MODE of each arm puck (IDLE for an unpowered puck)."""
        return [
            p.values.get("MODE", MotorMode.IDLE) if p.powered else MotorMode.IDLE
            for p in self.arm_pucks
        ]


from sim_bus.bridge import RemoteBridge  # noqa: E402  (re-export; the bridge needs no server import)

"""One simulated WAM + hand for one job: the lockstep simulator, the bus, the connected robot,
and the two things every experiment does on it — teach (the virtual human pushes the floating
arm in teach mode, recorded as MCAP) and play (a learned skill in the control loop).

The same steps as ``wamctl demo`` (:mod:`wamctl.demo.pipeline`), which uses them too. Each job
of an experiment builds its own :class:`SimRig`, so jobs are independent and can run in any
process.
"""

from __future__ import annotations

import functools
import itertools
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from wamctl.control import LockstepClock
from wamctl.dynamics.ik import tool_ik
from wamctl.errors import ConfigurationError, ControlError
from wamctl.puck.properties import MotorMode, SafetyMode

__all__ = ["PlayResult", "SimRig", "TeachResult"]

_counter = itertools.count(1)


@dataclass
class TeachResult:
    """What :meth:`SimRig.teach` did: the MCAP files, the human (its log, true goals), the loop
    summary."""

    files: list[str]
    human: Any
    summary: dict[str, Any]
    task: Any


@dataclass
class PlayResult:
    """What :meth:`SimRig.play` did: the play mode's status (``sequence``, ``done``), its
    switches, the loop summary, and what ``on_tick`` collected."""

    mode: Any
    session: Any
    status: dict[str, Any] = field(default_factory=dict)
    switches: list[Any] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)
    notes: dict[str, Any] = field(default_factory=dict)

    def quit(self) -> None:
        """End the run at the end of this tick (from ``on_tick``)."""
        self.session.quit()


class SimRig:
    """A connected, lockstep simulated WAM + BarrettHand in this process.

    Parameters
    ----------
    scene : str
        Scene name (``sim_bus.physics.scenes``).
    scene_options : dict, optional
        The scene's options (e.g. the bulb's holder position and release turns).
    seed : int
        Seeds the world (scene randomness, tracker noise) and the emulator.
    hand, ft : bool
    wake_settle : float
        Seconds waited after waking the pucks (simulated in lockstep).

    Use as a context manager: ``with SimRig("bulb", scene_options=...) as rig: ...``.
    """

    def __init__(self, scene: str, *, scene_options: dict[str, Any] | None = None,
                 seed: int = 0, hand: bool = True, ft: bool = False,
                 wake_settle: float = 0.06) -> None:
        self.scene_name = scene
        self.scene_options = dict(scene_options or {})
        self.seed = int(seed)
        self.has_hand = bool(hand)
        self.has_ft = bool(ft)
        self.wake_settle = float(wake_settle)
        self.server: Any = None
        self.dispatcher: Any = None
        self.robot: Any = None
        self.dynamics: Any = None
        self._bus: Any = None
        self._owned = True

    @classmethod
    def attached(cls, server: Any, dispatcher: Any, robot: Any, dynamics: Any) -> SimRig:
        """A rig around a simulator, bus and robot that someone else opened (and closes):
        ``wamctl demo`` gets them from the CLI's bus session."""
        rig = cls(server.world.scene.name, seed=server.seed, hand=robot.hand is not None)
        rig.server, rig.dispatcher, rig.robot, rig.dynamics = server, dispatcher, robot, dynamics
        rig._owned = False
        return rig

    # ------------------------------------------------------------------ life
    def open(self) -> SimRig:
        from wamctl.bus import Dispatcher
        from wamctl.bus.transport import open_bus
        from wamctl.dynamics import WamDynamics
        from wamctl.robot.connect import connect
        from wamctl.simulation import SimServer, sim_module

        world = sim_module("physics").make_world(
            self.scene_name, seed=self.seed, hand=self.has_hand, ft=self.has_ft,
            scene_options=self.scene_options)
        spec = f"sim:wamctl-rig-{os.getpid()}-{next(_counter)}"
        self.server = SimServer(spec, scene=self.scene_name, lockstep=True, seed=self.seed,
                                hand=self.has_hand, ft=self.has_ft, world=world)
        try:
            self.server.start()
            self._bus = open_bus(spec)
            self.dispatcher = Dispatcher(self._bus)
            # this thread reads the bus itself while it connects: in lockstep on the
            # in-process channel every answer is queued before its request's send returns,
            # and an inline wait takes what is queued even past its deadline, so no reply is
            # lost to the reader thread going unscheduled on a loaded host (the hand once
            # missed discovery's 10 ms window that way, at load 13)
            with self.dispatcher.inline():
                self.robot = connect(self.dispatcher, hand=self.has_hand, ft=self.has_ft,
                                     wake_settle=self.wake_settle)
        except BaseException:
            self.close()
            raise
        if self.robot.wam is None or self.robot.wam.n_dof != 7:
            self.close()
            raise ConfigurationError(f"an experiment needs the 7-DOF WAM, found {self.robot.kind}")
        if self.has_hand and self.robot.hand is None:
            self.close()
            raise ConfigurationError("an experiment needs the hand; none answered")
        self.dynamics = WamDynamics(hand=self.has_hand)
        return self

    def close(self) -> None:
        from wamctl.bus.transport import close_bus

        if not self._owned:
            return
        if self.robot is not None:
            try:
                self.robot.safe_stop()
            except Exception:  # closing after a fault: the bus may be gone already
                pass
            self.robot = None
        if self.dispatcher is not None:
            self.dispatcher.close()
            self.dispatcher = None
        if self._bus is not None:
            close_bus(self._bus)
            self._bus = None
        if self.server is not None:
            self.server.stop()
            self.server = None

    def __enter__(self) -> SimRig:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def world(self) -> Any:
        """The simulator's MuJoCo world (ground truth for judges, home of the human)."""
        return self.server.world

    @property
    def scene(self) -> Any:
        return self.server.world.scene

    @property
    def wam(self) -> Any:
        return self.robot.wam

    @property
    def hand(self) -> Any:
        return self.robot.hand

    # ------------------------------------------------------------------ steps
    def activate_again(self) -> None:
        """The previous session ended with the pucks IDLE; with the safety module still
        ACTIVE the arm goes back to TORQUE (else the next loop waits for the pendant)."""
        if self.robot.safety.mode() == SafetyMode.ACTIVE:
            self.wam.set_mode(MotorMode.TORQUE)

    def gravity_comp(self, seconds: float) -> dict[str, Any]:
        """Float the arm for ``seconds`` (also waits for the pendant); the loop summary."""
        from wamctl.control.apps import run_gravity_compensation

        return run_gravity_compensation(self.wam, seconds=seconds, clock=LockstepClock(),
                                        dynamics=self.dynamics, activate_timeout=10.0)

    def start_joints(self, position: Any, orientation: Any) -> np.ndarray:
        """Joint angles (7,) with the tool at ``position`` (3,) and ``orientation`` (3, 3)."""
        return tool_ik(self.dynamics, np.asarray(position, float), np.asarray(orientation))

    def teach(self, task: Any, library: Any, rec_dir: str | Path, *, seed: int,
              metadata: dict[str, Any] | None = None, timeout: float = 400.0,
              human_factory: Callable[..., Any] | None = None,
              on_tick: Callable[[Any, Any], None] | None = None,
              tracker: Callable[[], Any] | None = None) -> TeachResult:
        """The virtual human teaches ``task.demonstrations`` demonstrations in teach mode.

        The arm is first moved (joint space, not recorded) to the task's start with the hand
        initialised; then it floats in gravity compensation while the human pushes it inside
        the physics and presses the teach keys. One MCAP file per demonstration in
        ``rec_dir``.

        Parameters
        ----------
        task : sim_bus.human.HumanTask
        library : wamctl.mp_library.MPLibraryFile
            Must list the task's steps, in order.
        rec_dir : path
        seed : int
            Seeds the human (goal noise, switch points).
        metadata : dict, optional
            Stored in every recording.
        timeout : float
            Simulated seconds after which teaching is a failure (ControlError).
        human_factory : callable, optional
            ``human_factory(world, task, press=..., seed=...)``; default
            ``sim_bus.human.VirtualHuman``.
        on_tick : callable, optional
            ``on_tick(state, human)`` every tick (e.g. to inject a fault).
        tracker : callable, optional
            ``tracker() -> {name: array (7,)}``: object poses recorded with the demonstration
            (:class:`wamctl.teach.TeachMode`).
        """
        from wamctl.playback.mode import JointMoveMode
        from wamctl.record import RecordingWriter
        from wamctl.session.hand_init import HandInitMode
        from wamctl.session.modes import ModeSwitch
        from wamctl.session.runner import Session
        from wamctl.simulation import sim_module
        from wamctl.teach.mode import TeachMode

        if list(task.names) != list(library.names):
            raise ConfigurationError(f"the library {library.source} lists {library.names}; the "
                                     f"human's task is {list(task.names)}")
        self.activate_again()
        meta = {"robot": {"kind": self.robot.kind}, "scene": self.scene_name,
                "seed": seed, "teacher": "sim_bus.human.VirtualHuman"}
        if self.scene_options:
            meta["scene_options"] = _jsonable(self.scene_options)
        meta.update(metadata or {})
        # lockstep: a full recorder ring waits for the writer (simulated time waits too)
        writer = functools.partial(RecordingWriter, when_full="wait")
        teach = TeachMode(self.dynamics, library, Path(rec_dir), hand=self.hand,
                          dispatcher=self.dispatcher, metadata=meta, writer_factory=writer,
                          tracker=tracker)
        switch = ModeSwitch(teach)
        q_start = self.start_joints(task.start, task.orientation)
        to_start = JointMoveMode(self.dynamics, switch, teach, q_start)
        switch.mode = HandInitMode(self.dynamics, self.hand, switch, to_start)
        holder: dict[str, Any] = {}

        def press(cmd: dict[str, Any]) -> dict[str, Any]:
            return holder["session"].command(cmd)

        make = human_factory or sim_module("human").VirtualHuman
        human = make(self.world, task, press=press, seed=seed)

        def tick(st: Any) -> None:
            if switch.mode is teach and not human.attached:
                human.attach()  # between two ticks: nothing steps the world now
            if on_tick is not None:
                on_tick(st, human)
            if human.done:
                holder["session"].quit()
            elif st.t > timeout:
                raise ControlError(f"teaching not done after {timeout:.0f} simulated s "
                                   f"({human.demonstrations_done} demonstrations, phase "
                                   f"{human.phase})")

        session = Session(self.wam, switch, LockstepClock(), on_tick=tick, activate_timeout=10.0)
        holder["session"] = session
        try:
            summary = session.run()
        finally:
            human.detach()
        files = [str(p) for p in teach.files]
        if len(files) != task.demonstrations:
            raise ControlError(f"{len(files)} recordings for {task.demonstrations} "
                               "demonstrations")
        return TeachResult(files=files, human=human, summary=summary, task=task)

    def play(self, skill: Any, library: Any, *, q_start: Any = None, max_seconds: float = 60.0,
             final_hold: float = 1.0, tracker: Callable[[], Any] | None = None,
             on_tick: Callable[[Any, Any], None] | None = None,
             hand_action: str = "open", init_hand: bool = False,
             **play_options: Any) -> PlayResult:
        """Play ``skill`` in the control loop until it is done or ``max_seconds`` pass.

        Parameters
        ----------
        skill, library
            A loaded skill and its MP library (:func:`wamctl.playback.train.load_trained_skill`).
        q_start : array (7,), optional
            First move there in joint space with the hand ``hand_action`` (None: play from
            here).
        tracker : callable, optional
            The object tracker the skill observes (:func:`wamctl.simulation.sim_tracker`).
        on_tick : callable, optional
            ``on_tick(state, run)`` every tick, ``run`` being the :class:`PlayResult` being
            built (``run.mode`` the play mode, ``run.notes`` a dict for the caller,
            ``run.quit()`` ends the run): judges, fault injection.
        init_hand : bool
            Initialise the hand first (:class:`wamctl.session.hand_init.HandInitMode`): a
            fresh rig's hand has never been initialised (``teach`` does it), and its fingers
            do not move or report sensible angles until it is.
        play_options
            Passed to :class:`wamctl.playback.mode.PlayMode`.
        """
        from wamctl.playback.mode import JointMoveMode, PlayMode
        from wamctl.session.modes import ModeSwitch
        from wamctl.session.runner import Session

        self.activate_again()
        play = PlayMode(skill, self.dynamics, library=library, hand=self.hand, autostart=True,
                        quit_when_done=True, max_seconds=max_seconds, final_hold=final_hold,
                        tracker=tracker, **play_options)
        switch = ModeSwitch(play)
        if q_start is not None:
            switch.mode = JointMoveMode(self.dynamics, switch, play, np.asarray(q_start),
                                        hand=self.hand, hand_action=hand_action)
        if init_hand and self.hand is not None:
            from wamctl.session.hand_init import HandInitMode

            switch.mode = HandInitMode(self.dynamics, self.hand, switch, switch.mode)
        run = PlayResult(mode=play, session=None)
        tick = None if on_tick is None else (lambda st: on_tick(st, run))
        run.session = Session(self.wam, switch, LockstepClock(), on_tick=tick,
                              activate_timeout=10.0)
        run.summary = run.session.run()
        run.status = play.status()
        run.switches = list(play.block.switches)
        return run


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    return x

"""The scripted "human" teacher for kinesthetic teaching in simulation.

On the real robot a person moves the gravity-compensated arm and presses a key at every MP
switch (paper §"Setting"). In simulation nobody can push the arm, so the teacher *drives* it
through the SAME driver and control loop the real teach mode uses (``LowLevelWam`` over the
CAN protocol, a :class:`~wamctl.control.LoopRunner`, task-space attractor blocks), and
records what a teach daemon records: per sample the time, the tool position (forward
kinematics of the encoder-derived joint angles), the joint angles and the active MP label.

What makes it a teacher and not a controller (the paper's simulated experiment 1):

* every demonstration perturbs each MP's goal by ``N(0, goal_noise² I)``;
* the teacher switches to the next MP **early**, as humans do: when the tool has covered a
  fraction ``f ~ U(switch_range)`` (redrawn at every activation, default 60-95 %) of the way
  from where the MP started to its goal (or after ``mp_timeout`` seconds);
* the last MP of a demonstration is held until the tool is within ``final_tolerance`` of the
  goal for ``final_hold`` seconds (the teacher lets go at the end);
* between demonstrations the teacher brings the arm back to the start position (not
  recorded), and opens the hand.

Hand actions (``"close"`` / ``"open"``) attached to an MP are sent when it becomes active, as
the key press on the real robot; they are one group SET (no wait), issued from the control
thread right after the tick's torques (the hand's supervisory move then runs on the pucks).

Everything random comes from one ``numpy.random.Generator`` seeded with ``seed``; in lockstep
a recording is deterministic for a seed. Nothing here prints.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from wamctl.control import LockstepClock, LoopRunner, TaskSpaceAttractor
from wamctl.control.apps import arm_estimator, arm_torque_limits
from wamctl.errors import ConfigurationError, ControlError

__all__ = [
    "PICK_PLACE_START",
    "Recording",
    "ScriptedTeacher",
    "TaughtMP",
    "TeachingScript",
    "end_point_mean",
    "pick_place_script",
]

#: Default start (and end-of-return) tool position of the pick_place task [m].
PICK_PLACE_START = (0.35, 0.0, 0.50)


@dataclass(frozen=True)
class TaughtMP:
    """One movement primitive as the teacher knows it.

    Parameters
    ----------
    label : str
    goal : array_like, shape (3,)
        The MP's true tool-position goal in the world (base) frame [m].
    hand : {"close", "open"} or None
        Hand command sent when the MP becomes active.
    wait_hand : float, optional
        The teacher leaves this MP only once the hand state (0 open .. 1 closed) is at least
        this value: the human waits for the grasp before carrying.
    """

    label: str
    goal: Any
    hand: str | None = None
    wait_hand: float | None = None

    def __post_init__(self) -> None:
        g = np.array(self.goal, dtype=float).reshape(3)
        g.setflags(write=False)
        object.__setattr__(self, "goal", g)
        if self.hand not in (None, "close", "open"):
            raise ConfigurationError(f"MP {self.label!r}: hand must be 'close', 'open' or None")


@dataclass(frozen=True)
class TeachingScript:
    """The task the teacher demonstrates: a start position and a sequence of MPs.

    Parameters
    ----------
    mps : sequence of TaughtMP
        In the order they are demonstrated.
    start : array_like, shape (3,)
        Tool position every demonstration starts from [m].
    goal_noise : float
        Std of the per-demonstration goal perturbation [m] (per dimension).
    start_noise : float
        Std of the per-demonstration start perturbation [m].
    switch_range : (float, float)
        Fraction of the way to the goal at which the teacher switches early.
    """

    mps: tuple[TaughtMP, ...]
    start: Any = PICK_PLACE_START
    goal_noise: float = 0.01
    start_noise: float = 0.01
    switch_range: tuple[float, float] = (0.60, 0.95)

    def __post_init__(self) -> None:
        object.__setattr__(self, "mps", tuple(self.mps))
        if len(self.mps) < 1:
            raise ConfigurationError("a teaching script needs at least one MP")
        s = np.array(self.start, dtype=float).reshape(3)
        s.setflags(write=False)
        object.__setattr__(self, "start", s)
        lo, hi = self.switch_range
        if not 0.0 < lo <= hi < 1.0:
            raise ConfigurationError(
                f"switch_range must satisfy 0 < lo <= hi < 1, got {self.switch_range}")
        if self.goal_noise < 0 or self.start_noise < 0:
            raise ConfigurationError("noise levels must be >= 0")

    @property
    def labels(self) -> list[str]:
        return [m.label for m in self.mps]

    def true_goals(self) -> dict[str, np.ndarray]:
        """label -> the unperturbed goal, shape (3,)."""
        return {m.label: np.array(m.goal) for m in self.mps}


def pick_place_script(place_a=(0.55, -0.25), place_b=(0.55, 0.25), *, goal_noise: float = 0.01,
                      start=PICK_PLACE_START, start_noise: float = 0.01,
                      switch_range=(0.60, 0.95)) -> TeachingScript:
    """The paper's first experiment, in three MPs, over the ``pick_place`` scene.

    ``above_A`` (tool 0.40 m above place A, hand open) → ``grasp_A`` (down to 0.25 m, the hand
    closes; the teacher leaves it once the hand is 90 % closed) → ``carry_B`` (to 0.35 m above
    place B, hand closed). The
    tool frame is the palm; with position-only attractors the palm's orientation is free, so
    the closing hand is the key press of the paper's task, not a guaranteed grasp of the cube.
    """
    ax, ay = place_a
    bx, by = place_b
    mps = (
        TaughtMP("above_A", (ax, ay, 0.40), hand="open"),
        TaughtMP("grasp_A", (ax, ay, 0.25), hand="close", wait_hand=0.9),
        TaughtMP("carry_B", (bx, by, 0.35)),
    )
    return TeachingScript(mps, start=start, goal_noise=goal_noise, start_noise=start_noise,
                          switch_range=switch_range)


@dataclass
class Recording:
    """One demonstration as recorded (numpy arrays, ready for ``learning.Demonstration``).

    Attributes
    ----------
    time : ndarray, shape (n,)
        Seconds since the demonstration started (control time; simulated in lockstep).
    tool_position : ndarray, shape (n, 3)
        Forward kinematics of the measured joint angles [m].
    joint_angles : ndarray, shape (n, 7)
    hand : ndarray, shape (n,)
        Hand state, 0 open .. 1 closed (zeros without a hand probe).
    labels : list of str, length n
        Active MP per sample.
    goals : dict label -> ndarray, shape (3,)
        The perturbed goals the teacher used in this demonstration.
    switch_fractions : list of float
        Fraction of the way covered at each early switch (one per transition).
    start : ndarray, shape (3,)
        Tool position at the first sample.
    """

    time: np.ndarray
    tool_position: np.ndarray
    joint_angles: np.ndarray
    hand: np.ndarray
    labels: list[str]
    goals: dict[str, np.ndarray]
    switch_fractions: list[float] = field(default_factory=list)
    start: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def label_sequence(self) -> list[str]:
        out: list[str] = []
        for lab in self.labels:
            if not out or out[-1] != lab:
                out.append(lab)
        return out

    def segment_end_points(self) -> dict[str, list[np.ndarray]]:
        """label -> tool position at the last sample of each of its activations."""
        out: dict[str, list[np.ndarray]] = {}
        for i, lab in enumerate(self.labels):
            if i + 1 == len(self.labels) or self.labels[i + 1] != lab:
                out.setdefault(lab, []).append(self.tool_position[i].copy())
        return out


class _TeacherBlock:
    """The teacher's state machine as a control block (one instance per teaching session).

    Phases: ``return`` (attractor to the start, unrecorded) → ``demo`` (the script's MPs with
    early switches, recorded every ``record_every`` ticks) → ``return`` ... → ``done``.
    """

    def __init__(self, teacher: ScriptedTeacher, n_demos: int) -> None:
        self.t = teacher
        self.n_demos = int(n_demos)
        self.dyn = teacher.dynamics
        self.data = self.dyn.new_data() if hasattr(self.dyn, "new_data") else None
        s = teacher.script
        kw = teacher.attractor_options
        self.home = TaskSpaceAttractor(self.dyn, position=s.start, **kw)
        self.mps = [TaskSpaceAttractor(self.dyn, position=m.goal, **kw) for m in s.mps]
        cap = int(teacher.max_demo_seconds / teacher.period / teacher.record_every) + 2
        self.buf_t = np.zeros(cap)
        self.buf_x = np.zeros((cap, 3))
        self.buf_q = np.zeros((cap, 7))
        self.buf_k = np.zeros(cap, dtype=np.intp)
        self.buf_h = np.zeros(cap)
        self.h = 0.0
        self.cap = cap
        self.x = np.zeros(3)
        self.recordings: list[Recording] = []
        self.pending_hand: str | None = None
        self.phase = "return"
        self.demo = 0
        self.phase_t0 = 0.0
        self.still_since: float | None = None
        self._begin_return(0.0, first=True)

    # -- phase changes (allocation only here, at phase boundaries)
    def _begin_return(self, t: float, first: bool = False) -> None:
        rng = self.t.rng
        s = self.t.script
        self.phase = "return"
        self.phase_t0 = t
        self.still_since = None
        self.home.goal_position[:] = s.start + rng.normal(0.0, s.start_noise, 3)
        self.pending_hand = "open" if not first else None

    def _begin_demo(self, t: float) -> None:
        rng = self.t.rng
        s = self.t.script
        self.phase = "demo"
        self.demo_t0 = t
        self.n = 0
        self.tick_in_demo = 0
        self.goals = {}
        for m, att in zip(s.mps, self.mps, strict=True):
            att.goal_position[:] = m.goal + rng.normal(0.0, s.goal_noise, 3)
            self.goals[m.label] = att.goal_position.copy()
        self.fractions: list[float] = []
        self._enter_mp(0, t)

    def _enter_mp(self, k: int, t: float) -> None:
        s = self.t.script
        self.k = k
        self.mp_t0 = t
        self.e0 = max(float(np.linalg.norm(self.mps[k].goal_position - self.x)), 1e-6)
        lo, hi = s.switch_range
        self.switch_at = float(self.t.rng.uniform(lo, hi))
        self.still_since = None
        if s.mps[k].hand is not None:
            self.pending_hand = s.mps[k].hand

    def _end_demo(self, t: float) -> None:
        n = self.n
        labels = self.t.script.labels
        self.recordings.append(Recording(
            time=self.buf_t[:n].copy(),
            tool_position=self.buf_x[:n].copy(),
            joint_angles=self.buf_q[:n].copy(),
            hand=self.buf_h[:n].copy(),
            labels=[labels[i] for i in self.buf_k[:n]],
            goals=self.goals,
            switch_fractions=self.fractions,
            start=self.buf_x[0].copy(),
        ))
        self.demo += 1
        if self.demo >= self.n_demos:
            self.phase = "done"
            self.pending_hand = "open"
        else:
            self._begin_return(t)

    # -- the tick
    def reset(self, state: Any) -> None:
        for b in (self.home, *self.mps):
            reset = getattr(b, "reset", None)
            if reset is not None:
                reset(state)

    def update(self, state: Any) -> np.ndarray:
        dyn = self.dyn
        T = dyn.tool_pose(state.q, self.data) if self.data is not None else dyn.tool_pose(state.q)
        x = self.x
        x[:] = T[:3, 3]
        t = state.t
        te = self.t
        if te.hand_state is not None and state.tick % te.hand_every == 0:
            self.h = float(te.hand_state())
        if self.phase == "return":
            out = self.home.update(state)
            if self.home.position_error < te.return_tolerance:
                if self.still_since is None:
                    self.still_since = t
                elif t - self.still_since >= te.settle_seconds:
                    self._begin_demo(t)
            else:
                self.still_since = None
            if self.phase == "return" and t - self.phase_t0 > te.return_timeout:
                raise ControlError(
                    f"teacher: the arm did not reach the start {self.home.goal_position} within "
                    f"{te.return_timeout:.0f} s (error {self.home.position_error:.3f} m)")
            return out
        if self.phase == "done":
            return self.mps[-1].update(state)
        # demo
        k = self.k
        att = self.mps[k]
        out = att.update(state)
        if self.tick_in_demo % te.record_every == 0:
            i = self.n
            if i >= self.cap:
                raise ControlError(f"teacher: demonstration longer than {te.max_demo_seconds} s")
            self.buf_t[i] = t - self.demo_t0
            self.buf_x[i] = x
            self.buf_q[i] = state.q
            self.buf_k[i] = k
            self.buf_h[i] = self.h
            self.n = i + 1
        self.tick_in_demo += 1
        err = float(np.linalg.norm(att.goal_position - x))
        last = k + 1 == len(self.mps)
        if not last:
            frac = 1.0 - err / self.e0
            wait = self.t.script.mps[k].wait_hand
            hand_ok = wait is None or te.hand_state is None or self.h >= wait
            if (frac >= self.switch_at and hand_ok) or t - self.mp_t0 > te.mp_timeout:
                self.fractions.append(frac)
                self._enter_mp(k + 1, t)
        else:
            if err < te.final_tolerance:
                if self.still_since is None:
                    self.still_since = t
                elif t - self.still_since >= te.final_hold:
                    self._end_demo(t)
            else:
                self.still_since = None
            if self.phase == "demo" and t - self.mp_t0 > te.mp_timeout:
                self._end_demo(t)
        return out


class ScriptedTeacher:
    """Records demonstrations of a :class:`TeachingScript` on a (simulated) WAM.

    Parameters
    ----------
    wam : wamctl.robot.LowLevelWam
        The arm, ACTIVE, its pucks in MODE TORQUE.
    dynamics : wamctl.dynamics.WamDynamics
        Kinematics and gravity (``tool_pose``, ``jacobian``, ``gravity``, ``new_data``).
    script : TeachingScript
    seed : int
        Seeds the goal perturbations and the switch fractions.
    hand : wamctl.devices.Hand, optional
        Receives the MPs' hand commands (``close(wait=False)`` / ``open(wait=False)``).
    clock : Clock, optional
        Default :class:`~wamctl.control.LockstepClock` (the teacher is for simulation).
    period : float
        Control period [s].
    record_every : int
        Record one sample every this many ticks (4 at 500 Hz = 125 Hz).
    mp_timeout, return_timeout : float
        Seconds an MP / the return to the start may take (a stuck MP is switched; a stuck
        return raises ControlError).
    final_tolerance, final_hold : float
        The last MP ends once the tool stayed within ``final_tolerance`` m of its goal for
        ``final_hold`` s.
    return_tolerance, settle_seconds : float
        The return ends once the tool stayed within ``return_tolerance`` m for
        ``settle_seconds`` s.
    max_demo_seconds : float
        Capacity of the recording buffers.
    attractor_options : dict, optional
        Keyword arguments for every :class:`~wamctl.control.TaskSpaceAttractor`.
    on_tick : callable, optional
        ``on_tick(state)`` after every tick (progress, logging).
    hand_state : callable, optional
        ``() -> float``, the hand's closure 0 (open) .. 1 (closed); read from the control
        thread every ``hand_every`` ticks (one GET P to the hand group) and recorded.
    hand_every : int
        Ticks between two hand reads.
    """

    def __init__(
        self,
        wam: Any,
        dynamics: Any,
        script: TeachingScript,
        *,
        seed: int = 0,
        hand: Any = None,
        clock: Any = None,
        period: float = 0.002,
        record_every: int = 4,
        mp_timeout: float = 8.0,
        return_timeout: float = 20.0,
        final_tolerance: float = 0.012,
        final_hold: float = 0.4,
        return_tolerance: float = 0.015,
        settle_seconds: float = 0.3,
        max_demo_seconds: float = 40.0,
        attractor_options: dict[str, Any] | None = None,
        on_tick: Callable[[Any], None] | None = None,
        hand_state: Callable[[], float] | None = None,
        hand_every: int = 25,
    ) -> None:
        if record_every < 1:
            raise ConfigurationError("record_every must be >= 1")
        self.wam = wam
        self.dynamics = dynamics
        self.script = script
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self.hand = hand
        self.clock = clock
        self.period = float(period)
        self.record_every = int(record_every)
        self.mp_timeout = float(mp_timeout)
        self.return_timeout = float(return_timeout)
        self.final_tolerance = float(final_tolerance)
        self.final_hold = float(final_hold)
        self.return_tolerance = float(return_tolerance)
        self.settle_seconds = float(settle_seconds)
        self.max_demo_seconds = float(max_demo_seconds)
        self.attractor_options = dict(attractor_options or {})
        self.on_tick = on_tick
        self.hand_state = hand_state
        self.hand_every = max(1, int(hand_every))
        self.summary: dict[str, Any] = {}

    def record(self, n_demos: int) -> list[Recording]:
        """Run the teaching session: ``n_demos`` demonstrations, each from the start position.

        Returns
        -------
        list of Recording

        Raises
        ------
        ControlError, SafetyFault, WatchdogError, BusError
            From the control loop (the arm is stopped safely first).
        """
        if n_demos < 1:
            raise ConfigurationError("n_demos must be >= 1")
        block = _TeacherBlock(self, n_demos)
        holder: dict[str, Any] = {}
        hand = self.hand
        user_tick = self.on_tick

        def _tick(state: Any) -> None:
            cmd = block.pending_hand
            if cmd is not None:
                block.pending_hand = None
                if hand is not None:
                    (hand.close if cmd == "close" else hand.open)(wait=False)
            if block.phase == "done":
                holder["runner"].stop()
            if user_tick is not None:
                user_tick(state)

        runner = LoopRunner(
            self.wam, [block, arm_torque_limits(self.wam)],
            self.clock if self.clock is not None else LockstepClock(),
            period=self.period, estimator=arm_estimator(self.wam, self.period),
            on_stop="zero", on_tick=_tick,
        )
        holder["runner"] = runner
        self.summary = runner.run()
        return block.recordings


def end_point_mean(recordings: Sequence[Recording]) -> dict[str, np.ndarray]:
    """The naive baseline: per MP, the mean of its activations' last tool positions."""
    pts: dict[str, list[np.ndarray]] = {}
    for r in recordings:
        for lab, ends in r.segment_end_points().items():
            pts.setdefault(lab, []).extend(ends)
    return {lab: np.mean(v, axis=0) for lab, v in pts.items()}

"""The end-to-end demo: a person teaches by pushing the arm, the skill is learned and played.

On the simulated WAM + BarrettHand (lockstep, scene ``pick_place``), driven only through the
CAN protocol, :func:`run_demo` does what a lab does with the arm in a day:

1. **connect** — discovery (safety puck first), wake-up, zeroing, activation;
2. **gravity compensation** for a moment (the tool drift is the figure);
3. **teach** — the real teach mode (:class:`wamctl.teach.TeachMode`: gravity compensation
   only, recording to MCAP) while the simulator's virtual human (:mod:`sim_bus.human`, the
   world's own person, reached through :mod:`wamctl.simulation`) pushes the tool inside the
   physics along the task and presses the teach keys: goals perturbed, early switches, the
   cube grasped at A and put down at B; one MCAP file per demonstration;
4. **learn** — :func:`wamctl.playback.train.train_skill` on those files (``wamctl learn``):
   attractor goals, the sequence graph, one classifier per node, leave-one-out accuracy;
   the skill file (JSON + npz) is written and read back;
5. **play** — the cube back at A and the arm back at the start, the *loaded* skill runs in
   the control loop (:class:`wamctl.playback.PlayMode`, ``wamctl play``): each MP moves the
   spaces it owns, the hand closes and opens when the grasp and release MPs start;
6. **judge** — the scene's ground truth says where the cube ended: ``object_final_error_m``
   is its distance from the taught goal (place B, on the table), ``sequence_ok`` whether the
   reproduced MP sequence is the taught one.

Between the teach and the play session the arm stays in TORQUE-able state (the safety module
is ACTIVE); this works because a lockstep simulator does not advance while nothing ticks.
Nothing here prints; progress goes to ``report(step, partial_result)``.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from wamctl.control import LockstepClock
from wamctl.control.apps import run_gravity_compensation
from wamctl.errors import ConfigurationError
from wamctl.experiments.rig import SimRig
from wamctl.mp_library import MPLibraryFile, load_library
from wamctl.playback.train import load_trained_skill, save_trained_skill, train_skill

__all__ = ["DemoOptions", "library_path", "run_demo"]

LIBRARY = "pick_place.toml"
#: Seconds between the human's MP key and hand key (two key presses, one after the other).
HAND_DELAY = 0.8
#: The human presses the key of the next MP as the tool arrives (this fraction of the way's
#: time), not after a still pause at the goal.
PRESS_AT = 0.85


def library_path(name: str = LIBRARY) -> Path:
    """Path of a library shipped with wamctl (``wamctl/libraries/``)."""
    return Path(str(resources.files("wamctl") / "libraries" / name))


@dataclass
class DemoOptions:
    """What :func:`run_demo` does.

    Parameters
    ----------
    n_demos : int
        Demonstrations the virtual human gives.
    seed : int
        Seeds the human (goal noise, switch points) and the learner.
    out_dir : str or Path, optional
        Where the recordings and the skill go (default: a new temporary directory).
    gravity_seconds : float
        Powered seconds of gravity compensation in step 2.
    graph, classifier : str
        The learner's sequence graph and transition classifier.
    every : int
        Learn from one tick in ``every`` (500 Hz / 5 = 100 Hz).
    play_seconds : float
        Upper bound of the reproduction (simulated s).
    teach_timeout : float
        Upper bound of the teaching (simulated s).
    loo : bool
        Compute the leave-one-demonstration-out accuracy.
    """

    n_demos: int = 4
    seed: int = 0
    out_dir: str | Path | None = None
    gravity_seconds: float = 2.0
    graph: str = "global"
    classifier: str = "lr"
    every: int = 5
    play_seconds: float = 60.0
    teach_timeout: float = 400.0
    loo: bool = True


class _Stats:
    """Sums the loop statistics of the demo's control runs."""

    def __init__(self) -> None:
        self.ticks = self.late_ticks = self.missed_replies = self.runs = 0

    def add(self, summary: dict[str, Any]) -> None:
        self.runs += 1
        self.ticks += int(summary.get("ticks", 0))
        self.late_ticks += int(summary.get("late_ticks", 0))
        self.missed_replies += int(summary.get("missed_replies", 0))

    def as_dict(self) -> dict[str, int]:
        return {"runs": self.runs, "ticks": self.ticks, "late_ticks": self.late_ticks,
                "missed_replies": self.missed_replies}


def demo_task(scene: Any, library: MPLibraryFile, n_demos: int) -> Any:
    """The virtual human's script of the pick-and-place, one step per MP of the library."""
    from wamctl.simulation import sim_module

    human = sim_module("human")
    base = human.pick_place_task(scene, demonstrations=n_demos)
    by = {s.name: s for s in base.steps}
    hold_a, hold_b = by["descend_A"].goal, by["place_B"].goal
    steps = (
        by["reach_A"],
        by["descend_A"],
        human.HumanStep("grasp", hold_a, hand="close", wait="closed", early=False, noise=0.0,
                        hand_delay=HAND_DELAY),
        human.HumanStep("carry_B", by["carry_B"].goal),
        by["place_B"],
        human.HumanStep("release", hold_b, hand="open", wait="open", early=False, noise=0.0,
                        hand_delay=HAND_DELAY),
        human.HumanStep("retreat", by["retreat"].goal),
    )
    names = [s.name for s in steps]
    if names != library.names:
        raise ConfigurationError(f"the demo's library {library.source} lists {library.names}; "
                                 f"the human's task is {names}")
    return human.HumanTask(steps, start=base.start, orientation=base.orientation,
                           demonstrations=n_demos, goal_noise=base.goal_noise,
                           switch_range=base.switch_range, speed=base.speed,
                           put_back=base.put_back, press_at=PRESS_AT)


def run_demo(dispatcher: Any, server: Any, *, options: DemoOptions | None = None,
             wake_settle: float = 0.06,
             report: Callable[[str, dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Teach → learn → play on the in-process lockstep simulator.

    Parameters
    ----------
    dispatcher : wamctl.bus.Dispatcher
        On the simulator's bus.
    server : SimServer
        The in-process simulator (lockstep, scene ``pick_place``): its world is where the
        virtual human lives and where the judge looks.
    options : DemoOptions, optional
    wake_settle : float
    report : callable, optional
        ``report(step, result_so_far)`` after each step.

    Returns
    -------
    dict
        ``recordings``, ``skill``, ``sequence_ok``, ``object_final_error_m``, and per step
        ``robot``, ``gravity_comp``, ``teach``, ``learn``, ``play``, ``judge``, ``loop``,
        ``timings``.
    """
    from wamctl.dynamics import WamDynamics
    from wamctl.robot.connect import connect

    opts = options or DemoOptions()
    if opts.n_demos < 2:
        raise ConfigurationError("the demo needs at least 2 demonstrations (leave-one-out)")
    if server is None or not getattr(server, "lockstep", False):
        raise ConfigurationError(
            "wamctl demo runs its virtual human inside the simulator: it needs the in-process "
            "lockstep simulator (--sim --lockstep, the default)")
    world = server.world
    if getattr(world.scene, "name", "") != "pick_place":
        raise ConfigurationError(f"the demo needs the pick_place scene, not {world.scene.name!r}")
    say = report or (lambda step, payload: None)
    stats = _Stats()
    timings: dict[str, float] = {}
    out: dict[str, Any] = {}
    t_all = time.perf_counter()
    out_dir = Path(opts.out_dir) if opts.out_dir is not None else Path(
        tempfile.mkdtemp(prefix="wamctl-demo-"))
    rec_dir = out_dir / "recordings"
    library = load_library(library_path())

    # 1. connect
    t0 = time.perf_counter()
    robot = connect(dispatcher, hand=True, ft=False, wake_settle=wake_settle)
    wam, hand = robot.wam, robot.hand
    if wam is None or wam.n_dof != 7 or hand is None:
        raise ConfigurationError(f"the demo needs a 7-DOF WAM with a hand, found {robot.kind}")
    inv = robot.inventory.as_dict() if robot.inventory is not None else {}
    out["robot"] = robot.kind
    out["pucks"] = [{"id": p["id"], "role": p["role"], "version": p["version"]}
                    for p in inv.get("pucks", [])]
    dyn = WamDynamics(hand=True)
    timings["connect_s"] = time.perf_counter() - t0
    say("connect", out)

    # 2. gravity compensation (this loop also waits for the pendant's Shift+Activate)
    t0 = time.perf_counter()
    gc = run_gravity_compensation(wam, seconds=opts.gravity_seconds, clock=LockstepClock(),
                                  dynamics=dyn, activate_timeout=10.0)
    stats.add(gc)
    out["gravity_comp"] = {"seconds": gc["active_seconds"], "tool_drift_m": gc["tool_drift_m"]}
    timings["gravity_comp_s"] = time.perf_counter() - t0
    say("gravity_comp", out)

    # 3. teach: the virtual human pushes the floating arm and presses the keys
    t0 = time.perf_counter()
    rig = SimRig.attached(server, dispatcher, robot, dyn)
    task = demo_task(world.scene, library, opts.n_demos)
    meta = {"robot": {"kind": robot.kind, "pucks": out["pucks"]}, "scene": "pick_place",
            "seed": opts.seed, "teacher": "sim_bus.human.VirtualHuman"}
    taught = rig.teach(task, library, rec_dir, seed=opts.seed, metadata=meta,
                       timeout=opts.teach_timeout)
    human, summary = taught.human, taught.summary
    q_start = rig.start_joints(task.start, task.orientation)
    stats.add(summary)
    files = taught.files
    refused = [(round(t, 3), c, r.get("error")) for t, c, r in human.refusals]
    out["recordings"] = files
    out["teach"] = {"demonstrations": len(files), "sim_seconds": round(summary["ticks"] * 0.002, 3),
                    "human": human.log, "refused_presses": refused,
                    "taught_sequence": library.names}
    timings["teach_s"] = time.perf_counter() - t0
    say("teach", out)

    # 4. learn from the files, save, load back
    t0 = time.perf_counter()
    from wamctl.record import load_demonstration

    demos = [load_demonstration(f, every=opts.every, name=Path(f).stem) for f in files]
    skill, rep = train_skill(demos, library, graph=opts.graph, classifier=opts.classifier,
                             seed=opts.seed, loo=opts.loo)
    skill_path = out_dir / "pick_place_skill.npz"
    save_trained_skill(skill, skill_path, library, rep, overwrite=True)  # the run's own dir
    loaded, loaded_lib = load_trained_skill(skill_path)
    truth = task.true_goals()
    goal_err = {name: float(np.linalg.norm(np.asarray(loaded.goals_[name])[:3] - truth[name]))
                for name in truth if "tool_position" in library[name].spaces}
    rep["graph"].pop("dot", None)
    out["skill"] = str(skill_path)
    out["learn"] = {"goal_error_m": goal_err, "graph": rep["graph"], "loo": rep["loo"],
                    "goals": rep["goals"], "samples": rep["samples"]}
    timings["learn_s"] = time.perf_counter() - t0
    say("learn", out)

    # 5. play the loaded skill from the start, the cube back at A
    t0 = time.perf_counter()
    task.put_back(world)
    played = rig.play(loaded, loaded_lib, q_start=q_start, max_seconds=opts.play_seconds,
                      final_hold=1.0)
    summary = played.summary
    stats.add(summary)
    st = played.status
    out["play"] = {"sequence": st["sequence"], "done": st["done"],
                   "switches": [{"t_s": round(s.t, 3), "mp": str(s.label),
                                 "tool_position": [round(v, 4) for v in s.tool_position]}
                                for s in played.switches],
                   "sim_seconds": round(summary["ticks"] * 0.002, 3)}
    timings["play_s"] = time.perf_counter() - t0

    # 6. judge by the ground truth
    cube = world.body_pose("object")[:3, 3]
    zc = float(world.scene.options["size"]) / 2
    bx, by = (float(v) for v in world.scene.options["place_b"])
    goal = np.array([bx, by, zc])
    out["sequence_ok"] = st["sequence"] == library.names
    out["object_final_error_m"] = float(np.linalg.norm(cube - goal))
    out["judge"] = {"object_final_position": [round(float(v), 4) for v in cube],
                    "object_goal": [round(float(v), 4) for v in goal],
                    "object_moved_m": float(np.linalg.norm(cube - world.scene.start))}
    say("play", out)

    robot.safe_stop()
    timings["total_s"] = time.perf_counter() - t_all
    out["timings"] = {k: round(v, 3) for k, v in timings.items()}
    out["loop"] = stats.as_dict()
    out["out_dir"] = str(out_dir)
    return out


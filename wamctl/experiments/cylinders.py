"""Paper experiment 3: grasping cylinders, with error recovery (``wamctl experiment cylinders``).

A cylinder of 8, 16 or 24 cm stands, stands upside down, or lies with a rotation on the table
(scene ``cylinders``, tracked by a magnetic tracker with two end sensors, ≈1 cm / 0.15°).
Standing → grasp from the top; upside down → grasp at its bottom; lying: 8 or 24 cm → power
grasp, 16 cm → pinch grasp, each with one of two wrist angles chosen by the rotation; then
lift. The initial MP (``home``) has six outgoing transitions. Slips are injected while lifting
(the simulator's slipping-object fault, :meth:`sim_bus.faults.FaultInjector.slip`): the lift
stops, the arm goes home and the task starts again, with no error MP — the person
demonstrates it in some demonstrations (:mod:`sim_bus.human_cylinders`).

Protocol (``--demos`` default 17): demonstration ``i`` is taught in its own scene (one job
each: teach mode, the virtual human pushing, one MCAP file); the skill is trained after each
demonstration on all so far (the learning curve, ``by_training_set["1"…"N"]``; ``--training
all``: only on all N); each skill plays ``--trials`` reproductions on new cylinders (the same
cylinders for every graph and classifier; each training set its own cylinders, so a short
learning curve meets every kind; a slip is injected in every other one). A trial succeeds when the
cylinder ends lifted ≥ :data:`LIFTED` above its start for :data:`HOLD` s with the right grasp
MP last chosen (ground truth from the world; an injected slip that the grasp held -- the
cylinder never sank :data:`SLIP_SANK` in the hand -- does not void the lift, one that
happened must first be followed by the return home and the put-back); its transitions are
right when each switch goes
to the successor the situation asks for (``home`` → the right grasp, grasp → ``close`` →
``lift``, ``lift`` → ``home`` only after a slip); a trial that ends without success counts
one more wrong transition (the one that was missing).

Design choices (what the simulator cannot do like the lab): lying cylinders get rotations
within ±20° of ±45° (so the two wrist angles reach them; the paper does not give its range);
after a slip the cylinder, which fell back onto the table, is put back where it was by the
person (the scene's ``put_back``) while the arm is at least :data:`AWAY` from it, since the
grasps' goals are in the base frame and a cylinder that rolled away could not be grasped by
any of them.

What the physics allows, measured (contacts, forces and poses in the world during failing
trials): the lying grasps cage the cylinder (fingertips close below its axis, 50-170 N per
contact), so they lift it reliably once the palm is low enough (the pinch palm 1.5 cm above
the cylinder: the skill's switch to ``close`` comes 2-4 cm above the demonstrated goal, and
from 3.5 cm the fingertips met the equator and the lift squeezed the cylinder out), and for
the same reason the friction fault cannot make them slip (held at 0.02, 0.005 and 0.001 of
the friction; at 0 the squeezed cylinder shoots out and trips the velocity limit). The top
and bottom grasps are fingertip grasps on the upper end: with the palm centred on the top
(< 1 mm) the three fingertips press 100-190 N, fingers 1 and 2 (5 cm apart) slide round the
3 cm radius and the cylinder is flung out (also with 4 and 4.5 cm radii, the scene's
``radius`` option), so no upright cylinder is lifted, taught or played, and no slip is
reached.
"""

from __future__ import annotations

import itertools
import math
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from wamctl.errors import ConfigurationError
from wamctl.experiments.options import ExperimentOptions
from wamctl.experiments.report import cell

__all__ = ["DEFAULT_DEMOS", "DEFAULT_TRIALS", "NAME", "configurations", "run", "teach_job",
           "trial_job"]

NAME = "cylinders"
DEFAULT_DEMOS = 17
DEFAULT_TRIALS = 12
LIBRARY = "cylinders.toml"
LENGTHS = (0.08, 0.16, 0.24)
#: Friction factor of the injected slip; it starts once the cylinder is this high [m].
SLIP_FACTOR = 0.02
SLIP_AT = 0.015
#: Bodies whose friction the slip lowers: MuJoCo takes the larger friction of two touching
#: geoms, and the fingers' (1.0) is above the cylinder's (0.9), so lowering the cylinder's
#: alone changes nothing; the fingers and palm are lowered with it (restored after).
SLIP_BODIES = ("cylinder", "bhand_palm", "bhand_f1_inner", "bhand_f1_outer", "bhand_f2_inner",
               "bhand_f2_outer", "bhand_f3_inner", "bhand_f3_outer")
#: A slip occurred (ground truth) when the cylinder sank this far in the hand [m].
SLIP_SANK = 0.015
#: Success: lifted this far [m] for this long [s].
LIFTED = 0.08
HOLD = 0.5
#: The person puts a slipped cylinder back once the tool is this far from it [m].
AWAY = 0.12
#: Demonstrations ``i`` with ``i % SLIP_EVERY == SLIP_EVERY - 1`` show a slip and the retry.
SLIP_EVERY = 3
PLAY_SECONDS = 45.0
#: MPs of a reproduction's sequence shown in the report.
SEQ_SHOWN = 16
EVERY = 5
PAPER = {"svm": 1.0}


def configurations(n: int, seed: int) -> list[dict[str, Any]]:
    """``n`` cylinder configurations (scene options): the 12 kinds (3 lengths × standing /
    upside down / lying with rotation < 0 / > 0) in a seeded order, repeated; rotations
    seeded (lying: ±U(25°, 65°); upright: U(-90°, 90°))."""
    rng = np.random.default_rng(seed)
    kinds = [(L, p, s) for L in LENGTHS for p, s in
             (("standing", 0), ("upside_down", 0), ("lying", -1), ("lying", 1))]
    out: list[dict[str, Any]] = []
    while len(out) < n:
        for i in rng.permutation(len(kinds)):
            L, pose, side = kinds[int(i)]
            if pose == "lying":
                rot = side * float(rng.uniform(math.radians(25), math.radians(65)))
            else:
                rot = float(rng.uniform(-math.pi / 2, math.pi / 2))
            out.append({"length": L, "pose": pose, "rotation": rot})
            if len(out) == n:
                break
    return out


def _tracker(world: Any) -> Any:
    """``tracker() -> {"cylinder_top": (7,), "cylinder_bottom": (7,)}`` from the scene's two
    noisy end sensors."""
    from wamctl.dynamics.rotations import quaternion_from_matrix

    def tracker() -> dict[str, np.ndarray]:
        out = {}
        for name, T in world.scene.tracker_ends(world).items():
            pose = np.empty(7)
            pose[:3] = T[:3, 3]
            quaternion_from_matrix(T[:3, :3], out=pose[3:])
            out[name] = pose
        return out

    return tracker


def _library() -> Any:
    from wamctl.demo.pipeline import library_path
    from wamctl.mp_library import load_library

    return load_library(library_path(LIBRARY))


class _Slipper:
    """The slip fault and the person re-placing the cylinder, shared by teach and play.

    ``update(active, tool)`` every tick: ``active`` the MP now active (taught or played),
    ``tool`` the tool position (3,). Injects one slip (friction × :data:`SLIP_FACTOR`) the
    first time ``lift`` is active with the cylinder :data:`SLIP_AT` up; when ``home`` is
    active after it, restores the friction and, once the tool is :data:`AWAY` from the
    cylinder's start, puts it back.
    """

    def __init__(self, rig: Any, armed: bool) -> None:
        self.rig, self.armed = rig, bool(armed)
        self.injected = self.restored = self.put_back = self.occurred = False
        self.t_injected = math.nan
        self._offset = math.nan

    def update(self, t: float, active: str | None, tool: np.ndarray) -> None:
        world = self.rig.world
        scene = world.scene
        faults = self.rig.server.faults
        if self.armed and not self.injected and active == "lift" \
                and scene.lifted(world) > SLIP_AT:
            for body in SLIP_BODIES:
                faults.slip(SLIP_FACTOR, body)
            self.injected, self.t_injected = True, t
            self._offset = float(tool[2] - world.data.xpos[scene._bid][2])
        if self.injected and not self.occurred and not self.restored:
            # ground truth: the cylinder sank in the hand (it really slipped)
            off = float(tool[2] - world.data.xpos[scene._bid][2])
            self.occurred = off - self._offset > SLIP_SANK
        elif self.injected and not self.put_back and active == "home":
            if not self.restored:
                faults.slip(1.0)  # every body the slip scaled, the hand's included
                self.restored = True
            if float(np.linalg.norm(tool - scene.start_pos)) > AWAY:
                scene.put_back(world)
                self.put_back = True


def teach_job(index: int, config: dict[str, Any], slip: bool, seed: int, rec_dir: str) -> dict:
    """Teach one demonstration in its own scene; the MCAP path and what the person did."""
    from wamctl.experiments.rig import SimRig
    from wamctl.mp_library import MPLibraryFile
    from wamctl.simulation import sim_module

    hc = sim_module("human_cylinders")
    lib = _library()
    with SimRig("cylinders", scene_options=dict(config), seed=seed) as rig:
        task = hc.cylinder_task(rig.scene, slip=slip)
        sub = MPLibraryFile(tuple(lib[n] for n in task.names), name=lib.name,
                            description=lib.description, source=lib.source)
        slipper = _Slipper(rig, slip)
        log = {"max_lift": 0.0}

        def on_tick(st: Any, human: Any) -> None:
            name = human.step_name
            active = None if name is None else hc.mp_of(name)
            tool = rig.world.tool_pose()[:3, 3]
            slipper.update(float(st.t), active, tool)
            log["max_lift"] = max(log["max_lift"], rig.scene.lifted(rig.world))

        taught = rig.teach(task, sub, Path(rec_dir) / f"demo{index:02d}", seed=seed,
                           human_factory=hc.CylinderHuman, on_tick=on_tick,
                           tracker=_tracker(rig.world), metadata={"cylinder": dict(config)})
        lifted = rig.scene.lifted(rig.world)
        human = taught.human
        return {"file": taught.files[0], "approach": task.approach, "marks": task.marks,
                "slip": bool(slip), "slip_injected": slipper.injected,
                "slip_occurred": slipper.occurred,
                "slips_felt": int(human.slips_felt), "final_lift_m": round(lifted, 4),
                "timeouts": [t for lg in human.log for t in lg["timeouts"]],
                "config": dict(config)}


def _judge_transitions(seq: list[str], approach: str, slip: bool) -> tuple[int, int]:
    """(right, total) switches of a played MP sequence: ``home`` → the right grasp, grasp →
    ``close`` → ``lift``; ``lift`` → ``home`` is right once, and only with a slip."""
    right = total = 0
    returns = 0
    for a, b in itertools.pairwise(seq):
        total += 1
        if a == "home":
            ok = b == approach
        elif a == "close":
            ok = b == "lift"
        elif a == "lift":
            returns += 1
            ok = b == "home" and slip and returns == 1
        else:  # a grasp approach
            ok = b == "close"
        right += int(ok)
    return right, total


def _lift_counts(slipper: Any) -> bool:
    """Whether a lift now counts: not while a slip that really happened (the cylinder sank
    in the hand) waits for its put-back; an injected slip the grasp held (it never sank) is
    no slip, and its lift counts."""
    return not (slipper.occurred and not slipper.put_back)


def trial_job(skill_path: str, config: dict[str, Any], slip: bool, seed: int) -> dict:
    """Play a skill on one new cylinder; judge from the world."""
    from wamctl.experiments.rig import SimRig
    from wamctl.playback.train import load_trained_skill
    from wamctl.simulation import sim_module

    hc = sim_module("human_cylinders")
    skill, lib = load_trained_skill(skill_path)
    with SimRig("cylinders", scene_options=dict(config), seed=seed) as rig:
        scene = rig.scene
        approach = hc.approach_mp(scene.length, scene.pose, scene.rotation)
        q_start = rig.start_joints(hc.START, sim_module("human").PALM_DOWN)
        slipper = _Slipper(rig, slip)
        st_: dict[str, Any] = {"since": math.nan, "ok": False, "max_lift": 0.0}

        def on_tick(st: Any, run: Any) -> None:
            block = run.mode.block
            active = None if block.active_mp is None else str(block.active_mp)
            tool = block.tool_position
            slipper.update(float(st.t), active, tool)
            h = scene.lifted(rig.world)
            st_["max_lift"] = max(st_["max_lift"], h)
            if active == "lift" and h > LIFTED and _lift_counts(slipper):
                if st_["since"] != st_["since"]:
                    st_["since"] = float(st.t)
                elif float(st.t) - st_["since"] >= HOLD:
                    st_["ok"] = True
                    run.quit()
            else:
                st_["since"] = math.nan

        played = rig.play(skill, lib, q_start=q_start, tracker=_tracker(rig.world),
                          on_tick=on_tick, max_seconds=PLAY_SECONDS, final_hold=0.5,
                          read_hand_on_start=True, init_hand=True)
        seq = [str(s.label) for s in played.switches]
    grasps = [m for m in seq if m in hc.APPROACH_MPS]
    right, total = _judge_transitions(seq, approach, slipper.injected)
    success = bool(st_["ok"]) and bool(grasps) and grasps[-1] == approach
    if not success:
        total += 1
    return {"success": success, "transitions_right": right, "transitions": total,
            "sequence": seq, "approach": approach, "slip_injected": slipper.injected,
            "slip_occurred": slipper.occurred,
            "recovered": bool(slipper.occurred and success),
            "max_lift_m": round(st_["max_lift"], 4)}


def _train(files: list[str], graph: str, clf: str, seed: int, path: Path) -> str:
    from wamctl.playback.train import save_trained_skill, train_skill
    from wamctl.record import load_demonstration

    lib = _library()
    demos = [load_demonstration(f, every=EVERY, name=Path(f).stem) for f in files]
    skill, rep = train_skill(demos, lib, graph=graph, classifier=clf, seed=seed, loo=False)
    rep["graph"].pop("dot", None)
    save_trained_skill(skill, path, lib, rep, overwrite=True)
    return str(path)


def _aggregate(rows: list[dict[str, Any]]) -> dict[str, Any]:
    tr = sum(r["transitions"] for r in rows)
    return cell(None if not tr else sum(r["transitions_right"] for r in rows) / tr,
                None if not rows else sum(r["success"] for r in rows) / len(rows),
                slips_injected=sum(r["slip_injected"] for r in rows),
                slips_occurred=sum(r["slip_occurred"] for r in rows),
                slips_recovered=sum(r["recovered"] for r in rows))


def run(options: ExperimentOptions, pool: Any) -> dict[str, Any]:
    """The experiment (see the module docstring); the report (:mod:`.report`)."""
    n = options.demos or DEFAULT_DEMOS
    trials = options.trials or DEFAULT_TRIALS
    if n < 1:
        raise ConfigurationError("cylinders: --demos must be at least 1")
    out_dir = Path(options.out_dir) if options.out_dir is not None else Path(
        tempfile.mkdtemp(prefix="wamctl-cylinders-"))
    rec_dir, skill_dir = out_dir / "recordings", out_dir / "skills"
    skill_dir.mkdir(parents=True, exist_ok=True)
    seed = int(options.seed)
    demo_cfg = configurations(n, seed)
    jobs = [{"index": i, "config": demo_cfg[i], "slip": i % SLIP_EVERY == SLIP_EVERY - 1,
             "seed": seed * 1000 + i, "rec_dir": str(rec_dir)} for i in range(n)]
    taught = pool.map(teach_job, jobs, desc="teach")
    files = [t["file"] for t in taught]

    counts = list(range(1, n + 1)) if options.training == "subsets" else [n]
    skills: list[tuple[int, str, str, str]] = []
    for k in counts:
        for g in options.graphs:
            for c in options.classifiers:
                p = skill_dir / f"cyl_{k:02d}_{g}_{c}.npz"
                skills.append((k, g, c, _train(files[:k], g, c, seed, p)))
    # training set i (1..N demonstrations, or all) plays cylinders i*trials … (i+1)*trials-1:
    # with few trials the learning curve still meets every kind of cylinder; every graph and
    # classifier of a set plays the same cylinders
    all_cfg = configurations(trials * len(counts), seed + 7777)
    set_of = {k: i for i, k in enumerate(counts)}
    trial_cfg = all_cfg[set_of[n] * trials:(set_of[n] + 1) * trials]
    tjobs = [{"skill_path": sp, "config": all_cfg[set_of[k] * trials + j], "slip": j % 2 == 1,
              "seed": seed * 1000 + 500 + set_of[k] * trials + j}
             for (k, _, _, sp) in skills for j in range(trials)]
    res = pool.map(trial_job, tjobs, desc="trials")

    by_set: dict[str, dict[str, dict[str, Any]]] = {}
    results: dict[str, dict[str, Any]] = {}
    slips_inj = slips_occ = slips_rec = 0
    fails_lying16: dict[str, dict[str, int]] = {}
    for i, (k, g, c, _) in enumerate(skills):
        rows = res[i * trials:(i + 1) * trials]
        ce = _aggregate(rows)
        ce["paper"] = PAPER.get(c) if k == n and g == "global" else None
        by_set.setdefault(str(k), {}).setdefault(g, {})[c] = ce
        if k == n:
            results.setdefault(g, {})[c] = ce
            slips_inj += ce["slips_injected"]
            slips_occ += ce["slips_occurred"]
            slips_rec += ce["slips_recovered"]
            l16 = [r for r, j in zip(rows, range(trials), strict=True)
                   if trial_cfg[j]["pose"] == "lying" and abs(trial_cfg[j]["length"] - 0.16) < 1e-9]
            fails_lying16.setdefault(g, {})[c] = sum(not r["success"] for r in l16)
            ce["lying_16cm_failures"] = fails_lying16[g][c]
            ce["lying_16cm_trials"] = len(l16)
            # the first MPs of each reproduction (a skill that keeps retrying loops for the
            # whole play time)
            ce["trial_sequences"] = [r["sequence"][:SEQ_SHOWN] + (
                [f"... {len(r['sequence'])} MPs"] if len(r["sequence"]) > SEQ_SHOWN else [])
                for r in rows]
    report = {"experiment": NAME, "seed": seed, "demos": n, "trials": trials,
              "results": results, "by_training_set": by_set,
              "slips_injected": slips_inj, "slips_occurred": slips_occ,
              "slips_recovered": slips_rec,
              "demonstrations": [{k: t[k] for k in ("approach", "slip", "slip_injected",
                                                    "slip_occurred", "slips_felt",
                                                    "final_lift_m", "timeouts")}
                                 for t in taught],
              "conditions": {"trial_configs": trial_cfg, "slip_factor": SLIP_FACTOR,
                             "lifted_m": LIFTED, "out_dir": str(out_dir)}}
    if options.plots is not None:
        _plot(report, Path(options.plots))
    return report


def _plot(report: dict[str, Any], out: Path) -> None:
    """The learning curve (task success after 1..N demonstrations), one line per
    (graph, classifier)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    by = report["by_training_set"]
    ks = sorted(int(k) for k in by)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for g in next(iter(by.values())):
        for c in by[str(ks[0])][g]:
            ax.plot(ks, [by[str(k)][g][c]["task_success"] for k in ks], marker="o",
                    label=f"{g} {c}")
    ax.set_xlabel("demonstrations")
    ax.set_ylabel("task success")
    ax.set_ylim(-0.05, 1.05)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "cylinders_learning_curve.png", dpi=120)
    plt.close(fig)

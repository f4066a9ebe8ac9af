#!/usr/bin/env python3
"""Mutation testing of the safety- and correctness-critical modules, one module at a time.

Usage::

    python tools/mutation.py                       # every module, in the order below
    python tools/mutation.py --only puck,transmission
    python tools/mutation.py --only goals --survivors /tmp/goals.txt --keep
    python tools/mutation.py --list

Each module is its own ``mutmut run`` (mutmut 3, the ``dev`` extra): mutmut copies the tree
into ``mutants/`` (git-ignored), mutates only that module (``only_mutate``) and runs only the
tests mapped to it below (``pytest_add_cli_args_test_selection``), so one run fits on a shared
2-core machine. The rest of ``[tool.mutmut]`` comes from ``pyproject.toml``. ``mutants/`` is
removed before and after each module unless ``--keep`` is given.

Prints one JSON object: per module ``{"killed", "survived", "timeout", "no_tests", "other",
"total", "seconds", "score": {"value", "target", "ok"}}`` plus ``conditions``. The score is
(killed + timeout) / total: a mutant that makes the tests hang is caught by the timeout, and
a mutant no test reaches counts against the module. The target is 0.85 per module. Survivors
that are equivalent to the original are listed in ``tests/MUTATION.md`` with why.

Not part of CI (minutes to tens of minutes per module); exits 1 when a module misses its target.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET = 0.85

# module name -> (files mutmut may mutate, the tests that cover them). Cheap modules first;
# the ones whose tests drive the emulator come last.
MODULES: dict[str, tuple[list[str], list[str]]] = {
    "puck": (
        ["wamctl/puck/*"],
        [
            "tests/unit/test_codec_golden.py",
            "tests/unit/test_codec_roundtrip.py",
            "tests/unit/test_codec_errors.py",
            "tests/unit/test_properties.py",
            "tests/unit/test_dbc.py",
            "tests/unit/test_vectors.py",
            "tests/unit/test_puck_ids.py",
            "tests/unit/test_codec_contract.py",
            # the 10^4-frame fuzz test (4 s) would run for every decoder mutant; it checks
            # that errors are typed, which the contract tests pin one by one
            "--deselect",
            "tests/unit/test_codec_errors.py::test_random_frames_only_raise_typed_errors",
        ],
    ),
    "transmission": (
        ["wamctl/robot/transmission.py"],
        ["tests/unit/test_transmission.py", "tests/unit/test_transmission_contract.py"],
    ),
    "goals": (
        ["learning/goals.py"],
        ["tests/learning/test_learning_goals.py", "tests/learning/test_learning_goals_contract.py"],
    ),
    "graph": (
        ["learning/graph.py"],
        ["tests/learning/test_learning_graph.py", "tests/learning/test_learning_graph_contract.py"],
    ),
    "skill": (
        ["learning/skill.py"],
        [
            "tests/learning/test_learning_skill.py",
            # the fitted state (save / load) is Skill's too: the round trips and the v1 files
            "tests/learning/test_learning_io.py",
            "tests/learning/test_learning_io_v1.py",
            "tests/learning/test_skill_sigma_floor.py",
            "tests/learning/test_skill_contract.py",
            # the kernel / GMM / IVM fits and the determinism check take 3-15 s each per run
            "-k",
            "not klr and not ivm and not gmm and not deterministic and not string_labels",
        ],
    ),
    "blocks": (
        ["wamctl/control/blocks.py"],
        [
            "tests/unit/test_control_blocks.py",
            "tests/unit/test_control_blocks_contract.py",
            "tests/unit/test_control_blocks_by_hand.py",
        ],
    ),
    "loop": (
        ["wamctl/control/loop.py"],
        [
            "tests/unit/test_control_loop.py",
            "tests/unit/test_control_loop_contract.py",
            "tests/unit/test_control_loop_by_hand.py",
        ],
    ),
    "low_level": (
        ["wamctl/robot/low_level.py"],
        [
            "tests/unit/test_devices.py",
            "tests/unit/test_low_level.py",
            "tests/unit/test_low_level_scripted.py",
        ],
    ),
    "safety": (
        ["wamctl/devices/safety.py"],
        ["tests/unit/test_devices.py", "tests/unit/test_safety_module.py"],
    ),
    "fw_motor": (
        ["sim_bus/firmware/motor.py"],
        # the firmware on its own; tests/emu/test_ground_truth_hold.py (the emulator's physics
        # as ground truth for PID and velocity) also covers it but takes seconds per mutant
        ["tests/emu/test_fw_motor.py", "tests/emu/test_fw_motor_by_hand.py"],
    ),
    "fw_safety": (
        ["sim_bus/firmware/safety.py"],
        # the firmware on its own: the peer tests reach it through the server with wake
        # delays (seconds per mutant), and their remote variants run a subprocess that
        # imports the installed tree, not mutmut's copy
        ["tests/emu/test_fw_safety.py"],
    ),
}

# Runs inside the child: the project's [tool.mutmut] with this module's files and tests.
_CHILD = """
import json, sys
import mutmut.configuration as mc
cfg = mc._load_config()
cfg.only_mutate = {globs!r}
cfg.pytest_add_cli_args_test_selection = {tests!r}
mc._config = cfg
from mutmut import __main__ as mm
from mutmut.mutation.data import SourceFileMutationData
from mutmut.mutation.diff_apply import get_diff_for_mutant
from mutmut.stats import status_by_exit_code
from mutmut.utils.file_utils import walk_mutatable_files
mm._run((), {children})
report = {{}}
for path in walk_mutatable_files():
    m = SourceFileMutationData(path=path)
    m.load()
    for name, code in m.exit_code_by_key.items():
        status = status_by_exit_code[code]
        diff = get_diff_for_mutant(name, path=path) if status in ("survived", "no tests") else ""
        report[name] = {{"status": status, "diff": diff}}
with open("mutants/report.json", "w") as f:
    json.dump(report, f)
"""


_BUCKET = {"killed": "killed", "survived": "survived", "timeout": "timeout", "no tests": "no_tests"}


def _existing(args: list[str]) -> list[str]:
    """Test paths that exist, and pytest options (``--deselect X``) as they are."""
    out: list[str] = []
    keep_next = False
    for a in args:
        if keep_next or a.startswith("-"):
            out.append(a)
            keep_next = a.startswith("-") and "=" not in a
        elif (ROOT / a).exists():
            out.append(a)
    return out


def run_module(name: str, children: int, keep: bool, survivors: Path | None) -> dict:
    globs, tests = MODULES[name]
    tests = _existing(tests)
    mutants = ROOT / "mutants"
    shutil.rmtree(mutants, ignore_errors=True)
    code = _CHILD.format(globs=globs, tests=tests, children=children)
    t0 = time.monotonic()
    proc = subprocess.run(
        ["nice", "-n", "10", sys.executable, "-c", code],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": ""},
    )
    seconds = round(time.monotonic() - t0, 1)
    report_path = mutants / "report.json"
    if proc.returncode != 0 or not report_path.exists():
        if not keep:
            shutil.rmtree(mutants, ignore_errors=True)
        tail = proc.stdout[-1500:] + proc.stderr[-1500:]
        return {"error": f"mutmut exit {proc.returncode}", "tail": tail, "seconds": seconds}
    report = json.loads(report_path.read_text())
    if not keep:
        shutil.rmtree(mutants, ignore_errors=True)
    counts = {"killed": 0, "survived": 0, "timeout": 0, "no_tests": 0, "other": 0}
    for entry in report.values():
        status = entry["status"]
        counts[_BUCKET.get(status, "other")] += 1
    total = sum(counts.values())
    score = (counts["killed"] + counts["timeout"]) / total if total else 0.0
    if survivors is not None:
        with survivors.open("a") as f:
            for mname, entry in sorted(report.items()):
                if entry["status"] in ("survived", "no tests"):
                    f.write(f"## {mname} ({entry['status']})\n{entry['diff']}\n")
    return {
        **counts,
        "total": total,
        "seconds": seconds,
        "files": globs,
        "tests": tests,
        "score": {"value": round(score, 3), "target": TARGET, "ok": score >= TARGET},
    }


def status() -> dict:
    """Per mutated file of the run in ``mutants/``: mutants checked so far, by outcome."""
    out: dict[str, dict] = {}
    codes = {1: "killed", 3: "killed", 0: "survived", 33: "no_tests", 5: "no_tests",
             36: "timeout", -24: "timeout", 24: "timeout", 152: "timeout", 255: "timeout",
             None: "pending"}
    for meta in sorted((ROOT / "mutants").rglob("*.py.meta")):
        try:
            data = json.loads(meta.read_text())
        except (json.JSONDecodeError, OSError):  # being written by the run right now
            continue
        counts: dict[str, int] = {}
        for code in data.get("exit_code_by_key", {}).values():
            key = codes.get(code, "other")
            counts[key] = counts.get(key, 0) + 1
        if counts:
            out[str(meta.relative_to(ROOT / "mutants"))[: -len(".meta")]] = counts
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default="", help="comma-separated module names (see --list)")
    parser.add_argument("--list", action="store_true", help="print the module -> tests map")
    parser.add_argument("--children", type=int, default=1, help="mutmut worker processes")
    parser.add_argument("--keep", action="store_true", help="leave mutants/ for `mutmut show`")
    parser.add_argument("--survivors", type=Path, help="append surviving mutants' diffs here")
    parser.add_argument("--status", action="store_true",
                        help="counts so far of a run in progress (reads mutants/*.meta)")
    args = parser.parse_args(argv)
    if args.status:
        print(json.dumps(status(), indent=2))
        return 0
    if args.list:
        table = {k: {"files": g, "tests": _existing(t)} for k, (g, t) in MODULES.items()}
        print(json.dumps(table, indent=2))
        return 0
    names = [n for n in args.only.split(",") if n] or list(MODULES)
    unknown = [n for n in names if n not in MODULES]
    if unknown:
        parser.error(f"unknown module(s) {unknown}; known: {sorted(MODULES)}")
    try:
        import mutmut
    except ImportError:
        parser.error("mutmut is not installed: pip install -e '.[dev]'")
    results: dict[str, object] = {}
    for name in names:
        results[name] = run_module(name, args.children, args.keep, args.survivors)
        print(json.dumps({name: results[name]}), file=sys.stderr, flush=True)
    results["conditions"] = {
        "mutmut": getattr(mutmut, "__version__", "?"),
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "children": args.children,
        "nice": 10,
        "score": "(killed + timeout) / total; 'no tests' counts as not killed",
    }
    print(json.dumps(results, indent=2))
    ok = all(
        isinstance(r, dict) and r.get("score", {}).get("ok")
        for k, r in results.items()
        if k != "conditions"
    )
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())

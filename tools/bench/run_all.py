#!/usr/bin/env python3
"""Run every benchmark in this folder and print one JSON object ``{name: result}``.

Usage: ``python tools/bench/run_all.py [--quick] [--only codec,sim]``. Each benchmark runs in
its own process (so one's threads and imports do not disturb another's timing); a benchmark
that fails is reported with its exit code and the tail of its error output, and makes this
script exit non-zero. ``summary`` lists every target field with its ``ok``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def benchmarks() -> list[Path]:
    return sorted(
        p for p in HERE.glob("*.py") if not p.name.startswith("_") and p.name != "run_all.py"
    )


def targets(obj, prefix=""):
    if isinstance(obj, dict):
        if {"value", "target", "ok"} <= obj.keys():
            yield prefix, obj
            return
        for k, v in obj.items():
            if k != "conditions":
                yield from targets(v, f"{prefix}.{k}" if prefix else k)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="pass --quick to every benchmark")
    parser.add_argument("--only", default="", help="comma-separated benchmark names")
    args = parser.parse_args(argv)
    only = {s for s in args.only.split(",") if s}
    results: dict[str, object] = {}
    failed = False
    for path in benchmarks():
        name = path.stem
        if only and name not in only:
            continue
        cmd = [sys.executable, str(path)] + (["--quick"] if args.quick else [])
        t0 = time.monotonic()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        elapsed = round(time.monotonic() - t0, 1)
        if proc.returncode != 0:
            failed = True
            results[name] = {
                "error": f"exit {proc.returncode}",
                "stderr": proc.stderr[-2000:],
                "seconds": elapsed,
            }
            continue
        try:
            results[name] = json.loads(proc.stdout)
        except json.JSONDecodeError:
            failed = True
            results[name] = {
                "error": "output is not one JSON object",
                "stdout": proc.stdout[-2000:],
            }
            continue
        results[name]["wall_seconds"] = elapsed
    results["summary"] = {
        f"{n}.{k}": v["ok"]
        for n, r in results.items()
        if isinstance(r, dict)
        for k, v in targets(r)
    }
    json.dump(results, sys.stdout, indent=1)
    sys.stdout.write("\n")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

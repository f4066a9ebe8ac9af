#!/usr/bin/env python3
"""Side by side: the sim bench's lockstep factor of two trees, alternating, in one run.

``python tools/lockstep_ab.py /work/main /work/wt-speed [--rounds 2 --ticks 2000 --repeats 3]``
runs ``tools/bench/sim.py``'s in-process lockstep measurement (the raw host of *this* tree's
bench, so only the emulator, wamsim channel, codec and dispatcher differ) in a fresh process
per tree and round, ``PYTHONPATH`` set to the tree, and prints one JSON object: per tree the
best wall factor and the best CPU factor (simulated s per thread CPU s, steadier on a loaded
VM), and their ratios. The load average is reported: trust ratios, not absolutes.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parent / "bench"
CHILD = """
import json, sys
sys.path.insert(0, {bench!r})
import sim
import wamctl
assert wamctl.__file__.startswith({tree!r}), wamctl.__file__
r = sim.lockstep_in_process({ticks}, {repeats})
print(json.dumps({{"wall": max(r["runs"]), "cpu": r["cpu_median"]}}))
"""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("before")
    ap.add_argument("after")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--ticks", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args(argv)
    best: dict[str, dict[str, float]] = {}
    load0 = os.getloadavg()
    for _ in range(a.rounds):
        for tree in (a.before, a.after):
            code = CHILD.format(bench=str(BENCH), ticks=a.ticks, repeats=a.repeats,
                                tree=str(Path(tree).resolve()))
            env = {**os.environ, "PYTHONPATH": tree}
            # cwd "/": with -c the current directory comes first on sys.path, before PYTHONPATH
            out = subprocess.run([sys.executable, "-c", code], env=env, check=True, cwd="/",
                                 capture_output=True, text=True).stdout.strip().splitlines()[-1]
            r = json.loads(out)
            b = best.setdefault(tree, {"wall": 0.0, "cpu": 0.0})
            b["wall"] = max(b["wall"], r["wall"])
            b["cpu"] = max(b["cpu"], r["cpu"])
    res = {
        "lockstep_factor": {t: {k: round(v, 2) for k, v in b.items()} for t, b in best.items()},
        "ratio_wall": round(best[a.after]["wall"] / best[a.before]["wall"], 3),
        "ratio_cpu": round(best[a.after]["cpu"] / best[a.before]["cpu"], 3),
        "loadavg": [load0, os.getloadavg()],
        "settings": vars(a),
    }
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Build and solve times of the paper's two cases for two source trees, side by side.

Usage: ``python benchmarks/bench_core.py OLD_TREE NEW_TREE [--nodes N]`` (e.g. a worktree of
an older commit and this checkout).  Each case runs in a fresh subprocess with ``PYTHONPATH``
set to the tree and that tree's own problem file; one table is printed: construction time
(problem object to a ready NLP), solve time (every round), iterations, objective and status,
and the new/old time ratios.  The machine is shared: compare rows of one run only.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

CHILD = r"""
import json, sys, time
from kamambare_ocp.spec import load_problem
try:
    from kamambare_ocp.stages import make_stage as make
except ImportError:
    from kamambare_ocp.stages.base import make_ocp as make
p = load_problem(sys.argv[1])
if int(sys.argv[2]):
    p = p.with_overrides(horizon={"nodes": int(sys.argv[2])})
p = p.with_overrides(solver={"print_level": 0})
t0 = time.perf_counter()
ocp = make(p)
t1 = time.perf_counter()
sol = ocp.solve()
t2 = time.perf_counter()
print(json.dumps({"build": t1 - t0, "solve": t2 - t1, "iterations": sol.iterations,
                  "objective": sol.objective, "status": sol.status}))
"""


def run(tree: Path, problem: Path, nodes: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), KAMAMBARE_OCP_COMPILE="0")
    out = subprocess.run(
        [sys.executable, "-c", CHILD, str(problem), str(nodes)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("old", type=Path)
    ap.add_argument("new", type=Path)
    ap.add_argument("--nodes", type=int, default=0, help="0: the problem file's")
    a = ap.parse_args()
    print("| case | tree | build s | solve s | iterations | objective J | status |")
    print("|---|---|---|---|---|---|---|")
    for name in ("leg_on_air", "pushing_stage"):
        rows = {}
        for label, tree in (("old", a.old), ("new", a.new)):
            r = run(tree, tree / "problems" / f"{name}.yaml", a.nodes)
            rows[label] = r
            print(
                f"| {name} | {label} | {r['build']:.2f} | {r['solve']:.1f} | {r['iterations']} "
                f"| {r['objective']:.6g} | {r['status']} |",
                flush=True,
            )
        o, n = rows["old"], rows["new"]
        print(
            f"| {name} | new/old | {n['build'] / o['build']:.2f} | {n['solve'] / o['solve']:.2f} "
            f"| {n['iterations'] - o['iterations']:+d} | "
            f"{100 * (n['objective'] - o['objective']) / o['objective']:+.3f} % | |",
            flush=True,
        )


if __name__ == "__main__":
    main()

"""Benchmark of a climb (problems/climb_wall.yaml): 1, 2 and 3 trot cycles.

For each number of cycles one row:

* ``plan``: seconds of the gait planner (every phase derived and checked);
* ``seq``: seconds in the sequential stage solves (sum of every round of every phase);
* ``build``: seconds to build the joint multi-phase NLPs (their phase stages included; one
  per step of the continuation in the friction sign's width, ``climb.joint.sign_widths``);
* ``joint``: seconds in the joint solves (every step); ``ratio``: joint / seq;
* ``cpu``: process CPU seconds of the whole row (the wall times suffer on a loaded machine);
* ``iter``: Ipopt iterations of the joint solves, the steps' as ``a+b``; ``J/m seq``,
  ``J/m joint``: copper loss per metre climbed; ``status``: the joint solve's.

Usage::

    python benchmarks/bench_climb.py                       # N = 10 per phase, 1 2 3 cycles
    python benchmarks/bench_climb.py --nodes 20 --cycles 1 2
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from kamambare_ocp.climb import solve_joint, solve_sequential
from kamambare_ocp.climb_spec import load_climb
from kamambare_ocp.gait import plan_climb, sequential_phases

ROOT = Path(__file__).resolve().parents[1]


def row(cycles: int, nodes: int) -> str:
    c0, t0 = time.process_time(), time.perf_counter()
    spec = load_climb(ROOT / "problems" / "climb_wall.yaml").with_cycles(cycles)
    spec = spec.model_copy(update={"nodes": nodes})
    plan = plan_climb(spec)
    t_plan = time.perf_counter() - t0
    problems = sequential_phases(plan)
    seq, t_seq = solve_sequential(problems, lambda _m: None)
    if not all(r.success for r in seq):
        return f"{cycles:>6} {t_plan:8.2f}  sequential solve failed"
    j_seq = sum(r.summary["objective"] for r in seq) / plan.height
    joint = solve_joint(plan, problems, seq, lambda _m: None)
    sol = joint["solution"]
    j_joint = sol.objective / plan.height
    cpu = time.process_time() - c0
    its = "+".join(str(r["iterations"]) for r in joint["rounds"])
    return (
        f"{cycles:>6} {len(problems):>6} {t_plan:8.2f} {t_seq:8.1f} {joint['build_time']:8.1f} "
        f"{joint['solve_time']:8.1f} {joint['solve_time'] / t_seq:7.2f} {cpu:8.1f} {its:>10} "
        f"{j_seq:10.4g} {j_joint:10.4g}  {sol.status}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=10, help="intervals of every phase")
    ap.add_argument("--cycles", type=int, nargs="+", default=[1, 2, 3])
    args = ap.parse_args()
    print(f"climb_wall, N = {args.nodes} per phase (Radau 3), times in s")
    print(
        f"{'cycles':>6} {'phases':>6} {'plan':>8} {'seq':>8} {'build':>8} {'joint':>8} "
        f"{'ratio':>7} {'cpu':>8} {'iter':>10} {'J/m seq':>10} {'J/m joint':>10}  status"
    )
    for k in args.cycles:
        print(row(k, args.nodes), flush=True)


if __name__ == "__main__":
    main()

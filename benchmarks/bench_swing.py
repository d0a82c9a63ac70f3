"""Benchmark of the "leg on the air" OCP (problems/leg_on_air.yaml): every transcription at
N = 25, 50, 100, 200, 400.

For each case the problem file is read and overridden (nodes, scheme), the OCP built and
solved from its default guess, and one row printed:

* ``build``: seconds from the validated problem to a ready NLP (guess and screening included);
* ``solve``: seconds in :meth:`SwingStage.solve` (every friction-mode / screening round);
* ``total``: seconds from reading the YAML file to the solution;
* ``cpu``: process CPU seconds of the same (the wall times suffer on a loaded machine);
* ``iter``: Ipopt iterations, all rounds, and per round in brackets;
* ``J``: the copper loss (J); ``viol``: the largest violation of the *complete* problem
  (bounds, every path row at every point, every neighbour pair at every node); ``status``.

Usage::

    python benchmarks/bench_swing.py                      # paper case: full model, both legs
    python benchmarks/bench_swing.py --nodes 25 50 100 --methods radau
    python benchmarks/bench_swing.py --model quasi_static --friction smooth --nodes 25
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

# one BLAS thread (MUMPS): the second thread gains no wall time on these KKT systems and makes
# the CPU column count twice; set before CasADi loads its OpenBLAS
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from kamambare_ocp.spec import load_problem, problem_from_dict
from kamambare_ocp.stages.swing import SwingStage

ROOT = Path(__file__).resolve().parents[1]
SCHEMES = {
    "radau": ("radau", 3),
    "radau2": ("radau", 2),
    "hermite_simpson": ("hermite_simpson", 2),
    "trapezoidal": ("trapezoidal", 1),
}


def run_case(nodes: int, scheme: str, model: str, friction: str, legs: str, max_iter: int) -> dict:
    """Build and solve one case; returns the measured numbers."""
    method, degree = SCHEMES[scheme]
    c0 = time.process_time()
    t0 = time.perf_counter()
    data = load_problem(ROOT / "problems" / "leg_on_air.yaml").model_dump()
    data["horizon"]["nodes"] = nodes
    data["transcription"] = {"method": method, "degree": degree}
    data["electrical_model"] = model
    data["solver"]["print_level"] = 0
    data["solver"]["max_iter"] = max_iter
    if legs == "one":
        data["leg_on_air"]["swing"] = data["leg_on_air"]["swing"][:1]
    problem = problem_from_dict(data)
    t1 = time.perf_counter()
    ocp = SwingStage(problem.with_overrides(strategy={"friction": friction}))
    t2 = time.perf_counter()
    sol = ocp.solve()
    t3 = time.perf_counter()
    c1 = time.process_time()
    full = ocp.check_complete(sol)
    return {
        "N": nodes,
        "scheme": scheme,
        "points": ocp.grid.points,
        "load": t1 - t0,
        "build": t2 - t1,
        "solve": t3 - t2,
        "total": t3 - t0,
        "cpu": c1 - c0,
        "iter": sol.iterations,
        "rounds": [r["iterations"] for r in sol.stats.get("rounds", [])],
        "J": sol.objective,
        "viol": max(sol.max_constraint_violation, full["path"], full["neighbour"]),
        "status": sol.status,
    }


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--nodes", type=int, nargs="+", default=[25, 50, 100, 200, 400])
    ap.add_argument(
        "--methods",
        nargs="+",
        default=["radau", "hermite_simpson", "trapezoidal"],
        choices=sorted(SCHEMES),
    )
    ap.add_argument("--model", default="full", choices=["full", "quasi_static"])
    ap.add_argument("--friction", default="coulomb", choices=["coulomb", "smooth"])
    ap.add_argument("--legs", default="both", choices=["both", "one"])
    ap.add_argument("--max-iter", type=int, default=3000)
    args = ap.parse_args(argv)
    print(f"leg_on_air: model={args.model} friction={args.friction} legs={args.legs}")
    head = (
        f"{'scheme':16s} {'N':>4s} {'P':>5s} {'build':>6s} {'solve':>7s} {'total':>7s} "
        f"{'cpu':>7s} {'iter':>5s} {'rounds':16s} {'J [J]':>9s} {'viol':>8s}  status"
    )
    print(head)
    print("-" * len(head))
    rows = []
    for scheme in args.methods:
        for N in args.nodes:
            r = run_case(N, scheme, args.model, args.friction, args.legs, args.max_iter)
            rows.append(r)
            print(
                f"{r['scheme']:16s} {r['N']:4d} {r['points']:5d} {r['build']:6.2f} "
                f"{r['solve']:7.2f} {r['total']:7.2f} {r['cpu']:7.2f} {r['iter']:5d} "
                f"{str(r['rounds']):16s} "
                f"{r['J']:9.5f} {r['viol']:8.1e}  {r['status']}",
                flush=True,
            )
    # objective differences against the finest grid of each scheme
    print()
    for scheme in args.methods:
        rs = [r for r in rows if r["scheme"] == scheme]
        if len(rs) > 1:
            ref = rs[-1]["J"]
            diffs = ", ".join(f"N={r['N']}: {r['J'] - ref:+.2e}" for r in rs[:-1])
            print(f"{scheme}: J - J(N={rs[-1]['N']}): {diffs}")


if __name__ == "__main__":
    main()

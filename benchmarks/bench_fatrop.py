"""Ipopt + MUMPS against fatrop (the structure-exploiting solver shipped with CasADi 3.8) on the
same NLPs: the paper's two cases (problems/leg_on_air.yaml, problems/pushing_stage.yaml).

For each case and N the stage solves with its own plan (Ipopt); the NLP with the bounds of its
final friction pattern is then solved cold from the stage's initial guess by

* ``ipopt``: Ipopt + MUMPS on the collocation NLP (point-major, assembled derivatives, compiled
  per-point functions when the cache allows) -- the product's path;
* ``ipopt-stage``: Ipopt + MUMPS on the stage-form NLP (:mod:`kamambare_ocp.stage_form`,
  CasADi's own derivatives);
* ``fatrop``: fatrop on the stage-form NLP (``structure_detection: manual``).

One row per solver: build (s), solve (s), iterations, objective (J), constraint violation and
status (fatrop's own code: 0 converged).  A failed build (e.g. the structure rejected)
prints its error.

Usage::

    python benchmarks/bench_fatrop.py                       # both cases, N = 25 and 100
    python benchmarks/bench_fatrop.py --cases swing --nodes 10 25
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from kamambare_ocp.spec import load_problem
from kamambare_ocp.stage_form import StageFormNLP
from kamambare_ocp.stages import make_stage

ROOT = Path(__file__).resolve().parents[1]
CASES = {"swing": "leg_on_air.yaml", "pushing": "pushing_stage.yaml"}


def rows_for(case: str, nodes: int, solvers: list[str], max_iter: int = 1000) -> list[dict]:
    """The measured rows of one case and N."""
    p = load_problem(ROOT / "problems" / CASES[case]).with_overrides(
        horizon={"nodes": nodes}, solver={"print_level": 0}
    )
    stage = make_stage(p)
    stage.solve()  # the final friction pattern is left in the NLP's bounds
    nlp = stage.nlp
    guess = stage.initial_guess()
    out = []
    for name in solvers:
        t0 = time.perf_counter()
        try:
            if name == "ipopt":
                build = nlp.build_time
                sol = nlp.solve(guess)
            else:
                kind = "fatrop" if name == "fatrop" else "ipopt"
                lim = {"print_level": 0, "tol": 1e-8, "max_iter": max_iter}
                if kind == "ipopt":
                    lim["sb"] = "yes"
                sf = StageFormNLP(nlp, kind, {kind: lim})
                build = sf.build_time
                sol = sf.solve(guess)
        except Exception as exc:  # noqa: BLE001 -- a solver that cannot take the NLP is a result
            msg = str(exc).strip().splitlines()
            out.append({"case": case, "N": nodes, "solver": name, "error": msg[-1][:90]})
            continue
        out.append(
            {
                "case": case,
                "N": nodes,
                "solver": name,
                "build": build,
                "solve": sol.solve_time,
                "wall": time.perf_counter() - t0,
                "iter": sol.iterations,
                "J": sol.objective,
                "viol": sol.max_constraint_violation,
                "status": sol.status,
            }
        )
    return out


def main() -> None:
    """Print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--nodes", type=int, nargs="+", default=[25, 100])
    ap.add_argument("--solvers", nargs="+", default=["ipopt", "ipopt-stage", "fatrop"])
    ap.add_argument("--max-iter", type=int, default=1000, help="per solve (stage-form solvers)")
    args = ap.parse_args()
    head = (
        f"{'case':<8} {'N':>4} {'solver':<12} {'build s':>8} {'solve s':>8} {'iter':>5} "
        f"{'J':>10} {'viol':>8}  status"
    )
    print(head)
    print("-" * len(head))
    for case in args.cases:
        for n in args.nodes:
            for r in rows_for(case, n, args.solvers, args.max_iter):
                if "error" in r:
                    print(f"{r['case']:<8} {r['N']:>4} {r['solver']:<12} error: {r['error']}")
                    continue
                print(
                    f"{r['case']:<8} {r['N']:>4} {r['solver']:<12} {r['build']:>8.2f} "
                    f"{r['solve']:>8.2f} {r['iter']:>5} {r['J']:>10.5g} {r['viol']:>8.1e}  "
                    f"{r['status']}",
                    flush=True,
                )


if __name__ == "__main__":
    main()

"""Benchmark of the compiled, cached per-point functions (kamambare_ocp/compiled.py).

For each case (the swing, problems/leg_on_air.yaml, and the pushing stage,
problems/pushing_stage.yaml, at the given N) and each setting -- ``interp`` (CasADi's virtual
machine, ``solver.compile: false``) and one row per compiler flag set -- one row:

* ``cold``: seconds to build the stage OCP with an empty cache (code generation + compiling);
* ``warm``: seconds to build it again (a fresh object, the libraries loaded from the cache);
* ``nlp_g``, ``jac_g``, ``hess``: milliseconds per evaluation of the NLP's constraint, Jacobian
  and Lagrangian-Hessian functions (what Ipopt calls) at the initial guess;
* ``solve``: seconds of the stage's solve from its default guess with a warm cache (every
  continuation / friction-mode round; with a cold cache the pushing stage's later rounds would
  compile their own NLPs inside the solve), its iterations and objective.

``default`` is the shipped choice (-O1 for functions up to compiled.O1_MAX_INSTRUCTIONS SX
instructions, -O0 above); ``O0``, ``O1``, ``O2`` force one flag set (-O0 ...) for every function.
Each setting uses its own empty cache directory (a temporary directory).

Usage::

    python benchmarks/bench_compiled.py                          # swing N=100, pushing N=25,100
    python benchmarks/bench_compiled.py --cases leg_on_air:100 --flags default O1
    python benchmarks/bench_compiled.py --cases pushing_stage:25 --flags default O0 O1 O2 \\
        --no-solve
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from kamambare_ocp import compiled
from kamambare_ocp.spec import load_problem
from kamambare_ocp.stages import make_stage

ROOT = Path(__file__).resolve().parents[1]


def _eval_ms(f, args: list, reps: int) -> float:
    """Milliseconds per call of ``f(*args)`` (best of three batches of ``reps`` calls)."""
    best = np.inf
    f(*args)
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(reps):
            f(*args)
        best = min(best, (time.perf_counter() - t0) / reps)
    return 1e3 * best


def run(stage: str, nodes: int, setting: str, solve: bool, reps: int) -> dict:
    """One row: build cold and warm, evaluation times, and the warm solve."""
    problem = load_problem(ROOT / "problems" / f"{stage}.yaml").with_overrides(
        horizon={"nodes": nodes},
        solver={"print_level": 0, "compile": setting != "interp"},
    )
    with tempfile.TemporaryDirectory(prefix="kocp-bench-") as cache:
        os.environ[compiled.ENV_CACHE] = cache
        if setting in ("interp", "default"):
            os.environ.pop(compiled.ENV_FLAGS, None)
        else:
            os.environ[compiled.ENV_FLAGS] = f"-{setting} -ffp-contract=off"
        t0 = time.perf_counter()
        make_stage(problem)
        cold = time.perf_counter() - t0
        t0 = time.perf_counter()
        ocp = make_stage(problem)
        warm = time.perf_counter() - t0
        nlp = ocp.nlp
        w0 = np.clip(nlp.pack(ocp.initial_guess()), nlp.lbx, nlp.ubx)
        lam = np.ones(len(nlp.lbg))
        row = {
            "case": f"{stage} N={nodes}",
            "setting": setting,
            "compiled": nlp.compiled,
            "cold": cold,
            "warm": warm,
            "nlp_g": _eval_ms(nlp._g_fn, [w0], reps),
            "jac_g": _eval_ms(nlp._fns["jac_g"], [w0, []], reps),
            "hess": _eval_ms(nlp._fns["hess_lag"], [w0, [], 1.0, lam], reps),
        }
        if solve:
            t0 = time.perf_counter()
            sol = ocp.solve(ocp.initial_guess())
            row.update(solve=time.perf_counter() - t0, iter=sol.iterations, J=sol.objective)
            row["status"] = sol.status
    return row


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--cases", nargs="+", default=["leg_on_air:100", "pushing_stage:25", "pushing_stage:100"]
    )
    ap.add_argument("--flags", nargs="+", default=["default"], help="default, O0, O1, O2")
    ap.add_argument("--no-solve", action="store_true")
    ap.add_argument("--reps", type=int, default=5)
    args = ap.parse_args(argv)
    os.environ[compiled.ENV_SWITCH] = "1"
    head = (
        f"{'case':22s} {'setting':8s} {'cold s':>7s} {'warm s':>7s} {'nlp_g ms':>9s} "
        f"{'jac_g ms':>9s} {'hess ms':>9s} {'solve s':>8s} {'iter':>5s} {'J [J]':>12s}  status"
    )
    print(head)
    print("-" * len(head))
    for case in args.cases:
        stage, n = case.split(":")
        rows = []
        for setting in ["interp", *args.flags]:
            r = run(stage, int(n), setting, not args.no_solve, args.reps)
            rows.append(r)
            tail = (
                f"{r['solve']:8.2f} {r['iter']:5d} {r['J']:12.8f}  {r['status']}"
                if "solve" in r
                else ""
            )
            print(
                f"{r['case']:22s} {r['setting']:8s} {r['cold']:7.2f} {r['warm']:7.2f} "
                f"{r['nlp_g']:9.3f} {r['jac_g']:9.3f} {r['hess']:9.3f} {tail}"
                + ("" if r["compiled"] or setting == "interp" else "  (NOT compiled)"),
                flush=True,
            )
        ref = rows[0]
        for r in rows[1:]:
            ratio = {k: ref[k] / r[k] for k in ("nlp_g", "jac_g", "hess", "solve") if k in r}
            same = ""
            if "J" in r:
                equal = r["iter"] == ref["iter"] and r["J"] == ref["J"]
                same = f", same iterations and objective: {equal}"
            print(
                f"  {r['setting']} vs interp: "
                + ", ".join(f"{k} {v:.1f}x" for k, v in ratio.items())
                + same
            )


if __name__ == "__main__":
    main()

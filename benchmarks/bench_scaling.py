"""Time per Ipopt iteration against the mesh size, the swing's MUMPS options old vs new.

The paper's swing (``problems/leg_on_air.yaml``, exact Coulomb friction with its active-set
rounds) on uniform meshes of N = 25 ... 400 intervals, solved from the default guess with the
refinement off, once with MUMPS's automatic ordering (``old``: main before the swing's
``MUMPS_OPTIONS``) and once with the swing's options (``new``: ``SwingStage.fast_ordering``),
in one run.  Columns:
intervals, Ipopt rounds, iterations (all rounds), objective (J), wall and CPU seconds of the
solve (``time.process_time``: the machine is shared, CPU time is the steadier measure), CPU
ms per iteration, and from Ipopt's own timing statistics (CPU s, all rounds): the MUMPS
analyses (``LinearSystemSymbolicFactorization``, one per round), the back-solves and the
numerical factorisations (``StdAugSystemSolverMultiSolve`` minus the two).

Usage::

    python benchmarks/bench_scaling.py                  # N = 25 50 100 200 400
    python benchmarks/bench_scaling.py --nodes 50 100 --variants new
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import kamambare_ocp.stages.swing as swing
from kamambare_ocp.mesh import uniform_mesh
from kamambare_ocp.spec import load_problem
from kamambare_ocp.stages import make_stage

ROOT = Path(__file__).resolve().parents[1]
#: the swing's MUMPS options per variant (old: none, MUMPS's automatic choice)
VARIANTS = {"old": {}, "new": dict(swing.MUMPS_OPTIONS)}
TIMERS = (
    "LinearSystemSymbolicFactorization",
    "LinearSystemBackSolve",
    "StdAugSystemSolverMultiSolve",
)


@contextmanager
def captured_stdout():
    """Redirect the process's file descriptor 1 (Ipopt prints there) into a list of lines."""
    lines: list[str] = []
    sys.stdout.flush()
    saved = os.dup(1)
    with tempfile.TemporaryFile(mode="w+") as tmp:
        os.dup2(tmp.fileno(), 1)
        try:
            yield lines
        finally:
            sys.stdout.flush()
            os.dup2(saved, 1)
            os.close(saved)
            tmp.seek(0)
            lines.extend(tmp.read().splitlines())


def ipopt_cpu(lines: list[str]) -> dict[str, float]:
    """Sum over the rounds of the CPU seconds of :data:`TIMERS` in Ipopt's statistics."""
    out = dict.fromkeys(TIMERS, 0.0)
    for ln in lines:
        m = re.match(r"\s*(\w+)\.+:\s+([0-9.]+)", ln)
        if m and m.group(1) in out:
            out[m.group(1)] += float(m.group(2))
    return out


def run(base, N: int, mumps: dict) -> dict:
    swing.SwingStage.fast_ordering = True  # the variant's options (old: none)
    swing.MUMPS_OPTIONS = {**mumps, "print_timing_statistics": "yes"}
    pr = base.with_overrides(
        horizon={"nodes": N}, transcription={"mesh": [float(v) for v in uniform_mesh(N)]}
    )
    ocp = make_stage(pr)
    guess = ocp.initial_guess()
    with captured_stdout() as lines:
        c0, t0 = time.process_time(), time.perf_counter()
        sol = ocp.solve(guess)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    t = ipopt_cpu(lines)
    sym, back = t[TIMERS[0]], t[TIMERS[1]]
    return {
        "N": N,
        "rounds": len(sol.stats.get("rounds", [])),
        "iter": sol.iterations,
        "J": sol.objective,
        "wall": wall,
        "cpu": cpu,
        "analysis": sym,
        "back": back,
        "fact": t[TIMERS[2]] - sym - back,
        "status": sol.status,
    }


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--nodes", type=int, nargs="*", default=[25, 50, 100, 200, 400])
    ap.add_argument("--variants", nargs="*", default=list(VARIANTS), choices=list(VARIANTS))
    args = ap.parse_args(argv)
    base = load_problem(ROOT / "problems" / "leg_on_air.yaml").with_overrides(
        solver={"print_level": 3}
    )
    print(
        f"{'code':4s} {'N':>4s} {'rounds':>6s} {'iter':>5s} {'J':>16s} {'wall s':>7s} "
        f"{'cpu s':>7s} {'cpu ms/it':>9s} {'analysis':>8s} {'fact':>6s} {'back':>6s}  status"
    )
    for N in args.nodes:
        for name in args.variants:
            r = run(base, N, VARIANTS[name])
            print(
                f"{name:4s} {N:4d} {r['rounds']:6d} {r['iter']:5d} {r['J']:16.12f} "
                f"{r['wall']:7.2f} {r['cpu']:7.2f} {1e3 * r['cpu'] / r['iter']:9.1f} "
                f"{r['analysis']:8.3f} {r['fact']:6.2f} {r['back']:6.2f}  {r['status']}",
                flush=True,
            )


if __name__ == "__main__":
    main()

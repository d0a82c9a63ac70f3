"""Time per Ipopt iteration against the mesh size: the swing's solver options old vs new.

The paper's swing (``problems/leg_on_air.yaml``, exact Coulomb friction with its active-set
rounds) on uniform meshes of N = 25 ... 400 intervals, solved from the default guess with the
refinement off, once per variant of the swing's ``MUMPS_OPTIONS`` (``SwingStage.fast_ordering``)
and per repeat, the variants alternating:

* ``auto``: MUMPS's automatic ordering and matching (before the swing had options);
* ``old``: AMD without the matching (main before ``min_refinement_steps`` 0);
* ``new``: the shipped :data:`kamambare_ocp.stages.swing.MUMPS_OPTIONS`.

Columns: intervals, Ipopt rounds, iterations (all rounds), objective (J), wall and CPU seconds
of the solve (``time.process_time``: the machine is shared, CPU time is the steadier measure),
CPU ms per iteration and CPU us per iteration and interval (flat = linear time per iteration),
and from Ipopt's own timing statistics (CPU s, all rounds): the MUMPS analyses
(``LinearSystemSymbolicFactorization``, one per round), the back-solves and the numerical
factorisations (``StdAugSystemSolverMultiSolve`` minus the two).  With ``--repeat`` > 1 a
summary gives each variant's least CPU time per size and the ratio new / old.

``--mumps`` instead prints MUMPS's own statistics of every numerical factorisation (MUMPS
``ICNTL(4)`` = 2 through Ipopt's ``mumps_print_level``; its output costs time, so this mode has
no CPU column): the number of factorisations and back-solves, the operations per
factorisation (``RINFOG(3)``, Mflop), the entries of the factor (``INFOG(29)``), the largest
front (``INFOG(11)``), delayed pivots (``INFOG(13)``) and the median times MUMPS measures for a
factorisation and a back-solve (ms), with the rates per flop and per factor entry.  These
counts are exact, so they tell the work from the machine's noise.

Usage::

    python benchmarks/bench_scaling.py                  # N = 25 50 100 200 400, old and new
    python benchmarks/bench_scaling.py --nodes 100 400 --repeat 3
    python benchmarks/bench_scaling.py --variants new --mumps
"""

from __future__ import annotations

import argparse
import gc
import os
import re
import statistics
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
_AMD = {"mumps_pivot_order": 0, "mumps_permuting_scaling": 0, "mumps_mem_percent": 100}
#: the swing's MUMPS/Ipopt options per variant
VARIANTS = {"auto": {}, "old": _AMD, "new": dict(swing.MUMPS_OPTIONS)}
TIMERS = (
    "LinearSystemSymbolicFactorization",
    "LinearSystemBackSolve",
    "StdAugSystemSolverMultiSolve",
)
#: MUMPS's per-factorisation statistics (``mumps_print_level`` 2): key, pattern
MUMPS_STATS = (
    ("flop", r"\(3\) Operations in node elimination\s+=\s+(\S+)"),
    ("entries", r"INFOG \(29\) Number of entries in factors\s+=\s+(\d+)"),
    ("front", r"INFOG \(11\) Maximum front size\s+=\s+(\d+)"),
    ("delayed", r"INFOG \(13\) Number of delayed pivots\s+=\s+(\d+)"),
    ("t_fact", r"Elapsed time in factorization driver\s*=\s*(\S+)"),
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


def mumps_stats(lines: list[str]) -> dict[str, float]:
    """MUMPS's statistics over the solve's numerical factorisations (those that succeeded
    with a factor of more than 1000 entries: Ipopt's first tries at a singular matrix stop
    after a few pivots) and back-solves."""
    facts: list[dict[str, float]] = []
    solves: list[float] = []
    for ln in lines:
        if "Entering DMUMPS" in ln and "JOB, N, NNZ =   2" in ln:
            facts.append({})
        m = re.search(r"Elapsed time in solve driver\s*=\s*(\S+)", ln)
        if m:
            solves.append(float(m.group(1)))
        for key, pat in MUMPS_STATS:
            m = re.search(pat, ln)
            if m and facts:
                facts[-1][key] = float(m.group(1).replace("D", "E"))
    good = [f for f in facts if f.get("entries", 0) > 1000 and len(f) == len(MUMPS_STATS)]
    med = {k: statistics.median(f[k] for f in good) for k, _ in MUMPS_STATS}
    med["t_solve"] = statistics.median(solves) if solves else float("nan")
    return {
        **med,
        "front": max(f["front"] for f in good),
        "delayed": max(f["delayed"] for f in good),
        "n_fact": len(good),
        "n_solve": len(solves),
    }


def run(base, N: int, options: dict, mumps: bool = False) -> dict:
    swing.SwingStage.fast_ordering = True  # the variant's options (auto: none)
    extra = {"mumps_print_level": 2} if mumps else {}
    swing.MUMPS_OPTIONS = {**options, **extra, "print_timing_statistics": "yes"}
    pr = base.with_overrides(
        horizon={"nodes": N}, transcription={"mesh": [float(v) for v in uniform_mesh(N)]}
    )
    ocp = make_stage(pr)
    guess = ocp.initial_guess()
    with captured_stdout() as lines:
        c0, t0 = time.process_time(), time.perf_counter()
        sol = ocp.solve(guess)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        del ocp  # MUMPS prints when Ipopt's instances go (``mumps_print_level``)
        gc.collect()
    t = ipopt_cpu(lines)
    sym, back = t[TIMERS[0]], t[TIMERS[1]]
    out = {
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
    if mumps:
        out.update(mumps_stats(lines))
    return out


HEADER = (
    f"{'code':4s} {'N':>4s} {'rounds':>6s} {'iter':>5s} {'J':>16s} {'wall s':>7s} "
    f"{'cpu s':>7s} {'cpu ms/it':>9s} {'us/it/N':>7s} {'analysis':>8s} {'fact':>6s} "
    f"{'back':>6s}  status"
)
MUMPS_HEADER = (
    f"{'code':4s} {'N':>4s} {'iter':>5s} {'J':>16s} {'facts':>5s} {'solves':>6s} "
    f"{'Mflop':>7s} {'entries':>8s} {'front':>5s} {'delayed':>7s} {'fact ms':>7s} "
    f"{'GF/s':>5s} {'solve ms':>8s} {'ns/entry':>8s}"
)


def row(name: str, r: dict) -> str:
    cpu_it = r["cpu"] / r["iter"]
    return (
        f"{name:4s} {r['N']:4d} {r['rounds']:6d} {r['iter']:5d} {r['J']:16.12f} "
        f"{r['wall']:7.2f} {r['cpu']:7.2f} {1e3 * cpu_it:9.1f} {1e6 * cpu_it / r['N']:7.0f} "
        f"{r['analysis']:8.3f} {r['fact']:6.2f} {r['back']:6.2f}  {r['status']}"
    )


def mumps_row(name: str, r: dict) -> str:
    return (
        f"{name:4s} {r['N']:4d} {r['iter']:5d} {r['J']:16.12f} {r['n_fact']:5d} "
        f"{r['n_solve']:6d} {r['flop'] / 1e6:7.1f} {r['entries'] / 1e6:7.3f}M "
        f"{r['front']:5.0f} {r['delayed']:7.0f} {1e3 * r['t_fact']:7.1f} "
        f"{r['flop'] / r['t_fact'] / 1e9:5.2f} {1e3 * r['t_solve']:8.2f} "
        f"{1e9 * r['t_solve'] / r['entries']:8.2f}"
    )


def summary(results: dict[tuple[str, int], list[dict]], variants: list[str]) -> None:
    """Each variant's least CPU time per size, and new / old where both ran."""
    print("\nleast CPU s per variant (over the repeats); ratio new / old")
    for N in sorted({n for _, n in results}):
        best = {v: min(r["cpu"] for r in results[v, N]) for v in variants if (v, N) in results}
        parts = [f"{v} {best[v]:6.2f}" for v in variants if v in best]
        if "old" in best and "new" in best:
            parts.append(f"new/old {best['new'] / best['old']:.2f}")
        print(f"  N = {N:4d}: " + ",  ".join(parts), flush=True)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--nodes", type=int, nargs="*", default=[25, 50, 100, 200, 400])
    ap.add_argument("--variants", nargs="*", default=["old", "new"], choices=list(VARIANTS))
    ap.add_argument("--repeat", type=int, default=1, help="solves per size and variant")
    ap.add_argument("--mumps", action="store_true", help="MUMPS's statistics instead")
    args = ap.parse_args(argv)
    base = load_problem(ROOT / "problems" / "leg_on_air.yaml").with_overrides(
        solver={"print_level": 3}
    )
    print(MUMPS_HEADER if args.mumps else HEADER)
    results: dict[tuple[str, int], list[dict]] = {}
    for N in args.nodes:
        for _ in range(args.repeat):
            for name in args.variants:
                r = run(base, N, VARIANTS[name], args.mumps)
                results.setdefault((name, N), []).append(r)
                print(mumps_row(name, r) if args.mumps else row(name, r), flush=True)
    if args.repeat > 1 and not args.mumps:
        summary(results, args.variants)


if __name__ == "__main__":
    main()

"""Benchmark of sweeps on Dask: throughput with 1 and 2 local workers, and warm against cold.

The points of a sweep file (default: problems/sweep_gear_ratio.yaml, the paper's swing at gear
ratios 100 ... 500) are solved on a fresh ``LocalCluster`` per case (one single-threaded worker
process per worker), each case writing its point directories into a scratch folder as the
command does.  One row per case:

* ``workers``, ``start``: warm (seeded from the nearest solved point) or cold;
* ``wall``: seconds from the first submitted point to the last written one (the cluster's start,
  ``boot``, is not in it); ``solves/min`` = 60 * points / wall;
* ``eff``: scaling efficiency, (solves/min with W workers) / (W * solves/min with 1 worker) of
  the same start kind;
* ``iter``: Ipopt iterations over all points; ``solve``: the solver's seconds over all points;
* ``ok``: points converged; ``load``: the machine's 1-minute load average at the end (the
  machine has 2 cores: above 2 the workers share them with other work).

Then, per point, the objective of the cold and the warm start and their difference (a warm
start can reach another local optimum: the difference is reported, not hidden).

The machine is shared: ``cpu`` (the workers' CPU seconds are not visible here, so it is the
sum of the points' solve times) is the steadier figure when the wall times are inflated.

Usage::

    python benchmarks/bench_sweep.py                         # gear-ratio sweep, N = 100
    python benchmarks/bench_sweep.py --nodes 30 --workers 1 2
    python benchmarks/bench_sweep.py --sweep problems/sweep_duration.yaml --nodes 50
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from kamambare_ocp.sweep import dask_client, run_points
from kamambare_ocp.sweep_spec import load_sweep, sweep_points

ROOT = Path(__file__).resolve().parents[1]


def _case(points, workers: int, warm: bool) -> dict:  # noqa: ANN001 - SweepPoint list
    t0 = time.perf_counter()
    with dask_client(None, workers) as client:
        client.wait_for_workers(workers, timeout=120)
        boot = time.perf_counter() - t0
        with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
            run = run_points(points, client, tmp, warm_start=warm)
    rows = run.table.rows
    return {
        "workers": workers,
        "warm": warm,
        "boot": boot,
        "wall": run.wall_time_s,
        "rate": run.solves_per_minute,
        "iter": sum(int(r.get("iterations") or 0) for r in rows),
        "solve": sum(float(r.get("solve_time_s") or 0.0) for r in rows),
        "ok": sum(1 for r in rows if r.get("success")),
        "load": os.getloadavg()[0],
        "rows": rows,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--sweep", default=str(ROOT / "problems" / "sweep_gear_ratio.yaml"))
    ap.add_argument("--nodes", type=int, default=100, help="collocation intervals N")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--starts", nargs="+", default=["cold", "warm"], choices=["cold", "warm"])
    args = ap.parse_args()
    spec, base, _ = load_sweep(args.sweep)
    base = base.with_overrides(horizon={"nodes": args.nodes})
    points = sweep_points(base, spec)
    field = ", ".join(spec.vary)
    print(f"sweep {spec.name}: {len(points)} points of {field}, N = {args.nodes}")
    print(
        f"{'workers':>7} {'start':>5} {'boot s':>7} {'wall s':>7} {'solves/min':>10} "
        f"{'eff':>5} {'iter':>6} {'solve s':>8} {'ok':>5} {'load':>5}"
    )
    cases = []
    for warm in [s == "warm" for s in args.starts]:
        base_rate = None
        for w in args.workers:
            c = _case(points, w, warm)
            cases.append(c)
            if w == min(args.workers):
                base_rate = c["rate"] / w
            eff = c["rate"] / (w * base_rate) if base_rate else float("nan")
            print(
                f"{w:>7} {'warm' if warm else 'cold':>5} {c['boot']:>7.1f} {c['wall']:>7.1f} "
                f"{c['rate']:>10.2f} {eff:>5.2f} {c['iter']:>6} {c['solve']:>8.1f} "
                f"{c['ok']:>2}/{len(points)} {c['load']:>5.1f}",
                flush=True,
            )
    cold = next((c for c in cases if not c["warm"]), None)
    warm = next((c for c in reversed(cases) if c["warm"]), None)
    if cold and warm:
        print(f"\nper point ({field}): objective J, cold and warm (from the point named)")
        print(
            f"{'value':>12} {'cold J':>10} {'it':>4} {'warm J':>10} {'it':>4} "
            f"{'warm-cold':>10}  from"
        )
        for rc, rw in zip(cold["rows"], warm["rows"], strict=True):
            v = rc[spec_field(spec)]
            jc, jw = rc.get("objective_J"), rw.get("objective_J")
            diff = jw - jc if jc is not None and jw is not None else float("nan")
            print(
                f"{v!s:>12} {jc or float('nan'):>10.5f} {rc.get('iterations') or 0:>4} "
                f"{jw or float('nan'):>10.5f} {rw.get('iterations') or 0:>4} {diff:>+10.2e}  "
                f"{rw.get('warm_start_from') or 'cold'}"
            )


def spec_field(spec) -> str:  # noqa: ANN001 - SweepSpec
    """The first varied field (the column the per-point table is labelled by)."""
    return next(iter(spec.vary))


if __name__ == "__main__":
    main()

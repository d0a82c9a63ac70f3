"""Benchmark of the pushing stage (problems/pushing_stage.yaml) for N = 25, 50, 100, 200, 400.

For each N, transcription and closed-chain formulation (``--coordinates``: minimal, the default,
or full, the GGL-stabilised 8-coordinate form; docs/closed_chain.md) the problem file is read
and overridden, the OCP built and solved from its default guess (with the friction
continuation of PushingStage.continuation); one row is printed: construction time (s, from
the validated problem to a ready NLP), solve time (s, all continuation rounds), Ipopt
iterations (all rounds, and per round), copper loss (J), largest constraint violation and
Ipopt's status.  Each Ipopt call is capped by ``--max-iter`` and ``--max-wall`` (Ipopt's
``max_wall_time``, s) so the table always finishes; a capped case shows its status.

Usage::

    python benchmarks/bench_pushing.py                         # N = 25 ... 400, radau
    python benchmarks/bench_pushing.py --nodes 25 50 --methods radau trapezoidal
    python benchmarks/bench_pushing.py --drive smooth          # no gear-mesh loss, no Coulomb
    python benchmarks/bench_pushing.py --coordinates minimal full --nodes 25 50
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from kamambare_ocp.spec import load_problem
from kamambare_ocp.stages.pushing import PushingStage

ROOT = Path(__file__).resolve().parents[1]
SCHEMES = {
    "radau": ("radau", 3),
    "hermite_simpson": ("hermite_simpson", 2),
    "trapezoidal": ("trapezoidal", 1),
}
SMOOTH = {"motor": {"gear_efficiency": 1.0}, "friction": {"coulomb": 0.0}}


def run_case(
    nodes: int, scheme: str, drive: str, max_iter: int, max_wall: float, coordinates: str
) -> dict:
    """Build and solve one case; returns the measured numbers."""
    method, degree = SCHEMES[scheme]
    ov = {
        "horizon": {"nodes": nodes},
        "transcription": {"method": method, "degree": degree},
        "solver": {"print_level": 0, "max_iter": max_iter},
    }
    if drive == "smooth":
        ov["robot"] = SMOOTH
    problem = load_problem(ROOT / "problems" / "pushing_stage.yaml").with_overrides(**ov)
    t0 = time.perf_counter()
    problem = problem.with_overrides(
        solver={"max_wall_time": max_wall}, pushing_stage={"coordinates": coordinates}
    )
    ocp = PushingStage(problem)
    t1 = time.perf_counter()
    sol = ocp.solve()
    rounds = sol.stats.get("rounds", [])
    return {
        "N": nodes,
        "scheme": scheme,
        "coords": coordinates,
        "rounds": "+".join(str(r["iterations"]) for r in rounds) or "-",
        "build": t1 - t0,
        "solve": sol.solve_time,
        "iter": sol.iterations,
        "J": sol.objective,
        "viol": sol.max_constraint_violation,
        "status": sol.status,
    }


def main() -> None:
    """Print the benchmark table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, nargs="+", default=[25, 50, 100, 200, 400])
    ap.add_argument("--methods", nargs="+", default=["radau"], choices=sorted(SCHEMES))
    ap.add_argument("--drive", choices=["full", "smooth"], default="full")
    ap.add_argument("--coordinates", nargs="+", default=["minimal"], choices=["minimal", "full"])
    ap.add_argument("--max-iter", type=int, default=1000)
    ap.add_argument("--max-wall", type=float, default=900.0)
    args = ap.parse_args()
    head = (
        f"{'N':>5} {'scheme':<16} {'coords':<8} {'build s':>8} {'solve s':>9} {'iter':>5} "
        f"{'rounds':<14} {'J':>11} {'viol':>9}  status"
    )
    print(head)
    print("-" * len(head))
    for coords in args.coordinates:
        for scheme in args.methods:
            for n in args.nodes:
                r = run_case(n, scheme, args.drive, args.max_iter, args.max_wall, coords)
                print(
                    f"{r['N']:>5} {r['scheme']:<16} {r['coords']:<8} {r['build']:>8.2f} "
                    f"{r['solve']:>9.2f} {r['iter']:>5} {r['rounds']:<14} {r['J']:>11.5g} "
                    f"{r['viol']:>9.1e}  {r['status']}",
                    flush=True,
                )


if __name__ == "__main__":
    main()

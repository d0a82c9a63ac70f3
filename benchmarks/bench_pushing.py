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
    python benchmarks/bench_pushing.py --friction smooth coulomb --compile on off --repeat 2

``--problem``: the problem file (default: this checkout's problems/pushing_stage.yaml; give
the old checkout's file to compare old code on its own problem; a file's ``transcription.mesh``
is used at its own N, other N are uniform); ``--replay``: also re-simulate
the optimum's voltages with the stage's replay (the code's own, as ``verify`` does) and print
the platform's landing error and largest drift (mm) and the replay's time;
``--friction``: the friction law (``strategy.friction``; default: the problem file's);
``--compile``: the per-point functions compiled (``solver.compile``; default: the problem
file's, i.e. on where the code has the option); ``--repeat``: solves per case (the iterations
and objective of every repeat are printed: the same problem must give the same numbers).
Old code (before a field existed) runs with the default only: compare old and new in one run
with ``PYTHONPATH`` pointing at each checkout.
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
    nodes: int,
    scheme: str,
    drive: str,
    max_iter: int,
    max_wall: float,
    coordinates: str,
    friction: str | None = None,
    compile_: str | None = None,
    problem_file: Path | None = None,
    replay: bool = False,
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
    problem = load_problem(problem_file or ROOT / "problems" / "pushing_stage.yaml")
    if nodes != problem.horizon.nodes and getattr(problem.transcription, "mesh", None):
        ov["transcription"]["mesh"] = None  # the file's mesh is for its own N: uniform
    problem = problem.with_overrides(**ov)
    t0 = time.perf_counter()
    solver: dict = {"max_wall_time": max_wall}
    if compile_ is not None:
        solver["compile"] = compile_ == "on"
    extra = {"strategy": {"friction": friction}} if friction else {}
    problem = problem.with_overrides(
        solver=solver, pushing_stage={"coordinates": coordinates}, **extra
    )
    ocp = PushingStage(problem)
    t1 = time.perf_counter()
    sol = ocp.solve()
    rounds = sol.stats.get("rounds", [])
    land = drift = sim = float("nan")
    if replay and sol.success:
        from kamambare_ocp.replay.pushing import simulate_pushing

        t2 = time.perf_counter()
        rep = simulate_pushing(problem, ocp.robot, ocp.columns(sol), defects=False, stability=False)
        sim = time.perf_counter() - t2
        land, drift = 1e3 * rep["landing_error"], 1e3 * rep["max_platform_drift"]
    return {
        "N": nodes,
        "scheme": scheme,
        "coords": coordinates,
        "friction": sol.stats.get("friction", "smooth"),
        "compiled": getattr(ocp.nlp, "compiled", False),
        "rounds": "+".join(str(r["iterations"]) for r in rounds) or "-",
        "build": t1 - t0,
        "solve": sol.solve_time,
        "iter": sol.iterations,
        "J": sol.objective,
        "viol": sol.max_constraint_violation,
        "status": sol.status,
        "land": land,
        "drift": drift,
        "sim": sim,
    }


def main() -> None:
    """Print the benchmark table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, nargs="+", default=[25, 50, 100, 200, 400])
    ap.add_argument("--methods", nargs="+", default=["radau"], choices=sorted(SCHEMES))
    ap.add_argument("--drive", choices=["full", "smooth"], default="full")
    ap.add_argument("--coordinates", nargs="+", default=["minimal"], choices=["minimal", "full"])
    ap.add_argument("--friction", nargs="+", default=[None], choices=["smooth", "coulomb"])
    ap.add_argument("--compile", nargs="+", default=[None], choices=["on", "off"])
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--problem", type=Path, default=None)
    ap.add_argument("--replay", action="store_true")
    ap.add_argument("--max-iter", type=int, default=1000)
    ap.add_argument("--max-wall", type=float, default=900.0)
    args = ap.parse_args()
    head = (
        f"{'N':>5} {'scheme':<8} {'coords':<8} {'friction':<8} {'cc':<3} {'build s':>8} "
        f"{'solve s':>9} {'iter':>5} {'rounds':<26} {'J':>11} {'viol':>9} {'land mm':>8} "
        f"{'drift mm':>8} {'sim s':>6}  status"
    )
    print(head)
    print("-" * len(head))
    for coords in args.coordinates:
        for fr in args.friction:
            for cc in args.compile:
                for scheme in args.methods:
                    for n in args.nodes:
                        for _ in range(args.repeat):
                            r = run_case(
                                n,
                                scheme,
                                args.drive,
                                args.max_iter,
                                args.max_wall,
                                coords,
                                fr,
                                cc,
                                args.problem,
                                args.replay,
                            )
                            print(
                                f"{r['N']:>5} {r['scheme']:<8} {r['coords']:<8} "
                                f"{r['friction']:<8} {'y' if r['compiled'] else 'n':<3} "
                                f"{r['build']:>8.2f} {r['solve']:>9.2f} {r['iter']:>5} "
                                f"{r['rounds']:<26} {r['J']:>11.6g} {r['viol']:>9.1e} "
                                f"{r['land']:>8.3f} {r['drift']:>8.3f} {r['sim']:>6.1f}  "
                                f"{r['status']}",
                                flush=True,
                            )


if __name__ == "__main__":
    main()

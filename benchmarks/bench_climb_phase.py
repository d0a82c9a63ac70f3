"""One phase of the shipped climb re-solved alone: does its open-loop replay pass ``verify``?

Takes a phase of results/climb_wall at the joint optimum's duration (``climb_summary.json``)
with its planned end poses (problems/climb_wall.yaml through the gait planner), solves it on
its own stage with the chosen mesh and friction law, re-simulates it (the replay of
``verify``) and prints one row per configuration:

* ``N``, ``mesh``: intervals and their spacing (``uniform``, or ``graded``: geometric from
  ``--h0`` s at both ends by ``--ratio`` up to the uniform width of the rest,
  :func:`kamambare_ocp.climb_polish.graded_mesh`);
* ``friction``: ``smooth`` (the climb's, sign width of the robot file) or ``coulomb`` (the
  stand-alone stages' default: friction modes, screening); ``refine``: the stage's default
  mesh refinement (the swing's; ``off`` otherwise);
* ``status``, ``iter``, ``solve s``, ``J``: the solve; ``defect``: largest one-step defect
  of the replay (rad, pushes only); ``drift``: largest joint drift (rad) and position drift
  (mm: platform or gripper); ``land``: landing error (mm); ``zmin``: lowest re-simulated
  gripper (mm, swings); ``grow``, ``amp``: largest growth rate (1/s) and amplification of the
  open-loop chain (pushes); ``verify``: the replay's failures at verify's tolerances.

Usage::

    python benchmarks/bench_climb_phase.py --phase c2_push_b --nodes 60
    python benchmarks/bench_climb_phase.py --phase c2_push_b --nodes 60 --mesh graded
    python benchmarks/bench_climb_phase.py --phase c2_swing --nodes 100 --friction coulomb
    python benchmarks/bench_climb_phase.py --phase c2_push_b --nodes 100 --mesh graded \
        --save /tmp/phase        # then: kamambare-ocp execute /tmp/phase/c2_push_b
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from kamambare_ocp.climb_nlp import problems_with_durations
from kamambare_ocp.climb_polish import graded_mesh
from kamambare_ocp.climb_spec import load_climb
from kamambare_ocp.gait import plan_climb, sequential_phases
from kamambare_ocp.replay import replay
from kamambare_ocp.results import save_result, solve_problem
from kamambare_ocp.spec import Problem
from kamambare_ocp.verification import Tolerances, failures

ROOT = Path(__file__).resolve().parents[1]


def phase_problem(args: argparse.Namespace) -> Problem:
    """The phase's problem at the shipped joint optimum's duration, as configured."""
    plan = plan_climb(load_climb(ROOT / "problems" / "climb_wall.yaml"))
    shipped = json.loads((ROOT / "results" / "climb_wall" / "climb_summary.json").read_text())
    prs = problems_with_durations(sequential_phases(plan), shipped["durations_s"])
    pr = next(p for p in prs if p.name == args.phase)
    tr: dict = {"mesh_tolerance": None if args.refine else "off"}
    if args.mesh == "graded":
        tr["mesh"] = graded_mesh(args.nodes, pr.horizon.duration, args.h0, args.ratio)
    strategy: dict = {}
    if args.friction == "coulomb":
        strategy = {"friction": None, "screening": True}
    return pr.with_overrides(horizon={"nodes": args.nodes}, transcription=tr, strategy=strategy)


def _mm(v: float | None) -> str:
    return "-" if v is None else f"{1e3 * v:.3g}"


def _g(v: float | None) -> str:
    return "-" if v is None else f"{v:.3g}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--phase", required=True, help="e.g. c2_push_b, c2_swing, c1_lift")
    ap.add_argument("--nodes", type=int, default=60)
    ap.add_argument("--mesh", choices=("uniform", "graded"), default="uniform")
    ap.add_argument("--h0", type=float, default=0.005, help="s, first interval (graded)")
    ap.add_argument("--ratio", type=float, default=1.5, help="growth of the graded intervals")
    ap.add_argument("--friction", choices=("smooth", "coulomb"), default="smooth")
    ap.add_argument("--refine", action="store_true", help="the stage's default refinement")
    ap.add_argument("--save", help="also save the result under this directory (for execute)")
    args = ap.parse_args()
    pr = phase_problem(args)
    t0 = time.perf_counter()
    res = solve_problem(pr, verify=False)
    wall = time.perf_counter() - t0
    s = res.summary
    sim = {}
    if res.success:
        out = replay(res.problem, res.problem.resolved_robot(), res.columns)
        sim = {k: v for k, v in out.items() if not isinstance(v, np.ndarray)}
    fails = failures({"resimulation": sim, "checksum": {"match": True}}, Tolerances())
    if args.save and res.success:
        save_result(res, args.save, force=True)
    drift_m = sim.get("max_platform_drift", sim.get("max_tip_drift"))
    print(
        "| phase | T s | N | mesh | friction | refine | status | iter | solve s | J | defect "
        "| drift rad | drift mm | land mm | zmin mm | grow | amp | verify |"
    )
    print("|" + "---|" * 18)
    print(
        f"| {pr.name} | {pr.horizon.duration:.4g} | {res.solution.grid.intervals} | {args.mesh} "
        f"| {args.friction} | {'on' if args.refine else 'off'} | {s['status']} "
        f"| {s['iterations']} | {wall:.0f} | {s['objective']:.4g} "
        f"| {_g(sim.get('max_defect_joint'))} | {_g(sim.get('max_joint_drift'))} "
        f"| {_mm(drift_m)} | {_mm(sim.get('landing_error'))} | {_mm(sim.get('min_tip_height'))} "
        f"| {_g(sim.get('max_growth_rate'))} | {_g(sim.get('max_amplification'))} "
        f"| {'; '.join(fails) or 'passes'} |"
    )


if __name__ == "__main__":
    main()

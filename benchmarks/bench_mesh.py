"""Benchmark of the error-controlled mesh refinement on the paper's swing (leg_on_air.yaml).

Rows:

* ``uniform N``: the problem solved on N equal intervals;
* ``refined <measure> tol``: :func:`kamambare_ocp.mesh.refine_solve` from the problem's uniform
  N = 100 mesh with that tolerance on the per-interval estimate (``ode``: its ODE part, the
  local state error; ``all``: ODE and algebraic parts), at most ``--max-intervals``.

Columns: intervals, total solve time (s, every round), Ipopt iterations (every round), the
copper loss (J) and its difference from the reference (the uniform solve on 4 x 100 = 400
intervals, in %), the largest collocation error estimate (both parts and ODE part only), and
the replay: the saved voltages re-simulated by CVODES (``replay.swing.simulate_swing``), the
gripper's landing error at t_f (m, the largest over the swinging legs) and the largest tip
drift over the swing (m).

Usage::

    python benchmarks/bench_mesh.py
    python benchmarks/bench_mesh.py --tols 1e-2 1e-3 --measures ode --max-intervals 400
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from kamambare_ocp.kinematics import LegKinematics
from kamambare_ocp.mesh import refine_solve, uniform_mesh
from kamambare_ocp.replay.swing import simulate_swing
from kamambare_ocp.spec import load_problem
from kamambare_ocp.stages import make_stage
from kamambare_ocp.stance import PlanarPose
from kamambare_ocp.transcription import collocation_errors

ROOT = Path(__file__).resolve().parents[1]


def _on_mesh(base):
    def build(mesh: np.ndarray):
        fr = [float(v) for v in mesh]
        return make_stage(
            base.with_overrides(horizon={"nodes": len(mesh) - 1}, transcription={"mesh": fr})
        )

    return build


def replay_errors(ocp, sol) -> tuple[float, float]:
    """(landing error at t_f, largest tip drift) of the replayed voltages, m."""
    problem = ocp.problem
    cols = ocp.columns(sol)
    sim = simulate_swing(problem, ocp.robot, cols)
    spec = problem.leg_on_air
    pose = PlanarPose(np.array(spec.platform.position), np.radians(spec.platform.yaw_deg))
    R = pose.matrix()[:3, :3]
    land = 0.0
    for k, sw in enumerate(spec.swing):
        fk = LegKinematics(ocp.robot, sw.leg).fk_air
        q_sim = sim["q_sim"][4 * k : 4 * k + 4, -1]
        names = [f"leg{sw.leg}_theta{j}" for j in range(1, 5)]
        q_end = np.array([cols[n][-1] for n in names])
        d = R @ (np.array(fk(q_sim)[1]).ravel() - np.array(fk(q_end)[1]).ravel())
        land = max(land, float(np.linalg.norm(d)))
    return land, float(sim["max_tip_drift"])


def row(name: str, ocp, sol, seconds: float, iters: int, ref: float | None) -> dict:
    ce = collocation_errors(ocp.dae, sol)
    cu = ocp.energies(sol)["copper"]
    land, drift = replay_errors(ocp, sol)
    return {
        "case": name,
        "N": sol.grid.intervals,
        "time": seconds,
        "iter": iters,
        "copper": cu,
        "dcopper": None if ref is None else 100 * (cu - ref) / ref,
        "err": ce.max,
        "err_ode": float(ce.ode_per_interval.max()),
        "land": land,
        "drift": drift,
        "status": sol.status,
    }


def show(r: dict) -> None:
    dc = "" if r["dcopper"] is None else f"{r['dcopper']:+8.3f}"
    print(
        f"{r['case']:22s} {r['N']:5d} {r['time']:8.1f} {r['iter']:6d} {r['copper']:10.6f} "
        f"{dc:>8s} {r['err']:9.2e} {r['err_ode']:9.2e} {1e3 * r['land']:9.3f} "
        f"{1e3 * r['drift']:9.3f}  {r['status']}",
        flush=True,
    )


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tols", type=float, nargs="+", default=[1e-2, 1e-3])
    ap.add_argument("--measures", nargs="+", default=["ode"], choices=["ode", "all"])
    ap.add_argument("--max-intervals", type=int, default=400)
    ap.add_argument("--max-rounds", type=int, default=6)
    ap.add_argument("--uniform", type=int, nargs="*", default=[100])
    ap.add_argument(
        "--reference-copper", type=float, help="J, skip the N = 400 solve (from an earlier run)"
    )
    args = ap.parse_args(argv)
    base = load_problem(ROOT / "problems" / "leg_on_air.yaml").with_overrides(
        solver={"print_level": 0}
    )
    print(
        f"{'case':22s} {'N':>5s} {'solve s':>8s} {'iter':>6s} {'copper J':>10s} {'d %':>8s} "
        f"{'est all':>9s} {'est ode':>9s} {'land mm':>9s} {'drift mm':>9s}  status"
    )
    if args.reference_copper is None:
        t0 = time.perf_counter()
        ref_ocp = _on_mesh(base)(uniform_mesh(400))
        ref_sol = ref_ocp.solve(ref_ocp.initial_guess())
        ref_row = row("uniform 400 (ref)", ref_ocp, ref_sol, time.perf_counter() - t0, 0, None)
        ref_row["iter"] = ref_sol.iterations
        ref = ref_row["copper"]
        show(ref_row)
    else:
        ref = args.reference_copper
    for N in args.uniform:
        t0 = time.perf_counter()
        ocp = _on_mesh(base)(uniform_mesh(N))
        sol = ocp.solve(ocp.initial_guess())
        r = row(f"uniform {N}", ocp, sol, time.perf_counter() - t0, sol.iterations, ref)
        show(r)
    for measure in args.measures:
        for tol in args.tols:
            t0 = time.perf_counter()
            res = refine_solve(
                _on_mesh(base),
                uniform_mesh(100),
                tol,
                measure=measure,
                max_intervals=args.max_intervals,
                max_rounds=args.max_rounds,
            )
            secs = time.perf_counter() - t0
            iters = sum(x.iterations for x in res.rounds)
            r = row(f"refined {measure} {tol:g}", res.nlp, res.solution, secs, iters, ref)
            show(r)
            rounds = ", ".join(f"N={x.intervals}: {x.error:.1e}" for x in res.rounds)
            print(f"    rounds ({res.reason}): {rounds}", flush=True)


if __name__ == "__main__":
    main()

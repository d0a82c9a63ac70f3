"""The swing's mesh refinement, old vs new in one run, and what its replay lands on.

``kamambare-ocp solve``'s path for the paper's swing (``problems/leg_on_air.yaml``): the
problem's uniform N = 100 solve, then :func:`kamambare_ocp.mesh.refine_solve` at the stage's
tolerance (:func:`kamambare_ocp.results.solve_problem`).  Variants:

* ``old``: main at e6baf6b: a refined mesh's points take the carried friction mode even
  where the interpolated rate runs against it (``refine_solve(stop_overshoot=False)``), and
  only the first point is always stuck (``SwingStage.rest_points = (0,)``), and a point that
  the active set sticks starts from its moving mode's friction sign
  (``SwingStage.sign_from_run = False``), MUMPS's workspace at Ipopt's default
  (``mumps_mem_percent`` 1000);
* ``new``: the defaults: a point whose carried mode moves against its interpolated rate (a
  stop that the interpolating polynomial overshoots) starts stuck, and so does the last
  point (at rest); a point that the active set sticks beside a stuck run starts from the
  run's friction sign; MUMPS's workspace at twice its estimate (``mumps_mem_percent`` 100);
* ``new, friction_use 0.95`` (``--margin``): the same with ``margins.friction_use: 0.95``, to
  separate what the replay's landing owes to joints held at the edge of the stiction cone.

Columns: rounds, intervals of the kept mesh, Ipopt iterations (all rounds), the first
build's and the refinement rounds' build seconds, the Ipopt solves' seconds (all rounds, what
the issue's 0.4 s target counts), wall and CPU seconds
(``time.process_time``) of build, solve and refinement, copper loss (J) and its difference
from its reference (%), the refinement's estimate, and the replay
(:func:`kamambare_ocp.replay.swing.simulate_swing`, the saved voltages through CVODES): the
landing error and the lowest gripper height (mm; negative: inside the surface; ``verify``
allows 0.01 mm), with the replay's stiction smoothing ``SIM_SIGN_WIDTH`` (1e-6 rad/s) and
with 1e-8 rad/s.  The reference of a run: its mesh with every interval cut into 4, solved
warm-started from its solution (its friction modes carried), the same local optimum.

Usage::

    python benchmarks/bench_swing_refine.py            # old, new, reference (~1 min idle)
    python benchmarks/bench_swing_refine.py --skip old --margin
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ["KAMAMBARE_OCP_REFINE"] = "1"

import numpy as np

import kamambare_ocp.mesh as mesh
import kamambare_ocp.replay.swing as replay
import kamambare_ocp.stages.swing as swing
from kamambare_ocp.results import _refine_mesh, build_checked, mesh_tolerance
from kamambare_ocp.spec import load_problem
from kamambare_ocp.stages import make_stage

ROOT = Path(__file__).resolve().parents[1]


def landing(ocp, sol, width: float) -> tuple[float, float]:
    """(landing error, lowest tip height) of the replay with the stiction smoothing ``width``."""
    saved = replay.SIM_SIGN_WIDTH
    replay.SIM_SIGN_WIDTH = width
    try:
        sim = replay.simulate_swing(ocp.problem, ocp.robot, ocp.columns(sol))
    finally:
        replay.SIM_SIGN_WIDTH = saved
    return float(sim["landing_error"]), float(sim["min_tip_height"])


def on_mesh(problem, boundaries):
    fr = [float(v) for v in boundaries]
    return make_stage(
        problem.with_overrides(horizon={"nodes": len(fr) - 1}, transcription={"mesh": fr})
    )


def solve_default(problem, old: bool) -> dict:
    """The solve's path (:func:`build_checked`, the first solve, the refinement of
    ``solve_problem``) with the loop of main before (``old``) or the defaults; the kept stage
    OCP and its solution, wall and CPU seconds, the first build's seconds."""
    S = swing.SwingStage
    saved = (S.rest_points, S.sign_from_run, mesh.refine_solve.__kwdefaults__["stop_overshoot"])
    mumps = dict(swing.MUMPS_OPTIONS)
    if old:
        S.rest_points, S.sign_from_run = (0,), False
        mesh.refine_solve.__kwdefaults__["stop_overshoot"] = False
        swing.MUMPS_OPTIONS.pop("mumps_mem_percent", None)
    try:
        c0, t0 = time.process_time(), time.perf_counter()
        ocp, build = build_checked(problem)
        sol = ocp.solve(ocp.initial_guess())
        ocp, sol, mr = _refine_mesh(
            problem, ocp, sol, lambda _m: None, mesh_tolerance(problem, ocp)
        )
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    finally:
        S.rest_points, S.sign_from_run = saved[:2]
        mesh.refine_solve.__kwdefaults__["stop_overshoot"] = saved[2]
        swing.MUMPS_OPTIONS.clear()
        swing.MUMPS_OPTIONS.update(mumps)
    return {"mr": mr, "ocp": ocp, "sol": sol, "wall": wall, "cpu": cpu, "build": build}


def reference(problem, new: dict) -> tuple[float, int, float]:
    """Copper (J), iterations and wall s of the 4x-refined mesh of a run, warm from it (its
    solution interpolated, its friction modes carried)."""
    src, sol = new["ocp"], new["sol"]
    b = np.asarray(new["mr"]["final_mesh"])
    pieces = [b[:-1] + (b[1:] - b[:-1]) * k / 4 for k in range(4)]
    fine = on_mesh(problem, np.r_[np.ravel(np.column_stack(pieces)), 1.0])
    guess = mesh.interpolate_solution(sol, src.grid, fine.grid)
    modes = src.point_modes(sol)
    if modes is not None:
        fine.set_start_modes(mesh.transfer_modes(modes, src.grid, fine.grid, True))
    t0 = time.perf_counter()
    ref = fine.solve(guess, options=mesh.RESOLVE_OPTIONS)
    assert ref.success, ref.status
    return fine.energies(ref)["copper"], ref.iterations, time.perf_counter() - t0


def show(name: str, r: dict, ref: float | None) -> None:
    cu = r["ocp"].energies(r["sol"])["copper"]
    d = "" if ref is None else f"{100 * (cu - ref) / ref:+8.3f}"
    l6, z6 = landing(r["ocp"], r["sol"], 1e-6)
    l8, z8 = landing(r["ocp"], r["sol"], 1e-8)
    mr = r["mr"]
    print(
        f"{name:24s} {len(mr['rounds']):6d} {r['sol'].grid.intervals:4d} {mr['iterations']:5d} "
        f"{r['build']:7.2f} {sum(x['build_time_s'] for x in mr['rounds'][1:]):7.2f} "
        f"{mr['solve_time_s']:7.2f} {r['wall']:7.2f} {r['cpu']:7.2f} "
        f"{cu:9.5f} {d:>8s} {mr['error']:8.1e} "
        f"{1e3 * l6:7.3f} {1e3 * z6:8.3f} {1e3 * l8:7.3f} {1e3 * z8:8.3f}",
        flush=True,
    )
    print("    rounds (N: iterations): " + ", ".join(
        f"{x['intervals']}: {x['iterations']}" for x in mr["rounds"]), flush=True)  # fmt: skip


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--skip", nargs="*", default=[], choices=["old", "reference"])
    ap.add_argument("--margin", action="store_true", help="also friction_use 0.95")
    args = ap.parse_args(argv)
    base = load_problem(ROOT / "problems" / "leg_on_air.yaml").with_overrides(
        solver={"print_level": 0}
    )
    runs = {}
    if "old" not in args.skip:
        runs["old (main e6baf6b)"] = solve_default(base, True)
    runs["new (default)"] = solve_default(base, False)
    if args.margin:
        p95 = base.with_overrides(margins={"friction_use": 0.95})
        runs["new, friction_use 0.95"] = solve_default(p95, False)
    refs = {}
    if "reference" not in args.skip:
        for name, r in runs.items():
            cu, it, wall = reference(base, r)
            refs[name] = cu
            print(f"reference of {name}: 4x its mesh, warm: copper {cu:.6f} J, {it} iterations, "
                  f"{wall:.1f} s")  # fmt: skip
    print(
        f"{'case':24s} {'rounds':>6s} {'N':>4s} {'iter':>5s} {'build1':>7s} {'builds':>7s} "
        f"{'solve s':>7s} {'wall s':>7s} {'cpu s':>7s} "
        f"{'copper J':>9s} {'d %':>8s} {'estimate':>8s} {'land':>7s} {'min z':>8s} "
        f"{'land w8':>7s} {'min z w8':>8s}   (mm)"
    )
    for name, r in runs.items():
        show(name, r, refs.get(name))


if __name__ == "__main__":
    main()

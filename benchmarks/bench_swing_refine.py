"""The swing's mesh refinement, old vs new in one run, and what its replay lands on.

``kamambare-ocp solve``'s path for the paper's swing (``problems/leg_on_air.yaml``): the
problem's uniform N = 100 solve, then :func:`kamambare_ocp.mesh.refine_solve` at the stage's
tolerance (:func:`kamambare_ocp.results.solve_problem`).  Variants:

* ``old``: main before this work: new points of a refined mesh take the nearest source
  point's friction mode (``prefer_moving=False``), MUMPS's automatic ordering;
* ``new``: the defaults, ``prefer_moving=True`` (new points beside a standing/moving switch
  move) and the swing's ``MUMPS_OPTIONS`` (``SwingStage.fast_ordering``);
* ``new, friction_use 0.95`` (``--margin``): the same with ``margins.friction_use: 0.95``, to
  separate what the replay's landing owes to joints held at the edge of the stiction cone.

Columns: rounds, intervals of the kept mesh, Ipopt iterations (all rounds), wall and CPU
seconds (``time.process_time``) of the solve and refinement, copper loss (J) and its
difference from the reference (%), the refinement's estimate, and the replay
(:func:`kamambare_ocp.replay.swing.simulate_swing`, the saved voltages through CVODES): the
landing error and the lowest gripper height (mm; negative: inside the surface; ``verify``
allows 0.01 mm), with the replay's stiction smoothing ``SIM_SIGN_WIDTH`` (1e-6 rad/s) and
with 1e-8 rad/s.  The reference: the new mesh with every interval cut into 4, solved
warm-started from the new solution (its friction modes carried), the same local optimum.

Usage::

    python benchmarks/bench_swing_refine.py            # old, new, reference (~5 min loaded)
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
NEW_OPTIONS = dict(swing.MUMPS_OPTIONS)
OLD_OPTIONS: dict = {}  # MUMPS's automatic ordering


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


def solve_default(problem, prefer_moving: bool, options: dict) -> dict:
    """The solve's path (:func:`build_checked`, the first solve, the refinement of
    ``solve_problem``) with the loop variant; the kept stage OCP and its solution."""
    swing.MUMPS_OPTIONS, swing.SwingStage.fast_ordering = options, True
    mesh.refine_solve.__kwdefaults__["prefer_moving"] = prefer_moving
    try:
        c0, t0 = time.process_time(), time.perf_counter()
        ocp, _ = build_checked(problem)
        sol = ocp.solve(ocp.initial_guess())
        ocp, sol, mr = _refine_mesh(
            problem, ocp, sol, lambda _m: None, mesh_tolerance(problem, ocp)
        )
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    finally:
        mesh.refine_solve.__kwdefaults__["prefer_moving"] = True
        swing.MUMPS_OPTIONS, swing.SwingStage.fast_ordering = dict(NEW_OPTIONS), True
    return {"mr": mr, "ocp": ocp, "sol": sol, "wall": wall, "cpu": cpu}


def reference(problem, new: dict) -> tuple[float, int, float]:
    """Copper (J), iterations and wall s of the 4x-refined mesh (the new ordering), warm from
    ``new`` (its solution interpolated, its friction modes carried)."""
    src, sol = new["ocp"], new["sol"]
    b = np.asarray(new["mr"]["final_mesh"])
    pieces = [b[:-1] + (b[1:] - b[:-1]) * k / 4 for k in range(4)]
    swing.MUMPS_OPTIONS, swing.SwingStage.fast_ordering = dict(NEW_OPTIONS), True
    try:
        fine = on_mesh(problem, np.r_[np.ravel(np.column_stack(pieces)), 1.0])
        guess = mesh.interpolate_solution(sol, src.grid, fine.grid)
        modes = src.point_modes(sol)
        if modes is not None:
            fine.set_start_modes(mesh.transfer_modes(modes, src.grid, fine.grid, True))
        t0 = time.perf_counter()
        ref = fine.solve(guess, options=mesh.RESOLVE_OPTIONS)
    finally:
        swing.SwingStage.fast_ordering = True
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
        f"{r['wall']:7.1f} {r['cpu']:7.1f} {cu:9.5f} {d:>8s} {mr['error']:8.1e} "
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
    runs = {"new (default)": solve_default(base, True, NEW_OPTIONS)}
    if "old" not in args.skip:
        runs["old (main before)"] = solve_default(base, False, OLD_OPTIONS)
    if args.margin:
        p95 = base.with_overrides(margins={"friction_use": 0.95})
        runs["new, friction_use 0.95"] = solve_default(p95, True, NEW_OPTIONS)
    ref = None
    if "reference" not in args.skip:
        cu, it, wall = reference(base, runs["new (default)"])
        ref = cu
        print(f"reference: 4x the new mesh, warm: copper {cu:.6f} J, {it} iterations, {wall:.1f} s")
    print(
        f"{'case':24s} {'rounds':>6s} {'N':>4s} {'iter':>5s} {'wall s':>7s} {'cpu s':>7s} "
        f"{'copper J':>9s} {'d %':>8s} {'estimate':>8s} {'land':>7s} {'min z':>8s} "
        f"{'land w8':>7s} {'min z w8':>8s}   (mm)"
    )
    for name, r in runs.items():
        show(name, r, ref)


if __name__ == "__main__":
    main()

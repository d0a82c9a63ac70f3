"""Benchmark of the error-controlled mesh refinement on the paper's swing (leg_on_air.yaml).

Sections (one run, one machine, so the rows compare):

1. ``old vs new``: the paper's uniform N = 100 solve against the refined default (the problem
   file's ``transcription.mesh_tolerance`` and ``mesh_error``, from its N = 100 mesh, as
   ``kamambare-ocp solve`` runs it: :func:`kamambare_ocp.results.solve_problem`), and a
   reference: the refined final mesh with every interval cut into 4 equal pieces.  Columns:
   intervals, build time (s, every round), solve time (s, every round), Ipopt iterations
   (every round), the copper loss (J) and its difference from the 4x reference (%), the
   estimate of the refinement's measure, the replay's landing error and largest gripper
   drift (mm; the saved voltages re-simulated by CVODES, ``replay.swing.simulate_swing``).
2. ``rounds``: every refinement round (intervals, iterations, estimate) and, interval by
   interval, the observed order of the estimate: for every interval split in the next round,
   ``log(e_child / e_parent) / log(h_child / h_parent)`` (median and quartiles over the split
   intervals; the estimate of a smooth solution falls like ``h^p``, p = 3 for Radau-3).
3. ``variants``: switch-aware cuts (``switch_aware=True``) and the measure ``ode`` (with the
   stiff current rows) against the default, same tolerance and bounds.
4. ``scaling``: uniform meshes up to 400 intervals: iterations, solve time, ms per iteration.
5. ``repeatability``: the refined default solved twice: iterations and objective.

Usage::

    python benchmarks/bench_mesh.py                  # everything (~15 min on an idle machine)
    python benchmarks/bench_mesh.py --skip variants scaling
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from kamambare_ocp.mesh import interval_errors, refine_solve, uniform_mesh
from kamambare_ocp.replay.swing import simulate_swing
from kamambare_ocp.results import build_checked, solve_problem
from kamambare_ocp.spec import load_problem
from kamambare_ocp.stages import make_stage
from kamambare_ocp.transcription import collocation_errors

ROOT = Path(__file__).resolve().parents[1]
HEAD = (
    f"{'case':26s} {'N':>5s} {'build s':>8s} {'solve s':>8s} {'iter':>6s} {'copper J':>10s} "
    f"{'d %':>8s} {'estimate':>9s} {'land mm':>8s} {'drift mm':>9s}  status"
)


def on_mesh(base):
    """A stage builder on a mesh of boundary fractions (for :func:`refine_solve`)."""

    def build(mesh: np.ndarray):
        fr = [float(v) for v in mesh]
        return make_stage(
            base.with_overrides(horizon={"nodes": len(mesh) - 1}, transcription={"mesh": fr})
        )

    return build


def replay(ocp, sol) -> tuple[float, float]:
    """(landing error at t_f, largest gripper drift) of the replayed voltages, m."""
    sim = simulate_swing(ocp.problem, ocp.robot, ocp.columns(sol))
    return float(sim["landing_error"]), float(sim["max_tip_drift"])


def row(name, ocp, sol, build, solve, iters, ref, max_intervals=400) -> dict:
    ce = collocation_errors(ocp.dae, sol)
    est = interval_errors("slow", ce, ocp.dae, ocp.grid.duration / max_intervals)
    land, drift = replay(ocp, sol)
    cu = ocp.energies(sol)["copper"]
    return {
        "case": name,
        "N": sol.grid.intervals,
        "build": build,
        "solve": solve,
        "iter": iters,
        "copper": cu,
        "dcopper": None if ref is None else 100 * (cu - ref) / ref,
        "err": float(est.max()),
        "land": land,
        "drift": drift,
        "status": sol.status,
    }


def show(r: dict) -> None:
    dc = "" if r["dcopper"] is None else f"{r['dcopper']:+8.3f}"
    print(
        f"{r['case']:26s} {r['N']:5d} {r['build']:8.2f} {r['solve']:8.2f} {r['iter']:6d} "
        f"{r['copper']:10.6f} {dc:>8s} {r['err']:9.2e} {1e3 * r['land']:8.3f} "
        f"{1e3 * r['drift']:9.3f}  {r['status']}",
        flush=True,
    )


def uniform(base, N: int):
    t0 = time.perf_counter()
    ocp = on_mesh(base)(uniform_mesh(N))
    build = time.perf_counter() - t0
    sol = ocp.solve(ocp.initial_guess())
    return ocp, sol, build


def refined_default(base):
    """The CLI's solve of the problem (refinement as the problem file sets it)."""
    built = build_checked(base)
    res = solve_problem(base, verify=False, built=built)
    mr = res.summary["mesh_refinement"]
    build = sum(r["build_time_s"] for r in mr["rounds"])
    return res, mr, build


def four_times(mesh: np.ndarray) -> np.ndarray:
    """Every interval of ``mesh`` cut into 4 equal pieces."""
    b = np.asarray(mesh, float)
    pieces = [b[:-1] + (b[1:] - b[:-1]) * k / 4 for k in range(4)]
    return np.r_[np.ravel(np.column_stack(pieces)), 1.0]


def observed_orders(meshes, estimates, tol) -> list[str]:
    """Per round, the orders ``log(e_child/e_parent) / log(h_child/h_parent)`` over the
    intervals over ``tol`` that the next round split (median [quartiles], count)."""
    out = []
    for k in range(len(meshes) - 1):
        b0, e0, b1, e1 = meshes[k], estimates[k], meshes[k + 1], estimates[k + 1]
        h0, h1 = np.diff(b0), np.diff(b1)
        mid = 0.5 * (b1[:-1] + b1[1:])
        par = np.clip(np.searchsorted(b0, mid) - 1, 0, len(h0) - 1)
        split = (h1 < h0[par] * (1 - 1e-9)) & (e0[par] > tol) & (e1 > 0)
        if not split.any():
            out.append(f"round {k + 1} -> {k + 2}: no split interval")
            continue
        p = np.log(e1[split] / e0[par[split]]) / np.log(h1[split] / h0[par[split]])
        q1, q2, q3 = np.percentile(p, [25, 50, 75])
        worst = float(np.max(e1[split] / e0[par[split]]))
        out.append(
            f"round {k + 1} -> {k + 2}: order {q2:.2f} [{q1:.2f}, {q3:.2f}] over "
            f"{int(split.sum())} split intervals (children of parents over tol; "
            f"largest e_child / e_parent {worst:.2g})"
        )
    return out


def section_old_new(base) -> dict:
    print("== old (uniform N = 100) vs new (refined default)")
    print(HEAD)
    ocp, sol, build = uniform(base, 100)
    old = (ocp, sol, build)
    res, mr, rbuild = refined_default(base)
    ref_ocp = on_mesh(base)(four_times(res.solution.grid.mesh))
    t0 = time.perf_counter()
    ref_sol = ref_ocp.solve(ref_ocp.initial_guess())
    ref_solve = time.perf_counter() - t0
    ref = ref_ocp.energies(ref_sol)["copper"]
    show(row("uniform 100 (old)", *old[:2], old[2], old[1].solve_time, old[1].iterations, ref))
    new = row(
        f"refined {mr['measure']} {mr['tolerance']:g} (new)",
        _stage_of(base, res),
        res.solution,
        rbuild,
        mr["solve_time_s"],
        mr["iterations"],
        ref,
    )
    show(new)
    show(row("4x refined (reference)", ref_ocp, ref_sol, 0.0, ref_solve, ref_sol.iterations, ref))
    print(f"    refinement: {mr['reason']}")
    return {"res": res, "mr": mr}


def _stage_of(base, res):
    """The stage on the refined result's mesh (for its DAE, energies and replay)."""
    st = on_mesh(base)(np.asarray(res.summary["mesh_refinement"]["final_mesh"]))
    assert st.grid.points == res.solution.grid.points
    return st


def _tolerance(base) -> float:
    """The tolerance the problem refines to (its field, else the stage's default)."""
    tol = base.transcription.mesh_tolerance
    return float(make_stage(base).default_mesh_tolerance if tol is None else tol)


def section_rounds(base) -> None:
    tr = base.transcription
    tol = _tolerance(base)
    print(f"== rounds of the refinement ({tr.mesh_error}, tol {tol:g})")
    res = refine_solve(
        on_mesh(base),
        uniform_mesh(base.horizon.nodes),
        tol,
        max_intervals=tr.max_intervals,
        measure=tr.mesh_error,
    )
    for r in res.rounds:
        print(f"    N = {r.intervals:4d}  {r.iterations:4d} iterations  estimate {r.error:.2e}")
    for line in observed_orders(res.meshes, res.estimates, tol):
        print("    " + line)


def section_variants(base) -> None:
    tr = base.transcription
    print("== variants (same tolerance and bounds)")
    print(HEAD)
    for name, kw in (
        ("switch-aware cuts", {"switch_aware": True, "measure": tr.mesh_error}),
        ("measure ode (with currents)", {"measure": "ode"}),
    ):
        t0 = time.perf_counter()
        res = refine_solve(
            on_mesh(base),
            uniform_mesh(base.horizon.nodes),
            _tolerance(base),
            max_intervals=tr.max_intervals,
            **kw,
        )
        wall = time.perf_counter() - t0
        build = sum(r.build_time_s for r in res.rounds)
        show(row(name, res.nlp, res.solution, build, wall - build, res.iterations, None))
        rounds = ", ".join(f"N={r.intervals}: {r.error:.1e}" for r in res.rounds)
        print(f"    {res.reason}; rounds {rounds}", flush=True)


def section_scaling(base) -> None:
    print("== uniform meshes: iterations and time vs size")
    print(f"{'N':>5s} {'build s':>8s} {'solve s':>8s} {'iter':>5s} {'ms/iter':>8s}")
    for N in (25, 50, 100, 200, 400):
        ocp, sol, build = uniform(base, N)
        ms = 1e3 * sol.solve_time / max(sol.iterations, 1)
        print(
            f"{N:5d} {build:8.2f} {sol.solve_time:8.2f} {sol.iterations:5d} {ms:8.1f}", flush=True
        )


def section_repeat(base, first: dict | None) -> None:
    print("== repeatability (the refined default, twice)")
    runs = [first["res"]] if first else []
    while len(runs) < 2:
        runs.append(refined_default(base)[0])
    for k, r in enumerate(runs):
        mr = r.summary["mesh_refinement"]
        print(
            f"    run {k + 1}: {mr['iterations']} iterations, objective "
            f"{r.summary['objective']:.12g} J, {len(mr['rounds'])} rounds, "
            f"N = {r.summary['transcription']['intervals']}"
        )


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--skip",
        nargs="*",
        default=[],
        choices=["old_new", "rounds", "variants", "scaling", "repeat"],
    )
    args = ap.parse_args(argv)
    base = load_problem(ROOT / "problems" / "leg_on_air.yaml").with_overrides(
        solver={"print_level": 0}
    )
    first = None
    if "old_new" not in args.skip:
        first = section_old_new(base)
    if "rounds" not in args.skip:
        section_rounds(base)
    if "variants" not in args.skip:
        section_variants(base)
    if "scaling" not in args.skip:
        section_scaling(base)
    if "repeat" not in args.skip:
        section_repeat(base, first)


if __name__ == "__main__":
    main()

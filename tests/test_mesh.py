"""Error-controlled mesh refinement (:mod:`kamambare_ocp.mesh`).

* The rule (:func:`refine_mesh`): nothing changes where every estimate is within the
  tolerance; a bad interval is split into ``ceil((e / (safety tol))^(1/p))`` pieces (2 ...
  ``max_split``); pairs of tiny neighbours merge; the size bound rations splits, worst first.
* The loop (:func:`refine_solve`) on an OCP with a fast burst: ``x' = u - x^3``, track a tanh step
  of width 0.01 s at t = 0.5 s with weight 1e4 (time constant 0.01 s).  From 10 equal
  intervals the estimate drops below the tolerance; the final mesh is fine at the burst and
  coarse elsewhere, with fewer intervals than a uniform grid that would need for the same
  estimate, and its objective agrees with a fine uniform solve.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from kamambare_ocp.mesh import estimate_order, refine_mesh, refine_solve, uniform_mesh
from kamambare_ocp.transcription import (
    DAE,
    Boundary,
    CollocationNLP,
    Guess,
    collocation_errors,
    make_grid,
)

TOL = 1e-4


def test_rule_split_merge_and_budget() -> None:
    b = uniform_mesh(6)
    ok = np.full(6, 0.5 * TOL)
    same = refine_mesh(b, ok, TOL, 4)
    np.testing.assert_array_equal(same.mesh, b)
    e = ok.copy()
    e[2] = 16 * 0.5 * TOL  # (16)^(1/4) = 2 pieces
    e[4] = 1e6  # clipped to max_split
    upd = refine_mesh(b, e, TOL, 4, max_split=4)
    assert list(upd.pieces) == [1, 1, 2, 1, 4, 1]
    assert upd.intervals == 10
    np.testing.assert_allclose(np.diff(upd.mesh)[[2, 3]], 1 / 12)
    np.testing.assert_allclose(np.diff(upd.mesh)[5:9], 1 / 24)
    # NaN is split the most; tiny neighbours merge in pairs
    e = np.array([1e-12, 1e-12, 1e-12, np.nan, 1e-12, 1e-12])
    upd = refine_mesh(b, e, TOL, 3)
    assert list(upd.pieces) == [0, 1, 1, 4, 0, 1] and upd.merged == 2
    np.testing.assert_allclose(upd.mesh, np.r_[0, 2, 3, 3.25, 3.5, 3.75, 4, 6] / 6)
    # the bound: room for one more interval, the worst one gets it
    e = ok.copy()
    e[1], e[3] = 10 * TOL, 100 * TOL
    upd = refine_mesh(b, e, TOL, 3, max_intervals=7)
    assert list(upd.pieces) == [1, 1, 1, 2, 1, 1]
    with pytest.raises(ValueError):
        refine_mesh(b, ok[:-1], TOL, 3)
    assert estimate_order("radau", 3) == 3 and estimate_order("trapezoidal", 1) == 2


def _burst_dae() -> DAE:
    x, z, u, s = ca.SX.sym("x", 1), ca.SX.sym("z", 0), ca.SX.sym("u", 1), ca.SX.sym("s")
    a = [x, z, u, s]
    r = ca.tanh((s - 0.5) / 0.01)
    e = np.array([])
    return DAE(
        ("x",),
        (),
        ("u",),
        ca.Function("ode", a, [u - x**3]),
        ca.Function("alg", a, [ca.SX(0, 1)]),
        ca.Function("path", a, [ca.SX(0, 1)]),
        ca.Function("cost", a, [1e4 * (x[0] - r) ** 2 + u[0] ** 2]),
        np.ones(1),
        np.array([-np.inf]),
        np.array([np.inf]),
        e,
        e,
        np.array([-np.inf]),
        np.array([np.inf]),
        e,
        e,
        np.ones(1),
        e,
        np.array([100.0]),
        np.ones(1),
        e,
        e,
    )


class _BurstOCP:
    """The burst OCP on a mesh: ``grid``, ``dae`` and ``solve(guess)`` (what refine_solve
    needs)."""

    def __init__(self, mesh: np.ndarray) -> None:
        self.dae = _burst_dae()
        self.grid = make_grid("radau", 3, len(mesh) - 1, 1.0, mesh)
        bnd = Boundary(np.array([-1.0]))
        self.nlp = CollocationNLP(self.dae, bnd, self.grid, solver_options={"tol": 1e-10})

    def solve(self, guess: Guess | None):
        P = self.grid.points
        if guess is None:
            guess = Guess(-np.ones((1, P)), np.zeros((0, P)), np.zeros((1, P)))
        sol = self.nlp.solve(guess)
        assert sol.success, sol.status
        return sol


def test_refinement_resolves_a_fast_burst() -> None:
    res = refine_solve(_BurstOCP, uniform_mesh(10), TOL, max_intervals=150, max_rounds=10)
    errs = [r.error for r in res.rounds]
    assert res.converged, (res.reason, errs, [r.intervals for r in res.rounds])
    assert errs[0] > 100 * TOL and errs[-1] <= TOL
    assert errs[-1] == pytest.approx(collocation_errors(res.nlp.dae, res.solution).max)
    g = res.solution.grid
    h = g.lengths
    k_min = int(np.argmin(h))
    assert abs(g.boundaries[k_min] - 0.5) < 0.05  # finest at the burst
    assert h.max() > 8 * h.min()  # coarse elsewhere
    # a uniform grid of the same size does not reach the tolerance
    uni = _BurstOCP(uniform_mesh(g.intervals))
    assert collocation_errors(uni.dae, uni.solve(None)).max > 10 * TOL
    # the objective agrees with a fine uniform solve
    fine = _BurstOCP(uniform_mesh(400)).solve(None)
    assert res.solution.objective == pytest.approx(fine.objective, rel=1e-5)
    info = res.as_dict()
    assert info["converged"] and len(info["rounds"]) == len(res.rounds)
    assert info["final_mesh"][0] == 0.0 and info["final_mesh"][-1] == 1.0


def test_runs_of_quiet_intervals_merge_up_to_the_longest_allowed() -> None:
    """``merge_runs``: a run of quiet intervals becomes one interval while its predicted
    estimate ``max e_j (L / h_j)^p`` stays below ``merge tol`` and ``L <= max_length``; a bad
    interval is split as before, and no run crosses a switch."""
    b = np.linspace(0.0, 1.0, 21)  # h = 0.05
    e = np.full(20, 1e-9)
    e[0] = 1.0  # split
    e[10] = 1e-7  # quiet, but (0.1 / 0.05)^3 * 1e-7 = 8e-7 > merge tol = 5e-7 for a pair
    upd = refine_mesh(b, e, 1e-5, 3, merge_runs=True, max_length=0.2)
    new = upd.mesh
    assert np.all(np.diff(new) <= 0.2 + 1e-12)
    assert np.isclose(new[1], 0.05 / 4)  # the bad interval in 4 pieces
    assert np.any(np.isclose(new, 0.5)) and np.any(np.isclose(new, 0.55))  # 10 kept alone
    assert len(new) - 1 < 12 and upd.merged >= 12
    # runs stop at a switch
    sw = np.array([0.8])
    again = refine_mesh(b, e, 1e-5, 3, merge_runs=True, max_length=0.2, switches=sw)
    assert np.any(np.isclose(again.mesh, 0.8))
    # the pair rule of before merges at most two
    pairs = refine_mesh(b, e, 1e-5, 3, max_length=0.2)
    assert np.diff(pairs.mesh).max() <= 0.1 + 1e-12


def test_multipliers_move_onto_another_mesh() -> None:
    """:func:`interpolate_duals`: on the same mesh the multipliers come back exactly; on a
    refined nonuniform mesh they agree with the refined solve's own (the densities scale with
    the quadrature weights and the defects' row scales), and a re-solve started from them and
    the interpolated solution converges to the refined optimum (the swing's iterations:
    benchmarks/bench_swing_refine.py)."""
    from kamambare_ocp.mesh import (
        DUAL_OPTIONS,
        RESOLVE_OPTIONS,
        interpolate_duals,
        interpolate_solution,
    )

    fine_at_burst = np.r_[
        np.linspace(0, 0.4, 9), np.linspace(0.42, 0.58, 33), np.linspace(0.6, 1, 9)
    ]
    coarse = _BurstOCP(fine_at_burst)  # resolves the burst: its costate is accurate
    sol = coarse.solve(None)
    same = interpolate_duals(sol, coarse.nlp, coarse.nlp)
    assert same is not None
    np.testing.assert_allclose(same[0], sol.lam_x, rtol=0, atol=1e-14)
    np.testing.assert_allclose(same[1], sol.lam_g, rtol=1e-12, atol=1e-14)
    b = coarse.grid.mesh
    fine = _BurstOCP(np.r_[np.ravel(np.column_stack([b[:-1], 0.5 * (b[:-1] + b[1:])])), 1.0])
    ref = fine.solve(None)
    lam_x, lam_g = interpolate_duals(sol, coarse.nlp, fine.nlp)
    nd = fine.nlp.rows.alg  # the defects' multipliers (the costate times weight and scale)
    err = np.linalg.norm(lam_g[:nd] - ref.lam_g[:nd]) / np.linalg.norm(ref.lam_g[:nd])
    assert err < 0.01, err  # (without the weights and row scales: O(1))
    g = interpolate_solution(sol, coarse.grid, fine.grid)
    primal = fine.nlp.solve(g, RESOLVE_OPTIONS)
    warm = fine.nlp.solve(Guess(g.x, g.z, g.u, lam_x, lam_g), DUAL_OPTIONS)
    assert warm.success and primal.success
    assert warm.objective == pytest.approx(ref.objective, rel=1e-8)
    assert warm.iterations <= primal.iterations, (warm.iterations, primal.iterations)


def test_refinement_stops_at_the_bound() -> None:
    res = refine_solve(_BurstOCP, uniform_mesh(10), 1e-12, max_intervals=24, max_rounds=6)
    assert not res.converged and "cannot grow" in res.reason
    assert all(r.intervals <= 24 for r in res.rounds)
    assert res.solution.grid.intervals <= 24


def test_swing_refined_in_solve_problem_saves_and_verifies_its_mesh(tmp_path, monkeypatch) -> None:
    """``transcription.mesh_tolerance`` in a problem file: solve_problem refines, the summary
    lists the rounds (with their iterations in total) and the final (nonuniform) interval
    boundaries, and the saved result re-simulates from its own time column (verify) with the
    drift of the in-process check.  A swing refines by default (1e-4), ``off`` or
    ``$KAMAMBARE_OCP_REFINE=0`` (the suite's setting, conftest.py) switch it off."""
    from pathlib import Path

    from kamambare_ocp.results import StageResult, mesh_tolerance, solve_problem, verify_result
    from kamambare_ocp.spec import load_problem
    from kamambare_ocp.stages import make_stage

    monkeypatch.setenv("KAMAMBARE_OCP_REFINE", "1")
    root = Path(__file__).resolve().parents[1]
    p = load_problem(root / "problems" / "leg_on_air.yaml").with_overrides(
        horizon={"nodes": 12},
        solver={"print_level": 0},
        transcription={"mesh_tolerance": 1e-2, "max_intervals": 16},
    )
    ocp = make_stage(p)
    assert mesh_tolerance(p, ocp) == 1e-2
    default = p.with_overrides(transcription={"mesh_tolerance": None})
    assert mesh_tolerance(default, ocp) == 1e-4
    assert mesh_tolerance(p.with_overrides(transcription={"mesh_tolerance": "off"}), ocp) is None
    monkeypatch.setenv("KAMAMBARE_OCP_REFINE", "0")
    assert mesh_tolerance(default, ocp) is None
    monkeypatch.setenv("KAMAMBARE_OCP_REFINE", "1")
    res = solve_problem(p, built=(ocp, 0.0))
    assert res.success
    mr = res.summary["mesh_refinement"]
    assert len(mr["rounds"]) >= 2 and mr["rounds"][0]["intervals"] == 12
    assert mr["iterations"] == sum(r["iterations"] for r in mr["rounds"])
    assert mr["tolerance"] == 1e-2 and mr["measure"] == "slow"
    tr = res.summary["transcription"]
    assert 12 < tr["intervals"] <= 16 and not tr["uniform"]
    b = np.array(tr["boundaries_s"])
    assert len(b) == tr["intervals"] + 1 and b[0] == 0.0 and b[-1] == pytest.approx(60.0)
    np.testing.assert_array_equal(b, res.columns["time"][::3])  # Radau-3: nodes every 3 points
    assert res.problem.horizon.nodes == tr["intervals"]  # the problem as solved: its mesh
    res.write(tmp_path)
    report = verify_result(tmp_path)
    # verify's recomputations use each interval's own length on the nonuniform grid
    assert report["electrical"]["max_residual_v"] < 1e-9
    for term in ("copper", "electrical", "objective"):
        assert report["energies"][term]["relative_difference"] < 1e-9
    again = report["resimulation"]
    for k in ("max_joint_drift", "max_tip_drift", "landing_error"):
        assert again[k] == pytest.approx(res.summary["verification"][k], rel=1e-6, abs=1e-12)
    assert StageResult.load(tmp_path).summary["mesh_refinement"]["rounds"] == mr["rounds"]


def test_switch_aware_boundaries_at_the_switch_times() -> None:
    """A mode change between two points of one interval is a switch halfway between them; a
    change right after a node is at that node.  The bad interval with a switch inside is cut
    there (not into equal pieces), and two tiny neighbours do not merge across a node that
    carries a switch."""
    from kamambare_ocp.mesh import switch_times

    g = make_grid("radau", 3, 4, 4.0)  # points 0 | 1 2 3 | 4 5 6 | 7 8 9 | 10 11 12
    M = np.zeros((2, g.points), dtype=int)
    M[0, 5:] = 1  # between points 4 and 5 (inside interval 1)
    M[1, 10:] = -1  # between node 9 (t = 3) and point 10
    sw = switch_times(g, M)
    mid = 0.5 * (g.t[4] + g.t[5]) / 4.0
    np.testing.assert_allclose(sw, [mid, 0.75])
    e = np.array([1e-12, 10 * TOL, 1e-12, 1e-12])
    upd = refine_mesh(g.mesh, e, TOL, 3, switches=sw)
    np.testing.assert_allclose(upd.mesh, [0, 0.25, mid, 0.5, 0.75, 1.0])
    assert upd.cuts == 1 and upd.merged == 0
    plain = refine_mesh(g.mesh, e, TOL, 3)  # without: equal pieces, the tiny pair merges
    np.testing.assert_allclose(plain.mesh, [0, 0.25, 1 / 3, 5 / 12, 0.5, 1.0])
    assert plain.merged == 1


def _small_swing_on(mesh: np.ndarray):  # noqa: ANN202
    from pathlib import Path

    from kamambare_ocp.spec import load_problem
    from kamambare_ocp.stages import make_stage

    root = Path(__file__).resolve().parents[1]
    p = load_problem(root / "problems" / "leg_on_air.yaml").with_overrides(
        horizon={"nodes": len(mesh) - 1},
        transcription={"mesh": [float(v) for v in mesh]},
        solver={"print_level": 0},
    )
    return make_stage(p)


def test_swing_refinement_reaches_its_tolerance() -> None:
    """From 10 equal intervals the estimate of the angles and rates (measure ``slow``) falls
    below 1e-2 within 6 rounds on the swing (friction modes switching in its bursts); the
    stiff current rows are what ``slow`` leaves out, and they are the rows whose estimate
    stays O(1)."""
    from kamambare_ocp.mesh import interval_errors

    tol = 1e-2
    res = refine_solve(_small_swing_on, uniform_mesh(10), tol, max_intervals=40, max_rounds=6,
                       measure="slow")  # fmt: skip
    errs = [r.error for r in res.rounds]
    assert res.converged, (res.reason, errs)
    assert errs[0] > 30 * tol and errs[-1] <= tol
    ce = collocation_errors(res.nlp.dae, res.solution)
    slow = interval_errors("slow", ce, res.nlp.dae, 60.0 / 40)
    assert slow.max() == pytest.approx(errs[-1])
    stiff = [i for i, n in enumerate(ce.x_names) if n.endswith("_current")]
    assert ce.ode[stiff].max() > 3 * tol  # the left-out rows: O(1) at the voltage steps
    assert res.iterations == sum(r.iterations for r in res.rounds)
    assert res.as_dict()["rounds"][0]["intervals"] == 10


def test_interpolation_and_modes_onto_a_refined_mesh() -> None:
    """From a Radau solution the states go through each interval's points, the algebraic
    variables and controls through its collocation points only (the start point's value,
    which belongs to the previous interval, is ignored): a cubic state and quadratic z, u are
    reproduced exactly on another mesh.  Modes move to the nearest point of the same
    interval."""
    from kamambare_ocp.mesh import interpolate_solution, transfer_modes

    src = make_grid("radau", 3, 5, 2.0, np.array([0, 0.1, 0.3, 0.6, 0.8, 1.0]))
    dst = make_grid("radau", 3, 7, 2.0)
    cubic = 1 + src.t - 0.3 * src.t**2 + 0.1 * src.t**3
    quad = 2 - src.t + 0.5 * src.t**2
    z = quad[None].copy()
    z[0, 0] = 99.0  # the first point's algebraic value enters no collocation equation
    out = interpolate_solution(Guess(cubic[None], z, z), src, dst)
    np.testing.assert_allclose(out.x[0], 1 + dst.t - 0.3 * dst.t**2 + 0.1 * dst.t**3, atol=1e-12)
    np.testing.assert_allclose(out.z[0, 1:], (2 - dst.t + 0.5 * dst.t**2)[1:], atol=1e-12)
    assert out.z[0, 0] == 99.0  # the first point keeps its own value (no extrapolation)
    # a mesh given as fractions moves a kept node by ~1e-16: still the left interval's value
    nudged = make_grid("radau", 3, 5, 2.0, src.mesh + np.r_[0, 1e-16, 0, 0, 0, 0])
    jump = z.copy()
    jump[0, 4:] += 5.0  # a jump at the node t = 0.2 (interval 1 starts at point 3)
    again = interpolate_solution(Guess(cubic[None], jump, jump), src, nudged)
    np.testing.assert_allclose(again.z[0, 3], jump[0, 3], atol=1e-9)
    M = np.zeros((1, src.points), dtype=int)
    M[0, 5:] = 1  # moving from point 5 on (t = 0.2 + ... inside interval 1)
    M2 = transfer_modes(M, src, dst)
    t_switch = 0.5 * (src.t[4] + src.t[5])
    moving = dst.t > t_switch
    assert M2[0, 0] == 0 and np.all(M2[0, moving] == 1)
    assert np.all(M2[0, dst.t < src.t[4]] == 0)
    # prefer_moving: the target points between the last standing and the first moving source
    # point move (the moving mode allows standing, the stuck one forbids moving)
    between = (dst.t > src.t[4]) & (dst.t < t_switch)
    assert between.any() and np.all(M2[0, between] == 0)
    Mp = transfer_modes(M, src, dst, prefer_moving=True)
    assert np.all(Mp[0, dst.t > src.t[4]] == 1) and np.all(Mp[0, dst.t < src.t[4]] == 0)
    R = M.copy()
    R[0, 8:] = -1  # a reversal between points 7 and 8: the nearest point's mode, as before
    np.testing.assert_array_equal(
        transfer_modes(R, src, dst, prefer_moving=True)[0, dst.t > src.t[5]],
        transfer_modes(R, src, dst)[0, dst.t > src.t[5]],
    )


def test_a_stop_that_the_interpolation_overshoots_starts_stuck() -> None:
    """A target point whose carried mode moves against the interpolated rate (the source
    polynomial dips below zero after a stop inside its interval) takes the stuck mode with
    ``rates``; without them it keeps the moving mode (main before, docs/performance.md)."""
    from kamambare_ocp.mesh import interpolate_solution, transfer_modes

    src = make_grid("radau", 3, 4, 4.0)
    dst = make_grid("radau", 3, 8, 4.0)
    # a rate that stops at the interval [1, 2]'s second collocation point (t = 1.64 s):
    # the source polynomial through its points dips below zero between 1.2 and 1.9 s
    qd = np.zeros(src.points)
    qd[1:5] = [0.3, 0.7, 0.8, 0.3]
    M = np.where(qd > 1e-9, 1, 0)[None, :]
    z = np.zeros((1, src.points))
    g = interpolate_solution(Guess(qd[None], z, z), src, dst)
    rates = g.x
    dips = (rates[0] < 0) & (transfer_modes(M, src, dst, prefer_moving=True)[0] == 1)
    assert dips.any()  # the case exists: moving modes where the rate runs backwards
    new = transfer_modes(M, src, dst, prefer_moving=True, rates=rates)
    assert np.all(new[0, dips] == 0)
    keep = ~dips
    np.testing.assert_array_equal(new[0, keep], transfer_modes(M, src, dst, True)[0, keep])


def test_friction_modes_keep_their_rest_points_stuck() -> None:
    """``FrictionModes(stuck_points=(0, -1))`` sticks the first and the last point of every
    pattern it applies (the swing ends at rest: a moving mode there only removes signs)."""
    from kamambare_ocp.ocp.strategies import SolveContext

    stage = _small_swing_on(uniform_mesh(4))
    ctx = SolveContext(stage.nlp, stage.layout)
    fm = [u for u in stage.plan().updaters if hasattr(u, "stuck_points")][0]
    assert fm.stuck_points == (0, -1)
    fm.apply(ctx, np.ones((6, stage.grid.points), dtype=int))
    assert np.all(fm.modes[:, [0, -1]] == 0) and np.all(fm.modes[:, 1:-1] == 1)
    rate = stage.layout.point_index("rate")
    lb = ctx.nlp.lbx.reshape((stage.layout.nw, -1), order="F")
    ub = ctx.nlp.ubx.reshape((stage.layout.nw, -1), order="F")
    assert np.all(lb[rate, -1] == 0) and np.all(ub[rate, -1] == 0)  # the last point stands


class _Recorded:
    """A swing stage on a mesh whose solves keep their plan rounds (strategy names)."""

    log: list[list[str]] = []

    def __init__(self, mesh: np.ndarray) -> None:
        self.stage = _small_swing_on(mesh)
        self.grid, self.dae = self.stage.grid, self.stage.dae

    def solve(self, guess, options=None):  # noqa: ANN001, ANN201
        sol = self.stage.solve(guess, options=options)
        _Recorded.log.append([r["strategy"] for r in sol.stats["rounds"]])
        return sol

    def point_modes(self, sol):  # noqa: ANN001, ANN201
        return self.stage.point_modes(sol)

    def set_start_modes(self, modes) -> None:  # noqa: ANN001
        self.stage.set_start_modes(modes)


def test_refined_meshes_start_from_a_feasible_friction_pattern() -> None:
    """New points beside a switch between standing and moving take the moving mode
    (``prefer_moving``): the first pattern on every refined mesh of the swing solves without
    the widening retries, and the refinement converges; with the nearest point's mode the
    first pattern on the first refined mesh was infeasible (widened; docs/performance.md)."""
    kw = {"max_intervals": 60, "max_rounds": 6, "measure": "slow"}
    _Recorded.log = []
    res = refine_solve(_Recorded, uniform_mesh(16), 1e-3, prefer_moving=True, **kw)
    assert res.converged, (res.reason, [r.error for r in res.rounds])
    assert len(_Recorded.log) == len(res.rounds) >= 3
    assert all("widening" not in rounds for rounds in _Recorded.log), _Recorded.log
    _Recorded.log = []
    kw["max_rounds"] = 2
    old = refine_solve(_Recorded, uniform_mesh(16), 1e-3, prefer_moving=False, **kw)
    assert "widening" in _Recorded.log[1], _Recorded.log
    assert old.rounds[1].iterations > res.rounds[1].iterations

"""The forward simulation of the pushing stage (kamambare_ocp.replay.pushing).

Synthetic data only: the configuration where the clinging legs are parallel (the singular curve
of the 6-D weld; the numbers are those of the paper-case optimum at t = 30 s, projected), and the
initial-guess motions of small grids (inverse dynamics along the coupler path, smooth drive).
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.linalg import null_space

from kamambare_ocp.replay import replay as simulate_columns
from kamambare_ocp.replay.pushing import (
    closed_chain_kkt,
    closed_chain_ode,
    constraint_functions,
    numeric_ode,
    project_state,
    simulate_pushing,
    simulation_chain,
    voltage_segments,
)
from kamambare_ocp.spec import load_problem
from kamambare_ocp.stages.pushing import PushingStage, pushing_columns, setup_pushing
from kamambare_ocp.transcription import make_grid

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "pushing_stage.yaml"
SMOOTH = {
    "robot": {"motor": {"gear_efficiency": 1.0}, "friction": {"coulomb": 0.0}},
    "transcription": {"mesh": None},  # equal intervals at the small N (the file's mesh: N = 30)
}
#: near the parallel-leg configuration of the paper-case optimum (t = 30 s) and its motion there
Q_PARALLEL = np.array(
    [1.472972, 0.716974, -0.716974, -0.089953, 1.472977, 0.716974, -0.716974, -0.316876]
)
QD_PARALLEL = np.array([-0.3907, 0.0026, -0.0026, 0.389, 0.387, 0.0026, -0.0026, -0.3887])
I_PARALLEL = np.array([0.0576, -0.0363, 2.2431, -0.0157, -0.0119, -2.2402])
V_PARALLEL = np.array([0.1437, -0.0971, 7.6206, -0.0164, -0.0439, -7.6122])


@pytest.fixture(scope="module")
def problem():
    return load_problem(PROBLEM)


@pytest.fixture(scope="module")
def model(problem):
    st = setup_pushing(problem)
    cc = simulation_chain(st)
    return st, cc


def _parallel_configuration(cc) -> np.ndarray:
    """Project Q_PARALLEL onto the regular constraints plus theta1 of both legs equal."""
    gf, Gf = constraint_functions(cc, "regular")
    q = Q_PARALLEL.copy()
    e = np.zeros(8)
    e[0], e[4] = 1.0, -1.0
    for _ in range(30):
        r = np.r_[np.array(gf(q), float).ravel(), e @ q]
        if np.abs(r).max() < 1e-14:
            break
        J = np.vstack([np.array(Gf(q), float), e])
        q = q + np.linalg.lstsq(J, -r, rcond=None)[0]
    return q


def _tangent(Gf, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    N = null_space(np.array(Gf(q), float))
    return N @ (N.T @ v)


def test_regular_constraints_are_the_weld_off_the_singular_curve(model, rng):
    """At the start configuration (legs not parallel) the regular constraints vanish with the
    weld, have full rank, and give the same accelerations as the weld for any consistent state."""
    st, cc = model
    gf, Gf = constraint_functions(cc, "regular")
    q = st.q_start
    assert np.abs(np.array(gf(q))).max() < 1e-12
    assert np.abs(np.array(cc.closure(q))).max() < 1e-12
    assert np.linalg.svd(np.array(Gf(q)), compute_uv=False)[-1] > 0.1
    f_reg = closed_chain_ode(st, True, closure="regular", cc=cc)
    f_weld = closed_chain_ode(st, True, closure="weld", cc=cc)
    for _ in range(3):
        qd = _tangent(Gf, q, 0.3 * rng.standard_normal(8))
        x = np.r_[q, qd, rng.standard_normal(6)]
        V = 5.0 * rng.standard_normal(6)
        a = np.array(f_reg(x, V)).ravel()
        b = np.array(f_weld(x, V)).ravel()
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9)


def test_simulation_crosses_the_parallel_leg_singularity(model):
    """Where the legs are parallel J_c loses rank (the weld's KKT matrix is singular) but the
    regular constraints keep full rank; the simulation passes through on the closure."""
    st, cc = model
    gf, Gf = constraint_functions(cc, "regular")
    qs = _parallel_configuration(cc)
    sv_weld = np.linalg.svd(np.array(cc.constraint_jacobian(qs)), compute_uv=False)
    sv_reg = np.linalg.svd(np.array(Gf(qs)), compute_uv=False)
    assert sv_weld[-1] < 1e-8 * sv_weld[0]
    assert sv_reg[-1] > 0.1
    # start 20 ms before the crossing, on the sheet, moving as the optimum does
    qd = _tangent(Gf, qs, QD_PARALLEL)
    x0 = project_state(gf, Gf, np.r_[qs - 0.02 * qd, qd, I_PARALLEL])
    f = closed_chain_ode(st, True, closure="regular", cc=cc)
    x, u = ca.SX.sym("x", 22), ca.SX.sym("u", 6)
    F = ca.integrator(
        "F",
        "cvodes",
        {"x": x, "p": u, "ode": f(x, u)},
        0.0,
        [0.01, 0.02, 0.03, 0.04],
        {"abstol": 1e-9, "reltol": 1e-9, "max_num_steps": 20000},
    )
    X = np.array(F(x0=x0, p=V_PARALLEL)["xf"])
    rel = np.r_[x0[0] - x0[4], X[0] - X[4]]
    assert rel[0] > 0 > rel[-1]  # the relative hip angle changes sign: the legs crossed parallel
    for k in range(X.shape[1]):
        assert np.abs(np.array(cc.closure(X[:8, k]))).max() < 1e-8
        assert np.abs(np.array(cc.constraint_jacobian(X[:8, k])) @ X[8:16, k]).max() < 1e-7


def _states(Gf, cc, rng, n: int = 3) -> list[tuple[np.ndarray, np.ndarray]]:
    """Consistent states (x (22,), V (6,)): the parallel-leg configuration and near-start ones."""
    qs = [_parallel_configuration(cc)] + [
        project_state(*constraint_functions(cc, "regular"), np.r_[Q_PARALLEL, np.zeros(14)])[:8]
    ] * (n - 1)
    out = []
    for q in qs:
        qd = _tangent(Gf, q, 0.3 * rng.standard_normal(8))
        out.append((np.r_[q, qd, rng.standard_normal(6)], 5.0 * rng.standard_normal(6)))
    return out


def test_numeric_solve_is_the_symbolic_one(model, rng):
    """The replay's two forms of the dynamics -- the KKT system solved numerically (MX, the
    compiled path) and symbolically (SX, without a compiler) -- give the same rates and the
    same Jacobian (what CVODES's Newton iterations use), also at the parallel-leg singularity
    of the weld."""
    st, cc = model
    _, Gf = constraint_functions(cc, "regular")
    f_sym = closed_chain_ode(st, True, cc=cc, compile=False)
    f_num = numeric_ode(closed_chain_kkt(st, True, cc=cc))
    assert f_sym.is_a("SXFunction") and f_num.is_a("MXFunction")
    xs, us = ca.SX.sym("x", 22), ca.SX.sym("u", 6)
    xm, um = ca.MX.sym("x", 22), ca.MX.sym("u", 6)
    J_sym = ca.Function("J", [xs, us], [ca.jacobian(f_sym(xs, us), xs)])
    J_num = ca.Function("J", [xm, um], [ca.jacobian(f_num(xm, um), xm)])
    for x, V in _states(Gf, cc, rng):
        a, b = np.array(f_sym(x, V)).ravel(), np.array(f_num(x, V)).ravel()
        np.testing.assert_allclose(b, a, rtol=1e-10, atol=1e-10 * np.abs(a).max())
        A, B = np.array(J_sym(x, V)), np.array(J_num(x, V))
        np.testing.assert_allclose(B, A, rtol=1e-8, atol=1e-9 * np.abs(A).max())


def test_compiled_replay_dynamics(model, rng, tmp_path, monkeypatch):
    """Compiled (a fresh cache, -O0 to keep the test short): the matrix and right-hand side
    equal the interpreted ones bit for bit, the library carries their Jacobian (CVODES
    integrates with it) and one segment lands where the symbolic form's does."""
    from kamambare_ocp import compiled

    monkeypatch.setenv(compiled.ENV_CACHE, str(tmp_path))
    monkeypatch.setenv(compiled.ENV_FLAGS, "-O0 -ffp-contract=off")
    if compiled._compiler() is None:
        pytest.skip("no C compiler")
    st, cc = model
    gf, Gf = constraint_functions(cc, "regular")
    kkt = closed_chain_kkt(st, True, cc=cc)
    kkt_c = compiled.compile_functions([kkt, kkt.jacobian()], "replay")[0]
    assert kkt_c.is_a("External")
    f_c = closed_chain_ode(st, True, cc=cc, compile=True)
    f_s = closed_chain_ode(st, True, cc=cc, compile=False)
    for x, V in _states(Gf, cc, rng, 2):
        for u, v in zip(kkt(x, V), kkt_c(x, V), strict=True):
            assert np.array_equal(np.array(u), np.array(v))
    x0 = project_state(gf, Gf, _states(Gf, cc, rng, 1)[0][0])
    ends = []
    for f, sym in ((f_c, ca.MX.sym), (f_s, ca.SX.sym)):
        x, u = sym("x", 22), sym("u", 6)
        opts = {"abstol": 1e-10, "reltol": 1e-10, "max_num_steps": 20000}
        F = ca.integrator("F", "cvodes", {"x": x, "p": u, "ode": f(x, u)}, 0.0, 0.02, opts)
        ends.append(np.array(F(x0=x0, p=V_PARALLEL)["xf"]).ravel())
    np.testing.assert_allclose(ends[0], ends[1], rtol=1e-7, atol=1e-9)


def test_voltage_segments_interpolate_the_samples(problem):
    """Collocation segments pass through the voltages at the collocation points (Radau), linear
    segments through both end points."""
    p = problem.with_overrides(horizon={"nodes": 4}, transcription={"mesh": None})
    tr = p.transcription
    ocp_t = make_grid(tr.method, tr.degree, 4, p.horizon.duration).t
    V = np.vstack([np.sin(ocp_t), ocp_t**2])
    seg = voltage_segments(p, ocp_t, V, "auto")
    assert seg.kind == "collocation"
    for k in range(len(seg.start)):
        s = seg.fractions
        Vs = seg.coeffs[k] @ np.vander(s, seg.coeffs.shape[2], increasing=True).T
        np.testing.assert_allclose(Vs, V[:, seg.points[k]], atol=1e-12)
    lin = voltage_segments(p, ocp_t, V, "linear")
    assert lin.kind == "linear" and len(lin.start) == len(ocp_t) - 1
    np.testing.assert_allclose(lin.coeffs[:, :, 0], V[:, :-1].T)
    np.testing.assert_allclose(lin.coeffs.sum(axis=2), V[:, 1:].T)
    with pytest.raises(ValueError):
        voltage_segments(p, ocp_t[:-1], V[:, :-1], "collocation")


def _guess(problem, n: int):
    p = problem.with_overrides(horizon={"nodes": n}, **SMOOTH)
    ocp = PushingStage(p)
    sp = ocp.split(ocp.initial_guess())
    cols = pushing_columns(
        ocp.setup, ocp.grid.t, sp["q"], sp["qd"], sp["qdd"], sp["i"], sp["V"], sp["lambda"]
    )
    return p, ocp.robot, cols


def test_guess_is_simulated_over_the_whole_stage_and_converges(problem):
    """The guess path crosses the parallel-leg curve (near 23 s; with the 6-D weld CVODES stops
    there at N = 10) and is open-loop unstable at its end: the simulation still covers the 40 s,
    stays on the closure, and its drift and one-step defects fall ~ h^3 with the grid."""
    drift, defect = [], []
    for n in (10, 20):
        p, robot, cols = _guess(problem, n)
        sim = simulate_columns(p, robot, cols)
        assert sim["failed_at"] is None
        assert sim["simulated_until"] == pytest.approx(40.0)
        assert sim["closure"] == "regular" and sim["voltages"] == "collocation"
        assert sim["weld_jacobian_min_sv"] < 0.05  # near the singular curve at a point
        assert sim["constraint_jacobian_min_sv"] > 0.1
        assert sim["max_closure_residual"] < 1e-8
        assert sim["max_closure_orientation_residual"] < 1e-8
        assert sim["defect_failures"] == 0
        assert sim["max_growth_rate"] > 0.1  # open-loop unstable somewhere on the path
        assert sim["max_amplification"] > 10
        assert sim["unstable_duration"] > 0
        drift.append(sim["max_platform_drift"])
        defect.append(sim["max_defect_joint"])
    assert drift[0] < 1e-3
    assert drift[1] < 0.25 * drift[0]
    assert defect[1] < 0.25 * defect[0]


def test_linear_voltages_over_a_quarter_converge(problem):
    """Piecewise-linear voltages over the first 10 s: the drift falls with the grid (h^2)."""
    drift = []
    for n in (10, 20):
        p, robot, cols = _guess(problem, n)
        sim = simulate_pushing(
            p, robot, cols, until=10.0, voltages="linear", defects=False, stability=False
        )
        assert sim["failed_at"] is None and sim["voltages"] == "linear"
        assert sim["defect_joint"] is None and sim["growth_rate"] is None
        drift.append(sim["max_platform_drift"])
    assert drift[0] < 1e-3
    assert drift[1] < 0.5 * drift[0]

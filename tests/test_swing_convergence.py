"""Convergence of the transcriptions, on analytic OCPs and on the swing.

* Rest-to-rest double integrator, ``min int u^2``, unit displacement in 1 s: the exact cost is
  12 (``u = 6 - 12 t``).  Its states are cubics, so Radau (degree 3) and Hermite-Simpson are
  exact at any N; the trapezoidal rule converges with order 2.
* Rest-to-rest harmonic oscillator ``x'' = -w^2 x + u`` (w = 2 pi), ``min int u^2``: the exact
  cost is ``d' W^-1 d`` with the controllability Gramian W (closed form).  The observed orders
  of the objective are those of the schemes: 5 (Radau IIA, 3 stages), 3 (Radau, 2 stages),
  4 (Hermite-Simpson), 2 (trapezoidal).
* The assembled Jacobian, Hessian and gradient (per-point derivatives scattered by constant
  matrices) equal CasADi's automatic ones for every scheme.
* The swing (one leg, quasi-static, Coulomb friction modes, N = 100, 200, 400): the three
  transcriptions agree better as N grows; every solve satisfies the complete problem (all
  path rows and neighbour pairs, screened or not) and Coulomb's law, in < 150 iterations.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from kamambare_ocp.spec import load_problem, problem_from_dict
from kamambare_ocp.stages.swing import SwingStage
from kamambare_ocp.transcription import DAE, Boundary, CollocationNLP, Guess, make_grid

ROOT = Path(__file__).resolve().parents[1]
SCHEMES = [("radau", 3), ("hermite_simpson", 2), ("trapezoidal", 1)]


def _second_order_dae(omega2: float) -> tuple[DAE, Boundary]:
    """``p' = v, v' = -omega2 p + u``, cost ``u^2``; from rest at 0 to rest at 1."""
    x, z, u, s = ca.SX.sym("x", 2), ca.SX.sym("z", 0), ca.SX.sym("u", 1), ca.SX.sym("s")
    a = [x, z, u, s]
    e = np.array([])
    inf2 = np.full(2, np.inf)
    dae = DAE(
        ("p", "v"),
        (),
        ("u",),
        ca.Function("ode", a, [ca.vertcat(x[1], -omega2 * x[0] + u)]),
        ca.Function("alg", a, [ca.SX(0, 1)]),
        ca.Function("path", a, [ca.SX(0, 1)]),
        ca.Function("cost", a, [u**2]),
        np.ones(2),
        -inf2,
        inf2,
        e,
        e,
        np.array([-np.inf]),
        np.array([np.inf]),
        e,
        e,
        np.ones(2),
        e,
        np.ones(1),
        np.ones(2),
        e,
        e,
    )
    xs, zs, us = ca.SX.sym("x", 2), ca.SX.sym("z", 0), ca.SX.sym("u", 1)
    term = ca.Function("terminal", [xs, zs, us], [xs - ca.DM([1.0, 0.0])])
    return dae, Boundary(np.zeros(2), None, None, term, np.ones(2))


def _solve(dae: DAE, bnd: Boundary, method: str, degree: int, N: int) -> float:
    g = make_grid(method, degree, N, 1.0)
    nlp = CollocationNLP(dae, bnd, g, solver_options={"tol": 1e-12})
    P = g.points
    sol = nlp.solve(Guess(np.vstack([g.t, np.ones(P)]), np.zeros((0, P)), np.zeros((1, P))))
    assert sol.success, sol.status
    return sol.objective


def test_double_integrator_cost_12() -> None:
    dae, bnd = _second_order_dae(0.0)
    for method, degree in SCHEMES[:2]:
        for N in (3, 8):
            assert _solve(dae, bnd, method, degree, N) == pytest.approx(12.0, abs=1e-8)
    errs = [_solve(dae, bnd, "trapezoidal", 1, N) - 12.0 for N in (8, 16, 32)]
    assert all(e > 0 for e in errs)
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 1.9), orders


def _oscillator_cost(w: float, T: float = 1.0) -> float:
    W11 = (T / 2 - math.sin(2 * w * T) / (4 * w)) / w**2
    W12 = math.sin(w * T) ** 2 / (2 * w**2)
    W22 = T / 2 + math.sin(2 * w * T) / (4 * w)
    return W22 / (W11 * W22 - W12**2)


@pytest.mark.parametrize(
    ("method", "degree", "order"),
    [("radau", 3, 5), ("radau", 2, 3), ("hermite_simpson", 2, 4), ("trapezoidal", 1, 2)],
)
def test_oscillator_convergence_order(method: str, degree: int, order: int) -> None:
    w = 2 * math.pi
    exact = _oscillator_cost(w)
    dae, bnd = _second_order_dae(w**2)
    Ns = (8, 16, 32)
    errs = np.array([abs(_solve(dae, bnd, method, degree, N) - exact) for N in Ns])
    observed = np.log2(errs[:-1] / errs[1:])
    assert np.all(observed > order - 0.3), (method, degree, observed)
    assert errs[-1] / exact < 0.02


@pytest.mark.parametrize(("method", "degree"), SCHEMES)
def test_assembled_derivatives_equal_casadi_ad(method: str, degree: int) -> None:
    """jac_g, hess_lag and grad_f of the per-point assembly against CasADi's AD of the NLP."""
    p = load_problem(ROOT / "problems" / "leg_on_air.yaml").with_overrides(
        horizon={"nodes": 3},
        transcription={"method": method, "degree": degree},
        solver={"print_level": 0},
    )
    ocp = SwingStage(p.with_overrides(strategy={"screening": False}))
    nlp = ocp.nlp
    W, g, f = nlp._nlp["x"], nlp._nlp["g"], nlp._nlp["f"]
    lf, lg = ca.MX.sym("lf"), ca.MX.sym("lg", g.numel())
    J_ad = ca.Function("j", [W], [ca.jacobian(g, W)])
    H_ad = ca.Function("h", [W, lf, lg], [ca.triu(ca.hessian(lf * f + ca.dot(lg, g), W)[0])])
    G_ad = ca.Function("gr", [W], [ca.gradient(f, W)])
    rng = np.random.default_rng(3)
    w = nlp.pack(ocp.initial_guess()) + 0.05 * rng.normal(size=nlp.lbx.size)
    lam = rng.normal(size=g.numel())
    J1 = np.array(ca.densify(nlp._fns["jac_g"](w, [])[1]))
    H1 = np.array(ca.densify(nlp._fns["hess_lag"](w, [], 0.7, lam)))
    g1 = np.array(nlp._fns["grad_f"](w, [])[1]).ravel()
    J2, H2 = np.array(ca.densify(J_ad(w))), np.array(ca.densify(H_ad(w, 0.7, lam)))
    g2 = np.array(ca.densify(G_ad(w))).ravel()
    assert np.abs(J1 - J2).max() <= 1e-12 * max(1.0, np.abs(J2).max())
    assert np.abs(H1 - H2).max() <= 1e-12 * max(1.0, np.abs(H2).max())
    assert np.abs(g1 - g2).max() <= 1e-12 * max(1.0, np.abs(g2).max())


BASE = load_problem(ROOT / "problems" / "leg_on_air.yaml").model_dump()


def _swing(N: int, method: str, degree: int) -> SwingStage:
    d = copy.deepcopy(BASE)
    d["leg_on_air"]["swing"] = d["leg_on_air"]["swing"][:1]
    d["horizon"]["nodes"] = N
    d["transcription"] = {"method": method, "degree": degree}
    d["electrical_model"] = "quasi_static"
    d["solver"]["print_level"] = 0
    return SwingStage(problem_from_dict(d))


SWING_NODES = (100, 200, 400)


@pytest.fixture(scope="module")
def swing_objectives() -> dict[tuple[str, int], float]:
    out = {}
    for method, degree in SCHEMES:
        for N in SWING_NODES:
            ocp = _swing(N, method, degree)
            sol = ocp.solve()
            assert sol.success, (method, N, sol.status)
            full = ocp.check_complete(sol)
            assert max(sol.max_constraint_violation, full["path"], full["neighbour"]) < 1e-6
            assert ocp.friction_law_violation(sol) == 0.0
            assert sol.iterations < 150, (method, N, sol.iterations)
            out[(method, N)] = sol.objective
    return out


def test_swing_transcriptions_agree_as_n_grows(swing_objectives) -> None:  # noqa: ANN001
    """The spread of the three schemes' optima shrinks as N doubles (100, 200, 400) and is a
    few % at N = 400; Radau's own changes shrink (measured: 1.9199, 1.9116, 1.9111 J).  The
    optimum has ~2 s voltage-limited moves and stick/slip switches that can only happen at
    points, so no scheme shows its smooth order on the swing; the non-L-stable schemes scatter
    more (trapezoidal: 2.00, 1.86, 1.87 J)."""
    spread = [np.ptp([swing_objectives[(m, N)] for m, _ in SCHEMES]) for N in SWING_NODES]
    assert spread[0] > spread[1] > spread[2], spread
    ref = swing_objectives[("radau", SWING_NODES[-1])]
    assert spread[-1] / ref < 0.05, spread
    jr = [swing_objectives[("radau", N)] for N in SWING_NODES]
    assert abs(jr[2] - jr[1]) < abs(jr[1] - jr[0]), jr
    for m, _ in SCHEMES:
        assert abs(swing_objectives[(m, SWING_NODES[-1])] - ref) / ref < 0.03, m

"""The collocation error estimate (:func:`kamambare_ocp.transcription.collocation_errors`).

On interval k the estimate takes the scheme's own trajectory (Radau: the state polynomial
through the start and collocation points, z and u through the collocation points only) and
measures ``ode = int |E x' - f| dt / max(E x_scale, h ode_scale)`` and
``alg = max |g| / alg_scale`` between the collocation points.

* Orders.  ``E x'`` is a polynomial of degree q - 1 equal to ``f`` at the q collocation points
  and z, u interpolate at q points, so the residuals are interpolation errors, O(h^q); hence
  ``ode = O(h^(q+1))`` (integrated over an interval of length h) and ``alg = O(h^q)``, with
  q = 3 for Radau-3 and Hermite-Simpson, 2 for Radau-2 and trapezoidal.  Checked on a
  rest-to-rest oscillator written as an index-1 DAE with a non-unit mass matrix (its optimum is
  smooth): the slope fitted over N = 16, 32, 64 is within 0.25 of the prediction.
* Well resolved: small (< 1e-3) at N = 32, and blind to the start point's z, u, which in Radau
  belong to no collocation equation of the interval (here u(0) is even pinned by a boundary
  condition to a value far from the collocation polynomial's: the old estimate measured that
  kink).  Residuals vanish at the collocation points.
* Corrupted interior point values are flagged in the interval(s) that read them, only there.
* The swing (N = 12, every scheme): zero residual at the collocation points; with Radau the
  first point's z, u (set by the electrical boundary condition ``V(0) = R i(0)``) do not
  matter, with the other schemes (which collocate there) they matter in interval 0 only.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from kamambare_ocp.spec import load_problem
from kamambare_ocp.stages import make_stage
from kamambare_ocp.transcription import (
    DAE,
    Boundary,
    CollocationNLP,
    Guess,
    Solution,
    collocation_error,
    collocation_errors,
    collocation_residuals,
    lagrange_basis,
    make_grid,
)

ROOT = Path(__file__).resolve().parents[1]
W2 = (2 * np.pi) ** 2
E_V = 0.5  # mass of the rate row
# (method, degree, q): residuals O(h^q), ode O(h^(q+1)), alg O(h^q)
SCHEMES = [("radau", 3, 3), ("radau", 2, 2), ("hermite_simpson", 2, 3), ("trapezoidal", 1, 2)]


def _oscillator() -> DAE:
    """``p' = v``, ``E_V v' = E_V a``, ``0 = a + w^2 p - u`` (w = 2 pi), cost ``u^2``."""
    x, z, u, s = ca.SX.sym("x", 2), ca.SX.sym("z", 1), ca.SX.sym("u", 1), ca.SX.sym("s")
    a = [x, z, u, s]
    e = np.array([])
    inf = np.array([np.inf])
    return DAE(
        ("p", "v"),
        ("a",),
        ("u",),
        ca.Function("ode", a, [ca.vertcat(x[1], E_V * z[0])]),
        ca.Function("alg", a, [z[0] + W2 * x[0] - u[0]]),
        ca.Function("path", a, [ca.SX(0, 1)]),
        ca.Function("cost", a, [u[0] ** 2]),
        np.array([1.0, E_V]),
        np.r_[-inf, -inf],
        np.r_[inf, inf],
        -inf,
        inf,
        -inf,
        inf,
        e,
        e,
        np.ones(2),
        np.ones(1),
        np.ones(1),
        np.array([1.0, E_V]),
        np.array([W2]),  # the size of the terms of g for p ~ 1
        e,
    )


def _solve(method: str, degree: int, N: int, u0: float | None = None) -> tuple[DAE, Solution]:
    """Rest-to-rest from p = 0 to p = 1 in 1 s; ``u0`` pins u at t = 0 by a boundary condition."""
    dae = _oscillator()
    xs, zs, us = ca.SX.sym("x", 2), ca.SX.sym("z", 1), ca.SX.sym("u", 1)
    term = ca.Function("terminal", [xs, zs, us], [xs - ca.DM([1.0, 0.0])])
    init = None if u0 is None else ca.Function("initial", [xs, zs, us], [us - u0])
    bnd = Boundary(np.zeros(2), init, None if u0 is None else np.ones(1), term, np.ones(2))
    g = make_grid(method, degree, N, 1.0)
    nlp = CollocationNLP(dae, bnd, g, solver_options={"tol": 1e-12})
    P = g.points
    sol = nlp.solve(Guess(np.vstack([g.t, np.ones(P)]), np.zeros((1, P)), np.zeros((1, P))))
    assert sol.success, sol.status
    return dae, sol


def _slope(N: list[int], e: list[float]) -> float:
    """Observed order: least-squares slope of log e against log h."""
    return float(-np.polyfit(np.log(N), np.log(e), 1)[0])


@pytest.mark.parametrize(("method", "degree", "q"), SCHEMES)
def test_orders_on_analytic_ocp(method: str, degree: int, q: int) -> None:
    Ns = [16, 32, 64]
    ode, alg = [], []
    for N in Ns:
        dae, sol = _solve(method, degree, N)
        ce = collocation_errors(dae, sol)
        ode.append(ce.ode.max())
        alg.append(ce.alg.max())
        assert collocation_error(dae, sol) == pytest.approx(max(ode[-1], alg[-1]), rel=1e-14)
    assert abs(_slope(Ns, ode) - (q + 1)) < 0.25, (ode, _slope(Ns, ode))
    assert abs(_slope(Ns, alg) - q) < 0.25, (alg, _slope(Ns, alg))


@pytest.mark.parametrize(("method", "degree", "q"), SCHEMES)
def test_residual_vanishes_at_collocation_points(method: str, degree: int, q: int) -> None:
    dae, sol = _solve(method, degree, 8)
    tau = sol.grid.tau
    r, a = collocation_residuals(dae, sol, tau[1:] if method == "radau" else tau)
    assert np.abs(r).max() < 1e-8 and np.abs(a).max() < 1e-8
    # and not between them (the estimate is not trivially zero)
    r, a = collocation_residuals(dae, sol, np.array([0.3, 0.7]))
    assert np.abs(r).max() > 1e-5 and np.abs(a).max() > 1e-5


@pytest.fixture(scope="module")
def resolved() -> tuple[DAE, Solution]:
    """Radau-3, N = 32, with u(0) pinned to 20 (the optimum's u(0) is 0, max |u| ~ 12.6)."""
    return _solve("radau", 3, 32, u0=20.0)


def test_well_resolved_is_small_and_kink_free(resolved) -> None:  # noqa: ANN001
    dae, sol = resolved
    ce = collocation_errors(dae, sol)
    assert ce.max < 1e-3
    assert np.isclose(ce.max, collocation_error(dae, sol), rtol=0, atol=0)
    # the kink is there: u at t = 0 is far from interval 0's control polynomial at t = 0 ...
    tau = sol.grid.tau
    u_poly0 = float(sol.u[0, 1 : len(tau)] @ lagrange_basis(tau[1:], np.zeros(1))[0])
    assert abs(sol.u[0, 0] - u_poly0) > 10.0
    # ... and the estimate does not see it: the unpinned solve has the same estimate
    dae_f, sol_f = _solve("radau", 3, 32)
    assert abs(sol_f.u[0, 0] - sol.u[0, 0]) > 10.0
    np.testing.assert_allclose(collocation_errors(dae_f, sol_f).per_interval, ce.per_interval,
                               rtol=1e-5, atol=1e-12)  # fmt: skip
    # the start point's z, u enter no estimate; an interior interval's start point (the previous
    # interval's last collocation point) enters only the previous interval's
    rng = np.random.default_rng(1)
    z, u = sol.z.copy(), sol.u.copy()
    z[:, 0], u[:, 0] = rng.normal(0, 100, 1), rng.normal(0, 100, 1)
    np.testing.assert_array_equal(
        collocation_errors(dae, dataclasses.replace(sol, z=z, u=u)).per_interval, ce.per_interval
    )
    m = sol.grid.per_interval
    z, u = sol.z.copy(), sol.u.copy()
    z[:, 5 * m] += 1.0
    u[:, 5 * m] += 1.0
    pi = collocation_errors(dae, dataclasses.replace(sol, z=z, u=u)).per_interval
    changed = np.flatnonzero(pi != ce.per_interval)
    assert changed.tolist() == [4]


@pytest.mark.parametrize(("method", "degree", "q"), SCHEMES)
@pytest.mark.parametrize("what", ["x", "z", "u"])
def test_corruption_is_flagged_where_it_is(method: str, degree: int, q: int, what: str) -> None:
    dae, sol = _solve(method, degree, 32)
    clean = collocation_errors(dae, sol)
    k = 10
    p = int(sol.grid.interval_points(k)[1])  # Radau: 1st collocation point; HS: mid; trap: end
    arrays = {"x": sol.x.copy(), "z": sol.z.copy(), "u": sol.u.copy()}
    # 10 % of the variable's range; in the estimate's scaling (x_scale = 1, alg_scale = w^2)
    delta = 0.1 * np.abs(arrays[what][0]).max()
    arrays[what][0, p] += delta
    bad = collocation_errors(dae, dataclasses.replace(sol, **arrays))
    flagged = [k, k + 1] if method == "trapezoidal" else [k]
    others = np.setdiff1d(np.arange(sol.grid.intervals), flagged)
    np.testing.assert_array_equal(bad.per_interval[others], clean.per_interval[others])
    scaled = delta if what == "x" else delta / W2
    assert bad.per_interval[flagged].min() > 0.3 * scaled
    assert bad.per_interval[flagged].min() > 20 * clean.per_interval[flagged].max()


# ----------------------------------------------------------------------------- the swing
SWING = load_problem(ROOT / "problems" / "leg_on_air.yaml")


@pytest.fixture(scope="module", params=["radau", "hermite_simpson", "trapezoidal"])
def swing(request):  # noqa: ANN001, ANN201
    p = SWING.with_overrides(
        horizon={"nodes": 12}, transcription={"method": request.param}, solver={"print_level": 0}
    )
    ocp = make_stage(p)
    sol = ocp.solve(ocp.initial_guess())
    assert sol.success, sol.status
    return ocp, sol


def test_swing_residual_vanishes_at_collocation_points(swing) -> None:  # noqa: ANN001
    ocp, sol = swing
    d, g = ocp.dae, sol.grid
    h = g.duration / g.intervals
    r, a = collocation_residuals(d, sol, g.tau[1:] if g.method == "radau" else g.tau)
    dscale = np.maximum(d.mass_diag * d.x_scale, h * d.ode_scale)
    assert np.abs(h * r / dscale[:, None, None]).max() < 1e-6  # the NLP's scaled defects
    assert (np.abs(a) / d.alg_scale[:, None, None]).max() < 1e-6
    ce = collocation_errors(d, sol)
    assert np.all(np.isfinite(ce.per_interval)) and ce.max > 0
    info = ce.as_dict()
    assert info["max"] == ce.max and len(info["per_interval_max"]) == g.intervals
    assert info["ode"]["row"] in d.x_names


def test_swing_boundary_point(swing) -> None:  # noqa: ANN001
    """Radau: the first point's z, u (fixed by ``V(0) = R i(0)``) are in no collocation
    equation and do not change the estimate; the other schemes collocate there (interval 0)."""
    ocp, sol = swing
    z, u = sol.z.copy(), sol.u.copy()
    z[:, 0] += 3.0
    u[:, 0] += 3.0
    clean = collocation_errors(ocp.dae, sol).per_interval
    moved = collocation_errors(ocp.dae, dataclasses.replace(sol, z=z, u=u)).per_interval
    if sol.grid.method == "radau":
        np.testing.assert_array_equal(moved, clean)
    else:
        assert np.flatnonzero(moved != clean).tolist() == [0]
        assert moved[0] > clean[0] + 0.1

"""Nonuniform grids: the transcription with per-interval lengths.

* Quadrature: the weights of every scheme on a random nonuniform mesh integrate polynomials
  exactly up to the scheme's degree of exactness (Radau with d points: 2d - 2; Simpson: 3;
  trapezoidal: 1), and not one degree beyond.
* Defects: the scheme's defect matrices annihilate the exact point values of a polynomial state
  whose degree the scheme integrates exactly (Radau-d: d; Hermite-Simpson: 3; trapezoidal: 2).
* Orders: the harmonic-oscillator OCP of tests/test_swing_convergence.py (exact cost from the
  controllability Gramian) on a random mesh bisected twice keeps the orders of the objective
  (5, 4, 2) and of the collocation error estimate (tests/test_collocation_error.py).
* The grid round-trips through its saved time column (:func:`grid_from_times`), the uniform
  grid is bit for bit the old one, and :func:`interpolate_guess` from a nonuniform grid
  reproduces a polynomial.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_collocation_error import _solve as _solve_oscillator_dae
from test_swing_convergence import _oscillator_cost, _second_order_dae

from kamambare_ocp.errors import InputError
from kamambare_ocp.transcription import (
    CollocationNLP,
    Guess,
    _scheme_triplets,
    collocation_errors,
    grid_from_times,
    interpolate_guess,
    make_grid,
)

# (method, degree, quadrature exactness, polynomial degree the defects integrate exactly)
SCHEMES = [
    ("radau", 3, 4, 3),
    ("radau", 2, 2, 2),
    ("hermite_simpson", 2, 3, 3),
    ("trapezoidal", 1, 1, 2),
]


def _random_mesh(N: int, seed: int = 7) -> np.ndarray:
    lengths = np.random.default_rng(seed).uniform(0.3, 1.7, N)
    return np.r_[0.0, np.cumsum(lengths) / lengths.sum()]


def _bisect(mesh: np.ndarray) -> np.ndarray:
    mid = 0.5 * (mesh[:-1] + mesh[1:])
    return np.sort(np.r_[mesh, mid])


@pytest.mark.parametrize(("method", "degree", "exact", "_"), SCHEMES)
def test_quadrature_exact_to_the_schemes_degree(method, degree, exact, _) -> None:
    T = 2.5
    g = make_grid(method, degree, 3, T, _random_mesh(3))
    assert not g.uniform
    w = _scheme_triplets(g)[2]
    for k in range(exact + 2):
        err = abs(w @ g.t**k - T ** (k + 1) / (k + 1)) / T ** (k + 1)
        if k <= exact:
            assert err < 1e-13, (k, err)
        else:
            assert err > 1e-9, (k, err)  # one degree beyond: not exact (the test can fail)


@pytest.mark.parametrize(("method", "degree", "_", "pdeg"), SCHEMES)
def test_defects_vanish_for_exact_polynomials(method, degree, _, pdeg) -> None:
    g = make_grid(method, degree, 6, 2.0, _random_mesh(6, seed=3))
    dx, df, _w = _scheme_triplets(g)
    ncol = int(max(dx[1].max(), df[1].max())) + 1
    Dx = np.zeros((g.points, ncol))
    Df = np.zeros((g.points, ncol))
    np.add.at(Dx, (dx[0], dx[1]), dx[2])
    np.add.at(Df, (df[0], df[1]), df[2])
    c = np.random.default_rng(1).normal(size=pdeg + 1)
    x = np.polyval(c, g.t)
    xd = np.polyval(np.polyder(c), g.t)
    assert np.abs(x @ Dx - xd @ Df).max() < 1e-12
    c2 = np.r_[1.0, np.zeros(pdeg + 1)]  # degree pdeg + 1: not annihilated
    assert np.abs(np.polyval(c2, g.t) @ Dx - np.polyval(np.polyder(c2), g.t) @ Df).max() > 1e-8


def _oscillator_objective(method: str, degree: int, mesh: np.ndarray) -> float:
    dae, bnd = _second_order_dae((2 * math.pi) ** 2)
    g = make_grid(method, degree, len(mesh) - 1, 1.0, mesh)
    nlp = CollocationNLP(dae, bnd, g, solver_options={"tol": 1e-12})
    P = g.points
    sol = nlp.solve(Guess(np.vstack([g.t, np.ones(P)]), np.zeros((0, P)), np.zeros((1, P))))
    assert sol.success, sol.status
    return sol.objective


@pytest.mark.parametrize(
    ("method", "degree", "order", "N0"),
    [("radau", 3, 5, 8), ("hermite_simpson", 2, 4, 8), ("trapezoidal", 1, 2, 16)],
)
def test_objective_order_on_a_nonuniform_grid(method: str, degree: int, order: int, N0) -> None:
    exact = _oscillator_cost(2 * math.pi)
    meshes = [_random_mesh(N0)]
    for _ in range(2):
        meshes.append(_bisect(meshes[-1]))
    errs = np.array([abs(_oscillator_objective(method, degree, m) - exact) for m in meshes])
    observed = np.log2(errs[:-1] / errs[1:])
    assert np.all(observed > order - 0.3), (method, observed)


def test_error_estimate_orders_on_a_nonuniform_grid(monkeypatch) -> None:
    """Radau-3: ode = O(h^4), alg = O(h^3) per interval, on bisected random meshes."""
    import test_collocation_error as tce

    meshes = [_random_mesh(16, seed=5)]
    for _ in range(2):
        meshes.append(_bisect(meshes[-1]))
    ode, alg = [], []
    real = tce.make_grid
    for m in meshes:
        monkeypatch.setattr(tce, "make_grid", lambda me, d, N, T, _m=m: real(me, d, N, T, _m))
        dae, sol = _solve_oscillator_dae("radau", 3, len(m) - 1)
        assert not sol.grid.uniform
        ce = collocation_errors(dae, sol)
        ode.append(ce.ode.max())
        alg.append(ce.alg.max())
    assert np.all(np.log2(np.array(ode[:-1]) / ode[1:]) > 4 - 0.3), ode
    assert np.all(np.log2(np.array(alg[:-1]) / alg[1:]) > 3 - 0.3), alg


def test_grid_round_trip_and_uniform_grid_unchanged() -> None:
    for method, degree, *_ in SCHEMES:
        g = make_grid(method, degree, 9, 3.0, _random_mesh(9))
        g2 = grid_from_times(method, degree, g.t)
        np.testing.assert_array_equal(g2.t, g.t)
        np.testing.assert_allclose(g2.lengths, g.lengths, rtol=1e-14)
        assert g.lengths.sum() == pytest.approx(3.0, rel=1e-15)
        np.testing.assert_array_equal(g.boundaries, g.t[g.node_indices])
        u = make_grid(method, degree, 9, 3.0)
        m = u.per_interval
        old = np.r_[0.0, [(k + u.tau[j]) * (3.0 / 9) for k in range(9) for j in range(1, m + 1)]]
        np.testing.assert_array_equal(u.t, old)  # the uniform grid, bit for bit
        assert u.uniform and np.all(u.lengths == 3.0 / 9)
        np.testing.assert_array_equal(grid_from_times(method, degree, u.t).t, u.t)
    with pytest.raises(ValueError):
        grid_from_times("radau", 3, np.linspace(0, 1, 8))  # 7 intervals of 1 point
    with pytest.raises(ValueError):
        t = make_grid("radau", 3, 4, 1.0).t.copy()
        t[2] += 0.01
        grid_from_times("radau", 3, t)
    with pytest.raises(InputError, match="transcription.mesh"):
        make_grid("radau", 3, 3, 1.0, [0.0, 0.6, 0.5, 1.0])
    with pytest.raises(InputError, match="transcription.mesh"):
        make_grid("radau", 3, 3, 1.0, [0.0, 0.5, 1.0])


def test_interpolate_guess_from_a_nonuniform_grid() -> None:
    src = make_grid("radau", 3, 5, 2.0, _random_mesh(5))
    dst = make_grid("radau", 3, 11, 2.0, _random_mesh(11, seed=9))
    c = [0.3, -1.0, 2.0, 0.5]  # a cubic: the Lagrange interpolant through 4 points is exact
    x = np.polyval(c, src.t)[None, :]
    out = interpolate_guess(Guess(x, x, x), src, dst)
    np.testing.assert_allclose(out.x[0], np.polyval(c, dst.t), rtol=0, atol=1e-12)


def test_pushing_voltage_segments_on_a_nonuniform_grid() -> None:
    """The pushing stage's replay cuts saved voltages on the saved (nonuniform) grid."""
    from pathlib import Path

    from kamambare_ocp.replay.pushing import voltage_segments
    from kamambare_ocp.spec import load_problem

    root = Path(__file__).resolve().parents[1]
    p = load_problem(root / "problems" / "pushing_stage.yaml")
    g = make_grid("radau", 3, 6, 40.0, _random_mesh(6))
    V = np.vstack([np.polyval([0.01, -0.2, 1.0], g.t), np.cos(g.t / 7)])
    seg = voltage_segments(p, g.t, V, "collocation")
    np.testing.assert_allclose(seg.duration, g.lengths, rtol=1e-14)
    # the quadratic is reproduced inside every interval by its collocation polynomial
    k, s = 3, 0.37
    c = seg.coeffs[k]  # (nd, 3) monomial coefficients in the interval fraction
    val = c[0] @ s ** np.arange(c.shape[1])
    t = g.boundaries[k] + s * g.lengths[k]
    assert val == pytest.approx(np.polyval([0.01, -0.2, 1.0], t), rel=1e-12)
    t_bad = g.t.copy()
    t_bad[1] += 0.5
    with pytest.raises(ValueError):
        voltage_segments(p, t_bad, V, "collocation")

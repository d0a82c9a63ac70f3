"""Forward simulation of saved controls through an independent integrator (CVODES).

The controls are reconstructed the way each transcription defines them inside an interval:
Radau (LGR) -- the polynomial of degree d-1 through the d collocation points; Hermite-Simpson --
the quadratic through start, midpoint and end; trapezoidal -- linear between the nodes.  Each
interval is sub-sampled and integrated piecewise-linearly between the samples.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .transcription import lagrange_basis, make_grid


def control_samples(
    method: str, degree: int, intervals: int, duration: float, U: np.ndarray, sub: int = 8
) -> tuple[np.ndarray, np.ndarray]:
    """Fine time grid (M,) and controls (nu, M) reconstructed from point values ``U`` (nu, P)."""
    g = make_grid(method, degree, intervals, duration)
    if U.shape[1] != g.points:
        raise ValueError(
            f"expected {g.points} control samples for {method} N={intervals}, got {U.shape[1]}"
        )
    h = duration / intervals
    ts, us = [], []
    s = np.linspace(0.0, 1.0, sub + 1)
    for k in range(intervals):
        idx = g.interval_points(k)
        tau = g.tau
        if method == "radau":
            nodes, vals = tau[1:], U[:, idx[1:]]
        else:
            nodes, vals = tau, U[:, idx]
        B = lagrange_basis(nodes, s)
        seg = vals @ B.T
        start = 0 if k == 0 else 1
        ts.append((k + s[start:]) * h)
        us.append(seg[:, start:])
    return np.concatenate(ts), np.concatenate(us, axis=1)


def integrate_piecewise_linear(
    f: ca.Function, x0: np.ndarray, t: np.ndarray, U: np.ndarray, tol: float = 1e-10
) -> np.ndarray:
    """Integrate ``xdot = f(x, u)`` with ``u`` linear between samples; returns x (nx, len(t))."""
    nx = f.size1_in(0)
    nu = f.size1_in(1)
    x = ca.SX.sym("x", nx)
    p = ca.SX.sym("p", 2 * nu + 1)
    tau = ca.SX.sym("tau")
    u = p[:nu] + tau * (p[nu : 2 * nu] - p[:nu])
    F = ca.integrator(
        "sim",
        "cvodes",
        {"x": x, "p": p, "t": tau, "ode": p[-1] * f(x, u)},
        0.0,
        1.0,
        {"abstol": tol, "reltol": tol, "max_num_steps": 500000},
    )
    xs = [np.asarray(x0, float)]
    for k in range(len(t) - 1):
        r = F(x0=xs[-1], p=np.r_[U[:, k], U[:, k + 1], t[k + 1] - t[k]])
        xs.append(np.array(r["xf"]).ravel())
    return np.array(xs).T


__all__ = ["control_samples", "integrate_piecewise_linear"]

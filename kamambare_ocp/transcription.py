"""Direct collocation of a semi-explicit DAE ``E xdot = f(x, z, u, s)``, ``0 = g(x, z, u, s)``.

Three schemes share one variable layout: every *point* of the time grid carries a state, an
algebraic and a control vector, and intervals share their end points.

* ``radau`` (Legendre-Gauss-Radau / Radau IIA of degree d, order 2d-1, stiffly accurate and
  L-stable): the default, because the motor currents and the reflected rotor inertia make the
  dynamics stiff (time constants of 0.1 ms and ms against intervals of 0.4-0.6 s).
* ``hermite_simpson`` (separated form, order 4, A- but not L-stable).
* ``trapezoidal`` (order 2, A- but not L-stable: stiff modes ring from node to node).

``s = t / t_f`` is passed to every function so path constraints can depend on time.
The defects are assembled with sparse differentiation and quadrature matrices over all points,
so the NLP graph is built from one mapped evaluation of each function.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from .errors import InputError


@dataclass(frozen=True)
class DAE:
    """A semi-explicit DAE with bounds, path constraints and a Lagrange cost.

    Every function has the signature ``(x, z, u, s)``; ``x`` is ``(nx,)``, ``z`` ``(nz,)``,
    ``u`` ``(nu,)`` and ``s`` the normalised time in [0, 1].

    Attributes
    ----------
    ode
        ``f``, returns ``(nx,)``; the dynamics are ``E * xdot = f`` with ``E = mass_diag``.
    alg
        ``g``, returns ``(nz,)`` residuals that must vanish.
    path
        returns ``(nh,)`` values bounded by ``path_lb <= h <= path_ub``.
    cost
        Lagrange integrand (scalar, W for energies).
    """

    x_names: tuple[str, ...]
    z_names: tuple[str, ...]
    u_names: tuple[str, ...]
    ode: ca.Function
    alg: ca.Function
    path: ca.Function
    cost: ca.Function
    mass_diag: np.ndarray
    x_lb: np.ndarray
    x_ub: np.ndarray
    z_lb: np.ndarray
    z_ub: np.ndarray
    u_lb: np.ndarray
    u_ub: np.ndarray
    path_lb: np.ndarray
    path_ub: np.ndarray
    x_scale: np.ndarray
    z_scale: np.ndarray
    u_scale: np.ndarray
    ode_scale: np.ndarray
    alg_scale: np.ndarray
    path_scale: np.ndarray
    node_path: ca.Function | None = None
    node_path_lb: np.ndarray | None = None
    node_path_ub: np.ndarray | None = None
    node_path_scale: np.ndarray | None = None

    @property
    def nx(self) -> int:
        return len(self.x_names)

    @property
    def nz(self) -> int:
        return len(self.z_names)

    @property
    def nu(self) -> int:
        return len(self.u_names)


@dataclass(frozen=True)
class Boundary:
    """Boundary conditions.

    ``initial(x0, z0, u0) == 0`` and ``terminal(xN, zN, uN) == 0``; either may be ``None``.
    ``x0_fixed`` (nx with NaN for free entries) fixes initial states by bounds.
    """

    x0_fixed: np.ndarray
    initial: ca.Function | None = None
    initial_scale: np.ndarray | None = None
    terminal: ca.Function | None = None
    terminal_scale: np.ndarray | None = None


@dataclass
class Guess:
    """Initial guess on the point grid: arrays ``(n, P)``."""

    x: np.ndarray
    z: np.ndarray
    u: np.ndarray


@dataclass
class Grid:
    """The time grid of a transcription."""

    method: str
    degree: int
    intervals: int
    duration: float
    tau: np.ndarray  # point fractions inside an interval, starting with 0
    t: np.ndarray  # (P,) point times, s
    interval_of_point: np.ndarray  # (P,) interval index (the first point belongs to interval 0)

    @property
    def points(self) -> int:
        return len(self.t)

    @property
    def per_interval(self) -> int:
        return len(self.tau) - 1

    def interval_points(self, k: int) -> np.ndarray:
        """Indices of the points of interval ``k`` (its start point included)."""
        m = self.per_interval
        return np.arange(k * m, k * m + m + 1)

    @property
    def node_indices(self) -> np.ndarray:
        """Indices of the interval boundaries (N + 1 nodes)."""
        return np.arange(0, self.points, self.per_interval)


def _lagrange_diff_matrix(tau: np.ndarray) -> np.ndarray:
    """``D[i, j] = l_j'(tau_i)`` for the Lagrange basis on ``tau``."""
    m = len(tau)
    D = np.zeros((m, m))
    for j in range(m):
        coeff = np.array([1.0])
        for r in range(m):
            if r != j:
                coeff = np.convolve(coeff, [1.0, -tau[r]]) / (tau[j] - tau[r])
        dp = np.polyder(coeff)
        D[:, j] = np.polyval(dp, tau)
    return D


def lagrange_basis(tau: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``B[i, j] = l_j(s_i)``: interpolation weights of the points ``tau`` at ``s``."""
    B = np.ones((len(s), len(tau)))
    for j in range(len(tau)):
        for r in range(len(tau)):
            if r != j:
                B[:, j] *= (s - tau[r]) / (tau[j] - tau[r])
    return B


def make_grid(method: str, degree: int, intervals: int, duration: float) -> Grid:
    """Point layout of a scheme over ``[0, duration]`` with ``intervals`` equal intervals."""
    if method == "radau":
        tau = np.r_[0.0, np.array(ca.collocation_points(degree, "radau"))]
    elif method == "hermite_simpson":
        tau = np.array([0.0, 0.5, 1.0])
        degree = 2
    elif method == "trapezoidal":
        tau = np.array([0.0, 1.0])
        degree = 1
    else:
        raise InputError("transcription.method", f"unknown scheme {method!r}")
    h = duration / intervals
    m = len(tau) - 1
    t = [0.0]
    owner = [0]
    for k in range(intervals):
        for j in range(1, m + 1):
            t.append((k + tau[j]) * h)
            owner.append(k)
    return Grid(method, degree, intervals, duration, tau, np.array(t), np.array(owner))


def _scheme_matrices(grid: Grid) -> tuple[ca.DM, ca.DM, ca.DM]:
    """Sparse matrices over the points: defects ``= E*(X @ Dx) - F @ Df`` and quadrature ``w``."""
    P = grid.points
    N = grid.intervals
    h = grid.duration / N
    tau = grid.tau
    m = grid.per_interval
    rows_x, rows_f = [], []
    w = np.zeros(P)
    if grid.method == "radau":
        D = _lagrange_diff_matrix(tau)
        # quadrature weights of Radau IIA: integrals of the Lagrange basis on [0, 1]
        B = np.zeros(len(tau))
        for j in range(len(tau)):
            coeff = np.array([1.0])
            for r in range(len(tau)):
                if r != j:
                    coeff = np.convolve(coeff, [1.0, -tau[r]]) / (tau[j] - tau[r])
            B[j] = np.polyval(np.polyint(coeff), 1.0)
        for k in range(N):
            idx = grid.interval_points(k)
            for i in range(1, m + 1):
                cx = np.zeros(P)
                cx[idx] = D[i, :]
                cf = np.zeros(P)
                cf[idx[i]] = h
                rows_x.append(cx)
                rows_f.append(cf)
            w[idx] += h * B
    elif grid.method == "hermite_simpson":
        for k in range(N):
            a, mid, b = grid.interval_points(k)
            cx = np.zeros(P)
            cx[[a, mid, b]] = [-0.5, 1.0, -0.5]
            cf = np.zeros(P)
            cf[[a, b]] = [h / 8, -h / 8]
            rows_x.append(cx)
            rows_f.append(cf)
            cx = np.zeros(P)
            cx[[a, b]] = [-1.0, 1.0]
            cf = np.zeros(P)
            cf[[a, mid, b]] = [h / 6, 4 * h / 6, h / 6]
            rows_x.append(cx)
            rows_f.append(cf)
            w[[a, mid, b]] += [h / 6, 4 * h / 6, h / 6]
    else:  # trapezoidal
        for k in range(N):
            a, b = grid.interval_points(k)
            cx = np.zeros(P)
            cx[[a, b]] = [-1.0, 1.0]
            cf = np.zeros(P)
            cf[[a, b]] = [h / 2, h / 2]
            rows_x.append(cx)
            rows_f.append(cf)
            w[[a, b]] += [h / 2, h / 2]
    Dx = ca.DM(ca.sparsify(ca.DM(np.array(rows_x).T)))
    Df = ca.DM(ca.sparsify(ca.DM(np.array(rows_f).T)))
    return Dx, Df, ca.DM(w)


@dataclass
class Solution:
    """What one NLP solve returns (SI arrays on the point grid)."""

    grid: Grid
    x: np.ndarray
    z: np.ndarray
    u: np.ndarray
    objective: float
    success: bool
    status: str
    iterations: int
    solve_time: float
    build_time: float
    max_constraint_violation: float
    max_defect: float
    stats: dict[str, Any] = field(default_factory=dict)


class CollocationNLP:
    """The NLP of a DAE on a grid.

    Parameters
    ----------
    dae
        The dynamics, bounds and cost.
    boundary
        Boundary conditions.
    grid
        Time grid from :func:`make_grid`.
    cost_scale
        The objective is divided by this (J) inside the NLP.
    solver_options
        Extra Ipopt options.
    """

    def __init__(
        self,
        dae: DAE,
        boundary: Boundary,
        grid: Grid,
        cost_scale: float = 1.0,
        solver_options: dict[str, Any] | None = None,
    ) -> None:
        t0 = time.perf_counter()
        self.dae, self.boundary, self.grid = dae, boundary, grid
        self.cost_scale = cost_scale
        P = grid.points
        nx, nz, nu = dae.nx, dae.nz, dae.nu
        Xs = ca.SX.sym("X", nx, P)
        Zs = ca.SX.sym("Z", nz, P)
        Us = ca.SX.sym("U", nu, P)
        sx, sz, su = (ca.DM(v) for v in (dae.x_scale, dae.z_scale, dae.u_scale))
        X = ca.repmat(sx, 1, P) * Xs
        Z = ca.repmat(sz, 1, P) * Zs
        U = ca.repmat(su, 1, P) * Us
        S = ca.DM(grid.t / grid.duration).T
        F = dae.ode.map(P)(X, Z, U, S)
        G = dae.alg.map(P)(X, Z, U, S)
        H = dae.path.map(P)(X, Z, U, S)
        Lc = dae.cost.map(P)(X, Z, U, S)
        Dx, Df, w = _scheme_matrices(grid)
        E = ca.DM(dae.mass_diag)
        defect = ca.repmat(E, 1, Dx.shape[1]) * (X @ Dx) - F @ Df
        h = grid.duration / grid.intervals
        dscale = ca.DM(np.maximum(dae.mass_diag * dae.x_scale, h * dae.ode_scale))
        defect = defect / ca.repmat(dscale, 1, Dx.shape[1])
        G = G / ca.repmat(ca.DM(dae.alg_scale), 1, P)
        H = H / ca.repmat(ca.DM(dae.path_scale), 1, P)
        J = (Lc @ w) / cost_scale
        g_parts = [ca.vec(defect), ca.vec(G), ca.vec(H)]
        lbg = [np.zeros(defect.numel()), np.zeros(G.numel())]
        ubg = [np.zeros(defect.numel()), np.zeros(G.numel())]
        plb = np.repeat((dae.path_lb / dae.path_scale)[:, None], P, axis=1).ravel(order="F")
        pub = np.repeat((dae.path_ub / dae.path_scale)[:, None], P, axis=1).ravel(order="F")
        lbg.append(plb)
        ubg.append(pub)
        self._ng_eq = defect.numel() + G.numel()
        if dae.node_path is not None:
            nodes = grid.node_indices
            nn = len(nodes)
            Hn = dae.node_path.map(nn)(X[:, nodes], Z[:, nodes], U[:, nodes], S[:, nodes])
            sc = np.asarray(dae.node_path_scale, float)
            Hn = Hn / ca.repmat(ca.DM(sc), 1, nn)
            g_parts.append(ca.vec(Hn))
            lbg.append(np.repeat((dae.node_path_lb / sc)[:, None], nn, axis=1).ravel(order="F"))
            ubg.append(np.repeat((dae.node_path_ub / sc)[:, None], nn, axis=1).ravel(order="F"))
        if boundary.initial is not None:
            r = boundary.initial(X[:, 0], Z[:, 0], U[:, 0]) / ca.DM(boundary.initial_scale)
            g_parts.append(r)
            lbg.append(np.zeros(r.numel()))
            ubg.append(np.zeros(r.numel()))
        if boundary.terminal is not None:
            r = boundary.terminal(X[:, -1], Z[:, -1], U[:, -1]) / ca.DM(boundary.terminal_scale)
            g_parts.append(r)
            lbg.append(np.zeros(r.numel()))
            ubg.append(np.zeros(r.numel()))
        w_all = ca.veccat(Xs, Zs, Us)
        g_all = ca.vertcat(*g_parts)
        self.lbg = np.concatenate(lbg)
        self.ubg = np.concatenate(ubg)
        xlb = np.repeat((dae.x_lb / dae.x_scale)[:, None], P, axis=1)
        xub = np.repeat((dae.x_ub / dae.x_scale)[:, None], P, axis=1)
        fixed = ~np.isnan(boundary.x0_fixed)
        xlb[fixed, 0] = boundary.x0_fixed[fixed] / dae.x_scale[fixed]
        xub[fixed, 0] = boundary.x0_fixed[fixed] / dae.x_scale[fixed]
        zlb = np.repeat((dae.z_lb / dae.z_scale)[:, None], P, axis=1)
        zub = np.repeat((dae.z_ub / dae.z_scale)[:, None], P, axis=1)
        ulb = np.repeat((dae.u_lb / dae.u_scale)[:, None], P, axis=1)
        uub = np.repeat((dae.u_ub / dae.u_scale)[:, None], P, axis=1)
        self.lbx = np.concatenate([xlb.ravel("F"), zlb.ravel("F"), ulb.ravel("F")])
        self.ubx = np.concatenate([xub.ravel("F"), zub.ravel("F"), uub.ravel("F")])
        self._sizes = (nx * P, nz * P, nu * P)
        opts: dict[str, Any] = {
            "print_time": False,
            "ipopt": {
                "tol": 1e-8,
                "max_iter": 1000,
                "print_level": 0,
                "sb": "yes",
                "mu_strategy": "adaptive",
                "nlp_scaling_method": "gradient-based",
                "linear_solver": "mumps",
            },
        }
        if solver_options:
            opts["ipopt"].update(solver_options)
        self.solver = ca.nlpsol("ocp", "ipopt", {"x": w_all, "f": J, "g": g_all}, opts)
        # functions to evaluate unscaled defects and constraint violation afterwards
        self._defect_fn = ca.Function("defect", [w_all], [ca.vec(defect)])
        self._g_fn = ca.Function("g", [w_all], [g_all])
        self.build_time = time.perf_counter() - t0

    # ----------------------------------------------------------------------------- packing
    def pack(self, guess: Guess) -> np.ndarray:
        """Scaled decision vector from an unscaled guess."""
        d = self.dae
        xs = guess.x / d.x_scale[:, None]
        zs = guess.z / d.z_scale[:, None]
        us = guess.u / d.u_scale[:, None]
        return np.concatenate([xs.ravel("F"), zs.ravel("F"), us.ravel("F")])

    def unpack(self, w: np.ndarray) -> Guess:
        """Unscaled ``(x, z, u)`` arrays from a scaled decision vector."""
        d = self.dae
        P = self.grid.points
        a, b, _ = self._sizes
        x = w[:a].reshape((d.nx, P), order="F") * d.x_scale[:, None]
        z = w[a : a + b].reshape((d.nz, P), order="F") * d.z_scale[:, None]
        u = w[a + b :].reshape((d.nu, P), order="F") * d.u_scale[:, None]
        return Guess(x, z, u)

    # ----------------------------------------------------------------------------- solving
    def solve(self, guess: Guess) -> Solution:
        """Run Ipopt from ``guess``."""
        w0 = np.clip(self.pack(guess), self.lbx, self.ubx)
        t0 = time.perf_counter()
        res = self.solver(x0=w0, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
        solve_time = time.perf_counter() - t0
        stats = self.solver.stats()
        w = np.array(res["x"]).ravel()
        sol = self.unpack(w)
        g = np.array(self._g_fn(w)).ravel()
        viol = np.maximum(np.maximum(self.lbg - g, g - self.ubg), 0.0)
        xviol = np.maximum(np.maximum(self.lbx - w, w - self.ubx), 0.0)
        max_viol = float(max(viol.max(initial=0.0), xviol.max(initial=0.0)))
        max_defect = float(np.abs(np.array(self._defect_fn(w))).max(initial=0.0))
        return Solution(
            grid=self.grid,
            x=sol.x,
            z=sol.z,
            u=sol.u,
            objective=float(res["f"]) * self.cost_scale,
            success=bool(stats.get("success", False)),
            status=str(stats.get("return_status", "unknown")),
            iterations=int(stats.get("iter_count", -1)),
            solve_time=solve_time,
            build_time=self.build_time,
            max_constraint_violation=max_viol,
            max_defect=max_defect,
            stats={k: v for k, v in stats.items() if isinstance(v, (int, float, str, bool))},
        )


def collocation_error(dae: DAE, sol: Solution, checks: int = 4) -> float:
    """Estimate of the collocation error: the ODE residual between the points.

    In each interval, states, algebraics and controls are interpolated by the Lagrange polynomial
    through the interval's points; the residual ``E x' - f`` is evaluated at ``checks`` interior
    Gauss points and integrated.  Returns the largest integral over intervals, each state scaled
    by its ``x_scale`` (dimensionless).
    """
    g = sol.grid
    h = g.duration / g.intervals
    s_chk = np.array(ca.collocation_points(checks, "legendre"))
    wq = np.polynomial.legendre.leggauss(checks)[1] / 2
    B = lagrange_basis(g.tau, s_chk)
    Bd = lagrange_basis_derivative(g.tau, s_chk)
    worst = 0.0
    f = dae.ode
    for k in range(g.intervals):
        idx = g.interval_points(k)
        xk, zk, uk = sol.x[:, idx], sol.z[:, idx], sol.u[:, idx]
        xi = xk @ B.T
        xdi = xk @ Bd.T / h
        zi = zk @ B.T
        ui = uk @ B.T
        tot = np.zeros(dae.nx)
        for c in range(checks):
            s = (k + s_chk[c]) * h / g.duration
            fv = np.array(f(xi[:, c], zi[:, c], ui[:, c], s)).ravel()
            r = dae.mass_diag * xdi[:, c] - fv
            tot += np.abs(r) * wq[c] * h
        scale = np.maximum(dae.mass_diag * dae.x_scale, h * dae.ode_scale)
        worst = max(worst, float(np.max(tot / scale)))
    return worst


def lagrange_basis_derivative(tau: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``B[i, j] = l_j'(s_i)`` for the Lagrange basis on ``tau``."""
    B = np.zeros((len(s), len(tau)))
    for j in range(len(tau)):
        coeff = np.array([1.0])
        for r in range(len(tau)):
            if r != j:
                coeff = np.convolve(coeff, [1.0, -tau[r]]) / (tau[j] - tau[r])
        B[:, j] = np.polyval(np.polyder(coeff), s)
    return B


__all__ = [
    "DAE",
    "Boundary",
    "CollocationNLP",
    "Grid",
    "Guess",
    "Solution",
    "collocation_error",
    "lagrange_basis",
    "make_grid",
]

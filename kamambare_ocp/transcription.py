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
so the NLP graph is built from one mapped evaluation of each function; the derivatives Ipopt
needs are assembled from mapped per-point derivatives (see :class:`CollocationNLP`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from . import interrupts
from .compiled import compile_enabled, compile_functions
from .errors import InputError


@dataclass(frozen=True)
class DAE:
    """A semi-explicit DAE with bounds, path constraints and a Lagrange cost.

    Every function has the signature ``(x, z, u, s)``, or ``(x, z, u, s, p)`` when the DAE has
    NLP parameters (``p_names``); ``x`` is ``(nx,)``, ``z`` ``(nz,)``, ``u`` ``(nu,)``, ``s``
    the normalised time in [0, 1] and ``p`` ``(np,)`` values fixed during one solve and changed
    between solves without rebuilding (e.g. a continuation parameter).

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
    p_names: tuple[str, ...] = ()
    p_default: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: a name per algebraic row (``block[k]``; empty: ``alg[j]``)
    alg_names: tuple[str, ...] = ()

    @property
    def np(self) -> int:
        """Number of NLP parameters ``p`` (a fifth input of every function when > 0)."""
        return len(self.p_names)

    def args(self, p: np.ndarray | None = None) -> tuple[Any, ...]:
        """The trailing arguments of a DAE function call: ``(p,)`` when the DAE has parameters
        (``p`` or :attr:`p_default`), else ``()``."""
        if not self.p_names:
            return ()
        return (self.p_default if p is None else np.asarray(p, float),)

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

    ``initial(x0, z0, u0) == 0`` and ``terminal(xN, zN, uN) == 0`` (a fourth input ``p`` when
    the DAE has parameters); either may be ``None``.
    ``x0_fixed`` (nx with NaN for free entries) fixes initial states by bounds.
    """

    x0_fixed: np.ndarray
    initial: ca.Function | None = None
    initial_scale: np.ndarray | None = None
    terminal: ca.Function | None = None
    terminal_scale: np.ndarray | None = None


@dataclass
class Guess:
    """Initial guess on the point grid: arrays ``(n, P)``.

    ``lam_x``, ``lam_g`` (optional): multipliers of the same NLP (from a :class:`Solution`),
    passed to Ipopt as initial duals.
    """

    x: np.ndarray
    z: np.ndarray
    u: np.ndarray
    lam_x: np.ndarray | None = None
    lam_g: np.ndarray | None = None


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

    @property
    def boundaries(self) -> np.ndarray:
        """(N + 1,) interval boundaries, s (the node times)."""
        return self.t[self.node_indices]

    @property
    def uniform(self) -> bool:
        """Whether all intervals have the length ``duration / N`` (to 1e-9 relative)."""
        h = np.diff(self.boundaries)
        return bool(np.allclose(h, self.duration / self.intervals, rtol=1e-9, atol=0.0))

    @property
    def lengths(self) -> np.ndarray:
        """(N,) interval lengths ``h_k``, s (exactly ``duration / N`` on a uniform grid)."""
        if self.uniform:
            return np.full(self.intervals, self.duration / self.intervals)
        return np.diff(self.boundaries)

    @property
    def mesh(self) -> np.ndarray:
        """(N + 1,) interval boundaries as fractions of the duration (0 ... 1)."""
        return self.boundaries / self.duration

    def times(self, s: np.ndarray) -> np.ndarray:
        """(N, len(s)) times (s) of the fractions ``s`` of every interval."""
        return _interval_times(self.intervals, self.duration, self.mesh, np.asarray(s, float))


def _interval_times(N: int, duration: float, mesh: np.ndarray | None, s: np.ndarray) -> np.ndarray:
    """(N, len(s)) times of the fractions ``s`` of every interval; ``mesh`` (N + 1,) boundary
    fractions, None or uniform: ``(k + s) duration / N`` (the uniform grid's exact times)."""
    k = np.arange(N)[:, None]
    h = duration / N
    if mesh is None or np.allclose(np.diff(mesh) * N, 1.0, rtol=1e-9, atol=0.0):
        return (k + s[None, :]) * h
    b = np.asarray(mesh, float) * duration
    return b[:-1, None] + s[None, :] * np.diff(b)[:, None]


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


def _check_mesh(mesh: Any, intervals: int) -> np.ndarray:
    """``mesh`` as (N + 1,) boundary fractions from 0 to 1, strictly increasing."""
    b = np.asarray(mesh, float)
    if b.ndim != 1 or len(b) != intervals + 1:
        raise InputError("transcription.mesh", f"needs {intervals + 1} interval boundaries")
    if not np.all(np.isfinite(b)) or abs(b[0]) > 1e-12 or abs(b[-1] - 1) > 1e-12:
        raise InputError("transcription.mesh", "the boundaries must run from 0 to 1")
    if np.any(np.diff(b) <= 0):
        raise InputError("transcription.mesh", "the boundaries must increase strictly")
    b = b.copy()
    b[0], b[-1] = 0.0, 1.0
    return b


def make_grid(method: str, degree: int, intervals: int, duration: float, mesh: Any = None) -> Grid:
    """Point layout of a scheme over ``[0, duration]`` with ``intervals`` intervals.

    ``mesh``: (N + 1,) interval boundaries as fractions of the duration, from 0 to 1 (None:
    equal intervals).
    """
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
    m = len(tau) - 1
    b = None if mesh is None else _check_mesh(mesh, intervals)
    t = np.r_[0.0, _interval_times(intervals, duration, b, tau[1:]).ravel()]
    if b is not None:
        t[m::m] = b[1:] * duration  # the nodes exactly at the boundaries
    owner = np.r_[0, np.repeat(np.arange(intervals), m)]
    return Grid(method, degree, intervals, duration, tau, t, owner)


def grid_from_times(method: str, degree: int, t: np.ndarray, tol: float = 1e-9) -> Grid:
    """The grid of a scheme whose point times are ``t`` (P,), e.g. a saved time column.

    The interval boundaries are the node times; raises ``ValueError`` if ``t`` is not such a
    grid (wrong number of points, or interior points off the scheme's fractions by more than
    ``tol`` times the duration).
    """
    t = np.asarray(t, float)
    m = len(make_grid(method, degree, 1, 1.0).tau) - 1
    if t.ndim != 1 or len(t) < m + 1 or (len(t) - 1) % m or t[0] != 0.0 or t[-1] <= 0:
        raise ValueError(f"{len(t)} times are not a {method} grid from t = 0")
    N = (len(t) - 1) // m
    duration = float(t[-1])
    mesh = t[::m] / duration
    uniform = np.allclose(np.diff(mesh) * N, 1.0, rtol=1e-9, atol=0.0)
    g = make_grid(method, degree, N, duration, None if uniform else mesh)
    if np.abs(g.t - t).max() > tol * duration:
        raise ValueError(f"the times are not a {method} (degree {degree}) collocation grid")
    return g


def _scheme_triplets(
    grid: Grid,
) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...], np.ndarray]:
    """Nonzeros ``(point, column, value)`` of the defect matrices ``Dx``, ``Df`` (defects
    ``= E*(X @ Dx) - F @ Df``) and the quadrature weights ``w`` (P,)."""
    P = grid.points
    N = grid.intervals
    h = grid.lengths  # (N,) interval lengths
    tau = grid.tau
    m = grid.per_interval
    k = np.arange(N)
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
        # column k*m + (i-1): collocation at point i of interval k, over its points k*m + j
        i, j = np.meshgrid(np.arange(1, m + 1), np.arange(m + 1), indexing="ij")
        col = (k[:, None, None] * m + i[None] - 1).ravel()
        pt = (k[:, None, None] * m + j[None]).ravel()
        val = np.broadcast_to(D[1:, :][None], (N, m, m + 1)).ravel()
        dx = (pt, col, val)
        ci = np.arange(N * m)
        df = ((ci // m) * m + ci % m + 1, ci, h[ci // m])
        np.add.at(w, (k[:, None] * m + np.arange(m + 1)[None]).ravel(), (h[:, None] * B).ravel())
    elif grid.method == "hermite_simpson":
        a, mid, b = 2 * k, 2 * k + 1, 2 * k + 2
        c1, c2 = 2 * k, 2 * k + 1
        dx = (
            np.r_[a, mid, b, a, b],
            np.r_[c1, c1, c1, c2, c2],
            np.r_[
                np.full(N, -0.5),
                np.full(N, 1.0),
                np.full(N, -0.5),
                np.full(N, -1.0),
                np.full(N, 1.0),
            ],
        )
        df = (
            np.r_[a, b, a, mid, b],
            np.r_[c1, c1, c2, c2, c2],
            np.r_[h / 8, -h / 8, h / 6, 4 * h / 6, h / 6],
        )
        np.add.at(w, np.r_[a, mid, b], np.r_[h / 6, 4 * h / 6, h / 6])
    else:  # trapezoidal
        a, b = k, k + 1
        dx = (np.r_[a, b], np.r_[k, k], np.r_[np.full(N, -1.0), np.full(N, 1.0)])
        df = (np.r_[a, b], np.r_[k, k], np.r_[h / 2, h / 2])
        np.add.at(w, np.r_[a, b], np.r_[h / 2, h / 2])
    return dx, df, w


def _triplet_dm(
    nrow: int, ncol: int, rows: np.ndarray, cols: np.ndarray, vals: np.ndarray
) -> ca.DM:
    """A sparse DM from distinct triplets."""
    order = np.lexsort((rows, cols))
    rows, cols, vals = rows[order], cols[order], vals[order]
    colind = np.searchsorted(cols, np.arange(ncol + 1))
    return ca.DM(ca.Sparsity(nrow, ncol, colind.tolist(), rows.tolist()), vals.tolist())


def quadrature_weights(grid: Grid) -> np.ndarray:
    """The NLP's quadrature weights on the point grid (P,), s: ``int f dt ~ w @ f(t_p)``."""
    return _scheme_triplets(grid)[2]


def _scheme_matrices(grid: Grid) -> tuple[ca.DM, ca.DM, ca.DM]:
    """Sparse matrices over the points: defects ``= E*(X @ Dx) - F @ Df`` and quadrature ``w``."""
    dx, df, w = _scheme_triplets(grid)
    ncol = int(max(dx[1].max(), df[1].max())) + 1
    P = grid.points
    return _triplet_dm(P, ncol, *dx), _triplet_dm(P, ncol, *df), ca.DM(w)


@dataclass
class Solution:
    """What one NLP solve returns (SI arrays on the point grid).

    ``lam_x`` and ``lam_g`` are Ipopt's bound and constraint multipliers (scaled NLP), kept so a
    later solve of the same NLP can be warm-started (:class:`Guess` accepts them).
    """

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
    lam_x: np.ndarray | None = None
    lam_g: np.ndarray | None = None
    p: np.ndarray = field(default_factory=lambda: np.zeros(0))


def _triplets(sp: ca.Sparsity) -> tuple[np.ndarray, np.ndarray]:
    """Row and column of every nonzero of ``sp``, in CasADi's (column-major) nonzero order."""
    r, c = sp.get_triplet()
    return np.asarray(r, dtype=np.int64), np.asarray(c, dtype=np.int64)


class _Assembler:
    """Collects ``value[row, col] += coef * source[src]`` (and constants) and turns them into a
    sparse matrix: the CasADi sparsity, the constant map ``A`` (nnz x n_sources) and offset."""

    def __init__(self, nrow: int, ncol: int) -> None:
        self.nrow, self.ncol = nrow, ncol
        self.var: list[tuple[np.ndarray, ...]] = []
        self.const: list[tuple[np.ndarray, ...]] = []

    def add(
        self, rows: np.ndarray, cols: np.ndarray, src: np.ndarray, coef: np.ndarray | float
    ) -> None:
        rows, cols, src, coef = np.broadcast_arrays(
            np.asarray(rows, np.int64),
            np.asarray(cols, np.int64),
            np.asarray(src, np.int64),
            np.asarray(coef, float),
        )
        self.var.append((rows.ravel(), cols.ravel(), src.ravel(), coef.ravel()))

    def add_const(self, rows: np.ndarray, cols: np.ndarray, vals: np.ndarray) -> None:
        rows, cols, vals = np.broadcast_arrays(
            np.asarray(rows, np.int64), np.asarray(cols, np.int64), np.asarray(vals, float)
        )
        self.const.append((rows.ravel(), cols.ravel(), vals.ravel()))

    def build(
        self, n_sources: int, known: dict[str, np.ndarray] | None = None
    ) -> tuple[ca.Sparsity, ca.DM, np.ndarray, dict[str, np.ndarray]]:
        """The sparsity, the constant map ``A``, the offset ``b`` and their arrays (what a
        later build of the same entries may pass as ``known``: its sorting is skipped)."""
        counts = np.array([sum(len(p[0]) for p in self.var), sum(len(p[0]) for p in self.const)])
        if known is None or not _fits(known, counts, self.ncol, n_sources):
            known = self._arrays(n_sources, counts)
        rows, colind = known["rows"], known["colind"]
        sp = ca.Sparsity(self.nrow, self.ncol, colind.tolist(), rows.tolist())
        a_sp = ca.Sparsity(len(rows), n_sources, known["acolind"].tolist(), known["arow"].tolist())
        return sp, ca.DM(a_sp, known["adata"].tolist()), known["b"], known

    def _arrays(self, n_sources: int, counts: np.ndarray) -> dict[str, np.ndarray]:
        """The nonzeros in CasADi's order and ``A`` in compressed columns (duplicates summed)."""

        def cat(parts: list[tuple[np.ndarray, ...]], k: int, dtype: type) -> np.ndarray:
            return np.concatenate([p[k] for p in parts]) if parts else np.zeros(0, dtype)

        vr, vc, vs = (cat(self.var, k, np.int64) for k in range(3))
        vk = cat(self.var, 3, float)
        cr, cc = (cat(self.const, k, np.int64) for k in range(2))
        cv = cat(self.const, 2, float)
        # column-major keys: sorted unique keys are CasADi's nonzero order
        keys = np.concatenate([vc * self.nrow + vr, cc * self.nrow + cr])
        uniq, inv = np.unique(keys, return_inverse=True)
        rows = uniq % self.nrow
        cols = uniq // self.nrow
        colind = np.searchsorted(cols, np.arange(self.ncol + 1))
        nnz = len(uniq)
        iv, ic = inv[: len(vr)], inv[len(vr) :]
        # A (nnz x n_sources) in compressed columns, duplicates summed
        akey, ainv = np.unique(vs * nnz + iv, return_inverse=True)
        adata = np.bincount(ainv, weights=vk, minlength=len(akey))
        arow, acol = akey % nnz, akey // nnz
        acolind = np.searchsorted(acol, np.arange(n_sources + 1))
        b = np.bincount(ic, weights=cv, minlength=nnz) if len(ic) else np.zeros(nnz)
        small = max(nnz, n_sources, len(arow)) < 2**31  # (half the bytes to keep)
        it = np.int32 if small else np.int64
        out = {"rows": rows, "colind": colind, "arow": arow, "acolind": acolind}
        out = {k: v.astype(it) for k, v in out.items()}
        return {**out, "adata": adata, "b": b, "counts": counts}


def _fits(known: dict[str, np.ndarray], counts: np.ndarray, ncol: int, n_sources: int) -> bool:
    """Whether ``known`` arrays are those of entries of these sizes (else they are rebuilt)."""
    try:
        ok = np.array_equal(known["counts"], counts) and len(known["colind"]) == ncol + 1
        return bool(ok and len(known["acolind"]) == n_sources + 1)
    except (KeyError, TypeError):
        return False


def _compiled(fns: dict[str, ca.Function], setting: bool | None) -> tuple[dict, bool]:
    """The point functions compiled and cached (:mod:`kamambare_ocp.compiled`) when
    ``setting`` (None: the ``KAMAMBARE_OCP_COMPILE`` switch, default on) says so; the flag says
    whether they are."""
    if not compile_enabled(setting):
        return fns, False
    out = compile_functions(list(fns.values()), "collocation")
    done = any(a is not b for a, b in zip(out, fns.values(), strict=True))
    return dict(zip(fns, out, strict=True)), done


def _nz(M: ca.MX) -> ca.MX:
    """The nonzeros of an MX matrix as a column (CasADi's nonzero order)."""
    return ca.reshape(M.nz[:], M.nnz(), 1) if M.nnz() else ca.MX(0, 1)


@dataclass(frozen=True)
class _RowFunctions:
    """Scaled constraint rows ``r`` of one point and their derivatives in the point's scaled
    variables ``w`` (nw,): ``eval -> r`` (n,), ``jac -> dr/dw`` (n, nw) and ``hess`` -> the upper
    triangle of ``d2(lam . r)/dw2`` (nw, nw), with ``lam`` (n,) their last input.  The inputs
    are ``(w, s, p)`` for node path rows and ``(w, p)`` for boundary conditions."""

    eval: ca.Function
    jac: ca.Function
    hess: ca.Function
    size: int

    def functions(self) -> tuple[ca.Function, ca.Function, ca.Function]:
        return self.eval, self.jac, self.hess

    def replaced(self, fns: dict[str, ca.Function]) -> _RowFunctions:
        """The same rows with the functions of the same names taken from ``fns``."""
        return _RowFunctions(*(fns[f.name()] for f in self.functions()), self.size)


@dataclass(frozen=True)
class _PointFunctions:
    """The SX functions of one grid point, on its scaled variables ``w = [x; z; u] / scale``.

    ``eval(w, s, p) -> (F, G, H, L)``: the ODE right-hand side (nx,), the scaled algebraic
    (n_alg,) and path (n_path,) rows and the cost integrand; ``jac`` the Jacobian of
    ``[F; G; H]`` (n_out, nw); ``cost`` and ``grad`` the integrand and its dense gradient (nw,);
    ``hess(w, s, p, lam, lam_l)`` the upper triangle of the Hessian of
    ``lam . [F; G; H] + lam_l L``.  ``node``, ``initial``, ``terminal``: the node path rows and
    the boundary conditions, None when the problem has none.
    """

    eval: ca.Function
    jac: ca.Function
    cost: ca.Function
    grad: ca.Function
    hess: ca.Function
    n_alg: int
    n_path: int
    n_out: int
    node: _RowFunctions | None
    initial: _RowFunctions | None
    terminal: _RowFunctions | None

    def functions(self) -> dict[str, ca.Function]:
        """Every function by name (the order is part of the compiled library's cache key)."""
        out = {f.name(): f for f in (self.eval, self.jac, self.cost, self.grad, self.hess)}
        for rows in (self.node, self.initial, self.terminal):
            if rows:
                out.update({f.name(): f for f in rows.functions()})
        return out

    def replaced(self, fns: dict[str, ca.Function]) -> _PointFunctions:
        """The same functions taken by name from ``fns`` (e.g. their compiled versions)."""
        point = (fns[f.name()] for f in (self.eval, self.jac, self.cost, self.grad, self.hess))
        rows = (r.replaced(fns) if r else None for r in (self.node, self.initial, self.terminal))
        return _PointFunctions(*point, self.n_alg, self.n_path, self.n_out, *rows)


def _point_functions(dae: DAE, boundary: Boundary) -> _PointFunctions:
    """The per-point functions of ``dae`` and ``boundary`` on scaled variables (one SX graph
    each, differentiated symbolically here)."""
    nx, nz = dae.nx, dae.nz
    ws = ca.SX.sym("w", nx + nz + dae.nu)
    s = ca.SX.sym("s")
    ps = ca.SX.sym("p", dae.np)
    pa = (ps,) if dae.np else ()
    sx, sz, su = (np.asarray(v, float) for v in (dae.x_scale, dae.z_scale, dae.u_scale))
    xa, za, ua = ws[:nx] * ca.DM(sx), ws[nx : nx + nz] * ca.DM(sz), ws[nx + nz :] * ca.DM(su)
    Fp = dae.ode(xa, za, ua, s, *pa)
    Gp = dae.alg(xa, za, ua, s, *pa) / ca.DM(dae.alg_scale)
    Hp = dae.path(xa, za, ua, s, *pa) / ca.DM(dae.path_scale)
    Lp = dae.cost(xa, za, ua, s, *pa)
    outp = ca.vertcat(Fp, Gp, Hp)
    lam_o = ca.SX.sym("lam", outp.numel())
    lam_l = ca.SX.sym("lam_l")
    Hpt = ca.triu(ca.hessian(ca.dot(lam_o, outp) + lam_l * Lp, ws)[0])
    node = None
    if dae.node_path is not None:
        Np = dae.node_path(xa, za, ua, s, *pa) / ca.DM(np.asarray(dae.node_path_scale, float))
        node = _row_functions(Np, ("nd_eval", "nd_jac", "nd_hess"), "lam_n", [ws, s, ps], ws)

    def boundary_rows(fn: ca.Function | None, scale: Any, name: str) -> _RowFunctions | None:
        if fn is None:
            return None
        r = fn(xa, za, ua, *pa) / ca.DM(np.asarray(scale, float))
        names = (name, name + "_jac", name + "_hess")
        return _row_functions(r, names, "lam_" + name, [ws, ps], ws)

    return _PointFunctions(
        eval=ca.Function("pt_eval", [ws, s, ps], [Fp, Gp, Hp, Lp]),
        jac=ca.Function("pt_jac", [ws, s, ps], [ca.jacobian(outp, ws)]),
        cost=ca.Function("pt_cost", [ws, s, ps], [Lp]),
        grad=ca.Function("pt_grad", [ws, s, ps], [ca.densify(ca.gradient(Lp, ws))]),
        hess=ca.Function("pt_hess", [ws, s, ps, lam_o, lam_l], [Hpt]),
        n_alg=Gp.numel(),
        n_path=Hp.numel(),
        n_out=outp.numel(),
        node=node,
        initial=boundary_rows(boundary.initial, boundary.initial_scale, "initial"),
        terminal=boundary_rows(boundary.terminal, boundary.terminal_scale, "terminal"),
    )


def _row_functions(
    r: ca.SX, names: tuple[str, str, str], lam_name: str, inputs: list[ca.SX], ws: ca.SX
) -> _RowFunctions:
    """The functions (named ``names``) of the rows ``r`` of one point, of ``inputs``, and the
    Hessian's multipliers (a last input named ``lam_name``)."""
    lam = ca.SX.sym(lam_name, r.numel())
    return _RowFunctions(
        ca.Function(names[0], inputs, [r]),
        ca.Function(names[1], inputs, [ca.jacobian(r, ws)]),
        ca.Function(names[2], [*inputs, lam], [ca.triu(ca.hessian(ca.dot(lam, r), ws)[0])]),
        r.numel(),
    )


@dataclass(frozen=True)
class _Scheme:
    """The collocation scheme on a grid, for a DAE's row scaling.

    ``Dx``, ``Df`` (P, ncol) and ``w`` (P,): defects ``= E*(X @ Dx) - F @ Df`` and quadrature
    (:func:`_scheme_matrices`), with their triplets ``dx``, ``df`` and weights ``wq``;
    ``dscale`` (nx, ncol) the row scale of every defect column, ``max(E x_scale, h_k
    ode_scale)`` with ``h_k`` the length of the column's interval; ``e_sx`` (nx,) ``E x_scale``.
    """

    Dx: ca.DM
    Df: ca.DM
    w: ca.DM
    dx: tuple[np.ndarray, ...]
    df: tuple[np.ndarray, ...]
    wq: np.ndarray
    dscale: np.ndarray
    e_sx: np.ndarray

    @property
    def ncol(self) -> int:
        """Number of defect columns (collocation equations per state row)."""
        return self.Dx.shape[1]


def _scheme(dae: DAE, grid: Grid) -> _Scheme:
    """The scheme's matrices on ``grid`` and the defect row scales of ``dae``."""
    Dx_dm, Df_dm, w_dm = _scheme_matrices(grid)
    dx_t, df_t, wq = _scheme_triplets(grid)
    ncol = Dx_dm.shape[1]
    e_sx = np.asarray(dae.mass_diag, float) * np.asarray(dae.x_scale, float)
    col_h = grid.lengths[np.arange(ncol) // (ncol // grid.intervals)]
    ode_sc = np.asarray(dae.ode_scale, float)
    dscale = np.maximum(e_sx[:, None], ode_sc[:, None] * col_h[None, :])
    return _Scheme(Dx_dm, Df_dm, w_dm, dx_t, df_t, wq, dscale, e_sx)


@dataclass(frozen=True)
class _RowOffsets:
    """Where each group of constraint rows starts in ``g``: the defects (``0``), the algebraic
    rows ``alg``, the path rows ``path``, the node path rows ``node``, the initial and the
    terminal conditions; ``size`` the number of rows."""

    alg: int
    path: int
    node: int
    initial: int
    terminal: int
    size: int


def _variable_bounds(dae: DAE, boundary: Boundary, P: int) -> tuple[np.ndarray, np.ndarray]:
    """The scaled bounds ``(lbx, ubx)`` of the point-major decision vector (nw P,), the fixed
    initial states as equal bounds at point 0."""
    sx, sz, su = (np.asarray(v, float) for v in (dae.x_scale, dae.z_scale, dae.u_scale))
    xlb = np.repeat((dae.x_lb / sx)[:, None], P, axis=1)
    xub = np.repeat((dae.x_ub / sx)[:, None], P, axis=1)
    fixed = ~np.isnan(boundary.x0_fixed)
    xlb[fixed, 0] = boundary.x0_fixed[fixed] / sx[fixed]
    xub[fixed, 0] = boundary.x0_fixed[fixed] / sx[fixed]
    zlb = np.repeat((dae.z_lb / sz)[:, None], P, axis=1)
    zub = np.repeat((dae.z_ub / sz)[:, None], P, axis=1)
    ulb = np.repeat((dae.u_lb / su)[:, None], P, axis=1)
    uub = np.repeat((dae.u_ub / su)[:, None], P, axis=1)
    return np.vstack([xlb, zlb, ulb]).ravel("F"), np.vstack([xub, zub, uub]).ravel("F")


def _ipopt_options(solver_options: dict[str, Any] | None) -> dict[str, Any]:
    """The default Ipopt options updated by ``solver_options``."""
    out: dict[str, Any] = {
        "tol": 1e-8,
        "max_iter": 1000,
        "print_level": 0,
        "sb": "yes",
        "mu_strategy": "adaptive",
        "nlp_scaling_method": "gradient-based",
        "linear_solver": "mumps",
    }
    out.update(solver_options or {})
    return out


class _Scatter:
    """A sparse NLP matrix whose nonzeros are (sums of) nonzeros of mapped per-point derivative
    blocks, scattered by a constant matrix (:class:`_Assembler`)."""

    def __init__(self, nrow: int, ncol: int) -> None:
        self.asm = _Assembler(nrow, ncol)
        self.sources: list[ca.MX] = []
        self.n_sources = 0

    def source(self, block: ca.MX, n: int) -> int:
        """Register the ``n`` nonzeros of ``block`` as sources; the index of the first."""
        first = self.n_sources
        self.sources.append(_nz(block))
        self.n_sources += n
        return first

    def add(
        self, block: ca.MX, sp: ca.Sparsity, row0: np.ndarray, col0: np.ndarray, copies: int
    ) -> None:
        """``block``: ``copies`` blocks of sparsity ``sp`` side by side; entry ``(r, c)`` of
        copy ``k`` goes to ``(row0[k] + r, col0[k] + c)``.  Empty blocks are skipped."""
        r_, c_ = _triplets(sp)
        if not len(r_):
            return
        k = np.arange(copies)
        first = self.source(block, len(r_) * copies)
        self.asm.add(
            np.asarray(row0)[:, None] + r_[None, :],
            np.asarray(col0)[:, None] + c_[None, :],
            first + k[:, None] * len(r_) + np.arange(len(r_))[None, :],
            1.0,
        )

    def matrix(
        self, constant: bool, known: dict[str, np.ndarray] | None = None
    ) -> tuple[ca.MX, ca.Sparsity, dict[str, np.ndarray]]:
        """The matrix, its sparsity and its structure's arrays; ``constant``: with the
        constant nonzeros (:meth:`_Assembler.add_const`); ``known``: the arrays of an earlier
        build of the same matrix (:meth:`_Assembler.build`)."""
        sp, A, b, arrays = self.asm.build(self.n_sources, known)
        nz = ca.mtimes(A, ca.vertcat(*self.sources))
        return ca.MX(sp, nz + ca.DM(b.tolist()) if constant else nz), sp, arrays  # (a list: faster)


class _NLPGraph:
    """The MX graph of the NLP over the point-major decision vector ``W`` (nw P,) and the
    parameters ``Pm`` (np,): constraints, objective and the derivatives Ipopt gets.

    Every nonlinear term is a mapped evaluation of a per-point function
    (:class:`_PointFunctions`) over the points (or the nodes); the derivatives scatter the
    nonzeros of mapped per-point derivatives through constant sparse matrices (:class:`_Scatter`).
    """

    def __init__(
        self,
        dae: DAE,
        grid: Grid,
        fns: _PointFunctions,
        cost_scale: float,
        parallel: int,
        known: dict[str, Any] | None = None,
    ) -> None:
        self.fns, self.sch = fns, _scheme(dae, grid)
        #: the scatter matrices' arrays (``jac``, ``hess``): as built, and as given by an
        #: earlier build of this NLP (:meth:`_Assembler.build`)
        self.structure: dict[str, Any] = {}
        self.known = known or {}
        self.cost_scale, self.parallel = cost_scale, parallel
        self.nx, self.P = dae.nx, grid.points
        self.nw = dae.nx + dae.nz + dae.nu
        self.nodes = grid.node_indices
        self.W = ca.MX.sym("w", self.nw * self.P)
        self.Pm = ca.MX.sym("p", dae.np)
        self.Wm = ca.reshape(self.W, self.nw, self.P)
        self.S = ca.DM(grid.t / grid.duration).T

    def mapped(self, f: ca.Function, n: int) -> ca.Function:
        """``f`` mapped over ``n`` columns (threads when ``parallel > 1``)."""
        if self.parallel > 1 and n > 1:
            return f.map(n, "thread", self.parallel)
        return f.map(n)

    def at_points(self, f: ca.Function, *extra: Any) -> Any:
        """``f(w_p, s_p, p, *extra)`` at every point, the columns side by side."""
        return self.mapped(f, self.P)(self.Wm, self.S, self.Pm, *extra)

    def at_nodes(self, f: ca.Function, *extra: Any) -> Any:
        """``f(w_p, s_p, p, *extra)`` at the interval boundaries (N + 1 columns)."""
        n = len(self.nodes)
        return self.mapped(f, n)(self.Wm[:, self.nodes], self.S[:, self.nodes], self.Pm, *extra)

    def constraints(self, dae: DAE) -> tuple[np.ndarray, np.ndarray]:
        """Build the scaled constraints :attr:`g` (ng,), the defects :attr:`defect` (nx, ncol),
        the objective :attr:`objective` and the row groups :attr:`rows`; returns the bounds
        ``(lbg, ubg)`` of ``g``."""
        f, sch, P = self.fns, self.sch, self.P
        F, G, H, _ = self.at_points(f.eval)
        lin = ca.DM(sch.e_sx[:, None] / sch.dscale)
        self.defect = lin * (self.Wm[: self.nx, :] @ sch.Dx) - (F @ sch.Df) / ca.DM(sch.dscale)
        self.objective = (self.at_points(f.cost) @ sch.w) / self.cost_scale
        parts = [ca.vec(self.defect), ca.vec(G), ca.vec(H)]
        n_eq = self.nx * sch.ncol + f.n_alg * P
        lbg = [np.zeros(n_eq), np.tile(dae.path_lb / dae.path_scale, P)]
        ubg = [np.zeros(n_eq), np.tile(dae.path_ub / dae.path_scale, P)]
        if f.node:
            sc = np.asarray(dae.node_path_scale, float)
            parts.append(ca.vec(self.at_nodes(f.node.eval)))
            lbg.append(np.tile(np.asarray(dae.node_path_lb) / sc, len(self.nodes)))
            ubg.append(np.tile(np.asarray(dae.node_path_ub) / sc, len(self.nodes)))
        for rows, p in ((f.initial, 0), (f.terminal, P - 1)):
            if rows:
                parts.append(rows.eval(self.Wm[:, p], self.Pm))
                lbg.append(np.zeros(rows.size))
                ubg.append(np.zeros(rows.size))
        self.g = ca.vertcat(*parts)
        node = n_eq + f.n_path * P
        initial = node + (f.node.size * len(self.nodes) if f.node else 0)
        terminal = initial + (f.initial.size if f.initial else 0)
        self.rows = _RowOffsets(self.nx * sch.ncol, n_eq, node, initial, terminal, self.g.numel())
        return np.concatenate(lbg), np.concatenate(ubg)

    def constraint_jacobian(self) -> ca.Function:
        """``jac_g(x, p) -> (g, jac_g_x)``; sets :attr:`jac_sparsity`."""
        f, P, nw, rows = self.fns, self.P, self.nw, self.rows
        Jo = self.at_points(f.jac)
        rb, cb = _triplets(f.jac.sparsity_out(0))
        jac = _Scatter(rows.size, nw * P)
        self._defect_jacobian(jac.asm, rb, cb)
        # algebraic equations and path constraints: one block per point
        e, pts = np.arange(len(rb)), np.arange(P)
        blocks = ((self.nx, self.nx + f.n_alg, rows.alg), (self.nx + f.n_alg, f.n_out, rows.path))
        for lo, hi, off in blocks:
            m = (rb >= lo) & (rb < hi)
            if m.any():
                jac.asm.add(
                    off + pts[:, None] * (hi - lo) + (rb[m] - lo)[None, :],
                    pts[:, None] * nw + cb[m][None, :],
                    pts[:, None] * len(rb) + e[m][None, :],
                    1.0,
                )
        jac.source(Jo, len(rb) * P)
        if f.node:
            k = np.arange(len(self.nodes))
            row0, col0 = rows.node + k * f.node.size, self.nodes * nw
            jac.add(self.at_nodes(f.node.jac), f.node.jac.sparsity_out(0), row0, col0, len(k))
        for b, off, p in ((f.initial, rows.initial, 0), (f.terminal, rows.terminal, P - 1)):
            if b:
                block = b.jac(self.Wm[:, p], self.Pm)
                jac.add(block, b.jac.sparsity_out(0), [off], [p * nw], 1)
        J, self.jac_sparsity, self.structure["jac"] = jac.matrix(True, self.known.get("jac"))
        return ca.Function("jac_g", [self.W, self.Pm], [self.g, J], ["x", "p"], ["g", "jac_g_x"])

    def _defect_jacobian(self, asm: _Assembler, rb: np.ndarray, cb: np.ndarray) -> None:
        """The defects' rows of the Jacobian: ``-Df[p, c] / dscale * dF_p/dw_p`` (from the
        nonzeros ``(rb, cb)`` of the mapped point Jacobian, the first sources) plus the constant
        ``E x_scale Dx / dscale``."""
        nx, nw, sch = self.nx, self.nw, self.sch
        nbJ = len(rb)
        fF = rb < nx
        pp, cc, vals = sch.df
        rF, cF, eF = rb[fF], cb[fF], np.arange(nbJ)[fF]
        asm.add(
            cc[:, None] * nx + rF[None, :],
            pp[:, None] * nw + cF[None, :],
            pp[:, None] * nbJ + eF[None, :],
            -vals[:, None] / sch.dscale[rF[None, :], cc[:, None]],
        )
        pp, cc, vals = sch.dx
        a = np.arange(nx)
        asm.add_const(
            cc[:, None] * nx + a[None, :],
            pp[:, None] * nw + a[None, :],
            vals[:, None] * (sch.e_sx[None, :] / sch.dscale[a[None, :], cc[:, None]]),
        )

    def objective_gradient(self) -> ca.Function:
        """``grad_f(x, p) -> (f, grad_f_x)``: the quadrature of the per-point gradients."""
        gL = self.at_points(self.fns.grad)
        wq = ca.repmat(ca.DM(self.sch.wq).T / self.cost_scale, self.nw, 1)
        grad = ca.vec(gL * wq)
        return ca.Function(
            "grad_f", [self.W, self.Pm], [self.objective, grad], ["x", "p"], ["f", "grad_f_x"]
        )

    def lagrangian_hessian(self) -> ca.Function:
        """``hess_lag(x, p, lam_f, lam_g)``: the upper triangle of the Hessian of the
        Lagrangian; sets :attr:`hess_sparsity`.  The defects' multipliers reach the points
        through ``Df`` (the constant part of the defects has no curvature)."""
        f, P, nw, rows, sch = self.fns, self.P, self.nw, self.rows, self.sch
        lam_f = ca.MX.sym("lam_f")
        lam_g = ca.MX.sym("lam_g", rows.size)
        lamD = ca.reshape(lam_g[: rows.alg], self.nx, sch.ncol) / ca.DM(sch.dscale)
        mu_G = ca.reshape(lam_g[rows.alg : rows.path], f.n_alg, P)
        mu_H = ca.reshape(lam_g[rows.path : rows.node], f.n_path, P)
        mu = ca.vertcat(-(lamD @ sch.Df.T), mu_G, mu_H)
        mu_L = lam_f * ca.DM(sch.wq).T / self.cost_scale
        hess = _Scatter(nw * P, nw * P)
        pts = np.arange(P) * nw
        hess.add(self.at_points(f.hess, mu, mu_L), f.hess.sparsity_out(0), pts, pts, P)
        if f.node:
            lamN = ca.reshape(lam_g[rows.node : rows.initial], f.node.size, len(self.nodes))
            first = self.nodes * nw
            block = self.at_nodes(f.node.hess, lamN)
            hess.add(block, f.node.hess.sparsity_out(0), first, first, len(self.nodes))
        for b, off, p in ((f.initial, rows.initial, 0), (f.terminal, rows.terminal, P - 1)):
            if b:
                block = b.hess(self.Wm[:, p], self.Pm, lam_g[off : off + b.size])
                hess.add(block, b.hess.sparsity_out(0), [p * nw], [p * nw], 1)
        H, self.hess_sparsity, self.structure["hess"] = hess.matrix(False, self.known.get("hess"))
        return ca.Function(
            "hess_lag",
            [self.W, self.Pm, lam_f, lam_g],
            [H],
            ["x", "p", "lam_f", "lam_g"],
            ["triu_hess_gamma_x_x"],
        )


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
    parallel
        Threads for the mapped per-point evaluations (1: serial; ignored when compiled).
    compile
        Compile the per-point functions to C, cached on disk (:mod:`kamambare_ocp.compiled`);
        None: the ``KAMAMBARE_OCP_COMPILE`` switch (default on).  Falls back to the
        uncompiled functions without a compiler; :attr:`compiled` says which ran.
    like
        An NLP of the same ``dae`` and ``boundary`` (the same objects) on another grid: its
        per-point functions are reused (no code generation, no cache look-up).
    functions
        The per-point functions of ``dae`` and ``boundary`` and whether they are compiled
        (:attr:`point_functions`, :attr:`compiled` of an NLP of them, e.g. from
        :mod:`kamambare_ocp.model_cache`): used as they are.
    structure
        :attr:`structure` of an NLP of the same functions on the same grid: the scatter
        matrices' arrays, not sorted again (ignored where their sizes do not fit).

    Construction
    ------------
    The decision vector is point-major: point ``p`` holds the scaled ``[x_p; z_p; u_p]``.
    Every nonlinear function depends on one point only, so the constraint Jacobian and the
    Hessian of the Lagrangian are assembled *here* from per-point derivatives: one SX
    Jacobian and one SX Hessian of the point functions (:func:`_point_functions`, a few
    thousand instructions), mapped over the points, and a constant sparse matrix that scatters
    (and, for the defects, combines with the quadrature matrix) their nonzeros into the NLP's
    (:class:`_NLPGraph`).  Ipopt gets these as ``jac_g``, ``hess_lag`` and ``grad_f``; CasADi
    never differentiates the whole NLP graph, which is what made the construction slow.

    Parameters ``p`` of the DAE (``dae.p_names``) are parameters of the NLP: their values
    (:attr:`p_value`, :meth:`set_parameter`) change between solves without a rebuild, as do the
    variable bounds :attr:`lbx`, :attr:`ubx` (point-major, scaled).
    """

    #: number of NLPs constructed in this process (tests count rebuilds with it)
    constructions: int = 0

    def __init__(
        self,
        dae: DAE,
        boundary: Boundary,
        grid: Grid,
        cost_scale: float = 1.0,
        solver_options: dict[str, Any] | None = None,
        *,
        parallel: int = 1,
        compile: bool | None = None,
        like: CollocationNLP | None = None,
        functions: tuple[_PointFunctions, bool] | None = None,
        structure: dict[str, Any] | None = None,
    ) -> None:
        t0 = time.perf_counter()
        CollocationNLP.constructions += 1
        self.dae, self.boundary, self.grid = dae, boundary, grid
        self.cost_scale = cost_scale
        self._nw = dae.nx + dae.nz + dae.nu
        self._w_scale = np.r_[dae.x_scale, dae.z_scale, dae.u_scale].astype(float)
        self.p_value = np.array(dae.p_default, float).reshape(dae.np)
        if like is not None and like.dae is dae and like.boundary is boundary:
            point_fns, self.compiled = like.point_functions, like.compiled  # the same DAE
        elif functions is not None:
            point_fns, self.compiled = functions
        else:
            point_fns = _point_functions(dae, boundary)
            fns, self.compiled = _compiled(point_fns.functions(), compile)
            point_fns = point_fns.replaced(fns)
        #: the per-point functions (compiled when :attr:`compiled`), shared by an NLP ``like`` it
        self.point_functions = point_fns
        if self.compiled:
            parallel = 1  # the thread map is slower than one thread on compiled functions
        graph = _NLPGraph(dae, grid, point_fns, cost_scale, parallel, structure)
        self.lbg, self.ubg = graph.constraints(dae)
        #: where each group of rows starts in ``g``, and the defects' row scales (nx, ncol):
        #: what moves multipliers onto another mesh (:func:`kamambare_ocp.mesh.interpolate_duals`)
        self.rows, self.defect_scale = graph.rows, graph.sch.dscale
        self._fns = {
            "f": (graph.W, graph.objective),
            "jac_g": graph.constraint_jacobian(),
            "hess_lag": graph.lagrangian_hessian(),
            "grad_f": graph.objective_gradient(),
        }
        self.jac_sparsity, self.hess_sparsity = graph.jac_sparsity, graph.hess_sparsity
        #: the scatter matrices' arrays (what a later build of this NLP may pass as ``structure``)
        self.structure = graph.structure
        self.lbx, self.ubx = _variable_bounds(dae, boundary, grid.points)
        self._nlp = {"x": graph.W, "p": graph.Pm, "f": graph.objective, "g": graph.g}
        self._base_options = _ipopt_options(solver_options)
        self._solvers: dict[str, ca.Function] = {}
        self.solver = self._solver(None)
        self._defect_fn = ca.Function("defect", [graph.W, graph.Pm], [ca.vec(graph.defect)])
        self._g_fn = ca.Function("g", [graph.W, graph.Pm], [graph.g])
        self.build_time = time.perf_counter() - t0

    # ----------------------------------------------------------------------------- parameters
    def set_parameter(self, name: str, value: float | np.ndarray) -> None:
        """Set the NLP parameter ``name`` (one of ``dae.p_names``, or a block prefix
        ``name[k]``) for the following solves; nothing is rebuilt."""
        names = self.dae.p_names
        if name in names:
            self.p_value[names.index(name)] = float(np.asarray(value))
            return
        idx = [k for k, n in enumerate(names) if n.startswith(name + "[")]
        if not idx:
            raise KeyError(f"no NLP parameter {name!r} (parameters: {list(names)})")
        self.p_value[idx] = np.broadcast_to(np.asarray(value, float), (len(idx),))

    def parameter(self, name: str) -> float:
        """The current value of the scalar NLP parameter ``name``."""
        return float(self.p_value[self.dae.p_names.index(name)])

    # ----------------------------------------------------------------------------- solvers
    def _solver(self, options: dict[str, Any] | None) -> ca.Function:
        """The Ipopt instance for the base options updated by ``options`` (cached)."""
        ipopt = dict(self._base_options)
        ipopt.update(options or {})
        key = repr(sorted(ipopt.items()))
        if key not in self._solvers:
            opts = {
                "print_time": False,
                # no derivative of the NLP graph: compiled functions have none, and Ipopt gets
                # every derivative it needs from the functions below
                "no_nlp_grad": True,
                "calc_lam_p": False,  # (needs that derivative; no caller uses lam_p)
                "ipopt": ipopt,
                "jac_g": self._fns["jac_g"],
                "hess_lag": self._fns["hess_lag"],
                "grad_f": self._fns["grad_f"],
            }
            self._solvers[key] = ca.nlpsol("ocp", "ipopt", self._nlp, opts)
        return self._solvers[key]

    @property
    def options(self) -> dict[str, Any]:
        """The Ipopt options of :attr:`solver`."""
        return dict(self._base_options)

    # ----------------------------------------------------------------------------- packing
    def pack(self, guess: Guess) -> np.ndarray:
        """Scaled decision vector from an unscaled guess."""
        d = self.dae
        xs = guess.x / d.x_scale[:, None]
        zs = guess.z / d.z_scale[:, None]
        us = guess.u / d.u_scale[:, None]
        return np.vstack([xs, zs, us]).ravel("F")

    def unpack(self, w: np.ndarray) -> Guess:
        """Unscaled ``(x, z, u)`` arrays from a scaled decision vector."""
        d = self.dae
        P = self.grid.points
        Wm = np.asarray(w, float).reshape((self._nw, P), order="F") * self._w_scale[:, None]
        nx, nz = d.nx, d.nz
        return Guess(Wm[:nx], Wm[nx : nx + nz], Wm[nx + nz :])

    # ----------------------------------------------------------------------------- solving
    def solve(self, guess: Guess, options: dict[str, Any] | None = None) -> Solution:
        """Run Ipopt from ``guess``.

        ``options`` update the Ipopt options for this solve (a solver with them is created once
        and cached; the derivative functions are shared).  If the guess carries multipliers
        (``lam_x``, ``lam_g`` from an earlier :class:`Solution` of this NLP) they are passed as
        the initial duals, for ``warm_start_init_point``.
        """
        solver = self._solver(options)
        w0 = np.clip(self.pack(guess), self.lbx, self.ubx)
        args: dict[str, Any] = {
            "x0": w0,
            "lbx": self.lbx,
            "ubx": self.ubx,
            "lbg": self.lbg,
            "ubg": self.ubg,
            "p": self.p_value,
        }
        if getattr(guess, "lam_x", None) is not None:
            args["lam_x0"] = guess.lam_x
        if getattr(guess, "lam_g", None) is not None:
            args["lam_g0"] = guess.lam_g
        t0 = time.perf_counter()
        res = solver(**args)
        interrupts.check("the Ipopt solve")  # issue 16: an interrupt is no failed solve
        solve_time = time.perf_counter() - t0
        stats = solver.stats()
        w = np.array(res["x"]).ravel()
        sol = self.unpack(w)
        g = np.array(self._g_fn(w, self.p_value)).ravel()
        viol = np.maximum(np.maximum(self.lbg - g, g - self.ubg), 0.0)
        xviol = np.maximum(np.maximum(self.lbx - w, w - self.ubx), 0.0)
        max_viol = float(max(viol.max(initial=0.0), xviol.max(initial=0.0)))
        max_defect = float(np.abs(np.array(self._defect_fn(w, self.p_value))).max(initial=0.0))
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
            lam_x=np.array(res["lam_x"]).ravel(),
            lam_g=np.array(res["lam_g"]).ravel(),
            p=self.p_value.copy(),
        )


def interpolate_guess(sol: Solution | Guess, source: Grid, target: Grid) -> Guess:
    """A guess on ``target`` from a solution (or guess) on ``source``.

    Inside each source interval the point values are interpolated by the Lagrange polynomial
    through the interval's points (the collocation polynomial for the states); times beyond the
    last interval use the last one.  Multipliers are not carried over.
    """
    ts = target.t * (source.duration / target.duration)
    if source.uniform:
        h = source.duration / source.intervals
        k = np.minimum((ts / h).astype(int), source.intervals - 1)
        s = ts / h - k
    else:
        b, hk = source.boundaries, source.lengths
        k = np.clip(np.searchsorted(b, ts, side="right") - 1, 0, source.intervals - 1)
        s = (ts - b[k]) / hk[k]
    out = []
    for arr in (sol.x, sol.z, sol.u):
        res = np.zeros((arr.shape[0], target.points))
        for kk in np.unique(k):
            sel = k == kk
            idx = source.interval_points(int(kk))
            B = lagrange_basis(source.tau, s[sel])
            res[:, sel] = arr[:, idx] @ B.T
        out.append(res)
    return Guess(*out)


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


def _error_bases(grid: Grid, s: np.ndarray) -> dict[str, np.ndarray]:
    """Weights of one interval's point values (columns: its ``m + 1`` points) at the interval
    fractions ``s``, for the continuous trajectory of :func:`collocation_errors`.

    ``x(s) = X @ bx.T + (h F / E) @ bf.T`` and ``E x'(s) = E X @ bdx.T / h + F @ bdf.T`` for the
    rows with ``E > 0`` (``X``, ``F``: states and dynamics at the points); ``x_alg(s) = X @ bl.T``
    for rows with ``E = 0`` (their ``E x'`` is zero); ``z(s), u(s) = Z @ bzu.T``.
    """
    tau = grid.tau
    n, m = len(s), grid.per_interval
    zero = np.zeros((n, m + 1))
    bl = lagrange_basis(tau, s)
    if grid.method == "radau":
        bzu = np.zeros((n, m + 1))
        bzu[:, 1:] = lagrange_basis(tau[1:], s)  # the collocation points only
        return {
            "bx": bl,
            "bdx": lagrange_basis_derivative(tau, s),
            "bf": zero,
            "bdf": zero,
            "bl": bl,
            "bzu": bzu,
        }
    if grid.method == "hermite_simpson":
        # cubic Hermite through (x, f / E) at both ends; columns (start, midpoint, end)
        nil = np.zeros(n)
        bx = np.column_stack([2 * s**3 - 3 * s**2 + 1, nil, -2 * s**3 + 3 * s**2])
        bdx = np.column_stack([6 * s**2 - 6 * s, nil, -6 * s**2 + 6 * s])
        bf = np.column_stack([s**3 - 2 * s**2 + s, nil, s**3 - s**2])
        bdf = np.column_stack([3 * s**2 - 4 * s + 1, nil, 3 * s**2 - 2 * s])
        return {"bx": bx, "bdx": bdx, "bf": bf, "bdf": bdf, "bl": bl, "bzu": bl}
    # trapezoidal: x' linear between f_k / E and f_k+1 / E, x(0) = x_k
    bx = np.column_stack([np.ones(n), np.zeros(n)])
    bf = np.column_stack([s - s**2 / 2, s**2 / 2])
    bdf = np.column_stack([1 - s, s])
    return {"bx": bx, "bdx": zero, "bf": bf, "bdf": bdf, "bl": bl, "bzu": bl}


@dataclass(frozen=True)
class CollocationErrors:
    """Per-interval collocation error estimates of a solution (see :func:`collocation_errors`).

    ``ode[i, k]``: the integrated, scaled ODE residual of state row ``i`` on interval ``k``;
    ``alg[j, k]``: the largest scaled algebraic residual of row ``j`` on interval ``k``.
    Both are dimensionless.

    The continuous trajectory
        On interval ``k`` (length ``h``) the solution is the scheme's own trajectory:

        * ``x_k(t)``, the scheme's state polynomial: Radau, the degree-d Lagrange polynomial
          through the interval's start point and its d collocation points; Hermite-Simpson, the
          cubic Hermite polynomial through ``(x, f/E)`` at both ends (it passes through the
          midpoint where the defects hold); trapezoidal, the quadratic with ``x(t_k) = x_k`` and
          ``x'`` linear between ``f_k/E`` and ``f_k+1/E`` (it ends at ``x_k+1``).  Rows with
          ``E = 0`` (Hermite-Simpson, trapezoidal) use the Lagrange polynomial through the points.
        * ``z_k(t), u_k(t)``, the polynomial through the points where the scheme evaluates the
          dynamics of that interval: Radau, its d collocation points only (degree d - 1).  The
          start point is *not* one: its ``z, u`` are the previous interval's last collocation
          point, and at ``t = 0`` they enter no collocation equation at all (only boundary
          conditions), so a polynomial through it measures that kink, not the error.
          Hermite-Simpson: the quadratic through start, midpoint and end; trapezoidal: linear.

    The residuals and the measure
        ``r(t) = E x_k'(t) - f(x_k, z_k, u_k, t/t_f)`` (zero at the collocation points) and
        ``a(t) = g(x_k, z_k, u_k, t/t_f)``.  For state row ``i`` and algebraic row ``j``::

            ode[i, k] = (int_k |r_i(t)| dt + E_i gap_i) / max(E_i x_scale_i, h ode_scale_i)
            alg[j, k] = max over interval k of |a_j(t)| / alg_scale_j

        dimensionless, in the row scaling of the NLP's defects and algebraic constraints.
        ``gap`` is the largest ``|x_k(t_p) - x_p|`` over the interval's stored points: zero for
        Radau (its polynomial interpolates them), the state defect at the midpoint
        (Hermite-Simpson) or the end (trapezoidal) otherwise -- at the solver's tolerance after
        a converged solve, but a stored state the trajectory misses is not left unseen.
        ``x_k`` solves ``E x' = f(x, z_k, u_k) + r`` exactly, so the ODE driven by ``z_k, u_k``
        from ``x_k(t_k)`` stays within ``int |r| dt / E`` of ``x_k`` on the interval (to leading
        order in h): where ``E x_scale >= h ode_scale`` (positions and rates), ``ode`` is that
        absolute local state error in units of ``x_scale`` -- Betts' relative local error with
        the designer's scales instead of ``1 + max|x|``.  On fast rows (``E x_scale <
        h ode_scale``, e.g. motor currents with ``L/R << h``) the row relaxes within the
        interval, the error is ~ ``|r| / (df/dx)`` instead, and ``ode`` is the interval mean of
        ``|r| / ode_scale``.  An algebraic residual is not integrated: it maps pointwise to an
        error in ``z``.

    Orders
        For a smooth solution, ``E x_k'`` is a polynomial of degree q - 1 that equals ``f``
        along the trajectory at q points and ``z_k, u_k`` interpolate at q points, so ``r`` and
        ``a`` are interpolation errors, O(h^q) pointwise, with q = d (Radau of degree d), 3
        (Hermite-Simpson), 2 (trapezoidal); hence ``ode = O(h^(q+1))`` (Radau-3: h^4) and
        ``alg = O(h^q)`` (Radau-3: h^3).  These are the errors of the trajectory *between* the
        points (what a simulation with the interpolated controls sees), lower than the
        superconvergent node orders (2d - 1, 4, 2).
    """

    grid: Grid
    x_names: tuple[str, ...]
    ode: np.ndarray  # (nx, N)
    alg: np.ndarray  # (ng, N)
    alg_names: tuple[str, ...] = ()  # a name per algebraic row (empty: ``alg[j]``)

    @property
    def ode_per_interval(self) -> np.ndarray:
        """(N,) largest ODE error over the state rows."""
        return self.ode.max(axis=0, initial=0.0)

    @property
    def alg_per_interval(self) -> np.ndarray:
        """(N,) largest algebraic residual over the algebraic rows."""
        return self.alg.max(axis=0, initial=0.0)

    @property
    def per_interval(self) -> np.ndarray:
        """(N,) the larger of the two, per interval."""
        return np.maximum(self.ode_per_interval, self.alg_per_interval)

    @property
    def max(self) -> float:
        """The estimate: the largest per-interval value."""
        return float(self.per_interval.max(initial=0.0))

    def as_dict(self) -> dict[str, Any]:
        """A JSON-ready summary: both maxima, where they occur, the per-interval maxima."""
        b = self.grid.boundaries
        out: dict[str, Any] = {
            "definition": (
                "per interval, (int |E x' - f| dt + E |state gap|) / max(E x_scale, h ode_scale)"
                " (state rows) and max |g| / alg_scale (algebraic rows) between the collocation "
                "points, on the scheme's own trajectory, z and u through the collocation points "
                "only (kamambare_ocp.transcription.collocation_errors)"
            ),
            "max": self.max,
            "worst_interval": int(np.argmax(self.per_interval)),
        }
        k = out["worst_interval"]
        out["worst_interval_time_s"] = [float(b[k]), float(b[k + 1])]
        for key, arr, names in (
            ("ode", self.ode, self.x_names),
            ("algebraic", self.alg, self.alg_names or _indexed("alg", self.alg.shape[0])),
        ):
            if arr.size:
                i, kk = np.unravel_index(int(np.argmax(arr)), arr.shape)
                out[key] = {"max": float(arr[i, kk]), "row": names[i], "interval": int(kk)}
            else:
                out[key] = {"max": 0.0, "row": None, "interval": None}
        out["per_interval_max"] = [float(v) for v in self.per_interval]
        return out


def _indexed(name: str, n: int) -> tuple[str, ...]:
    return tuple(f"{name}[{j}]" for j in range(n))


def collocation_errors(dae: DAE, sol: Solution, checks: int = 4) -> CollocationErrors:
    """Per-interval estimates of the discretisation error of a collocation solution.

    The trajectory, the residuals, the measure and its orders are those of
    :class:`CollocationErrors`.

    Evaluation
        ``checks`` Gauss-Legendre points on each sub-interval between consecutive zeros of
        ``r`` (Radau ``[0, tau_1], ..., [tau_d-1, 1]``; Hermite-Simpson ``[0, 1/2], [1/2, 1]``;
        trapezoidal ``[0, 1]``), where ``|r|`` is smooth, so its quadrature is accurate; the
        algebraic maximum is over the same points, all strictly between the collocation points.
        One mapped evaluation of ``f`` and ``g`` over all of them.
    """
    g = sol.grid
    s_chk, w_chk = _check_points(g, checks)
    r, res_alg = collocation_residuals(dae, sol, s_chk)
    h = g.lengths[None, :]  # (1, N)
    E_xs = (np.asarray(dae.mass_diag, float) * dae.x_scale)[:, None]
    dscale = np.maximum(E_xs, np.asarray(dae.ode_scale, float)[:, None] * h)  # (nx, N)
    ode = h * (np.abs(r) @ w_chk) / dscale
    ode += np.asarray(dae.mass_diag, float)[:, None] * _stored_state_gaps(dae, sol) / dscale
    ascale = np.asarray(dae.alg_scale, float)[:, None, None]
    alg = (np.abs(res_alg) / ascale).max(axis=2, initial=0.0)
    return CollocationErrors(g, tuple(dae.x_names), ode, alg, tuple(dae.alg_names))


def _check_points(grid: Grid, checks: int) -> tuple[np.ndarray, np.ndarray]:
    """The interval fractions where :func:`collocation_errors` evaluates the residuals and
    their quadrature weights (summing to 1): ``checks`` Gauss-Legendre points on each
    sub-interval between consecutive zeros of the ODE residual."""
    xi, wi = np.polynomial.legendre.leggauss(checks)
    br = grid.tau  # 0 and the zeros of r: Radau's collocation points; 0, 1/2, 1; 0, 1
    a, b = br[:-1, None], br[1:, None]
    s_chk = (a + (b - a) * (xi[None, :] + 1) / 2).ravel()
    w_chk = ((b - a) * wi[None, :] / 2).ravel()
    return s_chk, w_chk


def _stored_state_gaps(dae: DAE, sol: Solution) -> np.ndarray:
    """(nx, N) the largest distance of each interval's stored states from the scheme's state
    trajectory (nonzero only where it does not pass through them: Hermite-Simpson's midpoint,
    the trapezoidal end point)."""
    g = sol.grid
    N, m = g.intervals, g.per_interval
    x_pts = _trajectory(dae, sol, g.tau)[0].reshape(dae.nx, N, m + 1)
    idx = np.arange(N)[:, None] * m + np.arange(m + 1)[None, :]
    return np.abs(x_pts - np.asarray(sol.x, float)[:, idx]).max(axis=2)


def _trajectory(
    dae: DAE, sol: Solution, s: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The scheme's trajectory of :func:`collocation_errors` at the fractions ``s`` of every
    interval: ``x``, ``E x'``, ``z``, ``u`` (n, N * len(s)), interval-major, and ``t / t_f``."""
    g = sol.grid
    N, m, nc = g.intervals, g.per_interval, len(s)
    h = np.repeat(g.lengths, nc)[None, :]  # (1, N * nc) the interval length of every sample
    nx = dae.nx
    B = _error_bases(g, s)
    E = np.asarray(dae.mass_diag, float)
    diff = E > 0
    Es = np.where(diff, E, 1.0)
    idx = np.arange(N)[:, None] * m + np.arange(m + 1)[None, :]  # (N, m + 1) point indices

    def on_intervals(arr: np.ndarray, basis: np.ndarray) -> np.ndarray:
        """(n, N * nc) values at the fractions ``s`` of every interval, interval-major."""
        return np.einsum("anj,cj->anc", arr[:, idx], basis).reshape(arr.shape[0], N * nc)

    x, z, u = (np.asarray(v, float) for v in (sol.x, sol.z, sol.u))
    if np.any(B["bf"]) or np.any(B["bdf"]):
        S_pts = (g.t / g.duration)[None, :]
        F_pts = np.asarray(
            dae.ode.map(g.points)(x, z, u, S_pts, *_p_args(dae, sol)), float
        ).reshape(nx, g.points)
    else:
        F_pts = np.zeros_like(x)
    Xc = on_intervals(x, B["bx"]) + h * on_intervals(F_pts / Es[:, None], B["bf"])
    Xc = np.where(diff[:, None], Xc, on_intervals(x, B["bl"]))
    EXd = E[:, None] * on_intervals(x, B["bdx"]) / h + on_intervals(F_pts, B["bdf"])
    EXd = np.where(diff[:, None], EXd, 0.0)
    Zc, Uc = on_intervals(z, B["bzu"]), on_intervals(u, B["bzu"])
    Sc = (g.times(s) / g.duration).reshape(1, N * nc)
    return Xc, EXd, Zc, Uc, Sc


def _p_args(dae: DAE, sol: Solution) -> tuple[Any, ...]:
    """The parameter argument of the DAE's functions for a solution (``()`` without
    parameters; the solution's ``p`` when it has one, else the defaults)."""
    p = getattr(sol, "p", None)
    return dae.args(p if p is not None and np.size(p) == dae.np else None)


def collocation_residuals(dae: DAE, sol: Solution, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Residuals of the scheme's own trajectory at interval fractions ``s`` (in [0, 1]).

    Returns ``r`` (nx, N, len(s)), ``E x_k' - f(x_k, z_k, u_k)`` in the units of ``f``, and
    ``a`` (ng, N, len(s)), ``g(x_k, z_k, u_k)``, unscaled, on every interval ``k``; the
    trajectory ``x_k, z_k, u_k`` is the one defined in :func:`collocation_errors`.  Both vanish
    (to the solver's tolerance) at the collocation points.
    """
    s = np.asarray(s, float).ravel()
    N, nc = sol.grid.intervals, len(s)
    Xc, EXd, Zc, Uc, Sc = _trajectory(dae, sol, s)
    n_all = N * nc
    pa = _p_args(dae, sol)
    Fc = np.asarray(dae.ode.map(n_all)(Xc, Zc, Uc, Sc, *pa), float).reshape(dae.nx, n_all)
    Gc = np.asarray(dae.alg.map(n_all)(Xc, Zc, Uc, Sc, *pa), float)
    ng = dae.alg.size1_out(0)
    return (EXd - Fc).reshape(dae.nx, N, nc), Gc.reshape(ng, N, nc)


def collocation_error(dae: DAE, sol: Solution, checks: int = 4) -> float:
    """The collocation error estimate of a solution: the largest per-interval value of
    :func:`collocation_errors` (its ``max``), dimensionless.

    That is the larger of (a) the ODE residual ``E x' - f`` of the scheme's own trajectory,
    integrated over each interval and divided by ``max(E x_scale, h ode_scale)`` -- for position
    and rate rows the local state error bound in units of ``x_scale`` -- and (b) the algebraic
    residual ``|g|`` between the collocation points over ``alg_scale``; z and u are interpolated
    through the collocation points only (for Radau not through an interval's start point).
    Expected orders for smooth solutions: (a) h^(q+1), (b) h^q with q = d (Radau), 3
    (Hermite-Simpson), 2 (trapezoidal).
    """
    return collocation_errors(dae, sol, checks).max


__all__ = [
    "DAE",
    "Boundary",
    "CollocationErrors",
    "CollocationNLP",
    "Grid",
    "Guess",
    "Solution",
    "collocation_error",
    "collocation_errors",
    "collocation_residuals",
    "grid_from_times",
    "interpolate_guess",
    "lagrange_basis",
    "make_grid",
    "quadrature_weights",
]

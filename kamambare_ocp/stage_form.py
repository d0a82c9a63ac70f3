"""The collocation NLP in stage form, for the structure-exploiting solver fatrop (CasADi 3.8).

:class:`~kamambare_ocp.transcription.CollocationNLP` stacks the points' variables and lets
Ipopt + MUMPS factor the whole sparse KKT system.  fatrop factors it stage by stage (a Riccati
recursion) and needs the NLP as

    ``x_0, u_0, x_1, u_1, ..., x_N``,  gap constraints ``x_{k+1} = f_k(x_k, u_k)``,
    stage constraints ``g_k(x_k, u_k)``

(CasADi's ``structure_detection: manual``: the numbers of states, controls and stage
constraints per stage).  On a Radau grid (``m`` points per interval, the last one at the
interval's end) stage ``k`` is interval ``k``: its state is the differential state at the
interval's start (scaled as in the collocation NLP), its controls every variable of the
interval's ``m`` points (and, in stage 0, the algebraic variables and controls of the first
point); the gap constraint copies the last point's state into ``x_{k+1}``.  The stage
constraints are the interval's collocation defects, algebraic residuals, path and node rows, and
the boundary conditions.  The scaling, the bounds and the solution are those of the
collocation NLP (:meth:`StageFormNLP.solve` takes and returns its point-major vectors), so the
two solvers solve the same problem; benchmarks/bench_fatrop.py compares them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from .transcription import (
    DAE,
    Boundary,
    CollocationNLP,
    Guess,
    Solution,
    lagrange_basis_derivative,
    quadrature_weights,
)


@dataclass(frozen=True)
class _StageFunctions:
    """The point functions of the stage form, on one point's scaled variables ``w`` (nw,):
    ``point(w, s, p) -> (F, G, H, L)`` (ODE right-hand side, scaled algebraic and path rows,
    cost integrand), ``node(w, s, p)`` the scaled node path rows and ``boundary["initial"]``,
    ``boundary["terminal"]`` ``(w, p)`` the scaled boundary conditions (absent: None / no key).
    """

    point: ca.Function
    node: ca.Function | None
    boundary: dict[str, ca.Function]


def _stage_functions(dae: DAE, bd: Boundary) -> _StageFunctions:
    """The SX point functions of ``dae`` and ``bd`` (scaled as in the collocation NLP)."""
    nx, nz = dae.nx, dae.nz
    ws, s, ps = ca.SX.sym("w", nx + nz + dae.nu), ca.SX.sym("s"), ca.SX.sym("p", dae.np)
    pa = (ps,) if dae.np else ()
    sx, sz, su = (np.asarray(v, float) for v in (dae.x_scale, dae.z_scale, dae.u_scale))
    xa, za, ua = ws[:nx] * ca.DM(sx), ws[nx : nx + nz] * ca.DM(sz), ws[nx + nz :] * ca.DM(su)
    outs = [
        dae.ode(xa, za, ua, s, *pa),
        dae.alg(xa, za, ua, s, *pa) / ca.DM(dae.alg_scale),
        dae.path(xa, za, ua, s, *pa) / ca.DM(dae.path_scale),
        dae.cost(xa, za, ua, s, *pa),
    ]
    node = None
    if dae.node_path is not None:
        sc = ca.DM(np.asarray(dae.node_path_scale, float))
        node = ca.Function("nd", [ws, s, ps], [dae.node_path(xa, za, ua, s, *pa) / sc])
    boundary = {}
    for key, fn, scale in (
        ("initial", bd.initial, bd.initial_scale),
        ("terminal", bd.terminal, bd.terminal_scale),
    ):
        if fn is not None:
            r = fn(xa, za, ua, *pa) / ca.DM(np.asarray(scale, float))
            boundary[key] = ca.Function(key, [ws, ps], [r])
    return _StageFunctions(ca.Function("pt", [ws, s, ps], outs), node, boundary)


def _stage_variables(
    N: int, m: int, nx: int, nz: int, nu: int
) -> tuple[list[ca.MX], list[ca.MX], list[ca.MX]]:
    """The stage states ``X`` (N + 1, each (nx,)), the stage controls ``U`` (N) and every
    point's scaled variables ``w`` (P, each (nw,)) as slices of them: point 0 is ``x_0`` and
    the head of ``u_0``, point ``k m + j`` (j = 1..m) block ``j`` of ``u_k``."""
    nw, n0 = nx + nz + nu, nz + nu
    X = [ca.MX.sym(f"x{k}", nx) for k in range(N + 1)]
    U = [ca.MX.sym(f"u{k}", m * nw + (n0 if k == 0 else 0)) for k in range(N)]
    w: list[Any] = [None] * (N * m + 1)
    w[0] = ca.vertcat(X[0], U[0][:n0])
    for k in range(N):
        off = n0 if k == 0 else 0
        for j in range(1, m + 1):
            w[k * m + j] = U[k][off + (j - 1) * nw : off + j * nw]
    return X, U, w


class StageFormNLP:
    """The NLP of ``nlp`` (Radau grid) in stage form, solved by fatrop (or, for comparison,
    Ipopt on the same stage-form NLP: ``solver="ipopt"``)."""

    def __init__(self, nlp: CollocationNLP, solver: str = "fatrop", options: dict | None = None):
        t0 = time.perf_counter()
        dae, grid = nlp.dae, nlp.grid
        if grid.method != "radau":
            raise ValueError("the stage form is written for Radau grids")
        self.nlp = nlp
        N, m, P = grid.intervals, grid.per_interval, grid.points
        self.N, self.m, self.nx = N, m, dae.nx
        self.nw = dae.nx + dae.nz + dae.nu
        self._fns = _stage_functions(dae, nlp.boundary)
        self._Pm = ca.MX.sym("p", dae.np)
        X, U, self._w = _stage_variables(N, m, dae.nx, dae.nz, dae.nu)
        self._S = grid.t / grid.duration
        F, G, H, L = self._fns.point.map(P)(ca.horzcat(*self._w), ca.DM(self._S).T, self._Pm)
        J = ca.mtimes(L, ca.DM(nlp_quadrature(nlp))) / nlp.cost_scale
        g: list[Any] = []
        lbg: list[np.ndarray] = []
        ubg: list[np.ndarray] = []
        ng: list[int] = []
        for k in range(N):
            # gap: x_{k+1} = the state of the interval's last point
            g.append(X[k + 1] - self._w[k * m + m][: dae.nx])
            lbg.append(np.zeros(dae.nx))
            ubg.append(np.zeros(dae.nx))
            gk, lo, hi = self._stage_constraints(k, X[k], F, G, H)
            g.append(gk)
            lbg.append(lo)
            ubg.append(hi)
            ng.append(gk.shape[0])
        ng.append(0)
        V = []
        for k in range(N):
            V += [X[k], U[k]]
        V.append(X[N])
        self._V = ca.vertcat(*V)
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        self._perm = self._permutation()
        nlp_dict = {"x": self._V, "p": self._Pm, "f": J, "g": ca.vertcat(*g)}
        self.solver_name = solver
        nu = [U[k].shape[0] for k in range(N)] + [0]
        opts = _solver_options(solver, dae.nx, nu, ng, options)
        self.solver = ca.nlpsol("stage_form", solver, nlp_dict, opts)
        self.build_time = time.perf_counter() - t0

    def _stage_constraints(
        self, k: int, x_k: ca.MX, F: ca.MX, G: ca.MX, H: ca.MX
    ) -> tuple[ca.MX, np.ndarray, np.ndarray]:
        """Stage ``k``'s constraints and their bounds: the interval's collocation defects
        (from its start state ``x_k`` and the point values ``F``, ``G``, ``H`` (n, P)), the
        algebraic and path rows of its points (stage 0 also those of point 0), the node path
        rows and the boundary conditions."""
        dae, grid, m, nx, w = self.nlp.dae, self.nlp.grid, self.m, self.nx, self._w
        pts = list(range(k * m + 1, k * m + m + 1))
        h = grid.duration / self.N
        E = np.asarray(dae.mass_diag, float)
        sx = np.asarray(dae.x_scale, float)
        dscale = np.maximum(E * sx, h * np.asarray(dae.ode_scale, float))
        D = lagrange_basis_derivative(grid.tau, grid.tau[1:])  # (m, m + 1)
        lin = ca.DM(E * sx / dscale)
        rows: list[Any] = []
        lo: list[np.ndarray] = []
        hi: list[np.ndarray] = []
        xs = [x_k] + [w[p][:nx] for p in pts]
        for i in range(m):
            dx = sum(float(D[i, j]) * xs[j] for j in range(m + 1))
            rows.append(lin * dx - h * F[:, pts[i]] / ca.DM(dscale))
            lo.append(np.zeros(nx))
            hi.append(np.zeros(nx))
        hlb = np.asarray(dae.path_lb / dae.path_scale, float)
        hub = np.asarray(dae.path_ub / dae.path_scale, float)
        for p in ([0] if k == 0 else []) + pts:
            rows += [G[:, p], H[:, p]]
            lo += [np.zeros(G.shape[0]), hlb]
            hi += [np.zeros(G.shape[0]), hub]
        if self._fns.node is not None:
            sc = np.asarray(dae.node_path_scale, float)
            for p in ([0] if k == 0 else []) + [pts[-1]]:
                rows.append(self._fns.node(w[p], self._S[p], self._Pm))
                lo.append(np.asarray(dae.node_path_lb, float) / sc)
                hi.append(np.asarray(dae.node_path_ub, float) / sc)
        ends = {"initial": (0, 0), "terminal": (self.N - 1, grid.points - 1)}
        for key, (stage, p) in ends.items():
            if k == stage and key in self._fns.boundary:
                r = self._fns.boundary[key](w[p], self._Pm)
                rows.append(r)
                lo.append(np.zeros(r.shape[0]))
                hi.append(np.zeros(r.shape[0]))
        return ca.vertcat(*rows), np.concatenate(lo), np.concatenate(hi)

    def _permutation(self) -> np.ndarray:
        """Indices into the point-major vector (nw P,) of the stage-form vector's entries."""
        N, m, nw, nx = self.N, self.m, self.nw, self.nx
        idx: list[np.ndarray] = []
        for k in range(N):
            idx.append(k * m * nw + np.arange(nx))  # x_k: the state of point k m
            if k == 0:
                idx.append(np.arange(nx, nw))
            idx.append(np.arange((k * m + 1) * nw, (k * m + m + 1) * nw))
        idx.append(N * m * nw + np.arange(nx))
        return np.concatenate(idx)

    def solve(self, guess: Guess) -> Solution:
        """Solve from ``guess`` with the collocation NLP's bounds and parameters."""
        nlp = self.nlp
        perm = self._perm
        w0 = np.clip(nlp.pack(guess), nlp.lbx, nlp.ubx)
        t0 = time.perf_counter()
        res = self.solver(
            x0=w0[perm],
            lbx=nlp.lbx[perm],
            ubx=nlp.ubx[perm],
            lbg=self.lbg,
            ubg=self.ubg,
            p=nlp.p_value,
        )
        solve_time = time.perf_counter() - t0
        st = self.solver.stats()
        v = np.array(res["x"]).ravel()
        w = w0.copy()
        w[perm] = v
        sol = nlp.unpack(w)
        g = np.array(ca.vertcat(res["g"])).ravel()
        viol = float(np.maximum(np.maximum(self.lbg - g, g - self.ubg), 0).max(initial=0.0))
        return Solution(
            grid=nlp.grid,
            x=sol.x,
            z=sol.z,
            u=sol.u,
            objective=float(res["f"]) * nlp.cost_scale,
            success=bool(st.get("success", False)),
            status=str(st.get("return_status", st.get("unified_return_status", "unknown"))),
            iterations=int(st.get("iter_count", -1)),
            solve_time=solve_time,
            build_time=self.build_time,
            max_constraint_violation=viol,
            max_defect=float("nan"),
            stats={},
            p=nlp.p_value.copy(),
        )


def _solver_options(
    solver: str, nx: int, nu: list[int], ng: list[int], options: dict | None
) -> dict[str, Any]:
    """``nlpsol`` options: fatrop with the stage structure (``nu``, ``ng``: controls and stage
    constraints per stage, N + 1 each) or Ipopt, updated by ``options``."""
    opts: dict[str, Any] = {"print_time": False}
    N = len(nu) - 1
    if solver == "fatrop":
        opts.update(
            structure_detection="manual",
            nx=[nx] * (N + 1),
            nu=nu,
            ng=ng,
            N=N,
            fatrop={"print_level": 0, "tol": 1e-8, "max_iter": 1000},
        )
    else:
        opts["ipopt"] = {"print_level": 0, "sb": "yes", "tol": 1e-8, "max_iter": 1000}
    if options:
        opts.update(options)
    return opts


def nlp_quadrature(nlp: CollocationNLP) -> np.ndarray:
    """The collocation NLP's quadrature weights (P,), s."""
    return quadrature_weights(nlp.grid)


__all__ = ["StageFormNLP"]

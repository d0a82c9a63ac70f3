"""A stage declares its optimal control problem by name on one :class:`OCPBuilder`.

The builder hands out CasADi symbols for named blocks of states, algebraic variables, controls
and NLP parameters, collects the rows that use them (ODE right-hand sides, implicit residuals,
path and node constraints, boundary conditions) and the Lagrange integrand, and produces the
:class:`~kamambare_ocp.transcription.DAE` and
:class:`~kamambare_ocp.transcription.Boundary` that
:class:`~kamambare_ocp.transcription.CollocationNLP` consumes, plus a :class:`Layout` that knows
where every named block lives in the NLP's point vector ``w_p = [x_p; z_p; u_p]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from ..transcription import DAE, Boundary, Guess

KINDS = ("x", "z", "u")


@dataclass(frozen=True)
class Block:
    """A named block of variables: ``kind`` ``x`` (state), ``z`` (algebraic), ``u`` (control)
    or ``p`` (NLP parameter); rows ``start .. start + size`` of that kind's vector."""

    name: str
    kind: str
    start: int
    names: tuple[str, ...]

    @property
    def size(self) -> int:
        return len(self.names)


@dataclass(frozen=True)
class RowBlock:
    """A named block of constraint rows (``residual``, ``path``, ``node``, ``initial``,
    ``terminal``): rows ``start .. start + size`` of that group."""

    name: str
    group: str
    start: int
    size: int


class Layout:
    """Where every named block lives.

    Point vectors are ``w_p = [x_p; z_p; u_p]`` (``nw`` entries); the NLP's decision vector
    stacks them point by point (``nw * P``), scaled by the blocks' scales.
    """

    def __init__(
        self, blocks: list[Block], rows: list[RowBlock], sizes: dict[str, int], scale: np.ndarray
    ) -> None:
        self.blocks = {b.name: b for b in blocks}
        self.row_blocks = {r.name: r for r in rows}
        self.nx, self.nz, self.nu = sizes["x"], sizes["z"], sizes["u"]
        self.np = sizes["p"]
        self.scale = scale

    @property
    def nw(self) -> int:
        return self.nx + self.nz + self.nu

    def block(self, name: str) -> Block:
        """The block ``name`` (KeyError naming the known blocks otherwise)."""
        try:
            return self.blocks[name]
        except KeyError:
            raise KeyError(f"no block {name!r} (blocks: {list(self.blocks)})") from None

    def has(self, name: str) -> bool:
        return name in self.blocks

    def index(self, name: str, rows: Any = None) -> np.ndarray:
        """Indices of block ``name`` (optionally its ``rows``) within its kind's vector."""
        b = self.block(name)
        idx = np.arange(b.start, b.start + b.size)
        return idx if rows is None else idx[rows]

    def point_index(self, name: str, rows: Any = None) -> np.ndarray:
        """Indices of block ``name`` (or its ``rows``) within a point vector ``w_p``."""
        b = self.block(name)
        if b.kind == "p":
            raise KeyError(f"{name!r} is an NLP parameter, not a variable")
        off = {"x": 0, "z": self.nx, "u": self.nx + self.nz}[b.kind]
        return off + self.index(name, rows)

    def get(self, sol: Any, name: str) -> np.ndarray:
        """The values (size, P) of block ``name`` in a solution or guess (SI units)."""
        b = self.block(name)
        arr = {"x": sol.x, "z": sol.z, "u": sol.u}[b.kind]
        return np.asarray(arr)[b.start : b.start + b.size]

    def unpack(self, sol: Any) -> dict[str, np.ndarray]:
        """Every variable block of a solution or guess by name, (size, P) each."""
        return {n: self.get(sol, n) for n, b in self.blocks.items() if b.kind != "p"}

    def guess(self, values: dict[str, np.ndarray], points: int) -> Guess:
        """A :class:`Guess` from named arrays (size, P); blocks not given are zero."""
        unknown = set(values) - set(self.blocks)
        if unknown:
            raise KeyError(f"no blocks {sorted(unknown)} (blocks: {list(self.blocks)})")
        out = {
            k: np.zeros((n, points)) for k, n in (("x", self.nx), ("z", self.nz), ("u", self.nu))
        }
        for name, v in values.items():
            b = self.blocks[name]
            out[b.kind][b.start : b.start + b.size] = np.broadcast_to(v, (b.size, points))
        return Guess(out["x"], out["z"], out["u"])

    def bounds_view(self, flat: np.ndarray, points: int) -> np.ndarray:
        """A ``(nw, P)`` view of a point-major NLP bound vector (edits write through)."""
        return flat.reshape((self.nw, points), order="F")

    def set_bounds(
        self,
        lbx: np.ndarray,
        ubx: np.ndarray,
        name: str,
        lb: Any = None,
        ub: Any = None,
        *,
        rows: Any = None,
        points: Any = slice(None),
    ) -> None:
        """Edit the scaled NLP bounds ``lbx, ubx`` (nw P,) of block ``name`` in SI units."""
        P = lbx.size // self.nw
        idx = self.point_index(name, rows)
        sc = self.scale[idx][:, None]
        for flat, val in ((lbx, lb), (ubx, ub)):
            if val is not None:
                view = self.bounds_view(flat, P)
                view[idx[:, None], np.arange(P)[points][None, :]] = np.asarray(val, float) / sc


@dataclass
class _Var:
    block: Block
    sym: ca.SX
    lb: np.ndarray
    ub: np.ndarray
    scale: np.ndarray
    ode_scale: np.ndarray | None = None
    mass: np.ndarray | None = None
    rhs: ca.SX | None = None
    x0: np.ndarray | None = None


@dataclass
class _Rows:
    exprs: list[ca.SX] = field(default_factory=list)
    lb: list[np.ndarray] = field(default_factory=list)
    ub: list[np.ndarray] = field(default_factory=list)
    scale: list[np.ndarray] = field(default_factory=list)
    blocks: list[RowBlock] = field(default_factory=list)

    def add(self, group: str, name: str, expr: ca.SX, lb: Any, ub: Any, scale: Any) -> None:
        n = int(expr.numel())
        start = sum(b.size for b in self.blocks)
        self.blocks.append(RowBlock(name, group, start, n))
        self.exprs.append(ca.reshape(expr, n, 1))
        self.lb.append(np.broadcast_to(np.asarray(lb, float), (n,)).copy())
        self.ub.append(np.broadcast_to(np.asarray(ub, float), (n,)).copy())
        self.scale.append(np.broadcast_to(np.asarray(scale, float), (n,)).copy())

    def expr(self) -> ca.SX:
        return ca.vertcat(*self.exprs) if self.exprs else ca.SX(0, 1)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        cat = lambda v: np.concatenate(v) if v else np.zeros(0)  # noqa: E731
        return cat(self.lb), cat(self.ub), cat(self.scale)


def _names(name: str, size_or_names: int | list[str] | tuple[str, ...]) -> tuple[str, ...]:
    if isinstance(size_or_names, int):
        return tuple(f"{name}[{k}]" for k in range(size_or_names))
    return tuple(size_or_names)


def _row_names(b: RowBlock) -> tuple[str, ...]:
    """``name`` for a one-row block, else ``name[0] ... name[size - 1]``."""
    return (b.name,) if b.size == 1 else _names(b.name, b.size)


def _vec(v: Any, n: int) -> np.ndarray:
    return np.broadcast_to(np.asarray(v, float), (n,)).copy()


class OCPBuilder:
    """Declare an optimal control problem by named blocks; :meth:`build` makes the DAE.

    Every ``state``/``algebraic``/``control``/``parameter`` call returns the block's CasADi
    symbol (``SX`` column); expressions of these symbols and of :attr:`time` (``s = t / t_f``)
    define the rows.  Bounds and scales are in SI units; the NLP divides by the scales.
    """

    def __init__(self, time: ca.SX | None = None) -> None:
        self._vars: dict[str, _Var] = {}
        self._count = {"x": 0, "z": 0, "u": 0, "p": 0}
        self._p_values: list[np.ndarray] = []
        self.time = ca.SX.sym("s") if time is None else time
        self._groups = {g: _Rows() for g in ("residual", "path", "node", "initial", "terminal")}
        self._cost: ca.SX | None = None

    # ------------------------------------------------------------------ variables
    def _declare(self, kind: str, name: str, names: Any, sym: ca.SX | None, **kw: Any) -> ca.SX:
        if name in self._vars:
            raise ValueError(f"block {name!r} declared twice")
        nm = _names(name, names)
        if sym is not None and (sym.numel() != len(nm) or not sym.is_valid_input()):
            raise ValueError(f"block {name!r}: sym must be a symbolic column of {len(nm)}")
        block = Block(name, kind, self._count[kind], nm)
        self._count[kind] += len(nm)
        sym = ca.SX.sym(name, len(nm)) if sym is None else sym
        self._vars[name] = _Var(block, sym, **kw)
        return sym

    def state(
        self,
        name: str,
        names: int | list[str],
        *,
        lb: Any = -np.inf,
        ub: Any = np.inf,
        scale: Any = 1.0,
        rate_scale: Any = 1.0,
        mass: Any = 1.0,
        sym: ca.SX | None = None,
    ) -> ca.SX:
        """States ``x`` with dynamics ``mass * x' = rhs`` (:meth:`ode`); ``rate_scale`` scales
        the rows' right-hand sides (units of ``rhs``).  ``sym``: use this symbol (declared
        once by a model and reused on several builders) instead of a new one."""
        n = len(_names(name, names))
        return self._declare(
            "x",
            name,
            names,
            sym,
            lb=_vec(lb, n),
            ub=_vec(ub, n),
            scale=_vec(scale, n),
            ode_scale=_vec(rate_scale, n),
            mass=_vec(mass, n),
        )

    def algebraic(
        self,
        name: str,
        names: int | list[str],
        *,
        lb: Any = -np.inf,
        ub: Any = np.inf,
        scale: Any = 1.0,
        sym: ca.SX | None = None,
    ) -> ca.SX:
        """Algebraic variables ``z`` (determined by :meth:`residual` rows)."""
        return self._bounded("z", name, names, lb, ub, scale, sym)

    def control(
        self,
        name: str,
        names: int | list[str],
        *,
        lb: Any = -np.inf,
        ub: Any = np.inf,
        scale: Any = 1.0,
        sym: ca.SX | None = None,
    ) -> ca.SX:
        """Controls ``u``."""
        return self._bounded("u", name, names, lb, ub, scale, sym)

    def _bounded(
        self, kind: str, name: str, names: Any, lb: Any, ub: Any, scale: Any, sym: ca.SX | None
    ) -> ca.SX:
        """A block of ``kind`` (``"z"`` or ``"u"``) with bounds and scales per entry."""
        n = len(_names(name, names))
        kw = {"lb": _vec(lb, n), "ub": _vec(ub, n), "scale": _vec(scale, n)}
        return self._declare(kind, name, names, sym, **kw)

    def parameter(
        self,
        name: str,
        value: Any,
        names: int | list[str] | None = None,
        sym: ca.SX | None = None,
    ) -> ca.SX:
        """NLP parameters: fixed in one solve, changed between solves without a rebuild;
        ``value`` is the default."""
        val = np.atleast_1d(np.asarray(value, float))
        nm: Any = names if names is not None else ([name] if val.size == 1 else val.size)
        n = len(_names(name, nm))
        self._p_values.append(_vec(val, n))
        z = np.zeros(n)
        return self._declare("p", name, nm, sym, lb=z, ub=z, scale=np.ones(n))

    def symbol(self, name: str) -> ca.SX:
        """The symbol of a declared block."""
        return self._vars[name].sym

    # ------------------------------------------------------------------ rows
    def ode(self, state: str, rhs: ca.SX) -> None:
        """The right-hand side of the states ``state`` (``mass * x' = rhs``)."""
        v = self._vars[state]
        if v.block.kind != "x":
            raise ValueError(f"{state!r} is not a state block")
        if rhs.numel() != v.block.size:
            raise ValueError(f"ode({state!r}): {rhs.numel()} rows for {v.block.size} states")
        v.rhs = rhs

    def residual(self, name: str, expr: ca.SX, scale: Any = 1.0) -> None:
        """Implicit rows ``expr = 0`` at every point (the DAE's algebraic equations)."""
        self._groups["residual"].add("residual", name, expr, 0.0, 0.0, scale)

    def path(self, name: str, expr: ca.SX, lb: Any, ub: Any, scale: Any = 1.0) -> None:
        """Path constraints ``lb <= expr <= ub`` at every point."""
        self._groups["path"].add("path", name, expr, lb, ub, scale)

    def node_path(self, name: str, expr: ca.SX, lb: Any, ub: Any, scale: Any = 1.0) -> None:
        """Constraints ``lb <= expr <= ub`` at the interval boundaries only."""
        self._groups["node"].add("node", name, expr, lb, ub, scale)

    def fix_initial(self, state: str, value: Any) -> None:
        """Fix the states ``state`` at the first point by bounds (NaN entries stay free)."""
        v = self._vars[state]
        v.x0 = _vec(value, v.block.size)

    def initial(self, name: str, expr: ca.SX, scale: Any = 1.0) -> None:
        """Rows ``expr = 0`` at the first point."""
        self._groups["initial"].add("initial", name, expr, 0.0, 0.0, scale)

    def terminal(self, name: str, expr: ca.SX, scale: Any = 1.0) -> None:
        """Rows ``expr = 0`` at the last point."""
        self._groups["terminal"].add("terminal", name, expr, 0.0, 0.0, scale)

    def objective(self, integrand: ca.SX) -> None:
        """The Lagrange integrand (W for an energy)."""
        self._cost = integrand

    # ------------------------------------------------------------------ build
    def _of(self, kind: str) -> list[_Var]:
        return sorted(
            (v for v in self._vars.values() if v.block.kind == kind), key=lambda v: v.block.start
        )

    def _cat(self, kind: str, attr: str) -> np.ndarray:
        parts = [getattr(v, attr) for v in self._of(kind)]
        return np.concatenate(parts) if parts else np.zeros(0)

    def build(self) -> tuple[DAE, Boundary, Layout]:
        """The DAE, its boundary conditions and the layout of the declared blocks."""
        xs, zs, us, ps = (self._of(k) for k in ("x", "z", "u", "p"))
        missing = [v.block.name for v in xs if v.rhs is None]
        if missing:
            raise ValueError(f"states without ode(): {missing}")
        if self._cost is None:
            raise ValueError("no objective() declared")
        X, Z, U, Pp = (
            ca.vertcat(*[v.sym for v in vs]) if vs else ca.SX(0, 1) for vs in (xs, zs, us, ps)
        )
        has_p = bool(ps)
        args = [X, Z, U, self.time] + ([Pp] if has_p else [])
        argn = ["x", "z", "u", "s"] + (["p"] if has_p else [])

        def fn(name: str, expr: ca.SX, out: str) -> ca.Function:
            return ca.Function(name, args, [expr], argn, [out])

        res, path, node = (self._groups[g] for g in ("residual", "path", "node"))
        plb, pub, psc = path.arrays()
        _, _, asc = res.arrays()
        nlb, nub, nsc = node.arrays()
        dae = DAE(
            x_names=sum((v.block.names for v in xs), ()),
            z_names=sum((v.block.names for v in zs), ()),
            u_names=sum((v.block.names for v in us), ()),
            ode=fn("ode", ca.vertcat(*[v.rhs for v in xs]) if xs else ca.SX(0, 1), "rhs"),
            alg=fn("alg", res.expr(), "res"),
            path=fn("path", path.expr(), "h"),
            cost=fn("cost", self._cost, "l"),
            mass_diag=self._cat("x", "mass"),
            x_lb=self._cat("x", "lb"),
            x_ub=self._cat("x", "ub"),
            z_lb=self._cat("z", "lb"),
            z_ub=self._cat("z", "ub"),
            u_lb=self._cat("u", "lb"),
            u_ub=self._cat("u", "ub"),
            path_lb=plb,
            path_ub=pub,
            x_scale=self._cat("x", "scale"),
            z_scale=self._cat("z", "scale"),
            u_scale=self._cat("u", "scale"),
            ode_scale=self._cat("x", "ode_scale"),
            alg_scale=asc,
            path_scale=psc,
            node_path=fn("node_path", node.expr(), "h") if node.exprs else None,
            node_path_lb=nlb if node.exprs else None,
            node_path_ub=nub if node.exprs else None,
            node_path_scale=nsc if node.exprs else None,
            p_names=sum((v.block.names for v in ps), ()),
            p_default=np.concatenate(self._p_values) if ps else np.zeros(0),
            alg_names=sum((_row_names(b) for b in res.blocks), ()),
        )
        bnd = self._boundary(X, Z, U, Pp, has_p)
        blocks = [v.block for v in xs + zs + us + ps]
        rows = [b for g in self._groups.values() for b in g.blocks]
        sizes = {k: self._count[k] for k in ("x", "z", "u", "p")}
        scale = np.r_[dae.x_scale, dae.z_scale, dae.u_scale]
        return dae, bnd, Layout(blocks, rows, sizes, scale)

    def _boundary(self, X: ca.SX, Z: ca.SX, U: ca.SX, Pp: ca.SX, has_p: bool) -> Boundary:
        x0 = (
            np.concatenate(
                [v.x0 if v.x0 is not None else np.full(v.block.size, np.nan) for v in self._of("x")]
            )
            if self._of("x")
            else np.zeros(0)
        )
        args = [X, Z, U] + ([Pp] if has_p else [])
        out: dict[str, Any] = {}
        for g in ("initial", "terminal"):
            rows = self._groups[g]
            if rows.exprs:
                out[g] = ca.Function(g, args, [rows.expr()])
                out[g + "_scale"] = rows.arrays()[2]
        return Boundary(x0, **out)


__all__ = ["Block", "Layout", "OCPBuilder", "RowBlock"]

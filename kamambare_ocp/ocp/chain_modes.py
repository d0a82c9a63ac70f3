"""Set-valued Coulomb friction in a closed chain written in minimal coordinates.

The chain's joint rates are ``qd = G(xi) xi_rate`` (8 joints, 2 coordinates).  Per grid point a
*friction mode* ``M_k`` in {-1, 0, 1} per joint, and a *current-sign mode* ``C_r`` in {-1, 1}
per motor, fix a smooth NLP that obeys Coulomb's law and the gear-mesh loss's ``|i|`` exactly:

* **moving joint** ``M_k = +-1``: friction sign ``sigma_k = M_k``, rate bounded ``M_k qd_k >= 0``;
* **stuck joint in a moving chain** ``M_k = 0``: ``qd_k = 0``, ``-u <= sigma_k <= u``;
* **held chain**: where the stuck joints' rows of ``G`` have rank 2 the chain cannot move at all:
  its two coordinate rates are fixed to 0 (not the joints' rates, which would be redundant) and
  every ``sigma_k`` ranges in [-u, u];
* **tied joints**: joints whose rate *is* ``+-`` one coordinate rate (in the pushing stage the
  four pitch joints, ``+-theta2'``) share one mode, carried by that coordinate's rate bound;
* **current sign** ``C_r``: ``|i_r| = C_r i_r`` with the bound ``C_r i_r >= 0``.

``u`` (``use``, ``margins.friction_use``, (0, 1]) is the share of the stiction cone a stuck joint
may rely on; a moving joint keeps the full kinetic friction ``sigma = +-1``.  The first point is
held (rest); the last is held by the terminal condition (no bounds added).
Between warm-started solves :meth:`ChainFrictionModes.update` changes the pattern by the bound
multipliers (a stuck joint whose friction is saturated in the direction its rate is pushed
starts moving; a held point whose friction is saturated in the direction the coordinate rates
are pushed is released into the moving pattern of that direction; a moving joint standing still
whose friction or rate bound pushes towards less friction sticks; a current at 0 pushed through
it changes sign).  Safeguards: a first pattern that is infeasible is retried with widened moving
windows; every mode may switch at most ``max_switches`` times; a round that fails or ends worse
than the best successful one reverts to the best pattern and stops.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .builder import Layout
from .friction_modes import MODE_TOL, STAND_TOL, widen_modes
from .strategies import warm

#: a friction sign within this of +-1 counts as saturated
SAT_TOL = 1e-6
#: a held chain is released when its friction is saturated to this fraction in the direction the
#: coordinate rates are pushed
HELD_SAT = 1 - 1e-4
#: a current below this (A) counts as at its sign bound
CURRENT_TOL = 1e-6
#: a round may end this much (relative) above the best one before the pattern reverts
WORSE_TOL = 1e-6
#: rad/s: a joint of the frictionless seed slower than this stands in the first friction
#: pattern (0.57 deg/s; 1e-3 before: more rounds and a higher optimum, docs/performance.md)
SEED_RATE_TOL = 1e-2


@dataclass(frozen=True)
class ChainIndex:
    """Indices within a point's variables: coordinate rates (2,), joint rates and friction signs
    (8,), currents and current signs (m,); ``tied``: joint -> (coordinate row, sign)."""

    xid: np.ndarray
    qd: np.ndarray
    sigma: np.ndarray
    current: np.ndarray | None
    current_sign: np.ndarray | None
    tied: dict[int, tuple[int, int]]

    @property
    def untied(self) -> np.ndarray:
        return np.array([k for k in range(len(self.qd)) if k not in self.tied], int)


def held_points(M: np.ndarray, ix: ChainIndex) -> np.ndarray:
    """Points (P,) where the stuck joints leave the chain no motion (2 independent rows)."""
    units = (M[ix.untied] == 0).sum(axis=0)
    for c in sorted({c for c, _ in ix.tied.values()}):
        j = next(k for k, (cc, _) in ix.tied.items() if cc == c)
        units = units + (M[j] == 0)
    held = units >= 2
    held[0] = held[-1] = True
    return held


def canonical(M: np.ndarray, ix: ChainIndex) -> np.ndarray:
    """Modes with every joint 0 at held points and tied joints consistent with the first of
    their coordinate (mode = its sign times the coordinate's mode)."""
    M = np.asarray(M, int).copy()
    for c in sorted({c for c, _ in ix.tied.values()}):
        group = [(k, s) for k, (cc, s) in ix.tied.items() if cc == c]
        j0, s0 = group[0]
        for k, s in group[1:]:
            M[k] = s * s0 * M[j0]
    M[:, held_points(M, ix)] = 0
    return M


def chain_mode_bounds(
    lbx: np.ndarray,
    ubx: np.ndarray,
    shape: tuple[int, int],
    ix: ChainIndex,
    M: np.ndarray,
    C: np.ndarray | None,
    use: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Variable bounds ``(lbx, ubx)`` (nw P,) of the modes ``M`` (8, P) and current signs
    ``C`` (m, P) from the bounds without modes (points stacked, Fortran order of ``shape``);
    a stuck joint's sign within ``+-use``."""
    lo = lbx.reshape(shape, order="F").copy()
    hi = ubx.reshape(shape, order="F").copy()
    held = held_points(M, ix)
    P = shape[1]
    inner = held.copy()
    inner[-1] = False  # the terminal condition holds the last point
    lo[np.ix_(ix.xid, np.nonzero(inner)[0])] = 0.0
    hi[np.ix_(ix.xid, np.nonzero(inner)[0])] = 0.0
    mv = ~held
    for k in range(len(ix.qd)):
        m = np.where(mv, M[k], 0)
        sg = ix.sigma[k]
        lo[sg] = np.where(m > 0, 1.0, np.where(m < 0, -1.0, -use))
        hi[sg] = np.where(m < 0, -1.0, np.where(m > 0, 1.0, use))
        if k in ix.tied:
            continue
        q = ix.qd[k]
        lo[q] = np.where(mv & (m >= 0), 0.0, lo[q])
        hi[q] = np.where(mv & (m <= 0), 0.0, hi[q])
    for c in sorted({c for c, _ in ix.tied.values()}):
        j, s = next((k, s) for k, (cc, s) in ix.tied.items() if cc == c)
        mc = np.where(mv, s * M[j], 0)
        r = ix.xid[c]
        lo[r] = np.where(mv & (mc >= 0), 0.0, lo[r])
        hi[r] = np.where(mv & (mc <= 0), 0.0, hi[r])
    if C is not None and ix.current is not None:
        lo[ix.current] = np.where(C > 0, 0.0, lo[ix.current])
        hi[ix.current] = np.where(C < 0, 0.0, hi[ix.current])
        lo[ix.current_sign] = np.where(C > 0, 1.0, -1.0)
        hi[ix.current_sign] = np.where(C > 0, 1.0, -1.0)
    assert lo.shape[1] == P
    return lo.ravel("F"), hi.ravel("F")


@dataclass
class ChainState:
    """One solution's values at the points: ``xid`` (2, P), ``qd``, ``sigma`` (8, P), ``i``
    (m, P) and the bound multipliers ``lam`` (nw, P) of the scaled NLP."""

    xid: np.ndarray
    qd: np.ndarray
    sigma: np.ndarray
    i: np.ndarray | None
    lam: np.ndarray


def _release_held(
    M: np.ndarray,
    st: ChainState,
    ix: ChainIndex,
    G: np.ndarray,
    W: np.ndarray,
    p: int,
    use: float = 1.0,
) -> bool:
    """Release held point ``p`` into the moving pattern of the direction its coordinate rates
    are pushed, if the friction is saturated (to ``use``) in that direction.  ``G`` (P, 8, 2),
    ``W`` (8, P) the friction weights (N m per unit sign)."""
    d = st.lam[ix.xid, p]
    if np.abs(d).max() <= MODE_TOL:
        return False
    r = G[p] @ d
    tot = float((W[:, p] * np.abs(r)).sum())
    if tot <= 0 or float((W[:, p] * st.sigma[:, p] * r).sum()) < HELD_SAT * use * tot:
        return False
    M[:, p] = np.where(r >= 0, 1, -1)
    return True


def update_chain_modes(
    M: np.ndarray,
    st: ChainState,
    ix: ChainIndex,
    G: np.ndarray,
    W: np.ndarray,
    use: float = 1.0,
) -> np.ndarray:
    """One active-set step on the chain's friction modes (module docstring; stuck joints
    saturate at ``+-use``); the new modes."""
    lam = st.lam
    held = held_points(M, ix)
    M2 = M.copy()
    mv = ~held
    for k in ix.untied:
        lq, ls_ = lam[ix.qd[k]], lam[ix.sigma[k]]
        at0 = np.abs(st.qd[k]) < STAND_TOL
        sg = st.sigma[k]
        M2[k, mv & (M[k] == 1) & at0 & ((ls_ < -MODE_TOL) | (lq < -MODE_TOL))] = 0
        M2[k, mv & (M[k] == -1) & at0 & ((ls_ > MODE_TOL) | (lq > MODE_TOL))] = 0
        M2[k, mv & (M[k] == 0) & (sg > use - SAT_TOL) & (lq > MODE_TOL)] = 1
        M2[k, mv & (M[k] == 0) & (sg < -use + SAT_TOL) & (lq < -MODE_TOL)] = -1
    for c in sorted({c for c, _ in ix.tied.values()}):
        group = [(k, s) for k, (cc, s) in ix.tied.items() if cc == c]
        j, s = group[0]
        mc = s * M[j]
        lx = lam[ix.xid[c]]
        at0 = np.abs(st.xid[c]) < STAND_TOL
        push = sum(lam[ix.sigma[k]] * sk * mc for k, sk in group)  # < 0: less friction
        new = mc.copy()
        new[mv & (mc != 0) & at0 & ((lx * mc < -MODE_TOL) | (push < -MODE_TOL))] = 0
        d = np.sign(lx).astype(int)
        sat = np.all([st.sigma[k] * sk * d > use - SAT_TOL for k, sk in group], axis=0)
        go = mv & (mc == 0) & (np.abs(lx) > MODE_TOL) & sat
        new[go] = d[go]
        for k, sk in group:
            M2[k] = np.where(mv, sk * new, M2[k])
    for p in np.nonzero(held)[0][1:]:
        if p < M.shape[1] - 1:
            _release_held(M2, st, ix, G, W, int(p), use)
    M2[:, 0] = 0
    return canonical(M2, ix)


def update_current_signs(C: np.ndarray, st: ChainState, ix: ChainIndex) -> np.ndarray:
    """Current signs flipped where the current sits at 0 and its bound pushes through it."""
    assert st.i is not None and ix.current is not None
    lq = st.lam[ix.current]
    at0 = np.abs(st.i) < CURRENT_TOL
    C2 = C.copy()
    C2[(C > 0) & at0 & (lq < -MODE_TOL)] = -1
    C2[(C < 0) & at0 & (lq > MODE_TOL)] = 1
    return C2


@dataclass
class ChainFrictionModes:
    """The updater of the chain's friction modes and current signs (module docstring).

    ``blocks``: names of the coordinate-rate, joint-rate, friction-sign, current and
    current-sign blocks (the last two None: no current-sign modes); ``tied``: joint -> (coordinate
    row, sign); ``velocity_map(xi) -> G`` (P, 8, 2) from the coordinates (2, P) of a solution;
    ``weights(sol) -> W`` (8, P): Coulomb friction per unit sign (N m, the gear-mesh loss
    included) at a solution; ``use``: the share of the stiction cone a stuck joint may rely on
    (``margins.friction_use``).
    """

    blocks: tuple[str, str, str, str | None, str | None]
    tied: dict[int, tuple[int, int]]
    velocity_map: Callable[[Any], np.ndarray]
    weights: Callable[[Any], np.ndarray]
    coordinates: str = "coordinates"
    widen: int = 2
    use: float = 1.0
    max_switches: int = 3
    rate_tol: float = 1e-9
    name: str = "friction_modes"
    modes: np.ndarray | None = None
    current_signs: np.ndarray | None = None
    switches: np.ndarray | None = None
    current_switches: np.ndarray | None = None
    best: tuple[float, np.ndarray, np.ndarray | None, Any] | None = None
    reverted: bool = False
    history: list[dict[str, Any]] = field(default_factory=list)

    def index(self, layout: Layout) -> ChainIndex:
        xr, qr, sg, cu, cs = self.blocks
        pi = layout.point_index
        return ChainIndex(
            pi(xr),
            pi(qr),
            pi(sg),
            None if cu is None else pi(cu),
            None if cs is None else pi(cs),
            self.tied,
        )

    def state(self, layout: Layout, sol: Any, lam: np.ndarray) -> ChainState:
        xr, qr, sg, cu, _ = self.blocks
        i = None if cu is None else layout.get(sol, cu)
        return ChainState(layout.get(sol, xr), layout.get(sol, qr), layout.get(sol, sg), i, lam)

    def modes_of(self, layout: Layout, g: Any) -> tuple[np.ndarray, Any]:
        """Modes read off a trajectory: the rates' signs (0 where a joint is slower than
        :attr:`rate_tol`), the currents' signs (+1 at 0)."""
        qd = layout.get(g, self.blocks[1])
        M = np.where(np.abs(qd) > self.rate_tol, np.sign(qd), 0).astype(int)
        C = None
        if self.blocks[3] is not None:
            C = np.where(layout.get(g, self.blocks[3]) < 0, -1, 1).astype(int)
        return canonical(M, self.index(layout)), C

    def apply(self, ctx: Any, M: np.ndarray, C: np.ndarray | None) -> None:
        """The NLP's bounds for the pattern ``(M, C)`` (from the base bounds)."""
        ix = self.index(ctx.layout)
        self.modes = canonical(M, ix)
        self.current_signs = None if C is None else np.asarray(C, int)
        shape = (ctx.layout.nw, ctx.nlp.grid.points)
        ctx.nlp.lbx, ctx.nlp.ubx = chain_mode_bounds(
            ctx.base_lbx, ctx.base_ubx, shape, ix, self.modes, self.current_signs, self.use
        )

    def start(self, ctx: Any, guess: Any) -> None:
        M, C = self.modes_of(ctx.layout, guess)
        self.switches = np.zeros_like(M)
        self.current_switches = None if C is None else np.zeros_like(C)
        self.best, self.reverted = None, False
        self.apply(ctx, M, C)

    def recover(self, ctx: Any, attempt: int) -> bool:
        """Widen the moving windows of an infeasible first pattern (``attempt`` = 1, 2, ...)."""
        if attempt > self.widen or self.modes is None:
            return False
        self.apply(ctx, widen_modes(self.modes, attempt), self.current_signs)
        return True

    def _keep_best(self, ctx: Any, sol: Any) -> bool:
        """Record ``sol`` if it is the best so far; False (and the best pattern restored) if it
        failed or is worse than the best."""
        b = self.best
        if sol.success and (b is None or sol.objective <= b[0] * (1 + WORSE_TOL)):
            if b is None or sol.objective < b[0]:
                cs = None if self.current_signs is None else self.current_signs.copy()
                self.best = (sol.objective, self.modes.copy(), cs, sol)
            return True
        if b is not None:
            self.apply(ctx, b[1], b[2])
            self.reverted = True
        return False

    def update(self, ctx: Any, sol: Any) -> dict[str, Any]:
        if sol.lam_x is None or self.modes is None or not self._keep_best(ctx, sol):
            return {}
        lay = ctx.layout
        shape = (lay.nw, ctx.nlp.grid.points)
        ix = self.index(lay)
        st = self.state(lay, sol, sol.lam_x.reshape(shape, order="F"))
        G = self.velocity_map(lay.get(sol, self.coordinates))
        M2 = update_chain_modes(self.modes, st, ix, G, self.weights(sol), self.use)
        frozen = self.switches >= self.max_switches
        M2 = canonical(np.where(frozen, self.modes, M2), ix)
        n = int((M2 != self.modes).sum())
        C2, nc = self.current_signs, 0
        if C2 is not None:
            if self.current_switches is None:
                self.current_switches = np.zeros_like(C2)
            C2 = update_current_signs(self.current_signs, st, ix)
            C2 = np.where(self.current_switches >= self.max_switches, self.current_signs, C2)
            self.current_switches += C2 != self.current_signs
            nc = int((C2 != self.current_signs).sum())
        if not n and not nc:
            return {}
        self.switches += M2 != self.modes
        self.apply(ctx, M2, C2)
        return {"mode_changes": n, "current_sign_changes": nc}

    def final(self, sol: Any) -> Any:
        """The best successful round's solution when the last round reverted, failed or ended
        worse than it, else ``sol``."""
        b = self.best
        if b is None or sol is b[3]:
            return sol
        if self.reverted or not sol.success or sol.objective > b[0] * (1 + WORSE_TOL):
            self.reverted = True
            self.modes, self.current_signs = b[1], b[2]
            return b[3]
        return sol

    def seed(self, ctx: Any, sol: Any, rate_tol: float, currents: bool = True) -> None:
        """The friction pattern of a solution (a joint slower than ``rate_tol`` (rad/s) stands)
        and, with ``currents``, the currents' signs; then the bounds of that pattern (without
        ``currents``: the currents free, the current signs at 1)."""
        qd = ctx.layout.get(sol, self.blocks[1])
        M = np.where(np.abs(qd) > rate_tol, np.sign(qd), 0).astype(int)
        if currents:
            self.apply(ctx, M, self._signs(ctx.layout, sol))
            return
        self.apply(ctx, M, None)
        if self.blocks[4] is not None:
            ctx.layout.set_bounds(ctx.nlp.lbx, ctx.nlp.ubx, self.blocks[4], lb=1.0, ub=1.0)

    def _signs(self, layout: Layout, sol: Any) -> np.ndarray | None:
        if self.blocks[3] is None:
            return None
        return np.where(layout.get(sol, self.blocks[3]) < 0, -1, 1).astype(int)

    def seed_currents(self, ctx: Any, sol: Any) -> int:
        """The current-sign pattern of a solution's currents and the friction modes updated by
        its multipliers (the solution of the pattern with the currents free); the number of
        friction-mode changes."""
        assert self.modes is not None and self.switches is not None
        lay = ctx.layout
        shape = (lay.nw, ctx.nlp.grid.points)
        ix = self.index(lay)
        st = self.state(lay, sol, sol.lam_x.reshape(shape, order="F"))
        G = self.velocity_map(lay.get(sol, self.coordinates))
        M2 = update_chain_modes(self.modes, st, ix, G, self.weights(sol), self.use)
        n = int((M2 != self.modes).sum())
        self.switches += M2 != self.modes
        self.apply(ctx, M2, self._signs(lay, sol))
        return n


@dataclass(frozen=True)
class FrictionlessSeed:
    """A start in three easy solves, each warm in the primal variables from the one before:

    1. the problem without Coulomb friction and gear-mesh loss (``parameter`` at 0, no modes);
       its motion read as the first friction pattern (:meth:`ChainFrictionModes.seed`: a joint
       slower than ``rate_tol`` (:data:`SEED_RATE_TOL`) stands);
    2. the problem with that pattern and ``|i|`` smoothed (``smoothing`` at 1);
    3. the problem itself, warm-started in primal and dual variables from step 2, with the
       pattern updated by step 2's multipliers (:meth:`ChainFrictionModes.update`) and the
       currents' signs of step 2 as the current-sign pattern.

    Steps 1 and 2 are seeds (a pattern and a warm start, not results): they stop at Ipopt's
    ``tol`` = ``seed_tol`` (None, the default: the NLP's own); step 3 and the active-set rounds
    keep the NLP's tolerance.  If step 1 or 2 fails, step 3 runs from the guess's pattern.
    """

    parameter: str
    smoothing: str
    modes: ChainFrictionModes
    rate_tol: float = SEED_RATE_TOL
    seed_tol: float | None = None

    def run(self, ctx: Any, guess: Any) -> Any:
        from ..transcription import Guess

        nlp = ctx.nlp
        lbx, ubx = nlp.lbx, nlp.ubx
        u = self.modes
        opts = None if self.seed_tol is None else {"tol": self.seed_tol}
        try:
            nlp.set_parameter(self.parameter, 0.0)
            nlp.lbx, nlp.ubx = ctx.base_lbx.copy(), ctx.base_ubx.copy()
            s0 = ctx.solve(guess, opts, "frictionless_seed", fraction=0.0)
            nlp.set_parameter(self.parameter, 1.0)
            s1 = None
            if s0.success:
                u.seed(ctx, s0, self.rate_tol, currents=False)
                nlp.set_parameter(self.smoothing, 1.0)
                s1 = ctx.solve(Guess(s0.x, s0.z, s0.u), opts, "smooth_current_seed")
        finally:
            nlp.set_parameter(self.parameter, 1.0)
            nlp.set_parameter(self.smoothing, 0.0)
        if s1 is None or not s1.success:
            nlp.lbx, nlp.ubx = lbx, ubx
            return ctx.solve(guess, None, "solve")
        n = u.seed_currents(ctx, s1)
        g, opts = warm(s1)
        return ctx.solve(g, opts, "solve", mode_changes=n)


__all__ = [
    "ChainFrictionModes",
    "FrictionlessSeed",
    "ChainIndex",
    "ChainState",
    "SEED_RATE_TOL",
    "canonical",
    "chain_mode_bounds",
    "held_points",
    "update_chain_modes",
    "update_current_signs",
]

"""Solve strategies: small objects composed in a plan, each round one typed record.

A stage hands the strategies a :class:`SolveContext`: its NLP, the layout of its variables and
the bounds without strategy edits.  A plan is

* a *start* (:class:`Solve` or :class:`Continuation`): solves from the guess;
* *updaters* (:class:`FrictionModes`, :class:`Screening`) run in an active-set loop
  (:func:`run_plan`): after each solve every updater may change the problem (bounds, the
  selected rows); while any did, the NLP is re-solved warm-started.  An updater with a
  ``final(sol)`` method chooses the plan's result (e.g. the best round after a revert).

Continuation and friction-mode rounds change only NLP parameters and bounds: they never build
an NLP.  Screening adds constraint rows and so rebuilds (through the stage's ``rebuild``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np

from ..transcription import CollocationNLP, Guess, Solution
from .builder import Layout
from .friction_modes import joined_runs, mode_bounds, update_modes, widen_modes

#: Ipopt options of warm-started rounds (primal and dual start from the previous round)
WARM_OPTIONS: dict[str, Any] = {
    "warm_start_init_point": "yes",
    "mu_strategy": "monotone",
    "mu_init": 1e-9,
    "warm_start_bound_push": 1e-10,
    "warm_start_mult_bound_push": 1e-10,
    "warm_start_slack_bound_push": 1e-10,
}


class SolveInterruptedError(Exception):
    """The user interrupted a solve (SIGINT/SIGTERM): no strategy may read it as a failure."""


@dataclass(frozen=True)
class RoundRecord:
    """One solver round: which strategy ran it, Ipopt's own outcome, and what it changed."""

    strategy: str
    status: str
    success: bool
    iterations: int
    objective: float
    solve_time: float
    changes: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {
            "strategy": self.strategy,
            "status": self.status,
            "success": self.success,
            "iterations": self.iterations,
            "objective": self.objective,
            "solve_time": self.solve_time,
            **self.changes,
        }


@dataclass
class SolveContext:
    """What strategies act on: the NLP, the layout, the bounds without strategy edits.

    ``rebuild(selection)`` (optional) makes a new NLP with other screened rows;
    ``interrupted()`` tells whether the user asked to stop (checked after every round).
    """

    nlp: CollocationNLP
    layout: Layout
    rebuild: Callable[[Any], CollocationNLP] | None = None
    interrupted: Callable[[], bool] = lambda: False
    rounds: list[RoundRecord] = field(default_factory=list)
    base_lbx: np.ndarray = field(init=False)
    base_ubx: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.base_lbx, self.base_ubx = self.nlp.lbx.copy(), self.nlp.ubx.copy()

    def replace_nlp(self, nlp: CollocationNLP) -> None:
        """Use a rebuilt NLP (same layout); its bounds become the base bounds."""
        self.nlp = nlp
        self.base_lbx, self.base_ubx = nlp.lbx.copy(), nlp.ubx.copy()

    def solve(
        self, guess: Guess, options: dict[str, Any] | None, strategy: str, **changes: Any
    ) -> Solution:
        """One Ipopt solve, recorded as a round of ``strategy``."""
        sol = self.nlp.solve(guess, options)
        if self.interrupted():
            raise SolveInterruptedError(sol.status)
        self.rounds.append(
            RoundRecord(
                strategy,
                sol.status,
                sol.success,
                sol.iterations,
                sol.objective,
                sol.solve_time,
                changes,
            )
        )
        return sol


def warm(sol: Solution, duals: bool = True) -> tuple[Guess, dict[str, Any]]:
    """A guess from a solution (with its multipliers when ``duals``) and the warm options."""
    g = Guess(sol.x, sol.z, sol.u)
    opts = dict(WARM_OPTIONS)
    if duals:
        g.lam_x, g.lam_g = sol.lam_x, sol.lam_g
    else:
        opts.pop("warm_start_init_point")
    return g, opts


# ---------------------------------------------------------------------------- starts
class Start(Protocol):
    def run(self, ctx: SolveContext, guess: Guess) -> Solution: ...


@dataclass(frozen=True)
class Solve:
    """One solve from the guess with the NLP's own options."""

    options: dict[str, Any] = field(default_factory=dict)

    def run(self, ctx: SolveContext, guess: Guess) -> Solution:
        return ctx.solve(guess, self.options or None, "solve")


@dataclass(frozen=True)
class Continuation:
    """Solve with the NLP parameter ``parameter`` at each of ``fractions`` in turn, each solve
    warm-started from the one before, then at 1 (the problem itself); if a step fails, a cold
    solve of the problem.  The parameter scales what the stage says it scales (e.g. the
    Coulomb friction and the gear-mesh loss)."""

    parameter: str
    fractions: tuple[float, ...]

    def run(self, ctx: SolveContext, guess: Guess) -> Solution:
        nlp = ctx.nlp
        cur, opts = guess, None if guess.lam_x is None else dict(WARM_OPTIONS)
        sol = None
        try:
            for a in self.fractions:
                nlp.set_parameter(self.parameter, a)
                sol = ctx.solve(cur, opts, "continuation", fraction=a)
                if not sol.success:
                    break
                cur, opts = warm(sol)
            nlp.set_parameter(self.parameter, 1.0)
            if sol is not None and sol.success:
                sol = ctx.solve(cur, opts, "continuation", fraction=1.0)
            if sol is None or not sol.success:
                sol = ctx.solve(guess, None, "continuation", fraction=1.0, cold=True)
        finally:
            nlp.set_parameter(self.parameter, 1.0)
        return sol


# ---------------------------------------------------------------------------- updaters
class Updater(Protocol):
    name: str

    def start(self, ctx: SolveContext, guess: Guess) -> None: ...

    def recover(self, ctx: SolveContext, attempt: int) -> bool: ...

    def update(self, ctx: SolveContext, sol: Solution) -> dict[str, Any]: ...


@dataclass
class FrictionModes:
    """The set-valued Coulomb law by per-point friction modes (:mod:`.friction_modes`).

    ``rates``/``signs``: block names of the joint rates and of the friction signs, with the
    rows of each that carry a mode (``rate_rows``, ``sign_rows``, equal length).  ``widen``:
    how many times an infeasible first pattern is retried with widened moving windows.
    ``use``: the share of the stiction cone a stuck joint may rely on (``margins.friction_use``:
    stuck joints keep ``|sigma| <= use``).  ``stuck_points``: points whose joints are always
    stuck (the first point: at rest; the last too where the problem ends at rest: there
    ``qd = 0`` anyway, and the stuck mode's cone contains every moving mode's sign).
    """

    rates: str
    signs: str
    rate_rows: Any = None
    sign_rows: Any = None
    widen: int = 2
    use: float = 1.0
    name: str = "friction_modes"
    stuck_points: tuple[int, ...] = (0,)
    sign_from_run: bool = False
    modes: np.ndarray | None = None
    #: (m, P) modes to start from instead of the guess's (e.g. a previous mesh's, moved
    #: onto this grid by :func:`kamambare_ocp.mesh.transfer_modes`)
    initial: np.ndarray | None = None
    #: (k, 3) ``(joint, point, neighbour)`` of the last update's points that joined a stuck run
    joined: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), dtype=int))

    def _idx(self, ctx: SolveContext) -> tuple[np.ndarray, np.ndarray]:
        lay = ctx.layout
        return lay.point_index(self.rates, self.rate_rows), lay.point_index(
            self.signs, self.sign_rows
        )

    def values(self, layout: Layout, sol: Any) -> tuple[np.ndarray, np.ndarray]:
        """Rates (rad/s) and friction signs (m, P) of the moded joints."""
        qd = layout.get(sol, self.rates)
        sg = layout.get(sol, self.signs)
        qd = qd if self.rate_rows is None else qd[self.rate_rows]
        sg = sg if self.sign_rows is None else sg[self.sign_rows]
        return qd, sg

    def modes_of(self, layout: Layout, g: Any, tol: float = 1e-9) -> np.ndarray:
        """Modes read off a trajectory: the rate's sign, 0 where it stands and at the start."""
        qd = self.values(layout, g)[0]
        M = np.where(np.abs(qd) > tol, np.sign(qd), 0).astype(int)
        M[:, 0] = 0
        return M

    def apply(self, ctx: SolveContext, M: np.ndarray) -> None:
        """The NLP's bounds for the modes ``M`` (from the base bounds; the
        :attr:`stuck_points` stuck)."""
        self.modes = np.array(M, int)
        self.modes[:, list(self.stuck_points)] = 0
        iqd, isg = self._idx(ctx)
        shape = (ctx.layout.nw, ctx.nlp.grid.points)
        ctx.nlp.lbx, ctx.nlp.ubx = mode_bounds(
            ctx.base_lbx, ctx.base_ubx, shape, iqd, isg, self.modes, self.use
        )

    def start(self, ctx: SolveContext, guess: Guess) -> None:
        M = self.initial
        if M is None or np.shape(M) != (len(self._idx(ctx)[0]), ctx.nlp.grid.points):
            M = self.modes_of(ctx.layout, guess)
        self.apply(ctx, M)

    def reapply(self, ctx: SolveContext) -> None:
        """After a rebuild: the current modes on the new NLP's bounds."""
        if self.modes is not None:
            self.apply(ctx, self.modes)

    def recover(self, ctx: SolveContext, attempt: int) -> bool:
        """Widen the moving windows of an infeasible pattern (``attempt`` = 1, 2, ...)."""
        if attempt > self.widen or self.modes is None:
            return False
        self.apply(ctx, widen_modes(self.modes, attempt))
        return True

    def update(self, ctx: SolveContext, sol: Solution) -> dict[str, Any]:
        if sol.lam_x is None or self.modes is None:
            return {}
        iqd, isg = self._idx(ctx)
        qd, sg = self.values(ctx.layout, sol)
        shape = (ctx.layout.nw, ctx.nlp.grid.points)
        M2, n = update_modes(self.modes, sol.lam_x, shape, iqd, isg, qd, sg, self.use)
        old = self.modes
        if n:
            self.apply(ctx, M2)
        self.joined = joined_runs(old, self.modes) if n and self.sign_from_run else self.joined[:0]
        return {"mode_changes": n} if n else {}

    def warm_guess(self, ctx: SolveContext, g: Guess) -> Guess:
        """The warm start of the next round: with ``sign_from_run``, the friction sign of each
        point that joined a stuck run copied from its stuck neighbour."""
        if not len(self.joined):
            return g
        b = ctx.layout.block(self.signs)
        rows = b.start + np.arange(b.size)[self.sign_rows if self.sign_rows is not None else ...]
        z = g.z.copy()
        r, p, q = self.joined.T
        z[rows[r], p] = z[rows[r], q]
        return replace(g, z=z)


@dataclass
class Screening:
    """Constraint screening with verification: only rows near activity along the guess are
    in the NLP; after each solve every candidate row is checked, a violated one added and the
    NLP rebuilt.  ``violations(sol, selection) -> selection`` is the stage's check."""

    selection: Any
    violations: Callable[[Solution, Any], Any]
    name: str = "screening"
    rebuilt: bool = False

    def start(self, ctx: SolveContext, guess: Guess) -> None:
        return None

    def recover(self, ctx: SolveContext, attempt: int) -> bool:
        return False

    def update(self, ctx: SolveContext, sol: Solution) -> dict[str, Any]:
        new = self.violations(sol, self.selection)
        if new == self.selection or ctx.rebuild is None:
            self.rebuilt = False
            return {}
        self.selection = new
        ctx.replace_nlp(ctx.rebuild(new))
        self.rebuilt = True
        return {"rebuilt": True}


@dataclass
class Plan:
    """A start, then updaters in an active-set loop of at most ``max_rounds`` solves."""

    start: Any
    updaters: list[Any] = field(default_factory=list)
    max_rounds: int = 8


@dataclass(frozen=True)
class MultiStart:
    """Extra solves of a stage from perturbed initial guesses; the best optimum is kept.

    ``runs`` perturbations, each joint angle of the guess shifted by a normal draw of standard
    deviation ``perturbation`` (rad) from a generator seeded with ``seed`` (the same starts on
    every run).
    """

    runs: int
    seed: int = 0
    perturbation: float = 0.15

    def perturbations(self, n_joints: int) -> list[np.ndarray]:
        """The ``runs`` perturbations (n_joints,) of this seed, in order."""
        rng = np.random.default_rng(self.seed)
        return [rng.normal(0.0, self.perturbation, n_joints) for _ in range(self.runs)]

    def run(
        self, stage: Any, first: Solution, log: Callable[[str], None] | None = None
    ) -> tuple[Solution, dict[str, Any]]:
        """The best of ``first`` and the perturbed solves of ``stage`` (its ``solve`` and
        ``initial_guess(perturb)``), and the spread of the optima."""
        say = log or (lambda _m: None)
        objs: list[float | None] = [first.objective if first.success else None]
        best = first
        for k, pert in enumerate(self.perturbations(stage.n_joints)):
            s_k = stage.solve(stage.initial_guess(pert))
            objs.append(s_k.objective if s_k.success else None)
            say(f"multi-start {k + 1}/{self.runs}: {s_k.status}, objective {s_k.objective:.6g} J")
            if s_k.success and (not best.success or s_k.objective < best.objective):
                best = s_k
        return best, multistart_report(objs)


def multistart_report(objs: list[float | None]) -> dict[str, Any]:
    """The spread of multi-start optima (``None``: a start that did not converge), J."""
    ok = [o for o in objs if o is not None]
    return {
        "runs": len(objs),
        "converged": len(ok),
        "objectives_J": objs,
        "best_J": min(ok) if ok else None,
        "median_J": float(np.median(ok)) if ok else None,
        "worst_J": max(ok) if ok else None,
        "best_run": objs.index(min(ok)) if ok else None,
        "spread_J": max(ok) - min(ok) if ok else None,
        "spread_percent": 100.0 * (max(ok) - min(ok)) / abs(min(ok)) if ok and min(ok) else None,
    }


def _recover(ctx: SolveContext, plan: Plan, guess: Guess, sol: Solution) -> Solution:
    """Retry an unsuccessful first solve through the updaters' recovery (e.g. widening)."""
    attempt = 0
    while not sol.success:
        attempt += 1
        if not any(u.recover(ctx, attempt) for u in plan.updaters):
            break
        sol = ctx.solve(guess, None, "widening", mode_changes=-attempt)
    return sol


def run_plan(ctx: SolveContext, plan: Plan, guess: Guess) -> Solution:
    """Run a plan from ``guess``; the result's ``iterations`` and ``solve_time`` add up all
    rounds and ``stats["rounds"]`` lists them (:meth:`RoundRecord.as_dict`)."""
    t0 = time.perf_counter()
    first = len(ctx.rounds)
    for u in plan.updaters:
        u.start(ctx, guess)
    sol = plan.start.run(ctx, guess)
    sol = _recover(ctx, plan, guess, sol)
    for _ in range(plan.max_rounds - 1):
        changes: dict[str, Any] = {}
        rebuilt = False
        for u in plan.updaters:
            ch = u.update(ctx, sol)
            if ch.pop("rebuilt", False):
                rebuilt = True
                for v in plan.updaters:
                    if hasattr(v, "reapply"):
                        v.reapply(ctx)
            changes.update(ch)
        if not changes and not rebuilt:
            break
        g, opts = warm(sol, duals=not rebuilt)
        for u in plan.updaters:
            g = u.warm_guess(ctx, g) if hasattr(u, "warm_guess") else g
        extra = {k: v for k, v in changes.items() if k != "mode_changes"}
        sol = ctx.solve(g, opts, "active_set", mode_changes=changes.get("mode_changes", 0), **extra)
    for u in plan.updaters:
        if hasattr(u, "final"):
            sol = u.final(sol)
    rounds = ctx.rounds[first:]
    stats = dict(sol.stats)
    stats["rounds"] = [r.as_dict() for r in rounds]
    return replace(
        sol,
        iterations=sum(r.iterations for r in rounds),
        solve_time=time.perf_counter() - t0,
        stats=stats,
    )


__all__ = [
    "Continuation",
    "FrictionModes",
    "MultiStart",
    "Plan",
    "RoundRecord",
    "Screening",
    "Solve",
    "SolveContext",
    "SolveInterruptedError",
    "WARM_OPTIONS",
    "run_plan",
    "multistart_report",
    "warm",
]

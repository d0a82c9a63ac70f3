"""Error-controlled mesh refinement of a collocation solution.

:func:`refine_mesh` turns one solution's per-interval error estimate
(:func:`kamambare_ocp.transcription.collocation_errors`) into a new mesh;
:func:`refine_solve` re-solves on it, warm-started from the previous solution
(:func:`~kamambare_ocp.transcription.interpolate_guess`), until the estimate is below the
tolerance or the mesh cannot grow any more.

The rule
    The estimate of an interval of length ``h`` scales like ``h^p`` for a smooth solution, with
    ``p`` the lower of its two orders (:func:`estimate_order`: ``q`` of the algebraic part, the
    ODE part is ``q + 1``; Radau of degree d: q = d).  An interval whose estimate ``e`` exceeds
    the tolerance is split into ``k = ceil((e / (safety * tol))^(1/p))`` equal pieces (2 <=
    k <= ``max_split``).  Where the solution is not smooth (a friction-mode switch, a bound
    becoming active) the estimate falls slower than ``h^p``; the next round splits again.
    Two neighbouring intervals are merged into one when the merged interval would still be
    well within the tolerance, ``max(e1, e2) * 2^p < merge * tol``, and neither was split.
    If the splits would exceed ``max_intervals`` the intervals with the largest estimates are
    split first, within the budget.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from .transcription import (
    DAE,
    CollocationErrors,
    Grid,
    Guess,
    Solution,
    collocation_errors,
    interpolate_guess,
    make_grid,
)


def estimate_order(method: str, degree: int) -> int:
    """The order ``p`` (in h) of the per-interval estimate used for splitting: ``q``, the
    interpolation order of the residuals (Radau of degree d: d; Hermite-Simpson 3;
    trapezoidal 2), the algebraic part's order (the ODE part is ``q + 1``)."""
    if method == "radau":
        return degree
    if method == "hermite_simpson":
        return 3
    return 2


@dataclass(frozen=True)
class MeshUpdate:
    """A new mesh and what changed: ``mesh`` (N' + 1,) boundary fractions; ``pieces`` (N,)
    the number of pieces of each old interval (1: kept, 0: merged with its right neighbour);
    ``merged``: the number of merged pairs."""

    mesh: np.ndarray
    pieces: np.ndarray
    merged: int

    @property
    def intervals(self) -> int:
        return len(self.mesh) - 1


def refine_mesh(
    mesh: np.ndarray,
    errors: np.ndarray,
    tol: float,
    order: int,
    *,
    max_intervals: int = 400,
    max_split: int = 4,
    safety: float = 0.5,
    merge: float = 0.05,
    max_length: float = 1.0,
) -> MeshUpdate:
    """The next mesh from per-interval error estimates.

    Parameters
    ----------
    mesh
        (N + 1,) interval boundaries as fractions of the duration (0 ... 1).
    errors
        (N,) error estimates (dimensionless, e.g. ``CollocationErrors.per_interval``).
    tol
        The tolerance on every interval's estimate.
    order
        ``p``: the estimate scales like ``h^p`` (:func:`estimate_order`).
    max_intervals
        Bound on the new number of intervals (splits are rationed, largest error first).
    max_split
        Most pieces one interval is split into in one round.
    safety
        Aim at ``safety * tol`` when choosing the pieces.
    merge
        Merge two neighbours when the merged estimate ``max(e1, e2) 2^p`` is below
        ``merge * tol``.
    max_length
        No merged interval longer than this fraction of the duration.

    Returns
    -------
    MeshUpdate
        The new mesh (equal to ``mesh`` when nothing needs to change or nothing can).
    """
    b = np.asarray(mesh, float)
    e = np.asarray(errors, float)
    N = len(e)
    if len(b) != N + 1:
        raise ValueError(f"{N} errors for a mesh of {len(b) - 1} intervals")
    want = np.ones(N, dtype=int)
    bad = ~(e <= tol)  # NaN counts as too large
    ratio = np.where(np.isfinite(e), e, np.inf) / (safety * tol)
    with np.errstate(divide="ignore"):
        k = np.ceil(np.power(np.maximum(ratio, 1.0), 1.0 / order))
    want[bad] = np.clip(k[bad], 2, max_split).astype(int)
    # merges: disjoint pairs of unsplit neighbours, both tiny
    pieces = want.copy()
    tiny = (want == 1) & (e * 2.0**order < merge * tol)
    merged = 0
    j = 0
    while j < N - 1:
        if tiny[j] and tiny[j + 1] and b[j + 2] - b[j] <= max_length * (1 + 1e-9):
            pieces[j] = 0  # merged into the right neighbour
            merged += 1
            j += 2
        else:
            j += 1
    # ration the splits to the budget, largest error first
    budget = max_intervals - int(np.count_nonzero(pieces))
    extra = np.where(pieces > 1, pieces - 1, 0)
    if extra.sum() > budget:
        granted = np.zeros(N, dtype=int)
        left = max(budget, 0)
        for i in np.argsort(-np.where(np.isfinite(e), e, np.inf), kind="stable"):
            if extra[i] and left:
                granted[i] = min(extra[i], left)
                left -= granted[i]
        pieces = np.where(pieces > 1, 1 + granted, pieces)
    new = [0.0]
    for i in range(N):
        if pieces[i] == 0:
            continue
        lo = b[i] if i == 0 or pieces[i - 1] != 0 else b[i - 1]
        new.extend(lo + (b[i + 1] - lo) * np.arange(1, pieces[i] + 1) / pieces[i])
    out = np.array(new)
    out[-1] = 1.0
    return MeshUpdate(out, pieces, merged)


class Refinable(Protocol):
    """What :func:`refine_solve` needs of an NLP built on a mesh (a stage OCP or a thin
    wrapper of :class:`~kamambare_ocp.transcription.CollocationNLP`)."""

    grid: Grid
    dae: DAE

    def solve(self, guess: Guess | None) -> Solution: ...


@dataclass(frozen=True)
class RefinementRound:
    """One solve of the refinement: its mesh size, outcome and estimated error."""

    intervals: int
    error: float
    objective: float
    iterations: int
    success: bool
    status: str
    build_time_s: float
    solve_time_s: float
    merged: int = 0

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass
class RefinementResult:
    """The kept solve (the smallest estimate), its NLP, every round, and why the loop stopped
    (``converged``: the estimate is within the tolerance on every interval)."""

    solution: Solution
    nlp: Any
    rounds: list[RefinementRound] = field(default_factory=list)
    converged: bool = False
    reason: str = ""

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: the rounds, the outcome and the final mesh (fractions)."""
        return {
            "converged": self.converged,
            "reason": self.reason,
            "rounds": [r.as_dict() for r in self.rounds],
            "final_mesh": [float(v) for v in self.solution.grid.mesh],
        }


def refine_solve(
    make_nlp: Callable[[np.ndarray], Refinable],
    mesh: np.ndarray,
    tol: float,
    *,
    max_intervals: int = 400,
    max_rounds: int = 8,
    guess: Guess | None = None,
    first: tuple[Refinable, Solution] | None = None,
    measure: str | Callable[[CollocationErrors], np.ndarray] = "all",
    log: Callable[[str], None] | None = None,
    **rule: Any,
) -> RefinementResult:
    """Solve, estimate, refine and re-solve warm-started until the estimate holds.

    Parameters
    ----------
    make_nlp
        Builds the NLP on a mesh ((N + 1,) boundary fractions); the result needs ``grid``,
        ``dae`` and ``solve(guess)`` (``guess`` None: its own initial guess).
    mesh
        The first mesh (e.g. ``np.linspace(0, 1, N + 1)``).
    tol
        Tolerance on every interval's collocation error estimate.
    max_intervals, max_rounds
        Bounds on the mesh size and on the number of solves.
    guess
        Initial guess of the first solve (None: the NLP's own).
    first
        An NLP already solved on ``mesh`` and its solution: the first round (no rebuild).
    measure
        The per-interval error that must be within ``tol``: ``"all"`` (the estimate,
        ``CollocationErrors.per_interval``), ``"ode"`` (its ODE part only,
        ``ode_per_interval``: the local state error; an algebraic variable that jumps inside an
        interval -- a friction-mode switch -- keeps the algebraic part O(1) at any h), or a
        function of the :class:`~kamambare_ocp.transcription.CollocationErrors`.
    rule
        Passed to :func:`refine_mesh` (``max_split``, ``safety``, ``merge``, ``max_length``;
        by default no merged interval is longer than the first mesh's longest: a quiet phase
        is never coarser than it started, so a friction-mode switch that moves into it between
        rounds does not land in a coarse interval).

    Returns
    -------
    RefinementResult
        The successful solve with the smallest estimate (the first solve if none succeeded)
        with every round; the next round always starts from the latest solve.  Stops when the
        estimate is within ``tol`` (converged), when the mesh does not change (the bound is
        reached), after ``max_rounds`` solves, or when a re-solve fails.
    """
    say = log or (lambda _msg: None)
    mesh = np.asarray(mesh, float)
    rule.setdefault("max_length", float(np.diff(mesh).max()))
    result: RefinementResult | None = None
    merged = 0
    best = np.inf
    for _ in range(max_rounds):
        t0 = time.perf_counter()
        if first is not None:
            nlp, sol = first
            first = None
            t1 = t0 + float(getattr(nlp, "build_time", 0.0))
            t2 = t1 + sol.solve_time
        else:
            nlp = make_nlp(mesh)
            t1 = time.perf_counter()
            sol = nlp.solve(guess)
            t2 = time.perf_counter()
        est = _measure(measure, collocation_errors(nlp.dae, sol))
        err = float(est.max(initial=0.0))
        rec = RefinementRound(
            nlp.grid.intervals,
            err,
            sol.objective,
            sol.iterations,
            sol.success,
            sol.status,
            t1 - t0,
            t2 - t1,
            merged,
        )
        say(
            f"mesh round {len(result.rounds) + 1 if result else 1}: N = {rec.intervals}, "
            f"{sol.status}, {sol.iterations} iterations, error {err:.2e}, J {sol.objective:.6g}"
        )
        if result is None:
            result = RefinementResult(sol, nlp)
        result.rounds.append(rec)
        if not sol.success:
            result.reason = f"the solve on {rec.intervals} intervals failed ({sol.status})"
            return result
        if err < best:  # the solution kept: the smallest estimate so far
            result.solution, result.nlp, best = sol, nlp, err
        if err <= tol:
            result.converged, result.reason = True, f"estimate {err:.2e} <= {tol:g}"
            return result
        g = nlp.grid
        upd = refine_mesh(
            g.mesh,
            est,
            tol,
            estimate_order(g.method, g.degree),
            max_intervals=max_intervals,
            **rule,
        )
        if upd.intervals == g.intervals and np.allclose(upd.mesh, g.mesh, rtol=0, atol=1e-15):
            result.reason = f"the mesh cannot grow beyond {max_intervals} intervals"
            return result
        mesh, merged = upd.mesh, upd.merged
        grid_next = _grid_like(g, mesh)
        guess = interpolate_guess(sol, g, grid_next)
    assert result is not None
    result.reason = result.reason or f"{max_rounds} rounds"
    return result


def _measure(
    measure: str | Callable[[CollocationErrors], np.ndarray], ce: CollocationErrors
) -> np.ndarray:
    if callable(measure):
        return np.asarray(measure(ce), float)
    if measure == "all":
        return ce.per_interval
    if measure == "ode":
        return ce.ode_per_interval
    raise ValueError(f"measure must be 'all', 'ode' or a function, got {measure!r}")


def _grid_like(g: Grid, mesh: np.ndarray) -> Grid:
    return make_grid(g.method, g.degree, len(mesh) - 1, g.duration, mesh)


def uniform_mesh(intervals: int) -> np.ndarray:
    """(N + 1,) boundaries of ``intervals`` equal intervals."""
    return np.linspace(0.0, 1.0, intervals + 1)


__all__ = [
    "MeshUpdate",
    "Refinable",
    "RefinementResult",
    "RefinementRound",
    "estimate_order",
    "refine_mesh",
    "refine_solve",
    "uniform_mesh",
]

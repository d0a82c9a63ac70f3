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

Switch-aware meshes
    With ``switches`` (fractions of the duration, :func:`switch_times` of per-point modes such
    as the friction modes) an interval over the tolerance is cut at the switches inside it,
    and no merge crosses a boundary that carries one.  Measured on the swing
    (docs/performance.md): the active-set rounds move the switches to the new points, so the
    cuts chase them and the estimate falls slower than with equal pieces; off by default.

The measure
    ``slow`` (:func:`interval_errors`): the ODE part over the state rows slower than the
    mean interval of the largest mesh.  The stiff rows (motor currents, L/R = 0.1 ms) have an
    estimate that a voltage step at a node keeps O(1) at any h: with them in the measure the
    swing's estimate never converges; without them it falls by about h^p per round.
"""

from __future__ import annotations

import inspect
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
    lagrange_basis,
    make_grid,
    quadrature_weights,
)

#: Ipopt options of a re-solve on a refined mesh from the interpolated solution
RESOLVE_OPTIONS: dict[str, Any] = {"mu_init": 1e-4, "bound_push": 1e-6, "bound_frac": 1e-6}
#: Ipopt options of a re-solve from the interpolated solution and multipliers
#: (:func:`interpolate_duals`)
DUAL_OPTIONS: dict[str, Any] = {
    "warm_start_init_point": "yes",
    "mu_init": 1e-9,
    "warm_start_bound_push": 1e-10,
    "warm_start_mult_bound_push": 1e-10,
    "warm_start_slack_bound_push": 1e-10,
}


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
    ``merged``: the number of merged pairs; ``cuts``: boundaries placed at switch times."""

    mesh: np.ndarray
    pieces: np.ndarray
    merged: int
    cuts: int = 0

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
    switches: np.ndarray | None = None,
    merge_runs: bool = False,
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
    switches
        (S,) fractions of the duration where the solution switches (e.g. a friction mode,
        :func:`switch_times`): an interval over the tolerance with switches inside is cut at
        them instead of into equal pieces, and no two intervals merge across a boundary that
        carries one.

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
    sw = np.zeros(0) if switches is None else np.asarray(switches, float).ravel()
    cuts = _cuts_inside(b, sw)
    want = _split_counts(e, tol, order, safety, max_split)
    for i, c in enumerate(cuts):
        if c.size and want[i] > 1:
            want[i] = c.size + 1
        else:
            cuts[i] = np.zeros(0)
    on_node = np.array([bool(np.any(np.isclose(sw, v, rtol=0, atol=1e-12))) for v in b])
    if merge_runs:
        pieces, merged = _merge_runs(want, e, b, on_node, max_length, order, merge * tol)
    else:
        tiny = (want == 1) & (e * 2.0**order < merge * tol)
        pieces, merged = _merge_pairs(want, tiny, b, on_node, max_length)
    granted = _ration(pieces, e, max_intervals)
    for i in np.flatnonzero(granted != pieces):
        cuts[i] = np.zeros(0)  # fewer pieces than cuts: equal pieces
    out = _assemble(b, granted, cuts)
    return MeshUpdate(out, granted, merged, int(sum(c.size for c in cuts)))


def _split_counts(
    e: np.ndarray, tol: float, order: int, safety: float, max_split: int
) -> np.ndarray:
    """(N,) pieces per interval by the estimate alone: 1 within ``tol``, else
    ``ceil((e / (safety tol))^(1/p))`` clipped to 2 ... ``max_split`` (NaN: too large)."""
    want = np.ones(len(e), dtype=int)
    bad = ~(e <= tol)
    ratio = np.where(np.isfinite(e), e, np.inf) / (safety * tol)
    with np.errstate(divide="ignore"):
        k = np.ceil(np.power(np.maximum(ratio, 1.0), 1.0 / order))
    want[bad] = np.clip(k[bad], 2, max_split).astype(int)
    return want


def _cuts_inside(b: np.ndarray, sw: np.ndarray, margin: float = 0.05) -> list[np.ndarray]:
    """Per interval, the switch fractions strictly inside it (at least ``margin`` of its
    length from both ends and from each other)."""
    out = []
    for i in range(len(b) - 1):
        lo, hi = b[i], b[i + 1]
        d = margin * (hi - lo)
        keep: list[float] = []
        for v in np.sort(sw[(sw > lo + d) & (sw < hi - d)]):
            if not keep or v - keep[-1] > d:
                keep.append(float(v))
        out.append(np.array(keep))
    return out


def _merge_runs(
    want: np.ndarray,
    e: np.ndarray,
    b: np.ndarray,
    on_node: np.ndarray,
    max_length: float,
    order: int,
    bound: float,
) -> tuple[np.ndarray, int]:
    """Runs of unsplit neighbours merged into one interval (``pieces = 0``: merged into the
    right neighbour) while the merged interval's predicted estimate, ``max e_j (L / h_j)^p``
    for the merged length ``L``, stays below ``bound`` and ``L <= max_length``; never across a
    boundary in ``on_node``.  Returns the pieces and the number of intervals merged away."""
    pieces, merged, j, N = want.copy(), 0, 0, len(want)
    h = np.diff(b)
    while j < N:
        k = j
        while (
            k + 1 < N
            and want[j : k + 2].max() == 1
            and not on_node[k + 1]
            and b[k + 2] - b[j] <= max_length * (1 + 1e-9)
            and np.max(e[j : k + 2] * ((b[k + 2] - b[j]) / h[j : k + 2]) ** order) < bound
        ):
            k += 1
        pieces[j:k] = 0  # j ... k - 1 into k
        merged += k - j
        j = k + 1
    return pieces, merged


def _merge_pairs(
    want: np.ndarray, tiny: np.ndarray, b: np.ndarray, on_node: np.ndarray, max_length: float
) -> tuple[np.ndarray, int]:
    """Disjoint pairs of tiny unsplit neighbours merged (``pieces = 0``: merged into the right
    neighbour), never across a boundary in ``on_node`` nor longer than ``max_length``."""
    pieces = want.copy()
    merged, j, N = 0, 0, len(want)
    while j < N - 1:
        if (
            tiny[j]
            and tiny[j + 1]
            and not on_node[j + 1]
            and b[j + 2] - b[j] <= max_length * (1 + 1e-9)
        ):
            pieces[j] = 0
            merged += 1
            j += 2
        else:
            j += 1
    return pieces, merged


def _ration(pieces: np.ndarray, e: np.ndarray, max_intervals: int) -> np.ndarray:
    """The splits within the bound on the mesh size, largest estimate first."""
    N = len(pieces)
    budget = max_intervals - int(np.count_nonzero(pieces))
    extra = np.where(pieces > 1, pieces - 1, 0)
    if extra.sum() <= budget:
        return pieces
    granted = np.zeros(N, dtype=int)
    left = max(budget, 0)
    for i in np.argsort(-np.where(np.isfinite(e), e, np.inf), kind="stable"):
        if extra[i] and left:
            granted[i] = min(extra[i], left)
            left -= granted[i]
    return np.where(pieces > 1, 1 + granted, pieces)


def _assemble(b: np.ndarray, pieces: np.ndarray, cuts: list[np.ndarray]) -> np.ndarray:
    """The new boundaries: every interval in ``pieces[i]`` pieces (at ``cuts[i]`` if given,
    else equal; 0: merged with its right neighbour)."""
    new, lo = [0.0], b[0]
    for i in range(len(pieces)):
        if pieces[i] == 0:
            continue  # merged: the run starts at ``lo``
        if cuts[i].size:
            new.extend([*cuts[i], b[i + 1]])
        else:
            new.extend(lo + (b[i + 1] - lo) * np.arange(1, pieces[i] + 1) / pieces[i])
        lo = b[i + 1]
    out = np.array(new)
    out[-1] = 1.0
    return out


def switch_times(grid: Grid, modes: np.ndarray) -> np.ndarray:
    """Fractions of the duration where per-point modes (e.g. friction modes) switch.

    ``modes`` (m, P): one integer mode per row and grid point.  A change between two points
    of one interval is placed halfway between them; a change between a node and the next
    point is at that node (the boundary: the points of each interval agree).  Returns the
    sorted unique fractions (S,).
    """
    M = np.asarray(modes)
    t = grid.t
    node = np.zeros(grid.points, dtype=bool)
    node[grid.node_indices] = True
    p = np.flatnonzero(np.any(M[:, 1:] != M[:, :-1], axis=0)) + 1  # between p - 1 and p
    at = np.where(node[p - 1], t[p - 1], 0.5 * (t[p - 1] + t[p]))
    return np.unique(at / grid.duration)


def interpolate_solution(sol: Solution | Guess, source: Grid, target: Grid) -> Guess:
    """A guess on ``target`` from a solution on ``source``, through the scheme's own
    polynomials: the states through each source interval's points; with Radau the
    algebraic variables and controls through its collocation points only (the start point's
    values belong to the previous interval: through them a jump at a node, of a friction
    sign or a voltage, would swing the polynomial over the whole interval), and a target
    point on a boundary takes the left interval's values (its last collocation point); the
    first point keeps the source's first values (extrapolated to it, a friction sign could
    leave [-1, 1]).
    Other schemes: :func:`~kamambare_ocp.transcription.interpolate_guess`.
    """
    if source.method != "radau":
        return interpolate_guess(sol, source, target)
    ts = target.t * (source.duration / target.duration)
    b, hk, m = source.boundaries, source.lengths, source.per_interval
    k = _interval_of(source, ts)
    s = (ts - b[k]) / hk[k]
    out = []
    for arr, pts in ((sol.x, np.arange(m + 1)), (sol.z, np.arange(1, m + 1)), (sol.u, None)):
        pts = np.arange(1, m + 1) if pts is None else pts
        res = np.zeros((arr.shape[0], target.points))
        for kk in np.unique(k):
            sel = k == kk
            B = lagrange_basis(source.tau[pts], s[sel])
            res[:, sel] = arr[:, kk * m + pts] @ B.T
        res[:, ts <= b[0]] = arr[:, :1]  # the start point: its own values (no extrapolation)
        out.append(res)
    return Guess(*out)


def interpolate_duals(
    sol: Solution, source: Any, target: Any
) -> tuple[np.ndarray, np.ndarray] | None:
    """The multipliers of ``sol`` (solved on the NLP ``source``) moved onto the NLP ``target``
    (both :class:`~kamambare_ocp.transcription.CollocationNLP`, Radau, the same rows per
    point): ``(lam_x, lam_g)``, or None when the two do not match.

    A multiplier of a per-point row or bound approximates a density times the point's
    quadrature weight ``w_p`` (the Lagrangian's sum over points is a quadrature of the
    continuous one); a defect's multiplier is ``B_i dscale_c`` times the costate (``B_i``
    the Radau weight on [0, 1], ``dscale_c`` the row scale); a node row's, the density times
    the mean length of the node's two intervals.  The densities are interpolated linearly in
    time over the points after the first and multiplied by the target's weights; the first
    point (weight 0: its multipliers are no density) and the boundary rows keep theirs.
    """
    if sol.lam_x is None or sol.lam_g is None:
        return None
    gs, gt = source.grid, target.grid
    if gs.method != "radau" or gt.method != "radau" or gs.degree != gt.degree:
        return None
    sizes_s, sizes_t = _row_sizes(source), _row_sizes(target)
    if sizes_s != sizes_t or len(sol.lam_g) != source.rows.size:
        return None
    nw, nx, n_alg, n_path, n_node, _ = sizes_s
    ts, tt = gs.t, gt.t * (gs.duration / gt.duration)
    ws, wt = quadrature_weights(gs), quadrature_weights(gt)
    i0, i1, a = _linear_weights(ts[1:], tt[1:])

    def later(v: np.ndarray, s_: Any, t_: Any) -> np.ndarray:
        """(n, Ps - 1) multipliers of the points after the first -> (n, Pt - 1)."""
        d = v / (ws[1:] * s_)
        return (d[:, i0] * (1 - a) + d[:, i1] * a) * (wt[1:] * t_)

    def points(lam: np.ndarray, n: int) -> np.ndarray:
        v = lam.reshape((n, gs.points), order="F")
        return np.column_stack([v[:, :1], later(v[:, 1:], 1.0, 1.0)]).ravel("F")

    rs, lg = source.rows, sol.lam_g
    hs = gs.lengths[np.arange(gs.points - 1) // gs.per_interval]
    ht = gt.lengths[np.arange(gt.points - 1) // gt.per_interval]
    defects = lg[: rs.alg].reshape((nx, gs.points - 1), order="F")
    parts = [
        later(defects, source.defect_scale / hs, target.defect_scale / ht).ravel("F"),
        points(lg[rs.alg : rs.path], n_alg),
        points(lg[rs.path : rs.node], n_path),
    ]
    if n_node:
        nodes = lg[rs.node : rs.initial].reshape((n_node, gs.intervals + 1), order="F")
        j0, j1, b = _linear_weights(gs.boundaries, gt.boundaries * (gs.duration / gt.duration))
        d = nodes / _node_weights(gs)
        parts.append(((d[:, j0] * (1 - b) + d[:, j1] * b) * _node_weights(gt)).ravel("F"))
    parts.append(lg[rs.initial : rs.size])
    lam_g = np.concatenate(parts)
    if len(lam_g) != target.rows.size:
        return None
    return points(sol.lam_x, nw), lam_g


def _node_weights(g: Grid) -> np.ndarray:
    """(N + 1,) the mean length of each node's two intervals (one at the ends), s."""
    h = g.lengths
    return 0.5 * (np.r_[0.0, h] + np.r_[h, 0.0])


def _row_sizes(nlp: Any) -> tuple[int, ...]:
    """(nw, nx, alg rows per point, path rows per point, rows per node, boundary rows)."""
    r, d, g = nlp.rows, nlp.dae, nlp.grid
    P = g.points
    return (
        d.nx + d.nz + d.nu,
        d.nx,
        (r.path - r.alg) // P,
        (r.node - r.path) // P,
        (r.initial - r.node) // (g.intervals + 1),
        r.size - r.initial,
    )


def _linear_weights(ts: np.ndarray, tt: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Indices ``i0, i1`` into ``ts`` (sorted) and weights ``a`` of linear interpolation at
    ``tt`` (constant outside ``ts``)."""
    i1 = np.clip(np.searchsorted(ts, tt, side="left"), 1, len(ts) - 1)
    i0 = i1 - 1
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.clip((tt - ts[i0]) / (ts[i1] - ts[i0]), 0.0, 1.0)
    return i0, i1, np.nan_to_num(a)


def transfer_modes(
    modes: np.ndarray,
    source: Grid,
    target: Grid,
    prefer_moving: bool = False,
    rates: np.ndarray | None = None,
) -> np.ndarray:
    """Per-point modes (m, P) of a solution on ``source`` moved onto ``target`` (m, P').

    A target point takes the mode of the nearest source point in time among the points of
    the source interval it lies in (its collocation points: a mode governs the interval its
    point belongs to; the target's first point takes the source's first mode).

    ``prefer_moving``: a target point between two source points of which one is stuck (0)
    and the other moving (+-1) takes the moving mode (a kept point too: the moving windows
    grow by a point, measured to find the better optimum, docs/performance.md).  A
    moving mode allows the joint to stand (its rate bound is one-sided), a stuck one forbids
    motion: where a refined mesh puts new points around a switch, the moving mode keeps the
    pattern feasible and the active set
    (:func:`~kamambare_ocp.ocp.friction_modes.update_modes`) sticks the points that stand.

    ``rates`` (m, P'): the rates of the guess on ``target`` (:func:`interpolate_solution`).
    A target point whose mode moves against its rate (``M qd < 0``: the interpolating
    polynomial overshoots a stop inside a source interval) takes the stuck mode: the solve
    would clip the rate to 0 under the moving mode too, and the points beyond the stop then
    start far from feasibility (docs/performance.md, "Stops that the interpolation
    overshoots").
    """
    M = np.asarray(modes)
    tt = target.t * (source.duration / target.duration)
    m = source.per_interval
    k = _interval_of(source, tt)
    cand = k[:, None] * m + np.arange(1, m + 1)[None, :]  # (P', m) the interval's points
    near = cand[np.arange(len(tt)), np.argmin(np.abs(source.t[cand] - tt[:, None]), axis=1)]
    out = M[:, near]
    if prefer_moving:
        left = np.clip(np.searchsorted(source.t, tt, side="right") - 1, k * m, k * m + m - 1)
        ml, mr = M[:, left], M[:, left + 1]
        out = np.where(ml == 0, mr, np.where(mr == 0, ml, out))
    if rates is not None:
        out = np.where(out * np.asarray(rates) < 0, 0, out)
    out[:, 0] = M[:, 0]
    return out


#: two times closer than this fraction of the duration are the same point (a mesh given as
#: fractions moves a kept node by ~1e-16 of the duration)
SAME_TIME = 1e-12


def _interval_of(source: Grid, t: np.ndarray) -> np.ndarray:
    """(len(t),) the source interval of each time: the left one on a boundary (within
    :data:`SAME_TIME`)."""
    b = source.boundaries
    k = np.searchsorted(b, t - SAME_TIME * source.duration, side="left") - 1
    return np.clip(k, 0, source.intervals - 1)


class Refinable(Protocol):
    """What :func:`refine_solve` needs of an NLP built on a mesh (a stage OCP or a thin
    wrapper of :class:`~kamambare_ocp.transcription.CollocationNLP`)."""

    grid: Grid
    dae: DAE

    def solve(self, guess: Guess | None) -> Solution: ...


@dataclass(frozen=True)
class RefinementRound:
    """One solve of the refinement: its mesh size, outcome and estimated error; ``merged``
    and ``cuts``: how its mesh came from the previous one (merged pairs, boundaries put at
    switch times)."""

    intervals: int
    error: float
    objective: float
    iterations: int
    success: bool
    status: str
    build_time_s: float
    solve_time_s: float
    merged: int = 0
    cuts: int = 0

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass
class RefinementResult:
    """The kept solve (the smallest estimate), its NLP, every round, and why the loop stopped
    (``converged``: the estimate is within the tolerance on every interval).  ``meshes`` and
    ``estimates``: each round's (N + 1,) mesh and (N,) per-interval estimate (for analysis,
    not in :meth:`as_dict`)."""

    solution: Solution
    nlp: Any
    rounds: list[RefinementRound] = field(default_factory=list)
    converged: bool = False
    reason: str = ""
    meshes: list[np.ndarray] = field(default_factory=list)
    estimates: list[np.ndarray] = field(default_factory=list)

    @property
    def iterations(self) -> int:
        """Ipopt iterations of every round."""
        return sum(r.iterations for r in self.rounds)

    @property
    def solve_time(self) -> float:
        """Solve time of every round, s (builds excluded)."""
        return sum(r.solve_time_s for r in self.rounds)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: the rounds, the outcome and the final mesh (fractions)."""
        ok = [r.error for r in self.rounds if r.success]
        return {
            "converged": self.converged,
            "reason": self.reason,
            "error": min(ok) if ok else None,  # the kept solve's estimate
            "iterations": self.iterations,
            "solve_time_s": self.solve_time,
            "rounds": [r.as_dict() for r in self.rounds],
            "final_mesh": [float(v) for v in self.solution.grid.mesh],
        }


Measure = str | Callable[[CollocationErrors], np.ndarray]


def refine_solve(
    make_nlp: Callable[[np.ndarray], Refinable],
    mesh: np.ndarray,
    tol: float,
    *,
    max_intervals: int = 400,
    max_rounds: int = 8,
    guess: Guess | None = None,
    first: tuple[Refinable, Solution] | None = None,
    measure: Measure = "all",
    switch_aware: bool = False,
    carry_modes: bool = True,
    prefer_moving: bool = True,
    stop_overshoot: bool = True,
    resolve_options: dict[str, Any] | None = RESOLVE_OPTIONS,
    warm_duals: bool = True,
    log: Callable[[str], None] | None = None,
    **rule: Any,
) -> RefinementResult:
    """Solve, estimate, refine and re-solve warm-started until the estimate holds.

    Parameters
    ----------
    make_nlp
        Builds the NLP on a mesh ((N + 1,) boundary fractions); the result needs ``grid``,
        ``dae`` and ``solve(guess)`` (``guess`` None: its own initial guess).
    mesh, guess, first
        The first mesh (e.g. :func:`uniform_mesh`) and guess (None: the NLP's own); or an
        NLP solved on ``mesh`` and its solution (``first``): the first round.
    tol, measure, max_intervals, max_rounds
        Tolerance on every interval's ``measure`` (:func:`interval_errors`); bounds on the
        mesh size and on the number of solves.
    switch_aware, carry_modes, prefer_moving, stop_overshoot
        Cut intervals at the switch times of the NLP's ``point_modes(sol)`` ((m, P) integer
        modes, if it has that method; :func:`switch_times`); start the next NLP from those
        modes (``set_start_modes``, :func:`transfer_modes` with ``prefer_moving``, and with
        the guess's ``mode_rates(guess)`` when ``stop_overshoot``).
    resolve_options, warm_duals
        Solver options of the re-solves (``solve(guess, options=...)`` if it takes them);
        ``warm_duals``: also the multipliers (:func:`interpolate_duals`, :data:`DUAL_OPTIONS`).
    rule
        To :func:`refine_mesh` (default ``max_length``: the first mesh's longest interval).

    Returns
    -------
    RefinementResult
        The successful solve with the smallest estimate (the first if none succeeded), every
        round (each from the latest solve).  Stops when the estimate is within ``tol``
        (converged), the mesh cannot change, after ``max_rounds`` or a failed solve.
    """
    say = log or (lambda _msg: None)
    mesh = np.asarray(mesh, float)
    rule.setdefault("max_length", float(np.diff(mesh).max()))
    result: RefinementResult | None = None
    upd, modes, prev = MeshUpdate(mesh, np.ones(len(mesh) - 1, dtype=int), 0), None, None
    for _ in range(max_rounds):
        nlp, sol, rec, est = _round(
            make_nlp, upd, guess, first, measure, max_intervals, resolve_options, modes, prev
        )
        first = None
        result = result or RefinementResult(sol, nlp)
        say(_round_line(len(result.rounds) + 1, rec, sol))
        if _record(result, nlp, sol, rec, est, tol):
            return result
        g = nlp.grid
        sw = _switches(nlp, sol) if switch_aware else None
        upd = refine_mesh(
            g.mesh, est, tol, estimate_order(g.method, g.degree), max_intervals=max_intervals,
            switches=sw, **rule,
        )  # fmt: skip
        if upd.intervals == g.intervals and np.allclose(upd.mesh, g.mesh, rtol=0, atol=1e-15):
            result.reason = f"the mesh cannot grow beyond {max_intervals} intervals"
            return result
        g2, how = _grid_like(g, upd.mesh), (carry_modes, prefer_moving, stop_overshoot)
        guess, modes = _carried(nlp, sol, g2, *how)
        prev = (nlp, sol) if warm_duals else None
    assert result is not None
    result.reason = result.reason or f"{max_rounds} rounds"
    return result


def _round_line(k: int, rec: RefinementRound, sol: Solution) -> str:
    """The log line of refinement round ``k``."""
    return (
        f"mesh round {k}: N = {rec.intervals}, {sol.status}, "
        f"{sol.iterations} iterations, error {rec.error:.2e}, J {sol.objective:.6g}"
    )


def _carried(
    nlp: Any, sol: Solution, g2: Grid, carry: bool, prefer_moving: bool, overshoot: bool = False
) -> tuple[Guess, np.ndarray | None]:
    """The next round's guess on ``g2`` (:func:`interpolate_solution`) and its start modes
    (:func:`transfer_modes`, with the guess's ``mode_rates`` when ``overshoot``; None when
    not ``carry`` or the NLP has no modes)."""
    guess = interpolate_solution(sol, nlp.grid, g2)
    M = _point_modes(nlp, sol) if carry else None
    if M is None:
        return guess, None
    rates = nlp.mode_rates(guess) if overshoot and hasattr(nlp, "mode_rates") else None
    return guess, transfer_modes(M, nlp.grid, g2, prefer_moving, rates)


def _record(
    result: RefinementResult,
    nlp: Any,
    sol: Solution,
    rec: RefinementRound,
    est: np.ndarray,
    tol: float,
) -> bool:
    """Add a round to ``result`` (keeping the successful solve with the smallest estimate);
    whether the loop stops here (a failed solve, or converged)."""
    kept = [r.error for r in result.rounds if r.success]
    result.rounds.append(rec)
    result.meshes.append(nlp.grid.mesh)
    result.estimates.append(est)
    if not sol.success:
        result.reason = f"the solve on {rec.intervals} intervals failed ({sol.status})"
        return True
    if not kept or rec.error < min(kept):
        result.solution, result.nlp = sol, nlp
    if rec.error <= tol:
        result.converged, result.reason = True, f"estimate {rec.error:.2e} <= {tol:g}"
    return result.converged


def _round(
    make_nlp: Callable[[np.ndarray], Refinable],
    upd: MeshUpdate,
    guess: Guess | None,
    first: tuple[Refinable, Solution] | None,
    measure: Measure,
    max_intervals: int,
    options: dict[str, Any] | None = None,
    modes: np.ndarray | None = None,
    prev: tuple[Any, Solution] | None = None,
) -> tuple[Any, Solution, RefinementRound, np.ndarray]:
    """One round: build on ``upd.mesh`` and solve from ``guess`` (or take ``first``); its
    record and per-interval estimate.  ``prev``: the previous round's NLP and solution, whose
    multipliers start the solve (:func:`interpolate_duals`, :data:`DUAL_OPTIONS`) when they
    fit the new NLP."""
    t0 = time.perf_counter()
    if first is not None:
        nlp, sol = first
        build, solve = float(getattr(nlp, "build_time", 0.0)), sol.solve_time
    else:
        nlp = make_nlp(upd.mesh)
        if modes is not None and hasattr(nlp, "set_start_modes"):
            nlp.set_start_modes(modes)
        duals = None if prev is None or guess is None else _moved_duals(prev, nlp)
        if duals is not None:
            assert guess is not None
            guess = Guess(guess.x, guess.z, guess.u, *duals)
            options = {**(options or {}), **DUAL_OPTIONS}
        t1 = time.perf_counter()
        takes = options is not None and "options" in inspect.signature(nlp.solve).parameters
        sol = nlp.solve(guess, options=options) if takes else nlp.solve(guess)
        build, solve = t1 - t0, time.perf_counter() - t1
    ce = collocation_errors(nlp.dae, sol)
    est = interval_errors(measure, ce, nlp.dae, nlp.grid.duration / max_intervals)
    rec = RefinementRound(
        nlp.grid.intervals,
        float(est.max(initial=0.0)),
        sol.objective,
        sol.iterations,
        sol.success,
        sol.status,
        build,
        solve,
        upd.merged,
        upd.cuts,
    )
    return nlp, sol, rec, est


def _moved_duals(prev: tuple[Any, Solution], nlp: Any) -> tuple[np.ndarray, ...] | None:
    """The previous round's multipliers on ``nlp`` (a stage's ``nlp`` or the NLP itself)."""
    src, tgt = (getattr(o, "nlp", o) for o in (prev[0], nlp))
    if not (hasattr(src, "rows") and hasattr(tgt, "rows")):
        return None
    return interpolate_duals(prev[1], src, tgt)


def _point_modes(nlp: Any, sol: Solution) -> np.ndarray | None:
    modes = getattr(nlp, "point_modes", None)
    return None if modes is None else modes(sol)


def _switches(nlp: Any, sol: Solution) -> np.ndarray | None:
    M = _point_modes(nlp, sol)
    return None if M is None else switch_times(sol.grid, M)


def interval_errors(
    measure: Measure, ce: CollocationErrors, dae: DAE | None = None, stiff_time: float = 0.0
) -> np.ndarray:
    """(N,) the per-interval error a measure bounds.

    ``"all"``: the estimate (``CollocationErrors.per_interval``); ``"ode"``: its ODE part
    (``ode_per_interval``: the local state error; an algebraic variable that jumps inside an
    interval -- a friction-mode switch -- keeps the algebraic part O(1) at any h);
    ``"slow"``: the ODE part over the state rows whose relaxation time ``E x_scale /
    ode_scale`` (s) is at least ``stiff_time`` (:func:`refine_solve`: the duration over
    ``max_intervals``).  A stiff row's estimate is its mean scaled residual, not an
    integrated error (:func:`~kamambare_ocp.transcription.collocation_errors`): a step of the
    control at a node (the motor voltage; L/R = 0.1 ms) keeps it O(1) at any h while the
    state error the step causes dies out within the relaxation time.  A function of the
    estimate: its value.
    """
    if callable(measure):
        return np.asarray(measure(ce), float)
    if measure == "all":
        return ce.per_interval
    if measure == "ode":
        return ce.ode_per_interval
    if measure == "slow":
        if dae is None:
            raise ValueError("measure 'slow' needs the DAE")
        E = np.asarray(dae.mass_diag, float)
        with np.errstate(divide="ignore", invalid="ignore"):
            relax = E * np.asarray(dae.x_scale, float) / np.asarray(dae.ode_scale, float)
        slow = np.flatnonzero(relax >= stiff_time)
        return ce.ode[slow].max(axis=0, initial=0.0)
    raise ValueError(f"measure must be 'all', 'ode', 'slow' or a function, got {measure!r}")


def _grid_like(g: Grid, mesh: np.ndarray) -> Grid:
    return make_grid(g.method, g.degree, len(mesh) - 1, g.duration, mesh)


def uniform_mesh(intervals: int) -> np.ndarray:
    """(N + 1,) boundaries of ``intervals`` equal intervals."""
    return np.linspace(0.0, 1.0, intervals + 1)


__all__ = [
    "RESOLVE_OPTIONS",
    "MeshUpdate",
    "Refinable",
    "RefinementResult",
    "RefinementRound",
    "estimate_order",
    "DUAL_OPTIONS",
    "interpolate_duals",
    "interpolate_solution",
    "interval_errors",
    "refine_mesh",
    "refine_solve",
    "switch_times",
    "transfer_modes",
    "uniform_mesh",
]

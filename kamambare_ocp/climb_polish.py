"""The per-phase polish of a climb: each phase of the result solved again on its own mesh.

The joint NLP puts every phase on one grid of ``nodes`` intervals on the normalised time, so a
90 s swing has 9 s intervals and the bursts at the ends of every phase (the joint rates go
from rest to their bound within tens of milliseconds) are not resolved: the open-loop replay
drifts (docs/performance.md, "The climb's replays").  The polish solves every phase alone, as
an ordinary stage, with the joint optimum's duration and the planned end poses (the phases'
boundary conditions; the joins stay exact), on a finer mesh: a push on ``nodes`` intervals
graded geometrically from ``h0`` at both ends (:func:`graded_mesh`), a swing or a lift with
the stand-alone swing's defaults (Coulomb friction modes, screening and its mesh refinement)
or the climb's smooth friction on ``nodes`` uniform intervals.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from .climb_spec import Polish
from .results import StageResult, solve_problem
from .spec import Problem


def graded_mesh(n: int, duration: float, h0: float, ratio: float) -> list[float]:
    """``n`` intervals as fractions of ``duration`` (s): geometric from ``h0`` s at both ends by
    ``ratio`` until they reach the uniform width of the intervals left in the middle (all
    uniform when ``h0`` is wider than that)."""
    g = np.zeros(0)
    for m in range(n // 2 + 1):
        g = h0 * ratio ** np.arange(m)
        mid = (duration - 2 * g.sum()) / (n - 2 * m) if n > 2 * m else 0.0
        if m == n // 2 or h0 * ratio**m >= mid:
            break
    if mid <= 0 or (len(g) and g[-1] > mid):  # the grading does not fit: uniform
        return [float(v) for v in np.linspace(0.0, 1.0, n + 1)]
    h = np.r_[g, np.full(n - 2 * len(g), mid), g[::-1]]
    mesh = np.r_[0.0, np.cumsum(h)] / duration
    mesh[-1] = 1.0
    return [float(v) for v in mesh]


def polish_problem(pr: Problem, polish: Polish) -> Problem:
    """A phase's problem as the polish solves it (module docstring)."""
    n = polish.nodes
    if pr.stage == "pushing_stage":
        mesh = graded_mesh(n, pr.horizon.duration, polish.h0, polish.ratio)
        return pr.with_overrides(
            horizon={"nodes": n}, transcription={"mesh": mesh, "mesh_tolerance": "off"}
        )
    if polish.swing_friction == "coulomb":  # the stand-alone swing's defaults
        return pr.with_overrides(
            horizon={"nodes": n},
            transcription={"mesh": None, "mesh_tolerance": None},
            strategy={"friction": None, "screening": True},
        )
    return pr.with_overrides(horizon={"nodes": n}, transcription={"mesh_tolerance": "off"})


def polish_phases(
    problems: list[Problem], polish: Polish, say: Callable[[str], None]
) -> tuple[list[StageResult], list[dict[str, Any]]]:
    """Solve every phase's :func:`polish_problem` (``problems``: the result's phases with
    their optimal durations) from its stage's own guess, re-simulated; returns the results and
    one record per phase (status, iterations, intervals, objective)."""
    out, info = [], []
    for k, pr in enumerate(problems):
        pp = polish_problem(pr, polish)
        say(f"polish {k + 1}/{len(problems)} {pr.name} ({pr.horizon.duration:.4g} s)")
        res = solve_problem(pp, log=lambda m, n=pr.name: say(f"  {n}: {m}"))
        s = res.summary
        info.append(
            {
                "name": pr.name,
                "status": s["status"],
                "success": s["success"],
                "iterations": s["iterations"],
                "intervals": int(res.solution.grid.intervals) if res.solution else None,
                "solve_time_s": s["solve_time_s"],
                "objective_J": s["objective"],
            }
        )
        out.append(res)
    return out, info


__all__ = ["graded_mesh", "polish_phases", "polish_problem"]

"""One NLP for every phase of a climb ("parallel phases" on a common normalised time).

Each phase ``k`` declares its stage on one :class:`~kamambare_ocp.ocp.builder.OCPBuilder`
with the name prefix ``p<k>.`` and its duration ``T_k`` as a decision variable (a state with
zero dynamics, bounded by the phase's bounds): its dynamics and its Lagrange integrand are
multiplied by ``T_k`` on the common time ``s`` in [0, 1], so every phase has the same number
of intervals.  The rows:

* each phase's own path rows and boundary conditions (at rest at both ends, so the joint
  rates are zero at every grip change);
* ``sum_k T_k = T_total`` (the average speed);
* continuity: the planner (:mod:`kamambare_ocp.gait`) gives every phase the end
  configurations of its neighbours (platform pose and the 16 joint angles), which the phases'
  boundary conditions impose, so consecutive phases join by construction; the joins of the
  solved motion are measured after the solve (:func:`kamambare_ocp.climb.measure_joins`).

The objective is the sum of the phases' energies, so the sequential solve (fixed durations)
is a feasible point with the same objective: it is the initial guess.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from .ocp.builder import Layout, OCPBuilder
from .ocp.strategies import Plan, Solve, SolveContext, run_plan
from .spec import Problem
from .stages.common import solver_options
from .stages.pushing_model import declare_minimal_into
from .stages.swing import SwingModel, declare_swing_into
from .stages.swing_rows import SwingRows
from .transcription import CollocationNLP, Guess, Solution, make_grid, quadrature_weights

#: the joint objective is divided by this (J)
COST_SCALE = 100.0
#: Ipopt options of the joint solve (those of the pushing stage: "acceptable" must be feasible)
JOINT_OPTIONS: dict[str, Any] = {"acceptable_constr_viol_tol": 1e-7, "mumps_pivtol": 1e-4}


def prefix(k: int) -> str:
    """Name prefix of phase ``k``'s blocks."""
    return f"p{k}."


@dataclass
class JointPhase:
    """Phase ``k`` of the joint NLP: its stage (for the layout and the models) and bounds."""

    k: int
    stage: Any
    bounds: tuple[float, float]


class JointClimbNLP:
    """The climb's phases in one NLP (module docstring).

    Parameters
    ----------
    stages
        The built stage of every phase (``make_stage`` of its sequential problem), in order.
    bounds
        ``(least, largest)`` duration of every phase, s.
    total_time
        Sum of the durations, s.
    grip
        Phases (indices) whose swing declares the holding grippers' envelope rows
        (:func:`~kamambare_ocp.stages.swing_grip.declare_holding_grip_rows`, as the stand-alone
        swing's :func:`~kamambare_ocp.stages.swing_grip.swing_grip_pass` adds them).
    """

    def __init__(
        self,
        stages: list[Any],
        bounds: list[tuple[float, float]],
        total_time: float,
        grip: frozenset[int] = frozenset(),
    ) -> None:
        t0 = time.perf_counter()
        self.grip = frozenset(grip)
        self.phases = [
            JointPhase(k, st, bd) for k, (st, bd) in enumerate(zip(stages, bounds, strict=True))
        ]
        self.total_time = float(total_time)
        first = stages[0].problem
        nodes = {st.problem.horizon.nodes for st in stages}
        if len(nodes) != 1:
            raise ValueError(f"every phase needs the same number of intervals, got {sorted(nodes)}")
        tr = first.transcription
        self.grid = make_grid(tr.method, tr.degree, nodes.pop(), 1.0)
        self.dae, self.boundary, self.layout = self._declare()
        opts = solver_options(first, JOINT_OPTIONS)
        if first.solver.linear_solver != "mumps":
            opts.pop("mumps_pivtol")
        self.nlp = CollocationNLP(
            self.dae,
            self.boundary,
            self.grid,
            cost_scale=COST_SCALE,
            solver_options=opts,
            parallel=first.strategy.threads,
            compile=first.solver.compile,
        )
        self.build_time = time.perf_counter() - t0

    def _declare(self) -> tuple[Any, Any, Layout]:
        s = ca.SX.sym("s")
        b = OCPBuilder(time=s)
        cost = 0
        durations = []
        for ph in self.phases:
            st, P = ph.stage, prefix(ph.k)
            Tn = st.problem.horizon.duration
            T = b.state(
                P + "duration", [P + "duration"], lb=ph.bounds[0], ub=ph.bounds[1], scale=Tn
            )
            b.ode(P + "duration", ca.SX.zeros(1))
            durations.append(T)
            if st.problem.stage == "pushing_stage":
                if st.coupler is None:
                    raise ValueError("a climb's pushes use minimal coordinates")
                cost = cost + declare_minimal_into(b, st.model, st.bounds, None, P, T, Tn)
            else:
                md = st.model
                model = SwingModel(md.setup, md.full, md.friction, s=s)
                rows = SwingRows(model)
                cost = cost + declare_swing_into(
                    b, model, rows, rows.everything(), st.bounds, P, T, Tn, ph.k in self.grip
                )
        b.initial("total_time", sum(durations) - self.total_time, scale=self.total_time)
        b.objective(cost)
        return b.build()

    # ------------------------------------------------------------------ guesses
    def guess(self, solutions: list[Solution | Guess], durations: list[float]) -> Guess:
        """The joint guess from each phase's own solution (same grid size) and duration."""
        vals: dict[str, np.ndarray] = {}
        for ph, sol, T in zip(self.phases, solutions, durations, strict=True):
            P = prefix(ph.k)
            for name, blk in ph.stage.layout.blocks.items():
                if blk.kind != "p":
                    vals[P + name] = ph.stage.layout.get(sol, name)
            vals[P + "duration"] = np.array([[T]])
        return self.layout.guess(vals, self.grid.points)

    def phase_values(self, sol: Solution, k: int, stage: Any) -> dict[str, np.ndarray]:
        """Phase ``k``'s blocks of a joint solution, by the names of ``stage``'s layout."""
        P = prefix(k)
        return {
            name: self.layout.get(sol, P + name)
            for name, blk in stage.layout.blocks.items()
            if blk.kind != "p"
        }

    def durations(self, sol: Solution) -> list[float]:
        """The phases' durations (s) in a joint solution."""
        return [float(self.layout.get(sol, prefix(ph.k) + "duration")[0, 0]) for ph in self.phases]

    def solve(
        self, guess: Guess, options: dict[str, Any] | None = None, interrupted: Any = None
    ) -> Solution:
        """One solve from ``guess`` with the Ipopt ``options`` on top of the NLP's (the
        strategies' plan: a single round)."""
        ctx = SolveContext(self.nlp, self.layout)
        if interrupted is not None:
            ctx.interrupted = interrupted
        return run_plan(ctx, Plan(Solve(options or {}), [], 1), guess)


def phase_solution(joint: JointClimbNLP, sol: Solution, k: int, stage: Any) -> Solution:
    """Phase ``k`` of a joint solution as a :class:`Solution` of its own ``stage`` (built on
    the phase's optimal duration): the same point values on the stage's grid; the objective is
    the phase's energy (its integrand by the stage's quadrature)."""
    lay = stage.layout
    arr = {
        kd: np.zeros((n, joint.grid.points))
        for kd, n in (("x", lay.nx), ("z", lay.nz), ("u", lay.nu))
    }
    for name, v in joint.phase_values(sol, k, stage).items():
        blk = lay.block(name)
        arr[blk.kind][blk.start : blk.start + blk.size] = v
    dae = stage.dae
    p = np.asarray(dae.p_default, float)
    pa = (p,) if dae.np else ()
    S = stage.grid.t / stage.grid.duration
    l_pts = np.array(dae.cost.map(stage.grid.points)(arr["x"], arr["z"], arr["u"], S[None, :], *pa))
    objective = float(l_pts.ravel() @ quadrature_weights(stage.grid))
    return Solution(
        grid=stage.grid,
        x=arr["x"],
        z=arr["z"],
        u=arr["u"],
        objective=objective,
        success=sol.success,
        status=sol.status,
        iterations=sol.iterations,
        solve_time=sol.solve_time,
        build_time=sol.build_time,
        max_constraint_violation=sol.max_constraint_violation,
        max_defect=sol.max_defect,
        stats={"rounds": sol.stats.get("rounds", []), "joint_solve": True},
        p=p,
    )


def problems_with_durations(problems: list[Problem], durations: list[float]) -> list[Problem]:
    """The phases' problems with the joint optimum's durations."""
    return [
        pr.with_overrides(horizon={"duration": T})
        for pr, T in zip(problems, durations, strict=True)
    ]


__all__ = [
    "COST_SCALE",
    "JointClimbNLP",
    "JointPhase",
    "phase_solution",
    "prefix",
    "problems_with_durations",
]

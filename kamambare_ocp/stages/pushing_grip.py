"""The pushing stage's grip envelope, verified and added when the optimum needs it.

The rows of the grippers' envelope (:func:`.pushing_model.declare_grip_rows`) make the
minimal-coordinate NLP larger (the wrench as a variable, eight dynamics rows instead of two):
about 2.5 times the time per iteration.  So the stage first solves without them; if the optimum
keeps every gripper within its envelope it is also the optimum with the rows (a KKT point of
the problem without a constraint that it satisfies is one of the problem with it), otherwise
the NLP is rebuilt with the rows and re-solved (a screening of the rows, verified).  With
``robot.grip.enforce: false`` the rows are never added.
"""

from __future__ import annotations

from typing import Any

from ..ocp.strategies import SolveContext, run_plan
from ..transcription import Solution
from .common import with_grip_pass
from .pushing_model import declare_full, declare_minimal

#: relative tolerance of the envelope check of an optimum without the rows
GRIP_TOL = 1e-6


def within_envelope(stage: Any, sol: Solution) -> tuple[bool, float]:
    """Whether every gripper of a solution keeps within ``1 / safety_factor`` of its envelope,
    and the largest share used."""
    grip = stage.robot.grip
    cols = stage.columns(sol)
    worst = max(float(v.max()) for k, v in cols.items() if k.endswith("_grip_use"))
    return worst <= (1 + GRIP_TOL) / grip.safety_factor, worst


def build_grip_nlp(stage: Any) -> None:
    """Rebuild the stage's NLP with the envelope rows (``stage.dae, boundary, layout, nlp``)."""
    coul = stage.friction == "coulomb"
    if stage.coupler is not None:
        fs = 1.0 if stage.continuation or coul else None
        dae, bnd, lay = declare_minimal(stage.model, stage.bounds, fs, grip=True, coulomb=coul)
    else:
        fs = 1.0 if stage.continuation else None
        dae, bnd, lay = declare_full(stage.model, stage.bounds, fs, coul, grip=True)
    stage.dae, stage.boundary, stage.layout = dae, bnd, lay
    stage.nlp = stage.build_nlp()
    stage._bounds = (stage.nlp.lbx.copy(), stage.nlp.ubx.copy())  # without friction modes
    stage.grip_rows = True


def grip_pass(stage: Any, sol: Solution, plan_of: Any, interrupted: Any = None) -> Solution:
    """Verify a solution against the envelope; if it leaves it, rebuild with the rows and
    solve again with the stage's plan from its initial guess (``plan_of(guess) -> Plan``; a
    warm start from the optimum without the rows was measured worse: N = 10, peel <= 10 N m,
    721 iterations to 171.3 J against 199 to 159.7 J).  The rounds of both passes are in
    ``stats["rounds"]`` and in ``iterations`` and ``solve_time``; ``stats["grip_rows"]`` says
    whether the rows were needed."""
    if not stage.robot.grip.enforce or getattr(stage, "grip_rows", False):
        sol.stats["grip_rows"] = bool(getattr(stage, "grip_rows", False))
        return sol
    ok, worst = within_envelope(stage, sol) if sol.success else (True, 0.0)
    sol.stats["grip_rows"] = False
    if ok:
        return sol
    build_grip_nlp(stage)
    g0 = stage.initial_guess()
    plan = plan_of(g0)
    ctx = SolveContext(stage.nlp, stage.layout)
    if interrupted is not None:
        ctx.interrupted = interrupted
    sol2 = run_plan(ctx, plan, g0)
    sol2 = with_grip_pass(sol, sol2, worst)  # the rounds of both passes
    sol2.stats["grip_rows"] = True
    stage.grip_plan = plan
    return sol2


__all__ = ["GRIP_TOL", "build_grip_nlp", "grip_pass", "within_envelope"]

"""A climb end to end: plan the trot, solve it phase by phase, then all phases in one NLP.

:func:`run_climb` plans the phases (:mod:`kamambare_ocp.gait`), solves them one after the
other with the planned durations (the *sequential* solve, the paper's 40 s / 60 s split),
then solves the joint NLP with free durations (:mod:`kamambare_ocp.climb_nlp`) from that
sequential solution.  The joint optimum is kept when it converged and costs no more than the
sequential one; otherwise the sequential solve is the result (the fallback).  Each phase of
the result is an ordinary stage result directory (``results.save_result``, so ``verify``
works on it), written under ``<out>/<climb>/`` with ``climb_summary.json`` listing them in
order; the sequential phases go to ``<out>/<climb>/sequential/`` when the joint optimum won.
A climb is written in one step (a temporary sibling swapped into place), so an interrupted write
leaves the earlier climb and nothing of it stays in a new one.  A climb with a phase that did
not converge goes to ``<climb>.failed`` (the phases up to it, that one as ``<phase>.failed``);
one whose joins, limits or re-simulations do not check out goes there too, one
with a phase whose re-simulation is outside ``verify``'s tolerances to ``<climb>.unverified``
(``climb_summary.json``: ``verify_failures`` per phase); neither replaces a good climb.  An
open-loop unstable push is verified in closed loop instead, and labelled so (``verified_by``,
:mod:`kamambare_ocp.closed_loop_verification`).
"""

from __future__ import annotations

import json
import math
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from . import atomic, interrupts
from .climb_nlp import JointClimbNLP, phase_solution, problems_with_durations
from .climb_polish import polish_phases
from .climb_spec import ClimbSpec, load_climb
from .closed_loop_verification import CLOSED_LOOP, phase_verification
from .errors import InputError
from .gait import LEGS, ClimbPlan, plan_climb, sequential_phases
from .measures import singularity_summary
from .ocp.strategies import warm
from .replay import replay
from .results import (
    FAILED_SUFFIX,
    UNVERIFIED_SUFFIX,
    StageResult,
    build_checked,
    remove_outdated,
    save_result,
    solve_problem,
    summarize,
    verify_result,
)
from .spec import Problem
from .stages import make_stage
from .transcription import Guess, Solution
from .verification import Tolerances

CLIMB_SUMMARY = "climb_summary.json"
SEQUENTIAL = "sequential"
#: largest jump of a joint angle (rad) or the platform pose (m, rad) between phases accepted
JOIN_TOL = 1e-8

Log = Callable[[str], None]


# ------------------------------------------------------------------------------ phases
def finish_phase(stage: Any, sol: Solution, construction: float, say: Log) -> StageResult:
    """A phase's result from a solution of its own stage: columns, re-simulation (when the
    solve succeeded), baseline and summary, as :func:`results.solve_problem` writes them."""
    problem = stage.problem
    columns = stage.columns(sol)
    verification = None
    if sol.success:
        verification = replay(problem, stage.robot, columns)
        verification = {k: v for k, v in verification.items() if not isinstance(v, np.ndarray)}
    summary = summarize(
        stage,
        sol,
        columns,
        verification=verification,
        baseline=stage.baseline(),
        multistart=None,
        construction_time=construction,
    )
    try:
        summary["singularity"] = singularity_summary(summary, columns)
    except Exception as exc:  # noqa: BLE001 - a report, never a reason to lose a solve
        summary["singularity"] = {"error": f"{exc.__class__.__name__}: {exc}"}
    drift = (verification or {}).get("max_joint_drift")
    shown = "none" if drift is None else f"{drift:.3g} rad"
    say(f"  {problem.name}: re-simulated, joint drift {shown}")
    return StageResult(summary, columns, solution=sol)


def solve_phase(pr: Problem, widths: tuple[float, ...], compile_steps: bool, say: Log) -> Any:
    """Solve one phase (:func:`results.solve_problem`); a swing or a lift first with the
    friction sign smoothed over each of ``widths`` (rad/s, wider than the robot's), each
    solve warm-started from the one before (primal and duals; the continuation of
    :func:`solve_joint`; the pushes have their own friction continuation).  A failed step
    falls back to the stage's own guess.  Returns the phase's result and the steps' solve
    time (s)."""
    own = pr.resolved_robot().friction.sign_width
    steps = [w for w in widths if w > own] if pr.stage == "leg_on_air" else []
    guess: Guess | None = None
    t_steps = 0.0
    for w in steps:
        step_pr = with_sign_width([pr], w, compile_steps)[0]
        stage, construction = build_checked(step_pr)
        step = solve_problem(step_pr, verify=False, guess=guess, built=(stage, construction))
        s = step.summary
        say(f"  {pr.name}: width {w:g} rad/s: {s['status']}, {s['iterations']} iterations, "
            f"{s['solve_time_s']:.1f} s")  # fmt: skip
        t_steps += s["solve_time_s"]
        guess = warm(step.solution)[0] if step.success else None
        if guess is None:
            break
    log = lambda m, n=pr.name: say(f"  {n}: {m}")  # noqa: E731
    built = build_checked(pr)
    if guess is not None and len(guess.lam_g) != len(built[0].nlp.lbg):
        guess = Guess(guess.x, guess.z, guess.u)  # another row set (the grip rows): primal only
    res = solve_problem(pr, log=log, guess=guess, built=built)
    if guess is not None and not res.success:  # the continuation did not help: cold
        res = solve_problem(pr, log=lambda m, n=pr.name: say(f"  {n} (cold): {m}"))
    return res, t_steps


def solve_sequential(
    problems: list[Problem], say: Log, widths: tuple[float, ...] = (), compile_steps: bool = False
) -> tuple[list[StageResult], float]:
    """Solve the phases one after the other (:func:`solve_phase`); stops at the first
    failure.  Returns the results and the summed solve time (s, every step and round)."""
    out, t_solve = [], 0.0
    for k, pr in enumerate(problems):
        say(f"sequential {k + 1}/{len(problems)} {pr.name} ({pr.horizon.duration:.4g} s)")
        res, t_steps = solve_phase(pr, widths, compile_steps, say)
        s = res.summary
        rounds = s.get("solver_rounds") or []
        say(
            f"  {pr.name}: {s['status']} in {len(rounds) or 1} round(s), "
            f"{s['objective']:.6g} J, solve {s['solve_time_s']:.1f} s"
        )
        out.append(res)
        t_solve += t_steps
        t_solve += sum(r["solve_time"] for r in rounds) if rounds else s["solve_time_s"]
        if not res.success:
            break
    return out, t_solve


def with_sign_width(problems: list[Problem], width: float, compile_nlp: bool) -> list[Problem]:
    """The phases' problems with the friction sign smoothed over ``width`` (rad/s) and the
    NLPs compiled or not (``compile_nlp``)."""
    return [
        pr.with_overrides(
            robot={"friction": {"sign_width": width}}, solver={"compile": compile_nlp}
        )
        for pr in problems
    ]


def _joint_nlp(
    plan: ClimbPlan, problems: list[Problem], grip: frozenset[int] = frozenset()
) -> tuple[JointClimbNLP, float]:
    """The joint NLP of ``problems`` (its phase stages built too; the holding grippers' rows
    in the phases ``grip``) and its build time (s)."""
    t0 = time.perf_counter()
    stages = [make_stage(pr) for pr in problems]
    nlp = JointClimbNLP(stages, [ph.bounds for ph in plan.phases], plan.total_time, grip)
    return nlp, time.perf_counter() - t0


def _round(width: float, nlp: JointClimbNLP, sol: Solution, build: float) -> dict[str, Any]:
    return {
        "sign_width": width,
        "grip_rows": sorted(nlp.grip),
        "status": sol.status,
        "success": sol.success,
        "iterations": sol.iterations,
        "build_time_s": build,
        "solve_time_s": sol.solve_time,
        "objective_J": sol.objective,
        "durations_s": nlp.durations(sol) if sol.success else None,
    }


def _width_continuation(
    plan: ClimbPlan, problems: list[Problem], seq: list[StageResult], say: Log
) -> tuple[Solution, JointClimbNLP, list[dict[str, Any]]]:
    """The joint NLP from the sequential solution through the continuation in the friction
    sign's width (``climb.joint``: each step warm-started from the one before; a failed step
    falls back to the sequential guess): the last solution, its NLP and the rounds.  The
    swings whose sequential solve needed the holding grippers' rows (:func:`needs_grip_rows`)
    have them in the joint NLP from the start (their guess lies on the envelope)."""
    js = plan.spec.joint
    own = problems[0].resolved_robot().friction.sign_width
    steps = [w for w in js.sign_widths if w > own] + [own]
    grip = frozenset(
        k
        for k, (r, pr) in enumerate(zip(seq, problems, strict=True))
        if pr.stage == "leg_on_air" and needs_grip_rows(r.summary)
    )  # the joint NLP has envelope rows for swings only (:func:`_limits_held` checks pushes)
    rounds: list[dict[str, Any]] = []
    prev: Solution | None = None
    for w in steps:
        prs = problems if w == own else with_sign_width(problems, w, js.compile_steps)
        nlp, build = _joint_nlp(plan, prs, grip)
        say(f"joint NLP of {len(prs)} phases, friction sign width {w:g} rad/s, built in "
            f"{build:.1f} s ({nlp.grid.points} points, {nlp.layout.nw * nlp.grid.points} "
            "variables)")  # fmt: skip
        seq_guess = nlp.guess([r.solution for r in seq], [pr.horizon.duration for pr in problems])
        guess, opts = (seq_guess, None) if prev is None else warm(prev)
        sol = nlp.solve(guess, opts)
        rounds.append(_round(w, nlp, sol, build))
        if not sol.success and prev is not None:  # a warm step failed: cold, from the guess
            sol = nlp.solve(seq_guess)
            rounds.append(_round(w, nlp, sol, 0.0))
        say(f"joint solve (width {w:g}): {sol.status}, {sol.iterations} iterations, "
            f"{sol.objective:.6g} J, {sol.solve_time:.1f} s")  # fmt: skip
        prev = sol if sol.success else None
    return sol, nlp, rounds


def needs_grip_rows(summary: dict[str, Any]) -> bool:
    """Whether a phase's solve added the holding grippers' rows (a swing's
    :func:`~kamambare_ocp.stages.swing_grip.swing_grip_pass`: rounds ``grip_rows/...``)."""
    rounds = summary.get("solver_rounds") or []
    return any(str(r.get("strategy", "")).startswith("grip_rows/") for r in rounds)


def grip_overuse(nlp: JointClimbNLP, sol: Solution, problems: list[Problem]) -> list[int]:
    """The swing phases (indices) of a joint solution whose holding grippers leave their
    envelope and that have no envelope rows yet: the check of the stand-alone swing
    (:func:`~kamambare_ocp.stages.swing_grip.swing_grip_pass`: the largest use over
    ``1 / safety_factor``), on each phase's own stage at its optimal duration."""
    out = []
    for k, (pr, T) in enumerate(zip(problems, nlp.durations(sol), strict=True)):
        if pr.stage != "leg_on_air" or k in nlp.grip:
            continue
        stage = make_stage(pr.with_overrides(horizon={"duration": T}))
        hr = stage.holding
        if hr is None or not hr.grip.enforce:
            continue
        cols = stage.columns(phase_solution(nlp, sol, k, stage))
        worst = max(float(v.max()) for c, v in cols.items() if c.endswith("_grip_use"))
        if worst > (1 + 1e-6) / hr.grip.safety_factor:
            out.append(k)
    return out


def _grip_pass(
    plan: ClimbPlan,
    problems: list[Problem],
    nlp: JointClimbNLP,
    sol: Solution,
    rounds: list[dict[str, Any]],
    say: Log,
) -> tuple[Solution, JointClimbNLP]:
    """A joint optimum whose swings leave the holding grippers' envelope
    (:func:`grip_overuse`) is solved again with those phases' envelope rows, from its primal
    point (another row set: no duals), until no phase leaves it; a failed re-solve is the
    result (the climb falls back to the sequential solve)."""
    own = problems[0].resolved_robot().friction.sign_width
    while sol.success:
        over = grip_overuse(nlp, sol, problems)
        if not over:
            break
        nlp, build = _joint_nlp(plan, problems, nlp.grip | set(over))
        say("joint solve leaves the holding grippers' envelope in "
            f"{', '.join(problems[k].name for k in over)}: again with their rows")  # fmt: skip
        sol = nlp.solve(Guess(sol.x, sol.z, sol.u))
        rounds.append(_round(own, nlp, sol, build))
        say(f"joint solve (grip rows): {sol.status}, {sol.iterations} iterations, "
            f"{sol.objective:.6g} J, {sol.solve_time:.1f} s")  # fmt: skip
    return sol, nlp


def solve_joint(
    plan: ClimbPlan, problems: list[Problem], seq: list[StageResult], say: Log
) -> dict[str, Any]:
    """The joint NLP from the sequential solution (:func:`_width_continuation`), within the
    holding grippers' envelope (:func:`_grip_pass`); returns its solution, the NLP, its phase
    results (on the optimal durations), its rounds and timings."""
    sol, nlp, rounds = _width_continuation(plan, problems, seq, say)
    sol, nlp = _grip_pass(plan, problems, nlp, sol, rounds, say)
    out: dict[str, Any] = {
        "solution": sol,
        "nlp": nlp,
        "rounds": rounds,
        "build_time": sum(r["build_time_s"] for r in rounds),
        "solve_time": sum(r["solve_time_s"] for r in rounds),
        "iterations": sum(r["iterations"] for r in rounds),
        "results": None,
    }
    if not sol.success:
        return out
    durations = nlp.durations(sol)
    results = []
    for k, pr in enumerate(problems_with_durations(problems, durations)):
        t1 = time.perf_counter()
        stage = make_stage(pr)
        results.append(
            finish_phase(stage, phase_solution(nlp, sol, k, stage), time.perf_counter() - t1, say)
        )
    out["results"] = results
    return out


# ------------------------------------------------------------------------------ joins
def phase_configurations(res: StageResult) -> tuple[np.ndarray, np.ndarray]:
    """The 16 joint angles and the platform pose ``[x, y, z, yaw]`` at the first and last
    point of a phase result: ``(2, 20)`` rows start and end."""
    pr, cols = res.problem, res.columns
    q = np.zeros((2, 16))
    pose = np.zeros((2, 4))
    if pr.stage == "pushing_stage":
        ps = pr.pushing_stage
        assert ps is not None
        for leg in LEGS:
            for j in range(4):
                name = f"leg{leg}_theta{j + 1}"
                if leg in ps.clinging:
                    q[:, 4 * (leg - 1) + j] = cols[name][[0, -1]]
                else:
                    q[:, 4 * (leg - 1) + j] = ps.locked[leg][j]
        for r, c in enumerate(("platform_x", "platform_y", "platform_z", "platform_yaw")):
            pose[:, r] = cols[c][[0, -1]]
    else:
        lg = pr.leg_on_air
        assert lg is not None
        swing = {s.leg for s in lg.swing}
        for leg in LEGS:
            for j in range(4):
                name = f"leg{leg}_theta{j + 1}"
                if leg in swing:
                    q[:, 4 * (leg - 1) + j] = cols[name][[0, -1]]
                else:
                    q[:, 4 * (leg - 1) + j] = lg.clinging_angles[leg][j]
        pose[:] = [*lg.platform.position, math.radians(lg.platform.yaw_deg)]
    return np.hstack([q, pose])


def measure_joins(results: list[StageResult]) -> dict[str, Any]:
    """Jumps between consecutive phases of the solved motion: every joint angle (rad), the
    platform pose (m, rad) and every joint rate at the grip changes (rad/s, should be 0)."""
    joins = []
    for a, b in zip(results[:-1], results[1:], strict=True):
        ea, sb = phase_configurations(a)[1], phase_configurations(b)[0]
        jump = np.abs(ea - sb)
        rates = [
            float(np.abs(r.columns[c][idx]).max())
            for r, idx in ((a, -1), (b, 0))
            for c in r.columns
            if c.endswith("_rate")
        ]
        joins.append(
            {
                "from": a.summary["name"],
                "to": b.summary["name"],
                "max_joint_jump_rad": float(jump[:16].max()),
                "max_platform_jump": float(jump[16:].max()),
                "max_joint_rate_rad_s": max(rates),
            }
        )
    worst = max((max(j["max_joint_jump_rad"], j["max_platform_jump"]) for j in joins), default=0.0)
    rate = max((j["max_joint_rate_rad_s"] for j in joins), default=0.0)
    return {
        "joins": joins,
        "max_jump": worst,
        "max_rate_at_grip_change": rate,
        "tolerance": JOIN_TOL,
    }


# ------------------------------------------------------------------------------ summary
def phase_entry(res: StageResult, kind: str, cycle: int, bounds: tuple[float, float]) -> dict:
    """One phase of ``climb_summary.json``."""
    s = res.summary
    pr = res.problem
    motors = s["motors"]
    v = s.get("verification") or {}
    return {
        "name": s["name"],
        "kind": kind,
        "cycle": cycle,
        "stage": s["stage"],
        "success": s["success"],
        "status": s["status"],
        "duration_s": pr.horizon.duration,
        "duration_bounds_s": list(bounds),
        "objective_J": s["objective"],
        "energies_J": s["energies_J"],
        "peak_current_A": max(m["max_abs_current"] for m in motors.values()),
        "current_limit_A": pr.limits.current_max,
        "peak_voltage_V": max(m["max_abs_voltage"] for m in motors.values()),
        "voltage_limit_V": pr.limits.voltage_max,
        # the holding grippers' envelope (summary "grip"; None: the phase has none to hold)
        "grip_max_use": (s.get("grip") or {}).get("max_use"),
        "grip_allowed_use": (s.get("grip") or {}).get("allowed_use"),
        "grip_holds": (s.get("grip") or {}).get("holds"),
        "verification": v,
        "resimulated": bool(v) and v.get("failed_at") is None,
        **_replay_checks(res, v),
        "directory": s["name"] if s["success"] else s["name"] + FAILED_SUFFIX,
    }


def _replay_checks(res: StageResult, v: dict[str, Any]) -> dict[str, Any]:
    """The re-simulation's checks of ``verify`` at its default tolerances (1 mm, 10 mrad):
    ``verify_failures``, ``verified_by`` and, for an open-loop unstable push, its closed-loop
    execution (:mod:`kamambare_ocp.closed_loop_verification`)."""
    if not v:
        return {"verify_failures": ["not re-simulated"], "verified_by": None}
    report = {"resimulation": v, "checksum": {"match": True}}
    pv = phase_verification(report, res.summary, res.columns, Tolerances())
    out = {
        "verify_failures": pv["failures"],
        "verified_by": pv["verified_by"],
        "open_loop_failures": pv["open_loop_failures"],
    }
    if "closed_loop" in pv:
        out["closed_loop"] = pv["closed_loop"]
    return out


def _totals(entries: list[dict], height: float) -> dict[str, Any]:
    energies: dict[str, float] = {}
    for e in entries:
        for k, val in e["energies_J"].items():
            energies[k] = energies.get(k, 0.0) + float(val)
    total = sum(e["objective_J"] for e in entries)
    return {
        "objective_J": total,
        "objective_J_per_m": total / height,
        "energies_J": energies,
        "durations_s": [e["duration_s"] for e in entries],
        "total_duration_s": sum(e["duration_s"] for e in entries),
    }


def _limits_held(entries: list[dict]) -> bool:
    """Every phase within its current and voltage limits and, where it has holding grippers,
    their envelope (``grip_holds``: a joint climb's pushes carry no envelope rows, so this is
    where a push that leaves it is caught)."""
    tol = 1e-6
    return all(
        e["peak_current_A"] <= e["current_limit_A"] + tol
        and e["peak_voltage_V"] <= e["voltage_limit_V"] + tol
        and e.get("grip_holds") is not False
        for e in entries
    )


# ------------------------------------------------------------------------------ run
def run_climb(
    path: str | Path,
    out_dir: str | Path,
    *,
    cycles: int | None = None,
    sequential: bool = False,
    nodes: int | None = None,
    force: bool = False,
    log: Log | None = None,
    render: Callable[..., Any] | None = None,
    render_climb: Callable[[Path, dict, list[StageResult]], Any] | None = None,
) -> dict[str, Any]:
    """Plan, solve and save a climb (module docstring); returns ``climb_summary.json``.

    Raises :class:`InputError` for a climb that cannot be planned (``cycle <c>: reason``).
    """
    say = log or (lambda _m: None)
    spec = load_climb(path)
    if cycles is not None:
        spec = spec.with_cycles(cycles)
    if nodes is not None:
        spec = spec.model_copy(update={"nodes": nodes})
    root = Path(out_dir) / spec.name
    if (root / CLIMB_SUMMARY).exists() and not force:
        raise InputError(str(root), "a climb result already exists; use --force to replace it")
    t0 = time.perf_counter()
    plan = plan_climb(spec)
    t_plan = time.perf_counter() - t0
    problems = sequential_phases(plan)
    say(f"planned {spec.n_cycles} cycle(s), {len(problems)} phases, {plan.height:.3g} m in "
        f"{plan.total_time:.4g} s, in {t_plan:.2f} s")  # fmt: skip
    js = spec.joint
    seq, t_seq = solve_sequential(problems, say, js.sign_widths, js.compile_steps)
    seq_entries = [
        phase_entry(r, ph.kind, ph.cycle, ph.bounds)
        for r, ph in zip(seq, plan.phases, strict=False)
    ]
    summary: dict[str, Any] = {
        "name": spec.name,
        "description": spec.description,
        "cycles": spec.n_cycles,
        "height_m": plan.height,
        "total_time_s": plan.total_time,
        "average_speed_m_s": plan.height / plan.total_time,
        "nodes_per_phase": spec.nodes,
        "planning_time_s": t_plan,
        "footholds": plan.footholds,
        "sequential": {
            **_totals(seq_entries, plan.height),
            "solve_time_s": t_seq,
            "phases": seq_entries,
        },  # fmt: skip
        "climb": spec.model_dump(mode="json"),
    }
    final, entries, mode = seq, seq_entries, "sequential"
    seq_total = summary["sequential"]["objective_J"]
    if not all(r.success for r in seq) or len(seq) < len(problems):
        failed = root.with_name(root.name + FAILED_SUFFIX)
        summary.update(success=False, mode="sequential", stages=seq_entries, directory=str(failed))
        _write(failed, summary, seq, [], None, None, say)
        return summary
    if not sequential:
        jres, j_entries, summary["joint"] = _joint_part(plan, problems, seq, say)
        no_worse = summary["joint"]["objective_J"] <= seq_total * (1 + 1e-9)
        if jres is not None and j_entries is not None and no_worse:
            final, entries, mode = jres, j_entries, "joint"
        else:
            say("the joint solve is not used: the sequential solve is the result")
    if spec.polish is not None:
        final, entries, summary["polish"] = _polish(final, entries, plan, spec.polish, say)
    summary.update(mode=mode, stages=entries, **_totals(entries, plan.height))
    root = _conclude(summary, final, root)
    _write(root, summary, final, seq if mode == "joint" else [], render, render_climb, say)
    return summary


def _joint_part(
    plan: ClimbPlan, problems: list[Problem], seq: list[StageResult], say: Log
) -> tuple[list[StageResult] | None, list[dict] | None, dict[str, Any]]:
    """The joint solve (:func:`solve_joint`): its phase results and entries (None when it
    failed) and ``climb_summary.json``'s ``joint`` section."""
    joint = solve_joint(plan, problems, seq, say)
    sol = joint["solution"]
    jres = joint["results"]
    jinfo: dict[str, Any] = {
        "status": sol.status,
        "success": sol.success,
        "iterations": joint["iterations"],
        "build_time_s": joint["build_time"],
        "solve_time_s": joint["solve_time"],
        "objective_J": sol.objective,
        "rounds": joint["rounds"],
    }
    if jres is None:
        return None, None, jinfo
    j_entries = [
        phase_entry(r, ph.kind, ph.cycle, ph.bounds)
        for r, ph in zip(jres, plan.phases, strict=True)
    ]
    jinfo.update(_totals(j_entries, plan.height))
    return jres, j_entries, jinfo


def _polish(
    final: list[StageResult], entries: list[dict], plan: ClimbPlan, polish: Any, say: Log
) -> tuple[list[StageResult], list[dict], dict[str, Any]]:
    """The result's phases polished (:func:`~kamambare_ocp.climb_polish.polish_phases`, on
    their durations): the polished results and entries, or the unpolished ones when a phase's
    polish fails; and ``climb_summary.json``'s ``polish`` section."""
    results, info = polish_phases([r.problem for r in final], polish, say)
    out: dict[str, Any] = {
        "settings": polish.model_dump(mode="json"),
        "phases": info,
        "solve_time_s": sum(p["solve_time_s"] for p in info),
        "used": all(r.success for r in results),
    }
    if not out["used"]:
        say("a phase's polish failed: the unpolished phases are the result")
        return final, entries, out
    polished = [
        phase_entry(r, ph.kind, ph.cycle, ph.bounds)
        for r, ph in zip(results, plan.phases, strict=True)
    ]
    return results, polished, out


def _conclude(summary: dict[str, Any], final: list[StageResult], root: Path) -> Path:
    """The checks of the result's phases into ``summary`` (joins, limits, re-simulations,
    the re-simulations against verify's tolerances) and the directory the climb goes to:
    ``<climb>``, or ``<climb>.failed`` (a join, limit or re-simulation that does not check
    out) or ``<climb>.unverified`` (a phase's replay outside verify's tolerances); neither
    replaces a good climb."""
    entries = summary["stages"]
    joins = measure_joins(final)
    summary.update(
        success=all(e["success"] for e in entries),
        joins=joins,
        joins_continuous=joins["max_jump"] <= JOIN_TOL,
        limits_held=_limits_held(entries),
        every_phase_resimulated=all(e["resimulated"] for e in entries),
        every_phase_verified=all(not e["verify_failures"] for e in entries),
        phases_verified_in_closed_loop=[
            e["name"] for e in entries if e.get("verified_by") == CLOSED_LOOP
        ],
    )
    checked = summary["joins_continuous"] and summary["limits_held"]
    if not (checked and summary["every_phase_resimulated"]):
        root = root.with_name(root.name + FAILED_SUFFIX)
    elif not summary["every_phase_verified"]:
        root = root.with_name(root.name + UNVERIFIED_SUFFIX)
    summary["directory"] = str(root)
    return root


def _write(
    root: Path,
    summary: dict,
    final: list[StageResult],
    seq: list[StageResult],
    render: Callable[..., Any] | None,
    render_climb: Callable[..., Any] | None,
    say: Log,
) -> None:
    """The climb (its phases, the sequential phases of a joint climb, the figures and
    ``climb_summary.json``) into a temporary sibling of ``root``, then swapped into place in
    one step (:func:`kamambare_ocp.atomic.replace_dir`): a reader sees the old climb or the new
    one, never a mix, an interrupted write leaves the old one, and nothing of an earlier climb
    (a phase it had, its animation) stays.  A good climb removes a stale ``.failed`` /
    ``.unverified`` one."""
    out = atomic.prepare_out(root.parent)
    with atomic.name_lock(out, root.name):
        atomic.clean_stale(out, root.name, say)
        tmp = atomic.make_temp_dir(out, root.name)
        try:
            for r in final:
                save_result(r, tmp, force=True, render=render)
            for r in seq:
                save_result(r, tmp / SEQUENTIAL, force=True)
            if render_climb is not None and summary.get("success"):
                summary["figures"] = [str(p.name) for p in render_climb(tmp, summary, final)]
            atomic.write_text(
                tmp / CLIMB_SUMMARY, json.dumps(summary, indent=2, default=float) + "\n"
            )
            interrupts.check("saving the climb")
            with interrupts.deferred():
                atomic.replace_dir(tmp, root)
                remove_outdated(out, root.name, root, say)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)


# ------------------------------------------------------------------------------ verify
def is_climb(directory: str | Path) -> bool:
    return (Path(directory) / CLIMB_SUMMARY).is_file()


def verify_climb(directory: str | Path, tol: Any = None) -> dict[str, Any]:
    """Verify every phase of a saved climb (:func:`results.verify_result`, tolerances
    ``tol``; an open-loop unstable phase in closed loop, labelled ``verified_by``:
    :func:`~kamambare_ocp.closed_loop_verification.phase_verification`); the reports by
    phase name."""
    d = Path(directory)
    summary = json.loads((d / CLIMB_SUMMARY).read_text())
    tol = tol or Tolerances()
    out = {}
    for st in summary["stages"]:
        out[st["name"]] = verify_result(d / st["directory"], tol)  # closed loop included
    return out


__all__ = [
    "CLIMB_SUMMARY",
    "ClimbSpec",
    "JOIN_TOL",
    "finish_phase",
    "grip_overuse",
    "is_climb",
    "needs_grip_rows",
    "measure_joins",
    "phase_configurations",
    "run_climb",
    "solve_joint",
    "solve_sequential",
    "verify_climb",
]

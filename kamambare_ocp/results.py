"""Solving a problem end to end, and the saved result: ``summary.json`` + ``trajectory.csv``.

A result directory is complete without the package: ``summary.json`` holds the solver's own
status, every energy term, the limits and their use, the verification, and the whole resolved
problem including every robot and motor parameter; ``trajectory.csv`` holds every trajectory in
SI units with named columns (the units are in ``summary.json["units"]`` and in the README).
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .errors import InputError
from .measures import singularity_summary
from .ocp.stage import Stage
from .ocp.strategies import MultiStart
from .robot import robot_from_dict
from .spec import Problem, problem_from_dict
from .stages import make_stage, replay
from .transcription import Guess, Solution, collocation_errors

SUMMARY = "summary.json"
TRAJECTORY = "trajectory.csv"

UNIT_SUFFIXES = {
    "_rate": "rad/s",
    "_acc": "rad/s^2",
    "_torque": "N m",
    "_current": "A",
    "_voltage": "V",
}


def column_unit(name: str) -> str:
    """SI unit of a trajectory column, from its name."""
    if name == "time":
        return "s"
    for suf, unit in UNIT_SUFFIXES.items():
        if name.endswith(suf):
            return unit
    if "_tip_" in name or name.startswith("platform_") and name[-2:] in ("_x", "_y", "_z"):
        return "m"
    if "_wrench_f" in name:
        return "N"
    if "_wrench_m" in name:
        return "N m"
    if name.endswith("_yaw") or "theta" in name or name.endswith(("_phi", "_psi")):
        return "rad"
    if name.endswith("residual"):
        return "m"
    return ""


@dataclass
class StageResult:
    """A solved (or failed) stage: what ``summary.json`` and ``trajectory.csv`` hold.

    ``solution`` is the solver's own :class:`Solution` when the result was just solved (not
    saved; ``None`` after :meth:`load`), e.g. to warm-start a neighbouring problem.
    """

    summary: dict[str, Any]
    columns: dict[str, np.ndarray]
    solution: Solution | None = field(default=None, repr=False, compare=False)

    @property
    def success(self) -> bool:
        return bool(self.summary["success"])

    @property
    def objective(self) -> float:
        return float(self.summary["objective"])

    @property
    def problem(self) -> Problem:
        """The problem as it was solved (re-validated from the summary)."""
        return problem_from_dict(self.summary["problem"])

    # ------------------------------------------------------------------ persistence
    def write(self, directory: Path) -> list[Path]:
        """Write ``summary.json`` and ``trajectory.csv`` into ``directory`` (created)."""
        directory.mkdir(parents=True, exist_ok=True)
        names = list(self.columns)
        with open(directory / TRAJECTORY, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(names)
            data = np.column_stack([self.columns[k] for k in names])
            for row in data:
                w.writerow([repr(float(v)) for v in row])
        (directory / SUMMARY).write_text(json.dumps(_jsonable(self.summary), indent=2) + "\n")
        return [directory / SUMMARY, directory / TRAJECTORY]

    @classmethod
    def load(cls, directory: str | Path) -> StageResult:
        """Reload a result directory (raises :class:`InputError` if it is not one)."""
        d = Path(directory)
        try:
            summary = json.loads((d / SUMMARY).read_text())
            with open(d / TRAJECTORY, newline="") as fh:
                rows = list(csv.reader(fh))
        except (OSError, json.JSONDecodeError) as exc:
            raise InputError(
                str(d), f"not a results directory ({exc.__class__.__name__})"
            ) from None
        header = rows[0]
        data = np.array([[float(v) for v in r] for r in rows[1:]])
        cols = {k: data[:, j] for j, k in enumerate(header)}
        return cls(summary, cols)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else str(v)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    return obj


def _limits_report(ocp: Stage, columns: dict[str, np.ndarray]) -> dict[str, Any]:
    lim = ocp.problem.limits
    out = {}
    for mname in ocp.motors():
        out[mname] = {
            "max_abs_current": float(np.abs(columns[f"{mname}_current"]).max()),
            "current_limit": lim.current_max,
            "max_abs_voltage": float(np.abs(columns[f"{mname}_voltage"]).max()),
            "voltage_limit": lim.voltage_max,
        }
    return out


def summarize(
    ocp: Stage,
    sol: Solution,
    columns: dict[str, np.ndarray],
    *,
    verification: dict[str, Any] | None,
    baseline: dict[str, Any] | None,
    multistart: dict[str, Any] | None,
    construction_time: float,
) -> dict[str, Any]:
    """The content of ``summary.json``."""
    problem = ocp.problem
    energies = ocp.energies(sol)
    col_err = collocation_errors(ocp.dae, sol)
    summary: dict[str, Any] = {
        "name": problem.name,
        "stage": problem.stage,
        "success": sol.success,
        "status": sol.status,
        "iterations": sol.iterations,
        "construction_time_s": construction_time,
        "solve_time_s": sol.solve_time,
        "objective_name": problem.objective,
        "objective": sol.objective,
        "energies_J": energies,
        "motors": _limits_report(ocp, columns),
        # Ipopt's own outcome of every solve behind this one (friction continuation or
        # friction-mode rounds): iterations, status, objective per round
        "solver_rounds": sol.stats.get("rounds", []),
        "max_constraint_violation": sol.max_constraint_violation,
        "max_scaled_defect": sol.max_defect,
        "collocation_error_estimate": col_err.max,
        "collocation_error_detail": col_err.as_dict(),
        "transcription": {
            "method": ocp.grid.method,
            "degree": ocp.grid.degree,
            "intervals": ocp.grid.intervals,
            "points": ocp.grid.points,
        },
        "resolved": ocp.resolved(),
        "verification": verification,
        "baseline": baseline,
        "multistart": multistart,
        "package_version": __version__,
        "problem": problem.model_dump(mode="json"),
        "robot": ocp.robot.model_dump(mode="json"),
        "units": {k: column_unit(k) for k in columns},
    }
    if "closure_residual" in columns:  # pushing stage: the loop closure at every point, m
        summary["max_closure_residual_m"] = float(np.max(columns["closure_residual"]))
    if baseline and baseline.get("objective"):
        b = float(baseline["objective"])
        summary["saving_vs_baseline"] = {
            "baseline_J": b,
            "optimum_J": sol.objective,
            "saving_J": b - sol.objective,
            "saving_percent": 100.0 * (b - sol.objective) / b if b else None,
        }
    return summary


def check_static_limits(ocp: Stage) -> None:
    """Refuse limits that cannot hold the robot still at the stage's start or end.

    Raises :class:`InputError` naming ``limits.current_max`` / ``limits.voltage_max``.
    """
    lim = ocp.problem.limits
    R = ocp.robot.motor.resistance
    for where, currents in ocp.holding_currents().items():
        imax = float(np.abs(currents).max())
        k = int(np.abs(currents).argmax())
        motor = ocp.motors()[k]
        if imax > lim.current_max:
            raise InputError(
                "limits.current_max",
                f"{lim.current_max:g} A cannot hold the robot still at the {where}: motor "
                f"{motor} needs {imax:.3g} A",
            )
        if imax * R > lim.voltage_max:
            raise InputError(
                "limits.voltage_max",
                f"{lim.voltage_max:g} V cannot drive the {imax:.3g} A that motor {motor} needs "
                f"to hold the robot still at the {where} (R i = {imax * R:.3g} V)",
            )


def solve_problem(
    problem: Problem,
    *,
    verify: bool = True,
    log: Callable[[str], None] | None = None,
    guess: Guess | Callable[[Stage], Guess] | None = None,
) -> StageResult:
    """Build, solve (with the problem's multi-start), verify and summarise a problem.

    ``guess`` replaces the stage's default initial guess of the first solve: a :class:`Guess` on
    the OCP's point grid, or a function of the built OCP that returns one (e.g. a neighbouring
    solution interpolated onto ``ocp.grid``, or a perturbed ``ocp.initial_guess``).
    """
    say = log or (lambda _msg: None)
    t0 = time.perf_counter()
    ocp = make_stage(problem)
    construction = time.perf_counter() - t0
    check_static_limits(ocp)
    say(f"built {problem.stage} NLP in {construction:.2f} s ({ocp.grid.points} points)")
    if guess is None:
        guess = ocp.initial_guess()
    elif callable(guess):
        guess = guess(ocp)
    sol = ocp.solve(guess)
    say(f"solve: {sol.status}, {sol.iterations} iterations, objective {sol.objective:.6g} J")
    ms = problem.multistart
    multistart = None
    if ms.runs > 0:
        plan = MultiStart(ms.runs, ms.seed, ms.perturbation)
        sol, multistart = plan.run(ocp, sol, say)
    columns = ocp.columns(sol)
    verification = None
    if verify and sol.success:
        verification = replay(problem, ocp.robot, columns)
        verification = {k: v for k, v in verification.items() if not isinstance(v, np.ndarray)}
        say(f"verification: {verification}")
    baseline = ocp.baseline()
    summary = summarize(
        ocp,
        sol,
        columns,
        verification=verification,
        baseline=baseline,
        multistart=multistart,
        construction_time=construction,
    )
    try:
        summary["singularity"] = singularity_summary(summary, columns)
    except Exception as exc:  # noqa: BLE001 - a report, never a reason to lose a solve
        summary["singularity"] = {"error": f"{exc.__class__.__name__}: {exc}"}
    return StageResult(summary, columns, solution=sol)


def save_result(
    result: StageResult,
    out_dir: str | Path,
    *,
    force: bool = False,
    render: Callable[[StageResult, Path], Any] | None = None,
) -> Path:
    """Write a result under ``out_dir/<name>`` atomically (temporary directory, then rename).

    ``render(result, directory)`` (e.g. :func:`kamambare_ocp.plots.render_result`) adds the
    figures before the result is moved into place.  A failed solve goes to
    ``out_dir/<name>.failed`` and never replaces a good result.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    name = result.summary["name"]
    final = out / (name if result.success else f"{name}.failed")
    if result.success and final.exists() and not force:
        raise InputError(str(final), "a result already exists; use --force to replace it")
    tmp = Path(tempfile.mkdtemp(prefix=f".tmp-{name}-", dir=out))
    try:
        result.write(tmp)
        if render is not None:
            render(result, tmp)
        if final.exists():
            old = out / f".old-{name}-{os.getpid()}"
            final.rename(old)
            tmp.rename(final)
            shutil.rmtree(old, ignore_errors=True)
        else:
            tmp.rename(final)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return final


def verify_result(directory: str | Path) -> dict[str, Any]:
    """Re-simulate a saved result's voltages and compare with its saved states."""
    res = StageResult.load(directory)
    problem = res.problem
    robot = robot_from_dict(res.summary["robot"])  # exactly the parameters that were used
    out = replay(problem, robot, res.columns)
    return {k: v for k, v in out.items() if not isinstance(v, np.ndarray)}


__all__ = [
    "StageResult",
    "column_unit",
    "save_result",
    "solve_problem",
    "summarize",
    "verify_result",
]

"""Solving a problem end to end, and the saved result: ``summary.json`` + ``trajectory.csv``.

A result directory is complete without the package: ``summary.json`` holds the solver's own
status, every energy term, the limits and their use, the verification, and the whole resolved
problem including every robot and motor parameter; ``trajectory.csv`` holds every trajectory in
SI units with named columns (the units are in ``summary.json["units"]`` and in the README).
"""

from __future__ import annotations

import csv
import io
import json
import os
import pickle
import shutil
import time
from collections.abc import Callable
from concurrent.futures import Future, wait
from contextlib import ExitStack
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__, atomic, interrupts
from .atomic import jsonable
from .closed_loop_verification import phase_verification
from .errors import InputError, VerificationError
from .grip import grip_summary
from .measures import singularity_summary
from .ocp.stage import Stage
from .ocp.strategies import MultiStart
from .replay import replay
from .robot import robot_from_dict
from .spec import Problem, problem_from_dict
from .stages import make_stage
from .transcription import Guess, Solution, collocation_errors
from .verification import (
    CHECKSUM_KEY,
    Tolerances,
    failures,
    file_checksum,
    flat_report,
    verify_columns,
)
from .workers import Workers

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
        """Write ``trajectory.csv`` and ``summary.json`` (with the CSV's SHA-256 under
        ``trajectory_sha256``, which binds the two; checked by ``verify``) into ``directory``
        (created).  Each file is written atomically (:func:`~kamambare_ocp.atomic.write_text`).
        """
        directory.mkdir(parents=True, exist_ok=True)
        names = list(self.columns)
        buf = io.StringIO(newline="")
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(names)
        data = np.column_stack([self.columns[k] for k in names])
        for row in data:
            w.writerow([repr(float(v)) for v in row])
        atomic.write_text(directory / TRAJECTORY, buf.getvalue())
        self.summary[CHECKSUM_KEY] = file_checksum(directory / TRAJECTORY)
        self.write_summary(directory)
        return [directory / SUMMARY, directory / TRAJECTORY]

    def write_summary(self, directory: Path) -> Path:
        """(Re)write ``summary.json`` alone, atomically."""
        text = json.dumps(jsonable(self.summary), indent=2, allow_nan=False) + "\n"
        return atomic.write_text(directory / SUMMARY, text)

    @classmethod
    def load(cls, directory: str | Path) -> StageResult:
        """Reload a result directory.

        Raises :class:`InputError` if ``directory`` is not a result directory (missing files)
        and :class:`VerificationError` if it is a damaged one (unreadable or non-object
        summary, a problem or robot that does not validate, an empty, cut or ragged CSV, a
        missing ``time`` column, a non-finite value, a row count that differs from the
        summary's).
        """
        d = Path(directory)
        for f in (SUMMARY, TRAJECTORY):
            if not (d / f).is_file():
                raise InputError(str(d), f"not a results directory (no {f})")
        summary = _load_summary(d / SUMMARY)
        columns = _load_trajectory(d / TRAJECTORY)
        missing = [k for k in summary.get("units") or {} if k not in columns]
        if missing:
            raise _damaged(d / TRAJECTORY, f"no column {missing[0]!r}, which the summary lists")
        n = len(columns["time"])
        points = (summary.get("transcription") or {}).get("points")
        if isinstance(points, int) and points != n:
            raise _damaged(d / TRAJECTORY, f"{n} rows, the summary says {points} points")
        return cls(summary, columns)


def _damaged(path: Path, reason: str) -> VerificationError:
    return VerificationError(f"{path}: damaged result ({reason})")


def _load_summary(path: Path) -> dict[str, Any]:
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise _damaged(path, f"not readable JSON: {exc.__class__.__name__}") from None
    if not isinstance(summary, dict):
        raise _damaged(path, "not a JSON object")
    for key in ("name", "stage", "problem", "robot"):
        if key not in summary:
            raise _damaged(path, f"no {key!r}")
    try:
        problem_from_dict(summary["problem"])
        robot_from_dict(summary["robot"])
    except InputError as exc:
        raise _damaged(path, str(exc)) from None
    return summary


def _load_trajectory(path: Path) -> dict[str, np.ndarray]:
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise _damaged(path, f"not readable CSV: {exc.__class__.__name__}") from None
    if len(rows) < 3:
        raise _damaged(path, f"{max(len(rows) - 1, 0)} data rows")
    header = rows[0]
    if "time" not in header or len(set(header)) != len(header) or "" in header:
        raise _damaged(path, "the header needs a 'time' column and unique, non-empty names")
    for k, r in enumerate(rows[1:], start=2):
        if len(r) != len(header):
            raise _damaged(path, f"line {k} has {len(r)} values, the header {len(header)}")
    try:
        data = np.array([[float(v) for v in r] for r in rows[1:]])
    except ValueError:
        raise _damaged(path, "a value that is not a number") from None
    if not np.all(np.isfinite(data)):
        row, col = np.argwhere(~np.isfinite(data))[0]
        raise _damaged(path, f"non-finite {header[col]} on line {row + 2}")
    cols = {k: data[:, j] for j, k in enumerate(header)}
    if np.any(np.diff(cols["time"]) < 0):
        raise _damaged(path, "time decreases")
    return cols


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
        # the law of the friction and gear losses in energies_J (verify recomputes them)
        "energy_law": ocp.energy_law(sol),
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
            "intervals": sol.grid.intervals,
            "points": sol.grid.points,
            "uniform": sol.grid.uniform,
            # the interval boundaries (s): the mesh the solution lives on
            "boundaries_s": [float(v) for v in sol.grid.boundaries],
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
    grip = grip_summary(ocp.robot.grip, columns)
    if grip is not None:  # the share of every gripper's envelope used (robot.grip)
        summary["grip"] = grip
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


#: figures of a re-simulation report in :func:`format_report`: key, words, scale, unit
REPORT_FIGURES = (
    ("landing_error", "landing error", 1e3, "mm"),
    ("max_tip_drift", "gripper drift", 1e3, "mm"),
    ("max_platform_drift", "platform drift", 1e3, "mm"),
    ("min_tip_height_in_flight", "lowest gripper in flight", 1e3, "mm"),
    ("contact_depth", "depth at lift-off/touch-down", 1e3, "mm"),
    ("max_joint_drift", "joint drift", 1.0, "rad"),
)


def format_report(report: dict[str, Any]) -> str:
    """A verification report (:func:`verify_result`, or a re-simulation report) in words:
    ``landing error 16.9 mm, gripper drift 16.9 mm, ..., joint drift 0.0408 rad``."""
    sim = report.get("resimulation") or report
    parts = []
    for key, words, scale, unit in REPORT_FIGURES:
        v = sim.get(key)
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            parts.append(f"{words} {float(v) * scale:.3g} {unit}")
    if sim.get("failed_at") is not None:
        parts.append(f"stopped at {float(sim['failed_at']):.3g} s")
    return ", ".join(parts)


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


def check_static_grip(ocp: Stage) -> None:
    """Refuse a grip envelope that cannot hold the robot still at the stage's start or end
    (the stage's ``static_grip_check``, if it has one; :class:`InputError` naming the gripper
    and the component)."""
    check = getattr(ocp, "static_grip_check", None)
    if check is not None:
        check()


def build_checked(problem: Problem) -> tuple[Stage, float]:
    """The problem's OCP and its construction time (s), the limits checked (:class:`InputError`)."""
    t0 = time.perf_counter()
    ocp = make_stage(problem)
    construction = time.perf_counter() - t0
    check_static_limits(ocp)
    check_static_grip(ocp)
    return ocp, construction


#: ``KAMAMBARE_OCP_REFINE=0`` in the environment: no mesh refinement for any problem
REFINE_ENV = "KAMAMBARE_OCP_REFINE"


def mesh_tolerance(problem: Problem, ocp: Stage) -> float | None:
    """The mesh tolerance a solve refines to: ``transcription.mesh_tolerance``, its stage's
    ``default_mesh_tolerance`` when None (the swing: 1e-4), None when ``"off"``, when the
    stage has no default, or when ``$KAMAMBARE_OCP_REFINE`` is ``0``."""
    tol = problem.transcription.mesh_tolerance
    if tol == "off" or os.environ.get(REFINE_ENV, "1").strip() == "0":
        return None
    if tol is None:
        tol = getattr(ocp, "default_mesh_tolerance", None)
    return None if tol is None else float(tol)


def _refine_mesh(
    problem: Problem, ocp: Stage, sol: Solution, say: Callable[[str], None], tol: float
) -> tuple[Stage, Solution, dict[str, Any]]:
    """Refine the mesh from the first solve until the estimate is within ``tol``
    (:func:`kamambare_ocp.mesh.refine_solve`); the final OCP, its solution and the record."""
    from .mesh import refine_solve

    tr = problem.transcription
    last = [ocp]

    def on_mesh(mesh: np.ndarray) -> Stage:
        fractions = [float(v) for v in mesh]
        if hasattr(last[0], "on_mesh"):  # the stage reuses its model and rows (the swing)
            new = last[0].on_mesh(mesh)
        else:
            new = make_stage(
                problem.with_overrides(
                    horizon={"nodes": len(mesh) - 1}, transcription={"mesh": fractions}
                )
            )
            _carry_selection(last[0], new)
        last[0] = new
        return new

    res = refine_solve(
        on_mesh,
        ocp.grid.mesh,
        tol,
        max_intervals=tr.max_intervals,
        measure=tr.mesh_error,
        first=(ocp, sol),
        log=say,
        **getattr(ocp, "mesh_rule", {}),  # the stage's own refinement rule (the swing's merges)
    )
    say(f"mesh refinement: {res.reason}, {res.solution.grid.intervals} intervals")
    return res.nlp, res.solution, {**res.as_dict(), "tolerance": tol, "measure": tr.mesh_error}


def _carry_selection(old: Any, new: Any) -> None:
    """The screened rows the previous mesh's solve ended with (a stage with ``selection``
    and ``build_nlp(selection)``; they do not depend on the mesh) also in the new NLP, so
    that its solve does not find them violated and rebuild."""
    sel_old, sel_new = getattr(old, "selection", None), getattr(new, "selection", None)
    if sel_old is None or sel_new is None or not hasattr(new, "build_nlp"):
        return
    union = tuple(sorted(set(a) | set(b)) for a, b in zip(sel_new, sel_old, strict=True))
    if union != tuple(sel_new):
        new.nlp = new.build_nlp(union)


def solve_problem(
    problem: Problem,
    *,
    verify: bool = True,
    log: Callable[[str], None] | None = None,
    guess: Guess | Callable[[Stage], Guess] | None = None,
    built: tuple[Stage, float] | None = None,
) -> StageResult:
    """Build, solve (with the problem's multi-start), verify and summarise a problem.

    ``guess`` replaces the stage's default initial guess of the first solve: a :class:`Guess` on
    the OCP's point grid, or a function of the built OCP that returns one (e.g. a neighbouring
    solution interpolated onto ``ocp.grid``, or a perturbed ``ocp.initial_guess``).
    ``built``: the problem's OCP and construction time if it was built already
    (:func:`build_checked`).
    """
    say = log or (lambda _msg: None)
    ocp, construction = built if built is not None else build_checked(problem)
    say(f"built {problem.stage} NLP in {construction:.2f} s ({ocp.grid.points} points)")
    if guess is None:
        guess = ocp.initial_guess()
    elif callable(guess):
        guess = guess(ocp)
    sol = ocp.solve(guess)
    say(f"solve: {sol.status}, {sol.iterations} iterations, objective {sol.objective:.6g} J")
    refinement = None
    tol = mesh_tolerance(problem, ocp)
    if tol is not None and sol.success:
        ocp, sol, refinement = _refine_mesh(problem, ocp, sol, say, tol)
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
        interrupts.check("the re-simulation")
        say("verification: " + format_report(verification))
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
    # the rounds of the mesh refinement (mesh_tolerance(problem, ocp)), None when off
    summary["mesh_refinement"] = refinement
    try:
        summary["singularity"] = singularity_summary(summary, columns)
    except Exception as exc:  # noqa: BLE001 - a report, never a reason to lose a solve
        summary["singularity"] = {"error": f"{exc.__class__.__name__}: {exc}"}
    return StageResult(summary, columns, solution=sol)


#: Suffixes of the directories that never replace a good result.
FAILED_SUFFIX = ".failed"
UNVERIFIED_SUFFIX = ".unverified"


def acceptance_failures(report: dict[str, Any], tol: Tolerances | None = None) -> list[str]:
    """Why a result fails ``solve``'s acceptance; [] if it passes.

    ``report`` is :func:`verify_result`'s: its own ``failures`` (closed loop included).  A bare
    report of :func:`~kamambare_ocp.verification.verify_columns`: verify's checks
    (:func:`kamambare_ocp.verification.failures`) at ``tol`` (default :class:`Tolerances`():
    1 mm at the gripper/platform, 10 mrad at the joints).  So a result ``solve`` writes as
    ``<name>`` is one ``kamambare-ocp verify`` passes at the same tolerances.
    """
    if "verified_by" in report:
        return list(report["failures"])
    return failures(report, tol or Tolerances())


def result_directory(result: StageResult, out: Path) -> Path:
    """Where a result goes: ``<name>``, ``<name>.failed`` or ``<name>.unverified``."""
    name = result.summary["name"]
    if not result.success:
        return atomic.inside(out, name + FAILED_SUFFIX)
    if (result.summary.get("acceptance") or {}).get("accepted") is False:
        return atomic.inside(out, name + UNVERIFIED_SUFFIX)
    return atomic.inside(out, name)


def _accept(result: StageResult, directory: Path, tol: Tolerances) -> None:
    """Re-simulate the written result as ``verify`` does and record the verdict in it."""
    report = verify_result(directory, tol)
    interrupts.check("the verification")
    reasons = acceptance_failures(report, tol)
    result.summary["verification"] = flat_report(report)
    result.summary["acceptance"] = {
        "accepted": not reasons,
        "tolerances": asdict(tol),
        "reasons": reasons,
        "verified_by": report.get("verified_by"),
    }
    result.write_summary(directory)


def save_result(
    result: StageResult,
    out_dir: str | Path,
    *,
    force: bool = False,
    render: Callable[[StageResult, Path], Any] | None = None,
    tolerance: Tolerances | None = None,
    log: Callable[[str], None] | None = None,
) -> Path:
    """Write a result under ``out_dir/<name>`` and swap it into place in one step.

    The files go into a temporary sibling first (:mod:`kamambare_ocp.atomic`), under the lock
    of the name; ``render(result, directory)`` (e.g. :func:`kamambare_ocp.plots.render_result`)
    adds the figures.  With ``tolerance`` a converged result is first verified from the written
    files exactly as ``kamambare-ocp verify`` does at those tolerances
    (:func:`acceptance_failures`); a result that fails goes to ``<name>.unverified`` with
    ``summary["acceptance"]`` saying why.
    A failed solve goes to ``<name>.failed``.  Neither ever replaces a good result; a good
    result removes a stale ``<name>.failed`` / ``<name>.unverified``.  An interrupt
    (:mod:`kamambare_ocp.interrupts`) before the swap leaves everything as it was.
    Returns the directory written.  :func:`begin_save` does the same in two steps.
    """
    pending = begin_save(result, out_dir, force=force, render=render, tolerance=tolerance, log=log)
    return pending.finish()


def _verify_files(directory: Path, tolerance: Tolerances) -> dict[str, Any]:
    """Verify the result written in ``directory`` and record the verdict there
    (:func:`_accept`); returns its summary as it now stands."""
    result = StageResult.load(directory)
    if result.success:
        _accept(result, directory, tolerance)
    return result.summary


def _render_files(
    directory: Path, render: Callable[..., Any], part: int | None = None, parts: int = 1
) -> None:
    """Draw the figures of the result written in ``directory`` into it (with ``part``: group
    ``part`` of the ``parts`` that ``render`` splits them into)."""
    if part is None:
        render(StageResult.load(directory), directory)
    else:
        render(StageResult.load(directory), directory, part=part, parts=parts)


@dataclass
class PendingSave:
    """A result written to its temporary directory, not yet swapped into place.

    It holds the lock of the result's name until :meth:`finish` or :meth:`discard`.
    ``verifying`` and ``drawing`` are the verification and the figures (one job per part of
    them) running on workers (:class:`~kamambare_ocp.workers.Workers`), None when done in
    place.
    """

    result: StageResult
    out: Path
    tmp: Path
    verifying: Future | None
    drawing: list[Future] | None
    say: Callable[[str], None]
    lock: ExitStack
    closed: bool = False
    landed: Path | None = None  # where :meth:`finish` put it

    def finish(self, *, interruptible: bool = True) -> Path:
        """Wait for the workers, then swap the directory into place; returns where it went.

        ``interruptible=False``: swap even though an interrupt arrived (it came while a later
        problem was being solved, after this one's solve had ended: the result is kept, as it
        would have been had it been saved before the later solve began).
        """
        try:
            for job in self.drawing or ():
                job.result()
            if self.verifying is not None:
                summary = self.verifying.result()
                self.result.summary.clear()
                self.result.summary.update(summary)
            final = result_directory(self.result, self.out)
            if interruptible:
                interrupts.check("saving the result")
            with interrupts.deferred():
                atomic.replace_dir(self.tmp, final)
                remove_outdated(self.out, self.result.summary["name"], final, self.say)
            self.landed = final
            return final
        finally:
            self.discard()

    @property
    def open(self) -> bool:
        """Neither finished nor discarded yet."""
        return not self.closed

    def discard(self) -> None:
        """Drop the temporary directory (once its jobs ended) and release the lock."""
        if self.closed:
            return
        jobs = [self.verifying, *(self.drawing or ())]
        jobs = [j for j in jobs if j is not None and not j.cancel()]
        wait(jobs)
        if self.tmp.exists():
            shutil.rmtree(self.tmp, ignore_errors=True)
        self.lock.close()
        self.closed = True


def remove_outdated(out: Path, name: str, final: Path, say: Callable[[str], None]) -> None:
    """A good ``<name>`` removes an older ``<name>.failed`` / ``<name>.unverified``."""
    if final.name != name:
        return
    for stale in (FAILED_SUFFIX, UNVERIFIED_SUFFIX):
        if (out / (name + stale)).exists():
            shutil.rmtree(out / (name + stale), ignore_errors=True)
            say(f"removed {out / (name + stale)}, older than this result")


def keep_pending(
    pending: list[PendingSave], say: Callable[[str], None], *, chained: bool = False
) -> list[Path]:
    """Swap in every pending save that is still open, whatever interrupt or error stopped the
    caller (call it while that exception propagates); a save that fails is dropped.
    ``chained``: the saves are the stages of one cycle, in order, kept only up to the first
    one that did not land under its own name (failed, unverified or dropped).  Returns the
    directories written."""
    kept: list[Path] = []
    for p in pending:
        if p.open:
            try:
                kept.append(p.finish(interruptible=False))
                say(f"kept {kept[-1]}, solved before the stop")
            except Exception as exc:  # noqa: BLE001 - the original exception is reported
                say(f"dropped {p.result.summary['name']}: {exc.__class__.__name__}: {exc}")
        if chained and (p.landed is None or p.landed.name != p.result.summary["name"]):
            for rest in pending:
                rest.discard()
            break
    return kept


def save_workers(count: int = 2, *, fork: bool = False) -> Workers:
    """Workers for :func:`begin_save`, started with the modules that verify and draw
    (``fork``: copies of this process, which has them or imports them at the first job)."""
    if fork:
        return Workers(count, preload=("kamambare_ocp.results",), fork=True)
    return Workers(count, preload=("kamambare_ocp.results", "kamambare_ocp.plots"))


def _pickles(obj: Any) -> bool:
    """Whether ``obj`` can go to a worker process (a closure cannot: it is run in place)."""
    try:
        pickle.dumps(obj)
    except (pickle.PicklingError, AttributeError, TypeError):
        return False
    return True


def _submit_drawing(workers: Workers, tmp: Path, render: Callable[..., Any]) -> list[Future]:
    """The figures as jobs: one, or one per part when ``render`` splits them (a ``parts``
    attribute > 1: :class:`~kamambare_ocp.workers.ByName`), so that the workers draw them
    at once."""
    parts = int(getattr(render, "parts", 1) or 1)
    if parts <= 1:
        return [workers.submit(_render_files, tmp, render)]
    return [workers.submit(_render_files, tmp, render, k, parts) for k in range(parts)]


def begin_save(
    result: StageResult,
    out_dir: str | Path,
    *,
    force: bool = False,
    render: Callable[[StageResult, Path], Any] | None = None,
    tolerance: Tolerances | None = None,
    log: Callable[[str], None] | None = None,
    workers: Workers | None = None,
) -> PendingSave:
    """The first step of :func:`save_result`: lock the name, write the files into a temporary
    directory and verify and draw them there -- on ``workers`` when given and ``render`` pickles
    (a module-level function; a closure is run in place), so that the caller can solve the next
    problem meanwhile.
    :meth:`PendingSave.finish` swaps the directory into place.
    """
    say = log or (lambda _m: None)
    out = atomic.prepare_out(Path(out_dir))
    name = result.summary["name"]
    atomic.inside(out, name)
    lock = ExitStack()
    lock.enter_context(atomic.name_lock(out, name))
    tmp = None
    try:
        atomic.clean_stale(out, name, say)
        if result.success and (out / name).exists() and not force:
            raise InputError(str(out / name), "a result already exists; use --force to replace it")
        tmp = atomic.make_temp_dir(out, name)
        result.write(tmp)
        verifying = drawing = None
        if tolerance is not None and result.success:
            if workers is None:
                _accept(result, tmp, tolerance)
            else:
                verifying = workers.submit(_verify_files, tmp, tolerance)
        if render is not None:
            if workers is None or not _pickles(render):
                if verifying is not None:  # figures drawn in place see the final summary
                    result.summary.clear()
                    result.summary.update(verifying.result())
                render(result, tmp)
            else:
                drawing = _submit_drawing(workers, tmp, render)
        return PendingSave(result, out, tmp, verifying, drawing, say, lock)
    except BaseException:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
        lock.close()
        raise


def verify_result(directory: str | Path, tol: Tolerances | None = None) -> dict[str, Any]:
    """Verify a saved result directory (:func:`kamambare_ocp.verification.verify_columns`):
    the re-simulation of its voltages, its poses against the problem, its currents against its
    voltages, its energies against its CSV, and the checksum binding the two files.  A result
    whose open-loop replay fails because its open-loop flow is unstable is verified by its
    closed-loop execution instead (:func:`kamambare_ocp.closed_loop_verification.
    phase_verification`): the report's ``failures`` are then what still fails, with
    ``verified_by``, ``open_loop_failures`` and ``closed_loop``.

    Raises :class:`InputError` when it is not a readable result directory.
    """
    d = Path(directory)
    tol = tol or Tolerances()
    res = StageResult.load(d)
    report = verify_columns(res.summary, res.columns, tol, checksum=file_checksum(d / TRAJECTORY))
    report.update(phase_verification(report, res.summary, res.columns, tol))
    report["passed"] = not report["failures"]
    return report


__all__ = [
    "StageResult",
    "acceptance_failures",
    "build_checked",
    "format_report",
    "jsonable",
    "result_directory",
    "column_unit",
    "PendingSave",
    "begin_save",
    "keep_pending",
    "save_result",
    "save_workers",
    "solve_problem",
    "summarize",
    "verify_result",
]

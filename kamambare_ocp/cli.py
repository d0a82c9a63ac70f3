"""Command line: ``kamambare-ocp {solve,cycle,climb,sweep,verify,workspace,singularities,animate,
urdf}``.

A thin shell over the Python API.  Exit codes, the same for every command:

* 0  success
* 2  bad input (malformed or invalid file, unknown key, unreachable foothold, existing result
     without ``--force``): one line on stderr naming the field and the reason
* 3  the solver failed (not converged or infeasible): the solver's status in words; the failed
     attempt is written to ``<out>/<name>.failed`` and never replaces a good result
* 4  verification failed (``verify``: the re-simulated gripper/platform or joints drift
     beyond tolerance, land off target or go into the surface, the re-simulation stopped before
     the end, a claim of the summary -- poses, currents, energies, checksum -- does not hold, or
     the result is damaged; ``execute``: a closed-loop run stopped early); ``solve`` verifies
     a converged result as ``verify`` does (``--tolerance`` m, ``--joint-tolerance`` rad) and
     writes one that fails to ``<out>/<name>.unverified`` (never over a good result)
* 130  interrupted (SIGINT or SIGTERM): nothing is written, a previous result stays as it was
* 1  an internal error: one line, "please report", and the path of a log with the traceback
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any, NoReturn

from . import __version__, interrupts
from .cli_animate import add_animation_parsers, animate_results
from .cli_climb import add_climb_parser, cmd_cycle_of_climb, cmd_verify_climb, is_climb_file
from .errors import (
    EXIT_BAD_INPUT,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_SOLVER_FAILED,
    EXIT_VERIFY_FAILED,
    InputError,
    SolverError,
    VerificationError,
)
from .limits import (
    MAX_MULTISTART_RUNS,
    MAX_NODES,
    MAX_WORKSPACE_RESOLUTION,
    MIN_WORKSPACE_RESOLUTION,
)

EPILOG = """exit codes:
  0 success
  2 bad input (one line naming the field and the reason)
  3 solver failure (status in words; a good result is never overwritten)
  4 verification failed (drift or landing error above the tolerance, penetration of the
    surface, the re-simulation stopped early, a claim of the summary not met, or a damaged
    result); solve verifies as verify does and writes a result that fails to
    <out>/<name>.unverified
  130 interrupted (SIGINT, SIGTERM): nothing written, a previous result untouched"""
FMT = argparse.RawDescriptionHelpFormatter


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (exit 2) instead of the usage block."""

    def error(self, message: str) -> NoReturn:
        _err(f"{message} (see {self.prog} --help)")
        raise SystemExit(EXIT_BAD_INPUT)


def _int_in(lo: int, hi: int) -> Any:
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{v} is outside {lo} .. {hi}")
        return v

    return parse


def _finite(lo: float, *, strict: bool = False) -> Any:
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not math.isfinite(v) or v < lo or (strict and v == lo):
            rel = ">" if strict else ">="
            raise argparse.ArgumentTypeError(f"{text} must be a finite number {rel} {lo:g}")
        return v

    return parse


def _err(msg: str) -> None:
    print(f"kamambare-ocp: error: {msg}", file=sys.stderr)


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    ov: dict[str, Any] = {}
    if args.nodes is not None:  # N equal intervals (a file's mesh is for its own N)
        ov.setdefault("horizon", {})["nodes"] = args.nodes
        ov.setdefault("transcription", {})["mesh"] = None
    if args.transcription is not None:
        ov.setdefault("transcription", {})["method"] = args.transcription
    if args.degree is not None:
        ov.setdefault("transcription", {})["degree"] = args.degree
    if args.electrical is not None:
        ov["electrical_model"] = args.electrical
    if args.objective is not None:
        ov["objective"] = args.objective
    if args.multistart is not None:
        ov.setdefault("multistart", {})["runs"] = args.multistart
    if args.quiet:
        ov.setdefault("solver", {})["print_level"] = 0
    return ov


def _logger(args: argparse.Namespace) -> Any:
    if args.quiet:
        return lambda m: None
    return lambda m: print(f"[kamambare-ocp] {m}", file=sys.stderr)


def _render() -> Any:
    """``plots.render_result``, imported where the figures are drawn (a worker, or here); on
    workers in 3 parts at once."""
    from .workers import ByName

    return ByName("kamambare_ocp.plots", "render_result", parts=3)


def _stage_render(args: argparse.Namespace) -> Any:
    """What ``save_result`` adds to a stage's directory before it is swapped into place: the
    figures (unless ``--no-plots``) and, with ``--animate``, the animation and the viewer."""
    figures = None if args.no_plots else _render()
    if not getattr(args, "animate", False):
        return figures

    def render(result: Any, directory: Path) -> None:
        if figures is not None:
            figures(result, directory)
        if result.success:
            animate_results(directory, args.quiet, final=Path(args.out) / result.summary["name"])

    return render


def cmd_solve(args: argparse.Namespace) -> int:
    """Solve each stage problem in turn and write results.

    Every problem file is read and validated first, and the output root checked, so that bad
    input stops before anything is solved (exit 2).  A solver failure (3) or a result that
    fails the verification (4) is reported and the next problem is still solved; the exit code
    is the worst one.
    """
    from .atomic import check_out, inside

    problems = [_load_with_overrides(path, args) for path in args.problem]
    names = [pr.name for pr in problems]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup is not None:
        raise InputError("name", f"two problems are named {dup!r}; each result needs its own")
    out = check_out(Path(args.out))
    for pr in problems:
        final = inside(out, pr.name)
        if final.exists() and not args.force:
            raise InputError(str(final), "a result already exists; use --force to replace it")
    from .results import build_checked

    built = [build_checked(pr) for pr in problems]  # reachability and limits, before any solve
    render = _stage_render(args)
    worst, pending = EXIT_OK, []
    with _save_workers(args, render, len(problems)) as workers:
        try:
            for pr, b in zip(problems, built, strict=True):
                pending.append(_solve_start(pr, b, out, args, render, workers))
                if len(pending) > 1:  # the previous result finishes while this one solved
                    worst = max(worst, _solve_end(*pending[-2]))
            worst = max(worst, _solve_end(*pending[-1]))
        except BaseException:  # the results solved before the stop are kept, as they were
            for saving, lock in pending:
                if saving.open:
                    _keep(saving, lock)
            raise
        finally:
            for saving, lock in pending:
                saving.discard()
                lock.close()
    return worst


def _save_workers(args: argparse.Namespace, render: Any, count: int) -> Any:
    """With several problems, workers verify and draw each result while the next one solves
    (not with ``--animate``, which draws in place); forked after the builds, so that they
    import nothing again."""
    from contextlib import nullcontext

    if (
        count < 2
        or getattr(args, "animate", False)
        or (render is None and getattr(args, "no_verify", False))
    ):
        return nullcontext(None)
    from .results import save_workers

    return save_workers(fork=True)


def _load_with_overrides(path: str, args: argparse.Namespace) -> Any:
    from .spec import load_problem

    problem = load_problem(path)
    ov = _overrides(args)
    return problem.with_overrides(**ov) if ov else problem


def _solve_start(
    problem: Any, built: Any, out: Path, args: argparse.Namespace, render: Any, workers: Any
) -> tuple[Any, Any]:
    """Solve one problem under the lock of its name and begin saving it; returns the pending
    save and the lock (held until the save is finished)."""
    from contextlib import ExitStack

    from .atomic import name_lock, prepare_out
    from .results import begin_save, solve_problem

    log = _logger(args)
    lock = ExitStack()
    try:
        lock.enter_context(name_lock(prepare_out(out), problem.name))
        if args.workers is not None or args.scheduler is not None:
            from .sweep import solve_on_cluster  # multi-start farmed out to Dask workers

            result = solve_on_cluster(
                problem, scheduler=args.scheduler, workers=args.workers, log=log
            )
        else:
            result = solve_problem(problem, verify=False, log=log, built=built)
        saving = begin_save(
            result,
            out,
            force=args.force,
            render=render,
            tolerance=_tolerances(args),
            log=log,
            workers=workers,
        )
    except BaseException:
        lock.close()
        raise
    return saving, lock


def _keep(saving: Any, lock: Any) -> None:
    """Finish a save whose solve ended before an interrupt or an error stopped the command."""
    try:
        _solve_end(saving, lock, interruptible=False)
    except Exception as exc:  # noqa: BLE001 - the exception that stopped the command is raised
        _err(f"{saving.result.summary['name']} was not saved: {exc}")


def _solve_end(saving: Any, lock: Any, *, interruptible: bool = True) -> int:
    """Finish a pending save, print the result's lines; returns its exit code."""
    try:
        path = saving.finish(interruptible=interruptible)
    finally:
        lock.close()
    result = saving.result
    print("\n".join(_solve_lines(result.summary, path)))
    s = result.summary
    if not result.success:
        _err(f"the solver did not converge: {s['status']} (attempt written to {path})")
        return EXIT_SOLVER_FAILED
    acc = s.get("acceptance") or {}
    if acc.get("accepted") is False:
        _err(f"verification failed: {'; '.join(acc['reasons'])} (written to {path})")
        return EXIT_VERIFY_FAILED
    return EXIT_OK


def _discretisation_line(det: dict[str, Any], t0: float, t1: float) -> str:
    """The collocation error estimate in words: its value, where, and which row (state or
    algebraic) reaches it, with the other kind's largest."""
    ode, alg = det.get("ode") or {}, det.get("algebraic") or {}
    worst, other = (alg, ode) if (alg.get("max") or 0) > (ode.get("max") or 0) else (ode, alg)
    kinds = {id(ode): "state", id(alg): "algebraic"}
    text = (
        f"discretisation {det['max']:.2e} (collocation error estimate: scaled residual between "
        f"the points; worst on {t0:.3g}-{t1:.3g} s, {kinds[id(worst)]} row {worst.get('row')}"
    )
    if other.get("row") is not None:
        text += f"; largest {kinds[id(other)]} row {other['row']} {other['max']:.2e}"
    return text + ")"


def _solve_lines(s: dict[str, Any], path: Path) -> list[str]:
    from .results import format_report

    tr = s["transcription"]
    t0, t1 = s["collocation_error_detail"]["worst_interval_time_s"]
    lines = [
        f"stage          {s['stage']} ({tr['method']}, N = {tr['intervals']})",
        f"status         {s['status']} after {s['iterations']} iterations"
        + (
            f" on the kept mesh ({s['mesh_refinement']['iterations']} in all its rounds)"
            if s.get("mesh_refinement")
            else ""
        ),
        f"time           construction {s['construction_time_s']:.2f} s, "
        f"solve {s['solve_time_s']:.2f} s",
        f"objective      {s['objective_name']} = {s['objective']:.6g} J",
        f"violation      {s['max_constraint_violation']:.2e} (largest constraint violation "
        "of the NLP)",
        _discretisation_line(s["collocation_error_detail"], t0, t1),
    ]
    mr = s.get("mesh_refinement")
    if mr:
        err, ok = mr.get("error"), "within" if mr["converged"] else "NOT within"
        lines.append(
            f"mesh           {len(mr['rounds'])} refinement rounds from N = "
            f"{mr['rounds'][0]['intervals']} ({mr['iterations']} iterations, "
            f"{mr['solve_time_s']:.1f} s in all); estimate ({mr['measure']}) {err:.2e} {ok} "
            f"{mr['tolerance']:g}"
        )
    if "max_closure_residual_m" in s:
        lines.append(f"loop closure   {s['max_closure_residual_m']:.1e} m at worst")
    if s.get("saving_vs_baseline"):
        sv = s["saving_vs_baseline"]
        lines.append(
            f"baseline       {s['baseline']['kind']}: {sv['baseline_J']:.6g} J "
            f"(saving {sv['saving_percent']:.3g} %)"
        )
    if s.get("multistart"):
        m = s["multistart"]
        lines.append(
            f"multi-start    {m['converged']} of {m['runs']} starts converged, best run "
            f"{m['best_run']}, spread {m.get('spread_J') or 0.0:.3g} J"
        )
    acc = s.get("acceptance")
    if s.get("verification"):
        verdict = ""
        if acc:
            ok = "passed" if acc["accepted"] else "FAILED"
            if acc["accepted"] and str(acc.get("verified_by") or "").startswith("closed loop"):
                ok = "passed in closed loop (open-loop unstable: `verify` says why)"
            tol = acc["tolerances"]
            verdict = (
                f"; {ok} (tolerance {tol['position_m'] * 1e3:.3g} mm, {tol['joint_rad']:.3g} rad)"
            )
        lines.append(f"verification   {format_report(s['verification'])}{verdict}")
    elif s.get("success"):
        lines.append("verification   skipped (--no-verify)")
    lines.append(f"written        {path}")
    return lines


def cmd_cycle(args: argparse.Namespace) -> int:
    """Solve the stages of a trot cycle in turn (everything validated first; a climb file:
    its first cycle, as ``climb``)."""
    from .cycle import run_cycle

    if is_climb_file(args.cycle):
        return cmd_cycle_of_climb(args)

    ov = _overrides(args)
    summary = run_cycle(
        args.cycle,
        args.out,
        overrides=ov or None,
        force=args.force,
        tolerance=_tolerances(args),
        log=_logger(args),
        render=_render(),
    )
    for st in summary["stages"]:
        obj = st["objective_J"]
        print(f"{st['name']:<16} {st['status']:<28} objective {obj:.6g} J  -> {st['directory']}")
    copper = summary["energies_J"].get("copper", 0.0)
    print(f"cycle          {summary['total_duration_s']:.0f} s, copper {copper:.6g} J")
    if summary["success"] and getattr(args, "animate", False):
        animate_results(Path(args.out) / summary["name"], args.quiet)
    if summary["success"]:
        return EXIT_OK
    last = summary["stages"][-1]
    if not last["success"]:
        _err(f"stage {last['name']} did not converge; the cycle stopped there")
        return EXIT_SOLVER_FAILED
    _err(f"stage {last['name']} failed the verification; the cycle stopped there")
    return EXIT_VERIFY_FAILED


def _cmd_sweep(args: argparse.Namespace) -> int:
    from .sweep import cli_sweep

    return cli_sweep(args)


def cmd_verify(args: argparse.Namespace) -> int:
    """Verify a saved result (re-simulation, poses, electrical equation, energies, checksum)."""
    from .climb import is_climb
    from .closed_loop_verification import closed_loop_line
    from .results import jsonable, verify_result

    if is_climb(args.results):
        return cmd_verify_climb(args)

    report = verify_result(args.results, _tolerances(args))
    interrupts.check("the verification")  # CVODES may have swallowed it
    print(json.dumps(jsonable(report), indent=2))  # non-finite figures as strings
    if report.get("closed_loop") is not None and not report["failures"]:
        name = Path(args.results).name
        cl = closed_loop_line(name, report["open_loop_failures"], report["closed_loop"])
        print(cl, file=sys.stderr)
    if report["failures"]:
        _err("verification failed: " + "; ".join(report["failures"]))
        return EXIT_VERIFY_FAILED
    return EXIT_OK


def cmd_execute(args: argparse.Namespace) -> int:
    """Execute a saved result in closed loop (tracking controllers); optional robustness."""
    from .cli_execute import execute_command

    return execute_command(args.results, args.controller, args.scenarios, plots=not args.no_plots)


def cmd_workspace(args: argparse.Namespace) -> int:
    """Compute and draw the leg and platform workspaces."""
    from .analysis import workspace_report

    paths = workspace_report(args.file, Path(args.out), args.resolution, force=args.force)
    print("\n".join(str(p) for p in paths))
    return EXIT_OK


def cmd_singularities(args: argparse.Namespace) -> int:
    """Singularity measures of a saved result or of a configuration file."""
    from .analysis import singularity_report

    paths = singularity_report(args.source, Path(args.out) if args.out else None)
    print("\n".join(str(p) for p in paths))
    return EXIT_OK


def _stage_options(s: argparse.ArgumentParser, what: str) -> None:
    s.add_argument("--out", default="results", help="results root (default: results)")
    s.add_argument(
        "--nodes",
        type=_int_in(2, MAX_NODES),
        help=f"number of equal collocation intervals N{what} (2 .. {MAX_NODES}; replaces a "
        "file's transcription.mesh)",
    )
    s.add_argument("--transcription", choices=["radau", "hermite_simpson", "trapezoidal"])
    s.add_argument("--degree", type=_int_in(1, 9), help="Radau collocation degree (1 .. 9)")
    s.add_argument("--electrical", choices=["full", "quasi_static"], help="motor model")
    s.add_argument(
        "--objective", choices=["copper", "copper_friction", "electrical", "electrical_no_regen"]
    )
    s.add_argument(
        "--multistart",
        type=_int_in(0, MAX_MULTISTART_RUNS),
        help=f"extra solves from perturbed guesses (0 .. {MAX_MULTISTART_RUNS})",
    )
    s.add_argument("--force", action="store_true", help="replace an existing result")
    _tolerance_options(s, "acceptance (as verify): ")
    s.add_argument(
        "--no-verify",
        action="store_true",
        help="skip the re-simulation; the result is saved as <name> unchecked",
    )
    s.add_argument(
        "--animate", action="store_true", help="also write animation.gif and animation.html"
    )
    s.add_argument("--quiet", action="store_true", help="no solver progress")


def _tolerance_options(p: argparse.ArgumentParser, what: str) -> None:
    """``--tolerance``, ``--surface-tolerance`` (m) and ``--joint-tolerance`` (rad): verify's
    tolerances, also the acceptance of solve, cycle and sweep."""
    p.add_argument(
        "--tolerance",
        type=_finite(0.0, strict=True),
        default=1e-3,
        help=f"{what}gripper/platform drift and landing error allowed, m (> 0, default 0.001)",
    )
    p.add_argument(
        "--joint-tolerance",
        type=_finite(0.0, strict=True),
        default=1e-2,
        help=f"{what}joint drift allowed, rad (> 0, default 0.01)",
    )
    p.add_argument(
        "--surface-tolerance",
        type=_finite(0.0, strict=True),
        default=1e-5,
        help=f"{what}depth into the surface allowed, m (> 0, default 1e-05)",
    )


def _tolerances(args: argparse.Namespace) -> Any:
    """The acceptance of ``solve``/``cycle`` (a :class:`Tolerances`), None with --no-verify."""
    from .verification import tolerances_from

    if getattr(args, "no_verify", False):
        return None
    return tolerances_from(args)


def _command(sub: Any, name: str, help: str) -> argparse.ArgumentParser:  # noqa: A002
    """A sub-command with the common epilog (exit codes) and formatter."""
    return sub.add_parser(name, help=help, epilog=EPILOG, formatter_class=FMT)


def _add_solve_and_cycle(sub: Any) -> None:
    s = _command(sub, "solve", "solve a stage problem (YAML) and write results")
    s.add_argument("problem", nargs="+", help="problem file(s), e.g. problems/leg_on_air.yaml")
    _stage_options(s, "")
    s.add_argument("--workers", type=_int_in(1, 256), help="multi-start on K local Dask workers")
    s.add_argument("--scheduler", help="multi-start on the Dask scheduler at ADDRESS")
    s.add_argument("--no-plots", action="store_true", help="skip the figures")
    s.set_defaults(func=cmd_solve)
    c = _command(sub, "cycle", "solve the stages of a trot cycle (Fig. 13)")
    c.add_argument(
        "cycle", help="cycle file, e.g. problems/trot_cycle.yaml (a climb file: its first cycle)"
    )
    _stage_options(c, " (every stage)")
    c.set_defaults(func=cmd_cycle)


def _add_sweep(sub: Any) -> None:
    sw = _command(sub, "sweep", "solve many points of a problem on Dask")
    sw.add_argument("file", help="sweep file, e.g. problems/sweep_gear_ratio.yaml")
    sw.add_argument("--out", default="results", help="results root (default: results)")
    sw.add_argument("--scheduler", help="Dask scheduler ADDRESS (default: a local cluster)")
    sw.add_argument("--workers", type=int, help="local workers (default: one per core)")
    sw.add_argument("--resume", action="store_true", help="keep the points already complete")
    sw.add_argument("--force", action="store_true", help="discard an earlier run of the sweep")
    start = sw.add_mutually_exclusive_group()
    start.add_argument("--warm", action="store_true", help="seed points from solved neighbours")
    start.add_argument("--cold", action="store_true", help="every point from its default guess")
    sw.add_argument("--plots", action="store_true", help="figures in every point's directory")
    _tolerance_options(sw, "acceptance of every point (as verify): ")
    sw.add_argument("--no-verify", action="store_true", help="no re-simulation of the points")
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.set_defaults(func=_cmd_sweep)


def _add_checks(sub: Any) -> None:
    v = _command(
        sub, "verify", "check a saved result (re-simulation, poses, currents, energies, checksum)"
    )
    v.add_argument("results", help="a results directory, e.g. results/leg_on_air")
    _tolerance_options(v, "")
    v.set_defaults(func=cmd_verify)
    x = _command(
        sub, "execute", "closed-loop execution of a saved result (per-joint tracking controllers)"
    )
    x.add_argument("results", help="a results directory, e.g. results/leg_on_air")
    x.add_argument("--controller", help="controller YAML (gains rule; default: built-in)")
    x.add_argument("--scenarios", help="robustness scenarios YAML (e.g. problems/robustness.yaml)")
    x.add_argument("--no-plots", action="store_true", help="skip the figures")
    x.set_defaults(func=cmd_execute)


def _add_analyses(sub: Any) -> None:
    w = _command(sub, "workspace", "leg and platform workspaces")
    w.add_argument("file", help="a problem file (or a robot description YAML)")
    w.add_argument("--out", default="results", help="results root (default: results)")
    w.add_argument(
        "--resolution",
        type=_finite(MIN_WORKSPACE_RESOLUTION),
        default=0.005,
        help=f"boundary resolution, m ({MIN_WORKSPACE_RESOLUTION:g} .. "
        f"{MAX_WORKSPACE_RESOLUTION:g})",
    )
    w.add_argument("--force", action="store_true", help="replace an existing workspace")
    w.set_defaults(func=cmd_workspace)
    g = _command(sub, "singularities", "singularity measures")
    g.add_argument("source", help="a results directory or a configuration YAML")
    g.add_argument("--out", help="output directory (default: the results directory)")
    g.set_defaults(func=cmd_singularities)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (also used for ``--help``)."""
    p = _Parser(
        prog="kamambare-ocp",
        description="Energy-optimal trajectories of the Kamambare I climbing robot.",
        epilog=EPILOG,
        formatter_class=FMT,
    )
    p.add_argument("--version", action="version", version=f"kamambare-ocp {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_solve_and_cycle(sub)
    _add_sweep(sub)
    _add_checks(sub)
    _add_analyses(sub)
    add_animation_parsers(sub, EPILOG, FMT)
    add_climb_parser(sub, EPILOG, FMT)
    return p


def _internal_error(exc: BaseException) -> int:
    """One line for an unforeseen failure; the traceback goes to a log file."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    path = Path(tempfile.gettempdir()) / f"kamambare-ocp-{stamp}-{os.getpid()}.log"
    try:
        path.write_text(
            f"kamambare-ocp {__version__}, argv {sys.argv}\n"
            + "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
        )
        where = f"the traceback is in {path}"
    except OSError:
        where = "no log could be written"
    first = (str(exc).splitlines() or [""])[0][:200]
    _err(f"internal error ({exc.__class__.__name__}: {first}); please report it ({where})")
    return EXIT_INTERNAL


def _run(args: argparse.Namespace) -> int:
    """Run a command and map every foreseeable failure to its exit code and one line."""
    try:
        return int(args.func(args))
    except KeyboardInterrupt:  # Interrupted (SIGINT, SIGTERM) or a plain Ctrl-C
        return EXIT_INTERRUPTED
    except InputError as exc:
        _err(str(exc))
        return EXIT_BAD_INPUT
    except SolverError as exc:
        _err(str(exc))
        return EXIT_SOLVER_FAILED
    except VerificationError as exc:
        _err(str(exc))
        return EXIT_VERIFY_FAILED
    except RecursionError:
        _err("the input is nested too deeply")
        return EXIT_BAD_INPUT
    except MemoryError:
        _err("out of memory (reduce --nodes, --multistart or the workspace resolution)")
        return EXIT_BAD_INPUT
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        _err(f"{where}{exc.strerror or exc}")
        return EXIT_BAD_INPUT
    except Exception as exc:  # noqa: BLE001 - the one place that catches everything
        return _internal_error(exc)


def one_blas_thread() -> None:
    """One BLAS thread per process, unless ``OPENBLAS_NUM_THREADS`` says otherwise (it acts
    before numpy, scipy or casadi load their OpenBLAS, i.e. before the first command runs;
    the workers inherit it): on the small matrices here more threads only spin
    (docs/performance.md, "The trot cycle on forked workers")."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``kamambare-ocp`` console script."""
    one_blas_thread()
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version (0) or a one-line usage error (2)
        return int(exc.code or 0)
    try:
        with interrupts.handling():
            code = _run(args)
            if interrupts.interrupted():
                code = EXIT_INTERRUPTED
    except KeyboardInterrupt:  # a signal in the last instants, after the command returned
        code = EXIT_INTERRUPTED
    if code == EXIT_INTERRUPTED:
        _err("interrupted: nothing was replaced, every earlier result is unchanged")
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

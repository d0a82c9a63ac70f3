"""Command line: ``kamambare-ocp {solve,cycle,sweep,verify,workspace,singularities,animate,urdf}``.

A thin shell over the Python API.  Exit codes, the same for every command:

* 0  success
* 2  bad input (malformed or invalid file, unknown key, unreachable foothold, existing result
     without ``--force``): one line on stderr naming the field and the reason
* 3  the solver failed (not converged or infeasible): the solver's status in words; the failed
     attempt is written to ``<out>/<name>.failed`` and never replaces a good result
* 4  verification failed (the re-simulated states drift from the saved ones beyond tolerance,
     or the re-simulation stopped before the end of the stage)
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from .cli_animate import add_animation_parsers, animate_results
from .errors import EXIT_BAD_INPUT, EXIT_OK, EXIT_SOLVER_FAILED, EXIT_VERIFY_FAILED, InputError

EPILOG = """exit codes:
  0 success
  2 bad input (one line naming the field and the reason)
  3 solver failure (status in words; a good result is never overwritten)
  4 verification failed (drift above the tolerance, or the re-simulation stopped early)"""
FMT = argparse.RawDescriptionHelpFormatter


def _err(msg: str) -> None:
    print(f"kamambare-ocp: error: {msg}", file=sys.stderr)


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    ov: dict[str, Any] = {}
    if args.nodes is not None:
        ov.setdefault("horizon", {})["nodes"] = args.nodes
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


def cmd_solve(args: argparse.Namespace) -> int:
    """Solve each stage problem in turn and write results.

    Bad input stops at once (exit 2); a solver failure is reported and the next problem is
    still solved (exit 3 at the end).
    """
    worst = EXIT_OK
    for path in args.problem:
        code = _solve_one(path, args)
        worst = max(worst, code)
    return worst


def _solve_one(problem_path: str, args: argparse.Namespace) -> int:
    from .results import save_result, solve_problem
    from .spec import load_problem

    problem = load_problem(problem_path)
    ov = _overrides(args)
    if ov:
        problem = problem.with_overrides(**ov)
    out = Path(args.out)
    final = out / problem.name
    if final.exists() and not args.force:
        raise InputError(str(final), "a result already exists; use --force to replace it")
    log = (
        (lambda m: None)
        if args.quiet
        else (lambda m: print(f"[kamambare-ocp] {m}", file=sys.stderr))
    )
    if args.workers is not None or args.scheduler is not None:
        from .sweep import solve_on_cluster  # multi-start farmed out to Dask workers

        result = solve_on_cluster(problem, scheduler=args.scheduler, workers=args.workers, log=log)
    else:
        result = solve_problem(problem, log=log)
    from .plots import render_result

    render = None if args.no_plots else render_result
    path = save_result(result, out, force=args.force, render=render)
    s = result.summary
    tr = s["transcription"]
    t0, t1 = s["collocation_error_detail"]["worst_interval_time_s"]
    lines = [
        f"stage          {s['stage']} ({tr['method']}, N = {tr['intervals']})",
        f"status         {s['status']} after {s['iterations']} iterations",
        f"time           construction {s['construction_time_s']:.2f} s, "
        f"solve {s['solve_time_s']:.2f} s",
        f"objective      {s['objective_name']} = {s['objective']:.6g} J",
        f"violation      {s['max_constraint_violation']:.2e} "
        f"(collocation error {s['collocation_error_estimate']:.2e}, worst on {t0:.3g}-{t1:.3g} s)",
    ]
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
    if s.get("verification"):
        v = s["verification"]
        lines.append(
            "verification   "
            + ", ".join(f"{k} {val:.3g}" for k, val in v.items() if isinstance(val, float))
        )
    lines.append(f"written        {path}")
    print("\n".join(lines))
    if result.success and getattr(args, "animate", False):
        animate_results(path, args.quiet)
    if not result.success:
        _err(f"the solver did not converge: {s['status']} (attempt written to {path})")
        return EXIT_SOLVER_FAILED
    return EXIT_OK


def cmd_cycle(args: argparse.Namespace) -> int:
    """Solve the stages of a trot cycle in turn."""
    from .cycle import run_cycle

    ov = _overrides(args)
    log = (
        (lambda m: None)
        if args.quiet
        else (lambda m: print(f"[kamambare-ocp] {m}", file=sys.stderr))
    )
    from .plots import render_result

    summary = run_cycle(
        args.cycle, args.out, overrides=ov or None, force=args.force, log=log, render=render_result
    )
    for st in summary["stages"]:
        obj = st["objective_J"]
        print(f"{st['name']:<16} {st['status']:<28} objective {obj:.6g} J  -> {st['directory']}")
    copper = summary["energies_J"].get("copper", 0.0)
    print(f"cycle          {summary['total_duration_s']:.0f} s, copper {copper:.6g} J")
    if summary["success"] and getattr(args, "animate", False):
        animate_results(Path(args.out) / summary["name"], args.quiet)
    if not summary["success"]:
        _err("a stage did not converge; the cycle stopped there")
        return EXIT_SOLVER_FAILED
    return EXIT_OK


def _cmd_sweep(args: argparse.Namespace) -> int:
    from .sweep import cli_sweep

    return cli_sweep(args)


def cmd_verify(args: argparse.Namespace) -> int:
    """Re-simulate saved voltages and report the drift."""
    from .results import verify_result

    report = verify_result(args.results)
    print(json.dumps(report, indent=2))
    drift = report.get("max_joint_drift", 0.0)
    if report.get("failed_at") is not None:
        _err(f"the re-simulation stopped at t = {report['failed_at']:.3g} s (integrator failure)")
        return EXIT_VERIFY_FAILED
    if drift > args.tolerance:
        _err(f"max joint drift {drift:.3g} rad exceeds the tolerance {args.tolerance:.3g} rad")
        return EXIT_VERIFY_FAILED
    return EXIT_OK


def cmd_workspace(args: argparse.Namespace) -> int:
    """Compute and draw the leg and platform workspaces."""
    from .analysis import workspace_report

    paths = workspace_report(args.file, Path(args.out), args.resolution)
    print("\n".join(str(p) for p in paths))
    return EXIT_OK


def cmd_singularities(args: argparse.Namespace) -> int:
    """Singularity measures of a saved result or of a configuration file."""
    from .analysis import singularity_report

    paths = singularity_report(args.source, Path(args.out) if args.out else None)
    print("\n".join(str(p) for p in paths))
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (also used for ``--help``)."""
    p = argparse.ArgumentParser(
        prog="kamambare-ocp",
        description="Energy-optimal trajectories of the Kamambare I climbing robot.",
        epilog=EPILOG,
        formatter_class=FMT,
    )
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser(
        "solve",
        help="solve a stage problem (YAML) and write results",
        epilog=EPILOG,
        formatter_class=FMT,
    )
    s.add_argument("problem", nargs="+", help="problem file(s), e.g. problems/leg_on_air.yaml")
    s.add_argument("--out", default="results", help="results root (default: results)")
    s.add_argument("--nodes", type=int, help="number of collocation intervals N")
    s.add_argument("--transcription", choices=["radau", "hermite_simpson", "trapezoidal"])
    s.add_argument("--degree", type=int, help="Radau collocation degree")
    s.add_argument("--electrical", choices=["full", "quasi_static"], help="motor model")
    s.add_argument(
        "--objective", choices=["copper", "copper_friction", "electrical", "electrical_no_regen"]
    )
    s.add_argument("--multistart", type=int, help="extra solves from perturbed guesses")
    s.add_argument("--workers", type=int, help="multi-start on K local Dask workers")
    s.add_argument("--scheduler", help="multi-start on the Dask scheduler at ADDRESS")
    s.add_argument("--force", action="store_true", help="replace an existing result")
    s.add_argument("--no-plots", action="store_true", help="skip the figures")
    s.add_argument(
        "--animate", action="store_true", help="also write animation.gif and animation.html"
    )
    s.add_argument("--quiet", action="store_true", help="no solver progress")
    s.set_defaults(func=cmd_solve)
    c = sub.add_parser(
        "cycle",
        help="solve the stages of a trot cycle (Fig. 13)",
        epilog=EPILOG,
        formatter_class=FMT,
    )
    c.add_argument("cycle", help="cycle file, e.g. problems/trot_cycle.yaml")
    c.add_argument("--out", default="results", help="results root (default: results)")
    c.add_argument("--nodes", type=int, help="number of collocation intervals N (every stage)")
    c.add_argument("--transcription", choices=["radau", "hermite_simpson", "trapezoidal"])
    c.add_argument("--degree", type=int, help="Radau collocation degree")
    c.add_argument("--electrical", choices=["full", "quasi_static"])
    c.add_argument(
        "--objective", choices=["copper", "copper_friction", "electrical", "electrical_no_regen"]
    )
    c.add_argument("--multistart", type=int)
    c.add_argument("--force", action="store_true", help="replace existing results")
    c.add_argument(
        "--animate", action="store_true", help="also write animation.gif and animation.html"
    )
    c.add_argument("--quiet", action="store_true", help="no solver progress")
    c.set_defaults(func=cmd_cycle)
    sw = sub.add_parser(
        "sweep", help="solve many points of a problem on Dask", epilog=EPILOG, formatter_class=FMT
    )
    sw.add_argument("file", help="sweep file, e.g. problems/sweep_gear_ratio.yaml")
    sw.add_argument("--out", default="results", help="results root (default: results)")
    sw.add_argument("--scheduler", help="Dask scheduler ADDRESS (default: a local cluster)")
    sw.add_argument("--workers", type=int, help="local workers (default: one per core)")
    sw.add_argument("--resume", action="store_true", help="keep the points already complete")
    sw.add_argument("--force", action="store_true", help="discard an earlier run of the sweep")
    sw.add_argument("--cold", action="store_true", help="no warm starts from solved neighbours")
    sw.add_argument("--plots", action="store_true", help="figures in every point's directory")
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.set_defaults(func=_cmd_sweep)
    v = sub.add_parser(
        "verify", help="re-simulate saved voltages (CVODES)", epilog=EPILOG, formatter_class=FMT
    )
    v.add_argument("results", help="a results directory, e.g. results/leg_on_air")
    v.add_argument("--tolerance", type=float, default=0.05, help="max joint drift, rad")
    v.set_defaults(func=cmd_verify)
    w = sub.add_parser(
        "workspace", help="leg and platform workspaces", epilog=EPILOG, formatter_class=FMT
    )
    w.add_argument("file", help="a problem file (or a robot description YAML)")
    w.add_argument("--out", default="results", help="results root (default: results)")
    w.add_argument("--resolution", type=float, default=0.005, help="boundary resolution, m")
    w.set_defaults(func=cmd_workspace)
    g = sub.add_parser(
        "singularities", help="singularity measures", epilog=EPILOG, formatter_class=FMT
    )
    g.add_argument("source", help="a results directory or a configuration YAML")
    g.add_argument("--out", help="output directory (default: the results directory)")
    g.set_defaults(func=cmd_singularities)
    add_animation_parsers(sub, EPILOG, FMT)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``kamambare-ocp`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except InputError as exc:
        _err(str(exc))
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        _err("interrupted")
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

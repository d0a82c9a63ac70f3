"""The ``execute`` command: closed-loop execution of a saved result or of a cycle's stages,
with optional robustness scenarios (:mod:`kamambare_ocp.execution`,
:mod:`kamambare_ocp.robustness`); writes the reports and figures, prints a summary."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from .errors import EXIT_OK, EXIT_VERIFY_FAILED, InputError
from .execution import (
    Controller,
    execute_columns,
    load_controller,
    write_execution,
    write_json_atomic,
)
from .plots_execution import plot_execution
from .results import StageResult
from .robustness import load_scenarios, run_robustness


def execute_command(
    results_dir: str,
    controller_file: str | None = None,
    scenarios_file: str | None = None,
    *,
    plots: bool = True,
    say: Any = print,
) -> int:
    """The ``execute`` command: run, write ``execution.json`` (+ figures, + ``robustness.json``
    with ``scenarios_file``) into the result directory, print a summary; returns the exit code
    (0, or 4 if an execution stopped before the end of the stage).  A cycle's directory
    (``cycle_summary.json``) executes each stage from its own saved start and writes
    ``cycle_execution.json`` (landing error and energy per stage, the energy summed)."""
    ctrl = load_controller(controller_file)
    scenarios = None
    if scenarios_file is not None:
        scenarios = load_scenarios(scenarios_file)
    root = Path(results_dir)
    if not (root / "cycle_summary.json").exists():
        report, failed = _execute_stage(root, ctrl, scenarios, plots, say)
        return EXIT_VERIFY_FAILED if failed else EXIT_OK
    try:
        cyc = json.loads((root / "cycle_summary.json").read_text())
        names = [st["name"] for st in cyc["stages"]]
    except (OSError, ValueError, KeyError, TypeError):
        raise InputError(str(root / "cycle_summary.json"), "not a cycle summary") from None
    stages, any_failed = [], False
    for name in names:
        say(f"--- stage {name}")
        report, failed = _execute_stage(root / name, ctrl, scenarios, plots, say)
        any_failed |= failed
        stages.append(
            {
                "name": name,
                "landing_error_m": report["landing_error_m"],
                "failed_at": report["failed_at"],
                **{k: report["energy"][k] for k in ("copper_J", "electrical_J")},
            }
        )
    total = {k: sum(st[k] for st in stages) for k in ("copper_J", "electrical_J")}
    write_json_atomic({"stages": stages, "energy": total}, root / "cycle_execution.json")
    say(
        f"cycle          copper {total['copper_J']:.4g} J, electrical {total['electrical_J']:.4g} J"
    )
    return EXIT_VERIFY_FAILED if any_failed else EXIT_OK


def _execute_stage(
    directory: Path, ctrl: Controller, scenarios: Any, plots: bool, say: Any
) -> tuple[dict[str, Any], bool]:
    """Execute one stage's result (and its scenarios); returns the report and whether a run
    stopped early."""
    res = StageResult.load(directory)
    ex = execute_columns(res.summary, res.columns, ctrl)
    paths = [write_execution(ex, directory)]
    if plots:
        paths += plot_execution(ex, directory)
    r = ex.report
    say(_summary_lines(r))
    failed = r["failed_at"] is not None
    if scenarios is not None:
        rob = run_robustness(res, scenarios, ctrl)
        paths.append(write_json_atomic(rob, directory / "robustness.json"))
        w = rob["worst"]
        say(
            f"robustness     {len(rob['runs'])} scenarios: worst landing error "
            f"{1e3 * w['landing_error_m']['value']:.2f} mm ({w['landing_error_m']['scenario']}), "
            f"peak current {w['max_abs_current_A']['value']:.2f} A "
            f"({w['max_abs_current_A']['scenario']}), copper up to "
            f"{w['copper_J']['value']:.2f} J ({w['copper_J']['scenario']})"
        )
        failed |= bool(rob["failed"])
    say("written        " + ", ".join(str(p) for p in paths))
    return r, failed


def _summary_lines(r: dict[str, Any]) -> str:
    lines = [
        f"{'joint':<14} {'max err mrad':>12} {'rms mrad':>9} {'|i| A':>7} {'|V| V':>7} {'fb %':>5}"
    ]
    for name, j in r["joints"].items():
        lines.append(
            f"{name:<14} {1e3 * j['max_tracking_error_rad']:>12.2f} "
            f"{1e3 * j['rms_tracking_error_rad']:>9.2f} {j['max_abs_current_A']:>7.2f} "
            f"{j['max_abs_voltage_V']:>7.2f} {100 * j['feedback_share']:>5.0f}"
        )
    e = r["energy"]
    lines += [
        f"limits         {r['current_limit_A']:g} A, {r['voltage_limit_V']:g} V",
        f"landing error  {1e3 * r['landing_error_m']:.3f} mm",
        f"energy         copper {e['copper_J']:.4g} J (optimum {e['optimum_copper_J']:.4g} J), "
        f"electrical {e['electrical_J']:.4g} J (optimum {e['optimum_electrical_J']:.4g} J)",
    ]
    if r["failed_at"] is not None:
        lines.append(f"stopped        at t = {r['failed_at']:.3g} s (integrator failure)")
    return "\n".join(lines)


__all__ = ["execute_command"]

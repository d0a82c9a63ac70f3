"""``kamambare-ocp climb`` and ``verify`` of a climb directory (the logic behind cli.py's lines)."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from .errors import EXIT_OK, EXIT_SOLVER_FAILED, EXIT_VERIFY_FAILED


def _err(msg: str) -> None:
    print(f"kamambare-ocp: error: {msg}", file=sys.stderr)


def cmd_climb(args: argparse.Namespace) -> int:
    """Plan and solve a climb; print one line per phase and the energy per metre."""
    from .climb import run_climb

    log = (lambda m: None) if args.quiet else (lambda m: print(f"[climb] {m}", file=sys.stderr))
    render = render_climb = None
    if not getattr(args, "no_plots", False):
        from .climb_plots import render_climb
        from .plots import render_result as render
    s = run_climb(
        args.file,
        args.out,
        cycles=args.cycles,
        sequential=getattr(args, "sequential", False),
        nodes=args.nodes,
        force=args.force,
        log=log,
        render=render,
        render_climb=render_climb,
    )
    for e in s["stages"]:
        print(
            f"{e['name']:<10} {e['kind']:<6} {e['duration_s']:7.2f} s  {e['status']:<18} "
            f"{e['objective_J']:9.4g} J  peak {e['peak_current_A']:.3g} A "
            f"{e['peak_voltage_V']:.3g} V"
        )
    sq = s["sequential"]
    print(f"sequential     {sq['objective_J']:.6g} J, {sq['objective_J_per_m']:.5g} J/m")
    if "joint" in s:
        j = s["joint"]
        per_m = j.get("objective_J_per_m")
        print(
            f"joint          {j['status']}, {j['objective_J']:.6g} J"
            + (f", {per_m:.5g} J/m" if per_m is not None else "")
        )
    if not s["success"]:
        _err(
            "a phase did not converge; the climb stopped there (written to "
            f"{s['directory']}; nothing replaced)"
        )
        return EXIT_SOLVER_FAILED
    print(
        f"result         {s['mode']}: {s['objective_J_per_m']:.5g} J/m over {s['height_m']:.3g} m"
    )
    print(
        f"joins          {s['joins']['max_jump']:.1e} at worst; "
        f"limits (current, voltage, grip) held {s['limits_held']}"
    )
    if not (s["joins_continuous"] and s["limits_held"] and s["every_phase_resimulated"]):
        _err("the climb's joins, limits or re-simulations did not check out")
        return EXIT_VERIFY_FAILED
    for e in s["stages"]:
        if e.get("closed_loop") is not None and not e["verify_failures"]:
            from .closed_loop_verification import closed_loop_line

            print(closed_loop_line(e["name"], e["open_loop_failures"], e["closed_loop"]))
    bad = [e for e in s["stages"] if e["verify_failures"]]
    if bad:
        _err(
            f"the re-simulation of {len(bad)} of {len(s['stages'])} phases fails verify's "
            f"tolerances ({bad[0]['name']}: {bad[0]['verify_failures'][0]}); written to "
            f"{s['directory']}"
        )
        return EXIT_VERIFY_FAILED
    return EXIT_OK


def is_climb_file(path: str) -> bool:
    """Whether ``path`` is a climb file (``cycles`` or ``height``, no ``stages`` list)."""
    from .spec import read_yaml

    data = read_yaml(path)
    return (
        isinstance(data, dict) and "stages" not in data and ("cycles" in data or "height" in data)
    )


def cmd_cycle_of_climb(args: argparse.Namespace) -> int:
    """``kamambare-ocp cycle CLIMB.yaml``: the one-cycle case of ``climb``."""
    args.file, args.cycles = args.cycle, 1
    return cmd_climb(args)


def cmd_verify_climb(args: argparse.Namespace) -> int:
    """``verify`` of a climb directory: every phase verified as ``verify`` does a stage."""
    from .climb import verify_climb
    from .closed_loop_verification import closed_loop_line
    from .results import jsonable
    from .verification import tolerances_from

    tol = tolerances_from(args)
    report = verify_climb(args.results, tol)
    print(json.dumps(jsonable(report), indent=2))
    for name, r in report.items():
        if r.get("closed_loop") is not None and not r["failures"]:
            print(
                closed_loop_line(name, r["open_loop_failures"], r["closed_loop"]), file=sys.stderr
            )
    bad = [f"{name}: {'; '.join(r['failures'])}" for name, r in report.items() if r["failures"]]
    if bad:
        _err("verification failed: " + " | ".join(bad))
        return EXIT_VERIFY_FAILED
    return EXIT_OK


def add_climb_parser(sub: Any, epilog: str, fmt: Any) -> None:
    """The ``climb`` subcommand."""
    c = sub.add_parser(
        "climb",
        help="plan and solve a climb of several trot cycles (one multi-phase NLP)",
        epilog=epilog,
        formatter_class=fmt,
    )
    c.add_argument("file", help="climb file, e.g. problems/climb_wall.yaml")
    c.add_argument("--out", default="results", help="results root (default: results)")
    c.add_argument("--cycles", type=int, help="trot cycles (overrides the file)")
    c.add_argument("--nodes", type=int, help="intervals of every phase (overrides the file)")
    c.add_argument(
        "--sequential", action="store_true", help="only the phase-by-phase solve, fixed durations"
    )
    c.add_argument("--force", action="store_true", help="replace an existing result")
    c.add_argument("--no-plots", action="store_true", help="skip the figures")
    c.add_argument("--quiet", action="store_true", help="no progress")
    c.set_defaults(func=cmd_climb)


__all__ = [
    "add_climb_parser",
    "cmd_climb",
    "cmd_cycle_of_climb",
    "cmd_verify_climb",
    "is_climb_file",
]

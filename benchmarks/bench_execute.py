"""Closed-loop execution of the shipped results: wall time and the key figures per stage.

Run: ``python benchmarks/bench_execute.py [--controller FILE]``.  Prints a table (one
execution per stage, nominal model, default controller unless a file is given).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from kamambare_ocp.execution import execute_columns, load_controller
from kamambare_ocp.results import StageResult

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--controller")
    args = ap.parse_args()
    ctrl = load_controller(args.controller)
    print(
        "| result | wall s | landing error mm | max tracking mrad | peak A | copper J (optimum) |"
    )
    print("|---|---|---|---|---|---|")
    for name in ("leg_on_air", "pushing_stage"):
        res = StageResult.load(ROOT / "results" / name)
        t0 = time.perf_counter()
        r = execute_columns(res.summary, res.columns, ctrl).report
        wall = time.perf_counter() - t0
        e = r["energy"]
        print(
            f"| {name} | {wall:.1f} | {1e3 * r['landing_error_m']:.3f} | "
            f"{1e3 * r['max_tracking_error_rad']:.2f} | {r['max_abs_current_A']:.2f} | "
            f"{e['copper_J']:.2f} ({e['optimum_copper_J']:.2f}) |"
        )


if __name__ == "__main__":
    main()

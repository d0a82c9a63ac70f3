"""The swing's build, old vs new in one run: the first build of a process and a refinement
round's build.

``old``: main at 6512011 emulated: the rest pose solved (three small Ipopt solves), the
robot file parsed on every validation, every refinement round a stage built from scratch
(``make_stage`` on the problem with the new mesh: model, rows, rest pose, screening, code
generation for the compiled cache's key).  ``new``: the rest pose from its cache, the robot
file parsed once, a round by ``SwingStage.on_mesh`` (model, rows, DAE and compiled functions
reused).  Builds alternate old/new ``--repeat`` times (the machine's load hits both alike);
the table gives the median and the fastest, seconds.

Usage::

    python benchmarks/bench_swing_build.py [--repeat 7]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

import kamambare_ocp.robot as robot
import kamambare_ocp.stages.swing_guess as guess_mod
from kamambare_ocp.spec import load_problem
from kamambare_ocp.stages import make_stage

ROOT = Path(__file__).resolve().parents[1]
#: a refined mesh of the paper's swing (the bursts cut, the hold merged), 46 intervals
MESH = np.r_[np.linspace(0, 2.0, 25), np.linspace(8.0, 50.0, 8), np.linspace(58.0, 60.0, 15)] / 60


def first_build(old: bool) -> float:
    """Seconds from the validated problem to a ready stage (as ``build_checked``)."""
    if old:
        guess_mod._REST.clear()
        robot._parsed_yaml.cache_clear()
    saved = guess_mod._cached_rest
    if old:
        guess_mod._cached_rest = lambda key: None
    try:
        t0 = time.perf_counter()
        problem = load_problem(ROOT / "problems" / "leg_on_air.yaml")
        make_stage(problem)
        return time.perf_counter() - t0
    finally:
        guess_mod._cached_rest = saved


def round_build(stage, old: bool) -> float:  # noqa: ANN001
    """Seconds to the stage on :data:`MESH` (a refinement round's build)."""
    fr = [float(v) for v in MESH]
    t0 = time.perf_counter()
    if old:
        guess_mod._REST.clear()
        robot._parsed_yaml.cache_clear()
        saved = guess_mod._cached_rest
        guess_mod._cached_rest = lambda key: None
        try:
            p = stage.problem.with_overrides(
                horizon={"nodes": len(fr) - 1}, transcription={"mesh": fr}
            )
            make_stage(p)
        finally:
            guess_mod._cached_rest = saved
    else:
        stage.on_mesh(MESH)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args(argv)
    stage = make_stage(load_problem(ROOT / "problems" / "leg_on_air.yaml"))  # warm caches
    times: dict[tuple[str, str], list[float]] = {}
    for _ in range(args.repeat):
        for code in ("old", "new"):
            times.setdefault(("first build", code), []).append(first_build(code == "old"))
            times.setdefault(("round build", code), []).append(round_build(stage, code == "old"))
    print(f"{'build':12s} {'code':4s} {'median s':>9s} {'min s':>7s} {'ratio':>6s}")
    for what in ("first build", "round build"):
        med = {c: statistics.median(times[(what, c)]) for c in ("old", "new")}
        for c in ("old", "new"):
            t = times[(what, c)]
            r = med[c] / med["old"]
            print(f"{what:12s} {c:4s} {med[c]:9.3f} {min(t):7.3f} {r:6.2f}")


if __name__ == "__main__":
    main()

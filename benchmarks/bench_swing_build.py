"""The swing's build, old vs new in one run: the first build of a process and a refinement
round's build.

``old``: main at 4963291 emulated: the modified DH transforms of the kinematics built as
the product of four 4x4 transforms (``spatial.dh_modified``; the same values), and the
swing's rows and holding legs' model each with their own ``LegKinematics`` of a holding leg.
``new``: the transforms written out entry by entry, one ``LegKinematics`` per leg and stage
setup (``SwingSetup.kinematics``).  Both: the rest pose from its cache, the robot file
parsed once, a round by ``SwingStage.on_mesh`` (model, rows, DAE and compiled functions
reused); the history of the build (main 6512011 against its successor) is in
docs/performance.md, "Multipliers across meshes, merged holds and a cheaper build".
Builds alternate old/new ``--repeat`` times (the machine's load hits both alike);
the table gives the median and the fastest, seconds.  The model cache is off here (both
rows build symbolically); a fresh process with and without it: ``bench_model_cache.py``.

Usage::

    python benchmarks/bench_swing_build.py [--repeat 7]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from contextlib import contextmanager
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

import kamambare_ocp.kinematics as kinematics
import kamambare_ocp.model_cache as model_cache
import kamambare_ocp.spatial as spatial
import kamambare_ocp.stages.swing as swing
from kamambare_ocp.spec import load_problem
from kamambare_ocp.stages import make_stage

ROOT = Path(__file__).resolve().parents[1]
model_cache.enabled = lambda: False  # every build symbolic (the rows compare code, not caches)
#: a refined mesh of the paper's swing (the bursts cut, the hold merged), 46 intervals
MESH = np.r_[np.linspace(0, 2.0, 25), np.linspace(8.0, 50.0, 8), np.linspace(58.0, 60.0, 15)] / 60


def _old_dh(alpha_prev, a_prev, theta, d):  # noqa: ANN001, ANN202
    return spatial.hx(alpha_prev) @ spatial.tx(a_prev) @ spatial.hz(theta) @ spatial.tz(d)


def _old_kinematics(setup, leg):  # noqa: ANN001, ANN202
    """A new ``LegKinematics`` per use (the rows and the holding legs' model each their own)."""
    return kinematics.LegKinematics(setup.robot, leg)


@contextmanager
def code(old: bool):  # noqa: ANN201
    """The old or the new code in place."""
    saved = (spatial.dh_modified, kinematics.dh_modified, swing.SwingSetup.kinematics)
    if old:
        spatial.dh_modified = kinematics.dh_modified = _old_dh
        swing.SwingSetup.kinematics = _old_kinematics
    try:
        yield
    finally:
        spatial.dh_modified, kinematics.dh_modified, swing.SwingSetup.kinematics = saved


def first_build(old: bool) -> float:
    """Seconds from the validated problem to a ready stage (as ``build_checked``)."""
    with code(old):
        t0 = time.perf_counter()
        problem = load_problem(ROOT / "problems" / "leg_on_air.yaml")
        make_stage(problem)
        return time.perf_counter() - t0


def round_build(stage, old: bool) -> float:  # noqa: ANN001
    """Seconds to the stage on :data:`MESH` (a refinement round's build)."""
    with code(old):
        t0 = time.perf_counter()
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

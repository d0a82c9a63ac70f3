"""The first build of a stage in a fresh process: without the model cache, with it warm, and
with it cold (``kamambare_ocp.model_cache``).

Every sample is a new Python process that imports the package, then loads the problem file and
builds its stage (``load_problem`` + ``make_stage``, what ``build_checked`` does before a
solve).  Rows:

``old``
    the model cache off in that process (the symbolic build as before it; the compiled
    per-point functions from their cache);
``new``
    the model cache warm (an entry written by a warm-up process before the samples);
``cold``
    the model cache empty (a new temporary directory for its entries; the compiled libraries
    stay warm): the build as ``old`` plus serializing and writing the entries;
``tree`` (with ``--tree DIR``)
    the package of another checkout (e.g. ``/work/main`` before the model cache) on
    ``PYTHONPATH``, as it is.

The rows alternate ``--repeat`` times (the machine's load hits all alike); the table gives the
median and the fastest build, the import of the package (not part of the build) and the
stage's own ``build_time`` (without ``load_problem``), seconds, and the cache hits per build.

Usage::

    python benchmarks/bench_model_cache.py [--repeat 7] [--problem problems/leg_on_air.yaml]
        [--tree DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: the child process: imports, loads and builds, prints one JSON line
CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
from pathlib import Path
from kamambare_ocp.spec import load_problem
from kamambare_ocp.stages import make_stage
t1 = time.perf_counter()
mode, problem, tmp = sys.argv[1], sys.argv[2], sys.argv[3]
try:
    import kamambare_ocp.model_cache as mc
except ImportError:  # another tree without it
    from types import SimpleNamespace
    mc = SimpleNamespace(STATS=SimpleNamespace(hits=0, stores=0))
if mode == "old":
    mc.enabled = lambda: False
elif mode == "cold":
    mc._path = lambda kind, digest: Path(tmp) / f"{kind}-{digest}.pkl"
t2 = time.perf_counter()
stage = make_stage(load_problem(Path(problem)))
t3 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "build": t3 - t2, "stage": stage.build_time,
                  "hits": mc.STATS.hits, "stores": mc.STATS.stores}))
"""


def sample(mode: str, problem: str, tree: str | None = None) -> dict[str, float]:
    """One fresh process of ``mode`` (``tree``: the package of that checkout)."""
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    if mode == "tree":  # (the child's working directory comes first on its path)
        env["PYTHONPATH"] = str(tree)
    with tempfile.TemporaryDirectory() as tmp:
        out = subprocess.run(
            [sys.executable, "-c", CHILD, mode, str(ROOT / problem), tmp],
            capture_output=True,
            text=True,
            check=True,
            cwd=tree if mode == "tree" else ROOT,
            env=env,
        )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--problem", default="problems/leg_on_air.yaml")
    ap.add_argument("--tree", default=None, help="another checkout for a row 'tree'")
    args = ap.parse_args(argv)
    sample("new", args.problem)  # warm-up: the compiled libraries and the model cache entries
    modes = ("old", "new", "cold") + (("tree",) if args.tree else ())
    if args.tree:
        sample("tree", args.problem, args.tree)
    runs: dict[str, list[dict[str, float]]] = {m: [] for m in modes}
    for _ in range(args.repeat):
        for m in modes:
            runs[m].append(sample(m, args.problem, args.tree))
    print(f"{args.problem}, {args.repeat} fresh processes per row")
    head = f"{'cache':5s} {'build med s':>11s} {'min s':>7s} {'ratio':>6s} {'stage med s':>11s}"
    print(f"{head} {'import med s':>12s} {'hits':>5s}")
    old = statistics.median(r["build"] for r in runs["old"])
    for m in modes:
        b = [r["build"] for r in runs[m]]
        st = statistics.median(r["stage"] for r in runs[m])
        imp = statistics.median(r["import"] for r in runs[m])
        hits = statistics.median(r["hits"] for r in runs[m])
        med = statistics.median(b)
        row = f"{m:5s} {med:11.3f} {min(b):7.3f} {med / old:6.2f} {st:11.3f}"
        print(f"{row} {imp:12.3f} {hits:5.0f}")


if __name__ == "__main__":
    main()

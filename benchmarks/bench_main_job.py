"""The README's main job end to end, per checkout: ``kamambare-ocp solve
problems/pushing_stage.yaml problems/leg_on_air.yaml --force --quiet`` into a temporary
directory (warm compile cache), in a child process per run with ``PYTHONPATH`` at each
checkout (this one and each ``--compare`` checkout, each with its own problem files), the
checkouts alternating ``--repeat`` times (the machine's load hits both alike).

One row per run: wall time and CPU time (the command and its workers, the import included),
and each result's iterations and objective (the same problem must give the same numbers in
every run); then the medians and new / old ratios.

Usage::

    nice -n 5 python benchmarks/bench_main_job.py --repeat 3 --compare /path/to/old/checkout
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ("pushing_stage", "leg_on_air")


def _children_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def run_once(checkout: Path) -> dict:
    """One main job of ``checkout``: wall and CPU seconds, iterations and objectives."""
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    with tempfile.TemporaryDirectory(prefix="kamambare-main-") as tmp:
        files = [str(checkout / "problems" / f"{p}.yaml") for p in PROBLEMS]
        cmd = [sys.executable, "-m", "kamambare_ocp.cli", "solve", *files, "--force", "--quiet"]
        c0, t0 = _children_cpu(), time.perf_counter()
        out = subprocess.run([*cmd, "--out", tmp], env=env, capture_output=True, text=True)
        wall, cpu = time.perf_counter() - t0, _children_cpu() - c0
        if out.returncode != 0:
            raise SystemExit(f"{checkout}: exit {out.returncode}\n{out.stderr[-2000:]}")
        res = {}
        for p in PROBLEMS:
            s = json.loads((Path(tmp) / p / "summary.json").read_text())
            its = (s.get("mesh_refinement") or {}).get("iterations") or s["iterations"]
            res[p] = (its, s["objective"])
    return {"wall": wall, "cpu": cpu, "results": res}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--compare", type=Path, nargs="*", default=[], help="other checkouts")
    args = ap.parse_args()
    checkouts = [("new", ROOT)] + [
        (f"old{k or ''}", p.resolve()) for k, p in enumerate(args.compare)
    ]
    rows: dict[str, list[dict]] = {name: [] for name, _ in checkouts}
    print(f"{'code':6s} {'run':>3s} {'wall s':>7s} {'cpu s':>7s}  iterations and objectives")
    for k in range(args.repeat):
        for name, path in checkouts:
            r = run_once(path)
            rows[name].append(r)
            res = ", ".join(f"{p} {its} it {J:.6f} J" for p, (its, J) in r["results"].items())
            print(f"{name:6s} {k + 1:3d} {r['wall']:7.2f} {r['cpu']:7.2f}  {res}", flush=True)
    med = {
        n: {q: statistics.median(r[q] for r in rs) for q in ("wall", "cpu")}
        for n, rs in rows.items()
    }
    for n, m in med.items():
        line = f"median {n:6s} wall {m['wall']:.2f} s, cpu {m['cpu']:.2f} s"
        if n != "new":
            w, c = med["new"]["wall"] / m["wall"], med["new"]["cpu"] / m["cpu"]
            line += f"; new / {n}: wall {w:.2f}x, cpu {c:.2f}x"
        print(line)


if __name__ == "__main__":
    main()

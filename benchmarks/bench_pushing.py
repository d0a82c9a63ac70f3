"""Benchmark of the pushing stage (problems/pushing_stage.yaml) for N = 25, 50, 100, 200, 400.

For each N, transcription and closed-chain formulation (``--coordinates``: minimal, the default,
or full, the GGL-stabilised 8-coordinate form; docs/closed_chain.md) the problem file is read
and overridden, the OCP built and solved from its default guess (with the friction
continuation of PushingStage.continuation); one row is printed: construction time (s, from
the validated problem to a ready NLP), solve time (s, all continuation rounds), Ipopt
iterations (all rounds, and per round), copper loss (J), largest constraint violation and
Ipopt's status.  Each Ipopt call is capped by ``--max-iter`` and ``--max-wall`` (Ipopt's
``max_wall_time``, s) so the table always finishes; a capped case shows its status.

Usage::

    python benchmarks/bench_pushing.py                         # N = 25 ... 400, radau
    python benchmarks/bench_pushing.py --nodes 25 50 --methods radau trapezoidal
    python benchmarks/bench_pushing.py --drive smooth          # no gear-mesh loss, no Coulomb
    python benchmarks/bench_pushing.py --coordinates minimal full --nodes 25 50
    python benchmarks/bench_pushing.py --friction smooth coulomb --compile on off --repeat 2

``--problem``: the problem file (default: this checkout's problems/pushing_stage.yaml; give
the old checkout's file to compare old code on its own problem; a file's ``transcription.mesh``
is used at its own N, other N are uniform); ``--replay``: also re-simulate
the optimum's voltages with the stage's replay (the code's own, as ``verify`` does) and print
the platform's landing error and largest drift (mm) and the replay's time;
``--friction``: the friction law (``strategy.friction``; default: the problem file's);
``--compile``: the per-point functions compiled (``solver.compile``; default: the problem
file's, i.e. on where the code has the option); ``--repeat``: solves per case (the iterations
and objective of every repeat are printed: the same problem must give the same numbers).
Old code (before a field existed) runs with the default only: compare old and new in one run
with ``PYTHONPATH`` pointing at each checkout.

``--cycle``: instead, the trot cycle end to end (``kamambare-ocp cycle problems/trot_cycle.yaml
--force --quiet`` into a temporary directory, warm compile cache), in a child process per
checkout (this one and each ``--compare`` checkout, through ``PYTHONPATH``), optionally with the
swing's mesh refinement off (``--refine off``: ``KAMAMBARE_OCP_REFINE=0``), ``--repeat`` runs
each, the checkouts alternating; one row each: wall time and CPU time (all processes, the
workers too, with the import) of the command, and its parts (the imports, the first stage's
solve, the wait for the later stages solved on workers meanwhile ("ahead"), the
re-simulations of ``verify``, the figures; with code that runs these two on worker processes
while the next stage solves, the time spent waiting for the workers instead), the iterations
and objectives; then new / old ratios of the medians::

    python benchmarks/bench_pushing.py --cycle --compare /path/to/old/checkout --refine on off
    nice -n 5 python benchmarks/bench_pushing.py --cycle --repeat 3 --compare /work/main

``--paper``: the paper case as ``kamambare-ocp solve problems/pushing_stage.yaml`` reads it
(the file's own N and mesh), in a child process per checkout (this one and each ``--compare``
checkout, through ``PYTHONPATH``, each with its own problem file), ``--repeat`` solves each,
then new / old ratios::

    python benchmarks/bench_pushing.py --paper --repeat 2 --replay --compare /work/main

``--build``: the pushing stage's build (``build_checked``, warm compile cache) per checkout,
three child processes each, alternating, ``--repeat`` builds per process; median, fastest,
ratio::

    python benchmarks/bench_pushing.py --build --repeat 3 --compare /path/to/old/checkout

``--ipopt KEY=VALUE ...``: extra Ipopt options over the stage's (``SOLVE_OPTIONS``), e.g.
``--nodes 100 --ipopt mumps_pivot_order=0 mumps_permuting_scaling=0``.

``--verify-replay DIR [DIR ...]``: with several directories, the compiled replay of each and
the ratios to the first (e.g. the new and the old shipped result); with one, the
re-simulation ``verify`` runs on a saved pushing result (horizon, one-step defects,
stability), in a child process with the replay's dynamics interpreted
(``KAMAMBARE_OCP_COMPILE=0``: the symbolic KKT solve, the code before the compiled replay) and
one compiled (the numeric solve of the compiled KKT matrix; warm cache), with the figures it
reports and the ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

T_START = time.perf_counter()  # before the package is imported (the cycle's import time)
# the package is imported where it is used: the cycle child imports it as the console script
# does (``cli.main`` first, which sets the BLAS threads before numpy loads)

ROOT = Path(__file__).resolve().parents[1]
SCHEMES = {
    "radau": ("radau", 3),
    "hermite_simpson": ("hermite_simpson", 2),
    "trapezoidal": ("trapezoidal", 1),
}
SMOOTH = {"motor": {"gear_efficiency": 1.0}, "friction": {"coulomb": 0.0}}


def _option_value(text: str) -> object:
    """An Ipopt option's value from the command line: int, float or string."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def run_case(
    nodes: int | None,
    scheme: str,
    drive: str,
    max_iter: int,
    max_wall: float,
    coordinates: str,
    friction: str | None = None,
    compile_: str | None = None,
    problem_file: Path | None = None,
    replay: bool = False,
) -> dict:
    """Build and solve one case; returns the measured numbers."""
    method, degree = SCHEMES[scheme]
    from kamambare_ocp.spec import load_problem
    from kamambare_ocp.stages.pushing import PushingStage

    problem = load_problem(problem_file or ROOT / "problems" / "pushing_stage.yaml")
    nodes = problem.horizon.nodes if nodes is None else nodes  # None: the file's own mesh
    ov = {
        "horizon": {"nodes": nodes},
        "transcription": {"method": method, "degree": degree},
        "solver": {"print_level": 0, "max_iter": max_iter},
    }
    if drive == "smooth":
        ov["robot"] = SMOOTH
    if nodes != problem.horizon.nodes and getattr(problem.transcription, "mesh", None):
        ov["transcription"]["mesh"] = None  # the file's mesh is for its own N: uniform
    problem = problem.with_overrides(**ov)
    t0 = time.perf_counter()
    solver: dict = {"max_wall_time": max_wall}
    if compile_ is not None:
        solver["compile"] = compile_ == "on"
    extra = {"strategy": {"friction": friction}} if friction else {}
    problem = problem.with_overrides(
        solver=solver, pushing_stage={"coordinates": coordinates}, **extra
    )
    ocp = PushingStage(problem)
    t1 = time.perf_counter()
    sol = ocp.solve()
    rounds = sol.stats.get("rounds", [])
    land = drift = sim = float("nan")
    if replay and sol.success:
        from kamambare_ocp.replay.pushing import simulate_pushing

        t2 = time.perf_counter()
        rep = simulate_pushing(problem, ocp.robot, ocp.columns(sol), defects=False, stability=False)
        sim = time.perf_counter() - t2
        land, drift = 1e3 * rep["landing_error"], 1e3 * rep["max_platform_drift"]
    return {
        "N": nodes,
        "scheme": scheme,
        "coords": coordinates,
        "friction": sol.stats.get("friction", "smooth"),
        "compiled": getattr(ocp.nlp, "compiled", False),
        "rounds": "+".join(str(r["iterations"]) for r in rounds) or "-",
        "build": t1 - t0,
        "solve": sol.solve_time,
        "iter": sol.iterations,
        "J": sol.objective,
        "viol": sol.max_constraint_violation,
        "status": sol.status,
        "land": land,
        "drift": drift,
        "sim": sim,
    }


# ------------------------------------------------------------------------------ the trot cycle
#: wait: for the workers' re-simulations and figures; ahead: for the later stages' solves on
#: workers (the first stage solves in the process: "solve")
CYCLE_PARTS = ("solve", "ahead", "resimulate", "figures", "wait")


def _timed(module: object, name: str, acc: dict[str, float], key: str) -> None:
    """Wrap ``module.name`` so that its wall time adds up in ``acc[key]``."""
    f = getattr(module, name)

    def wrapper(*a: object, **k: object) -> object:
        t0 = time.perf_counter()
        try:
            return f(*a, **k)
        finally:
            acc[key] = acc.get(key, 0.0) + time.perf_counter() - t0

    setattr(module, name, wrapper)


def cycle_child(cycle_file: Path) -> dict:
    """Run ``kamambare-ocp cycle`` in this process with timers on its parts; the figures."""
    import resource

    from kamambare_ocp import cli

    if hasattr(cli, "one_blas_thread"):  # what the console script's main does first
        cli.one_blas_thread()
    from kamambare_ocp import cycle, plots, results, verification

    t_import = time.perf_counter() - T_START
    acc: dict[str, float] = {}
    _timed(results, "solve_problem", acc, "solve")
    if hasattr(cycle, "_collected"):  # the later stages solve on workers meanwhile
        _timed(cycle, "_collected", acc, "ahead")
    if hasattr(results, "PendingSave"):  # re-simulations and figures run on workers
        _timed(results.PendingSave, "finish", acc, "wait")
    else:
        _timed(verification, "resimulate", acc, "resimulate")
        _timed(plots, "render_result", acc, "figures")
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as out:
        code = cli.main(["cycle", str(cycle_file), "--out", out, "--force", "--quiet"])
        summ = json.loads(next(Path(out).glob("*/cycle_summary.json")).read_text())
        stages = []
        for st in summ["stages"]:
            s = json.loads((Path(st["directory"]) / "summary.json").read_text())
            stages.append(f"{s['iterations']} it {s['objective']:.6f} J")
    wall = time.perf_counter() - t0 + t_import
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)  # the workers, ended with the command
    return {
        "exit": code,
        "wall": wall,
        "cpu": time.process_time() + kids.ru_utime + kids.ru_stime,  # with the import
        "import": t_import,
        **{k: acc.get(k, 0.0) for k in CYCLE_PARTS},
        "stages": "; ".join(stages),
    }


def run_cycles(
    checkouts: list[tuple[str, Path]], refine: list[str], cycle: str, repeat: int = 1
) -> None:
    """One child process per checkout, refinement setting and repeat (the checkouts
    alternating); the table and the ratios of the medians."""
    head = (
        f"{'code':<6} {'refine':<6} {'wall s':>7} {'cpu s':>7} {'import':>7} {'solve':>7} "
        f"{'ahead':>7} {'resim':>7} {'figures':>7} {'wait':>7} {'other':>7}  exit  stages"
    )
    print(head)
    print("-" * len(head))
    rows: dict[tuple[str, str], list[dict]] = {}
    for rf in refine:
        for _ in range(repeat):
            for label, root in checkouts:
                r = _cycle_row(root, cycle, rf)
                if r is None:
                    print(f"{label:<6} {rf:<6} failed")
                    continue
                rows.setdefault((label, rf), []).append(r)
                other = r["wall"] - r["import"] - sum(r.get(k, 0.0) for k in CYCLE_PARTS)
                parts = " ".join(f"{r.get(k, 0.0):>7.1f}" for k in CYCLE_PARTS)
                print(
                    f"{label:<6} {rf:<6} {r['wall']:>7.1f} {r['cpu']:>7.1f} {r['import']:>7.2f} "
                    f"{parts} {other:>7.1f}  {r['exit']:>4}  {r['stages']}",
                    flush=True,
                )
    new = checkouts[0][0]
    for rf in refine:
        for label, _ in checkouts[1:]:
            a, b = rows.get((new, rf)), rows.get((label, rf))
            if a and b:
                parts = ", ".join(
                    f"{k} {_median(a, k):.1f} / {_median(b, k):.1f} s = "
                    f"{_median(a, k) / _median(b, k):.2f}x"
                    for k in ("wall", "cpu")
                )
                print(f"{new} / {label} (refine {rf}, medians of {len(a)} and {len(b)}): {parts}")


def _median(rows: list[dict], key: str) -> float:
    return float(sorted(r[key] for r in rows)[len(rows) // 2])


def _cycle_row(root: Path, cycle: str, refine: str) -> dict | None:
    """One cycle in a child process with ``root`` first on the path (None if it failed)."""
    env = dict(os.environ, PYTHONPATH=str(root))
    if refine == "off":
        env["KAMAMBARE_OCP_REFINE"] = "0"
    cmd = [sys.executable, __file__, "--cycle-child", str(root / cycle)]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    lines = out.stdout.strip().splitlines()
    if out.returncode != 0 or not lines:
        print((out.stderr.strip().splitlines() or [""])[-1])
        return None
    return json.loads(lines[-1])


def replay_child(directory: Path) -> dict:
    """Time the pushing replay of a saved result as ``verify`` runs it."""
    from kamambare_ocp.replay.pushing import simulate_pushing
    from kamambare_ocp.results import StageResult
    from kamambare_ocp.robot import robot_from_dict
    from kamambare_ocp.spec import problem_from_dict

    res = StageResult.load(directory)
    pr, rb = problem_from_dict(res.summary["problem"]), robot_from_dict(res.summary["robot"])
    c0, t0 = time.process_time(), time.perf_counter()
    out = simulate_pushing(pr, rb, res.columns)
    keys = ("landing_error", "max_joint_drift", "max_defect_joint", "max_growth_rate")
    return {
        "wall": time.perf_counter() - t0,
        "cpu": time.process_time() - c0,
        **{k: out[k] for k in keys},
    }


def run_replays(directory: Path) -> None:
    """The replay interpreted (old) and compiled (new), one child process each."""
    print(f"{'replay':<12} {'wall s':>7} {'cpu s':>7} {'landing m':>22} {'joint drift rad':>22}")
    rows = {}
    for label, flag in (("interpreted", "0"), ("compiled", "1")):
        env = dict(os.environ, KAMAMBARE_OCP_COMPILE=flag)
        cmd = [sys.executable, __file__, "--replay-child", str(directory)]
        out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
        r = rows[label] = json.loads(out.stdout.strip().splitlines()[-1])
        print(
            f"{label:<12} {r['wall']:>7.2f} {r['cpu']:>7.2f} {r['landing_error']!r:>22} "
            f"{r['max_joint_drift']!r:>22}",
            flush=True,
        )
    a, b = rows["compiled"], rows["interpreted"]
    print(
        f"compiled / interpreted: wall {a['wall'] / b['wall']:.2f}x, cpu {a['cpu'] / b['cpu']:.2f}x"
    )


# ------------------------------------------------------------------------------ the paper case
def paper_child(problem_file: Path, repeat: int, replay: bool) -> list[dict]:
    """The problem file as ``solve`` reads it (its own N and mesh), ``repeat`` solves."""
    return [
        run_case(None, "radau", "full", 1000, 900.0, "minimal", None, None, problem_file, replay)
        for _ in range(repeat)
    ]


def run_paper(checkouts: list[tuple[str, Path]], repeat: int, replay: bool) -> None:
    """The paper case of each checkout (its own problems/pushing_stage.yaml and code) in a
    child process; one row per solve, then new / old ratios of the mean times."""
    head = (
        f"{'code':<6} {'N':>4} {'build s':>8} {'solve s':>8} {'ms/it':>6} {'iter':>5} "
        f"{'rounds':<26} {'J':>12} {'land mm':>8}  status"
    )
    print(head)
    print("-" * len(head))
    mean = {}
    for label, root in checkouts:
        env = dict(os.environ, PYTHONPATH=str(root))
        cmd = [
            sys.executable,
            __file__,
            "--paper-child",
            str(root / "problems" / "pushing_stage.yaml"),
        ]
        cmd += ["--repeat", str(repeat)] + (["--replay"] if replay else [])
        out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
        lines = out.stdout.strip().splitlines()
        if out.returncode != 0 or not lines:
            print(f"{label:<6} failed: {(out.stderr.strip().splitlines() or [''])[-1]}")
            continue
        rows = json.loads(lines[-1])
        for r in rows:
            print(
                f"{label:<6} {r['N']:>4} {r['build']:>8.2f} {r['solve']:>8.2f} "
                f"{1e3 * r['solve'] / max(r['iter'], 1):>6.1f} {r['iter']:>5} {r['rounds']:<26} "
                f"{r['J']:>12.7f} {r['land']:>8.3f}  {r['status']}",
                flush=True,
            )
        mean[label] = {k: sum(r[k] for r in rows) / len(rows) for k in ("solve", "build", "iter")}
    new = checkouts[0][0]
    for label, _ in checkouts[1:]:
        a, b = mean.get(new), mean.get(label)
        if a and b:
            print(
                f"{new} / {label}: solve {a['solve']:.2f} s / {b['solve']:.2f} s = "
                f"{a['solve'] / b['solve']:.2f}x, iterations {a['iter']:.0f} / {b['iter']:.0f}, "
                f"build {a['build']:.2f} s / {b['build']:.2f} s"
            )


def build_child(problem_file: Path, repeat: int) -> dict:
    """``repeat`` builds of the problem as ``solve`` builds it (warm compile cache), s."""
    from kamambare_ocp.results import build_checked
    from kamambare_ocp.spec import load_problem

    problem = load_problem(problem_file)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        build_checked(problem)
        times.append(time.perf_counter() - t0)
    return {"times": times}


def run_builds(checkouts: list[tuple[str, Path]], repeat: int, rounds: int = 3) -> None:
    """The pushing stage's build per checkout, ``rounds`` child processes each, alternating
    (the load hits both alike), ``repeat`` builds per child (the first one of a process pays
    the imports' lazy parts); median and fastest of all builds, and the ratio."""
    import statistics

    times: dict[str, list[float]] = {label: [] for label, _ in checkouts}
    for _ in range(rounds):
        for label, root in checkouts:
            env = dict(os.environ, PYTHONPATH=str(root))
            f = root / "problems" / "pushing_stage.yaml"
            cmd = [sys.executable, __file__, "--build-child", str(f), "--repeat", str(repeat)]
            out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
            times[label] += json.loads(out.stdout.strip().splitlines()[-1])["times"]
    print(f"{'code':<6} {'builds':>6} {'median s':>9} {'fastest s':>9}")
    med = {}
    for label, ts in times.items():
        med[label] = statistics.median(ts)
        print(f"{label:<6} {len(ts):>6} {med[label]:>9.3f} {min(ts):>9.3f}")
    new = checkouts[0][0]
    for label, _ in checkouts[1:]:
        print(f"{new} / {label}: median {med[new] / med[label]:.2f}x")


def run_result_replays(directories: list[Path]) -> None:
    """Verify's replay (compiled, warm cache) of several results, one child process each (e.g.
    the new and the old shipped result), with ratios to the first."""
    print(f"{'result':<40} {'points':>6} {'wall s':>7} {'cpu s':>7} {'landing m':>22}")
    rows = []
    for d in directories:
        cmd = [sys.executable, __file__, "--replay-child", str(d)]
        env = dict(os.environ, KAMAMBARE_OCP_COMPILE="1")
        out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
        r = json.loads(out.stdout.strip().splitlines()[-1])
        pts = json.loads((d / "summary.json").read_text())["transcription"]["points"]
        rows.append(r)
        print(
            f"{str(d):<40} {pts:>6} {r['wall']:>7.2f} {r['cpu']:>7.2f} {r['landing_error']!r:>22}"
        )
    for d, r in zip(directories[1:], rows[1:], strict=True):
        a = rows[0]
        wall, cpu = a["wall"] / r["wall"], a["cpu"] / r["cpu"]
        print(f"{directories[0]} / {d}: wall {wall:.2f}x, cpu {cpu:.2f}x")


def main() -> None:
    """Print the benchmark table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, nargs="+", default=[25, 50, 100, 200, 400])
    ap.add_argument("--methods", nargs="+", default=["radau"], choices=sorted(SCHEMES))
    ap.add_argument("--drive", choices=["full", "smooth"], default="full")
    ap.add_argument("--coordinates", nargs="+", default=["minimal"], choices=["minimal", "full"])
    ap.add_argument("--friction", nargs="+", default=[None], choices=["smooth", "coulomb"])
    ap.add_argument("--compile", nargs="+", default=[None], choices=["on", "off"])
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--problem", type=Path, default=None)
    ap.add_argument("--replay", action="store_true")
    ap.add_argument("--max-iter", type=int, default=1000)
    ap.add_argument("--max-wall", type=float, default=900.0)
    ap.add_argument("--cycle", action="store_true", help="time the trot cycle end to end")
    ap.add_argument("--cycle-file", default="problems/trot_cycle.yaml")
    ap.add_argument("--compare", type=Path, nargs="*", default=[], help="other checkouts")
    ap.add_argument("--refine", nargs="+", default=["on"], choices=["on", "off"])
    ap.add_argument("--cycle-child", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--verify-replay", type=Path, nargs="+", help="time verify's replay of results")
    ap.add_argument("--replay-child", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--paper", action="store_true", help="the paper case per checkout")
    ap.add_argument(
        "--ipopt", nargs="+", default=[], metavar="KEY=VALUE", help="extra Ipopt options"
    )
    ap.add_argument("--paper-child", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--build", action="store_true", help="the build per checkout")
    ap.add_argument("--build-child", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    for kv in args.ipopt:  # over the stage's own options (e.g. mumps_pivot_order=0)
        from kamambare_ocp.stages import pushing as pushing_module

        key, val = kv.split("=", 1)
        pushing_module.SOLVE_OPTIONS[key] = _option_value(val)
    if args.build_child is not None:
        print(json.dumps(build_child(args.build_child, args.repeat)))
        return
    if args.build:
        outs = [("new", ROOT)] + [(f"old{k or ''}", p) for k, p in enumerate(args.compare)]
        run_builds(outs, args.repeat)
        return
    if args.paper_child is not None:
        print(json.dumps(paper_child(args.paper_child, args.repeat, args.replay)))
        return
    if args.paper:
        outs = [("new", ROOT)] + [(f"old{k or ''}", p) for k, p in enumerate(args.compare)]
        run_paper(outs, args.repeat, args.replay)
        return
    if args.replay_child is not None:
        print(json.dumps(replay_child(args.replay_child)))
        return
    if args.verify_replay is not None and len(args.verify_replay) > 1:
        run_result_replays(args.verify_replay)
        return
    if args.verify_replay is not None:
        run_replays(args.verify_replay[0])
        return
    if args.cycle_child is not None:
        print(json.dumps(cycle_child(args.cycle_child)))
        return
    if args.cycle:
        outs = [("new", ROOT)] + [(f"old{k or ''}", p) for k, p in enumerate(args.compare)]
        run_cycles(outs, args.refine, args.cycle_file, args.repeat)
        return
    head = (
        f"{'N':>5} {'scheme':<8} {'coords':<8} {'friction':<8} {'cc':<3} {'build s':>8} "
        f"{'solve s':>9} {'iter':>5} {'rounds':<26} {'J':>11} {'viol':>9} {'land mm':>8} "
        f"{'drift mm':>8} {'sim s':>6}  status"
    )
    print(head)
    print("-" * len(head))
    for coords in args.coordinates:
        for fr in args.friction:
            for cc in args.compile:
                for scheme in args.methods:
                    for n in args.nodes:
                        for _ in range(args.repeat):
                            r = run_case(
                                n,
                                scheme,
                                args.drive,
                                args.max_iter,
                                args.max_wall,
                                coords,
                                fr,
                                cc,
                                args.problem,
                                args.replay,
                            )
                            print(
                                f"{r['N']:>5} {r['scheme']:<8} {r['coords']:<8} "
                                f"{r['friction']:<8} {'y' if r['compiled'] else 'n':<3} "
                                f"{r['build']:>8.2f} {r['solve']:>9.2f} {r['iter']:>5} "
                                f"{r['rounds']:<26} {r['J']:>11.6g} {r['viol']:>9.1e} "
                                f"{r['land']:>8.3f} {r['drift']:>8.3f} {r['sim']:>6.1f}  "
                                f"{r['status']}",
                                flush=True,
                            )


if __name__ == "__main__":
    main()

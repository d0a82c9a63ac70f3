"""Sweeps on Dask: sweep files, points, the table against one-by-one solves, resume after a
kill, a scheduler and a worker in separate processes, and the multi-start on workers."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from acceptance import LOOSE

from kamambare_ocp.cli import main
from kamambare_ocp.errors import EXIT_BAD_INPUT, EXIT_OK, EXIT_SOLVER_FAILED, InputError
from kamambare_ocp.results import StageResult, solve_problem, verify_result
from kamambare_ocp.spec import load_problem
from kamambare_ocp.sweep_spec import (
    SweepSpec,
    load_sweep,
    point_values,
    points_from_overrides,
    problem_key,
)
from kamambare_ocp.sweep_table import SweepTable
from kamambare_ocp.verification import Tolerances, failures

ROOT = Path(__file__).resolve().parents[1]
LEG = ROOT / "problems" / "leg_on_air.yaml"
RATIOS = [200.0, 300.0, 400.0, 500.0]


def _small_base():
    return load_problem(LEG).with_overrides(horizon={"nodes": 8}, solver={"print_level": 0})


def _sweep_file(tmp_path: Path, ratios: list[float], name: str = "small", **extra) -> Path:
    data = {
        "name": name,
        "problem": str(LEG),
        "overrides": {"horizon.nodes": 8},
        "vary": {"robot.motor.gear_ratio": ratios},
        **extra,
    }
    p = tmp_path / f"{name}.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


@pytest.fixture(scope="module")
def client():
    """A 2-worker local cluster (processes of one thread), shared by this module's tests."""
    from kamambare_ocp.sweep import dask_client

    with dask_client(None, 2) as c:
        c.wait_for_workers(2, timeout=60)
        yield c


# ------------------------------------------------------------------------------ sweep files
def test_shipped_sweeps_are_valid() -> None:
    spec, base, points = load_sweep(ROOT / "problems" / "sweep_gear_ratio.yaml")
    ratios = [p.values["robot.motor.gear_ratio"] for p in points]
    assert ratios == [100.0 + 50.0 * k for k in range(9)]
    assert [p.problem.resolved_robot().motor.gear_ratio for p in points] == ratios
    assert all(p.problem.stage == "leg_on_air" for p in points)
    spec, base, points = load_sweep(ROOT / "problems" / "sweep_duration.yaml")
    assert [p.problem.horizon.duration for p in points] == [2, 3, 4] + [5 * k for k in range(1, 13)]
    assert len({p.key for p in points}) == len(points)


def _bad(tmp_path: Path, data: dict) -> Path:
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


GOOD = {"name": "s", "problem": str(LEG), "vary": {"robot.motor.gear_ratio": [200, 300]}}
BAD_SWEEPS = [
    ("unknown key", {**GOOD, "speed": 3}, "speed: unknown key"),
    (
        "unknown range key",
        {**GOOD, "vary": {"horizon.duration": {"start": 1, "stop": 2, "n": 3}}},
        "vary.horizon.duration.n: unknown key",
    ),
    (
        "num and step",
        {**GOOD, "vary": {"horizon.duration": {"start": 1, "stop": 2, "num": 3, "step": 1}}},
        "num or step",
    ),
    (
        "not a field",
        {**GOOD, "vary": {"robot.motor.gear_ratoi": [1]}},
        "point 0 (robot.motor.gear_ratoi = 1): robot.motor.gear_ratoi: not a field",
    ),
    (
        "bad point",
        {**GOOD, "vary": {"robot.motor.gear_ratio": [200, -5]}},
        "point 1 (robot.motor.gear_ratio = -5): robot.motor.gear_ratio: must be greater",
    ),
    (
        "bad nested point",
        {**GOOD, "vary": {"horizon.nodes": [8, 1]}},
        "point 1 (horizon.nodes = 1): horizon.nodes",
    ),
    (
        "no samples",
        {
            **GOOD,
            "sample": "latin_hypercube",
            "vary": {"horizon.duration": {"start": 5, "stop": 60}},
        },
        "needs samples",
    ),
    (
        "zip lengths",
        {**GOOD, "sample": "zip", "vary": {"horizon.duration": [5, 10], "limits.current_max": [2]}},
        "zip needs values of one length",
    ),
    ("missing problem", {**GOOD, "problem": "nowhere.yaml"}, "problem: nowhere.yaml"),
    ("empty list", {**GOOD, "vary": {"horizon.duration": []}}, "empty list"),
]


@pytest.mark.parametrize("case,data,message", BAD_SWEEPS, ids=[c[0] for c in BAD_SWEEPS])
def test_bad_sweep_file_exits_2(tmp_path: Path, capsys, case, data, message) -> None:  # noqa: ANN001
    code = main(["sweep", str(_bad(tmp_path, data)), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT, case
    assert message in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "out").exists()  # nothing ran, nothing written


def test_malformed_sweep_yaml_exits_2(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    p = tmp_path / "bad.yaml"
    p.write_text("name: s\nvary: [unclosed\n")
    assert main(["sweep", str(p)]) == EXIT_BAD_INPUT
    assert "malformed YAML" in capsys.readouterr().err


def test_sampling() -> None:
    grid = SweepSpec(
        name="g",
        problem="p.yaml",
        vary={"a": [1, 2, 3], "b": {"start": 1, "stop": 100, "num": 3, "log": True}},
    )
    vals = point_values(grid)
    assert len(vals) == 9 and vals[0] == {"a": 1, "b": 1.0}
    assert [v["b"] for v in vals[:3]] == pytest.approx([1.0, 10.0, 100.0])
    step = SweepSpec(
        name="s", problem="p.yaml", vary={"n": {"start": 8, "stop": 20, "step": 4, "integer": True}}
    )
    assert [v["n"] for v in point_values(step)] == [8, 12, 16, 20]
    lhs = SweepSpec(
        name="l",
        problem="p.yaml",
        vary={"t": {"start": 5, "stop": 60}, "c": {"start": 2, "stop": 3}},
        sample="latin_hypercube",
        samples=7,
        seed=3,
    )
    v1, v2 = point_values(lhs), point_values(lhs)
    assert v1 == v2  # seeded
    for f, lo, hi in (("t", 5, 60), ("c", 2, 3)):
        u = (np.array([v[f] for v in v1]) - lo) / (hi - lo)
        # a Latin hypercube: exactly one sample in each of the 7 strata of every field
        assert sorted(np.floor(u * 7).astype(int)) == list(range(7))
    rnd = SweepSpec(name="r", problem="p.yaml", vary={"m": [1, 2]}, sample="random", samples=20)
    assert {v["m"] for v in point_values(rnd)} == {1, 2}


def test_point_fields_and_keys() -> None:
    base = _small_base()
    pts = points_from_overrides(
        base,
        [
            {"robot.motor.gear_ratio": 250.0, "leg_on_air.swing.0.target": [-0.19, 0.6]},
            {"robot.motor.gear_ratio": 300.0},  # the shipped value: the same problem as the base
        ],
    )
    p0 = pts[0].problem
    assert p0.robot == {"motor": {"gear_ratio": 250.0}}  # the smallest robot override
    assert p0.leg_on_air.swing[0].target == (-0.19, 0.6)
    assert p0.leg_on_air.swing[1] == base.leg_on_air.swing[1]
    assert pts[1].key == problem_key(base)  # the key is the resolved problem, not the name
    assert pts[0].key != pts[1].key
    with pytest.raises(InputError, match="point 0"):
        points_from_overrides(base, [{"leg_on_air.swing.5.target": [0, 0]}])


# ------------------------------------------------------------------------------ on a cluster
def test_sweep_matches_one_by_one(client, tmp_path: Path) -> None:  # noqa: ANN001
    from kamambare_ocp.sweep import run_sweep

    base = _small_base()
    overrides = [{"robot.motor.gear_ratio": r} for r in RATIOS]
    cold = run_sweep(base, overrides, client, name="cold", out=tmp_path / "cold", warm_start=False)
    assert len(cold) == 4 and cold.fields == ("robot.motor.gear_ratio",)
    for row, ov in zip(cold.rows, overrides, strict=True):
        single = solve_problem(
            base.with_overrides(robot={"motor": {"gear_ratio": ov["robot.motor.gear_ratio"]}})
        )
        s = single.summary
        assert row["robot.motor.gear_ratio"] == ov["robot.motor.gear_ratio"]
        assert row["status"] == s["status"] and row["success"]
        assert row["iterations"] == s["iterations"]
        assert row["objective_J"] == pytest.approx(s["objective"], rel=1e-9)
        for k, v in s["energies_J"].items():
            assert row[f"energy_{k}_J"] == pytest.approx(v, rel=1e-7, abs=1e-12)
        # the point's directory is a full result; the table's peaks are its trajectory's
        res = StageResult.load(tmp_path / "cold" / "points" / row["point"])
        cur = max(np.abs(res.columns[c]).max() for c in res.columns if c.endswith("_current"))
        assert row["peak_current_A"] == pytest.approx(cur, rel=1e-12)
        assert res.summary["sweep_point"]["key"] == row["key"]
        # the acceptance of a single solve: verify's checks on the files, at its defaults
        drift = res.summary["verification"]["max_joint_drift"]
        assert row["verify_max_joint_drift"] == drift
        reasons = failures(verify_result(tmp_path / "cold" / "points" / row["point"]), Tolerances())
        assert res.summary["acceptance"]["reasons"] == reasons
        assert row["accepted"] is (not reasons)
        assert row["point"].endswith(".unverified") is bool(reasons)
    back = SweepTable.read_csv(tmp_path / "cold" / "sweep.csv")
    assert back.fields == cold.fields and back.columns == cold.columns
    np.testing.assert_allclose(back.column("objective_J"), cold.column("objective_J"), rtol=1e-15)
    import pyarrow.parquet as pq

    pq_rows = pq.read_table(tmp_path / "cold" / "sweep.parquet").to_pylist()
    assert [r["objective_J"] for r in pq_rows] == list(cold.column("objective_J"))
    assert [r["point"] for r in pq_rows] == [r["point"] for r in cold.rows]
    for fig in ("energy_terms.png", "motor_use.png"):
        assert (tmp_path / "cold" / fig).stat().st_size > 10_000
    # the notebook's helpers read the table back
    from kamambare_ocp import notebook as nb

    messages: list[str] = []
    tables = nb.load_sweeps(["cold", "missing"], tmp_path, log=messages.append)
    assert list(tables) == ["cold"] and messages[0].startswith("skipped sweep missing")
    assert len(nb.sweep_text(tables["cold"]).splitlines()) == 2 + 4
    assert set(nb.sweep_figures(tables["cold"])) == {"energy_terms", "motor_use"}


def _complete_dirs(points: Path) -> dict[str, tuple[int, int]]:
    return {
        d.name: ((d / "summary.json").stat().st_ino, (d / "summary.json").stat().st_mtime_ns)
        for d in points.iterdir()
        if not d.name.startswith(".")
    }


def test_resume_after_kill(client, tmp_path: Path, capsys) -> None:  # noqa: ANN001
    sweep = _sweep_file(tmp_path, RATIOS, name="killed", warm_start=True)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "kamambare_ocp.cli", "sweep", str(sweep), "--out", str(out)]
    addr = client.scheduler.address
    proc = subprocess.Popen(
        [*cmd, "--scheduler", addr, *LOOSE, "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    points = out / "killed" / "points"
    t0 = time.monotonic()
    while time.monotonic() - t0 < 120 and proc.poll() is None:
        if points.is_dir() and _complete_dirs(points):
            proc.send_signal(signal.SIGINT)
            break
        time.sleep(0.02)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted" in err
    before = _complete_dirs(points)
    assert 1 <= len(before) < 4
    assert not (out / "killed" / "sweep.csv").exists()  # no table of a partial sweep
    # without --resume an earlier run is never overwritten
    assert main(["sweep", str(sweep), "--out", str(out), "--quiet"]) == EXIT_BAD_INPUT
    assert "--resume" in capsys.readouterr().err
    resume = ["sweep", str(sweep), "--out", str(out), "--resume", "--scheduler", addr, "--quiet"]
    resume += LOOSE
    assert main(resume) == EXIT_OK
    after = _complete_dirs(points)
    # nothing left by the killed writer: no .tmp-/.old- directories (a point's .lock file stays)
    leftovers = [d for d in points.iterdir() if d.name.startswith(".") and d.suffix != ".lock"]
    assert len(after) == 4 and not leftovers
    for name, stamp in before.items():
        assert after[name] == stamp  # the finished points were not written again
    table = SweepTable.read_csv(out / "killed" / "sweep.csv")
    assert sorted(r["source"] for r in table.rows) == sorted(
        ["resumed"] * len(before) + ["solved"] * (4 - len(before))
    )
    assert all(r["success"] for r in table.rows)
    assert [r["robot.motor.gear_ratio"] for r in table.rows] == RATIOS
    # warm starts: every point solved after the first ones is seeded from a neighbouring ratio
    index = {r["point"]: r["index"] for r in table.rows}
    seeded = [r for r in table.rows if r["warm_start_from"]]
    assert len(seeded) >= 2
    for r in seeded:
        assert abs(index[r["warm_start_from"]] - r["index"]) == 1
    # a second resume computes nothing
    assert main(resume) == EXIT_OK
    assert "(0 solved, 4 resumed)" in capsys.readouterr().out
    assert _complete_dirs(points) == after
    # a point added in front: one solve; the others keep their files under their new index
    _sweep_file(tmp_path, [250.0, *RATIOS], name="killed", warm_start=True)
    assert main(resume) == EXIT_OK
    assert "(1 solved, 4 resumed)" in capsys.readouterr().out
    moved = _complete_dirs(points)
    assert len(moved) == 5
    for name, stamp in after.items():
        index, key = name.split("_")
        assert moved[f"{int(index) + 1:03d}_{key}"] == stamp  # renamed, not rewritten


def _dask_command(tool: str) -> list[str]:
    exe = Path(sys.executable).with_name("dask")
    if exe.exists():
        return [str(exe), tool]
    return [sys.executable, "-m", f"distributed.cli.dask_{tool}"]


def test_sweep_through_a_scheduler_process(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    sched_file = tmp_path / "scheduler.json"
    scheduler = subprocess.Popen(
        [
            *_dask_command("scheduler"),
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--no-dashboard",
            "--dashboard-address",
            "127.0.0.1:0",
            "--scheduler-file",
            str(sched_file),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    # the worker starts with the scheduler (it finds it through the scheduler file)
    worker = subprocess.Popen(
        [
            *_dask_command("worker"),
            "--scheduler-file",
            str(sched_file),
            "--nthreads",
            "1",
            "--nworkers",
            "1",
            "--host",
            "127.0.0.1",
            "--no-dashboard",
            "--dashboard-address",
            "127.0.0.1:0",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        address, t0 = "", time.monotonic()
        while not address and time.monotonic() - t0 < 60:
            try:
                address = json.loads(sched_file.read_text())["address"]
            except (OSError, ValueError, KeyError):
                time.sleep(0.1)
        assert address.startswith("tcp://127.0.0.1:")
        # two points, the second stopped by its iteration limit: a failed row, not a lost sweep
        sweep = tmp_path / "remote.yaml"
        sweep.write_text(
            yaml.safe_dump(
                {
                    "name": "remote",
                    "problem": str(LEG),
                    "overrides": {"horizon.nodes": 8},
                    "vary": {"solver.max_iter": [1000, 3]},
                }
            )
        )
        out = tmp_path / "out"
        code = main(["sweep", str(sweep), "--out", str(out), "--scheduler", address, "--quiet"])
        captured = capsys.readouterr()
        assert code == EXIT_SOLVER_FAILED
        assert "on 1 worker(s)" in captured.out
        assert "Maximum_Iterations_Exceeded" in captured.err
        table = SweepTable.read_csv(out / "remote" / "sweep.csv")
        assert [r["success"] for r in table.rows] == [True, False]
        assert table.rows[1]["status"] == "Maximum_Iterations_Exceeded"
        assert table.rows[1]["iterations"] >= 3  # 3 per solver round
        assert table.rows[1]["point"].endswith(".failed")
        assert all(r["point"] in os.listdir(out / "remote" / "points") for r in table.rows)
    finally:
        for proc in (worker, scheduler):
            proc.terminate()
        for proc in (worker, scheduler):
            proc.wait(timeout=30)


def test_multistart_on_workers_matches_serial(client) -> None:  # noqa: ANN001
    from kamambare_ocp.sweep import multistart_on_cluster

    problem = _small_base().with_overrides(multistart={"runs": 1, "seed": 1})
    serial = solve_problem(problem).summary["multistart"]
    best, report = multistart_on_cluster(problem, client)
    assert report["runs"] == serial["runs"] == 2
    np.testing.assert_allclose(
        [o for o in report["objectives_J"] if o is not None],
        [o for o in serial["objectives_J"] if o is not None],
        rtol=1e-6,
    )
    assert best.objective == pytest.approx(report["best_J"], rel=1e-12)
    assert report["spread_J"] == pytest.approx(report["worst_J"] - report["best_J"])
    assert best.summary["multistart"] == report
    assert best.summary["problem"]["multistart"]["runs"] == 1


def test_pareto_front() -> None:
    from kamambare_ocp.sweep_plots import pareto_front

    t = np.array([10.0, 5.0, 20.0, 15.0, 30.0])
    e = np.array([2.0, 3.0, 1.0, 2.5, np.nan])
    # 5 s (3 J), 10 s (2 J), 20 s (1 J) are non-dominated; 15 s (2.5 J) is beaten by 10 s
    assert list(pareto_front(t, e)) == [1, 0, 2]


def test_next_point_grows_from_solved_neighbours() -> None:
    from kamambare_ocp.sweep import next_point

    x = np.linspace(0, 1, 5)[:, None]
    assert next_point([0, 1, 2, 3, 4], x, [], []) == (0, None)  # nothing solved: the first
    assert next_point([1, 2, 3, 4], x, [], [0]) == (4, None)  # the farthest from point 0
    assert next_point([1, 2, 3], x, [0, 4], []) == (1, 0)  # nearest to a solved point
    assert next_point([2, 3], x, [0, 4], [1]) == (3, 4)  # 2 waits for its running neighbour
    assert next_point([2, 3, 4], x, [0], [1]) == (4, None)  # no seed nearer than a running one


def test_point_write_replaces_in_one_step_and_cleans_leftovers(tmp_path: Path) -> None:
    """A point directory is replaced whole, under its lock; what a killed writer left
    (``.tmp-<point>~*``) is removed, and a write while another process holds the point's lock
    is refused instead of interleaving."""
    from kamambare_ocp import atomic
    from kamambare_ocp.errors import InputError
    from kamambare_ocp.sweep import PointOutcome, _write_point

    points = tmp_path / "points"
    points.mkdir()
    (points / ".tmp-p1~dead").mkdir()  # an interrupted writer's temporary directory

    def outcome(text: str) -> PointOutcome:
        files = {"summary.json": text.encode(), "sub/a.csv": b"1"}
        return PointOutcome(0, "k", "ok", True, None, "p1", files)

    _write_point(points, outcome("old"))
    final = _write_point(points, outcome("new"))
    assert final == points / "p1" and (final / "summary.json").read_text() == "new"
    assert (final / "sub" / "a.csv").read_bytes() == b"1"
    assert not [p for p in points.iterdir() if p.name.startswith((".tmp", ".old"))]
    script = (
        "import sys, time, pathlib\n"
        "from kamambare_ocp import atomic\n"
        "with atomic.name_lock(pathlib.Path(sys.argv[1]), 'p1'):\n"
        "    print('held', flush=True); time.sleep(30)\n"
    )
    holder = subprocess.Popen(
        [sys.executable, "-c", script, str(points)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        with pytest.raises(InputError, match="another kamambare-ocp process"):
            _write_point(points, outcome("third"))
    finally:
        holder.kill()
        holder.wait()
    assert (points / "p1" / "summary.json").read_text() == "new"
    assert atomic.inside(points, "p1") == points / "p1"


def test_table_reports_every_mesh_round() -> None:
    """With mesh refinement the table has the final mesh, the rounds, whether the estimate
    reached the tolerance and the iterations and seconds of all rounds (``iterations`` and
    ``solve_time_s`` stay the kept round's); without it, none of those columns."""
    from kamambare_ocp.sweep_table import summary_row

    rounds = [{"iterations": 31, "solve_time_s": 0.8}, {"iterations": 52, "solve_time_s": 0.7}]
    refinement = {
        "converged": False,
        "error": 3e-4,
        "tolerance": 1e-4,
        "iterations": 83,
        "solve_time_s": 1.5,
        "rounds": rounds,
        "final_mesh": [0.0, 0.25, 1.0],
    }
    summary = {"status": "Solve_Succeeded", "success": True, "iterations": 52, "solve_time_s": 0.7}
    row = summary_row({**summary, "mesh_refinement": refinement})
    assert row["iterations"] == 52 and row["solve_time_s"] == 0.7
    assert row["iterations_all_rounds"] == 83 and row["solve_time_all_rounds_s"] == 1.5
    assert row["mesh_intervals"] == 2 and row["mesh_rounds"] == 2
    assert row["mesh_converged"] is False
    assert row["mesh_error_estimate"] == 3e-4 and row["mesh_tolerance"] == 1e-4
    plain = summary_row({**summary, "mesh_refinement": None})
    assert not any(k.startswith("mesh_") or k.endswith("_all_rounds") for k in plain)


def test_table_says_how_a_point_was_verified() -> None:
    """``verified_by`` and, for a point accepted on its closed-loop execution, its tracking and
    landing errors."""
    from kamambare_ocp.sweep_table import summary_row

    cl = {"max_tracking_error_rad": 5.9e-4, "landing_error_m": 2.5e-6, "failures": []}
    summary = {
        "status": "Solve_Succeeded",
        "success": True,
        "acceptance": {"accepted": True, "reasons": [], "verified_by": "closed loop (x)"},
        "verification": {"landing_error": 0.73, "closed_loop": cl},
    }
    row = summary_row(summary)
    assert row["accepted"] is True and row["verified_by"] == "closed loop (x)"
    assert row["closed_loop_tracking_error_rad"] == 5.9e-4
    assert row["closed_loop_landing_error_m"] == 2.5e-6
    summary["acceptance"]["verified_by"] = "open loop"
    del summary["verification"]["closed_loop"]
    row = summary_row(summary)
    assert row["verified_by"] == "open loop" and "closed_loop_landing_error_m" not in row


def test_low_ratio_swing_verified_in_closed_loop(tmp_path: Path, capsys) -> None:
    """The gear-ratio sweep's ratio-100 swing (``tests/data/unstable_swing_ratio_100``: a point
    of ``kamambare-ocp sweep problems/sweep_gear_ratio.yaml``, summary and CSV as written): its
    open-loop replay ends far off (the flow amplifies its one-step errors over 10 times), its
    closed-loop execution lands within 1 mm, so verify passes it in closed loop and says so;
    ``save_result`` accepts it the same way (``solve``'s acceptance), and not at a joint
    tolerance its closed-loop tracking does not meet."""
    from kamambare_ocp.closed_loop_verification import CLOSED_LOOP
    from kamambare_ocp.results import save_result

    point = ROOT / "tests" / "data" / "unstable_swing_ratio_100"
    saved = json.loads((point / "summary.json").read_text())
    assert saved["acceptance"]["accepted"] and saved["acceptance"]["verified_by"] == CLOSED_LOOP
    assert main(["verify", str(point)]) == 0
    out, err = capsys.readouterr()
    report = json.loads(out)
    assert report["verified_by"] == CLOSED_LOOP and report["open_loop_failures"]
    assert report["resimulation"]["landing_error"] > 0.1  # m: the open-loop replay falls
    assert report["open_loop_amplification"] >= 10
    assert report["one_step_defects"]["max_defect_tip"] <= 1e-3
    assert report["closed_loop"]["landing_error_m"] <= 1e-3
    assert "open-loop unstable, verified in closed loop" in err
    res = StageResult.load(point)
    res.summary.pop("acceptance")
    good = save_result(res, tmp_path, tolerance=Tolerances())
    assert good.name == saved["name"]
    assert StageResult.load(good).summary["acceptance"]["verified_by"] == CLOSED_LOOP
    # its one-step joint defects (0.16 mrad) pass 0.3 mrad, its closed-loop tracking does not
    strict = Tolerances(joint_rad=3e-4)
    bad = save_result(StageResult.load(point), tmp_path / "strict", tolerance=strict)
    assert bad.name == saved["name"] + ".unverified"
    reasons = StageResult.load(bad).summary["acceptance"]["reasons"]
    assert any(r.startswith("closed-loop tracking error") for r in reasons)

"""Saving on worker processes (:func:`kamambare_ocp.results.begin_save` with ``workers``).

The verification and the figures of a result run on spawned workers while the caller solves
the next problem; the directory that is swapped into place must be the one saving in place
writes, a cycle must keep exactly the stages up to the first one that failed, and a save that
is dropped (an interrupt) must leave nothing behind.
"""

from __future__ import annotations

import copy
import hashlib
import json
import re
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from acceptance import LOOSE as LOOSE_ARGS
from acceptance import start_cli

from kamambare_ocp.cycle import _finish_stages
from kamambare_ocp.plots import render_result
from kamambare_ocp.results import (
    StageResult,
    begin_save,
    save_result,
    solve_problem,
    verify_result,
)
from kamambare_ocp.spec import load_problem
from kamambare_ocp.verification import Tolerances, failures
from kamambare_ocp.workers import ByName, Workers

ROOT = Path(__file__).resolve().parents[1]
LOOSE = Tolerances(position_m=10.0, joint_rad=10.0, surface_m=10.0)
#: an Ipopt iteration line: "  12  4.0688e+00 1.23e-03 ..."
ITER = re.compile(r"^\s*\d+r?\s+[-+]?\d\.\d+e[-+]\d+\s")


@pytest.fixture(scope="module")
def swing() -> StageResult:
    problem = load_problem(ROOT / "problems" / "leg_on_air.yaml")
    problem = problem.with_overrides(horizon={"nodes": 8}, solver={"print_level": 0})
    return solve_problem(problem, verify=False)


@pytest.fixture(scope="module")
def workers() -> Workers:
    with Workers(2, preload=("kamambare_ocp.results", "kamambare_ocp.plots")) as w:
        yield w


def _files(d: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(d.iterdir())}


def test_saving_on_workers_writes_what_saving_in_place_writes(
    swing: StageResult, workers: Workers, tmp_path: Path
) -> None:
    here = save_result(
        copy.deepcopy(swing), tmp_path / "here", render=render_result, tolerance=LOOSE
    )
    result = copy.deepcopy(swing)
    in_parts = ByName("kamambare_ocp.plots", "render_result", parts=3)  # as the CLI draws
    pending = begin_save(
        result, tmp_path / "there", render=in_parts, tolerance=LOOSE, workers=workers
    )
    assert pending.verifying is not None and pending.drawing is not None
    assert len(pending.drawing) == 3
    there = pending.finish()
    assert there.name == here.name == swing.summary["name"]
    a, b = _files(here), _files(there)
    assert sorted(a) == sorted(b) and "currents.png" in a and "singularities.png" in a
    assert a["trajectory.csv"] == b["trajectory.csv"]
    figures = [k for k in a if k.endswith((".png", ".csv"))]
    assert [a[k] for k in figures] == [b[k] for k in figures]  # drawn in 3 parts, byte for byte
    sa = json.loads((here / "summary.json").read_text())
    sb = json.loads((there / "summary.json").read_text())
    assert sa["acceptance"] == sb["acceptance"] and sa["acceptance"]["accepted"]
    assert sa["verification"] == sb["verification"]
    assert result.summary["acceptance"] == sb["acceptance"]  # the caller sees the verdict
    assert not [p for p in (tmp_path / "there").iterdir() if p.name.startswith(".tmp-")]


def test_a_verdict_from_a_worker_decides_the_directory(
    swing: StageResult, workers: Workers, tmp_path: Path
) -> None:
    """A result that fails the verification on a worker goes to ``<name>.unverified``."""
    strict = Tolerances(position_m=1e-12, joint_rad=1e-12, surface_m=1e-12)
    pending = begin_save(copy.deepcopy(swing), tmp_path, tolerance=strict, workers=workers)
    where = pending.finish()
    assert where.name == swing.summary["name"] + ".unverified"
    assert not (tmp_path / swing.summary["name"]).exists()


def test_a_dropped_save_leaves_the_previous_result(
    swing: StageResult, workers: Workers, tmp_path: Path
) -> None:
    old = save_result(copy.deepcopy(swing), tmp_path, tolerance=LOOSE)
    before = _files(old)
    pending = begin_save(
        copy.deepcopy(swing),
        tmp_path,
        force=True,
        render=render_result,
        tolerance=LOOSE,
        workers=workers,
    )
    pending.discard()  # what an interrupt does: the jobs end, their directory goes
    assert _files(old) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([old.name, f".{old.name}.lock"])


class _Stub:
    """A pending save that lands in ``name``; records whether it was finished."""

    def __init__(self, name: str) -> None:
        self.result = StageResult({"energies_J": {"copper": 1.0}}, {})
        self.name, self.finished = name, False

    def finish(self) -> Path:
        self.finished = True
        return Path("/out") / self.name


def test_a_cycle_keeps_the_stages_up_to_the_first_unverified(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Stages solved on after a stage that failed its verification are dropped unsaved."""
    monkeypatch.setattr("kamambare_ocp.cycle._stage_entry", lambda pr, s, w: {"dir": w.name})
    problems = [type("P", (), {"name": n})() for n in ("pushing_stage", "leg_on_air", "pushing_2")]
    stubs = [_Stub("pushing_stage"), _Stub("leg_on_air.unverified"), _Stub("pushing_2")]
    stages, energies, ok = _finish_stages(problems, stubs)
    assert not ok and [s["dir"] for s in stages] == ["pushing_stage", "leg_on_air.unverified"]
    assert [s.finished for s in stubs] == [True, True, False] and energies["copper"] == 2.0
    stubs = [_Stub("pushing_stage"), _Stub("leg_on_air")]
    assert _finish_stages(problems[:2], stubs)[2] is True


def test_an_interrupt_during_the_next_solve_keeps_the_solved_one(tmp_path: Path) -> None:
    """``solve A B``: SIGINT while B iterates exits 130 and keeps A, which had been solved (its
    verification and figures on the workers), as saving it before B began would have; nothing
    of B and no temporary directory is left."""
    two = tmp_path / "leg_two.yaml"
    text = (ROOT / "problems" / "leg_on_air.yaml").read_text()
    two.write_text(re.sub(r"(?m)^name: .*$", "name: leg_two", text))
    out = tmp_path / "out"
    leg = str(ROOT / "problems" / "leg_on_air.yaml")
    argv = ["solve", leg, str(two), "--nodes", "30", "--out", str(out), *LOOSE_ARGS]
    proc, timer = start_cli(argv)  # killed after 120 s: a hung child fails the test only
    solves, seen = 0, 0
    assert proc.stdout is not None
    for line in proc.stdout:
        solves += line.startswith("[kamambare-ocp] built ")  # logged as each solve begins
        if solves == 2 and ITER.match(line):
            seen += 1
            if seen == 5:
                proc.send_signal(signal.SIGINT)
                break
    output = proc.communicate()[0]
    timer.cancel()
    assert seen == 5, "the second solve never iterated"
    assert proc.returncode == 130, output
    assert "Traceback" not in output
    assert output.strip().splitlines()[-1].startswith("kamambare-ocp: error: interrupted")
    assert f"written        {out / 'leg_on_air'}" in output
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == ["leg_on_air"]
    assert not [p for p in out.iterdir() if p.name.startswith((".tmp-", ".old-"))]
    assert "currents.png" in _files(out / "leg_on_air")
    assert failures(verify_result(out / "leg_on_air", LOOSE), LOOSE) == []


def test_workers_are_forked_only_from_a_single_threaded_process() -> None:
    """A fork copies the calling thread alone: with another Python thread running (a
    notebook's Dask client, say) the workers are spawned instead; a fresh single-threaded
    process (the CLI's) forks them on Linux."""
    from kamambare_ocp.workers import can_fork

    stop = threading.Event()
    other = threading.Thread(target=stop.wait, daemon=True)
    other.start()
    try:
        assert not can_fork()
    finally:
        stop.set()
        other.join()
    code = "from kamambare_ocp.workers import can_fork; print(can_fork())"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == str(sys.platform.startswith("linux"))

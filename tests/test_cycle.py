"""The trot cycle: stages must join up before anything is solved; the later stages solve on
workers while the first solves, with what solving them in turn gives, and a failed stage or
an interrupt keeps exactly the stages finished before it."""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path

import pytest
import yaml
from acceptance import LOOSE as LOOSE_ARGS
from acceptance import start_cli

from kamambare_ocp.cli import main
from kamambare_ocp.cycle import check_join, load_cycle, run_cycle
from kamambare_ocp.errors import EXIT_BAD_INPUT, InputError
from kamambare_ocp.spec import load_problem
from kamambare_ocp.verification import Tolerances

ROOT = Path(__file__).resolve().parents[1] / "problems"


def test_shipped_cycle_joins_up() -> None:
    spec, problems = load_cycle(ROOT / "trot_cycle.yaml")
    assert [p.stage for p in problems] == ["pushing_stage", "leg_on_air"]


@pytest.mark.parametrize(
    ("change", "reason"),
    [
        ({"leg_on_air": {"platform": {"position": [0.4, 0.39, 0.231]}}}, "holds the platform"),
        ({"leg_on_air": {"platform": {"yaw_deg": 30.0}}}, "yaw"),
        ({"leg_on_air": {"clinging": {3: [0.7, 0.5]}}}, "leg 3 clings"),
    ],
)
def test_join_mismatch_is_refused(change: dict, reason: str) -> None:
    push = load_problem(ROOT / "pushing_stage.yaml")
    leg = load_problem(ROOT / "leg_on_air.yaml").with_overrides(**change)
    with pytest.raises(InputError, match=reason) as exc:
        check_join(push, leg, "stages.1")
    assert exc.value.field == "stages.1"


def test_cycle_file_errors(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    p = tmp_path / "c.yaml"
    p.write_text(yaml.safe_dump({"name": "c", "stages": ["nope.yaml"], "speed": 2}))
    assert main(["cycle", str(p), "--quiet"]) == EXIT_BAD_INPUT
    assert "speed: unknown key" in capsys.readouterr().err
    p.write_text(yaml.safe_dump({"name": "c", "stages": ["nope.yaml"]}))
    assert main(["cycle", str(p), "--quiet"]) == EXIT_BAD_INPUT
    assert "cannot read file" in capsys.readouterr().err


def test_riding_legs_start_their_swing_from_the_locked_pose() -> None:
    """The cycle is continuous in every joint angle: the legs that rode locked through the push
    start the swing from exactly that pose (the pushing stage's derived ``locked`` angles)."""
    from kamambare_ocp.stages.pushing_setup import setup_pushing

    _, (push, swing) = load_cycle(ROOT / "trot_cycle.yaml")
    locked = setup_pushing(push).locked
    assert push.pushing_stage is not None and swing.leg_on_air is not None
    for sw in swing.leg_on_air.swing:
        assert sw.start_angles == tuple(locked[sw.leg])
    # the stand-alone swing file is unchanged: it starts on its footholds
    alone = load_problem(ROOT / "leg_on_air.yaml")
    assert alone.leg_on_air is not None
    assert all(sw.start_angles is None for sw in alone.leg_on_air.swing)


def test_a_swing_that_starts_elsewhere_than_the_locked_pose_is_refused() -> None:
    from kamambare_ocp.cycle import join_riding_legs

    push = load_problem(ROOT / "pushing_stage.yaml")
    leg = load_problem(ROOT / "leg_on_air.yaml")
    assert leg.leg_on_air is not None
    swing = [sw.model_dump(mode="python") for sw in leg.leg_on_air.swing]
    swing[1]["start_angles"] = (0.4, 0.6, -0.6, 0.0)
    bad = leg.with_overrides(leg_on_air={"swing": swing})
    with pytest.raises(InputError, match="leg 4 rides locked") as exc:
        join_riding_legs(push, bad, "stages.2")
    assert exc.value.field == "stages.2: leg_on_air.swing.2.start_angles"
    tilted = leg.with_overrides(leg_on_air={"gripper_angle_deg": 10.0})
    with pytest.raises(InputError, match="theta4 is held"):
        join_riding_legs(push, tilted, "stages.2")


# ------------------------------------------------------------------ the stages solved at once
LOOSE_TOL = Tolerances(position_m=10.0, joint_rad=10.0, surface_m=10.0)  # the failed push only
#: the cycle at 4 equal intervals per stage, no solver output
SMALL = {"horizon": {"nodes": 4}, "transcription": {"mesh": None}, "solver": {"print_level": 0}}


def _stage_files(root: Path) -> dict[str, dict]:
    """What each stage directory under ``root`` holds that the solve decides."""
    out = {}
    for d in sorted(p for p in root.iterdir() if p.is_dir()):
        s = json.loads((d / "summary.json").read_text())
        out[d.name] = {k: s.get(k) for k in ("status", "iterations", "objective", "acceptance")}
        out[d.name]["csv"] = (d / "trajectory.csv").read_bytes()
    return out


def test_stages_solved_at_once_equal_one_after_the_other(tmp_path: Path) -> None:
    """The swing solved on a worker while the push solves here gives what solving them one
    after the other gives: the same iterations, objectives, CSV bytes and cycle summary; no
    temporary directory is left.  (Unverified: the push's re-simulation, uncompiled as in the
    suite, takes longer than both solves; the verification on workers is
    tests/test_pipelined_save.py's.)"""
    out = {}
    for parallel in (False, True):
        root = tmp_path / str(parallel)
        summ = run_cycle(ROOT / "trot_cycle.yaml", root, overrides=SMALL, parallel=parallel)
        assert summ["success"]
        assert [s["name"] for s in summ["stages"]] == ["pushing_stage", "leg_on_air"]
        cyc = root / "trot_cycle"
        assert sorted(p.name for p in cyc.iterdir() if not p.name.startswith(".")) == [
            "cycle_summary.json",
            "leg_on_air",
            "pushing_stage",
        ]
        assert not [p for p in cyc.iterdir() if p.name.startswith((".tmp-", ".old-"))]
        for s in summ["stages"]:
            assert Path(s.pop("directory")).parent == cyc
        out[parallel] = (summ, _stage_files(cyc))
    assert out[True] == out[False]


def test_a_failed_first_stage_drops_the_stage_solved_alongside(tmp_path: Path) -> None:
    """The push cannot converge in 2 iterations: it goes to ``pushing_stage.failed``, the
    cycle ends there, and the swing, solved (or stopped) on a worker meanwhile, is not
    written."""
    ov = {**SMALL, "solver": {"print_level": 0, "max_iter": 2}}
    summ = run_cycle(ROOT / "trot_cycle.yaml", tmp_path, overrides=ov, tolerance=LOOSE_TOL)
    cyc = tmp_path / "trot_cycle"
    assert not summ["success"] and [s["name"] for s in summ["stages"]] == ["pushing_stage"]
    assert (cyc / "pushing_stage.failed").is_dir()
    assert sorted(p.name for p in cyc.iterdir() if not p.name.startswith(".")) == [
        "cycle_summary.json",
        "pushing_stage.failed",
    ]


def test_an_interrupt_while_a_later_stage_solves_keeps_the_first(tmp_path: Path) -> None:
    """SIGINT after the first stage (a small swing) was solved, while the second (the paper's
    push at N = 100, uncompiled: a minute or more) still solves on a worker: exit 130 at once
    (the worker's solve is stopped), the swing is kept as a verified result (its verification
    and figures end on the workers), nothing of the push and no cycle summary is written, and
    no temporary directory is left."""
    swing = yaml.safe_load((ROOT / "leg_on_air.yaml").read_text())
    swing["horizon"]["nodes"] = 8
    (tmp_path / "swing.yaml").write_text(yaml.safe_dump(swing))
    push = yaml.safe_load((ROOT / "pushing_stage.yaml").read_text())
    push["name"], push["horizon"]["nodes"], push["transcription"]["mesh"] = "push", 100, None
    (tmp_path / "push.yaml").write_text(yaml.safe_dump(push))
    stages = [str(tmp_path / "swing.yaml"), str(tmp_path / "push.yaml")]
    (tmp_path / "cycle.yaml").write_text(yaml.safe_dump({"name": "c", "stages": stages}))
    out = tmp_path / "out"
    argv = ["cycle", str(tmp_path / "cycle.yaml"), "--out", str(out), *LOOSE_ARGS]
    proc, timer = start_cli(argv)  # killed after 120 s: a hung child fails the test only
    assert proc.stdout is not None
    solved = False
    for line in proc.stdout:
        if line.startswith("[kamambare-ocp] waiting for push"):  # the swing is saving
            solved = True
            proc.send_signal(signal.SIGINT)
            break
    t0 = time.perf_counter()
    output = proc.communicate()[0]
    stopped = time.perf_counter() - t0
    timer.cancel()
    assert solved, output
    assert proc.returncode == 130, output
    assert "Traceback" not in output
    assert f"kept {out / 'c' / 'leg_on_air'}" in output
    root = out / "c"
    assert sorted(p.name for p in root.iterdir() if not p.name.startswith(".")) == ["leg_on_air"]
    assert not [p for p in root.iterdir() if p.name.startswith((".tmp-", ".old-"))]
    summary = json.loads((root / "leg_on_air" / "summary.json").read_text())
    assert summary["acceptance"]["accepted"] and (root / "leg_on_air" / "currents.png").is_file()
    assert stopped < 30, f"the push's worker went on for {stopped:.0f} s"


def test_an_input_error_comes_back_whole_from_a_worker() -> None:
    """A worker's error reaches the caller pickled: the field and the reason survive (else the
    pool would break on an error it cannot rebuild)."""
    import pickle

    from kamambare_ocp.errors import UnreachableError

    err = pickle.loads(pickle.dumps(UnreachableError("stages.2: leg_on_air.swing", "too far")))
    assert type(err) is UnreachableError and err.field == "stages.2: leg_on_air.swing"
    assert err.reason == "too far" and str(err) == "stages.2: leg_on_air.swing: too far"

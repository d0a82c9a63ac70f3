"""``verify`` checks what a result claims: drift and landing in metres, the surface, the poses
against the problem, the currents against the voltages, the energies against the CSV, and the
checksum binding summary and trajectory."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from kamambare_ocp.cli import main
from kamambare_ocp.errors import EXIT_BAD_INPUT, EXIT_OK, EXIT_VERIFY_FAILED, InputError
from kamambare_ocp.replay.swing import CONTACT_BAND, swing_tips, tip_report
from kamambare_ocp.results import StageResult, verify_result
from kamambare_ocp.robot import robot_from_dict
from kamambare_ocp.verification import (
    CHECKSUM_KEY,
    Tolerances,
    failures,
    file_checksum,
    verify_columns,
)

ROOT = Path(__file__).resolve().parents[1]
PUSH = ROOT / "results" / "pushing_stage"
SWING = ROOT / "results" / "leg_on_air"


def _copy(src: Path, tmp_path: Path) -> Path:
    dst = tmp_path / src.name
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("*.png"))
    return dst


def _scale_column(d: Path, name: str, factor: float) -> None:
    """Multiply one CSV column by ``factor`` in place (the summary is left alone)."""
    with open(d / "trajectory.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    j = rows[0].index(name)
    for r in rows[1:]:
        r[j] = repr(float(r[j]) * factor)
    with open(d / "trajectory.csv", "w", newline="") as fh:
        csv.writer(fh).writerows(rows)


def _restamp(d: Path) -> None:
    """Store the checksum of the (tampered) CSV, as a careful forger would."""
    s = json.loads((d / "summary.json").read_text())
    s[CHECKSUM_KEY] = file_checksum(d / "trajectory.csv")
    (d / "summary.json").write_text(json.dumps(s, indent=2) + "\n")


def _verify(argv: list[str], capsys) -> tuple[int, dict | None, str]:  # noqa: ANN001
    code = main(["verify", *argv])
    out = capsys.readouterr()
    return code, (json.loads(out.out) if out.out.strip() else None), out.err


def test_shipped_pushing_stage_verifies_in_metres(capsys) -> None:  # noqa: ANN001
    code, rep, err = _verify([str(PUSH)], capsys)
    assert code == EXIT_OK, err
    sim = rep["resimulation"]
    assert 0 < sim["landing_error"] < 1e-3  # platform at P(1), m (Euclidean)
    assert sim["max_platform_drift"] < 1e-3 and sim["min_point_height"] > 0
    assert rep["checksum"]["match"] and rep["passed"]


def test_voltage_tampered_by_10_percent_fails(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    """A 10 % change of one saved voltage, even with a matching checksum, is caught by the
    electrical equation (the swing's replay is fast; it fails the 1 mm tolerance anyway, so
    the test checks that the tamper adds its own failure)."""
    d = _copy(SWING, tmp_path)
    code, before, _ = _verify([str(d)], capsys)
    assert not any("electrical" in f for f in before["failures"])
    _scale_column(d, "leg2_theta2_voltage", 1.1)
    _restamp(d)
    code, rep, err = _verify([str(d)], capsys)
    assert code == EXIT_VERIFY_FAILED
    assert "electrical-equation residual" in err and len(err.strip().splitlines()) == 1
    assert rep["electrical"]["worst_motor"] == "leg2_theta2"
    assert rep["electrical"]["max_residual_v"] > 0.5  # 10 % of up to 11.3 V


def test_shipped_swing_passes_on_its_refined_mesh() -> None:
    """Replayed open loop, the shipped swing (refined mesh, transcription.mesh_tolerance) lands
    within verify's 1 mm of its footholds and stays out of the wall in flight (on the paper's
    uniform N = 100 grid it landed 16.9 mm off, 6.7 mm inside the wall)."""
    rep = verify_result(SWING)
    sim = rep["resimulation"]
    assert sim["landing_error"] < 1e-3 and sim["max_tip_drift"] < 1e-3
    assert sim["min_tip_height_in_flight"] >= -1e-5 and sim["contact_depth"] <= 1e-3
    assert rep["passed"], rep["failures"]
    assert rep["poses"]["end_tip_error_m"] < 1e-6  # the saved motion itself lands


@pytest.mark.parametrize("src", [SWING, PUSH], ids=["swing", "pushing"])
def test_shifted_angles_fail(src: Path) -> None:
    res = StageResult.load(src)
    base = verify_columns(res.summary, res.columns, simulate=False)
    assert base["passed"], base["failures"]
    cols = dict(res.columns)
    for k in cols:
        if "theta" in k and k.split("theta")[1].isdigit():
            cols[k] = cols[k] + 0.2
    rep = verify_columns(res.summary, cols, simulate=False)
    text = " | ".join(rep["failures"])
    assert not rep["passed"]
    assert ("start tip error" in text) or ("start platform error" in text), text


def test_halved_energies_fail() -> None:
    res = StageResult.load(SWING)
    s = json.loads(json.dumps(res.summary))
    s["energies_J"] = {k: 0.5 * v for k, v in s["energies_J"].items()}
    rep = verify_columns(s, res.columns, simulate=False)
    text = " | ".join(rep["failures"])
    assert "copper energy" in text and "electrical energy" in text
    # the discretisation uncertainty is reported: ~0.1 % for the refined swing (1 % at N = 100)
    assert 1e-4 < rep["energies"]["copper"]["discretisation_uncertainty"] < 0.05


def test_losses_are_checked_under_the_recorded_law() -> None:
    """A summary that records its ``energy_law`` has its gear-mesh and friction losses
    recomputed from the CSV: the shipped pushing stage (set-valued sign, exact |i|) to
    round-off; its gear loss booked with the smoothed |i| and sign (0.16 % low, as the
    summaries before the law was recorded) fails; a summary without the law is checked on
    copper and electrical energy only; a law that is not one is bad input."""
    res = StageResult.load(PUSH)
    law = res.summary["energy_law"]
    assert (law["friction_sign"], law["current_abs"]) == ("set-valued", "|i|")
    rep = verify_columns(res.summary, res.columns, simulate=False)
    assert rep["passed"], rep["failures"]
    for term in ("gear_loss", "friction"):
        assert rep["energies"][term]["relative_difference"] < 1e-12, term
    s = json.loads(json.dumps(res.summary))
    s["energies_J"]["gear_loss"] = 13.257858015  # the smoothed law's booking of this motion
    rep = verify_columns(s, res.columns, simulate=False)
    assert any("gear_loss energy" in f for f in rep["failures"]), rep["failures"]
    del s["energy_law"]
    rep = verify_columns(s, res.columns, simulate=False)
    assert rep["passed"] and set(rep["energies"]) == {"copper", "electrical", "objective"}
    s["energy_law"] = {"friction_sign": "set-valued"}
    with pytest.raises(InputError, match="energy_law"):
        verify_columns(s, res.columns, simulate=False)


def test_checksum_binds_summary_and_trajectory(tmp_path: Path) -> None:
    d = _copy(SWING, tmp_path)
    res = StageResult.load(d)
    good = verify_columns(
        res.summary, res.columns, simulate=False, checksum=file_checksum(d / "trajectory.csv")
    )
    assert good["checksum"]["match"]
    _scale_column(d, "leg2_theta1_torque", 1.0 + 1e-12)  # a change no other check sees
    res = StageResult.load(d)
    rep = verify_columns(
        res.summary, res.columns, simulate=False, checksum=file_checksum(d / "trajectory.csv")
    )
    assert not rep["checksum"]["match"]
    assert any("not the trajectory" in f for f in rep["failures"])
    s = dict(res.summary)
    s.pop(CHECKSUM_KEY)
    rep = verify_columns(
        s, res.columns, simulate=False, checksum=file_checksum(d / "trajectory.csv")
    )
    assert any("holds no checksum" in f for f in rep["failures"])


def _pressed(robot, problem, q: np.ndarray, k: int, depth: float) -> np.ndarray:  # noqa: ANN001
    """``q`` with point ``k`` of leg 2's gripper moved along its z-gradient to ``-depth``."""
    q_sim = q.copy()
    k %= q.shape[1]
    for _ in range(20):
        z = swing_tips(robot, problem, q_sim[:, k : k + 1])[2][2, 0]
        eps = 1e-6
        qp = q_sim[:, k : k + 1].copy()
        qp[1] += eps
        dz = (swing_tips(robot, problem, qp)[2][2, 0] - z) / eps
        q_sim[1, k] += (-depth - z) / dz
    return q_sim


def test_penetration_detected_on_a_constructed_case() -> None:
    """A swing whose simulated end pose is pressed 2 mm into the wall meets it 2 mm deep at
    touch-down: a landing error, failed beyond the 1 mm position tolerance; a point in flight
    (saved gripper above ``CONTACT_BAND``) pressed 0.1 mm into it fails at any position
    tolerance (verify's 10 µm into the surface)."""
    res = StageResult.load(SWING)
    problem = res.problem
    robot = robot_from_dict(res.summary["robot"])
    names = [f"leg{s.leg}_theta{j}" for s in problem.leg_on_air.swing for j in range(1, 5)]
    q = np.array([res.columns[k] for k in names])
    t = res.columns["time"]
    rep = tip_report(robot, problem, t, _pressed(robot, problem, q, -1, 0.002), q)
    assert rep["min_tip_height"] == pytest.approx(-0.002, abs=1e-6)
    assert rep["min_tip_height_time"] == pytest.approx(60.0)
    assert rep["contact_depth"] == pytest.approx(0.002, abs=1e-6)
    assert rep["min_tip_height_in_flight"] > 0
    ok = {"checksum": {"match": True}}
    out = failures({"resimulation": rep, **ok}, Tolerances())
    assert out[-1] == (
        "the re-simulated gripper meets the surface 2 mm deep at lift-off or touch-down, "
        "beyond 1 mm"
    )
    loose = Tolerances(position_m=1.0, joint_rad=1.0)
    assert failures({"resimulation": rep, **ok}, loose) == []
    z_saved = swing_tips(robot, problem, q)[2][2]
    k = int(np.flatnonzero(z_saved > CONTACT_BAND)[0])  # the first point in flight
    rep = tip_report(robot, problem, t, _pressed(robot, problem, q, k, 1e-4), q)
    assert rep["min_tip_height_in_flight"] == pytest.approx(-1e-4, abs=1e-8)
    assert failures({"resimulation": rep, **ok}, loose) == [
        "the re-simulated gripper goes 0.1 mm into the surface"
    ]


@pytest.mark.parametrize("value", ["nan", "-1", "0", "inf"])
def test_tolerance_is_validated(value: str, capsys) -> None:  # noqa: ANN001
    code, _, err = _verify([str(SWING), "--tolerance", value], capsys)
    assert code == EXIT_BAD_INPUT
    assert "--tolerance" in err and len(err.strip().splitlines()) == 1


def test_non_finite_voltage_fails_without_a_traceback(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    d = _copy(SWING, tmp_path)
    _scale_column(d, "leg2_theta2_voltage", float("nan"))
    _restamp(d)
    code, _, err = _verify([str(d)], capsys)
    assert code == EXIT_VERIFY_FAILED and "non-finite leg2_theta2_voltage" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1

"""Problem-file validation and the command line: messages, exit codes, never a traceback."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from acceptance import LOOSE

from kamambare_ocp.cli import main
from kamambare_ocp.errors import (
    EXIT_BAD_INPUT,
    EXIT_OK,
    EXIT_SOLVER_FAILED,
    EXIT_VERIFY_FAILED,
    InputError,
)
from kamambare_ocp.spec import load_problem, problem_from_dict

ROOT = Path(__file__).resolve().parents[1]
LEG = ROOT / "problems" / "leg_on_air.yaml"


def _leg_dict() -> dict:
    return yaml.safe_load(LEG.read_text())


def _write(tmp_path: Path, data: dict, name: str = "p.yaml") -> Path:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return p


def _run(argv: list[str], capsys) -> tuple[int, str, str]:  # noqa: ANN001
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_shipped_problem_is_valid() -> None:
    p = load_problem(LEG)
    assert p.stage == "leg_on_air"
    assert p.horizon.nodes == 100 and p.horizon.duration == 60.0
    assert p.limits.current_max == 2.8 and p.limits.voltage_max == 12.0


def test_spec_objects_are_frozen() -> None:
    p = load_problem(LEG)
    with pytest.raises(Exception):  # noqa: B017 - pydantic's frozen-instance error
        p.horizon.nodes = 5  # type: ignore[misc]


BAD_CASES = [
    ("unknown key", lambda d: d["leg_on_air"].update(bogus=1), "leg_on_air.bogus", "unknown key"),
    ("unknown top key", lambda d: d.update(speed=3), "speed", "unknown key"),
    ("wrong type", lambda d: d["horizon"].update(nodes="many"), "horizon.nodes", "integer"),
    ("missing field", lambda d: d.pop("limits"), "limits", "missing"),
    (
        "negative limit",
        lambda d: d["limits"].update(current_max=-1.0),
        "limits.current_max",
        "greater than 0",
    ),
    (
        "negative time",
        lambda d: d["horizon"].update(duration=-60),
        "horizon.duration",
        "greater than 0",
    ),
    (
        "leg that does not exist",
        lambda d: d["leg_on_air"]["swing"][0].update(leg=7),
        "leg_on_air.swing.0.leg",
        "less than or equal to 4",
    ),
    (
        "robot override unknown",
        lambda d: d.update(robot={"motor": {"colour": 1}}),
        "robot.motor.colour",
        "unknown key",
    ),
    (
        "robot override negative",
        lambda d: d.update(robot={"motor": {"resistance": -2}}),
        "robot.motor.resistance",
        "greater than 0",
    ),
]


@pytest.mark.parametrize(
    ("label", "mutate", "field", "reason"), BAD_CASES, ids=[c[0] for c in BAD_CASES]
)
def test_bad_input_names_field(tmp_path: Path, capsys, label, mutate, field, reason) -> None:  # noqa: ANN001
    d = _leg_dict()
    mutate(d)
    path = _write(tmp_path, d)
    with pytest.raises(InputError) as exc:
        problem_from_dict(yaml.safe_load(path.read_text()))
    assert exc.value.field == field
    code, out, err = _run(["solve", str(path), "--out", str(tmp_path / "res"), "--quiet"], capsys)
    assert code == EXIT_BAD_INPUT
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert field in lines[0] and reason in lines[0]
    assert "Traceback" not in err
    assert not (tmp_path / "res" / "leg_on_air").exists()


def test_malformed_yaml(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    p = tmp_path / "broken.yaml"
    p.write_text("name: x\nhorizon: {duration: 60, nodes: [1, 2\n")
    code, _, err = _run(["solve", str(p), "--quiet"], capsys)
    assert code == EXIT_BAD_INPUT
    assert "malformed YAML at line" in err and len(err.strip().splitlines()) == 1


def test_missing_file(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    code, _, err = _run(["solve", str(tmp_path / "nope.yaml"), "--quiet"], capsys)
    assert code == EXIT_BAD_INPUT and "cannot read file" in err


def test_unreachable_foothold(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    d = _leg_dict()
    d["leg_on_air"]["swing"][0]["target"] = [-0.5, 0.9]
    code, _, err = _run(
        ["solve", str(_write(tmp_path, d)), "--quiet", "--out", str(tmp_path)], capsys
    )
    assert code == EXIT_BAD_INPUT
    assert "leg_on_air.swing.0.target" in err and "reaches only" in err


def test_infeasible_limit_refused_before_solving(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    d = _leg_dict()
    d["limits"]["current_max"] = 0.05
    d["horizon"]["nodes"] = 4
    code, _, err = _run(
        ["solve", str(_write(tmp_path, d)), "--quiet", "--out", str(tmp_path)], capsys
    )
    assert code == EXIT_BAD_INPUT
    assert "limits.current_max" in err and "cannot hold" in err


def _small(tmp_path: Path, **changes) -> Path:  # noqa: ANN003
    d = _leg_dict()
    d["horizon"]["nodes"] = 6
    d["solver"] = {"print_level": 0, **changes.pop("solver", {})}
    d.update(changes)
    return _write(tmp_path, d, "small.yaml")


@pytest.fixture(scope="module")
def solved(tmp_path_factory) -> Path:  # noqa: ANN001
    tmp = tmp_path_factory.mktemp("cli")
    prob = _small(tmp)
    assert main(["solve", str(prob), "--out", str(tmp / "res"), "--quiet", *LOOSE]) == EXIT_OK
    return tmp


def test_solve_writes_complete_results(solved: Path) -> None:
    d = solved / "res" / "leg_on_air"
    s = json.loads((d / "summary.json").read_text())
    assert s["success"] and s["status"] == "Solve_Succeeded"
    assert s["max_constraint_violation"] < 1e-6
    for key in (
        "iterations",
        "construction_time_s",
        "solve_time_s",
        "objective",
        "energies_J",
        "motors",
        "collocation_error_estimate",
        "verification",
        "package_version",
        "problem",
        "robot",
        "units",
        "baseline",
    ):
        assert key in s
    assert s["robot"]["motor"]["gear_ratio"] == 300.0
    header = (d / "trajectory.csv").read_text().splitlines()[0].split(",")
    for col in (
        "time",
        "leg2_theta1",
        "leg2_theta1_rate",
        "leg2_theta1_acc",
        "leg2_theta1_torque",
        "leg2_theta1_current",
        "leg2_theta1_voltage",
        "leg2_tip_x",
        "leg4_tip_z",
    ):
        assert col in header
    for fig in (
        "joint_space.png",
        "joint_torques.png",
        "gripper_path.png",
        "currents.png",
        "voltages.png",
        "singularities.png",
    ):
        assert (d / fig).stat().st_size > 1000


def test_existing_result_needs_force(solved: Path, capsys) -> None:  # noqa: ANN001
    before = (solved / "res" / "leg_on_air" / "summary.json").read_text()
    code, _, err = _run(
        ["solve", str(solved / "small.yaml"), "--out", str(solved / "res"), "--quiet"], capsys
    )
    assert code == EXIT_BAD_INPUT and "--force" in err
    assert (solved / "res" / "leg_on_air" / "summary.json").read_text() == before


def test_failed_solve_never_overwrites(solved: Path, capsys) -> None:  # noqa: ANN001
    good = (solved / "res" / "leg_on_air" / "summary.json").read_text()
    prob = _small(solved, solver={"max_iter": 2})
    code, out, err = _run(
        ["solve", str(prob), "--out", str(solved / "res"), "--quiet", "--force"], capsys
    )
    assert code == EXIT_SOLVER_FAILED
    assert "Maximum_Iterations_Exceeded" in err
    assert (solved / "res" / "leg_on_air" / "summary.json").read_text() == good
    failed = json.loads((solved / "res" / "leg_on_air.failed" / "summary.json").read_text())
    assert failed["success"] is False


def test_verify_command(solved: Path, capsys) -> None:  # noqa: ANN001
    loose = LOOSE
    code, out, err = _run(["verify", str(solved / "res" / "leg_on_air"), *loose], capsys)
    rep = json.loads(out)
    assert rep["resimulation"]["max_joint_drift"] >= 0.0
    assert rep["resimulation"]["landing_error"] >= 0.0
    assert code == EXIT_OK, err
    tight = ["--tolerance", "1e-9"]
    code, _, err = _run(["verify", str(solved / "res" / "leg_on_air"), *tight], capsys)
    assert code == 4 and "drift" in err and len(err.strip().splitlines()) == 1
    code, _, err = _run(["verify", str(solved / "nowhere")], capsys)
    assert code == EXIT_BAD_INPUT


def test_help_states_exit_codes() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "kamambare_ocp.cli", "solve", "--help"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "exit codes" in out and "2 bad input" in out and "3 solver failure" in out


def test_console_script_no_traceback(tmp_path: Path) -> None:
    p = tmp_path / "x.yaml"
    p.write_text("- just\n- a list\n")
    r = subprocess.run(
        [sys.executable, "-m", "kamambare_ocp.cli", "solve", str(p)], capture_output=True, text=True
    )
    assert r.returncode == EXIT_BAD_INPUT
    assert "Traceback" not in r.stderr and "YAML mapping" in r.stderr


def test_verify_fails_when_the_simulation_stops(monkeypatch, capsys) -> None:  # noqa: ANN001
    """An integrator failure before the end of the stage is a failed verification (exit 4),
    whatever the drift up to that point."""
    import kamambare_ocp.results as results
    from kamambare_ocp.verification import Tolerances, failures

    def stopped(_directory, tol):  # noqa: ANN001, ANN202
        sim = {"max_joint_drift": 1e-6, "simulated_until": 30.0, "failed_at": 30.0}
        rep = {"resimulation": sim, "checksum": {"match": True}}
        return {**rep, "failures": failures(rep, Tolerances())}

    monkeypatch.setattr(results, "verify_result", stopped)
    code, _, err = _run(["verify", "results/anything"], capsys)
    assert code == EXIT_VERIFY_FAILED
    assert "stopped at t = 30" in err and len(err.strip().splitlines()) == 1

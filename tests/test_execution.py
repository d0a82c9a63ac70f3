"""Closed-loop execution: the cascade against its analytic response, a freshly solved swing
executed end to end, robustness scenarios, and the controller / scenario files' validation."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.linalg import expm

from kamambare_ocp.cli import main
from kamambare_ocp.errors import EXIT_BAD_INPUT, EXIT_OK
from kamambare_ocp.execution import (
    Controller,
    Reference,
    cascade_gains,
    execute_columns,
    run_closed_loop,
    single_joint_plant,
)
from kamambare_ocp.results import save_result, solve_problem
from kamambare_ocp.robot import load_robot
from kamambare_ocp.robustness import Scenario, perturbed_robot, run_robustness, run_scenario
from kamambare_ocp.spec import problem_from_dict
from kamambare_ocp.transcription import make_grid

ROOT = Path(__file__).resolve().parents[1]
STEP = 1e-3  # rad, small enough to stay far from V_max


def _ideal_joint():  # noqa: ANN202
    """A single joint without Coulomb or gear-mesh friction (a linear plant)."""
    r = load_robot()
    return r.model_copy(
        update={
            "friction": r.friction.model_copy(update={"coulomb": 0.0}),
            "motor": r.motor.model_copy(update={"gear_efficiency": 1.0}),
        }
    )


def _step_response(ctrl: Controller, link_inertia: float = 0.02, mesh=None):  # noqa: ANN001, ANN202
    robot = _ideal_joint()
    plant = single_joint_plant(robot, link_inertia)
    g = cascade_gains(plant.drive, plant.inertia, ctrl)
    T, N = 10.0 / g.w_q, 20 if mesh is None else len(mesh) - 1
    P = make_grid("trapezoidal", 1, N, T).points
    z = np.zeros((1, P))
    ref = Reference("trapezoidal", 1, N, T, np.full((1, P), STEP), z, z, z, mesh)
    run = run_closed_loop(plant, ref, g, ctrl, 1e6, np.zeros(3), sub=10)
    return robot, plant, g, run


def _exact_cascade(robot, plant, g, t: np.ndarray) -> np.ndarray:  # noqa: ANN001
    """q(t) of the linear closed loop [q, qd, i, z] (plant + PI current + PD position loop with
    e.m.f. decoupling) by the matrix exponential."""
    m, b, J = robot.motor, robot.friction.viscous, plant.inertia[0]
    kt, L, R = m.gear_ratio * m.torque_constant, m.inductance, m.resistance
    kpi, kii, kpq, kdq = g.kp_i[0], g.ki_i[0], g.kp_q[0], g.kd_q[0]
    A = np.zeros((5, 5))  # last state: the constant step
    A[0, 1] = 1.0
    A[1, 1], A[1, 2] = -b / J, kt / J
    A[2, :] = [-kpi * kpq / L, -kpi * kdq / L, -(kpi + R) / L, 1 / L, kpi * kpq * STEP / L]
    A[3, :] = [-kii * kpq, -kii * kdq, -kii, 0.0, kii * kpq * STEP]
    return np.array([(expm(A * tk) @ [0, 0, 0, 0, 1.0])[0] for tk in t])


def test_cascade_matches_its_exact_linear_response() -> None:
    robot, plant, g, run = _step_response(Controller())
    q = run["x"][0]
    assert np.abs(q - _exact_cascade(robot, plant, g, run["t"])).max() < 1e-5 * STEP
    assert g.w_i == pytest.approx(0.1 * robot.motor.resistance / robot.motor.inductance)
    assert g.w_q == pytest.approx(0.1 * g.w_i)


def test_cascade_on_a_nonuniform_mesh_matches_its_exact_response() -> None:
    """A refined (nonuniform) reference grid is executed on its own interval lengths: the
    samples sit at the grid's times and the response is the exact one there too."""
    mesh = np.r_[0.0, np.cumsum(np.r_[0.01, 0.02, 0.04, np.full(8, 0.05), 0.13, 0.4])]
    mesh /= mesh[-1]
    robot, plant, g, run = _step_response(Controller(), mesh=mesh)
    T = 10.0 / g.w_q
    t_points = run["t"][run["is_point"]]
    assert np.allclose(t_points, mesh * T, rtol=0, atol=1e-12 * T)
    q = run["x"][0]
    assert np.abs(q - _exact_cascade(robot, plant, g, run["t"])).max() < 1e-5 * STEP


def test_cascade_matches_the_analytic_second_order_response() -> None:
    """With the current loop 20x faster, the cascade is the designed critically damped
    second-order system within 1 % of the step: q = r (1 - (1 + w t) exp(-w t))."""
    _, _, g, run = _step_response(Controller(position_bandwidth_ratio=0.05))
    t, q = run["t"], run["x"][0]
    analytic = STEP * (1 - (1 + g.w_q * t) * np.exp(-g.w_q * t))
    assert np.abs(q - analytic).max() < 0.01 * STEP
    assert abs(q[-1] - STEP) < 1e-3 * STEP


@pytest.fixture(scope="module")
def small_swing(tmp_path_factory) -> Path:  # noqa: ANN001
    d = yaml.safe_load((ROOT / "problems" / "leg_on_air.yaml").read_text())
    d["horizon"]["nodes"] = 6
    d["solver"] = {"print_level": 0}
    res = solve_problem(problem_from_dict(d), verify=False)
    assert res.success
    return save_result(res, tmp_path_factory.mktemp("exec"))


def test_execute_a_fresh_swing(small_swing: Path, capsys) -> None:  # noqa: ANN001
    assert main(["execute", str(small_swing)]) == EXIT_OK
    out = capsys.readouterr().out
    assert "landing error" in out
    rep = json.loads((small_swing / "execution.json").read_text())
    assert rep["failed_at"] is None and rep["simulated_until_s"] == pytest.approx(60.0)
    assert set(rep["joints"]) == {f"leg{k}_theta{j}" for k in (2, 4) for j in range(1, 5)}
    # the controllers bring the grippers to the footholds and keep within the limits
    assert rep["landing_error_m"] < 2e-3
    assert rep["max_tracking_error_rad"] < 0.05
    assert rep["within_current_limit"] and rep["max_abs_voltage_V"] <= 12.0 + 1e-9
    assert rep["energy"]["copper_J"] > 0.5 * rep["energy"]["optimum_copper_J"]
    for fig in ("execution_tracking.png", "execution_voltage.png"):
        assert (small_swing / fig).stat().st_size > 1000
    assert not list(small_swing.glob(".tmp-*"))
    umask = os.umask(0)
    os.umask(umask)
    assert (small_swing / "execution.json").stat().st_mode & 0o777 == 0o666 & ~umask


def test_robustness_on_two_scenarios(small_swing: Path) -> None:
    scenarios = [Scenario(), Scenario(name="friction +50 %", coulomb_scale=1.5, viscous_scale=1.5)]
    rob = run_robustness(small_swing, scenarios)
    assert [r["scenario"]["name"] for r in rob["runs"]] == ["nominal", "friction +50 %"]
    nominal = json.loads((small_swing / "execution.json").read_text())
    assert rob["runs"][0]["landing_error_m"] == pytest.approx(nominal["landing_error_m"], rel=1e-6)
    worst = rob["worst"]["landing_error_m"]["value"]
    assert worst == max(r["landing_error_m"] for r in rob["runs"])
    assert rob["distribution"]["copper_J"]["min"] <= rob["distribution"]["copper_J"]["max"]
    # more friction, more copper loss for the same motion
    assert rob["runs"][1]["copper_J"] > rob["runs"][0]["copper_J"]


def test_perturbed_robot_scales_the_plant() -> None:
    r = load_robot()
    sc = Scenario(mass_scale=1.1, payload_kg=0.5, coulomb_scale=0.5, resistance_scale=1.1)
    p = perturbed_robot(r, sc)
    assert p.links["L3"].mass == pytest.approx(1.1 * r.links["L3"].mass)
    assert p.links["L1"].mass == pytest.approx(1.1 * r.links["L1"].mass + 0.5)
    assert p.friction.coulomb == pytest.approx(0.5 * r.friction.coulomb)
    assert p.motor.resistance == pytest.approx(1.1 * r.motor.resistance)


def test_disturbance_moves_a_held_joint(small_swing: Path) -> None:
    from kamambare_ocp.results import StageResult

    res = StageResult.load(small_swing)
    base = execute_columns(res.summary, res.columns).report
    push = run_scenario(res, {"name": "push", "disturbance_torque": 0.05})
    assert push["max_tracking_error_rad"] > base["max_tracking_error_rad"]


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("gain: 3\n", "controller.gain"),
        ("damping: -1\n", "controller.damping"),
        ("current_bandwidth_ratio: .nan\n", "controller.current_bandwidth_ratio"),
    ],
)
def test_controller_file_is_validated(tmp_path: Path, capsys, text: str, field: str) -> None:  # noqa: ANN001
    f = tmp_path / "c.yaml"
    f.write_text(text)
    code = main(["execute", str(ROOT / "results" / "leg_on_air"), "--controller", str(f)])
    err = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT and field in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "text",
    ["scenarios: [{name: x, colour: 1}]\n", "scenarios: [{mass_scale: .inf}]\n", "random: {}\n"],
)
def test_scenario_file_is_validated(tmp_path: Path, capsys, text: str) -> None:  # noqa: ANN001
    f = tmp_path / "s.yaml"
    f.write_text(text)
    code = main(["execute", str(ROOT / "results" / "leg_on_air"), "--scenarios", str(f)])
    err = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT and len(err.strip().splitlines()) == 1
    assert not (ROOT / "results" / "leg_on_air" / ".tmp-execution-").exists()


def test_execute_a_cycle_directory(small_swing: Path, tmp_path: Path, capsys) -> None:  # noqa: ANN001
    """A cycle's directory: every stage executed and the energies added up."""
    import shutil

    root = tmp_path / "climb"
    shutil.copytree(small_swing, root / "leg_on_air")
    (root / "cycle_summary.json").write_text(json.dumps({"stages": [{"name": "leg_on_air"}]}))
    assert main(["execute", str(root), "--no-plots"]) == EXIT_OK
    assert "cycle          copper" in capsys.readouterr().out
    cyc = json.loads((root / "cycle_execution.json").read_text())
    stage = json.loads((root / "leg_on_air" / "execution.json").read_text())
    assert cyc["stages"][0]["landing_error_m"] == stage["landing_error_m"]
    assert cyc["energy"]["copper_J"] == pytest.approx(stage["energy"]["copper_J"])


def test_execute_a_swing_solved_on_a_nonuniform_mesh(tmp_path: Path) -> None:
    """A result on a refined (nonuniform) mesh is executed on its own grid, read from the
    saved time column (not from horizon.nodes)."""
    d = yaml.safe_load((ROOT / "problems" / "leg_on_air.yaml").read_text())
    d["horizon"]["nodes"] = 6
    d["transcription"]["mesh"] = [0.0, 0.05, 0.15, 0.3, 0.5, 0.75, 1.0]
    d["solver"] = {"print_level": 0}
    res = solve_problem(problem_from_dict(d), verify=False)
    assert res.success
    where = save_result(res, tmp_path)
    assert main(["execute", str(where), "--no-plots"]) == EXIT_OK
    rep = json.loads((where / "execution.json").read_text())
    assert rep["failed_at"] is None and rep["simulated_until_s"] == pytest.approx(60.0)
    assert rep["landing_error_m"] < 2e-3

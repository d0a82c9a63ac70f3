"""Every solved swing is checked: status, constraints, defects, forward simulation; plus the
electrical models agree, the optimum beats the quintic baseline, and the friction smoothing
width does not matter once small.  Small N keeps this fast; full size is in benchmarks/."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from kamambare_ocp.results import solve_problem
from kamambare_ocp.spec import load_problem

ROOT = Path(__file__).resolve().parents[1]
BASE = load_problem(ROOT / "problems" / "leg_on_air.yaml")


def small(nodes: int = 8, **changes):  # noqa: ANN003, ANN201
    ov = {"horizon": {"nodes": nodes}, "solver": {"print_level": 0}}
    ov.update(changes)
    return BASE.with_overrides(**ov)


@pytest.fixture(scope="module")
def quasi():  # noqa: ANN201
    return solve_problem(small(electrical_model="quasi_static"))


@pytest.fixture(scope="module")
def full():  # noqa: ANN201
    return solve_problem(small(electrical_model="full"))


def _check(res) -> None:  # noqa: ANN001
    s = res.summary
    assert s["success"], s["status"]
    assert s["status"] == "Solve_Succeeded"
    assert s["max_constraint_violation"] < 1e-6
    assert s["max_scaled_defect"] < 1e-6
    for m in s["motors"].values():
        assert m["max_abs_current"] <= m["current_limit"] + 1e-6
        assert m["max_abs_voltage"] <= m["voltage_limit"] + 1e-6
    v = s["verification"]
    assert v is not None and np.isfinite(v["max_joint_drift"])
    c = res.columns
    # clinging pose at both ends: tip on the surface at the footholds, at rest
    spec = res.problem.leg_on_air
    for sw in spec.swing:
        for idx, foot in ((0, sw.start), (-1, sw.target)):
            tip = [c[f"leg{sw.leg}_tip_{a}"][idx] for a in "xyz"]
            assert np.allclose(tip, [foot[0], foot[1], 0.0], atol=1e-6)
        for j in range(1, 5):
            assert abs(c[f"leg{sw.leg}_theta{j}_rate"][-1]) < 1e-6
        # every gripper stays on or above the surface and lifts off mid-swing
        z = c[f"leg{sw.leg}_tip_z"]
        assert z.min() > -1e-7 and z.max() > 0.02


def test_quasi_static_solve_is_checked(quasi) -> None:  # noqa: ANN001
    _check(quasi)


def test_full_model_solve_is_checked(full) -> None:  # noqa: ANN001
    _check(full)


def test_electrical_models_agree(quasi, full) -> None:  # noqa: ANN001
    a, b = quasi.objective, full.objective
    assert abs(a - b) / b < 0.02, (a, b)


def test_optimum_beats_quintic_baseline(full) -> None:  # noqa: ANN001
    s = full.summary
    assert s["baseline"]["kind"] == "quintic joint trajectory"
    assert s["objective"] < s["baseline"]["objective"]
    assert s["saving_vs_baseline"]["saving_percent"] > 0


def test_smoothed_friction_converges_to_coulomb_law() -> None:
    """The default solve uses Coulomb's law with stiction (set-valued sign, friction modes).
    Its smoothing ``tanh(qd / w)`` (``friction="smooth"``) must approach that optimum as the
    width shrinks, and be close to it at the robot file's width (1e-3 rad/s)."""
    from kamambare_ocp.stages.swing import SwingStage

    p = small(16, electrical_model="quasi_static")
    coulomb = SwingStage(p).solve()
    assert coulomb.success
    gaps = []
    for w in (1e-2, 3e-3, 1e-3):
        pw = p.with_overrides(robot={"friction": {"sign_width": w}})
        sol = SwingStage(pw.with_overrides(strategy={"friction": "smooth"})).solve()
        assert sol.success, (w, sol.status)
        gaps.append(abs(sol.objective - coulomb.objective))
    assert gaps[0] > gaps[1] > gaps[2], gaps
    assert gaps[2] / coulomb.objective < 0.05, gaps


def test_energy_terms_are_consistent(full) -> None:  # noqa: ANN001
    e = full.summary["energies_J"]
    assert e["copper"] > 0 and e["gear_loss"] >= -1e-9 and e["friction"] >= -1e-9
    assert abs(full.summary["objective"] - e["copper"]) < 1e-6 * max(1.0, e["copper"])
    # power balance of the motor: electrical = copper + losses + rotor + link + magnetic
    rhs = (
        e["copper"]
        + e["gear_loss"]
        + e["friction"]
        + e["rotor_kinetic"]
        + e["link"]
        + e["magnetic_change"]
    )
    assert abs(e["electrical"] - rhs) < 0.02 * e["copper"]


def test_multistart_reports_spread() -> None:
    res = solve_problem(
        small(6, electrical_model="quasi_static", multistart={"runs": 2, "seed": 1}), verify=False
    )
    ms = res.summary["multistart"]
    assert ms["runs"] == 3 and ms["converged"] >= 1
    assert res.objective == pytest.approx(ms["best_J"])
    assert ms["best_J"] <= ms["median_J"] <= ms["worst_J"]


def test_verification_drift_shrinks_as_n_grows() -> None:
    """The CVODES re-simulation of the saved voltages drifts less from the optimised motion as
    the grid is refined (the collocation error, not the integrator, sets the drift)."""
    drifts = []
    for n in (12, 48):
        res = solve_problem(small(n, electrical_model="full"))
        assert res.success, res.summary["status"]
        drifts.append(res.summary["verification"]["max_joint_drift"])
    assert drifts[1] < 0.5 * drifts[0], drifts


def test_points_joining_a_stuck_run_start_from_its_friction_sign(monkeypatch) -> None:  # noqa: ANN001
    """``joined_runs`` finds the points an active-set step sticks beside a stuck run (a stop
    creeping by a point); with ``sign_from_run`` their friction sign starts at the run's, not
    at the moving mode's +-1: the swing at N = 8 reaches the same optimum in fewer iterations
    (53 against 61 when measured; docs/performance.md)."""
    from kamambare_ocp.ocp.friction_modes import joined_runs
    from kamambare_ocp.stages import make_stage
    from kamambare_ocp.stages.swing import SwingStage

    old = np.array([[0, 1, 1, 1, 0, 0], [0, -1, -1, 0, 1, 1]])
    new = np.array([[0, 1, 1, 0, 0, 0], [0, 0, -1, 0, 1, 0]])
    # row 0: point 3 joins the run on its right; row 1: point 1 joins the run on its left;
    # point 5 of row 1 has no stuck neighbour that stood before
    np.testing.assert_array_equal(joined_runs(old, new), [[0, 3, 4], [1, 1, 0]])
    runs = {}
    for flag in (False, True):
        monkeypatch.setattr(SwingStage, "sign_from_run", flag)
        stage = make_stage(small(8))
        runs[flag] = stage.solve()
        assert runs[flag].success
    assert runs[True].objective == pytest.approx(runs[False].objective, rel=1e-8)
    assert runs[True].iterations < runs[False].iterations

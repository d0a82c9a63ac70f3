"""Regression values, last layer: small solves against the objectives stored in
tests/data/regression_values.yaml (with their tolerances).  A failure means the optimum moved:
either a bug, or a deliberate change that must update the file with a reason."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from kamambare_ocp.results import solve_problem
from kamambare_ocp.spec import Problem, load_problem

ROOT = Path(__file__).resolve().parents[1]
VALUES = yaml.safe_load((Path(__file__).parent / "data" / "regression_values.yaml").read_text())
QUIET = {"solver": {"print_level": 0}}
FRICTIONLESS = {"robot": {"motor": {"gear_efficiency": 1.0}, "friction": {"coulomb": 0.0}}}


def _case(name: str) -> Problem:
    if name == "swing_n8_full":
        p = load_problem(ROOT / "problems" / "leg_on_air.yaml")
        return p.with_overrides(horizon={"nodes": 8}, electrical_model="full", **QUIET)
    p = load_problem(ROOT / "problems" / "pushing_stage.yaml")
    extra = FRICTIONLESS if name.endswith("frictionless") else {}
    return p.with_overrides(horizon={"nodes": 10}, transcription={"mesh": None}, **QUIET, **extra)


@pytest.mark.parametrize("name", sorted(VALUES))
def test_regression_value(name: str) -> None:
    ref = VALUES[name]
    res = solve_problem(_case(name))
    s = res.summary
    assert s["status"] == ref["status"]
    assert s["objective"] == pytest.approx(ref["objective_J"], rel=ref["rel_tol"])
    if s["stage"] == "pushing_stage":  # the loop closes at every point of the saved motion
        assert s["max_closure_residual_m"] < 1e-8
    rounds = s["solver_rounds"]
    if rounds:  # every round's own Ipopt outcome is in the summary
        assert sum(r["iterations"] for r in rounds) == s["iterations"]
        assert rounds[-1]["status"] == s["status"]

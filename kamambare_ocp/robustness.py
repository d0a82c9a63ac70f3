"""Robustness of a saved result: its closed-loop execution under perturbed models.

A *scenario* perturbs the executed plant (never the controllers, which keep the gains and the
feed-forward of the nominal result): Coulomb and viscous friction scaled (e.g. +-50 %), link
masses and inertias scaled (+-10 %), a payload on the platform (kg, at its centre; the pushing
stage moves it, the swing holds the platform still so it has no effect there), motor resistance
scaled (+-10 %, winding temperature), a constant disturbance torque on every driven joint (N m).

:func:`run_scenario` is a plain function of one result and one scenario (the unit of work a
sweep engine distributes); :func:`run_robustness` runs a list and reports the worst case and
the distribution of the landing error, the peak current and the energy.  Scenarios come from a
YAML file (:func:`load_scenarios`): a list ``scenarios:`` and/or a seeded random sample
``random: {samples, seed, ...ranges}``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from pydantic import Field, ValidationError

from .errors import InputError
from .execution import Controller, StrictSpec, execute_columns
from .robot import Robot, format_validation_error, robot_from_dict
from .spec import read_yaml


class Scenario(StrictSpec):
    """One perturbed plant (module docstring); the defaults are the nominal model."""

    name: str = Field(default="nominal", min_length=1, max_length=80)
    coulomb_scale: float = Field(default=1.0, ge=0, le=10)
    viscous_scale: float = Field(default=1.0, ge=0, le=10)
    mass_scale: float = Field(default=1.0, gt=0, le=10)
    payload_kg: float = Field(default=0.0, ge=0, le=50)
    resistance_scale: float = Field(default=1.0, gt=0, le=10)
    disturbance_torque: float = Field(default=0.0, ge=-10, le=10, description="N m")


class RandomSample(StrictSpec):
    """A seeded sample of scenarios, each factor uniform in its range."""

    samples: int = Field(ge=1, le=1000)
    seed: int = 0
    friction_spread: float = Field(default=0.5, ge=0, lt=1, description="+- share")
    mass_spread: float = Field(default=0.1, ge=0, lt=1)
    resistance_spread: float = Field(default=0.1, ge=0, lt=1)
    payload_max_kg: float = Field(default=0.5, ge=0, le=50)
    disturbance_max: float = Field(default=0.01, ge=0, le=10, description="N m")


class ScenarioFile(StrictSpec):
    """A robustness file: explicit scenarios and/or a random sample."""

    scenarios: tuple[Scenario, ...] = ()
    random: RandomSample | None = None


def sample_scenarios(spec: RandomSample) -> list[Scenario]:
    """The seeded random scenarios of ``spec`` (named ``random-<k>``)."""
    rng = np.random.default_rng(spec.seed)
    out = []
    for k in range(spec.samples):

        def u(spread: float) -> float:
            return float(rng.uniform(1 - spread, 1 + spread))

        out.append(
            Scenario(
                name=f"random-{k}",
                coulomb_scale=u(spec.friction_spread),
                viscous_scale=u(spec.friction_spread),
                mass_scale=u(spec.mass_spread),
                resistance_scale=u(spec.resistance_spread),
                payload_kg=float(rng.uniform(0, spec.payload_max_kg)),
                disturbance_torque=float(rng.uniform(-1, 1) * spec.disturbance_max),
            )
        )
    return out


def load_scenarios(path: str | Path) -> list[Scenario]:
    """The scenarios of a YAML file (:class:`InputError` naming the field if invalid)."""
    data = read_yaml(path)
    if not isinstance(data, dict):
        raise InputError(str(path), "a scenario file must be a YAML mapping of keys to values")
    try:
        spec = ScenarioFile.model_validate(data)
    except ValidationError as exc:
        err = format_validation_error(exc)
        raise InputError(f"{path}: {err.field}", err.reason) from None
    out = list(spec.scenarios) + (sample_scenarios(spec.random) if spec.random else [])
    if not out:
        raise InputError(str(path), "no scenarios (give 'scenarios' or 'random')")
    return out


def perturbed_robot(robot: Robot, scenario: Scenario) -> Robot:
    """The robot of a scenario's plant (module docstring)."""
    d = robot.model_dump(mode="json")
    for key, link in d["links"].items():
        link["mass"] *= scenario.mass_scale
        link["inertia"] *= scenario.mass_scale
        if key == "L1":
            link["mass"] += scenario.payload_kg
    d["friction"]["coulomb"] *= scenario.coulomb_scale
    d["friction"]["viscous"] *= scenario.viscous_scale
    d["motor"]["resistance"] *= scenario.resistance_scale
    return robot_from_dict(d)


def _load(result: Any) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    from .results import StageResult

    if isinstance(result, (str, Path)):
        result = StageResult.load(result)
    return result.summary, result.columns


def run_scenario(
    result: Any, scenario: Scenario | dict[str, Any], controller: Controller | None = None
) -> dict[str, Any]:
    """Execute one result (a directory or a :class:`~kamambare_ocp.results.StageResult`) in
    closed loop under one scenario; returns the scenario and the key figures (m, A, V, J)."""
    sc = scenario if isinstance(scenario, Scenario) else Scenario.model_validate(scenario)
    summary, columns = _load(result)
    robot = robot_from_dict(summary["robot"])
    ex = execute_columns(
        summary,
        columns,
        controller,
        plant_robot=perturbed_robot(robot, sc),
        disturbance_torque=sc.disturbance_torque,
    )
    r = ex.report
    height = r.get("min_gripper_height_m", r.get("min_point_height_m"))
    return {
        "scenario": sc.model_dump(),
        "failed_at": r["failed_at"],
        "landing_error_m": r["landing_error_m"],
        "min_height_m": height,
        "max_tracking_error_rad": r["max_tracking_error_rad"],
        "max_abs_current_A": r["max_abs_current_A"],
        "max_abs_voltage_V": r["max_abs_voltage_V"],
        "within_current_limit": r["within_current_limit"],
        "copper_J": r["energy"]["copper_J"],
        "electrical_J": r["energy"]["electrical_J"],
    }


#: figures of the robustness summary and whether larger is worse
METRICS = {
    "landing_error_m": True,
    "max_tracking_error_rad": True,
    "max_abs_current_A": True,
    "copper_J": True,
    "electrical_J": True,
    "min_height_m": False,
}


def summarize_runs(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Worst case (value and scenario) and distribution (min, median, mean, max) per metric."""
    worst, dist = {}, {}
    for key, larger_worse in METRICS.items():
        vals = np.array([r[key] for r in runs], float)
        k = int(np.argmax(vals) if larger_worse else np.argmin(vals))
        worst[key] = {"value": float(vals[k]), "scenario": runs[k]["scenario"]["name"]}
        dist[key] = {
            "min": float(vals.min()),
            "median": float(np.median(vals)),
            "mean": float(vals.mean()),
            "max": float(vals.max()),
        }
    return {
        "runs": runs,
        "failed": [r["scenario"]["name"] for r in runs if r["failed_at"] is not None],
        "worst": worst,
        "distribution": dist,
    }


def run_robustness(
    result: Any, scenarios: list[Scenario], controller: Controller | None = None
) -> dict[str, Any]:
    """:func:`run_scenario` over ``scenarios`` (in turn), then :func:`summarize_runs`."""
    from .results import StageResult

    if isinstance(result, (str, Path)):
        result = StageResult.load(result)
    return summarize_runs([run_scenario(result, sc, controller) for sc in scenarios])


__all__ = [
    "RandomSample",
    "Scenario",
    "ScenarioFile",
    "load_scenarios",
    "perturbed_robot",
    "run_robustness",
    "run_scenario",
    "sample_scenarios",
    "summarize_runs",
]

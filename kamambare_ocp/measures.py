"""Numbers measured along a saved trajectory (singularity measures) for the summary and the
reports; no figures here (:mod:`kamambare_ocp.analysis` draws them)."""

from __future__ import annotations

import re
from typing import Any

import numpy as np

from .robot import robot_from_dict


def _joint_trajectories(columns: dict[str, np.ndarray]) -> dict[int, np.ndarray]:
    legs: dict[int, list[np.ndarray]] = {}
    for k in columns:
        m = re.match(r"^leg(\d)_theta(\d)$", k)
        if m:
            legs.setdefault(int(m.group(1)), [None] * 4)[int(m.group(2)) - 1] = columns[k]
    return {leg: np.array(v).T for leg, v in legs.items() if all(x is not None for x in v)}


def singularity_measures(
    summary: dict[str, Any], columns: dict[str, np.ndarray]
) -> dict[str, np.ndarray]:
    """Singularity measures along a saved trajectory (leg-in-the-air or closed chain)."""
    from .singularity import closed_chain_singularity_measures, leg_singularity_measures

    robot = robot_from_dict(summary["robot"])
    q = _joint_trajectories(columns)
    problem = summary["problem"]
    if summary["stage"] == "pushing_stage":
        cl = problem["pushing_stage"]["clinging"]
        feet = {int(k): np.array([v[0], v[1], 0.0]) for k, v in cl.items()}
        legs = sorted(feet)
        return closed_chain_singularity_measures(robot, legs, {l: q[l] for l in legs}, feet)
    out: dict[str, np.ndarray] = {}
    for leg, ql in q.items():
        for k, v in leg_singularity_measures(robot, leg, ql).items():
            out[f"leg{leg}_{k}"] = v
    return out


def singularity_summary(
    summary: dict[str, Any], columns: dict[str, np.ndarray]
) -> dict[str, float]:
    """Smallest value along the motion of each finite singularity measure."""
    meas = singularity_measures(summary, columns)
    out = {}
    for k, v in meas.items():
        a = np.asarray(v, dtype=float)
        if a.size and np.all(np.isfinite(a)):
            out[f"min_{k}"] = float(a.min())
            out[f"min_abs_{k}"] = float(np.abs(a).min())
    return out


__all__ = ["singularity_measures", "singularity_summary"]

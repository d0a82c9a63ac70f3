"""Verification of open-loop unstable motions in closed loop, reported as such.

``verify`` replays a result's voltages open loop through an independent integrator and asks
that the replay stay within its tolerances (1 mm, 10 mrad).  That test cannot pass for a
motion whose open-loop flow is unstable: the replay's drift is its one-step defects times the
flow's amplification, whatever the mesh (docs/performance.md, "c2_push_b"; docs/decisions.md).
Such a result (a climb's phase, a single solve, a sweep's point) is verified here, and only
such a result:

* its open-loop replay ran to the end, and its **one-step defects** (each interval re-simulated
  from the saved state at its start) are within verify's tolerances: the saved motion obeys
  the dynamics locally;
* its open-loop flow **amplifies errors at least** :data:`UNSTABLE_AMPLIFICATION` times: for a
  push the largest singular value of the linearised flow's state-transition matrix
  (``replay.pushing``: ``max_amplification``); for a swing, whose stiction makes the flow
  non-smooth, the replay's gripper drift over the sum of its intervals' own gripper errors
  (``replay.swing.swing_one_step``: ``drift_amplification``, at most about 1 for a flow that
  does not amplify errors);
* every other check of verify passes (poses, electrical equation, energies, checksum); and
* its **closed-loop execution** (:func:`kamambare_ocp.execution.execute_columns`: the full
  plant with inductance and stick-slip, every driven joint under the paper's independent
  joint control tracking the saved trajectory, a push's passive hips free; none of the OCP's
  equations) runs to the end within the current limit, tracks every driven joint within
  verify's joint tolerance at every sample and lands the platform or grippers within its
  position tolerance.

The open-loop failures are kept and reported next to the closed-loop figures
(``open_loop_failures``, ``verified_by``); the tolerances are verify's own, not loosened.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .verification import Tolerances, failures

#: least amplification of the open-loop linearised flow (max over the phase) that makes a
#: phase open-loop unstable for this check (the stable pushes of the shipped climb: 1.1-1.8)
UNSTABLE_AMPLIFICATION = 10.0
OPEN_LOOP = "open loop"
CLOSED_LOOP = "closed loop (open-loop unstable)"


def open_loop_unstable(sim: dict[str, Any], tol: Tolerances) -> bool:
    """Whether an open-loop replay report ``sim`` (with its one-step defects) qualifies for
    the closed-loop check (module docstring): it ran to the end, its one-step defects are within
    ``tol`` and its flow amplifies at least :data:`UNSTABLE_AMPLIFICATION` times.  A push's
    report carries ``max_amplification`` and ``max_defect_platform``, a swing's
    ``drift_amplification`` and ``max_defect_tip``."""
    amp = sim.get("max_amplification", sim.get("drift_amplification"))
    dj = sim.get("max_defect_joint")
    dp = sim.get("max_defect_platform", sim.get("max_defect_tip"))
    if sim.get("failed_at") is not None or amp is None or dj is None or dp is None:
        return False
    return bool(amp >= UNSTABLE_AMPLIFICATION and dj <= tol.joint_rad and dp <= tol.position_m)


def one_step_report(
    summary: dict[str, Any], columns: dict[str, np.ndarray], sim: dict[str, Any]
) -> dict[str, Any] | None:
    """The replay report ``sim`` with the stage's one-step defects and amplification (a push's
    replay has them; a swing's are computed here, :func:`~kamambare_ocp.replay.swing.
    swing_one_step`); None for a replay that did not run to the end or another stage."""
    if sim.get("failed_at") is not None:
        return None
    stage = summary.get("stage")
    if stage == "pushing_stage":
        return sim
    if stage != "leg_on_air" or sim.get("max_tip_drift") is None:
        return None
    from .replay.swing import swing_one_step
    from .robot import robot_from_dict
    from .spec import problem_from_dict

    problem, robot = problem_from_dict(summary["problem"]), robot_from_dict(summary["robot"])
    return {**sim, **swing_one_step(problem, robot, columns, sim["max_tip_drift"])}


def closed_loop_report(
    summary: dict[str, Any], columns: dict[str, np.ndarray], tol: Tolerances
) -> dict[str, Any]:
    """The nominal closed-loop execution of a saved phase and its failures against ``tol``."""
    from .execution import execute_columns

    r = execute_columns(summary, columns).report
    out = {
        k: r[k]
        for k in (
            "failed_at",
            "simulated_until_s",
            "max_tracking_error_rad",
            "landing_error_m",
            "max_abs_current_A",
            "current_limit_A",
            "within_current_limit",
            "max_abs_voltage_V",
            "voltage_limit_V",
        )
    }
    out["min_gripper_height_m"] = r.get("min_gripper_height_m")
    fails = []
    if r["failed_at"] is not None:
        fails.append(f"the closed-loop execution stopped at t = {r['failed_at']:.3g} s")
    if not r["within_current_limit"]:
        fails.append(f"closed-loop current {r['max_abs_current_A']:.3g} A exceeds the limit")
    if not r["max_abs_voltage_V"] <= r["voltage_limit_V"] * (1 + 1e-9):
        fails.append(f"closed-loop voltage {r['max_abs_voltage_V']:.3g} V exceeds the limit")
    z = r.get("min_gripper_height_m")
    if z is not None and not z >= -tol.surface_m:
        fails.append(f"the executed gripper goes {-1e3 * z:.3g} mm into the surface")
    if not r["max_tracking_error_rad"] <= tol.joint_rad:
        fails.append(
            f"closed-loop tracking error {r['max_tracking_error_rad']:.3g} rad exceeds "
            f"{tol.joint_rad:.3g} rad"
        )
    if not r["landing_error_m"] <= tol.position_m:
        fails.append(
            f"closed-loop landing error {1e3 * r['landing_error_m']:.3g} mm exceeds "
            f"{1e3 * tol.position_m:.3g} mm"
        )
    out["failures"] = fails
    return out


def phase_verification(
    report: dict[str, Any],
    summary: dict[str, Any],
    columns: dict[str, np.ndarray],
    tol: Tolerances,
) -> dict[str, Any]:
    """How a phase is verified, from its verify ``report`` (``resimulation``, ``poses``, ...):
    ``verified_by`` (:data:`OPEN_LOOP`, :data:`CLOSED_LOOP` or ``None``), ``failures`` (what
    still fails), ``open_loop_failures`` (the open-loop replay's own) and, when it was run,
    ``closed_loop`` (:func:`closed_loop_report`)."""
    sim = report.get("resimulation") or {}
    open_fails = failures({"resimulation": sim, "checksum": {"match": True}}, tol)
    other = failures({**report, "resimulation": {}}, tol)
    out: dict[str, Any] = {"open_loop_failures": open_fails}
    if not open_fails:
        return {**out, "verified_by": None if other else OPEN_LOOP, "failures": other}
    stab = None if other else one_step_report(summary, columns, sim)
    if stab is None or not open_loop_unstable(stab, tol):
        return {**out, "verified_by": None, "failures": open_fails + other}
    cl = closed_loop_report(summary, columns, tol)
    out["closed_loop"] = cl
    out["open_loop_amplification"] = stab.get("max_amplification", stab.get("drift_amplification"))
    out["one_step_defects"] = {k: v for k, v in stab.items() if k.startswith("max_defect")}
    out["verified_by"] = None if cl["failures"] else CLOSED_LOOP
    out["failures"] = open_fails + cl["failures"] if cl["failures"] else []
    return out


def closed_loop_line(name: str, open_loop: list[str], cl: dict[str, Any]) -> str:
    """The label of a result (a climb's phase) verified in closed loop, its open-loop
    failures kept: ``<name>: open-loop unstable, verified in closed loop (tracking ...)``."""
    return (
        f"{name}: open-loop unstable, verified in closed loop (tracking "
        f"{1e3 * cl['max_tracking_error_rad']:.3g} mrad, landing {1e3 * cl['landing_error_m']:.3g}"
        f" mm); its open-loop replay fails: {'; '.join(open_loop)}"
    )


__all__ = [
    "CLOSED_LOOP",
    "OPEN_LOOP",
    "UNSTABLE_AMPLIFICATION",
    "closed_loop_line",
    "closed_loop_report",
    "one_step_report",
    "open_loop_unstable",
    "phase_verification",
]

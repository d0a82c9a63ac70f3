"""The swing's independent re-simulation: the saved voltages through CVODES on the
mass-matrix form of the legs' dynamics (:func:`simulate_swing`), and where it puts the
grippers (:func:`tip_report`).  The swing OCP itself is :mod:`kamambare_ocp.stages.swing`."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..dynamics import LegDynamics
from ..kinematics import JOINT_NAMES, LegKinematics
from ..motor import JointDrive
from ..ocp.registry import register_replay
from ..robot import Robot
from ..spec import Problem
from ..stance import PlanarPose
from ..transcription import Grid, grid_from_times

FRICTION_MODELS = ("coulomb", "smooth")
#: sign smoothing (rad/s) of the re-simulation of a "coulomb" solution (stiction, see
#: :func:`simulate_swing`)
SIM_SIGN_WIDTH = 1e-6
#: planned gripper height (m) below which the gripper is at the surface: lift-off and touch-down.
#: The replay has no contact, so its depth into the surface there is how early (or late) the
#: gripper meets it, a landing error; above it the gripper is in flight.
CONTACT_BAND = 1e-3


def explicit_leg_dynamics(
    robot: Robot, legs: list[int], gravity_P: np.ndarray, full: bool
) -> ca.Function:
    """``(x, V) -> xdot`` of the swinging legs with the platform still, from the mass matrix.

    Independent of the collocation: ``(M + n^2 J_m) qdd = n k_t i - tau_gear - tau_f - b``.
    ``x = [q, qd, i]`` (full) or ``[q, qd]`` (quasi-static, ``i = (V - k_e n qd) / R``).
    """
    drv = JointDrive.from_robot(robot)
    n = 4 * len(legs)
    q, qd, V = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("V", n)
    i = ca.SX.sym("i", n) if full else drv.quasi_static_current(V, qd)
    qdd = []
    for k, leg in enumerate(legs):
        d = LegDynamics(robot, leg)
        sl = slice(4 * k, 4 * k + 4)
        M = d.mass_matrix(q[sl]) + drv.reflected_inertia() * ca.DM.eye(4)
        b = d.bias(q[sl], qd[sl], ca.DM(gravity_P))
        rhs = (
            drv.gear_torque(i[sl])
            - drv.gear_loss_torque(i[sl], qd[sl])
            - drv.friction_torque(qd[sl])
            - b
        )
        qdd.append(ca.solve(M, rhs))
    qdd = ca.vertcat(*qdd)
    if full:
        x = ca.vertcat(q, qd, i)
        xdot = ca.vertcat(qd, qdd, drv.current_rate(V, i, qd))
    else:
        x = ca.vertcat(q, qd)
        xdot = ca.vertcat(qd, qdd)
    return ca.Function("leg_ode", [x, V], [xdot], ["x", "V"], ["xdot"])


def simulate_swing(
    problem: Problem, robot: Robot, columns: dict[str, np.ndarray], friction: str | None = None
) -> dict[str, Any]:
    """Re-simulate the saved voltages with CVODES (BDF), independent of the collocation.

    Inside each interval the voltage is the polynomial the transcription defines through the
    saved point values (Radau: degree d-1 through the d collocation points; Hermite-Simpson: the
    quadratic through start, mid and end; trapezoidal: linear), so the integrator sees the
    control the NLP optimised; the dynamics are the mass-matrix form of the robot file's model
    (:func:`explicit_leg_dynamics`).  ``friction`` is the OCP's (default: the problem's
    ``strategy.friction``, else ``coulomb``):
    for ``"coulomb"`` the simulated sign is smoothed over :data:`SIM_SIGN_WIDTH` instead of the
    robot file's width, i.e. the simulation sees Coulomb's law with stiction as the OCP does
    (docs/decisions.md, the swing's re-simulation); ``"smooth"``: the robot file's model.
    Returns the simulated joint angles at the points (n, P) and the drift from the saved ones:
    largest joint error and the error at the end (rad), and the gripper report of
    :func:`tip_report` (Euclidean tip drift, landing error against the target footholds and
    the lowest tip height above the surface, m).
    """
    m = _saved_motion(problem, robot, columns, friction)
    q_saved = m.X[: m.n]
    q_sim = _integrate_intervals(m.F, m.grid, m.V, m.X[:, 0])[: m.n]
    tips = tip_report(m.robot, problem, m.t, q_sim, q_saved)
    return {
        "time": m.t,
        "q_sim": q_sim,
        "max_joint_drift": float(np.abs(q_sim - q_saved).max()),
        "final_joint_error": float(np.abs(q_sim[:, -1] - q_saved[:, -1]).max()),
        **tips,
        "simulated_until": float(m.t[-1]),
        "failed_at": None,
    }


@dataclass(frozen=True)
class _SavedMotion:
    """What the replay integrates: the replay's robot, the saved grid and times, voltages
    ``V`` (n, P), states ``X`` (nx, P: angles, rates, currents with the full model) and the
    interval integrator ``F`` (:func:`_interval_integrator`)."""

    robot: Robot
    grid: Grid
    t: np.ndarray
    V: np.ndarray
    X: np.ndarray
    F: ca.Function

    @property
    def n(self) -> int:
        return self.V.shape[0]


def _saved_motion(
    problem: Problem, robot: Robot, columns: dict[str, np.ndarray], friction: str | None
) -> _SavedMotion:
    robot = _replay_robot(robot, friction or problem.strategy.friction or "coulomb")
    spec = problem.leg_on_air
    assert spec is not None
    legs = [s.leg for s in spec.swing]
    names = [f"leg{l}_{j}" for l in legs for j in JOINT_NAMES]
    pose = PlanarPose(np.array(spec.platform.position), math.radians(spec.platform.yaw_deg))
    g_P = pose.matrix()[:3, :3].T @ np.array(robot.gravity())
    full = problem.electrical_model == "full"
    f = explicit_leg_dynamics(robot, legs, g_P, full)
    t = np.asarray(columns["time"])
    V = np.array([columns[f"{k}_voltage"] for k in names])
    blocks = [[columns[k] for k in names], [columns[f"{k}_rate"] for k in names]]
    if full:
        blocks.append([columns[f"{k}_current"] for k in names])
    tr = problem.transcription
    grid = grid_from_times(tr.method, tr.degree, t)  # the saved grid (it may be nonuniform)
    F = _interval_integrator(f, len(names), grid)
    return _SavedMotion(robot, grid, t, V, np.vstack([np.array(b) for b in blocks]), F)


def swing_one_step(
    problem: Problem,
    robot: Robot,
    columns: dict[str, np.ndarray],
    max_tip_drift: float,
    friction: str | None = None,
) -> dict[str, Any]:
    """The one-step defects of a saved swing (:func:`one_step_defects`, the replay's model
    of :func:`simulate_swing`) and ``drift_amplification``: the replay's ``max_tip_drift``
    (m) over the sum of the intervals' own gripper errors, about 1 or less when the open-loop
    flow does not amplify errors (:mod:`kamambare_ocp.closed_loop_verification`)."""
    m = _saved_motion(problem, robot, columns, friction)
    out = one_step_defects(m.F, m.grid, m.V, m.X, lambda q: swing_tips(m.robot, problem, q))
    total = out.pop("sum_defect_tip")
    out["drift_amplification"] = float(max_tip_drift / total) if total > 0 else 1.0
    return out


def one_step_defects(
    F: ca.Function,
    grid: Grid,
    V: np.ndarray,
    X: np.ndarray,
    tips: Any,
) -> dict[str, Any]:
    """Each interval re-simulated from the saved state at its start: the one-step defects.

    ``F``: the interval integrator (:func:`_interval_integrator`); ``V`` (n, P) the saved
    voltages, ``X`` (nx, P) the saved states (angles first, n rows); ``tips(q)``: the
    grippers ``{leg: (3, m)}`` (m) of angles ``q`` (n, m).  Returns ``max_defect_joint``
    (rad, largest angle error over the intervals' points), ``max_defect_tip`` (m, largest
    gripper distance), ``max_defect_time`` (s, start of the worst interval) and
    ``sum_defect_tip`` (m, the intervals' largest gripper distances summed: what the drift
    would be at most if errors were carried without amplification).
    """
    n = V.shape[0]
    Q = X[:n].copy()  # the angles each interval's one step reaches at its points
    for k in range(grid.intervals):
        idx = grid.interval_points(k)
        uk = V[:, idx[1:]] if grid.method == "radau" else V[:, idx]
        xf = np.array(F(x0=X[:, idx[0]], p=np.r_[uk.ravel(order="F"), grid.lengths[k]])["xf"])
        Q[:, idx[1:]] = xf[:n]
    sim, saved = tips(Q), tips(X[:n])
    d_tip = np.max([np.linalg.norm(sim[leg] - saved[leg], axis=0) for leg in sim], axis=0)
    d_q = np.abs(Q - X[:n]).max(axis=0)
    k_of = grid.interval_of_point[1:]
    dq = np.zeros(grid.intervals)
    dtip = np.zeros(grid.intervals)
    np.maximum.at(dq, k_of, d_q[1:])
    np.maximum.at(dtip, k_of, d_tip[1:])
    worst = int(np.argmax(dq))
    return {
        "max_defect_joint": float(dq.max()),
        "max_defect_tip": float(dtip.max()),
        "max_defect_time": float(grid.t[grid.interval_points(worst)[0]]),
        "sum_defect_tip": float(dtip.sum()),
    }


def _replay_robot(robot: Robot, friction: str) -> Robot:
    """The robot the replay simulates for the OCP's ``friction`` law: ``"coulomb"``, the sign
    smoothed over :data:`SIM_SIGN_WIDTH`; ``"smooth"``, the robot file's model."""
    if friction not in FRICTION_MODELS:
        raise ValueError(f"friction must be one of {FRICTION_MODELS}, got {friction!r}")
    if friction == "coulomb":
        robot = robot.model_copy(
            update={"friction": robot.friction.model_copy(update={"sign_width": SIM_SIGN_WIDTH})}
        )
    return robot


def _interval_integrator(f: ca.Function, n: int, grid: Grid) -> ca.Function:
    """CVODES over one interval of ``grid`` in its fraction ``tau`` (0 to 1), to the
    interval's points: parameters the voltages (n, nc) at the control polynomial's nodes
    (Radau: the collocation points; else every point), column-major, and the interval length."""
    tau_pts = grid.tau
    ctrl = tau_pts[1:] if grid.method == "radau" else tau_pts  # nodes of the control polynomial
    nc = len(ctrl)
    tau = ca.SX.sym("tau")
    basis = []
    for j in range(nc):
        b = 1
        for r in range(nc):
            if r != j:
                b = b * (tau - ctrl[r]) / (ctrl[j] - ctrl[r])
        basis.append(b)
    x = ca.SX.sym("x", f.size1_in(0))
    p = ca.SX.sym("p", n * nc + 1)  # control values at the polynomial's nodes, interval length
    Vt = ca.reshape(p[: n * nc], n, nc) @ ca.vertcat(*basis)
    ode = {"x": x, "p": p, "t": tau, "ode": p[-1] * f(x, Vt)}
    return ca.integrator(
        "sim",
        "cvodes",
        ode,
        0.0,
        list(tau_pts[1:]),
        {"abstol": 1e-10, "reltol": 1e-10, "max_num_steps": 200000},
    )


def _integrate_intervals(F: ca.Function, grid: Grid, V: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """The states (nx, P) at the points of ``grid``, integrated interval after interval from
    ``x0`` under the saved voltages ``V`` (n, P) by ``F`` (:func:`_interval_integrator`)."""
    h = grid.lengths
    X = np.zeros((len(x0), grid.points))
    X[:, 0] = x0
    for k in range(grid.intervals):
        idx = grid.interval_points(k)
        uk = V[:, idx[1:]] if grid.method == "radau" else V[:, idx]
        r = F(x0=X[:, idx[0]], p=np.r_[uk.ravel(order="F"), h[k]])
        X[:, idx[1:]] = np.array(r["xf"])
    return X


def swing_tips(robot, problem, q: np.ndarray) -> dict[int, np.ndarray]:  # noqa: ANN001
    """Gripper tips in {O} (m) of the swinging legs: ``{leg: (3, P)}``.

    ``q`` (4 n_legs, P) holds the joint angles of the swinging legs in the problem's order.
    """
    spec = problem.leg_on_air
    pose = PlanarPose(np.array(spec.platform.position), math.radians(spec.platform.yaw_deg))
    T = pose.matrix()
    q = np.asarray(q, float).reshape(4 * len(spec.swing), -1)
    out = {}
    for k, sw in enumerate(spec.swing):
        fk = LegKinematics(robot, sw.leg).fk_air.map(q.shape[1])
        tip = np.array(fk(q[4 * k : 4 * k + 4])[1], float)
        out[sw.leg] = T[:3, :3] @ tip + T[:3, 3:4]
    return out


def _targets(robot, problem) -> list[np.ndarray]:  # noqa: ANN001
    """Where each swinging leg's tip must end (3,), m in {O}: its foothold on the surface, or
    the tip of its ``target_angles`` when the problem gives them (a lift, gait.py)."""
    out = []
    for sw in problem.leg_on_air.swing:
        if sw.target_angles is None:
            out.append(np.array([*sw.target, 0.0]))
            continue
        q = np.zeros((4 * len(problem.leg_on_air.swing), 1))
        k = [s.leg for s in problem.leg_on_air.swing].index(sw.leg)
        q[4 * k : 4 * k + 4, 0] = sw.target_angles
        out.append(swing_tips(robot, problem, q)[sw.leg][:, 0])
    return out


def tip_report(  # noqa: ANN001
    robot, problem, t: np.ndarray, q_sim: np.ndarray, q_saved: np.ndarray
) -> dict[str, object]:
    """Where the simulated grippers go against the saved ones, the targets and the surface.

    ``t`` (P,): times, s; ``q_sim``, ``q_saved`` (4 n_legs, P): simulated and saved angles of
    the swinging legs.
    Returns (metres, Euclidean distances in {O}): ``max_tip_drift`` (largest distance of a
    simulated tip from its saved position over the stage), ``final_tip_drift`` (at the end),
    ``landing_error`` (largest distance of a simulated tip at the end from its problem's target:
    the foothold, or the tip of ``target_angles`` when given, a lift) and
    ``landing_error_by_leg``, ``min_tip_height`` (lowest simulated tip above the surface z = 0,
    negative: inside the surface) and ``min_tip_height_time`` (s); split by the saved tip's
    height against :data:`CONTACT_BAND`: ``min_tip_height_in_flight`` (None when no point is in
    flight) and ``contact_depth`` (largest depth into the surface, >= 0, where the saved tip is
    within the band: lift-off and touch-down).
    """
    sim = swing_tips(robot, problem, q_sim)
    saved = swing_tips(robot, problem, q_saved)
    drift = np.max([np.linalg.norm(sim[leg] - saved[leg], axis=0) for leg in sim], axis=0)
    landing = {}
    for sw, target in zip(problem.leg_on_air.swing, _targets(robot, problem), strict=True):
        landing[sw.leg] = float(np.linalg.norm(sim[sw.leg][:, -1] - target))
    z = np.min([sim[leg][2] for leg in sim], axis=0)
    z_sim = np.stack([sim[leg][2] for leg in sim])
    contact = np.stack([saved[leg][2] for leg in sim]) < CONTACT_BAND
    in_flight = np.where(contact, np.inf, z_sim).min()
    return {
        "max_tip_drift": float(drift.max()),
        "final_tip_drift": float(drift[-1]),
        "landing_error": max(landing.values()),
        "landing_error_by_leg": {f"leg{k}": v for k, v in landing.items()},
        "min_tip_height": float(z.min()),
        "min_tip_height_time": float(np.asarray(t, float)[int(np.argmin(z))]),
        "min_tip_height_in_flight": float(in_flight) if np.isfinite(in_flight) else None,
        "contact_depth": float(max(0.0, -np.where(contact, z_sim, np.inf).min())),
    }


register_replay("leg_on_air")(simulate_swing)

__all__ = [
    "FRICTION_MODELS",
    "explicit_leg_dynamics",
    "one_step_defects",
    "simulate_swing",
    "swing_one_step",
    "swing_tips",
    "tip_report",
]

"""Closed-loop execution of a saved result: does the robot really do it under feedback?

:func:`execute` simulates the full model of a stage -- rigid bodies (the package's mass matrix
of each swinging leg, or the closed chain of the pushing stage as index-1 KKT dynamics with
Baumgarte stabilisation), DC motors with their inductance, joint and gear-mesh friction with
stick-slip -- in which every driven joint has its own controller tracking the optimised joint
trajectory (the paper's independent joint control, section 5).  None of the OCP's equations is
used: the saved trajectory enters only as the controllers' references and feed-forward.

Controller (per driven joint, the classic cascade of a DC-motor joint)
-----------------------------------------------------------------------
* **current loop** (PI, with back-e.m.f. decoupling of the rate error)::

      V_cmd = V_ff + K_pi (i_ref - i) + z + k_e n (qd - qd_ref),   dz/dt = K_ii (i_ref - i)
                                                                   + (V - V_cmd) K_ii / K_pi
      V     = clip(V_cmd, -V_max, V_max)      (back-calculation anti-windup)

* **position loop** (PD, optional integral)::

      i_ref = i_ff + K_pq (q_ref - q) + K_dq (qd_ref - qd) + z_q,   dz_q/dt = K_iq (q_ref - q)

``V_ff``, ``i_ff``, ``q_ref``, ``qd_ref`` are the optimised voltage, current, angle and rate,
interpolated inside each interval as the transcription defines them.

**Gain rule** (from the motor constants, :func:`cascade_gains`): the current loop's PI zero
cancels the electrical pole ``R/L``: ``K_pi = L w_i``, ``K_ii = R w_i``, so that with the
decoupling the current follows ``i_ref`` as ``w_i / (s + w_i)``, at a bandwidth ``w_i =
current_bandwidth_ratio * R / L`` below the electrical pole.  The position loop, with the
current loop taken as ideal, places the poles of ``J s^2 + (b + n k_t K_dq) s + n k_t K_pq`` at
``w_q = position_bandwidth_ratio * w_i`` (a decade slower by default) with damping ``zeta``:
``K_pq = J w_q^2 / (n k_t)``, ``K_dq = (2 zeta w_q J - b) / (n k_t)``; ``J = n^2 J_m + M_jj``
(the reflected rotor inertia and the joint's diagonal entry of the mass matrix at the start),
``b`` the viscous friction.  ``K_iq = position_integral_ratio * w_q * K_pq``.

Friction with stick-slip
------------------------
Coulomb and gear-mesh friction use the smooth-but-stiff law ``tanh(qd / w)`` with ``w =``
:data:`STICK_WIDTH` ``= 1e-6`` rad/s, integrated by CVODES (BDF, implicit, variable order).
Inside the band the law is a damper of ``c / w = 1e5`` N m s/rad: a joint loaded below its
static friction creeps at less than ``w`` (stick, < 6e-5 rad over a minute), one loaded beyond
it slips.  The rest of the plant is the robot file's model (link masses and inertias, motor
constants, viscous friction), each of which :func:`~kamambare_ocp.robustness.run_scenario`
can perturb while the controller keeps the nominal gains and feed-forward.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from .errors import InputError
from .motor import JointDrive
from .robot import Robot
from .spec import Problem, read_yaml
from .transcription import grid_from_times, make_grid

#: smoothing width of the friction sign in the executed plant, rad/s (module docstring)
STICK_WIDTH = 1e-6
#: output samples per interval besides the collocation points (peaks between points)
SUB_SAMPLES = 4
CVODES_OPTIONS = {"abstol": 1e-9, "reltol": 1e-8, "max_num_steps": 200000}
EXECUTION = "execution.json"


class StrictSpec(BaseModel):
    """A frozen specification that refuses unknown keys and non-finite numbers."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Controller(StrictSpec):
    """The controller file (YAML): the cascade's tuning (module docstring); unknown keys refused."""

    current_bandwidth_ratio: float = Field(
        default=0.1, gt=0, le=1, description="w_i / (R / L), current-loop bandwidth"
    )
    position_bandwidth_ratio: float = Field(
        default=0.1, gt=0, le=1, description="w_q / w_i, position-loop bandwidth"
    )
    damping: float = Field(default=1.0, gt=0, le=10, description="zeta of the position loop")
    position_integral_ratio: float = Field(
        default=0.0, ge=0, le=1, description="K_iq / (w_q K_pq); 0: PD"
    )
    voltage_feedforward: bool = True
    current_feedforward: bool = True
    emf_decoupling: bool = True


def load_controller(path: str | Path | None) -> Controller:
    """The controller of a YAML file (defaults without one); :class:`InputError` if invalid."""
    if path is None:
        return Controller()
    from .robot import format_validation_error

    data = read_yaml(path)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise InputError(str(path), "a controller file must be a YAML mapping of keys to values")
    try:
        return Controller.model_validate(data)
    except Exception as exc:  # noqa: BLE001 - pydantic's ValidationError, one line
        from pydantic import ValidationError

        if isinstance(exc, ValidationError):
            err = format_validation_error(exc)
            raise InputError(f"controller.{err.field}".rstrip("."), err.reason) from None
        raise


@dataclass(frozen=True)
class Gains:
    """Per driven joint (nd,): current PI, position PD(+I) gains, and the loop bandwidths."""

    kp_i: np.ndarray  # V/A
    ki_i: np.ndarray  # V/(A s)
    kp_q: np.ndarray  # A/rad
    kd_q: np.ndarray  # A s/rad
    ki_q: np.ndarray  # A/(rad s)
    w_i: float  # rad/s
    w_q: float  # rad/s

    def as_dict(self) -> dict[str, Any]:
        return {k: np.asarray(v).tolist() for k, v in self.__dict__.items()}


def cascade_gains(drive: JointDrive, inertia: np.ndarray, ctrl: Controller) -> Gains:
    """The documented gain rule (module docstring); ``inertia`` (nd,) kg m^2 at the joints."""
    m, b = drive.motor, drive.friction.viscous
    J = np.asarray(inertia, float)
    w_i = ctrl.current_bandwidth_ratio * m.resistance / m.inductance
    w_q = ctrl.position_bandwidth_ratio * w_i
    kt = m.gear_ratio * m.torque_constant
    kp_q = J * w_q**2 / kt
    kd_q = np.maximum(2 * ctrl.damping * w_q * J - b, 0.0) / kt
    one = np.ones_like(J)
    return Gains(
        kp_i=m.inductance * w_i * one,
        ki_i=m.resistance * w_i * one,
        kp_q=kp_q,
        kd_q=kd_q,
        ki_q=ctrl.position_integral_ratio * w_q * kp_q,
        w_i=float(w_i),
        w_q=float(w_q),
    )


# ------------------------------------------------------------------------------ plants
@dataclass(frozen=True)
class Plant:
    """An executed plant: ``f(x, V, tau_d) -> xdot`` with the driven joints' slots in ``x``.

    ``q_idx``, ``qd_idx``, ``i_idx`` (nd,) index the driven angles, rates and currents in ``x``;
    ``inertia`` (nd,) the joint inertias of the gain rule; ``project`` moves an initial state
    onto the constraints (closed chain) or is ``None``.
    """

    f: ca.Function
    q_idx: np.ndarray
    qd_idx: np.ndarray
    i_idx: np.ndarray
    inertia: np.ndarray
    drive: JointDrive
    project: Any = None

    @property
    def nx(self) -> int:
        return int(self.f.size1_in(0))

    @property
    def nd(self) -> int:
        return len(self.q_idx)


def stiff_drive(robot: Robot) -> JointDrive:
    """The robot's drive with the friction sign smoothed over :data:`STICK_WIDTH`."""
    fr = robot.friction.model_copy(update={"sign_width": STICK_WIDTH})
    return JointDrive(robot.motor, fr)


def single_joint_plant(robot: Robot, link_inertia: float, gravity_torque: float = 0.0) -> Plant:
    """One joint driving a link of inertia ``link_inertia`` (kg m^2) about its axis, with a
    constant load ``gravity_torque`` (N m); ``x = [q, qd, i]``."""
    drv = stiff_drive(robot)
    x, V, td = ca.SX.sym("x", 3), ca.SX.sym("V"), ca.SX.sym("tau_d")
    J = link_inertia + drv.reflected_inertia()
    qdd = (drv.drive_torque(x[2], x[1]) - gravity_torque + td) / J
    xdot = ca.vertcat(x[1], qdd, drv.current_rate(V, x[2], x[1]))
    f = ca.Function("single_joint", [x, V, td], [xdot])
    return Plant(f, np.array([0]), np.array([1]), np.array([2]), np.array([J]), drv)


def swing_plant(problem: Problem, robot: Robot) -> Plant:
    """The swinging legs on the still platform: ``(M + n^2 J_m) qdd = tau - b(q, qd)``,
    ``x = [q, qd, i]`` (4 per leg each), every joint driven."""
    from .dynamics import LegDynamics
    from .stance import PlanarPose

    spec = problem.leg_on_air
    legs = [s.leg for s in spec.swing]
    pose = PlanarPose(np.array(spec.platform.position), math.radians(spec.platform.yaw_deg))
    g_P = pose.matrix()[:3, :3].T @ np.array(robot.gravity())
    drv = stiff_drive(robot)
    n = 4 * len(legs)
    q, qd, i = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("i", n)
    V, td = ca.SX.sym("V", n), ca.SX.sym("tau_d", n)
    qdd, dyns = [], []
    for k, leg in enumerate(legs):
        d = LegDynamics(robot, leg)
        dyns.append(d)
        sl = slice(4 * k, 4 * k + 4)
        M = d.mass_matrix(q[sl]) + drv.reflected_inertia() * ca.DM.eye(4)
        rhs = drv.drive_torque(i[sl], qd[sl]) + td[sl] - d.bias(q[sl], qd[sl], ca.DM(g_P))
        qdd.append(ca.solve(M, rhs))
    x = ca.vertcat(q, qd, i)
    xdot = ca.vertcat(qd, ca.vertcat(*qdd), drv.current_rate(V, i, qd))
    f = ca.Function("swing_plant", [x, V, td], [xdot])
    return Plant(f, np.arange(n), n + np.arange(n), 2 * n + np.arange(n), None, drv)


def pushing_plant(problem: Problem, robot: Robot, q_path: np.ndarray) -> tuple[Plant, Any]:
    """The closed chain of the pushing stage (KKT forward dynamics, Baumgarte
    :data:`~kamambare_ocp.replay.pushing.BAUMGARTE`), passive hips with friction only;
    ``x = [q (8), qd (8), i (nd)]``.  ``q_path`` (8, P): the saved path, to choose the closure
    description (regular where it holds).  Returns the plant and the setup."""
    from .replay.pushing import (
        BAUMGARTE,
        SHEET_TOL,
        chain_joint_torques,
        constraint_functions,
        project_state,
        simulation_chain,
    )
    from .stages.pushing_setup import setup_pushing

    st = setup_pushing(problem, robot)
    cc = simulation_chain(st)
    gf, Gf = constraint_functions(cc, "regular")
    if max(np.abs(np.array(gf(q), float)).max() for q in q_path.T) > SHEET_TOL:
        gf, Gf = constraint_functions(cc, "weld")
    drv = stiff_drive(robot)
    nd = len(st.driven)
    q, qd = ca.SX.sym("q", 8), ca.SX.sym("qd", 8)
    i, V, td = ca.SX.sym("i", nd), ca.SX.sym("V", nd), ca.SX.sym("tau_d", nd)
    tau = chain_joint_torques(st, i, qd, drive=drv, extra=td)
    G = Gf(q)
    a = BAUMGARTE
    rhs_c = -ca.jacobian(G @ qd, q) @ qd - 2 * a * G @ qd - a**2 * gf(q)
    K = ca.blockcat([[cc.mass_matrix(q), G.T], [G, ca.SX.zeros(6, 6)]])
    qdd = ca.solve(K, ca.vertcat(tau - cc.bias(q, qd), rhs_c))[:8]
    qd_d = ca.vertcat(*[qd[int(k)] for k in st.driven])
    x = ca.vertcat(q, qd, i)
    f = ca.Function(
        "pushing_plant", [x, V, td], [ca.vertcat(qd, qdd, drv.current_rate(V, i, qd_d))]
    )
    plant = Plant(
        f,
        st.driven.copy(),
        8 + st.driven,
        16 + np.arange(nd),
        None,
        drv,
        project=lambda x0: project_state(gf, Gf, x0),
    )
    return plant, st


# ------------------------------------------------------------------------------ references
@dataclass(frozen=True)
class Reference:
    """What the controllers track, on a transcription grid: angles ``q`` (rad), rates ``qd``
    (rad/s), currents ``i`` (A) and voltages ``V`` (V) of the driven joints, each (nd, P).
    Inside an interval angles, rates and currents are the polynomials through its points, the
    voltages the control polynomial of the scheme (Radau: through its collocation points)."""

    method: str
    degree: int
    intervals: int
    duration: float
    q: np.ndarray
    qd: np.ndarray
    i: np.ndarray
    V: np.ndarray
    mesh: np.ndarray | None = None  # (N + 1,) boundaries as fractions of the duration

    @property
    def grid(self):  # noqa: ANN201 - transcription.Grid
        return make_grid(self.method, self.degree, self.intervals, self.duration, self.mesh)


def _basis(nodes: np.ndarray, s: ca.SX) -> ca.SX:
    out = []
    for j in range(len(nodes)):
        b = 1
        for r in range(len(nodes)):
            if r != j:
                b = b * (s - nodes[r]) / (nodes[j] - nodes[r])
        out.append(b)
    return ca.vertcat(*out)


def _control_nodes(grid) -> np.ndarray:  # noqa: ANN001
    return np.arange(1, len(grid.tau)) if grid.method == "radau" else np.arange(len(grid.tau))


def closed_loop_function(
    plant: Plant,
    gains: Gains,
    ctrl: Controller,
    v_max: float,
    grid,
    R_true: float,  # noqa: ANN001
) -> tuple[ca.Function, ca.Function, int]:
    """``(X, p, s) -> Xdot`` of plant + controllers on one interval and ``(X, p, s) -> [V,
    V_cmd, V_ff, q_ref, i_ref]``; ``X = [x, z_i (nd), z_q (nd), copper J, electrical J]``,
    ``p = [q, qd, i at the interval's points, V at its control nodes, h, tau_d]``."""
    nd, nx = plant.nd, plant.nx
    tau = grid.tau
    cn = _control_nodes(grid)
    m1, nc = len(tau), len(cn)
    X = ca.SX.sym("X", nx + 2 * nd + 2)
    p = ca.SX.sym("p", 3 * nd * m1 + nd * nc + 1 + nd)
    s = ca.SX.sym("s")
    Bs, Bc = _basis(tau, s), _basis(tau[cn], s)

    def sig(k: int) -> ca.SX:
        return ca.reshape(p[k * nd * m1 : (k + 1) * nd * m1], nd, m1) @ Bs

    q_r, qd_r, i_ff = sig(0), sig(1), sig(2)
    o = 3 * nd * m1
    V_ff = ca.reshape(p[o : o + nd * nc], nd, nc) @ Bc
    h, td = p[o + nd * nc], p[o + nd * nc + 1 :]
    x, z, zq = X[:nx], X[nx : nx + nd], X[nx + nd : nx + 2 * nd]
    q, qd, i = x[plant.q_idx.tolist()], x[plant.qd_idx.tolist()], x[plant.i_idx.tolist()]
    D = ca.diag
    i_ref = (
        (i_ff if ctrl.current_feedforward else 0)
        + D(gains.kp_q) @ (q_r - q)
        + D(gains.kd_q) @ (qd_r - qd)
        + zq
    )
    e_i = i_ref - i
    k_e = plant.drive.motor.emf_constant * plant.drive.motor.gear_ratio
    V_cmd = (V_ff if ctrl.voltage_feedforward else 0) + D(gains.kp_i) @ e_i + z
    if ctrl.emf_decoupling:
        V_cmd = V_cmd + k_e * (qd - qd_r)
    V = ca.fmin(ca.fmax(V_cmd, -v_max), v_max)
    dz = D(gains.ki_i) @ e_i + D(gains.ki_i / gains.kp_i) @ (V - V_cmd)
    dzq = D(gains.ki_q) @ (q_r - q)
    power = ca.vertcat(ca.sumsqr(i) * R_true, ca.dot(V, i))
    Xdot = h * ca.vertcat(plant.f(x, V, td), dz, dzq, power)
    f = ca.Function("closed_loop", [X, p, s], [Xdot])
    out = ca.Function("controller", [X, p, s], [V, V_cmd, V_ff, q_r, i_ref])
    return f, out, X.size1()


def _interval_parameters(ref: Reference, grid, k: int, tau_d: np.ndarray) -> np.ndarray:  # noqa: ANN001
    idx = grid.interval_points(k)
    cn = idx[_control_nodes(grid)]
    h = float(np.diff(grid.boundaries)[k])
    parts = [ref.q[:, idx], ref.qd[:, idx], ref.i[:, idx]]
    flat = [a.ravel(order="F") for a in parts]
    return np.concatenate([*flat, ref.V[:, cn].ravel(order="F"), [h], tau_d])


def run_closed_loop(
    plant: Plant,
    ref: Reference,
    gains: Gains,
    ctrl: Controller,
    v_max: float,
    x0: np.ndarray,
    *,
    tau_d: np.ndarray | None = None,
    sub: int = SUB_SAMPLES,
) -> dict[str, Any]:
    """Integrate plant + controllers over the reference's horizon (CVODES BDF).

    Returns ``t`` (M,), the states ``x`` (nx, M), the voltages ``V``, ``V_cmd``, ``V_ff``,
    references ``q_ref``, ``i_ref`` (nd, M), ``is_point`` (M,) marking the grid points,
    ``copper_J``, ``electrical_J`` (integrated exactly along), ``failed_at`` (s or ``None``).
    """
    grid = ref.grid
    nd = plant.nd
    f, out, nX = closed_loop_function(plant, gains, ctrl, v_max, grid, plant.drive.motor.resistance)
    s_pts = grid.tau[1:]
    s_out = np.unique(np.r_[s_pts, np.linspace(0, 1, sub + 2)[1:]])
    is_pt = np.isin(s_out, s_pts)
    X = ca.SX.sym("X", nX)
    p = ca.SX.sym("p", f.size1_in(1))
    s = ca.SX.sym("s")
    F = ca.integrator(
        "closed_loop",
        "cvodes",
        {"x": X, "p": p, "t": s, "ode": f(X, p, s)},
        0.0,
        [float(v) for v in s_out],
        CVODES_OPTIONS,
    )
    tau_d = np.zeros(nd) if tau_d is None else np.asarray(tau_d, float)
    X0 = np.r_[np.asarray(x0, float), np.zeros(2 * nd + 2)]
    t_node, h = grid.boundaries, np.diff(grid.boundaries)
    ts, Xs, outs, pts = (
        [0.0],
        [X0],
        [out(X0, _interval_parameters(ref, grid, 0, tau_d), 0.0)],
        [True],
    )
    failed_at = None
    for k in range(grid.intervals):
        pk = _interval_parameters(ref, grid, k, tau_d)
        try:
            r = np.array(F(x0=Xs[-1], p=pk)["xf"], float)
        except RuntimeError:
            failed_at = float(t_node[k])
            break
        for j, sj in enumerate(s_out):
            ts.append(float(t_node[k] + sj * h[k]))
            Xs.append(r[:, j])
            outs.append(out(r[:, j], pk, sj))
            pts.append(bool(is_pt[j]))
    XA = np.array(Xs).T
    V, V_cmd, V_ff, q_ref, i_ref = (
        np.hstack([np.array(o[n], float) for o in outs]) for n in range(5)
    )
    nx = plant.nx
    return {
        "t": np.array(ts),
        "x": XA[:nx],
        "V": V,
        "V_cmd": V_cmd,
        "V_ff": V_ff,
        "q_ref": q_ref,
        "i_ref": i_ref,
        "is_point": np.array(pts),
        "copper_J": float(XA[-2, -1]),
        "electrical_J": float(XA[-1, -1]),
        "failed_at": failed_at,
    }


# ------------------------------------------------------------------------------ a saved result
@dataclass(frozen=True)
class Execution:
    """A closed-loop run of a stage: the report (``execution.json``) and its time series."""

    report: dict[str, Any]
    series: dict[str, Any]


def _reference(problem: Problem, columns: dict[str, np.ndarray], motors: list[str]) -> Reference:
    tr = problem.transcription
    t = np.asarray(columns["time"], float)
    try:
        g = grid_from_times(tr.method, tr.degree, t)
    except ValueError as exc:
        raise InputError("trajectory.csv", f"the time column is not a grid ({exc})") from None
    if abs(g.duration - problem.horizon.duration) > 1e-9 * problem.horizon.duration:
        raise InputError("trajectory.csv", "the time column does not span the problem's horizon")

    def rows(suffix: str) -> np.ndarray:
        try:
            return np.array([columns[f"{k}{suffix}"] for k in motors], float)
        except KeyError as exc:
            raise InputError("trajectory.csv", f"missing column {exc.args[0]}") from None

    return Reference(
        g.method,
        g.degree,
        g.intervals,
        g.duration,
        rows(""),
        rows("_rate"),
        rows("_current"),
        rows("_voltage"),
        g.boundaries / g.duration,
    )


def stage_plant(
    problem: Problem, robot: Robot, columns: dict[str, np.ndarray]
) -> tuple[Plant, list[str], np.ndarray, Any]:
    """The executed plant of a result's stage on ``robot``, its driven motors, the initial
    state (the saved one, projected onto the closure) and the setup (pushing) or ``None``."""
    if problem.stage == "leg_on_air":
        from .dynamics import LegDynamics

        legs = [s.leg for s in problem.leg_on_air.swing]
        motors = [f"leg{lg}_theta{j}" for lg in legs for j in range(1, 5)]
        plant = swing_plant(problem, robot)
        q0 = np.array([columns[k][0] for k in motors], float)
        J = np.concatenate(
            [
                np.diag(np.array(LegDynamics(robot, lg).mass_matrix(q0[4 * k : 4 * k + 4])))
                for k, lg in enumerate(legs)
            ]
        )
        plant = Plant(
            plant.f,
            plant.q_idx,
            plant.qd_idx,
            plant.i_idx,
            J + plant.drive.reflected_inertia(),
            plant.drive,
        )
        x0 = np.r_[
            q0,
            [columns[f"{k}_rate"][0] for k in motors],
            [columns[f"{k}_current"][0] for k in motors],
        ]
        return plant, motors, x0, None
    from .stages.pushing_setup import setup_pushing

    st0 = setup_pushing(problem, robot)
    names = st0.joint_names
    q_path = np.array([columns[k] for k in names], float)
    plant, st = pushing_plant(problem, robot, q_path)
    motors = st.motor_names
    x0 = np.r_[
        q_path[:, 0],
        [columns[f"{k}_rate"][0] for k in names],
        [columns[f"{k}_current"][0] for k in motors],
    ]
    x0 = plant.project(x0)
    from .replay.pushing import simulation_chain

    M = np.array(simulation_chain(st).mass_matrix(x0[:8]), float)
    plant = Plant(
        plant.f,
        plant.q_idx,
        plant.qd_idx,
        plant.i_idx,
        np.diag(M)[st.driven],
        plant.drive,
        plant.project,
    )
    return plant, motors, x0, st


def _landing(problem: Problem, robot: Robot, q: np.ndarray, st: Any) -> dict[str, Any]:
    """Where the executed motion puts the grippers (swing) or the platform (pushing), m."""
    if problem.stage == "leg_on_air":
        from .replay.swing import swing_tips

        tips = swing_tips(robot, problem, q)
        by_leg = {
            f"leg{sw.leg}": float(np.linalg.norm(tips[sw.leg][:, -1] - [*sw.target, 0.0]))
            for sw in problem.leg_on_air.swing
        }
        return {
            "landing_error_m": max(by_leg.values()),
            "landing_error_by_leg_m": by_leg,
            "min_gripper_height_m": float(min(tips[k][2].min() for k in tips)),
        }
    cc = st.chain
    p, yaw = cc.platform_pose(q[:, -1])
    dyaw = (yaw - st.yaw_target + math.pi) % (2 * math.pi) - math.pi
    pts = [np.array(cc.points(q[:, k]), float)[2].min() for k in range(q.shape[1])]
    return {
        "landing_error_m": float(np.linalg.norm(p - np.asarray(st.spec.target, float))),
        "yaw_error_rad": float(abs(dyaw)),
        "min_point_height_m": float(min(pts)),
    }


def _joint_report(
    motors: list[str], run: dict[str, Any], plant: Plant, v_max: float, i_max: float
) -> dict[str, Any]:
    x = run["x"]
    q, i = x[plant.q_idx], x[plant.i_idx]
    err = q - run["q_ref"]
    V, V_ff = run["V"], run["V_ff"]
    fb = V - V_ff
    out = {}
    for r, name in enumerate(motors):
        rms_v = float(np.sqrt(np.mean(V[r] ** 2)))
        out[name] = {
            "max_tracking_error_rad": float(np.abs(err[r]).max()),
            "rms_tracking_error_rad": float(np.sqrt(np.mean(err[r] ** 2))),
            "final_tracking_error_rad": float(abs(err[r, -1])),
            "max_abs_current_A": float(np.abs(i[r]).max()),
            "current_limit_A": i_max,
            "max_abs_voltage_V": float(np.abs(V[r]).max()),
            "voltage_limit_V": v_max,
            "saturated_share": float(np.mean(np.abs(run["V_cmd"][r]) > v_max)),
            "feedback_share": float(np.sqrt(np.mean(fb[r] ** 2)) / rms_v) if rms_v > 0 else 0.0,
        }
    return out


def execute_columns(
    summary: dict[str, Any],
    columns: dict[str, np.ndarray],
    ctrl: Controller | None = None,
    *,
    plant_robot: Robot | None = None,
    disturbance_torque: float = 0.0,
) -> Execution:
    """Execute a saved result in closed loop (module docstring).

    ``plant_robot`` replaces the robot of the executed plant (a perturbed model; the controllers
    keep the gains and feed-forward of the result's robot); ``disturbance_torque`` (N m) acts on
    every driven joint over the whole stage.  Returns the report and the time series.
    """
    from .robot import robot_from_dict
    from .spec import problem_from_dict

    ctrl = ctrl or Controller()
    problem = problem_from_dict(summary["problem"])
    robot = robot_from_dict(summary["robot"])
    nominal, motors, x0, st = stage_plant(problem, robot, columns)
    plant = nominal
    if plant_robot is not None:
        plant, _, x0, st = stage_plant(problem, plant_robot, columns)
    gains = cascade_gains(nominal.drive, nominal.inertia, ctrl)
    ref = _reference(problem, columns, motors)
    lim = problem.limits
    run = run_closed_loop(
        plant,
        ref,
        gains,
        ctrl,
        lim.voltage_max,
        x0,
        tau_d=np.full(plant.nd, float(disturbance_torque)),
    )
    nq = 8 if problem.stage == "pushing_stage" else plant.nd
    q_all = run["x"][:nq]
    joints = _joint_report(motors, run, plant, lim.voltage_max, lim.current_max)
    e_opt = summary.get("energies_J") or {}
    report = {
        "stage": problem.stage,
        "name": problem.name,
        "controller": ctrl.model_dump(),
        "gains": gains.as_dict(),
        "stick_width_rad_s": STICK_WIDTH,
        "disturbance_torque_Nm": float(disturbance_torque),
        "failed_at": run["failed_at"],
        "simulated_until_s": float(run["t"][-1]),
        "max_tracking_error_rad": max(j["max_tracking_error_rad"] for j in joints.values()),
        "max_abs_current_A": max(j["max_abs_current_A"] for j in joints.values()),
        "max_abs_voltage_V": max(j["max_abs_voltage_V"] for j in joints.values()),
        "current_limit_A": lim.current_max,
        "voltage_limit_V": lim.voltage_max,
        "within_current_limit": all(
            j["max_abs_current_A"] <= lim.current_max for j in joints.values()
        ),
        "energy": {
            "copper_J": run["copper_J"],
            "electrical_J": run["electrical_J"],
            "optimum_copper_J": e_opt.get("copper"),
            "optimum_electrical_J": e_opt.get("electrical"),
            "copper_ratio": run["copper_J"] / e_opt["copper"] if e_opt.get("copper") else None,
        },
        **_landing(problem, robot, q_all, st),
        "joints": joints,
    }
    return Execution(report, {"motors": motors, "q_slots": plant.q_idx, **run})


def replace_atomic(path: Path, write: Any, suffix: str) -> Path:
    """Write a file by ``write(tmp_path)`` into a temporary file beside ``path``, give it the
    user's umask permissions, and rename it over ``path`` (never a partial file)."""
    import os
    import tempfile

    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=suffix, dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return path


def write_json_atomic(data: Any, path: Path) -> Path:
    """``data`` as indented JSON at ``path``, atomically (:func:`replace_atomic`)."""
    import json

    from .atomic import jsonable

    text = json.dumps(jsonable(data), indent=2) + "\n"
    return replace_atomic(path, lambda tmp: Path(tmp).write_text(text), ".json")


def write_execution(execution: Execution, directory: str | Path) -> Path:
    """Write ``execution.json`` into a result directory atomically (:func:`replace_atomic`)."""
    return write_json_atomic(execution.report, Path(directory) / EXECUTION)

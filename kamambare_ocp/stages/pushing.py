"""The "pushing stage": two diagonal legs cling and move the platform (closed chain).

Model (docs/closed_chain.md): the spanning tree of :mod:`kamambare_ocp.closed_chain` (root at
the first clinging leg's gripper, the platform with the two locked legs in the air, the second
clinging leg cut at its gripper) with the 6-D weld of the cut gripper as loop closure.  The two
hip joints theta1 are passive (section 5, condition 3): only friction and the rotor inertia of
the unpowered motor act there; ``n_d`` = 6 joints are driven.

Two formulations (``pushing_stage.coordinates``), cross-checked in the tests:

``minimal`` (default, :meth:`PushingOCP._build_dae_minimal`)
    The chain's two coordinates ``xi = [theta2, psi]`` (:mod:`kamambare_ocp.coupler`: the femur
    angle and one crank angle of the four-bar), ``q = q(xi)`` in closed form, the loop closed
    identically.  Virtual-work dynamics ``G^T (M qdd + b - tau_joint) = 0`` (eqs. 61-64 in
    these coordinates) with the joint motion lifted as algebraic variables; states ``xi``,
    ``xi_rate`` and the currents; the gripper wrenches by least squares after the solve.
    Index 1, no closure rows, no velocity correction, regular where the weld's Jacobian loses
    rank (legs parallel).

``full`` (:meth:`PushingOCP._build_dae`)
    States ``q`` (8), ``qd`` (8), currents; algebraic ``qdd`` (8), the constraint wrench
    ``lambda`` (6, the surface on the cut gripper at its gripping point, {O} axes), the velocity
    correction ``gamma`` (6); GGL / Posa-style stabilised index-2 form::

        q'  = qd + J_c(q)^T gamma
        qd' = qdd
        L i' = V - R i - k_e n qd                                   (driven joints)
        0   = RNEA(q, qd, qdd; lambda) - tau_joint(i, qd, qdd)      (8)
        0   = Phi(q),  0 = J_c(q) qd                                 (path equalities)

    At the first point (not a collocation point) ``J_c qdd + Jdot qd = 0`` and ``gamma = 0``.
    Boundary conditions ``N^T (q - q_ref) = 0``, ``N^T qd = 0`` at both ends (``N`` a basis of
    ker J_c at the reference).  Supports the set-valued Coulomb friction modes.

``tau_joint = n k_t i - tau_gear - tau_friction - n^2 J_m qdd`` at the driven joints and
``-tau_friction - n^2 J_m qdd`` at the passive ones.

Torque split: ``optimal`` leaves the 6 currents free (4 internal-force directions);
``pseudo_inverse`` adds the KKT conditions of the paper's minimum-norm actuator torques
(eq. 64 with the pseudo-inverse): ``tau_a = S w`` with ``w`` a feasible velocity (``J_c w = 0``;
``w = G alpha`` in minimal coordinates).  :meth:`PushingOCP.baseline` evaluates that split along
the optimised path and reports what the optimal split saves.

Friction: ``friction="smooth"`` (default) uses the robot file's ``tanh(qd / w)`` sign and the
smoothed ``|i|`` of the gear-mesh loss; the solve runs a continuation in the Coulomb friction
and the gear-mesh loss (:attr:`PushingOCP.friction_homotopy`), because the optimum holds the
chain at zero current inside the smoothing band, where cold solves wander.
``friction="coulomb"`` (full coordinates only) makes the sign a set-valued variable ``sigma``
per joint with per-point friction modes (:mod:`.friction_modes`, as in :mod:`.leg_swing`).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from ..closed_chain import ROOT, ClosedChain, min_norm_split
from ..coupler import CouplerCoordinates, choose_crank_leg
from ..errors import InputError, UnreachableError
from ..kinematics import LegKinematics
from ..motor import CURRENT_ABS_EPS, JointDrive, smooth_abs
from ..paper_example import swing_footholds
from ..robot import Robot
from ..singularity import ROTATED_EULER_FRAME
from ..spatial import zyz_angles
from ..spec import Problem, PushingStage
from ..stance import PlanarPose, clinging_pose_ik, foothold_radius, hip_in_world
from ..transcription import DAE, Boundary, CollocationNLP, Guess, Solution, make_grid
from .base import StageOCP
from .common import (
    baseline_report,
    combine_rounds,
    energy_terms,
    objective_integrand,
    quadrature_weights,
    quintic,
    smooth_bump,
)
from .friction_modes import FrictionModeMixin, widen_modes
from .leg_swing import FRICTION_MODELS, MAX_ROUNDS, WARM_OPTIONS

QD_MAX = 1.0  # rad/s, generous bound on joint rates (the stage moves 0.39 m in 40 s)
QDD_MAX = 20.0  # rad/s^2
QD_SCALE = 0.02
QDD_SCALE = 0.005
LAMBDA_SCALE = np.array([50.0, 50.0, 50.0, 10.0, 10.0, 10.0])
LAMBDA_MAX = 1e4
COST_SCALE = 1000.0  # J
#: formulations of the closed chain (module docstring)
COORDINATES = ("minimal", "full")
#: least ``sin^2`` of the angle between the coupler and the follower's crank allowed by the
#: minimal-coordinate chart (coupler.CouplerCoordinates.margin; 0.005: 4 deg)
CHART_MARGIN = 0.005


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


# ------------------------------------------------------------------------------ derivations
def derive_target_yaw(
    robot: Robot,
    footholds: dict[int, np.ndarray],
    target: np.ndarray,
    start_yaw: float,
    foothold_yaw: dict[int, float] | None = None,
) -> float:
    """Platform yaw (rad) at ``target`` for which both clinging legs reach their footholds.

    The first leg's hip is ``rho(h)`` from its foothold and ``L1`` from the centre: two
    candidates; the one where both legs' clinging IK holds, nearest to ``start_yaw``, is kept.
    """
    legs = sorted(footholds)
    rho = foothold_radius(robot, float(target[2]))
    L1 = robot.L["L1"]
    A = np.asarray(footholds[legs[0]], float)[:2]
    P = np.asarray(target, float)[:2]
    d = float(np.linalg.norm(P - A))
    a = (rho**2 - L1**2 + d**2) / (2 * d)
    hh2 = rho**2 - a**2
    if hh2 < 0:
        raise UnreachableError("pushing_stage.target", "the first leg cannot reach the target")
    best = None
    for sgn in (1.0, -1.0):
        m = A + a * (P - A) / d
        perp = np.array([-(P - A)[1], (P - A)[0]]) / d
        E = m + sgn * math.sqrt(hh2) * perp
        e = hip_in_world(robot, legs[0], PlanarPose(np.zeros(3), 0.0))[:2]
        yaw = _wrap(math.atan2(E[1] - P[1], E[0] - P[0]) - math.atan2(e[1], e[0]))
        pose = PlanarPose(np.asarray(target, float), yaw)
        try:
            for leg in legs:
                clinging_pose_ik(robot, leg, pose, footholds[leg], gripper_yaw=0.0, tol=1e-6)
        except UnreachableError:
            continue
        dist = abs(_wrap(yaw - start_yaw))
        if best is None or dist < best[0]:
            best = (dist, yaw)
    if best is None:
        raise UnreachableError("pushing_stage.target", "no platform yaw lets both legs cling")
    return best[1]


def derive_foothold_yaw(
    robot: Robot,
    footholds: dict[int, np.ndarray],
    start: np.ndarray,
    start_yaw: float,
    target: np.ndarray,
    target_yaw: float,
) -> dict[int, float]:
    """Gripper-frame yaw (rad) of each clinging foothold that centres its tibia roll theta4.

    The paper's ``^O R_A = I`` (eqs. 2-4) is kept for the first leg (frame {O} sits at its
    foothold).  For the second leg it makes theta4 pass through +-180 deg in the paper's
    example (from -127.8 deg to -206.2 deg, outside the joint range); a gripper can grasp at
    any yaw about the normal, so the yaw is chosen that puts theta4 symmetric about 0 between
    the start and the target configuration (the change of theta4 is the short way round,
    which is what the continuous coupler motion does: checked in the tests).
    """
    legs = sorted(footholds)
    out = {legs[0]: 0.0}
    for leg in legs[1:]:
        q0 = clinging_pose_ik(
            robot, leg, PlanarPose(start, start_yaw), footholds[leg], gripper_yaw=0.0
        )
        q1 = clinging_pose_ik(
            robot, leg, PlanarPose(target, target_yaw), footholds[leg], gripper_yaw=0.0
        )
        t0 = q0[3]
        t1 = t0 + _wrap(q1[3] - t0)
        # theta4 = yaw0 - gripper_yaw: a gripper yaw c shifts theta4 by -c
        out[leg] = _wrap(0.5 * (t0 + t1))
    return out


def lift_leg(robot: Robot, leg: int, pose: PlanarPose, q: np.ndarray, lift: float) -> np.ndarray:
    """Raise a clinging leg's tip ``lift`` m off the surface, the tibia kept normal (theta3 =
    -theta2), theta1 and theta4 kept (Newton on theta2)."""
    kin = LegKinematics(robot, leg)
    T = pose.matrix()
    qq = np.array(q, float)
    for _ in range(50):
        z = float((T[:3, :3] @ np.array(kin.fk_air(qq)[1]).ravel() + T[:3, 3])[2])
        h = 1e-7
        q2 = qq.copy()
        q2[1] += h
        q2[2] -= h
        z2 = float((T[:3, :3] @ np.array(kin.fk_air(q2)[1]).ravel() + T[:3, 3])[2])
        step = (lift - z) / ((z2 - z) / h)
        qq[1] += step
        qq[2] -= step
        if abs(step) < 1e-14:
            break
    return qq


def derive_locked(
    robot: Robot, clinging: list[int], target: np.ndarray, target_yaw: float, lift: float
) -> dict[int, np.ndarray]:
    """Locked angles of the legs in the air: at the end pose their tips are ``lift`` above the
    footholds the swing stage starts from (paper_example.swing_footholds), tibia normal,
    theta4 = 0."""
    air = [k for k in (1, 2, 3, 4) if k not in clinging]
    pose = PlanarPose(np.asarray(target, float), target_yaw)
    out = {}
    for leg in air:
        foot, _ = swing_footholds(robot, leg, pose)
        q = clinging_pose_ik(robot, leg, pose, foot, theta4=0.0)
        out[leg] = lift_leg(robot, leg, pose, q, lift)
    return out


# ------------------------------------------------------------------------------ set-up
@dataclass
class PushingSetup:
    """Everything resolved from the problem file before the NLP is built."""

    problem: Problem
    robot: Robot
    spec: PushingStage
    chain: ClosedChain
    footholds: dict[int, np.ndarray]
    foothold_yaw: dict[int, float]
    locked: dict[int, np.ndarray]
    yaw_start: float
    yaw_target: float
    q_start: np.ndarray
    q_target: np.ndarray
    drive: JointDrive
    driven: np.ndarray
    passive: np.ndarray
    joint_names: list[str]
    extras: dict[str, Any] = field(default_factory=dict)

    @property
    def motor_names(self) -> list[str]:
        return [self.joint_names[k] for k in self.driven]


def setup_pushing(problem: Problem, robot: Robot | None = None) -> PushingSetup:
    """Resolve footholds, end configurations, locked legs and the closed-chain model."""
    robot = robot or problem.resolved_robot()
    spec = problem.pushing_stage
    if spec is None:
        raise InputError("pushing_stage", "missing section")
    legs = sorted(spec.clinging)
    footholds = {k: np.array([*spec.clinging[k], 0.0]) for k in legs}
    start, target = np.array(spec.start), np.array(spec.target)
    y0 = math.radians(spec.start_yaw_deg)
    if spec.target_yaw_deg is None:
        y1 = derive_target_yaw(robot, footholds, target, y0)
    else:
        y1 = math.radians(spec.target_yaw_deg)
    if spec.foothold_yaw_deg:
        fy = {k: math.radians(spec.foothold_yaw_deg.get(k, 0.0)) for k in legs}
    else:
        fy = {k: 0.0 for k in legs}
    if spec.locked:
        locked = {k: np.array(v, float) for k, v in spec.locked.items()}
    else:
        locked = derive_locked(robot, legs, target, y1, spec.locked_lift)
    q_ends = []
    for name, P, yaw in (("start", start, y0), ("target", target, y1)):
        pose = PlanarPose(P, yaw)
        q_leg = {
            k: clinging_pose_ik(
                robot, k, pose, footholds[k], gripper_yaw=fy[k], field=f"pushing_stage.{name}"
            )
            for k in legs
        }
        q_ends.append(np.r_[q_leg[legs[0]], q_leg[legs[1]]])
    cc = ClosedChain(robot, footholds, locked, fy)
    q_start = cc.project(q_ends[0])
    q_target = cc.project(q_ends[1])
    passive = np.array(sorted(4 * k + (j - 1) for k in (0, 1) for j in spec.passive_joints))
    driven = np.array([k for k in range(8) if k not in passive])
    return PushingSetup(
        problem,
        robot,
        spec,
        cc,
        footholds,
        fy,
        locked,
        y0,
        y1,
        q_start,
        q_target,
        JointDrive.from_robot(robot),
        driven,
        passive,
        cc.joint_names,
    )


@dataclass
class _PathRows:
    """Path-constraint rows of a DAE being built: expressions, bounds and scales."""

    expr: list[ca.SX] = field(default_factory=list)
    lb: list[np.ndarray] = field(default_factory=list)
    ub: list[np.ndarray] = field(default_factory=list)
    scale: list[np.ndarray] = field(default_factory=list)

    def add(self, expr: ca.SX, lb: float | np.ndarray, ub: float | np.ndarray, scale) -> None:
        """Rows ``lb <= expr <= ub`` (broadcast to the size of ``expr``), scaled by ``scale``."""
        n = expr.numel()
        self.expr.append(expr)
        self.lb.append(np.broadcast_to(lb, (n,)))
        self.ub.append(np.broadcast_to(ub, (n,)))
        self.scale.append(np.broadcast_to(scale, (n,)))


def _assemble_dae(
    names: tuple[list[str], list[str], list[str]],
    symbols: tuple[ca.SX, ca.SX, ca.SX, ca.SX],
    exprs: tuple[ca.SX, ca.SX, ca.SX],
    rows: _PathRows,
    mass: np.ndarray,
    bounds: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float],
    scales: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> DAE:
    """The :class:`DAE` from the symbols ``(x, z, V, s)``, the right-hand side, algebraic
    residuals and cost integrand, the path rows, the mass diagonal, the bounds
    ``(x_lb, x_ub, z_lb, z_ub, V_max)`` and the scales ``(x, z, ode, alg)`` (voltages: 5 V)."""
    args, argn = list(symbols), ["x", "z", "u", "s"]
    rhs, alg, cost = exprs
    x_lb, x_ub, z_lb, z_ub, Vm = bounds
    x_scale, z_scale, ode_scale, alg_scale = scales
    nu = symbols[2].numel()
    return DAE(
        tuple(names[0]),
        tuple(names[1]),
        tuple(names[2]),
        ca.Function("ode", args, [rhs], argn, ["rhs"]),
        ca.Function("alg", args, [alg], argn, ["res"]),
        ca.Function("path", args, [ca.vertcat(*rows.expr)], argn, ["h"]),
        ca.Function("cost", args, [cost], argn, ["l"]),
        mass,
        x_lb,
        x_ub,
        z_lb,
        z_ub,
        np.full(nu, -Vm),
        np.full(nu, Vm),
        np.concatenate(rows.lb),
        np.concatenate(rows.ub),
        x_scale,
        z_scale,
        np.full(nu, 5.0),
        ode_scale,
        alg_scale,
        np.concatenate(rows.scale),
    )


def _selection(idx: np.ndarray, n: int = 8) -> np.ndarray:
    S = np.zeros((len(idx), n))
    S[np.arange(len(idx)), idx] = 1.0
    return S


# ------------------------------------------------------------------------------ the OCP
class PushingOCP(FrictionModeMixin, StageOCP):
    """The pushing-stage OCP built from a :class:`Problem` with ``stage: pushing_stage``."""

    def __init__(
        self,
        problem: Problem,
        ipopt_options: dict[str, Any] | None = None,
        gamma_max: float | None = None,
        *,
        friction: str = "smooth",
        coordinates: str | None = None,
    ) -> None:
        t0 = time.perf_counter()
        if friction not in FRICTION_MODELS:
            raise ValueError(f"friction must be one of {FRICTION_MODELS}, got {friction!r}")
        self.friction = friction
        self.problem = problem
        self.setup = setup_pushing(problem)
        coordinates = coordinates or self.setup.spec.coordinates
        if coordinates not in COORDINATES:
            raise ValueError(f"coordinates must be one of {COORDINATES}, got {coordinates!r}")
        if coordinates == "minimal" and friction == "coulomb":
            raise ValueError(
                "Coulomb friction modes need coordinates='full' (bounds on joint rates)"
            )
        self.coordinates = coordinates
        self.coupler: CouplerCoordinates | None = None
        if coordinates == "minimal":
            st = self.setup
            leg = choose_crank_leg(st.chain, [st.q_start, st.q_target])
            self.coupler = CouplerCoordinates(st.chain, st.q_start, leg)
        self.robot = self.setup.robot
        self.full = problem.electrical_model == "full"
        self.pinv = self.setup.spec.torque_split == "pseudo_inverse"
        self._best: Solution | None = None
        self._lift: float | None = None
        self._last: Solution | None = None
        self._wrench_fn: dict[int, ca.Function] = {}
        self._homotopy_cache: dict[float, PushingOCP] = {}
        self._ipopt_options = ipopt_options
        if gamma_max is not None:
            self.gamma_max = gamma_max
        if self.coupler is None:
            self.dae, self.boundary, self.layout = self._build_dae()
        else:
            self.dae, self.boundary, self.layout = self._build_dae_minimal()
        tr = problem.transcription
        self.grid = make_grid(tr.method, tr.degree, problem.horizon.nodes, problem.horizon.duration)
        self.nlp = CollocationNLP(
            self.dae,
            self.boundary,
            self.grid,
            cost_scale=COST_SCALE,
            solver_options={
                "max_iter": problem.solver.max_iter,
                "tol": problem.solver.tol,
                "print_level": problem.solver.print_level,
                "linear_solver": problem.solver.linear_solver,
                # "acceptable" must still mean feasible (Ipopt's default allows 1e-2)
                "acceptable_constr_viol_tol": 1e-7,
                # the KKT systems of this NLP are badly conditioned: with MUMPS's default pivot
                # tolerance (1e-6) Ipopt regularises every step and creeps or stops with
                # Error_In_Step_Computation; 1e-4 turned a 400-iteration failure into 56
                # iterations (N = 20, smooth drive) and made the full drive converge at N = 10
                **({"mumps_pivtol": 1e-4} if problem.solver.linear_solver == "mumps" else {}),
                **(ipopt_options or {}),
            },
            parallel=self.map_threads,
        )
        self._base_lbx, self._base_ubx = self.nlp.lbx.copy(), self.nlp.ubx.copy()
        self.modes: np.ndarray | None = None
        self.build_time = time.perf_counter() - t0

    #: bound on the velocity correction gamma (see :meth:`_build_dae`)
    gamma_max = float(np.inf)
    #: threads of the mapped per-point evaluations (CasADi "thread" map; the evaluations are
    #: about 3/4 of the solve time: N = 50 took 32.3 s with 1 thread, 21.6 s with 2, the same
    #: iterates)
    map_threads = min(4, os.cpu_count() or 1)
    #: minimal coordinates: scales of the rates (rad/s) and accelerations (rad/s^2)
    rate_scale = QD_SCALE
    acc_scale = QDD_SCALE

    @property
    def n_joints(self) -> int:
        return 8

    def motors(self) -> list[str]:
        """Names of the driven motors, ``leg<l>_theta<j>``."""
        return self.setup.motor_names

    # ------------------------------------------------------------------ torques
    def joint_torques(self, i: ca.SX, qd: ca.SX, qdd: ca.SX, sig: ca.SX | None = None) -> ca.SX:
        """Torques the drives deliver to the links (8,): motor torque at the driven joints,
        only friction and rotor inertia at the passive ones.  With ``sig`` (8,) the friction
        sign is that variable (Coulomb friction modes), else the smoothed ``sgn(qd)``."""
        st = self.setup
        drv = st.drive
        m, f = st.robot.motor, st.robot.friction
        nk = m.gear_ratio * m.torque_constant
        Jr = drv.reflected_inertia()
        out = []
        for k in range(8):
            if sig is None:
                fr = drv.friction_torque(qd[k])
            else:
                fr = f.coulomb * sig[k] + f.viscous * qd[k]
            if k in st.passive:
                out.append(-fr - Jr * qdd[k])
                continue
            r = int(np.where(st.driven == k)[0][0])
            if sig is None:
                out.append(drv.link_torque(i[r], qd[k], qdd[k]))
            else:
                gl = (1 - m.gear_efficiency) * nk * smooth_abs(i[r]) * sig[k]
                out.append(nk * i[r] - gl - fr - Jr * qdd[k])
        return ca.vertcat(*out)

    # ------------------------------------------------------------------ the DAE
    def _build_dae(self) -> tuple[DAE, Boundary, dict[str, slice]]:
        st = self.setup
        cc = st.chain
        rb = st.robot
        drv = st.drive
        m = rb.motor
        nd = len(st.driven)
        lim = self.problem.limits
        q, qd, qdd = (ca.SX.sym(k, 8) for k in ("q", "qd", "qdd"))
        lam, gam = ca.SX.sym("lambda", 6), ca.SX.sym("gamma", 6)
        i = ca.SX.sym("i", nd)
        V = ca.SX.sym("V", nd)
        w = ca.SX.sym("w", 8)
        s = ca.SX.sym("s")
        coul = self.friction == "coulomb"
        sig = ca.SX.sym("sigma", 8) if coul else None
        J = cc.constraint_jacobian(q)
        tau_rb, _, _ = cc.rnea_expr(q, qd, qdd, lam)
        dyn = tau_rb - self.joint_torques(i, qd, qdd, sig)
        qd_d = ca.vertcat(*[qd[int(k)] for k in st.driven])
        emf = drv.back_emf(qd_d)
        names = st.joint_names
        mot = st.motor_names
        if self.full:
            x = ca.vertcat(q, qd, i)
            z_parts = [qdd, lam, gam]
            rhs = ca.vertcat(qd + J.T @ gam, qdd, V - m.resistance * i - emf)
            mass = np.r_[np.ones(16), np.full(nd, m.inductance)]
            alg = [dyn]
            alg_scale = [np.ones(8)]
            x_names = names + [f"{n}_rate" for n in names] + [f"{n}_current" for n in mot]
        else:
            x = ca.vertcat(q, qd)
            z_parts = [qdd, lam, gam, i]
            rhs = ca.vertcat(qd + J.T @ gam, qdd)
            mass = np.ones(16)
            alg = [dyn, V - m.resistance * i - emf]
            alg_scale = [np.ones(8), np.ones(nd)]
            x_names = names + [f"{n}_rate" for n in names]
        z_names = [f"{n}_acc" for n in names] + [f"lambda_{k}" for k in range(6)]
        z_names += [f"gamma_{k}" for k in range(6)]
        if not self.full:
            z_names += [f"{n}_current" for n in mot]
        if self.pinv:
            tau_j = self.joint_torques(i, qd, qdd, sig)
            tau_a = ca.vertcat(*[tau_j[int(k)] for k in st.driven])
            alg += [J @ w, tau_a - ca.DM(_selection(st.driven)) @ w]
            alg_scale += [np.full(6, 1.0), np.ones(nd)]
            z_parts.append(w)
            z_names += [f"w_{k}" for k in range(8)]
        if coul:
            sig_off = sum(int(v.numel()) for v in z_parts)
            z_parts.append(sig)
            z_names += [f"{n}_friction_sign" for n in names]
        z = ca.vertcat(*z_parts)
        u_names = [f"{n}_voltage" for n in mot]
        # ---- path constraints
        rows = _PathRows()
        add = rows.add
        add(cc.closure(q), 0.0, 0.0, 1e-3)
        add(J @ qd, 0.0, 0.0, 1e-3)
        self._pose_rows(rows, q)
        # ---- bounds and scales
        jl = np.array(rb.joint_limits.as_list() * 2)
        I, Vm = lim.current_max, lim.voltage_max
        nz = z.numel()
        z_lb, z_ub = np.full(nz, -np.inf), np.full(nz, np.inf)
        z_lb[:8], z_ub[:8] = -QDD_MAX, QDD_MAX
        z_lb[8:14], z_ub[8:14] = -LAMBDA_MAX, LAMBDA_MAX
        # the velocity correction vanishes along exact solutions; bounded, it cannot be used
        # as a loophole (a large gamma lets q move tangentially with small qd: no back-EMF)
        z_lb[14:20], z_ub[14:20] = -self.gamma_max, self.gamma_max
        z_scale = np.r_[np.full(8, QDD_SCALE), LAMBDA_SCALE, np.full(6, 1e-3)]
        if self.full:
            x_lb = np.r_[jl[:, 0], np.full(8, -QD_MAX), np.full(nd, -I)]
            x_ub = np.r_[jl[:, 1], np.full(8, QD_MAX), np.full(nd, I)]
            x_scale = np.r_[np.ones(8), np.full(8, QD_SCALE), np.ones(nd)]
            ode_scale = np.r_[
                np.full(8, QD_SCALE), np.full(8, QDD_SCALE), np.full(nd, m.resistance)
            ]
        else:
            x_lb = np.r_[jl[:, 0], np.full(8, -QD_MAX)]
            x_ub = np.r_[jl[:, 1], np.full(8, QD_MAX)]
            x_scale = np.r_[np.ones(8), np.full(8, QD_SCALE)]
            ode_scale = np.r_[np.full(8, QD_SCALE), np.full(8, QDD_SCALE)]
            z_lb[20 : 20 + nd], z_ub[20 : 20 + nd] = -I, I
            z_scale = np.r_[z_scale, np.ones(nd)]
        if self.pinv:
            z_scale = np.r_[z_scale, np.full(8, 10.0)]
        if coul:
            z_lb[sig_off : sig_off + 8], z_ub[sig_off : sig_off + 8] = -1.0, 1.0
            z_scale = np.r_[z_scale, np.ones(8)]
        cost = objective_integrand(self.problem.objective, drv, V, i, qd_d)
        dae = _assemble_dae(
            (x_names, z_names, u_names),
            (x, z, V, s),
            (rhs, ca.vertcat(*alg), cost),
            rows,
            mass,
            (x_lb, x_ub, z_lb, z_ub, Vm),
            (x_scale, z_scale, ode_scale, np.concatenate(alg_scale)),
        )
        # ---- boundary conditions
        nx = x.numel()
        xs, zs, us = ca.SX.sym("x", nx), ca.SX.sym("z", nz), ca.SX.sym("u", nd)
        N0 = cc.tangent_basis(st.q_start)
        Nf = cc.tangent_basis(st.q_target)
        q0, qd0 = xs[:8], xs[8:16]
        init = [
            ca.DM(N0.T) @ (q0 - ca.DM(st.q_start)),
            ca.DM(N0.T) @ qd0 / QD_SCALE,
            (cc.constraint_jacobian(q0) @ zs[:8] + cc.jdot_qd(q0, qd0)) / QDD_SCALE,
            zs[14:20] / 1e-3,
        ]
        if self.full:
            init.append(
                us
                - m.resistance * xs[16:]
                - drv.back_emf(ca.vertcat(*[qd0[int(k)] for k in st.driven]))
            )
        initial = ca.Function("initial", [xs, zs, us], [ca.vertcat(*init)])
        term = ca.vertcat(
            ca.DM(Nf.T) @ (xs[:8] - ca.DM(st.q_target)), ca.DM(Nf.T) @ xs[8:16] / QD_SCALE
        )
        terminal = ca.Function("terminal", [xs, zs, us], [term])
        bnd = Boundary(
            np.full(nx, np.nan), initial, np.ones(initial.size1_out(0)), terminal, np.ones(4)
        )
        layout = {"nd": nd}
        if coul:
            layout["sig"] = sig_off
        return dae, bnd, layout

    # ------------------------------------------------------------------ minimal coordinates
    def _build_dae_minimal(self) -> tuple[DAE, Boundary, dict[str, Any]]:
        """The DAE in the chain's two coordinates ``xi = [theta2, psi]`` (:mod:`..coupler`).

        The map ``q(xi)``, ``qd = G xi_rate``, ``qdd = G xi_acc + Gdot xi_rate`` satisfies the
        loop closure identically, so there are neither closure rows nor a velocity correction;
        the dynamics are the virtual-work equations of the paper (eqs. 61-64) in these
        coordinates, ``G^T (M qdd + b - tau_joint) = 0``: the constraint wrench does no work on
        the feasible motions and drops out.  Carried as algebraic variables (a lifted form: the
        Hessians are those of the RNEA and of the map, not of their composition) the joint
        motion ``q, qd, qdd`` (8 each) is tied to the map by 24 equations::

            xi' = xi_rate,  xi_rate' = xi_acc,  L i' = V - R i - k_e n qd     (driven joints)
            0   = G(xi)^T (RNEA(q, qd, qdd) - tau_joint(i, qd, qdd))           (2)
            0   = q - q(xi),  qd - G xi_rate,  qdd - G xi_acc - Gdot xi_rate    (24)

        index 1 (``G^T M G`` is positive definite on the chart), with no singularity where the
        weld's Jacobian ``J_c`` loses rank (the two legs parallel).  The gripper wrenches are
        recovered after the solve (:meth:`constraint_wrench`).  Joint limits and rates of
        theta1 and theta4 are path rows; theta2 = -theta3 is bounded through ``xi``.
        """
        st = self.setup
        cc = st.chain
        rb = st.robot
        drv = st.drive
        m = rb.motor
        cp = self.coupler
        assert cp is not None
        nd = len(st.driven)
        lim = self.problem.limits
        rs, acs = self.rate_scale, self.acc_scale
        xi, xid, xidd = ca.SX.sym("xi", 2), ca.SX.sym("xi_rate", 2), ca.SX.sym("xi_acc", 2)
        q, qd, qdd = (ca.SX.sym(k, 8) for k in ("q", "qd", "qdd"))
        i = ca.SX.sym("i", nd)
        V = ca.SX.sym("V", nd)
        al = ca.SX.sym("alpha", 2)
        s = ca.SX.sym("s")
        q_m, qd_m, qdd_m = cp.motion(xi, xid, xidd)
        G = cp.velocity_map(xi)
        tau_rb, _, _ = cc.rnea_expr(q, qd, qdd, None)
        tau_j = self.joint_torques(i, qd, qdd)
        qd_d = ca.vertcat(*[qd[int(k)] for k in st.driven])
        emf = drv.back_emf(qd_d)
        names, mot = st.joint_names, st.motor_names
        crank = f"leg{cp.crank_leg}_crank_angle"
        x_names = ["femur_angle", crank, "femur_angle_rate", f"{crank}_rate"]
        z_names = ["femur_angle_acc", f"{crank}_acc"]
        z_names += names + [f"{n}_rate" for n in names] + [f"{n}_acc" for n in names]
        z_parts = [xidd, q, qd, qdd]
        alg = [G.T @ (tau_rb - tau_j), q - q_m, qd - qd_m, qdd - qdd_m]
        alg_scale = [np.ones(2), np.ones(8), np.full(8, rs), np.full(8, acs)]
        # offsets in z of the lifted joint motion
        layout: dict[str, Any] = {"nd": nd, "coordinates": "minimal", "q": 2, "qd": 10, "qdd": 18}
        if self.full:
            x = ca.vertcat(xi, xid, i)
            rhs = ca.vertcat(xid, xidd, V - m.resistance * i - emf)
            mass = np.r_[np.ones(4), np.full(nd, m.inductance)]
            x_names += [f"{n}_current" for n in mot]
        else:
            x = ca.vertcat(xi, xid)
            layout["i"] = 26
            z_parts.append(i)
            rhs = ca.vertcat(xid, xidd)
            mass = np.ones(4)
            alg.append(V - m.resistance * i - emf)
            alg_scale.append(np.ones(nd))
            z_names += [f"{n}_current" for n in mot]
        if self.pinv:
            tau_a = ca.vertcat(*[tau_j[int(k)] for k in st.driven])
            alg.append(tau_a - ca.DM(_selection(st.driven)) @ G @ al)
            alg_scale.append(np.ones(nd))
            layout["alpha"] = sum(int(v.numel()) for v in z_parts)
            z_parts.append(al)
            z_names += ["alpha_0", "alpha_1"]
        z = ca.vertcat(*z_parts)
        u_names = [f"{n}_voltage" for n in mot]
        # ---- path constraints
        rows = _PathRows()
        add = rows.add
        jl = np.array(rb.joint_limits.as_list() * 2)
        jrows = [0, 3, 4, 7]  # theta1 and theta4 of both legs
        add(cp.margin(xi), CHART_MARGIN, np.inf, 0.05)
        self._pose_rows(rows, q)
        # ---- bounds (the joint limits and rate bounds act on the lifted q, qd) and scales
        th_lo = max(jl[1, 0], -jl[2, 1])
        th_hi = min(jl[1, 1], -jl[2, 0])
        I, Vm = lim.current_max, lim.voltage_max
        nz = z.numel()
        z_lb, z_ub = np.full(nz, -np.inf), np.full(nz, np.inf)
        z_lb[:2], z_ub[:2] = -QDD_MAX, QDD_MAX
        z_lb[2 + np.array(jrows)], z_ub[2 + np.array(jrows)] = jl[jrows, 0], jl[jrows, 1]
        z_lb[10:18], z_ub[10:18] = -QD_MAX, QD_MAX
        z_scale = np.r_[np.full(2, acs), np.ones(8), np.full(8, rs), np.full(8, acs)]
        x_lb = np.r_[th_lo, -np.inf, np.full(2, -QD_MAX)]
        x_ub = np.r_[th_hi, np.inf, np.full(2, QD_MAX)]
        x_scale = np.r_[np.ones(2), np.full(2, rs)]
        ode_scale = np.r_[np.full(2, rs), np.full(2, acs)]
        if self.full:
            x_lb, x_ub = np.r_[x_lb, np.full(nd, -I)], np.r_[x_ub, np.full(nd, I)]
            x_scale = np.r_[x_scale, np.ones(nd)]
            ode_scale = np.r_[ode_scale, np.full(nd, m.resistance)]
        else:
            o = layout["i"]
            z_lb[o : o + nd], z_ub[o : o + nd] = -I, I
            z_scale = np.r_[z_scale, np.ones(nd)]
        if self.pinv:
            z_scale = np.r_[z_scale, np.full(2, 10.0)]
        cost = objective_integrand(self.problem.objective, drv, V, i, qd_d)
        dae = _assemble_dae(
            (x_names, z_names, u_names),
            (x, z, V, s),
            (rhs, ca.vertcat(*alg), cost),
            rows,
            mass,
            (x_lb, x_ub, z_lb, z_ub, Vm),
            (x_scale, z_scale, ode_scale, np.concatenate(alg_scale)),
        )
        # ---- boundary conditions: at rest at both ends, steady currents at the start
        nx = x.numel()
        xi0 = cp.coordinates(st.q_start)
        xi1 = cp.coordinates(st.q_target)
        self.xi_ends = (xi0, xi1)
        x0 = np.full(nx, np.nan)
        x0[:4] = np.r_[xi0, 0.0, 0.0]
        xs, zs, us = ca.SX.sym("x", nx), ca.SX.sym("z", nz), ca.SX.sym("u", nd)
        initial = None
        if self.full:
            initial = ca.Function("initial", [xs, zs, us], [us - m.resistance * xs[4:]])
        term = ca.vertcat(xs[:2] - ca.DM(xi1), xs[2:4] / rs)
        terminal = ca.Function("terminal", [xs, zs, us], [term])
        bnd = Boundary(x0, initial, np.ones(nd) if self.full else None, terminal, np.ones(4))
        return dae, bnd, layout

    def constraint_wrench(
        self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, i: np.ndarray
    ) -> np.ndarray:
        """The surface wrench on the cut gripper, ``lambda`` (6, P) (N, N m, {O} axes at its
        gripping point), from ``J_c^T lambda = M qdd + b - tau_joint`` by least squares (the
        minimum-norm wrench where ``J_c`` loses rank: there the rigid model leaves one moment
        component statically indeterminate)."""
        cc = self.setup.chain
        P = q.shape[1]
        if P not in self._wrench_fn:
            qs, qds, qdds = (ca.SX.sym(k, 8) for k in ("q", "qd", "qdd"))
            i_s = ca.SX.sym("i", len(self.setup.driven))
            r = cc.rnea_expr(qs, qds, qdds, None)[0] - self.joint_torques(i_s, qds, qdds)
            self._wrench_fn[P] = ca.Function(
                "wrench_residual", [qs, qds, qdds, i_s], [r, cc.constraint_jacobian(qs)]
            ).map(P)
        r, J = (np.array(v, float) for v in self._wrench_fn[P](q, qd, qdd, i))
        lam = np.zeros((6, P))
        for k in range(P):
            lam[:, k] = np.linalg.lstsq(J[:, 8 * k : 8 * k + 8].T, r[:, k], rcond=None)[0]
        return lam

    def _pose_rows(self, rows: _PathRows, q: ca.SX) -> None:
        """Rows that depend on the configuration only, common to both formulations.

        Clearance: on the closure manifold the platform is parallel to the surface, so every
        point's height is the platform height plus a constant: the knees of the clinging legs
        stay L4 + L5 up, their hips and joints 2 at the platform height, each point of a locked
        leg at a fixed offset.  One row (the lowest point) keeps them all clear; separate rows
        would be duplicates and break LICQ when active.  Then the optional
        ``singularity_margin`` on both clinging legs.
        """
        st = self.setup
        self.lowest_offset = self._lowest_offset()
        T_P = st.chain.kinematics(q)[0]
        rows.add(T_P[2, 3] + self.lowest_offset, st.spec.clearance.surface, np.inf, 0.05)
        if self.problem.singularity_margin is not None:
            from ..singularity import clinging_leg_singularity_margin_function

            mg = self.problem.singularity_margin
            for k, leg in enumerate(st.chain.legs):
                f = clinging_leg_singularity_margin_function(st.robot, leg)
                rows.add(f(q[4 * k : 4 * k + 4]), mg, np.inf, max(mg, 1e-3))

    def _lowest_offset(self) -> float:
        """Height (m) of the lowest point of the platform and the locked legs below the
        platform plane (on the closure manifold every such point keeps its offset)."""
        rb = self.setup.robot
        offsets = [0.0]
        for leg, ql in self.setup.locked.items():
            outs = LegKinematics(rb, leg).fk_air(ca.DM(ql))
            offsets += [float(np.array(p_, float).ravel()[2]) for p_ in outs[1:]]
        return min(offsets)

    def _minimal_guess(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> tuple:
        """``xi, xi_rate, xi_acc`` (2, P) of a joint motion on the closure (least squares on
        ``qd = G xi_rate`` and ``qdd - Gdot xi_rate = G xi_acc``)."""
        cp = self.coupler
        assert cp is not None
        P = q.shape[1]
        xi = np.array([cp.coordinates(q[:, k]) for k in range(P)]).T
        xi[1] = np.unwrap(xi[1])
        xid, xidd = np.zeros((2, P)), np.zeros((2, P))
        for k in range(P):
            G = np.array(cp.velocity_map(xi[:, k]), float)
            xid[:, k] = np.linalg.lstsq(G, qd[:, k], rcond=None)[0]
            gd = np.array(cp.motion(xi[:, k], xid[:, k], np.zeros(2))[2], float).ravel()
            xidd[:, k] = np.linalg.lstsq(G, qdd[:, k] - gd, rcond=None)[0]
        return xi, xid, xidd

    # ------------------------------------------------------------------ reference path
    #: ``"constant_height"`` (default): the plain coupler curve; ``"lifted"``: the coupler path
    #: with the platform raised to the height of least holding loss in the middle of the stage.
    guess_strategy = "constant_height"
    #: fraction of t_f over which the lifted guess rises (and, at the end, comes down)
    LIFT_RAMP = 0.15

    def _march(self, t: np.ndarray, c: np.ndarray, cd: np.ndarray, cdd: np.ndarray) -> dict:
        """Joint motion with the root leg's (theta2, theta3, theta4) prescribed as ``c, cd, cdd``
        (3, n): the other coordinates by Newton
        projection onto the closure (marched in small steps to stay on the branch), the rates
        and accelerations from ``[J_c; E] qd = [0; cd]`` and
        ``[J_c; E] qdd = [-Jdot qd; cdd]``."""
        st = self.setup
        cc = st.chain
        idx = [ROOT[2], ROOT[3], ROOT[4]]
        fixed = np.zeros(8, bool)
        fixed[idx] = True
        E = _selection(np.array(idx))
        n = len(t)
        qs, qds, qdds = (np.zeros((8, n)) for _ in range(3))
        q = st.q_start.copy()
        c_prev = q[idx].copy()
        for k in range(n):
            steps = max(1, int(math.ceil(np.abs(c[:, k] - c_prev).max() / 0.02)))
            for a in np.linspace(0.0, 1.0, steps + 1)[1:]:
                qt = q.copy()
                qt[idx] = c_prev + a * (c[:, k] - c_prev)
                q = cc.project(qt, fixed=fixed)
            c_prev = c[:, k].copy()
            J = np.array(cc.constraint_jacobian(q), float)
            K = np.vstack([J, E])
            qd = np.linalg.lstsq(K, np.r_[np.zeros(6), cd[:, k]], rcond=None)[0]
            jd = np.array(cc.jdot_qd(q, qd), float).ravel()
            qdd = np.linalg.lstsq(K, np.r_[-jd, cdd[:, k]], rcond=None)[0]
            qs[:, k], qds[:, k], qdds[:, k] = q, qd, qdd
        return {"q": qs, "qd": qds, "qdd": qdds}

    def _theta2(self, h: np.ndarray) -> np.ndarray:
        """theta2 of a clinging leg (knee-outside branch) at platform height h."""
        L = self.robot.L
        s2 = (L["L4"] + L["L5"] - h) / L["L3"]
        return np.arctan2(s2, np.sqrt(np.clip(1 - s2**2, 0.0, 1.0)))

    def _fixed_coordinates(self, t: np.ndarray, lift: float | None) -> tuple[np.ndarray, ...]:
        T = self.problem.horizon.duration
        st = self.setup
        q0, q1 = st.q_start, st.q_target
        sig, dsig, ddsig = quintic(np.clip(t / T, 0.0, 1.0))
        dsig, ddsig = dsig / T, ddsig / T**2
        h0 = float(self.setup.spec.start[2])
        h1 = float(self.setup.spec.target[2])
        h = h0 + (h1 - h0) * sig
        hd = (h1 - h0) * dsig
        hdd = (h1 - h0) * ddsig
        if lift is not None:
            Tr = self.LIFT_RAMP * T
            up, dup, ddup = quintic(np.clip(t / Tr, 0.0, 1.0))
            dn, ddn, dddn = quintic(np.clip((T - t) / Tr, 0.0, 1.0))
            r = up * dn
            rd = dup / Tr * dn - up * ddn / Tr
            rdd = ddup / Tr**2 * dn - 2 * dup * ddn / Tr**2 + up * dddn / Tr**2
            b, bd, bdd = h, hd, hdd
            h = b * (1 - r) + lift * r
            hd = bd * (1 - r) + (lift - b) * rd
            hdd = bdd * (1 - r) - 2 * bd * rd + (lift - b) * rdd
        # theta2(h) and its derivatives by central differences in h
        eps = 1e-6
        th = self._theta2(h)
        d1 = (self._theta2(h + eps) - self._theta2(h - eps)) / (2 * eps)
        d2 = (self._theta2(h + eps) - 2 * th + self._theta2(h - eps)) / eps**2
        th_d = d1 * hd
        th_dd = d2 * hd**2 + d1 * hdd
        k4 = ROOT[4]
        c = np.vstack([th, -th, q0[k4] + (q1[k4] - q0[k4]) * sig])
        cd = np.vstack([th_d, -th_d, (q1[k4] - q0[k4]) * dsig])
        cdd = np.vstack([th_dd, -th_dd, (q1[k4] - q0[k4]) * ddsig])
        return c, cd, cdd

    def holding_heights(self, heights: np.ndarray | None = None) -> list[float]:
        """Platform heights (m) sorted by their static holding copper loss (minimum-norm split)
        half-way along the crank, from a scan that avoids |theta2| < 5 deg (coxa aligned with
        the femur, a singular pose, Fig. 6) and poses outside the joint or current limits."""
        st = self.setup
        L = self.robot.L
        h0 = float(st.spec.start[2])
        if heights is None:
            heights = np.linspace(h0, L["L4"] + L["L5"] + 0.9 * L["L3"], 25)
        found = []
        T = self.problem.horizon.duration
        for h in heights:
            if abs(self._theta2(np.array(h))) < math.radians(5.0):
                continue
            try:
                c, _, _ = self._fixed_coordinates(np.array([0.0, 0.5 * T]), float(h))
                m = self._march(np.array([0.0, 0.5 * T]), c, np.zeros_like(c), np.zeros_like(c))
            except RuntimeError:
                continue
            q = m["q"][:, -1:]
            jl = np.array(self.robot.joint_limits.as_list() * 2)
            if np.any(q[:, 0] < jl[:, 0]) or np.any(q[:, 0] > jl[:, 1]):
                continue
            i = self.split_torques(q, np.zeros_like(q), np.zeros_like(q))["i"]
            if np.abs(i).max() > self.problem.limits.current_max:
                continue
            found.append((float((i**2).sum()), float(h)))
        return [h for _, h in sorted(found)]

    def coupler_path(self, t: np.ndarray, lift: float | None = None) -> dict[str, np.ndarray]:
        """The coupler path: leg 1's theta4 from its start to its target value by a quintic in
        time; the platform height constant (``lift`` None) or raised to ``lift`` (m) within the
        first and last ``LIFT_RAMP`` of t_f.  Returns ``q, qd, qdd`` (8, n)."""
        c, cd, cdd = self._fixed_coordinates(t, lift)
        return self._march(t, c, cd, cdd)

    def reference_motion(
        self, t: np.ndarray, perturb: np.ndarray | None = None
    ) -> dict[str, np.ndarray]:
        """The guess path (:attr:`guess_strategy`); ``perturb`` (8,) adds
        ``perturb sin(pi s)`` to the joint angles, re-projected onto the closure."""
        T = self.problem.horizon.duration
        s = np.clip(t / T, 0.0, 1.0)
        ref = None
        if self.guess_strategy == "lifted":
            if self._lift is None:
                # the best holding height through which the whole path can be assembled
                self._lift = float(self.setup.spec.start[2])
                for h in self.holding_heights()[:6]:
                    try:
                        self.coupler_path(np.linspace(0.0, T, 41), h)
                    except RuntimeError:
                        continue
                    self._lift = h
                    break
            ref = self.coupler_path(t, self._lift)
        if ref is None:
            ref = self.coupler_path(t, None)
        q, qd, qdd = ref["q"], ref["qd"], ref["qdd"]
        if perturb is not None and np.any(perturb):
            cc = self.setup.chain
            bump = smooth_bump(s)
            qp = None
            scale = 1.0
            for _ in range(4):  # halve the perturbation until every point projects
                try:
                    qp = np.array(
                        [cc.project(q[:, k] + scale * perturb * bump[k]) for k in range(len(t))]
                    ).T
                    break
                except RuntimeError:
                    scale *= 0.5
            if qp is None:
                return {"q": q, "qd": qd, "qdd": qdd}
            qdp = np.gradient(qp, t, axis=1)
            for k in range(len(t)):
                N = cc.tangent_basis(qp[:, k])
                qdp[:, k] = N @ (N.T @ qdp[:, k])
            qdp[:, 0] = qdp[:, -1] = 0.0
            qddp = np.gradient(qdp, t, axis=1)
            q, qd, qdd = qp, qdp, qddp
        return {"q": q, "qd": qd, "qdd": qdd}

    def split_torques(
        self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, sig: np.ndarray | None = None
    ) -> dict[str, np.ndarray]:
        """The minimum-norm split along a motion: link torques of the driven joints, the
        constraint wrench and the multiplier ``w``, and the currents that deliver the torques
        (inverse motor model with the inductance neglected).  ``sig`` (8, P): the friction
        signs (Coulomb model), else the smoothed ``sgn(qd)``."""
        st = self.setup
        cc = st.chain
        drv = st.drive
        m = st.robot.motor
        P = q.shape[1]
        nd = len(st.driven)
        tau_a = np.zeros((nd, P))
        lam = np.zeros((6, P))
        w = np.zeros((8, P))
        if sig is None:
            fr = np.array(ca.evalf(drv.friction_torque(ca.DM(qd))))
        else:
            f = st.robot.friction
            fr = f.coulomb * sig + f.viscous * qd
        tp_all = -fr - drv.reflected_inertia() * qdd
        for k in range(P):
            M = np.array(cc.mass_matrix(q[:, k]), float)
            b = np.array(cc.bias(q[:, k], qd[:, k]), float).ravel()
            J = np.array(cc.constraint_jacobian(q[:, k]), float)
            tp = np.zeros(8)
            tp[st.passive] = tp_all[st.passive, k]
            tau_a[:, k], lam[:, k], w[:, k] = min_norm_split(M, b, J, qdd[:, k], tp, st.driven)
        qd_d, qdd_d = qd[st.driven], qdd[st.driven]
        req = tau_a + fr[st.driven] + drv.reflected_inertia() * qdd_d
        kn = m.gear_ratio * m.torque_constant
        i = req / kn
        a = (1 - m.gear_efficiency) * kn
        for _ in range(50):  # fixed point on the gear-mesh loss
            if sig is None:
                gl = np.array(ca.evalf(drv.gear_loss_torque(ca.DM(i), ca.DM(qd_d))))
            else:
                gl = a * (np.sqrt(i**2 + CURRENT_ABS_EPS**2) - CURRENT_ABS_EPS) * sig[st.driven]
            i = (req + gl) / kn
        return {"tau_a": tau_a, "lambda": lam, "w": w, "i": i}

    def initial_guess(self, perturb: np.ndarray | None = None) -> Guess:
        """Coupler-curve path at constant height, quintic timing, minimum-norm currents."""
        t = self.grid.t
        ref = self.reference_motion(t, perturb)
        q, qd, qdd = ref["q"], ref["qd"], ref["qdd"]
        sig = coulomb_sign(qd) if self.friction == "coulomb" else None
        sp = self.split_torques(q, qd, qdd, sig)
        m = self.robot.motor
        i = sp["i"]
        V = m.resistance * i + m.emf_constant * m.gear_ratio * qd[self.setup.driven]
        if self.coupler is not None:
            xi, xid, xidd = self._minimal_guess(q, qd, qdd)
            P = len(t)
            zm = [xidd, *(np.array(v, float) for v in self.coupler.motion.map(P)(xi, xid, xidd))]
            if self.full:
                xm = np.vstack([xi, xid, i])
            else:
                xm = np.vstack([xi, xid])
                zm.append(i)
            if self.pinv:
                al = np.zeros((2, P))
                for k in range(P):
                    G = np.array(self.coupler.velocity_map(xi[:, k]), float)
                    al[:, k] = np.linalg.lstsq(G, sp["w"][:, k], rcond=None)[0]
                zm.append(al)
            return Guess(xm, np.vstack(zm), V)
        z = [qdd, sp["lambda"], np.zeros((6, len(t)))]
        if self.full:
            x = np.vstack([q, qd, i])
        else:
            x = np.vstack([q, qd])
            z.append(i)
        if self.pinv:
            z.append(sp["w"])
        if sig is not None:
            z.append(sig)
        return Guess(x, np.vstack(z), V)

    # ------------------------------------------------------------------ solving
    def solve(self, guess: Guess | None = None) -> Solution:
        """Solve from ``guess`` (default: :meth:`initial_guess`).

        ``coulomb``: the friction modes start from the guess's rate signs; after each solve
        they are updated from the bound multipliers (:meth:`_update_modes`) and, while any
        changed, the NLP is re-solved warm-started (at most ``MAX_ROUNDS`` solves; an
        infeasible first pattern is retried with widened moving windows).  ``iterations`` and
        ``solve_time`` add up the rounds; ``stats["rounds"]`` lists them.
        """
        g = guess if guess is not None else self.initial_guess()
        if self.friction == "coulomb":
            sol = self._solve_modes(g)
        elif g.lam_x is None and self._homotopy_fractions():
            sol = self._solve_homotopy(g)
        else:
            sol = self.nlp.solve(g)
        self._last = sol
        if sol.success and (self._best is None or sol.objective < self._best.objective):
            self._best = sol
        return sol

    #: Friction continuation (smooth friction): the Coulomb joint friction and the gear-mesh
    #: loss are scaled by these fractions in turn, each solve warm-started (primal and dual)
    #: from the one before, then the problem itself.  A cold solve of the paper's case
    #: wanders for 500-630 iterations to local optima of 48-63 J (N = 25) because the optimum
    #: holds the chain still at zero current, inside the friction law's smoothing band; the
    #: frictionless problem solves in about 25 iterations and the continuation reaches a better
    #: optimum (35.3 J at N = 25, 35.8 J at N = 100) in 218 and 444 iterations in all
    #: (docs/closed_chain.md, section 9).
    friction_homotopy: tuple[float, ...] = (0.0, 0.5)

    def _homotopy_fractions(self) -> tuple[float, ...]:
        rb = self.robot
        lossy = rb.friction.coulomb > 0 or rb.motor.gear_efficiency < 1
        return tuple(self.friction_homotopy) if lossy else ()

    def _homotopy_ocp(self, a: float) -> PushingOCP:
        """The same problem with the Coulomb friction and the gear-mesh loss scaled by ``a``."""
        if a not in self._homotopy_cache:
            rb = self.robot
            ov = {
                "friction": {"coulomb": a * rb.friction.coulomb},
                "motor": {"gear_efficiency": 1.0 - a * (1.0 - rb.motor.gear_efficiency)},
            }
            sub = PushingOCP(
                self.problem.with_overrides(robot=ov),
                self._ipopt_options,
                self.gamma_max if np.isfinite(self.gamma_max) else None,
                coordinates=self.coordinates,
            )
            sub.friction_homotopy = ()
            self._homotopy_cache[a] = sub
        return self._homotopy_cache[a]

    def _solve_homotopy(self, g: Guess) -> Solution:
        """:attr:`friction_homotopy`, then the problem; if a step fails, a cold solve."""
        t0 = time.perf_counter()
        rounds = []
        cur = g
        sol = None
        for a in self._homotopy_fractions():
            sub = self._homotopy_ocp(a)
            sol = sub.nlp.solve(cur, None if cur.lam_x is None else dict(WARM_OPTIONS))
            rounds.append({**_round_info(sol, 0), "fraction": a})
            if not sol.success:
                break
            cur = Guess(sol.x, sol.z, sol.u, lam_x=sol.lam_x, lam_g=sol.lam_g)
        if sol is not None and sol.success:
            sol = self.nlp.solve(cur, dict(WARM_OPTIONS))
            rounds.append({**_round_info(sol, 0), "fraction": 1.0})
        if sol is None or not sol.success:
            sol = self.nlp.solve(g)
            rounds.append({**_round_info(sol, 0), "fraction": 1.0, "cold": True})
        return combine_rounds(sol, rounds, t0, "homotopy")

    def _solve_modes(self, g: Guess) -> Solution:
        t0 = time.perf_counter()
        self._apply_modes(self.modes_of(g))
        sol = self.nlp.solve(g)
        rounds = [_round_info(sol, 0)]
        widen = 0
        while not sol.success and widen < 2:
            widen += 1
            self._apply_modes(widen_modes(self.modes, widen))
            sol = self.nlp.solve(g)
            rounds.append(_round_info(sol, -widen))
        for _ in range(MAX_ROUNDS - len(rounds)):
            if sol.lam_x is None:
                break
            M2, nch = self._update_modes(sol)
            if not nch:
                break
            self._apply_modes(M2)
            warm = Guess(sol.x, sol.z, sol.u, lam_x=sol.lam_x, lam_g=sol.lam_g)
            sol = self.nlp.solve(warm, dict(WARM_OPTIONS))
            rounds.append(_round_info(sol, nch))
        return combine_rounds(
            sol,
            rounds,
            t0,
            friction=self.friction,
            friction_law_violation=self.friction_law_violation(sol),
        )

    # ------------------------------------------------------------------ friction modes
    def _mode_layout(self) -> tuple[int, int, np.ndarray, np.ndarray]:
        d = self.dae
        nw = d.nx + d.nz + d.nu
        off = d.nx + self.layout["sig"]
        return nw, self.grid.points, np.arange(8, 16), np.arange(off, off + 8)

    def _mode_values(self, sol: Solution | Guess) -> tuple[np.ndarray, np.ndarray, None]:
        """Rates and friction signs (8, P) of all joints (full coordinates)."""
        o = self.layout["sig"]
        return sol.x[8:16], sol.z[o : o + 8], None

    def split(self, sol: Solution) -> dict[str, np.ndarray]:
        """Named arrays ``q, qd, qdd`` (8, P), ``i, V`` (6, P), ``lambda, gamma`` (6, P);
        ``w`` (8, P) with the pseudo-inverse split, ``sigma`` (8, P) the friction signs with
        the Coulomb model."""
        nd = self.layout["nd"]
        lay = self.layout
        if self.coupler is not None:
            P = sol.x.shape[1]
            q, qd, qdd = (sol.z[lay[k] : lay[k] + 8] for k in ("q", "qd", "qdd"))
            i = sol.x[4 : 4 + nd] if self.full else sol.z[lay["i"] : lay["i"] + nd]
            out = {
                "q": q,
                "qd": qd,
                "qdd": qdd,
                "lambda": self.constraint_wrench(q, qd, qdd, i),
                "gamma": np.zeros((6, P)),
                "V": sol.u,
                "i": i,
            }
            if self.pinv:
                Gm = np.array(self.coupler.velocity_map.map(P)(sol.x[:2]), float)
                al = sol.z[lay["alpha"] : lay["alpha"] + 2]
                out["w"] = np.array([Gm[:, 2 * k : 2 * k + 2] @ al[:, k] for k in range(P)]).T
            return out
        out = {
            "q": sol.x[:8],
            "qd": sol.x[8:16],
            "qdd": sol.z[:8],
            "lambda": sol.z[8:14],
            "gamma": sol.z[14:20],
            "V": sol.u,
        }
        out["i"] = sol.x[16 : 16 + nd] if self.full else sol.z[20 : 20 + nd]
        if self.pinv:
            o = 20 + (0 if self.full else nd)
            out["w"] = sol.z[o : o + 8]
        if self.friction == "coulomb":
            out["sigma"] = sol.z[self.layout["sig"] : self.layout["sig"] + 8]
        return out

    # ------------------------------------------------------------------ results
    def columns(self, sol: Solution) -> dict[str, np.ndarray]:
        """``time`` (s); per joint angle, rate, acc, torque on the link, current and voltage
        (0 at the passive joints); the platform centre (m), yaw (rad) and Z-Y-Z Euler angles in
        the rotated surface frame of Fig. 8(b) (``platform_phi/theta/psi``, rad, regular for a
        parallel platform); the surface wrench on each clinging gripper at its gripping point
        ({O} axes, N and N m) and the loop-closure position residual (m)."""
        sp = self.split(sol)
        return pushing_columns(
            self.setup, self.grid.t, sp["q"], sp["qd"], sp["qdd"], sp["i"], sp["V"], sp["lambda"]
        )

    def energies(self, sol: Solution) -> dict[str, float]:
        """Energy terms (J) of the driven motors (:func:`energy_terms`), the magnetic energy
        change, the friction and rotor-inertia work at the passive joints, and the change of
        the robot's kinetic and potential energy."""
        sp = self.split(sol)
        return pushing_energies(
            self.setup, self.grid, sp["q"], sp["qd"], sp["qdd"], sp["i"], sp["V"]
        )

    def baseline(self, sol: Solution | None = None) -> dict[str, Any]:
        """The paper's minimum-norm (pseudo-inverse) torque split along the optimised path.

        Uses ``sol``, else the best successful solve so far, else the last solve, else the
        initial-guess path.
        Currents by the inverse motor model, voltages ``R i + L di/dt + k_e n qd`` (di/dt by
        finite differences on the grid); energies with the NLP's quadrature weights, so the
        objective compares one to one with the optimum's.
        """
        st = self.setup
        sol = sol if sol is not None else (self._best or self._last)
        if sol is not None:
            sp = self.split(sol)
            q, qd, qdd = sp["q"], sp["qd"], sp["qdd"]
            kind = "pseudo-inverse (minimum-norm) torque split along the optimised path"
        else:
            ref = self.reference_motion(self.grid.t)
            q, qd, qdd = ref["q"], ref["qd"], ref["qdd"]
            kind = "pseudo-inverse torque split along the initial-guess coupler path"
        sig = coulomb_sign(qd) if self.friction == "coulomb" else None
        spl = self.split_torques(q, qd, qdd, sig)
        i = spl["i"]
        m = st.robot.motor
        t = self.grid.t
        di = np.gradient(i, t, axis=1)
        V = m.resistance * i + m.inductance * di + m.emf_constant * m.gear_ratio * qd[st.driven]
        w = quadrature_weights(self.grid)
        out = baseline_report(
            kind, self.problem, st.drive, w, V, i, qd[st.driven], qdd[st.driven], tol=1e-9
        )
        obj = out["objective"]
        if sol is not None:
            out["optimum_objective"] = sol.objective
            out["saving_percent"] = 100.0 * (obj - sol.objective) / obj if obj else None
        return out


# ------------------------------------------------------------------------------ shared helpers
def coulomb_sign(qd: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Friction signs of a motion without stiction: ``sgn(qd)``, 0 where ``|qd| <= tol``."""
    return np.where(np.abs(qd) > tol, np.sign(qd), 0.0)


def _round_info(sol: Solution, mode_changes: int) -> dict[str, Any]:
    return {
        "iterations": sol.iterations,
        "solve_time": sol.solve_time,
        "objective": sol.objective,
        "status": sol.status,
        "mode_changes": mode_changes,
    }


def pushing_columns(
    st: PushingSetup,
    t: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    i: np.ndarray,
    V: np.ndarray,
    lam: np.ndarray,
) -> dict[str, np.ndarray]:
    """Trajectory columns of a pushing-stage motion (see :meth:`PushingOCP.columns`)."""
    cc = st.chain
    P = q.shape[1]
    idf = cc.inverse_dynamics.map(P)
    tau, w_root, w_other = (np.array(v, float) for v in idf(q, qd, qdd, lam))
    cols: dict[str, np.ndarray] = {"time": np.asarray(t, float).copy()}
    cur = np.zeros((8, P))
    vol = np.zeros((8, P))
    cur[st.driven] = i
    vol[st.driven] = V
    for r, name in enumerate(st.joint_names):
        cols[name] = q[r]
        cols[f"{name}_rate"] = qd[r]
        cols[f"{name}_acc"] = qdd[r]
        cols[f"{name}_torque"] = tau[r]
        cols[f"{name}_current"] = cur[r]
        cols[f"{name}_voltage"] = vol[r]
    pos = np.zeros((3, P))
    yaw = np.zeros(P)
    eul = np.zeros((3, P))
    res = np.zeros(P)
    Rref = ROTATED_EULER_FRAME
    for k in range(P):
        T = np.array(cc.kinematics(q[:, k])[0], float)
        pos[:, k] = T[:3, 3]
        yaw[k] = math.atan2(T[1, 0], T[0, 0])
        eul[:, k] = np.array(zyz_angles(ca.DM(Rref.T @ T[:3, :3])), float).ravel()
        res[k] = float(np.linalg.norm(np.array(cc.closure(q[:, k]), float).ravel()[:3]))
    for a, row in zip("xyz", pos, strict=True):
        cols[f"platform_{a}"] = row
    cols["platform_yaw"] = np.unwrap(yaw)
    for a, row in zip(("phi", "theta", "psi"), eul, strict=True):
        cols[f"platform_{a}"] = np.unwrap(row) if a != "theta" else row
    for leg, wr in ((cc.root_leg, w_root), (cc.other_leg, w_other)):
        for a, row in zip(("fx", "fy", "fz", "mx", "my", "mz"), wr, strict=True):
            cols[f"leg{leg}_wrench_{a}"] = row
    cols["closure_residual"] = res
    return cols


def pushing_energies(
    st: PushingSetup,
    grid,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    i: np.ndarray,  # noqa: ANN001
    V: np.ndarray,
) -> dict[str, float]:
    """Energy terms (J) of a pushing-stage motion on the NLP grid."""
    w = quadrature_weights(grid)
    drv = st.drive
    e = energy_terms(drv, w, V, i, qd[st.driven], qdd[st.driven])
    L = st.robot.motor.inductance
    e["magnetic_change"] = float(0.5 * L * (i[:, -1] ** 2 - i[:, 0] ** 2).sum())
    qp, qddp = qd[st.passive], qdd[st.passive]
    fr = np.array(ca.evalf(drv.friction_torque(ca.DM(qp))))
    e["passive_friction"] = float((fr * qp).sum(axis=0) @ w)
    e["passive_rotor_kinetic"] = float((drv.reflected_inertia() * qddp * qp).sum(axis=0) @ w)
    k0, p0 = (float(v) for v in st.chain.energy(q[:, 0], qd[:, 0]))
    k1, p1 = (float(v) for v in st.chain.energy(q[:, -1], qd[:, -1]))
    e["kinetic_change"] = k1 - k0
    e["potential_change"] = p1 - p0
    return e


__all__ = [
    "PushingOCP",
    "PushingSetup",
    "derive_foothold_yaw",
    "derive_locked",
    "derive_target_yaw",
    "lift_leg",
    "pushing_columns",
    "pushing_energies",
    "setup_pushing",
]

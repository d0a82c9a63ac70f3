"""The "leg on the air" stage: the energy-optimal swing of one leg or a diagonal pair.

The platform stands still (held by the clinging legs).  Each swinging leg leaves its foothold
in the clinging pose and reaches the next one in the clinging pose with zero velocity.

Per joint: angle ``q`` (rad), rate ``qd`` (rad/s), motor current ``i`` (A); control: motor
voltage ``V`` (V); algebraic: joint acceleration ``qdd`` (rad/s^2), and the current too in the
quasi-static electrical model.  The rigid-body dynamics enter as an implicit inverse-dynamics
residual (RNEA), which avoids inverting the mass matrix:

    ``RNEA(q, qd, qdd) - [n k_t i - tau_gear - tau_friction - n^2 J_m qdd] = 0``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from ..dynamics import LegDynamics
from ..errors import InputError, UnreachableError
from ..kinematics import JOINT_NAMES, LegKinematics
from ..motor import JointDrive
from ..robot import Robot
from ..spec import LegOnAir, Problem
from ..stance import PlanarPose, clinging_pose_ik, tibia_normal_ik
from ..transcription import DAE, Boundary, CollocationNLP, Guess, Solution, make_grid
from .base import StageOCP
from .common import energy_terms, objective_integrand, quadrature_weights, quintic, smooth_bump

ADJACENT = {1: (2, 4), 2: (1, 3), 3: (2, 4), 4: (1, 3)}
QD_MAX = 3.0  # rad/s, generous bound on joint rates
QDD_MAX = 100.0  # rad/s^2
QD_SCALE = 0.05
QDD_SCALE = 0.01


@dataclass
class LegModel:
    """CasADi pieces of one swinging leg."""

    leg: int
    kin: LegKinematics
    dyn: LegDynamics
    q_start: np.ndarray
    q_target: np.ndarray
    start: np.ndarray
    target: np.ndarray


@dataclass
class SwingSetup:
    """Everything resolved from the problem file before the NLP is built."""

    problem: Problem
    robot: Robot
    spec: LegOnAir
    pose: PlanarPose
    legs: list[LegModel]
    clinging_q: dict[int, np.ndarray]
    gravity_P: np.ndarray
    drive: JointDrive
    extras: dict[str, Any] = field(default_factory=dict)


def setup_swing(problem: Problem) -> SwingSetup:
    """Resolve the robot, the platform pose and the joint angles at the footholds.

    Raises :class:`InputError` (naming the field) when a foothold is unreachable.
    """
    robot = problem.resolved_robot()
    spec = problem.leg_on_air
    assert spec is not None
    pose = PlanarPose(np.array(spec.platform.position), math.radians(spec.platform.yaw_deg))
    phi = math.radians(spec.gripper_angle_deg)
    legs = []
    for k, sw in enumerate(spec.swing):
        kin = LegKinematics(robot, sw.leg)
        q0 = clinging_pose_ik(robot, sw.leg, pose, np.array(sw.start), theta4=phi,
                              field=f"leg_on_air.swing.{k}.start")
        qf = clinging_pose_ik(robot, sw.leg, pose, np.array(sw.target), theta4=phi,
                              field=f"leg_on_air.swing.{k}.target")
        legs.append(LegModel(sw.leg, kin, LegDynamics(robot, sw.leg), q0, qf,
                             np.array([*sw.start, 0.0]), np.array([*sw.target, 0.0])))
    clinging_q = {
        leg: clinging_pose_ik(robot, leg, pose, np.array(a), theta4=0.0,
                              field=f"leg_on_air.clinging.{leg}")
        for leg, a in spec.clinging.items()
    }
    g_O = np.array(robot.gravity())
    g_P = pose.matrix()[:3, :3].T @ g_O
    return SwingSetup(problem, robot, spec, pose, legs, clinging_q, g_P,
                      JointDrive.from_robot(robot))


def _leg_points(kin: LegKinematics, q: ca.SX, T_O_P: np.ndarray) -> dict[str, ca.SX]:
    """Collision points of a leg in {O} and in {P}."""
    outs = kin.fk_air(q)
    p = {
        "tip": outs[1],
        "gripper_joint": outs[2],
        "knee": outs[3],
        "joint2": outs[4],
        "hip": outs[5],
    }
    p["mid_femur"] = 0.5 * (p["knee"] + p["joint2"])
    p["mid_tibia"] = 0.5 * (p["knee"] + p["gripper_joint"])
    R = ca.DM(T_O_P[:3, :3])
    o = ca.DM(T_O_P[:3, 3])
    world = {k: R @ v + o for k, v in p.items()}
    return {"P": p, "O": world}


COLLISION_POINTS = ("knee", "mid_tibia", "gripper_joint", "tip", "mid_femur")


class LegSwingOCP(StageOCP):
    """The swing OCP built from a :class:`Problem` with ``stage: leg_on_air``.

    Parameters
    ----------
    problem
        The validated problem.
    """

    def __init__(self, problem: Problem) -> None:
        t0 = time.perf_counter()
        self.problem = problem
        self.setup = setup_swing(problem)
        self.robot = self.setup.robot
        self.full = problem.electrical_model == "full"
        self.guess_strategy = "rest"
        self.dae, self.boundary, self.names = self._build_dae()
        tr = problem.transcription
        self.grid = make_grid(tr.method, tr.degree, problem.horizon.nodes, problem.horizon.duration)
        self.nlp = CollocationNLP(
            self.dae,
            self.boundary,
            self.grid,
            cost_scale=10.0,
            solver_options={
                "max_iter": problem.solver.max_iter,
                "tol": problem.solver.tol,
                "print_level": problem.solver.print_level,
                "linear_solver": problem.solver.linear_solver,
            },
        )
        self.build_time = time.perf_counter() - t0

    # ------------------------------------------------------------------------- the model
    @property
    def n_joints(self) -> int:
        return 4 * len(self.setup.legs)

    def _build_dae(self) -> tuple[DAE, Boundary, dict[str, list[str]]]:
        st = self.setup
        rb = st.robot
        drv = st.drive
        m = rb.motor
        nL = len(st.legs)
        n = 4 * nL
        q = ca.SX.sym("q", n)
        qd = ca.SX.sym("qd", n)
        qdd = ca.SX.sym("qdd", n)
        i = ca.SX.sym("i", n)
        V = ca.SX.sym("V", n)
        s = ca.SX.sym("s")
        T_O_P = st.pose.matrix()
        jn = [f"leg{lm.leg}_{j}" for lm in st.legs for j in JOINT_NAMES]
        # dynamics residuals
        res = []
        for k, lm in enumerate(st.legs):
            sl = slice(4 * k, 4 * k + 4)
            tau = lm.dyn.inverse_dynamics(q[sl], qd[sl], qdd[sl], ca.DM(st.gravity_P))
            res.append(tau - drv.link_torque(i[sl], qd[sl], qdd[sl]))
        dyn_res = ca.vertcat(*res)
        if self.full:
            x = ca.vertcat(q, qd, i)
            z = qdd
            xdot_rhs = ca.vertcat(qd, qdd, V - m.resistance * i - drv.back_emf(qd))
            mass = np.r_[np.ones(2 * n), np.full(n, m.inductance)]
            alg = dyn_res
            alg_scale = np.ones(n)
            x_names = [f"{j}" for j in jn] + [f"{j}_rate" for j in jn] + [f"{j}_current" for j in jn]
            z_names = [f"{j}_acc" for j in jn]
        else:
            x = ca.vertcat(q, qd)
            z = ca.vertcat(qdd, i)
            xdot_rhs = ca.vertcat(qd, qdd)
            mass = np.ones(2 * n)
            alg = ca.vertcat(dyn_res, V - m.resistance * i - drv.back_emf(qd))
            alg_scale = np.ones(2 * n)
            x_names = [f"{j}" for j in jn] + [f"{j}_rate" for j in jn]
            z_names = [f"{j}_acc" for j in jn] + [f"{j}_current" for j in jn]
        u_names = [f"{j}_voltage" for j in jn]
        # path constraints: clearances (tip lift profile, other points above the surface,
        # every point on the outer side of its hip so no link crosses the platform)
        cl = st.spec.clearance
        path, plb, pub, psc = [], [], [], []

        def add(expr: ca.SX, lb: float, ub: float, scale: float) -> None:
            path.append(expr)
            plb.append(lb)
            pub.append(ub)
            psc.append(scale)

        node_path, nlb, nub, nsc = [], [], [], []
        sym_points = {}
        for k, lm in enumerate(st.legs):
            sl = slice(4 * k, 4 * k + 4)
            pts = _leg_points(lm.kin, q[sl], T_O_P)
            sym_points[lm.leg] = pts["O"]
            # the gripper lifts off: at least a parabola in time of height tip_height
            add(pts["O"]["tip"][2] - cl.tip_height * 4 * s * (1 - s), 0.0, np.inf, 0.05)
            # every other joint stays clear of the surface
            for name in ("gripper_joint", "knee", "mid_tibia"):
                add(pts["O"][name][2], cl.surface, np.inf, 0.05)
            # corridor: the gripper stays near the line between its footholds and the surface
            chord = lm.target - lm.start
            length = float(np.linalg.norm(chord[:2]))
            c_dir = np.array([chord[0], chord[1], 0.0]) / length
            n_dir = np.array([-c_dir[1], c_dir[0], 0.0])
            rel = pts["O"]["tip"] - ca.DM(lm.start)
            add(ca.dot(rel, ca.DM(n_dir)), -cl.corridor, cl.corridor, 0.05)
            add(ca.dot(rel, ca.DM(c_dir)), -cl.corridor, length + cl.corridor, 0.05)
            add(pts["O"]["tip"][2], -np.inf, cl.max_height, 0.05)
            # every point on the outer side of its hip: no link crosses the platform (the coxa
            # is kept out of the platform square by the theta1 range)
            out_dir = pts["P"]["joint2"] - pts["P"]["hip"]
            for name in ("knee", "gripper_joint", "tip"):
                add(ca.dot(pts["P"][name] - pts["P"]["hip"], out_dir) / rb.L["L2"], 0.0, np.inf,
                    0.05)
        # singularity margin (optional)
        if self.problem.singularity_margin is not None:
            from ..singularity import leg_singularity_margin_function

            for k, lm in enumerate(st.legs):
                f = leg_singularity_margin_function(rb, lm.leg)
                m_ = self.problem.singularity_margin
                add(f(q[4 * k : 4 * k + 4]), m_, np.inf, max(m_, 1e-3))
        # neighbour clearance, at the nodes (squared distances)
        d2 = cl.neighbour**2
        clinging_pts = {}
        for leg, qc in st.clinging_q.items():
            kin = LegKinematics(rb, leg)
            pts = _leg_points(kin, ca.DM(qc), T_O_P)["O"]
            clinging_pts[leg] = {k2: np.array(ca.evalf(v)).ravel() for k2, v in pts.items()}
        swinging = [lm.leg for lm in st.legs]
        for lm in st.legs:
            for other in ADJACENT[lm.leg]:
                for a in COLLISION_POINTS:
                    pa = sym_points[lm.leg][a]
                    if other in clinging_pts:
                        for b in COLLISION_POINTS:
                            pb = ca.DM(clinging_pts[other][b])
                            node_path.append(ca.sumsqr(pa - pb) - d2)
                    elif other in swinging and other > lm.leg:
                        for b in COLLISION_POINTS:
                            node_path.append(ca.sumsqr(pa - sym_points[other][b]) - d2)
        nlb = [0.0] * len(node_path)
        nub = [np.inf] * len(node_path)
        nsc = [0.01] * len(node_path)
        cost = objective_integrand(self.problem.objective, drv, V, i, qd)
        args = [x, z, V, s]
        argn = ["x", "z", "u", "s"]
        ode = ca.Function("ode", args, [xdot_rhs], argn, ["rhs"])
        algf = ca.Function("alg", args, [alg], argn, ["res"])
        pathf = ca.Function("path", args, [ca.vertcat(*path)], argn, ["h"])
        costf = ca.Function("cost", args, [cost], argn, ["l"])
        nodef = (
            ca.Function("node_path", args, [ca.vertcat(*node_path)], argn, ["h"])
            if node_path
            else None
        )
        lim = self.problem.limits
        jl = np.array(rb.joint_limits.as_list() * nL)
        q_lb, q_ub = jl[:, 0], jl[:, 1]
        # the gripper angle phi = theta4 is held during the swing ("the orientation of the
        # gripper is the same all the time and it is phi = 0", section 5); left free it would be
        # a direction of zero cost (no gravity torque about the tibia axis)
        phi = math.radians(st.spec.gripper_angle_deg)
        hold = np.zeros(n, dtype=bool)
        hold[3::4] = True
        q_lb = np.where(hold, phi, q_lb)
        q_ub = np.where(hold, phi, q_ub)
        rate_max = np.where(hold, 0.0, QD_MAX)
        I, Vm = lim.current_max, lim.voltage_max
        if self.full:
            x_lb = np.r_[q_lb, -rate_max, -I * np.ones(n)]
            x_ub = np.r_[q_ub, rate_max, I * np.ones(n)]
            x_scale = np.r_[np.ones(n), 0.05 * np.ones(n), np.ones(n)]
            ode_scale = np.r_[0.05 * np.ones(n), 0.01 * np.ones(n), m.resistance * np.ones(n)]
            z_lb, z_ub = -QDD_MAX * (~hold), QDD_MAX * (~hold)
            z_scale = 0.01 * np.ones(n)
        else:
            x_lb = np.r_[q_lb, -rate_max]
            x_ub = np.r_[q_ub, rate_max]
            x_scale = np.r_[np.ones(n), QD_SCALE * np.ones(n)]
            ode_scale = np.r_[QD_SCALE * np.ones(n), QDD_SCALE * np.ones(n)]
            z_lb = np.r_[-QDD_MAX * (~hold), -I * np.ones(n)]
            z_ub = np.r_[QDD_MAX * (~hold), I * np.ones(n)]
            z_scale = np.r_[QDD_SCALE * np.ones(n), np.ones(n)]
        dae = DAE(
            tuple(x_names), tuple(z_names), tuple(u_names), ode, algf, pathf, costf, mass,
            x_lb, x_ub, z_lb, z_ub, -Vm * np.ones(n), Vm * np.ones(n),
            np.array(plb), np.array(pub), x_scale, z_scale, 5.0 * np.ones(n), ode_scale,
            alg_scale, np.array(psc),
            node_path=nodef, node_path_lb=np.array(nlb), node_path_ub=np.array(nub),
            node_path_scale=np.array(nsc),
        )
        # boundary conditions: start at rest at the start foothold; end at rest at the target
        q0 = np.concatenate([lm.q_start for lm in st.legs])
        qf = np.concatenate([lm.q_target for lm in st.legs])
        nxx = len(x_names)
        x0_fixed = np.full(nxx, np.nan)
        x0_fixed[:n] = q0
        x0_fixed[n : 2 * n] = 0.0
        xs, zs, us = ca.SX.sym("x", nxx), ca.SX.sym("z", len(z_names)), ca.SX.sym("u", n)
        initial = None
        iscale = None
        if self.full:
            # electrical steady state at t = 0: di/dt(0) = 0
            i0 = xs[2 * n : 3 * n]
            initial = ca.Function(
                "initial", [xs, zs, us],
                [us - m.resistance * i0 - drv.back_emf(xs[n : 2 * n])],
            )
            iscale = np.ones(n)
        terminal = ca.Function(
            "terminal", [xs, zs, us], [ca.vertcat(xs[:n] - ca.DM(qf), xs[n : 2 * n])]
        )
        bnd = Boundary(x0_fixed, initial, iscale, terminal, np.r_[np.ones(n), 0.05 * np.ones(n)])
        names = {"joints": jn}
        return dae, bnd, names

    # ------------------------------------------------------------------------- guesses
    def reference_motion(self, t: np.ndarray, perturb: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The deterministic initial guess: tip on the straight chord between the footholds, the
        tibia normal to the surface (so the tip lifts as the chord passes inside the foothold
        circle), timed by a rest-to-rest quintic; joint angles by inverse kinematics.

        Returns ``q, qd, qdd`` each ``(n, len(t))``.
        """
        st = self.setup
        T = self.problem.horizon.duration
        s = t / T
        sig, dsig, ddsig = quintic(s)
        qs, qds, qdds = [], [], []
        eps = 1e-6
        for k, lm in enumerate(st.legs):
            def q_of(sv: float, lm: LegModel = lm) -> np.ndarray:
                tip = lm.start + sv * (lm.target - lm.start)
                th4 = lm.q_start[3] + sv * (lm.q_target[3] - lm.q_start[3])
                qq = tibia_normal_ik(st.robot, lm.leg, st.pose, tip, th4)
                return qq

            Q = np.array([q_of(v) for v in sig]).T
            # unwrap theta1 continuity
            Q = np.unwrap(Q, axis=1)
            dQ = np.array([(q_of(v + eps) - q_of(v - eps)) / (2 * eps) for v in sig]).T
            ddQ = np.array([(q_of(v + eps) - 2 * q_of(v) + q_of(v - eps)) / eps**2 for v in sig]).T
            if perturb is not None:
                bump = smooth_bump(s)
                dbump = np.pi * np.cos(np.pi * s)
                ddbump = -np.pi**2 * np.sin(np.pi * s)
                pk = perturb[4 * k : 4 * k + 4, None]
                Q = Q + pk * bump
                dQ_t = dQ * dsig / T + pk * dbump / T
                ddQ_t = ddQ * (dsig / T) ** 2 + dQ * ddsig / T**2 + pk * ddbump / T**2
            else:
                dQ_t = dQ * dsig / T
                ddQ_t = ddQ * (dsig / T) ** 2 + dQ * ddsig / T**2
            qs.append(Q)
            qds.append(dQ_t)
            qdds.append(ddQ_t)
        return {"q": np.vstack(qs), "qd": np.vstack(qds), "qdd": np.vstack(qdds)}

    def currents_for(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Motor currents (A) that produce a joint motion (inverse dynamics + motor model)."""
        st = self.setup
        drv = st.drive
        m = st.robot.motor
        P = q.shape[1]
        tau = np.zeros_like(q)
        for k, lm in enumerate(st.legs):
            sl = slice(4 * k, 4 * k + 4)
            f = lm.dyn.inverse_dynamics.map(P)
            tau[sl] = np.array(f(q[sl], qd[sl], qdd[sl], ca.repmat(ca.DM(st.gravity_P), 1, P)))
        req = (
            tau
            + drv.reflected_inertia() * qdd
            + np.array(ca.evalf(drv.friction_torque(ca.DM(qd))))
        )
        kn = m.gear_ratio * m.torque_constant
        i = req / kn
        for _ in range(30):  # fixed point on the (small) gear loss
            gl = np.array(ca.evalf(drv.gear_loss_torque(ca.DM(i), ca.DM(qd))))
            i = (req + gl) / kn
        return i

    def rest_pose(self, seeds: int = 8) -> np.ndarray:
        """The holding pose of least copper loss that satisfies every posture constraint.

        A small NLP in the joint angles (4 per swinging leg): minimise ``sum R i^2`` with the
        currents that hold the legs still against gravity, subject to the joint limits and to
        the path and neighbour constraints at mid-swing.  Solved from the start, target and
        mid-chord poses and ``seeds`` deterministic random poses; the best is returned, (n,).
        """
        st = self.setup
        n = self.n_joints
        m = st.robot.motor
        q = ca.SX.sym("q", n)
        taus = []
        for k, lm in enumerate(st.legs):
            sl = slice(4 * k, 4 * k + 4)
            taus.append(lm.dyn.inverse_dynamics(q[sl], ca.SX.zeros(4), ca.SX.zeros(4),
                                                ca.DM(st.gravity_P)))
        tau = ca.vertcat(*taus)
        i = tau / (m.gear_ratio * m.torque_constant)
        J = ca.sumsqr(i) * m.resistance
        nx = self.dae.nx
        x = ca.vertcat(q, ca.SX.zeros(nx - n))
        if self.full:
            x = ca.vertcat(q, ca.SX.zeros(n), i)
        zz = ca.SX.zeros(self.dae.nz)
        uu = ca.SX.zeros(self.dae.nu)
        g = [self.dae.path(x, zz, uu, 0.5) / ca.DM(self.dae.path_scale)]
        lbg = [self.dae.path_lb / self.dae.path_scale]
        ubg = [self.dae.path_ub / self.dae.path_scale]
        if self.dae.node_path is not None:
            g.append(self.dae.node_path(x, zz, uu, 0.5) / ca.DM(self.dae.node_path_scale))
            lbg.append(self.dae.node_path_lb / self.dae.node_path_scale)
            ubg.append(self.dae.node_path_ub / self.dae.node_path_scale)
        solver = ca.nlpsol("rest", "ipopt", {"x": q, "f": J, "g": ca.vertcat(*g)},
                           {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes",
                                                           "max_iter": 300, "tol": 1e-10}})
        lbx, ubx = self.dae.x_lb[:n], self.dae.x_ub[:n]
        q0 = np.concatenate([lm.q_start for lm in st.legs])
        qf = np.concatenate([lm.q_target for lm in st.legs])
        mid = self.reference_motion(np.array([0.5 * self.problem.horizon.duration]))["q"][:, 0]
        rng = np.random.default_rng(12345)
        starts = [mid, q0, qf] + [rng.uniform(lbx, ubx) for _ in range(seeds)]
        best = (np.inf, mid)
        glb, gub = np.concatenate(lbg), np.concatenate(ubg)
        for s0 in starts:
            r = solver(x0=s0, lbx=lbx, ubx=ubx, lbg=glb, ubg=gub)
            gv = np.array(r["g"]).ravel()
            viol = max(np.max(glb - gv, initial=0), np.max(gv - gub, initial=0))
            if solver.stats()["success"] and viol < 1e-6 and float(r["f"]) < best[0]:
                best = (float(r["f"]), np.array(r["x"]).ravel())
        return best[1]

    def rest_motion(self, t: np.ndarray, q_rest: np.ndarray, move: float = 0.1) -> dict[str, np.ndarray]:
        """Joint-space guess: start -> rest pose in ``move * t_f``, hold, rest -> target."""
        st = self.setup
        T = self.problem.horizon.duration
        q0 = np.concatenate([lm.q_start for lm in st.legs])[:, None]
        qf = np.concatenate([lm.q_target for lm in st.legs])[:, None]
        qr = q_rest[:, None]
        Tm = move * T
        s1 = np.clip(t / Tm, 0, 1)
        s2 = np.clip((t - (T - Tm)) / Tm, 0, 1)
        a1, da1, dda1 = quintic(s1)
        a2, da2, dda2 = quintic(s2)
        q = q0 + (qr - q0) * a1 + (qf - qr) * a2
        qd = (qr - q0) * da1 / Tm + (qf - qr) * da2 / Tm
        qdd = (qr - q0) * dda1 / Tm**2 + (qf - qr) * dda2 / Tm**2
        return {"q": q, "qd": qd, "qdd": qdd}

    def initial_guess(self, perturb: np.ndarray | None = None) -> Guess:
        """A consistent guess on the grid from :meth:`reference_motion`."""
        t = self.grid.t
        if self.guess_strategy == "rest":
            qr = self.rest_pose()
            if perturb is not None:
                qr = np.clip(qr + perturb, self.dae.x_lb[: self.n_joints],
                             self.dae.x_ub[: self.n_joints])
            ref = self.rest_motion(t, qr)
        else:
            ref = self.reference_motion(t, perturb)
        q, qd, qdd = ref["q"], ref["qd"], ref["qdd"]
        i = self.currents_for(q, qd, qdd)
        m = self.setup.robot.motor
        V = m.resistance * i + m.emf_constant * m.gear_ratio * qd
        if self.full:
            x = np.vstack([q, qd, i])
            z = qdd
        else:
            x = np.vstack([q, qd])
            z = np.vstack([qdd, i])
        return Guess(x, z, V)

    # ------------------------------------------------------------------------- solving
    def solve(self, guess: Guess | None = None) -> Solution:
        """Solve once from ``guess`` (default: :meth:`initial_guess`)."""
        return self.nlp.solve(guess if guess is not None else self.initial_guess())

    def split(self, sol: Solution) -> dict[str, np.ndarray]:
        """Named arrays ``q, qd, qdd, i, V`` (n, P) from a solution."""
        n = self.n_joints
        if self.full:
            q, qd, i = sol.x[:n], sol.x[n : 2 * n], sol.x[2 * n :]
            qdd = sol.z
        else:
            q, qd = sol.x[:n], sol.x[n:]
            qdd, i = sol.z[:n], sol.z[n:]
        return {"q": q, "qd": qd, "qdd": qdd, "i": i, "V": sol.u}


    # ------------------------------------------------------------------------- results
    def motors(self) -> list[str]:
        """Motor names, ``leg<l>_theta<j>``."""
        return list(self.names["joints"])

    def _tip_positions(self, q: np.ndarray) -> dict[int, np.ndarray]:
        T = self.setup.pose.matrix()
        out = {}
        for k, lm in enumerate(self.setup.legs):
            f = lm.kin.fk_air.map(q.shape[1])
            tip = np.array(f(q[4 * k : 4 * k + 4])[1])
            out[lm.leg] = T[:3, :3] @ tip + T[:3, 3:4]
        return out

    def link_torques(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Joint torques on the links (RNEA), N m, (n, P)."""
        st = self.setup
        P = q.shape[1]
        tau = np.zeros_like(q)
        for k, lm in enumerate(st.legs):
            sl = slice(4 * k, 4 * k + 4)
            f = lm.dyn.inverse_dynamics.map(P)
            tau[sl] = np.array(f(q[sl], qd[sl], qdd[sl], ca.repmat(ca.DM(st.gravity_P), 1, P)))
        return tau

    def columns(self, sol: Solution) -> dict[str, np.ndarray]:
        """``time`` (s) and per motor: angle (rad), rate (rad/s), acc (rad/s^2), torque (N m),
        current (A), voltage (V); the gripper tip in {O} (m)."""
        sp = self.split(sol)
        tau = self.link_torques(sp["q"], sp["qd"], sp["qdd"])
        cols: dict[str, np.ndarray] = {"time": self.grid.t.copy()}
        for r, name in enumerate(self.names["joints"]):
            cols[name] = sp["q"][r]
            cols[f"{name}_rate"] = sp["qd"][r]
            cols[f"{name}_acc"] = sp["qdd"][r]
            cols[f"{name}_torque"] = tau[r]
            cols[f"{name}_current"] = sp["i"][r]
            cols[f"{name}_voltage"] = sp["V"][r]
        for leg, tip in self._tip_positions(sp["q"]).items():
            for a_, row in zip("xyz", tip, strict=True):
                cols[f"leg{leg}_tip_{a_}"] = row
        return cols

    def energies(self, sol: Solution) -> dict[str, float]:
        """Energy terms (J): electrical input, copper, gear and joint friction losses, the
        change of magnetic, rotor and link energy, and the regenerated energy."""
        sp = self.split(sol)
        w = quadrature_weights(self.grid)
        e = energy_terms(self.setup.drive, w, sp["V"], sp["i"], sp["qd"], sp["qdd"])
        L = self.robot.motor.inductance
        e["magnetic_change"] = float(0.5 * L * (sp["i"][:, -1] ** 2 - sp["i"][:, 0] ** 2).sum())
        return e

    def baseline(self) -> dict[str, Any]:
        """Rest-to-rest quintic joint trajectory over the same t_f on the same model.

        Currents by inverse dynamics with the inductance neglected; integrals by the trapezoid
        rule on 2001 points.  Clearance constraints are not imposed on the baseline.
        """
        st = self.setup
        T = self.problem.horizon.duration
        t = np.linspace(0.0, T, 2001)
        s = t / T
        a, da, dda = quintic(s)
        q0 = np.concatenate([lm.q_start for lm in st.legs])[:, None]
        qf = np.concatenate([lm.q_target for lm in st.legs])[:, None]
        q = q0 + (qf - q0) * a
        qd = (qf - q0) * da / T
        qdd = (qf - q0) * dda / T**2
        i = self.currents_for(q, qd, qdd)
        m = st.robot.motor
        V = m.resistance * i + m.emf_constant * m.gear_ratio * qd
        w = np.full(len(t), t[1] - t[0])
        w[0] = w[-1] = 0.5 * (t[1] - t[0])
        e = energy_terms(st.drive, w, V, i, qd, qdd)
        obj = {
            "copper": e["copper"],
            "copper_friction": e["copper_friction"],
            "electrical": e["electrical"],
            "electrical_no_regen": e["electrical_positive"],
        }[self.problem.objective]
        lim = self.problem.limits
        return {
            "kind": "quintic joint trajectory",
            "objective": obj,
            "energies": e,
            "max_abs_current": float(np.abs(i).max()),
            "max_abs_voltage": float(np.abs(V).max()),
            "within_limits": bool(np.abs(i).max() <= lim.current_max and np.abs(V).max() <= lim.voltage_max),
        }


def explicit_leg_dynamics(robot: Robot, legs: list[int], gravity_P: np.ndarray, full: bool) -> ca.Function:
    """``(x, V) -> xdot`` of the swinging legs with the platform still, from the mass matrix.

    Independent of the collocation: ``(M + n^2 J_m) qdd = n k_t i - tau_gear - tau_f - b``.
    ``x = [q, qd, i]`` (full) or ``[q, qd]`` (quasi-static, ``i = (V - k_e n qd) / R``).
    """
    drv = JointDrive.from_robot(robot)
    m = robot.motor
    n = 4 * len(legs)
    q, qd, V = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("V", n)
    i = ca.SX.sym("i", n) if full else drv.quasi_static_current(V, qd)
    qdd = []
    for k, leg in enumerate(legs):
        d = LegDynamics(robot, leg)
        sl = slice(4 * k, 4 * k + 4)
        M = d.mass_matrix(q[sl]) + drv.reflected_inertia() * ca.DM.eye(4)
        b = d.bias(q[sl], qd[sl], ca.DM(gravity_P))
        rhs = drv.gear_torque(i[sl]) - drv.gear_loss_torque(i[sl], qd[sl]) - drv.friction_torque(qd[sl]) - b
        qdd.append(ca.solve(M, rhs))
    qdd = ca.vertcat(*qdd)
    if full:
        x = ca.vertcat(q, qd, i)
        xdot = ca.vertcat(qd, qdd, drv.current_rate(V, i, qd))
    else:
        x = ca.vertcat(q, qd)
        xdot = ca.vertcat(qd, qdd)
    return ca.Function("leg_ode", [x, V], [xdot], ["x", "V"], ["xdot"])


def simulate_swing(problem: Problem, robot: Robot, columns: dict[str, np.ndarray]) -> dict[str, Any]:
    """Re-simulate the saved voltages (piecewise linear in time) with CVODES.

    Returns the simulated joint angles (n, P) and the drift from the saved ones: largest joint
    error (rad), largest gripper-tip error (m), and the error at the end.
    """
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
    q_saved = np.array([columns[k] for k in names])
    qd_saved = np.array([columns[f"{k}_rate"] for k in names])
    i_saved = np.array([columns[f"{k}_current"] for k in names])
    n = len(names)
    from ..simulate import control_samples, integrate_piecewise_linear

    tr = problem.transcription
    t_fine, V_fine = control_samples(tr.method, tr.degree, problem.horizon.nodes,
                                     problem.horizon.duration, V)
    x0 = np.r_[q_saved[:, 0], qd_saved[:, 0], i_saved[:, 0]] if full else np.r_[q_saved[:, 0], qd_saved[:, 0]]
    X_fine = integrate_piecewise_linear(f, x0, t_fine, V_fine)
    # back to the saved points
    X = np.array([np.interp(t, t_fine, row) for row in X_fine])
    q_sim = X[:n]
    T = pose.matrix()
    tip_err = 0.0
    for k, leg in enumerate(legs):
        kin = LegKinematics(robot, leg)
        fk = kin.fk_air.map(len(t))
        a = np.array(fk(q_sim[4 * k : 4 * k + 4])[1])
        b = np.array(fk(q_saved[4 * k : 4 * k + 4])[1])
        tip_err = max(tip_err, float(np.abs(T[:3, :3] @ (a - b)).max()))
    return {
        "time": t,
        "q_sim": q_sim,
        "max_joint_drift": float(np.abs(q_sim - q_saved).max()),
        "max_tip_drift": tip_err,
        "final_joint_error": float(np.abs(q_sim[:, -1] - q_saved[:, -1]).max()),
    }


def check_reachable(problem: Problem) -> None:
    """Validate the footholds of a swing problem without building the NLP."""
    try:
        setup_swing(problem)
    except UnreachableError:
        raise
    except InputError:
        raise


__all__ = ["LegSwingOCP", "SwingSetup", "check_reachable", "setup_swing"]

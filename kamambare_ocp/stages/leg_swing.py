"""The "leg on the air" stage: the energy-optimal swing of one leg or a diagonal pair.

The platform stands still (held by the clinging legs).  Each swinging leg leaves its foothold
in the clinging pose and reaches the next one in the clinging pose with zero velocity.

Model
-----
Per motor: current ``i`` (A), voltage ``V`` (V); per moving joint: angle ``q`` (rad), rate ``qd``
(rad/s), acceleration ``qdd`` (rad/s^2).  The rigid-body dynamics enter as an implicit
inverse-dynamics residual (RNEA), which avoids inverting the mass matrix:

    ``RNEA(q, qd, qdd) - [n k_t i - tau_gear - tau_friction - n^2 J_m qdd] = 0``,
    ``tau_gear = (1 - eta) n k_t |i| sgn(qd)``,  ``tau_friction = c sgn(qd) + b qd``,

the armature as ``L di/dt = V - R i - k_e n qd`` (``full``) or ``0 = V - R i - k_e n qd``
(``quasi_static``); the objective is the copper loss ``int sum R i^2``; ``|i| <= I_max``,
``|V| <= V_max``, joint limits; path constraints (tip lift profile, surface clearance, a
corridor around the foothold chord, a ceiling, outward-of-hip points) and node-only
neighbour-leg distances.  theta4 is held at ``phi`` (section 5).

Formulation (changes against the first version, each measured; see the benchmark)
-------------------------------------------------------------------------------
Paper's case (N = 100 Radau-3, both legs, full model), first version: build 13.5 s, 1741
iterations, 345 s, J = 4.15 J.  Now: build ~0.2 s, 31 iterations in 2 rounds (25 + 6), ~1.5 s,
J = 3.840 J (N = 400: 3.822 J) (``benchmarks/bench_swing.py``).

1. **The sign of the friction laws is the set-valued Coulomb sign (``friction="coulomb"``,
   default), not its smoothing ``tanh(qd / w)``.**  With ``w = 1e-3`` rad/s (the robot file)
   the smoothing makes Coulomb and gear friction nearly discontinuous against the joint rates
   of the swing (~1 rad/s), and the optimum *sits in* the smoothing band: a loaded joint
   creeps at ~3 w so that friction helps hold it (friction-assisted hold), unloaded joints
   chatter at +-0.5 w.  Ipopt then regularises the Hessian at nearly every iteration and crawls
   (paper's case: 1783 iterations, 208 s with every other change below; without the Coulomb
   and gear sign terms the same NLP takes 25 iterations; ``w = 0.05`` still ~200 and changes
   the optimum by +40 %).  The smoothing is a numerical device; its ``w -> 0`` limit (which
   ``tests/test_swing_solve.py`` already calls physical) is Coulomb's law with stiction: at
   ``qd = 0`` the friction can take any value in its cone.  It is written exactly, without
   smoothing, by a per-point *friction mode* ``M`` and a friction-sign variable ``sigma``
   (algebraic, one per motor):

   * ``M = +1``: ``qd >= 0``, ``sigma = +1``;  ``M = -1``: ``qd <= 0``, ``sigma = -1``;
   * ``M = 0`` (stuck): ``qd = 0``, ``-1 <= sigma <= 1``;

   with ``tau_friction = c sigma + b qd`` and ``tau_gear = (1 - eta) n k_t |i| sigma``.  For a
   fixed pattern the NLP is smooth (Ipopt needs no inertia correction on the paper's case) and
   every solution obeys Coulomb's law at every point; only variable bounds depend on ``M``.
   The pattern starts from the guess (moving where the guess moves) and is improved by an
   active-set iteration on the bound multipliers (:meth:`LegSwingOCP._update_modes`,
   :mod:`.friction_modes`): a joint in a moving mode that stands still (slower than
   ``friction_modes.STAND_TOL``) and is pushed towards less friction, or backwards, becomes
   stuck; a stuck joint on the verge of slipping (``|sigma| = 1``) and pushed that way starts
   moving.  Each round is a warm-started solve;
   an infeasible pattern has its moving windows widened.  The result is a local optimum in the
   modes too.  ``|i|`` keeps the model's smoothing (``CURRENT_ABS_EPS``); theta4 (held) is
   always stuck.  ``friction="smooth"`` solves the tanh model as written.  Side effect: the
   independent re-simulation (``simulate_swing``) uses the tanh model, which cannot stick, so a
   joint held by friction slowly slips there (reported as drift).
2. **theta4 eliminated.**  It was held at ``phi`` by bounds (``q4 = phi, qd4 = qdd4 = 0``): 3
   fixed variables per leg and point and defect rows with no free variable.  They are now
   constants inside the RNEA and the kinematics (exact).  Motor 4 keeps its current and voltage:
   it holds the gravity torque about the tibia axis, and its copper loss counts.
3. **Quasi-static model: the current is eliminated**, ``i = (V - k_e n qd) / R`` (exact);
   ``|i| <= I_max`` becomes a linear path row.
4. **Constraint screening with verification.**  Only the path rows and neighbour pairs near
   activity along the initial guess enter the NLP; after each solve *every* row is checked at
   every point (pairs at every node); a violated one is added and the NLP re-solved from the
   solution, so the result satisfies the complete problem (:meth:`LegSwingOCP.check_complete`).
   The mid-tibia clearance (midpoint of two constrained points) is implied and dropped.
   Inequalities at N = 100, both legs: 16 120 -> ~2 500 (8 of 18 path rows, 1 of 100 pairs).
5. **Derivatives assembled per point** (:class:`~kamambare_ocp.transcription.CollocationNLP`):
   construction 13.5 s -> ~0.25 s at N = 100.
6. **Guess**: the holding pose of least copper loss with the friction assist of stuck joints
   (:meth:`LegSwingOCP.rest_pose`, 3 starts), reached and left by rest-to-rest quintics as fast
   as 12 V allows (:meth:`LegSwingOCP.transition_time`), currents and friction signs from the
   model (:meth:`LegSwingOCP.coulomb_currents`).
7. **Ipopt**: monotone barrier update (the adaptive oracle costs extra factorisations per
   iteration and takes twice the iterations here: 61 vs 30); warm-started rounds start at
   ``mu = 1e-9`` with the previous multipliers (:data:`WARM_OPTIONS`).

Remaining limits: the optimum is local in the friction modes too (other patterns give a few %
more or less); the moves are short (~2 s, voltage-limited) and stick/slip can switch only at
points, so the objective converges slowly in N (0.5 % from N = 100 to 400).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from ..dynamics import LegDynamics
from ..kinematics import JOINT_NAMES, LegKinematics
from ..motor import JointDrive, smooth_abs
from ..robot import Robot
from ..spec import LegOnAir, Problem
from ..stance import PlanarPose, clinging_pose_ik, tibia_normal_ik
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

ADJACENT = {1: (2, 4), 2: (1, 3), 3: (2, 4), 4: (1, 3)}
QD_MAX = 3.0  # rad/s, generous bound on joint rates (no-load speed at 12 V: 1.71 rad/s)
QDD_MAX = 100.0  # rad/s^2
Q_SCALE = 1.0
QD_SCALE = 0.05
QDD_SCALE = 0.01
I_SCALE = 1.0
V_SCALE = 5.0
COST_SCALE = 10.0  # J
FRICTION_MODELS = ("coulomb", "smooth")
#: sign smoothing (rad/s) of the re-simulation of a "coulomb" solution (stiction, see
#: :func:`simulate_swing`)
SIM_SIGN_WIDTH = 1e-6
#: path rows kept when their smallest slack along the guess is below this (m)
SCREEN_MARGIN = 0.09
#: neighbour pairs kept when their distance along the guess is below clearance + this, m
NEIGHBOUR_MARGIN = 0.08
#: current-limit rows (quasi-static model) kept when the guess comes this close to I_max, A
CURRENT_MARGIN = 1.0
#: a dropped row counts as violated at the solution beyond this (its own units)
SCREEN_TOL = 1e-7
#: most solves of one :meth:`LegSwingOCP.solve` (friction-mode and screening rounds)
MAX_ROUNDS = 8
#: peak rate of a guess move as a fraction of the no-load speed at V_max (1: the moves, and so
#: the windows of moving friction modes, are as short as the motors allow; slower guess moves
#: leave joints standing without friction assist inside their window until the mode rounds
#: free them: 0.25 -> 101 iterations, 3.93 J; 0.7 -> 74, 3.92 J; 1.0 -> 43, 3.84 J; N = 100,
#: both legs)
GUESS_SPEED_FRACTION = 1.0

#: threads of the mapped per-point evaluations (CasADi "thread" map)
MAP_THREADS = 1
#: Ipopt options of the first solve of the swing (over the problem's solver settings)
SOLVE_OPTIONS: dict[str, Any] = {"mu_strategy": "monotone"}
#: Ipopt options of the warm-started rounds (friction modes, screening)
#: (mu_init = 1e-6 and pushes 1e-9: 18 iterations in the second round of the paper's case;
#: 1e-9 and 1e-10: 6)
WARM_OPTIONS: dict[str, Any] = {
    "warm_start_init_point": "yes",
    "mu_strategy": "monotone",
    "mu_init": 1e-9,
    "warm_start_bound_push": 1e-10,
    "warm_start_mult_bound_push": 1e-10,
    "warm_start_slack_bound_push": 1e-10,
}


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
        q0 = clinging_pose_ik(
            robot, sw.leg, pose, np.array(sw.start), theta4=phi, field=f"leg_on_air.swing.{k}.start"
        )
        qf = clinging_pose_ik(
            robot,
            sw.leg,
            pose,
            np.array(sw.target),
            theta4=phi,
            field=f"leg_on_air.swing.{k}.target",
        )
        legs.append(
            LegModel(
                sw.leg,
                kin,
                LegDynamics(robot, sw.leg),
                q0,
                qf,
                np.array([*sw.start, 0.0]),
                np.array([*sw.target, 0.0]),
            )
        )
    clinging_q = {
        leg: clinging_pose_ik(
            robot, leg, pose, np.array(a), theta4=0.0, field=f"leg_on_air.clinging.{leg}"
        )
        for leg, a in spec.clinging.items()
    }
    g_O = np.array(robot.gravity())
    g_P = pose.matrix()[:3, :3].T @ g_O
    return SwingSetup(
        problem, robot, spec, pose, legs, clinging_q, g_P, JointDrive.from_robot(robot)
    )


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


@dataclass(frozen=True)
class _Row:
    """One candidate path row: bounds, scale, name and kind (``geometry``: m, screenable;
    ``current``: A, screenable; ``singularity``: always kept)."""

    lb: float
    ub: float
    scale: float
    name: str
    kind: str = "geometry"


class LegSwingOCP(FrictionModeMixin, StageOCP):
    """The swing OCP built from a :class:`Problem` with ``stage: leg_on_air``.

    Parameters
    ----------
    problem
        The validated problem.
    friction
        ``"coulomb"`` (default): the set-valued friction sign with friction modes (module
        docstring, item 1); ``"smooth"``: the robot file's ``tanh(qd / sign_width)``.
    screen
        Put only the path rows and neighbour pairs near activity along the initial guess in the
        NLP (verified after the solve, item 4).  ``False``: all of them.
    """

    def __init__(self, problem: Problem, *, friction: str = "coulomb", screen: bool = True) -> None:
        t0 = time.perf_counter()
        if friction not in FRICTION_MODELS:
            raise ValueError(f"friction must be one of {FRICTION_MODELS}, got {friction!r}")
        self.problem = problem
        self.setup = setup_swing(problem)
        self.robot = self.setup.robot
        self.full = problem.electrical_model == "full"
        self.friction = friction
        self.guess_strategy = "rest"
        self.screen = screen
        tr = problem.transcription
        self.grid = make_grid(tr.method, tr.degree, problem.horizon.nodes, problem.horizon.duration)
        self._symbols()
        self._catalogue()
        self._guess_cache: Guess | None = None
        self._rest_cache: np.ndarray | None = None
        self.modes: np.ndarray | None = None
        g = self.initial_guess()
        if screen:
            rows, pairs = self._screen(g)
        else:
            rows, pairs = list(range(len(self._rows))), list(range(len(self._pairs)))
        self._build(rows, pairs)
        if self.friction == "coulomb":
            self._apply_modes(self.modes_of(g))
        self.build_time = time.perf_counter() - t0

    # ------------------------------------------------------------------------- sizes, names
    @property
    def n_joints(self) -> int:
        return 4 * len(self.setup.legs)

    @property
    def n_moving(self) -> int:
        """Joints with states (theta1..theta3 of each leg)."""
        return 3 * len(self.setup.legs)

    def motors(self) -> list[str]:
        """Motor names, ``leg<l>_theta<j>``."""
        return list(self.names["joints"])

    @property
    def phi(self) -> float:
        """The held gripper angle theta4, rad."""
        return math.radians(self.setup.spec.gripper_angle_deg)

    def _moving_index(self) -> np.ndarray:
        """Rows of the full joint vector (4 per leg) that carry states."""
        return np.array([4 * k + j for k in range(len(self.setup.legs)) for j in range(3)])

    # ------------------------------------------------------------------------- the model
    def _link_torque(self, i: ca.SX, qd: ca.SX, qdd: ca.SX, sig: ca.SX | None) -> ca.SX:
        """Torque delivered to the links; with ``sig`` the friction sign is that variable."""
        drv = self.setup.drive
        if sig is None:
            return drv.link_torque(i, qd, qdd)
        m = self.robot.motor
        f = self.robot.friction
        nk = m.gear_ratio * m.torque_constant
        return (
            nk * i
            - (1 - m.gear_efficiency) * nk * smooth_abs(i) * sig
            - (f.coulomb * sig + f.viscous * qd)
            - drv.reflected_inertia() * qdd
        )

    def _symbols(self) -> None:
        """Point symbols and the model expressions shared by the DAE and the guesses."""
        st = self.setup
        drv = st.drive
        nL = len(st.legs)
        n, nm = 4 * nL, 3 * nL
        self.q = ca.SX.sym("q", nm)
        self.qd = ca.SX.sym("qd", nm)
        self.qdd = ca.SX.sym("qdd", nm)
        self.i = ca.SX.sym("i", n)
        self.V = ca.SX.sym("V", n)
        self.s = ca.SX.sym("s")
        self.sig = ca.SX.sym("sigma", n)
        phi = self.phi

        def full4(v: ca.SX, k: int, fill: float) -> ca.SX:
            return ca.vertcat(v[3 * k : 3 * k + 3], fill)

        self.q4 = ca.vertcat(*[full4(self.q, k, phi) for k in range(nL)])
        self.qd4 = ca.vertcat(*[full4(self.qd, k, 0.0) for k in range(nL)])
        self.qdd4 = ca.vertcat(*[full4(self.qdd, k, 0.0) for k in range(nL)])
        self.i_expr = self.i if self.full else drv.quasi_static_current(self.V, self.qd4)
        sig = self.sig if self.friction == "coulomb" else None
        res = []
        for k, lm in enumerate(st.legs):
            sl = slice(4 * k, 4 * k + 4)
            tau = lm.dyn.inverse_dynamics(
                self.q4[sl], self.qd4[sl], self.qdd4[sl], ca.DM(st.gravity_P)
            )
            res.append(
                tau
                - self._link_torque(
                    self.i_expr[sl], self.qd4[sl], self.qdd4[sl], None if sig is None else sig[sl]
                )
            )
        self.dyn_res = ca.vertcat(*res)
        self.emf = drv.back_emf(self.qd4)
        jn = [f"leg{lm.leg}_{j}" for lm in st.legs for j in JOINT_NAMES]
        jm = [f"leg{lm.leg}_{j}" for lm in st.legs for j in JOINT_NAMES[:3]]
        self.names = {"joints": jn, "moving": jm}
        T_O_P = st.pose.matrix()
        self.points = {}
        for k, lm in enumerate(st.legs):
            self.points[lm.leg] = _leg_points(lm.kin, self.q4[4 * k : 4 * k + 4], T_O_P)
        clinging_pts = {}
        for leg, qc in st.clinging_q.items():
            kin = LegKinematics(st.robot, leg)
            pts = _leg_points(kin, ca.DM(qc), T_O_P)["O"]
            clinging_pts[leg] = {k2: np.array(ca.evalf(v)).ravel() for k2, v in pts.items()}
        self.clinging_points = clinging_pts

    def _catalogue(self) -> None:
        """Every candidate path row and neighbour pair (expressions, bounds, scales)."""
        st = self.setup
        rb = st.robot
        cl = st.spec.clearance
        s = self.s
        exprs: list[ca.SX] = []
        rows: list[_Row] = []

        def add(
            expr: ca.SX, lb: float, ub: float, scale: float, name: str, kind: str = "geometry"
        ) -> None:
            exprs.append(expr)
            rows.append(_Row(lb, ub, scale, name, kind))

        for lm in st.legs:
            pts = self.points[lm.leg]
            O, Pp = pts["O"], pts["P"]
            tag = f"leg{lm.leg}"
            # the gripper lifts off: at least a parabola in time of height tip_height
            add(O["tip"][2] - cl.tip_height * 4 * s * (1 - s), 0.0, np.inf, 0.05, f"{tag}_lift")
            # the gripper joint and the knee stay clear of the surface (the mid-tibia point of
            # the first version is their midpoint: implied, dropped)
            for name in ("gripper_joint", "knee"):
                add(O[name][2], cl.surface, np.inf, 0.05, f"{tag}_{name}_clearance")
            # corridor: the gripper stays near the line between its footholds and the surface
            chord = lm.target - lm.start
            length = float(np.linalg.norm(chord[:2]))
            c_dir = np.array([chord[0], chord[1], 0.0]) / length
            n_dir = np.array([-c_dir[1], c_dir[0], 0.0])
            rel = O["tip"] - ca.DM(lm.start)
            add(
                ca.dot(rel, ca.DM(n_dir)), -cl.corridor, cl.corridor, 0.05, f"{tag}_corridor_normal"
            )
            add(
                ca.dot(rel, ca.DM(c_dir)),
                -cl.corridor,
                length + cl.corridor,
                0.05,
                f"{tag}_corridor_along",
            )
            add(O["tip"][2], -np.inf, cl.max_height, 0.05, f"{tag}_ceiling")
            # every point on the outer side of its hip: no link crosses the platform
            out_dir = Pp["joint2"] - Pp["hip"]
            for name in ("knee", "gripper_joint", "tip"):
                add(
                    ca.dot(Pp[name] - Pp["hip"], out_dir) / rb.L["L2"],
                    0.0,
                    np.inf,
                    0.05,
                    f"{tag}_{name}_outward",
                )
        if not self.full:
            # quasi-static: the current is an expression of V and qd, its bound a path row
            I = self.problem.limits.current_max
            for r, nm_ in enumerate(self.names["joints"]):
                add(self.i_expr[r], -I, I, 1.0, f"{nm_}_current_limit", "current")
        if self.problem.singularity_margin is not None:
            from ..singularity import leg_singularity_margin_function

            for k, lm in enumerate(st.legs):
                f = leg_singularity_margin_function(rb, lm.leg)
                m_ = self.problem.singularity_margin
                add(
                    f(self.q4[4 * k : 4 * k + 4]),
                    m_,
                    np.inf,
                    max(m_, 1e-3),
                    f"leg{lm.leg}_singularity_margin",
                    "singularity",
                )
        self._row_exprs = exprs
        self._rows = rows
        # neighbour clearance, at the nodes (squared distances)
        d2 = cl.neighbour**2
        pairs: list[ca.SX] = []
        pair_names: list[str] = []
        swinging = [lm.leg for lm in st.legs]
        for lm in st.legs:
            for other in ADJACENT[lm.leg]:
                for a in COLLISION_POINTS:
                    pa = self.points[lm.leg]["O"][a]
                    if other in self.clinging_points:
                        for b in COLLISION_POINTS:
                            pb = ca.DM(self.clinging_points[other][b])
                            pairs.append(ca.sumsqr(pa - pb) - d2)
                            pair_names.append(f"leg{lm.leg}_{a}-leg{other}_{b}")
                    elif other in swinging and other > lm.leg:
                        for b in COLLISION_POINTS:
                            pairs.append(ca.sumsqr(pa - self.points[other]["O"][b]) - d2)
                            pair_names.append(f"leg{lm.leg}_{a}-leg{other}_{b}")
        self._pairs = pairs
        self._pair_names = pair_names
        self._all_rows_fn = ca.Function(
            "all_rows", [self.q, self.qd, self.V, self.s], [ca.vertcat(*exprs)]
        )
        self._all_pairs_fn = (
            ca.Function("all_pairs", [self.q], [ca.vertcat(*pairs)]) if pairs else None
        )

    # ------------------------------------------------------------------------- screening
    def _eval_rows(self, q: np.ndarray, qd: np.ndarray, V: np.ndarray, S: np.ndarray) -> np.ndarray:
        """Every candidate path row at points (moving-joint arrays), (n_rows, P)."""
        f = self._all_rows_fn.map(q.shape[1])
        return np.array(f(q, qd, V, S[None, :]))

    def _eval_pairs(self, q: np.ndarray) -> np.ndarray:
        if self._all_pairs_fn is None:
            return np.zeros((0, q.shape[1]))
        return np.array(self._all_pairs_fn.map(q.shape[1])(q))

    def _screen(self, guess: Guess) -> tuple[list[int], list[int]]:
        """Rows and pairs near activity along a guess (module docstring, item 4)."""
        nm = self.n_moving
        q, qd = guess.x[:nm], guess.x[nm : 2 * nm]
        S = self.grid.t / self.grid.duration
        vals = self._eval_rows(q, qd, guess.u, S)
        rows = []
        for r, row in enumerate(self._rows):
            slack = np.minimum(vals[r] - row.lb, row.ub - vals[r]).min()
            margin = SCREEN_MARGIN if row.kind == "geometry" else CURRENT_MARGIN
            if row.kind == "singularity" or slack < margin:
                rows.append(r)
        nodes = self.grid.node_indices
        d = self.setup.spec.clearance.neighbour
        pv = self._eval_pairs(q[:, nodes])
        dist = np.sqrt(np.maximum(pv + d**2, 0.0)).min(axis=1) if pv.size else np.zeros(0)
        pairs = [k for k in range(len(dist)) if dist[k] < d + NEIGHBOUR_MARGIN]
        return rows, pairs

    def _violations(self, sol: Solution | Guess) -> tuple[list[int], list[int]]:
        """Rows and pairs of the complete problem that a solution violates."""
        nm = self.n_moving
        q, qd = sol.x[:nm], sol.x[nm : 2 * nm]
        S = self.grid.t / self.grid.duration
        vals = self._eval_rows(q, qd, sol.u, S)
        bad_rows = []
        for r, row in enumerate(self._rows):
            if np.maximum(row.lb - vals[r], vals[r] - row.ub).max() > SCREEN_TOL:
                bad_rows.append(r)
        pv = self._eval_pairs(q[:, self.grid.node_indices])
        bad_pairs = [k for k in range(pv.shape[0]) if pv[k].min() < -SCREEN_TOL]
        return bad_rows, bad_pairs

    def check_complete(self, sol: Solution) -> dict[str, float]:
        """Largest violation of every path row (all points) and neighbour pair (all nodes) of
        the complete problem, screened or not: ``{"path": ..., "neighbour": ...}``."""
        nm = self.n_moving
        S = self.grid.t / self.grid.duration
        vals = self._eval_rows(sol.x[:nm], sol.x[nm : 2 * nm], sol.u, S)
        lb = np.array([r.lb for r in self._rows])[:, None]
        ub = np.array([r.ub for r in self._rows])[:, None]
        path = float(np.maximum(np.maximum(lb - vals, vals - ub), 0).max(initial=0.0))
        pv = self._eval_pairs(sol.x[:nm][:, self.grid.node_indices])
        return {"path": path, "neighbour": float(np.maximum(-pv, 0).max(initial=0.0))}

    # ------------------------------------------------------------------------- the NLP
    def _build(self, rows: list[int], pairs: list[int]) -> None:
        """The DAE and NLP with the selected path rows and neighbour pairs."""
        st = self.setup
        rb = st.robot
        drv = st.drive
        m = rb.motor
        nL = len(st.legs)
        n, nm = 4 * nL, 3 * nL
        self._sel_rows, self._sel_pairs = list(rows), list(pairs)
        q, qd, qdd, i, V, s = self.q, self.qd, self.qdd, self.i, self.V, self.s
        jn, jm = self.names["joints"], self.names["moving"]
        coul = self.friction == "coulomb"
        if self.full:
            x = ca.vertcat(q, qd, i)
            xdot_rhs = ca.vertcat(qd, qdd, V - m.resistance * i - self.emf)
            mass = np.r_[np.ones(2 * nm), np.full(n, m.inductance)]
            x_names = jm + [f"{j}_rate" for j in jm] + [f"{j}_current" for j in jn]
        else:
            x = ca.vertcat(q, qd)
            xdot_rhs = ca.vertcat(qd, qdd)
            mass = np.ones(2 * nm)
            x_names = jm + [f"{j}_rate" for j in jm]
        z = ca.vertcat(qdd, self.sig) if coul else qdd
        z_names = [f"{j}_acc" for j in jm] + ([f"{j}_friction_sign" for j in jn] if coul else [])
        u_names = [f"{j}_voltage" for j in jn]
        sel = [self._row_exprs[r] for r in rows]
        path = ca.vertcat(*sel) if sel else ca.SX(0, 1)
        plb = np.array([self._rows[r].lb for r in rows])
        pub = np.array([self._rows[r].ub for r in rows])
        psc = np.array([self._rows[r].scale for r in rows])
        cost = objective_integrand(self.problem.objective, drv, V, self.i_expr, self.qd4)
        args = [x, z, V, s]
        argn = ["x", "z", "u", "s"]
        ode = ca.Function("ode", args, [xdot_rhs], argn, ["rhs"])
        algf = ca.Function("alg", args, [self.dyn_res], argn, ["res"])
        pathf = ca.Function("path", args, [path], argn, ["h"])
        costf = ca.Function("cost", args, [cost], argn, ["l"])
        nodef = None
        if pairs:
            nodef = ca.Function(
                "node_path", args, [ca.vertcat(*[self._pairs[k] for k in pairs])], argn, ["h"]
            )
        lim = self.problem.limits
        jl = np.array(rb.joint_limits.as_list() * nL)[self._moving_index()]
        I, Vm = lim.current_max, lim.voltage_max
        if self.full:
            x_lb = np.r_[jl[:, 0], np.full(nm, -QD_MAX), np.full(n, -I)]
            x_ub = np.r_[jl[:, 1], np.full(nm, QD_MAX), np.full(n, I)]
            x_scale = np.r_[np.full(nm, Q_SCALE), np.full(nm, QD_SCALE), np.full(n, I_SCALE)]
            ode_scale = np.r_[
                np.full(nm, QD_SCALE), np.full(nm, QDD_SCALE), np.full(n, m.resistance)
            ]
        else:
            x_lb = np.r_[jl[:, 0], np.full(nm, -QD_MAX)]
            x_ub = np.r_[jl[:, 1], np.full(nm, QD_MAX)]
            x_scale = np.r_[np.full(nm, Q_SCALE), np.full(nm, QD_SCALE)]
            ode_scale = np.r_[np.full(nm, QD_SCALE), np.full(nm, QDD_SCALE)]
        z_lb, z_ub = np.full(nm, -QDD_MAX), np.full(nm, QDD_MAX)
        z_scale = np.full(nm, QDD_SCALE)
        if coul:
            z_lb, z_ub = np.r_[z_lb, -np.ones(n)], np.r_[z_ub, np.ones(n)]
            z_scale = np.r_[z_scale, np.ones(n)]
        dae = DAE(
            tuple(x_names),
            tuple(z_names),
            tuple(u_names),
            ode,
            algf,
            pathf,
            costf,
            mass,
            x_lb,
            x_ub,
            z_lb,
            z_ub,
            -Vm * np.ones(n),
            Vm * np.ones(n),
            plb,
            pub,
            x_scale,
            z_scale,
            np.full(n, V_SCALE),
            ode_scale,
            np.ones(n),
            psc,
            node_path=nodef,
            node_path_lb=np.zeros(len(pairs)) if pairs else None,
            node_path_ub=np.full(len(pairs), np.inf) if pairs else None,
            node_path_scale=np.full(len(pairs), 0.01) if pairs else None,
        )
        # boundary conditions: start at rest at the start foothold; end at rest at the target
        mi = self._moving_index()
        q0 = np.concatenate([lm.q_start for lm in st.legs])[mi]
        qf = np.concatenate([lm.q_target for lm in st.legs])[mi]
        nxx = len(x_names)
        x0_fixed = np.full(nxx, np.nan)
        x0_fixed[:nm] = q0
        x0_fixed[nm : 2 * nm] = 0.0
        xs, zs, us = ca.SX.sym("x", nxx), ca.SX.sym("z", len(z_names)), ca.SX.sym("u", n)
        initial = None
        iscale = None
        if self.full:
            # electrical steady state at t = 0 (di/dt(0) = 0; qd(0) = 0 so V(0) = R i(0))
            initial = ca.Function("initial", [xs, zs, us], [us - m.resistance * xs[2 * nm :]])
            iscale = np.full(n, m.resistance)
        terminal = ca.Function(
            "terminal", [xs, zs, us], [ca.vertcat(xs[:nm] - ca.DM(qf), xs[nm : 2 * nm])]
        )
        bnd = Boundary(
            x0_fixed, initial, iscale, terminal, np.r_[np.ones(nm), QD_SCALE * np.ones(nm)]
        )
        self.dae, self.boundary = dae, bnd
        pr = self.problem.solver
        opts = {
            "max_iter": pr.max_iter,
            "tol": pr.tol,
            "print_level": pr.print_level,
            "linear_solver": pr.linear_solver,
        }
        opts.update(SOLVE_OPTIONS)
        self.nlp = CollocationNLP(
            dae, bnd, self.grid, cost_scale=COST_SCALE, solver_options=opts, parallel=MAP_THREADS
        )
        self._base_lbx, self._base_ubx = self.nlp.lbx.copy(), self.nlp.ubx.copy()
        if self.modes is not None:
            self._apply_modes(self.modes)

    # ------------------------------------------------------------------------- friction modes
    def _mode_layout(self) -> tuple[int, int, np.ndarray, np.ndarray]:
        d = self.dae
        nw = d.nx + d.nz + d.nu
        nm = self.n_moving
        return nw, self.grid.points, np.arange(nm, 2 * nm), d.nx + nm + self._moving_index()

    def _mode_values(self, sol: Solution | Guess) -> tuple[np.ndarray, ...]:
        """Rates and friction signs (n_moving, P) of the moving joints, and every sign."""
        nm = self.n_moving
        return sol.x[nm : 2 * nm], sol.z[nm:][self._moving_index()], sol.z[nm:]

    # ------------------------------------------------------------------------- guesses
    def reference_motion(
        self, t: np.ndarray, perturb: np.ndarray | None = None
    ) -> dict[str, np.ndarray]:
        """A deterministic reference: tip on the straight chord between the footholds, the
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
            Q = np.unwrap(Q, axis=1)
            dQ = np.array([(q_of(v + eps) - q_of(v - eps)) / (2 * eps) for v in sig]).T
            ddQ = np.array([(q_of(v + eps) - 2 * q_of(v) + q_of(v - eps)) / eps**2 for v in sig]).T
            if perturb is not None:
                bump = smooth_bump(s)
                dbump = np.pi * np.cos(np.pi * s)
                ddbump = -(np.pi**2) * np.sin(np.pi * s)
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

    def currents_for(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Motor currents (A) that produce a joint motion (inverse dynamics + the robot file's
        smoothed friction model; at rest the friction does not help)."""
        drv = self.setup.drive
        m = self.setup.robot.motor
        req = (
            self.link_torques(q, qd, qdd)
            + drv.reflected_inertia() * qdd
            + np.array(ca.evalf(drv.friction_torque(ca.DM(qd))))
        )
        kn = m.gear_ratio * m.torque_constant
        i = req / kn
        for _ in range(30):  # fixed point on the (small) gear loss
            gl = np.array(ca.evalf(drv.gear_loss_torque(ca.DM(i), ca.DM(qd))))
            i = (req + gl) / kn
        return i

    def coulomb_currents(
        self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, tol: float = 1e-9
    ) -> tuple[np.ndarray, np.ndarray]:
        """Currents (A) and friction signs of a joint motion under Coulomb's law with stiction.

        Moving joints: ``sigma = sgn(qd)``; joints at rest: the friction in the cone that needs
        the least current (it holds the load alone when it can).  ``|i|`` exact (not smoothed).
        """
        m = self.robot.motor
        f = self.robot.friction
        drv = self.setup.drive
        nk = m.gear_ratio * m.torque_constant
        a = (1 - m.gear_efficiency) * nk
        r = self.link_torques(q, qd, qdd) + f.viscous * qd + drv.reflected_inertia() * qdd
        mov = np.abs(qd) > tol
        sig = np.where(mov, np.sign(qd), 0.0)
        # moving: nk i - a |i| sigma = r + c sigma (monotone in i)
        rp = r + f.coulomb * sig
        i_mov = rp / (nk - a * sig * np.sign(rp))
        # at rest: nk i - (a |i| + c) sigma = r, |sigma| <= 1, least |i|
        held = np.abs(r) <= f.coulomb
        i_rest = np.where(held, 0.0, np.sign(r) * (np.abs(r) - f.coulomb) / (nk + a))
        s_rest = np.where(held, -r / f.coulomb if f.coulomb > 0 else 0.0, -np.sign(r))
        i = np.where(mov, i_mov, i_rest)
        sig = np.where(mov, sig, s_rest)
        return i, sig

    def _holding_cost(self) -> ca.SX:
        """``sum R i^2`` (W) that holds the legs still at the symbolic pose ``q``."""
        st = self.setup
        m = self.robot.motor
        f = self.robot.friction
        nk = m.gear_ratio * m.torque_constant
        taus = []
        for k, lm in enumerate(st.legs):
            sl = slice(4 * k, 4 * k + 4)
            taus.append(
                lm.dyn.inverse_dynamics(
                    self.q4[sl], ca.SX.zeros(4), ca.SX.zeros(4), ca.DM(st.gravity_P)
                )
            )
        tau = ca.vertcat(*taus)
        if self.friction == "coulomb":
            # stuck joints: friction helps up to c + (1 - eta) n k_t |i| (C1 in tau)
            a = (1 - m.gear_efficiency) * nk
            excess = ca.fmax(ca.sqrt(tau**2 + 1e-12) - f.coulomb, 0)
            i = excess / (nk + a)
        else:
            i = tau / nk
        return m.resistance * ca.sumsqr(i)

    def rest_pose(self, seeds: int = 0) -> np.ndarray:
        """The holding pose of least copper loss that satisfies every posture constraint.

        A small NLP in the joint angles (theta1..3 per swinging leg, theta4 = phi): minimise the
        copper loss of the currents that hold the legs still against gravity (with the friction
        assist of stuck joints for ``friction="coulomb"``), subject to the joint limits and to the
        geometric path rows and neighbour distances at mid-swing.  Solved from the mid-chord,
        start and target poses (each finds the same optimum on the paper's case) and ``seeds``
        deterministic random poses; the best is returned as the full joint vector (n,).
        """
        if self._rest_cache is not None and seeds == 0:
            return self._rest_cache.copy()
        st = self.setup
        nm = self.n_moving
        mi = self._moving_index()
        J = self._holding_cost()
        g, lbg, ubg = [], [], []
        geo = [r for r, row in enumerate(self._rows) if row.kind != "current"]
        if geo:
            g.append(ca.vertcat(*[self._row_exprs[r] for r in geo]))
            lbg.append([self._rows[r].lb for r in geo])
            ubg.append([self._rows[r].ub for r in geo])
        if self._pairs:
            g.append(ca.vertcat(*self._pairs))
            lbg.append(np.zeros(len(self._pairs)))
            ubg.append(np.full(len(self._pairs), np.inf))
        gg = ca.substitute(ca.vertcat(*g), self.s, 0.5) if g else ca.SX(0, 1)
        solver = ca.nlpsol(
            "rest",
            "ipopt",
            {"x": self.q, "f": J, "g": gg},
            {
                "print_time": False,
                "ipopt": {"print_level": 0, "sb": "yes", "max_iter": 200, "tol": 1e-10},
            },
        )
        jl = np.array(st.robot.joint_limits.as_list() * len(st.legs))[mi]
        lbx, ubx = jl[:, 0], jl[:, 1]
        q0 = np.concatenate([lm.q_start for lm in st.legs])[mi]
        qf = np.concatenate([lm.q_target for lm in st.legs])[mi]
        mid = self.reference_motion(np.array([0.5 * self.problem.horizon.duration]))["q"][mi, 0]
        rng = np.random.default_rng(12345)
        starts = [mid, q0, qf] + [rng.uniform(lbx, ubx) for _ in range(seeds)]
        glb = np.concatenate([np.asarray(v, float) for v in lbg]) if lbg else np.zeros(0)
        gub = np.concatenate([np.asarray(v, float) for v in ubg]) if ubg else np.zeros(0)
        best = (np.inf, mid)
        for s0 in starts:
            r = solver(x0=s0, lbx=lbx, ubx=ubx, lbg=glb, ubg=gub)
            gv = np.array(r["g"]).ravel()
            viol = max(np.max(glb - gv, initial=0), np.max(gv - gub, initial=0))
            if solver.stats()["success"] and viol < 1e-6 and float(r["f"]) < best[0] - 1e-12:
                best = (float(r["f"]), np.array(r["x"]).ravel())
        out = np.full(self.n_joints, self.phi)
        out[mi] = best[1]
        if seeds == 0:
            self._rest_cache = out.copy()
        del nm
        return out

    def transition_time(self, q_from: np.ndarray, q_to: np.ndarray) -> float:
        """Duration (s) of a rest-to-rest quintic from ``q_from`` to ``q_to`` (full joint
        vectors) whose peak rate is :data:`GUESS_SPEED_FRACTION` of the no-load speed at
        ``V_max``, at least two collocation intervals and at most a fifth of ``t_f``."""
        m = self.robot.motor
        w_nl = self.problem.limits.voltage_max / (m.emf_constant * m.gear_ratio)
        T = 1.875 * float(np.abs(q_to - q_from).max()) / (GUESS_SPEED_FRACTION * w_nl)
        h = self.grid.duration / self.grid.intervals
        return float(np.clip(T, 2 * h, 0.2 * self.grid.duration))

    def rest_motion(
        self, t: np.ndarray, q_rest: np.ndarray, move: float | None = None
    ) -> dict[str, np.ndarray]:
        """Joint-space guess: start -> rest pose, hold, rest -> target, each move a rest-to-rest
        quintic of ``move * t_f`` (default: :meth:`transition_time` of each move)."""
        st = self.setup
        T = self.problem.horizon.duration
        q0 = np.concatenate([lm.q_start for lm in st.legs])
        qf = np.concatenate([lm.q_target for lm in st.legs])
        T1 = move * T if move is not None else self.transition_time(q0, q_rest)
        T2 = move * T if move is not None else self.transition_time(q_rest, qf)
        q0, qf, qr = q0[:, None], qf[:, None], q_rest[:, None]
        s1 = np.clip(t / T1, 0, 1)
        s2 = np.clip((t - (T - T2)) / T2, 0, 1)
        a1, da1, dda1 = quintic(s1)
        a2, da2, dda2 = quintic(s2)
        q = q0 + (qr - q0) * a1 + (qf - qr) * a2
        qd = (qr - q0) * da1 / T1 + (qf - qr) * da2 / T2
        qdd = (qr - q0) * dda1 / T1**2 + (qf - qr) * dda2 / T2**2
        return {"q": q, "qd": qd, "qdd": qdd}

    def guess_from_motion(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> Guess:
        """A consistent guess from a joint motion (full joint arrays): currents (and friction
        signs) from the model, voltages from the armature equation (inductance neglected)."""
        m = self.robot.motor
        mi = self._moving_index()
        if self.friction == "coulomb":
            i, sig = self.coulomb_currents(q, qd, qdd)
        else:
            i, sig = self.currents_for(q, qd, qdd), None
        V = m.resistance * i + m.emf_constant * m.gear_ratio * qd
        x = np.vstack([q[mi], qd[mi], i]) if self.full else np.vstack([q[mi], qd[mi]])
        z = qdd[mi] if sig is None else np.vstack([qdd[mi], sig])
        return Guess(x, z, V)

    def initial_guess(self, perturb: np.ndarray | None = None) -> Guess:
        """A consistent guess on the grid: the rest pose (:meth:`rest_pose`, shifted by
        ``perturb``) reached and left as fast as the voltage allows (:meth:`rest_motion`)."""
        if perturb is None and self._guess_cache is not None:
            return self._guess_cache
        t = self.grid.t
        if self.guess_strategy == "rest":
            qr = self.rest_pose()
            if perturb is not None:
                jl = np.array(self.robot.joint_limits.as_list() * len(self.setup.legs))
                qr = np.clip(qr + perturb, jl[:, 0], jl[:, 1])
                qr[3::4] = self.phi
            ref = self.rest_motion(t, qr)
        else:
            ref = self.reference_motion(t, perturb)
        g = self.guess_from_motion(ref["q"], ref["qd"], ref["qdd"])
        if perturb is None:
            self._guess_cache = g
        return g

    # ------------------------------------------------------------------------- solving
    def solve(self, guess: Guess | None = None) -> Solution:
        """Solve from ``guess`` (default: :meth:`initial_guess`).

        Rounds (at most :data:`MAX_ROUNDS`): a solve; then, if screening dropped a row or pair
        that the solution violates, it is added (the NLP rebuilt) and, for ``coulomb``, the
        friction modes are updated (:meth:`_update_modes`); while anything changed, a
        warm-started solve from the last solution.  ``iterations`` and ``solve_time`` of the
        result add up every round; ``stats["rounds"]`` lists them.
        """
        g = guess if guess is not None else self.initial_guess()
        if self.friction == "coulomb" and guess is not None:
            self._apply_modes(self.modes_of(g))
        t0 = time.perf_counter()
        sol = self.nlp.solve(g)
        rounds = [self._round_info(sol, 0)]
        # a mode pattern can be infeasible (a move that does not fit its window): widen the
        # moving windows and start again from the guess
        widen = 0
        while self.friction == "coulomb" and not sol.success and widen < 2:
            widen += 1
            self._apply_modes(widen_modes(self.modes, widen))
            sol = self.nlp.solve(g)
            rounds.append(self._round_info(sol, -widen))
        for _ in range(MAX_ROUNDS - 1):
            rebuilt = False
            if self.screen:
                bad_rows, bad_pairs = self._violations(sol)
                new_rows = sorted(set(self._sel_rows) | set(bad_rows))
                new_pairs = sorted(set(self._sel_pairs) | set(bad_pairs))
                if new_rows != self._sel_rows or new_pairs != self._sel_pairs:
                    self._build(new_rows, new_pairs)
                    rebuilt = True
            nch = 0
            if self.friction == "coulomb" and sol.lam_x is not None:
                M2, nch = self._update_modes(sol)
                if nch:
                    self._apply_modes(M2)
            if not rebuilt and not nch:
                break
            warm = Guess(sol.x, sol.z, sol.u)
            opts = dict(WARM_OPTIONS)
            if not rebuilt:
                warm.lam_x, warm.lam_g = sol.lam_x, sol.lam_g
            else:
                opts.pop("warm_start_init_point", None)
            sol = self.nlp.solve(warm, opts)
            rounds.append(self._round_info(sol, nch))
        return combine_rounds(
            sol,
            rounds,
            t0,
            friction=self.friction,
            friction_law_violation=self.friction_law_violation(sol),
        )

    def _round_info(self, sol: Solution, mode_changes: int) -> dict[str, Any]:
        return {
            "iterations": sol.iterations,
            "solve_time": sol.solve_time,
            "objective": sol.objective,
            "status": sol.status,
            "mode_changes": mode_changes,
            "path_rows": len(self._sel_rows),
            "neighbour_pairs": len(self._sel_pairs),
        }

    def split(self, sol: Solution | Guess) -> dict[str, np.ndarray]:
        """Named arrays ``q, qd, qdd, i, V`` (n, P), 4 joints per leg (theta4 = phi held), and
        ``sigma`` (the friction sign, ``coulomb`` only)."""
        n, nm = self.n_joints, self.n_moving
        mi = self._moving_index()
        P = sol.x.shape[1]
        q = np.full((n, P), self.phi)
        qd = np.zeros((n, P))
        qdd = np.zeros((n, P))
        q[mi] = sol.x[:nm]
        qd[mi] = sol.x[nm : 2 * nm]
        qdd[mi] = sol.z[:nm]
        V = sol.u
        if self.full:
            i = sol.x[2 * nm :]
        else:
            m = self.robot.motor
            i = (V - m.emf_constant * m.gear_ratio * qd) / m.resistance
        out = {"q": q, "qd": qd, "qdd": qdd, "i": i, "V": V}
        if self.friction == "coulomb":
            out["sigma"] = sol.z[nm:]
        return out

    # ------------------------------------------------------------------------- results
    def _tip_positions(self, q: np.ndarray) -> dict[int, np.ndarray]:
        T = self.setup.pose.matrix()
        out = {}
        for k, lm in enumerate(self.setup.legs):
            f = lm.kin.fk_air.map(q.shape[1])
            tip = np.array(f(q[4 * k : 4 * k + 4])[1])
            out[lm.leg] = T[:3, :3] @ tip + T[:3, 3:4]
        return out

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
        return baseline_report("quintic joint trajectory", self.problem, st.drive, w, V, i, qd, qdd)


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
    problem: Problem, robot: Robot, columns: dict[str, np.ndarray], friction: str = "coulomb"
) -> dict[str, Any]:
    """Re-simulate the saved voltages with CVODES (BDF), independent of the collocation.

    Inside each interval the voltage is the polynomial the transcription defines through the
    saved point values (Radau: degree d-1 through the d collocation points; Hermite-Simpson: the
    quadratic through start, mid and end; trapezoidal: linear), so the integrator sees the
    control the NLP optimised; the dynamics are the mass-matrix form of the robot file's model
    (:func:`explicit_leg_dynamics`).  ``friction`` is the OCP's (:class:`LegSwingOCP`):
    for ``"coulomb"`` the simulated sign is smoothed over :data:`SIM_SIGN_WIDTH` instead of the
    robot file's width, i.e. the simulation sees Coulomb's law with stiction as the OCP does
    (with the file's 1e-3 rad/s a joint held by friction creeps at ~3e-3 rad/s and the drift
    measures that: 0.21 rad at N = 48 against 0.11); ``"smooth"``: the robot file's model.
    Returns the simulated joint angles at the points (n, P) and the drift from the saved ones:
    largest joint error (rad), largest gripper-tip error (m), and the error at the end.  The
    legs are held ~55 s open loop at the edge of the friction cone, so the drift mostly measures
    how the error of the first move grows (paper's case, both legs: 0.40 / 0.11 / 0.04 rad at
    N = 12 / 48 / 100).
    """
    if friction not in FRICTION_MODELS:
        raise ValueError(f"friction must be one of {FRICTION_MODELS}, got {friction!r}")
    if friction == "coulomb":
        robot = robot.model_copy(
            update={"friction": robot.friction.model_copy(update={"sign_width": SIM_SIGN_WIDTH})}
        )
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
    tr = problem.transcription
    grid = make_grid(tr.method, tr.degree, problem.horizon.nodes, problem.horizon.duration)
    if grid.points != len(t):
        raise ValueError(f"{len(t)} saved points, the problem's grid has {grid.points}")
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
    F = ca.integrator(
        "sim",
        "cvodes",
        ode,
        0.0,
        list(tau_pts[1:]),
        {"abstol": 1e-10, "reltol": 1e-10, "max_num_steps": 200000},
    )
    x0 = (
        np.r_[q_saved[:, 0], qd_saved[:, 0], i_saved[:, 0]]
        if full
        else np.r_[q_saved[:, 0], qd_saved[:, 0]]
    )
    h = grid.duration / grid.intervals
    X = np.zeros((len(x0), grid.points))
    X[:, 0] = x0
    for k in range(grid.intervals):
        idx = grid.interval_points(k)
        uk = V[:, idx[1:]] if grid.method == "radau" else V[:, idx]
        r = F(x0=X[:, idx[0]], p=np.r_[uk.ravel(order="F"), h])
        X[:, idx[1:]] = np.array(r["xf"])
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


__all__ = ["LegSwingOCP", "SwingSetup", "setup_swing"]

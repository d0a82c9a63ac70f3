"""The "leg on the air" stage: the energy-optimal swing of one leg or a diagonal pair.

The platform stands still (held by the clinging legs).  Each swinging leg leaves its foothold
in the clinging pose and reaches the next one in the clinging pose with zero velocity.

Per motor: current ``i`` (A), voltage ``V`` (V); per moving joint (theta1..theta3; theta4 is
held at ``phi`` and is a constant of the model): angle ``q`` (rad), rate ``qd`` (rad/s),
acceleration ``qdd`` (rad/s^2).  The rigid-body dynamics are an implicit inverse-dynamics
residual (RNEA)::

    RNEA(q, qd, qdd) - tau_link(i, qd, qdd, sigma) = 0
    tau_link = n k_t i - (1 - eta) n k_t |i| sigma - (c sigma + b qd) - n^2 J_m qdd

with ``sigma`` the friction sign: the set-valued Coulomb law (``strategy.friction: coulomb``,
an algebraic variable in [-1, 1] fixed per point by friction modes,
:class:`~kamambare_ocp.ocp.strategies.FrictionModes`) or ``tanh(qd / w)`` (``smooth``).  The
armature ``L i' = V - R i - k_e n qd`` (``full``) or ``i = (V - k_e n qd) / R``
(``quasi_static``, the current eliminated).  Objective ``int sum R i^2``; ``|i| <= I_max``,
``|V| <= V_max``, joint limits; path rows of :mod:`.swing_rows` (screened).
"""

from __future__ import annotations

import copy
import functools
import math
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from .. import model_cache
from ..compiled import compile_enabled
from ..dynamics import LegDynamics
from ..errors import InputError
from ..grip import grip_columns
from ..kinematics import JOINT_NAMES, LegKinematics
from ..motor import JointDrive
from ..ocp.builder import Layout, OCPBuilder
from ..ocp.registry import register_stage
from ..ocp.strategies import (
    WARM_OPTIONS,
    FrictionModes,
    Plan,
    Screening,
    Solve,
    SolveContext,
    run_plan,
)
from ..robot import Robot
from ..spec import LegOnAir, Problem
from ..stance import PlanarPose, check_joint_limits, clinging_pose_ik
from ..transcription import CollocationNLP, Guess, Solution, make_grid
from .common import (
    baseline_report,
    energy_law,
    energy_terms,
    objective_integrand,
    quadrature_weights,
    quintic,
    solver_options,
)
from .swing_grip import (
    HoldingReactions,
    declare_holding_grip_rows,
    holding_columns,
    static_holding_check,
    swing_grip_pass,
)
from .swing_guess import SwingGuess
from .swing_rows import SwingRows

QD_MAX = 3.0  # rad/s, default joint-rate bound (no-load speed at 12 V: 1.71 rad/s)
QDD_MAX = 100.0  # rad/s^2
Q_SCALE = 1.0
QD_SCALE = 0.05
QDD_SCALE = 0.01
I_SCALE = 1.0
V_SCALE = 5.0
COST_SCALE = 10.0  # J
#: MUMPS ordering of the swing's KKT systems with Coulomb friction (when
#: :attr:`SwingStage.fast_ordering`): approximate minimum degree without the weighted matching
#: (MUMPS's automatic choice, AMF after a matching, redoes an analysis that grows like N^2 in
#: every warm-started friction-mode round; docs/performance.md); MUMPS's workspace at twice its
#: estimate instead of Ipopt's eleven times (less memory to map per factorisation; Ipopt
#: enlarges it and factorises again if MUMPS runs out); no iterative-refinement step unless
#: the residual of a solve asks for one (Ipopt's default refines once every time: one
#: back-solve per iteration more, the same iterates to 12 digits; docs/performance.md)
MUMPS_OPTIONS: dict[str, Any] = {
    "mumps_pivot_order": 0,
    "mumps_permuting_scaling": 0,
    "mumps_mem_percent": 100,
    "min_refinement_steps": 0,
}
#: Ipopt options of every solve of the swing (over the problem's solver settings)
SOLVE_OPTIONS: dict[str, Any] = {"mu_strategy": "monotone"}


@dataclass
class LegModel:
    """CasADi pieces of one swinging leg and its end poses (rad) and footholds (m, {O})."""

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
    _kin: dict[int, LegKinematics] = field(default_factory=dict, repr=False)

    def kinematics(self, leg: int) -> LegKinematics:
        """The kinematics of ``leg`` (a swinging leg's own, else one per setup: the rows and
        the holding legs' model share its compiled forward kinematics)."""
        for lm in self.legs:
            if lm.leg == leg:
                return lm.kin
        if leg not in self._kin:
            self._kin[leg] = LegKinematics(self.robot, leg)
        return self._kin[leg]


def _swing_leg(robot: Robot, pose: PlanarPose, k: int, sw: Any, phi: float) -> LegModel:
    ends = []
    for which in ("start", "target"):
        field = f"leg_on_air.swing.{k}.{which}"
        given = getattr(sw, f"{which}_angles")
        if given is not None:
            q = np.array(given, float)
            check_joint_limits(robot, q, field + "_angles")
        else:
            q = clinging_pose_ik(
                robot, sw.leg, pose, np.array(getattr(sw, which)), theta4=phi, field=field
            )
        ends.append(q)
    if abs(ends[0][3] - ends[1][3]) > 1e-12:
        raise InputError(
            f"leg_on_air.swing.{k}", "theta4 is held during a swing: the same at both ends"
        )
    return LegModel(
        sw.leg,
        LegKinematics(robot, sw.leg),
        LegDynamics(robot, sw.leg),
        ends[0],
        ends[1],
        np.array([*sw.start, 0.0]),
        np.array([*sw.target, 0.0]),
    )


def setup_swing(problem: Problem) -> SwingSetup:
    """Resolve the robot, the platform pose and the joint angles at the footholds.

    Raises :class:`InputError` (naming the field) when a foothold is unreachable.
    """
    robot = problem.resolved_robot()
    spec = problem.leg_on_air
    assert spec is not None
    pose = PlanarPose(np.array(spec.platform.position), math.radians(spec.platform.yaw_deg))
    phi = math.radians(spec.gripper_angle_deg)
    legs = [_swing_leg(robot, pose, k, sw, phi) for k, sw in enumerate(spec.swing)]
    clinging_q = {
        leg: clinging_pose_ik(
            robot, leg, pose, np.array(a), theta4=0.0, field=f"leg_on_air.clinging.{leg}"
        )
        for leg, a in spec.clinging.items()
    }
    for leg, qa in spec.clinging_angles.items():
        check_joint_limits(robot, np.array(qa, float), f"leg_on_air.clinging_angles.{leg}")
        clinging_q[leg] = np.array(qa, float)
    g_P = pose.matrix()[:3, :3].T @ np.array(robot.gravity())
    return SwingSetup(
        problem, robot, spec, pose, legs, clinging_q, g_P, JointDrive.from_robot(robot)
    )


class SwingModel:
    """The swing's symbols and model expressions, shared by every NLP built from them.

    Symbols (one point): ``q, qd, qdd`` (3 per leg), ``i, V, sigma`` (4 per leg), ``s``.
    ``q4, qd4, qdd4`` are the full joint vectors (theta4 = phi held); ``i_expr`` the current
    (the state, or the quasi-static expression); ``dyn_res`` the RNEA residual (n,).
    """

    def __init__(
        self, setup: SwingSetup, full: bool, friction: str, s: ca.SX | None = None
    ) -> None:
        self.setup, self.full, self.friction = setup, full, friction
        nL = len(setup.legs)
        n, nm = 4 * nL, 3 * nL
        self.n, self.nm = n, nm
        self.q, self.qd, self.qdd = (ca.SX.sym(k, nm) for k in ("q", "qd", "qdd"))
        self.i, self.V, self.sig = (ca.SX.sym(k, n) for k in ("i", "V", "sigma"))
        self.s = ca.SX.sym("s") if s is None else s
        th4 = self.theta4

        def full4(v: ca.SX, fill: Any) -> ca.SX:
            return ca.vertcat(*[ca.vertcat(v[3 * k : 3 * k + 3], fill[k]) for k in range(nL)])

        zero = [0.0] * nL
        self.q4, self.qd4, self.qdd4 = (
            full4(self.q, th4),
            full4(self.qd, zero),
            full4(self.qdd, zero),
        )
        drv = setup.drive
        self.i_expr = self.i if full else drv.quasi_static_current(self.V, self.qd4)
        self.joint_names = [f"leg{lm.leg}_{j}" for lm in setup.legs for j in JOINT_NAMES]
        self.moving_names = [f"leg{lm.leg}_{j}" for lm in setup.legs for j in JOINT_NAMES[:3]]

    @property
    def phi(self) -> float:
        """The gripper angle theta4 of the problem file, rad."""
        return math.radians(self.setup.spec.gripper_angle_deg)

    @property
    def theta4(self) -> list[float]:
        """The held gripper angle theta4 of each swinging leg, rad (its start value)."""
        return [float(lm.q_start[3]) for lm in self.setup.legs]

    def held(self, points: int) -> np.ndarray:
        """Full joint angles (n, points) with every moving joint 0 and theta4 held."""
        q = np.zeros((self.n, points))
        q[3::4] = np.array(self.theta4)[:, None]
        return q

    def moving_index(self) -> np.ndarray:
        """Rows of the full joint vector (4 per leg) that carry states."""
        return np.array([4 * k + j for k in range(len(self.setup.legs)) for j in range(3)])

    @functools.cached_property
    def dyn_res(self) -> ca.SX:
        """The RNEA residual (n,) (built on first use: a build from a model cache needs it
        only to declare another NLP)."""
        st = self.setup
        sig = self.sig if self.friction == "coulomb" else None
        res = []
        for k, lm in enumerate(st.legs):
            sl = slice(4 * k, 4 * k + 4)
            tau = lm.dyn.inverse_dynamics(
                self.q4[sl], self.qd4[sl], self.qdd4[sl], ca.DM(st.gravity_P)
            )
            link = st.drive.link_torque(
                self.i_expr[sl], self.qd4[sl], self.qdd4[sl], None if sig is None else sig[sl]
            )
            res.append(tau - link)
        return ca.vertcat(*res)


def declare_swing(
    model: SwingModel,
    rows: SwingRows,
    selection: tuple[list[int], list[int]],
    bounds: dict,
    grip: bool = False,
) -> tuple[Any, Any, Layout]:
    """The swing's NLP on its own builder (:func:`declare_swing_into`)."""
    b = OCPBuilder(time=model.s)
    b.objective(declare_swing_into(b, model, rows, selection, bounds, grip=grip))
    return b.build()


def declare_swing_into(
    b: OCPBuilder,
    model: SwingModel,
    rows: SwingRows,
    selection: tuple[list[int], list[int]],
    bounds: dict,
    prefix: str = "",
    duration: Any = None,
    nominal_duration: float = 1.0,
    grip: bool = False,
) -> Any:
    """Declare the swing on ``b`` (its time symbol must be ``model.s``): blocks ``angle, rate,
    current`` (states; ``current`` with the full model), ``acc, friction_sign`` (algebraic;
    the sign with Coulomb friction), ``voltage`` (controls); the selected path rows and
    neighbour pairs of ``rows``; the boundary conditions.  Returns the Lagrange integrand (W).

    Every block and row name starts with ``prefix``.  ``duration`` (a symbol, s) puts the
    phase on the normalised time ``s``: the right-hand sides and the integrand are multiplied
    by it and the rows' scales by ``nominal_duration`` (a multi-phase NLP); ``None``: time in s.
    """
    st, m = model.setup, model.setup.robot.motor
    T = (lambda e: e) if duration is None else (lambda e: duration * e)
    P = prefix
    _declare_swing_blocks(b, model, bounds, P, 1.0 if duration is None else nominal_duration)
    b.ode(P + "angle", T(model.qd))
    b.ode(P + "rate", T(model.qdd))
    if model.full:
        b.ode(P + "current", T(model.V - m.resistance * model.i - st.drive.back_emf(model.qd4)))
    b.residual(P + "dynamics", model.dyn_res)
    rows.declare(b, *selection, prefix=prefix)
    if grip:
        declare_holding_grip_rows(model, b, P)  # the holding grippers' envelope (swing_grip)
    _swing_boundary(model, b, prefix)
    sig = model.sig if model.friction == "coulomb" else None
    obj = objective_integrand(st.problem.objective, st.drive, model.V, model.i_expr, model.qd4, sig)
    return T(obj)


def _declare_swing_blocks(
    b: OCPBuilder, model: SwingModel, bounds: dict, P: str, ts: float
) -> None:
    """Declare the swing's blocks on the model's symbols (names prefixed by ``P``; the rate
    scales of the states times ``ts``, the phase's nominal duration)."""
    st, m = model.setup, model.setup.robot.motor
    lim = st.problem.limits
    jl = np.array(st.robot.joint_limits.as_list() * len(st.legs))[model.moving_index()]
    jm = [P + j for j in model.moving_names]
    jn = [P + j for j in model.joint_names]
    qd_max, qdd_max = bounds["joint_rate_max"], bounds["joint_acc_max"]
    b.state(
        P + "angle", jm, lb=jl[:, 0], ub=jl[:, 1], scale=Q_SCALE, rate_scale=QD_SCALE * ts,
        sym=model.q,
    )  # fmt: skip
    b.state(
        P + "rate", [f"{j}_rate" for j in jm], lb=-qd_max, ub=qd_max, scale=QD_SCALE,
        rate_scale=QDD_SCALE * ts, sym=model.qd,
    )  # fmt: skip
    if model.full:
        I = lim.current_max
        b.state(
            P + "current", [f"{j}_current" for j in jn], lb=-I, ub=I, scale=I_SCALE,
            rate_scale=m.resistance * ts, mass=m.inductance, sym=model.i,
        )  # fmt: skip
    b.algebraic(
        P + "acc", [f"{j}_acc" for j in jm], lb=-qdd_max, ub=qdd_max, scale=QDD_SCALE,
        sym=model.qdd,
    )  # fmt: skip
    if model.friction == "coulomb":
        b.algebraic(
            P + "friction_sign", [f"{j}_friction_sign" for j in jn], lb=-1, ub=1, sym=model.sig
        )
    Vm = lim.voltage_max
    b.control(
        P + "voltage", [f"{j}_voltage" for j in jn], lb=-Vm, ub=Vm, scale=V_SCALE, sym=model.V
    )


def _swing_boundary(model: SwingModel, b: OCPBuilder, prefix: str = "") -> None:
    """At rest at the start footholds (electrical steady state with the full model); at rest
    at the targets."""
    st = model.setup
    mi = model.moving_index()
    q0 = np.concatenate([lm.q_start for lm in st.legs])[mi]
    qf = np.concatenate([lm.q_target for lm in st.legs])[mi]
    b.fix_initial(prefix + "angle", q0)
    b.fix_initial(prefix + "rate", 0.0)
    if model.full:
        R = st.robot.motor.resistance
        b.initial(prefix + "steady_current", model.V - R * model.i, scale=R)
    b.terminal(prefix + "angle", model.q - ca.DM(qf), scale=1.0)
    b.terminal(prefix + "rate", model.qd, scale=QD_SCALE)


@register_stage("leg_on_air")
class SwingStage:
    """The swing stage of a :class:`Problem` with ``stage: leg_on_air``: the model, the NLP
    declared on the builder, the guess and the solve plan (from ``problem.strategy``)."""

    #: ``transcription.mesh_tolerance`` when the problem leaves it None (docs/performance.md:
    #: the replay of the paper's swing lands within 1 mm of its footholds)
    default_mesh_tolerance = 1e-4
    #: solve with :data:`MUMPS_OPTIONS` (Coulomb friction; docs/performance.md)
    fast_ordering: bool = True
    #: :func:`kamambare_ocp.mesh.refine_mesh` options of the refinement: runs of quiet
    #: intervals merge up to a tenth of the duration (the hold between the bursts;
    #: docs/performance.md)
    mesh_rule: dict[str, Any] = {"max_length": 0.1, "merge_runs": True}
    #: points whose joints are always stuck (:class:`FrictionModes` ``stuck_points``): the
    #: swing starts and ends at rest (the terminal rows fix ``qd = 0`` at the last point)
    rest_points: tuple[int, ...] = (0, -1)
    #: a point that the active set sticks beside a stuck run starts from the run's friction
    #: sign (:class:`FrictionModes` ``sign_from_run``; docs/performance.md)
    sign_from_run: bool = True

    def __init__(self, problem: Problem) -> None:
        t0 = time.perf_counter()
        self.problem = problem
        self.setup = setup_swing(problem)
        self.robot = self.setup.robot
        sp = problem.strategy
        self.friction = sp.friction or "coulomb"
        if problem.margins.friction_use < 1 and self.friction != "coulomb":
            raise InputError(
                "margins.friction_use",
                "needs strategy.friction: coulomb (smooth friction tanh(qd / w) has no "
                "stiction to limit; docs/decisions.md)",
            )
        self.model = SwingModel(self.setup, problem.electrical_model == "full", self.friction)
        tr = problem.transcription
        self.grid = make_grid(
            tr.method, tr.degree, problem.horizon.nodes, problem.horizon.duration, tr.mesh
        )
        self.bounds = {
            "joint_rate_max": problem.limits.joint_rate_max or QD_MAX,
            "joint_acc_max": problem.limits.joint_acc_max or QDD_MAX,
        }
        self.grip_rows = False  # the holding grippers' rows, added when needed (swing_grip)
        key = self._cache_key("swing-stage")
        cached = model_cache.load("swing-stage", key) if key else None
        if cached is None:
            self._build_model()
            if key:
                model_cache.store("swing-stage", key, self._model_entry())
        else:
            self._restore_model(cached)
        self.nlp = self._build(self.selection)
        self.build_time = time.perf_counter() - t0

    def _build_model(self) -> None:
        """The rows, the guesser, the holding legs' map, the guess and the screened rows."""
        sp = self.problem.strategy
        self.rows = SwingRows(self.model)
        self.guesser = SwingGuess(self.model, self.rows, self.grid, sp.guess)
        self.holding = HoldingReactions(self.setup) if self.setup.clinging_q else None
        g = self.initial_guess()
        sel = self.rows.screen(g, self.grid) if sp.screening else self.rows.everything()
        self.selection = sel

    def _model_entry(self) -> dict[str, Any]:
        """What :meth:`_build_model` derived, for the model cache."""
        g = self.initial_guess()
        return {
            "rows": self.rows.numeric(),
            "rest": self.guesser.rest,
            "guess": (g.x, g.z, g.u),
            "holding": None if self.holding is None else self.holding.numeric(),
            "selection": self.selection,
        }

    def _restore_model(self, entry: dict[str, Any]) -> None:
        """:meth:`_build_model` from its model cache entry (the expressions of the rows are
        built when a declaration needs them)."""
        self.rows = SwingRows(self.model, numeric=entry["rows"])
        self.guesser = SwingGuess(self.model, self.rows, self.grid, self.problem.strategy.guess)
        self.guesser.seed(entry["rest"], Guess(*entry["guess"]))
        hold = entry["holding"]
        self.holding = None if hold is None else HoldingReactions.restored(self.setup, hold)
        self.selection = entry["selection"]

    def _cache_key(self, kind: str, *extra: Any) -> str | None:
        """The model cache's key of ``kind`` for this problem (None when the cache is off):
        the problem without its name and description, and the resolved robot."""
        if not model_cache.enabled():
            return None
        done = getattr(self, "_key_parts", None)
        if done is None or done[0] is not self.problem:
            p = self.problem.model_dump(mode="json", exclude={"name", "description"})
            done = self._key_parts = (self.problem, p, self.robot.model_dump(mode="json"))
        return model_cache.key(kind, *done[1:], *extra)

    def _build(self, selection: tuple[list[int], list[int]]) -> CollocationNLP:
        self.selection = selection
        key = self._cache_key("swing-nlp", selection, self.grip_rows)
        cached = model_cache.load("swing-nlp", key) if key else None
        if cached is not None:
            self.dae, self.boundary, self.layout = cached["declared"]
            return self._nlp_on_grid(
                functions=cached["functions"], structure=cached.get("structure")
            )
        self.dae, self.boundary, self.layout = declare_swing(
            self.model, self.rows, selection, self.bounds, self.grip_rows
        )
        nlp = self._nlp_on_grid()
        if key and (nlp.compiled or not compile_enabled(self.problem.solver.compile)):
            entry = {
                "declared": (self.dae, self.boundary, self.layout),
                "functions": (nlp.point_functions, nlp.compiled),
                "structure": nlp.structure,  # (of this problem's grid: the key has it)
            }
            model_cache.store("swing-nlp", key, entry)
        return nlp

    def _nlp_on_grid(
        self, like: CollocationNLP | None = None, functions: Any = None, structure: Any = None
    ) -> CollocationNLP:
        """The NLP of the declared DAE on :attr:`grid` (``like``: an NLP of the same DAE whose
        per-point functions it reuses; ``functions``: its per-point functions and whether they
        are compiled, ``structure``: its scatter matrices' arrays, from the model cache)."""
        fast = self.fast_ordering and self.friction == "coulomb"
        extra = {**SOLVE_OPTIONS, **(MUMPS_OPTIONS if fast else {})}
        return CollocationNLP(
            self.dae,
            self.boundary,
            self.grid,
            cost_scale=COST_SCALE,
            solver_options=solver_options(self.problem, extra),
            parallel=self.problem.strategy.threads,
            compile=self.problem.solver.compile,
            like=like,
            functions=functions,
            structure=structure,
        )

    def on_mesh(self, mesh: np.ndarray) -> SwingStage:
        """This stage on another mesh ((N + 1,) boundary fractions; mesh refinement): the
        model, rows, declared DAE (the rows the last solve ended with) and its compiled
        per-point functions are reused; the grid, the guess and the NLP are new."""
        t0 = time.perf_counter()
        fr = [float(v) for v in mesh]
        new = copy.copy(self)
        new.problem = self.problem.with_overrides(
            horizon={"nodes": len(fr) - 1}, transcription={"mesh": fr}
        )
        tr = new.problem.transcription
        new.grid = make_grid(tr.method, tr.degree, len(fr) - 1, new.problem.horizon.duration, fr)
        new.guesser = self.guesser.on_grid(new.grid)
        new.modes = new.start_modes = None
        new.nlp = new._nlp_on_grid(like=self.nlp)
        new.build_time = time.perf_counter() - t0
        return new

    # ------------------------------------------------------------------ interface
    @property
    def n_joints(self) -> int:
        return self.model.n

    def motors(self) -> list[str]:
        """Motor names, ``leg<l>_theta<j>``."""
        return list(self.model.joint_names)

    def initial_guess(self, perturb: np.ndarray | None = None) -> Guess:
        """The guess of :class:`.SwingGuess` (``perturb`` (n,) shifts its rest pose)."""
        return self.guesser.initial_guess(perturb)

    def plan(self) -> Plan:
        """The solve plan of ``problem.strategy``: one solve; friction modes (Coulomb) and
        screening (when on) in the active-set loop."""
        sp = self.problem.strategy
        ups: list[Any] = []
        if sp.screening:
            ups.append(Screening(self.selection, self._violations))
        if self.friction == "coulomb":
            mi = self.model.moving_index()
            use = self.problem.margins.friction_use
            start = getattr(self, "start_modes", None)
            ups.append(
                FrictionModes(
                    "rate", "friction_sign", None, mi, sp.widen, use, initial=start,
                    stuck_points=self.rest_points, sign_from_run=self.sign_from_run,
                )
            )  # fmt: skip
        return Plan(Solve(), ups, sp.max_rounds)

    def build_nlp(self, selection: tuple[list[int], list[int]]) -> CollocationNLP:
        """The NLP with the selected rows (and the holding grippers' rows when
        ``grip_rows``)."""
        return self._build(selection)

    def _violations(self, sol: Solution, selection: Any) -> Any:
        rows, pairs = selection
        bad_rows, bad_pairs = self.rows.violations(self.split(sol), self.grid)
        return sorted(set(rows) | set(bad_rows)), sorted(set(pairs) | set(bad_pairs))

    def solve(
        self,
        guess: Guess | None = None,
        interrupted: Any = None,
        options: dict[str, Any] | None = None,
    ) -> Solution:
        """Run :meth:`plan` from ``guess`` (default: :meth:`initial_guess`); ``options``:
        Ipopt options of its first solve (e.g. a smaller ``mu_init`` from a close guess)."""
        g = guess if guess is not None else self.initial_guess()
        ctx = SolveContext(self.nlp, self.layout, rebuild=self._build)
        if interrupted is not None:
            ctx.interrupted = interrupted
        plan = self.plan()
        if options:
            plan = Plan(Solve(options), plan.updaters, plan.max_rounds)
        elif g.lam_x is not None:  # a warm start: the primal and dual point of a neighbouring NLP
            plan = Plan(Solve(dict(WARM_OPTIONS)), plan.updaters, plan.max_rounds)
        sol = run_plan(ctx, plan, g)
        self.nlp = ctx.nlp
        fm = [u for u in plan.updaters if isinstance(u, FrictionModes)]
        self.modes = fm[0].modes if fm else None
        again = swing_grip_pass(self, sol, interrupted)  # the holding grippers' rows if needed
        if again is not sol:
            self.modes, sol = None, again  # re-solved by another plan: its modes are unknown
        sol.stats["friction"] = self.friction
        sol.stats["friction_law_violation"] = self.friction_law_violation(sol)
        return sol

    def point_modes(self, sol: Solution) -> np.ndarray | None:
        """The friction modes (3 per leg, P) in {-1, 0, 1} the last solve ended with (Coulomb
        friction; None otherwise), for a switch-aware mesh (:func:`kamambare_ocp.mesh.
        switch_times`)."""
        M = getattr(self, "modes", None)
        return None if M is None or M.shape[1] != sol.grid.points else np.asarray(M)

    def mode_rates(self, g: Solution | Guess) -> np.ndarray:
        """The rates (rad/s, 3 per leg, P) of the joints that carry friction modes (the rows of
        :meth:`point_modes`) in a solution or guess."""
        return self.layout.get(g, "rate")

    def set_start_modes(self, modes: np.ndarray | None) -> None:
        """Friction modes (3 per leg, P) the next solve starts from instead of reading them
        off its guess (a previous mesh's, :func:`kamambare_ocp.mesh.transfer_modes`)."""
        self.start_modes = None if modes is None else np.asarray(modes, int)

    def friction_law_violation(self, sol: Solution) -> float:
        """Largest deviation from Coulomb's law at the points (0 with smooth friction)."""
        from ..ocp.friction_modes import friction_law_violation

        if self.friction != "coulomb":
            return 0.0
        sp = self.split(sol)
        mi = self.model.moving_index()
        return friction_law_violation(sp["qd"][mi], sp["sigma"][mi], sp["sigma"])

    def check_complete(self, sol: Solution) -> dict[str, float]:
        """Largest violation of every candidate path row and neighbour pair."""
        return self.rows.check_complete(self.split(sol), self.grid)

    def holding_currents(self) -> dict[str, np.ndarray]:
        """Currents (A) that hold the swinging legs at rest at the start and target footholds."""
        st = self.setup
        out = {}
        for where, attr in (("start footholds", "q_start"), ("target footholds", "q_target")):
            q = np.concatenate([getattr(lm, attr) for lm in st.legs])[:, None]
            z = np.zeros_like(q)
            out[where] = self.guesser.currents_for(q, z, z)[:, 0]
        return out

    # ------------------------------------------------------------------ results
    def split(self, sol: Solution | Guess) -> dict[str, np.ndarray]:
        """Named arrays ``q, qd, qdd, i, V`` (n, P), 4 joints per leg (theta4 = phi held), and
        ``sigma`` (the friction sign, Coulomb only)."""
        lay, md = self.layout, self.model
        mi = md.moving_index()
        P = np.asarray(sol.x).shape[1]
        q = md.held(P)
        qd, qdd = np.zeros((md.n, P)), np.zeros((md.n, P))
        q[mi], qd[mi], qdd[mi] = lay.get(sol, "angle"), lay.get(sol, "rate"), lay.get(sol, "acc")
        V = lay.get(sol, "voltage")
        if md.full:
            i = lay.get(sol, "current")
        else:
            i = np.array(ca.evalf(self.setup.drive.quasi_static_current(ca.DM(V), ca.DM(qd))))
        out = {"q": q, "qd": qd, "qdd": qdd, "i": i, "V": V}
        if self.friction == "coulomb":
            out["sigma"] = lay.get(sol, "friction_sign")
        return out

    def columns(self, sol: Solution) -> dict[str, np.ndarray]:
        """``time`` (s) and per motor: angle (rad), rate (rad/s), acc (rad/s^2), torque (N m),
        current (A), voltage (V); the gripper tip in {O} (m)."""
        sp = self.split(sol)
        tau = self.guesser.link_torques(sp["q"], sp["qd"], sp["qdd"])
        cols: dict[str, np.ndarray] = {"time": self.grid.t.copy()}
        for r, name in enumerate(self.model.joint_names):
            cols[name] = sp["q"][r]
            cols[f"{name}_rate"] = sp["qd"][r]
            cols[f"{name}_acc"] = sp["qdd"][r]
            cols[f"{name}_torque"] = tau[r]
            cols[f"{name}_current"] = sp["i"][r]
            cols[f"{name}_voltage"] = sp["V"][r]
        for leg, tip in self.tip_positions(sp["q"]).items():
            for a_, row in zip("xyz", tip, strict=True):
                cols[f"leg{leg}_tip_{a_}"] = row
        if self.holding is not None:  # the holding grippers' wrenches and envelope use
            hc = holding_columns(self.holding, self.model, sp)
            cols.update(hc["columns"])
            cols.update(grip_columns(self.robot.grip, hc["gripper"]))
        return cols

    def static_grip_check(self) -> None:
        """Refuse a grip envelope that the holding grippers exceed with the swinging legs at
        rest at their start or target footholds (:class:`InputError`)."""
        static_holding_check(self.holding, self.model)

    def tip_positions(self, q: np.ndarray) -> dict[int, np.ndarray]:
        """Gripper tips (3, P) in {O} (m) of the swinging legs at the joint angles ``q``."""
        T = self.setup.pose.matrix()
        out = {}
        for k, lm in enumerate(self.setup.legs):
            tip = np.array(lm.kin.fk_air.map(q.shape[1])(q[4 * k : 4 * k + 4])[1])
            out[lm.leg] = T[:3, :3] @ tip + T[:3, 3:4]
        return out

    def energies(self, sol: Solution) -> dict[str, float]:
        """Energy terms (J): electrical input, copper, gear and joint friction losses, the
        change of magnetic, rotor and link energy, and the regenerated energy, under the law
        the NLP solved (Coulomb friction: the solution's friction signs)."""
        sp = self.split(sol)
        w = quadrature_weights(self.grid)
        e = energy_terms(
            self.setup.drive, w, sp["V"], sp["i"], sp["qd"], sp["qdd"], sp.get("sigma")
        )
        L = self.robot.motor.inductance
        e["magnetic_change"] = float(0.5 * L * (sp["i"][:, -1] ** 2 - sp["i"][:, 0] ** 2).sum())
        return e

    def energy_law(self, sol: Solution) -> dict[str, Any]:
        """The law :meth:`energies` booked the losses of ``sol`` with (:func:`energy_law`):
        the NLP's friction signs under Coulomb friction, ``|i|`` smoothed (as the NLP)."""
        return energy_law(self.setup.drive, self.friction == "coulomb", False)

    def resolved(self) -> dict[str, Any]:
        """Every bound and strategy setting the stage resolved from defaults."""
        return {"bounds": dict(self.bounds), "friction": self.friction}

    def baseline(self) -> dict[str, Any]:
        """Rest-to-rest quintic joint trajectory over the same t_f on the same model.

        Currents by inverse dynamics with the inductance neglected; integrals by the trapezoid
        rule on 2001 points.  Clearance constraints are not imposed on the baseline.
        """
        st = self.setup
        T = self.problem.horizon.duration
        t = np.linspace(0.0, T, 2001)
        a, da, dda = quintic(t / T)
        q0 = np.concatenate([lm.q_start for lm in st.legs])[:, None]
        qf = np.concatenate([lm.q_target for lm in st.legs])[:, None]
        q, qd, qdd = q0 + (qf - q0) * a, (qf - q0) * da / T, (qf - q0) * dda / T**2
        i = self.guesser.currents_for(q, qd, qdd)
        V = np.array(ca.evalf(st.drive.voltage(ca.DM(i), ca.DM(qd))))
        w = np.full(len(t), t[1] - t[0])
        w[0] = w[-1] = 0.5 * (t[1] - t[0])
        return baseline_report("quintic joint trajectory", self.problem, st.drive, w, V, i, qd, qdd)


__all__ = [
    "SwingModel",
    "SwingSetup",
    "SwingStage",
    "declare_swing",
    "declare_swing_into",
    "setup_swing",
]

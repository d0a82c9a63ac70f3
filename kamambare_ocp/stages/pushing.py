"""The "pushing stage": two diagonal legs cling and move the platform (a closed chain).

The model and its two formulations are in :mod:`.pushing_model`, the set-up from the problem
file in :mod:`.pushing_setup`, the guesses in :mod:`.pushing_guess`; :class:`PushingStage`
composes them with the solve plan of ``problem.strategy``: the exact Coulomb law by friction
modes (default in minimal coordinates: the chain's modes and current signs of
:mod:`kamambare_ocp.ocp.chain_modes`, seeded by the frictionless problem; in full coordinates
per-joint modes) or the smoothed law by the friction continuation (``friction: smooth``: the
NLP parameter ``friction_scale`` at each fraction in turn), and the saved columns, energies
and the paper's pseudo-inverse baseline.
"""

from __future__ import annotations

import math
import time
from typing import Any

import casadi as ca
import numpy as np

from .. import model_cache
from ..compiled import compile_enabled
from ..coupler import CouplerCoordinates, choose_crank_leg
from ..errors import InputError
from ..grip import grip_columns, refuse_envelope
from ..ocp.chain_modes import ChainFrictionModes, FrictionlessSeed
from ..ocp.registry import register_stage
from ..ocp.strategies import Continuation, FrictionModes, Plan, Solve, SolveContext, run_plan
from ..singularity import ROTATED_EULER_FRAME
from ..spatial import zyz_angles
from ..spec import Problem
from ..transcription import CollocationNLP, Guess, Solution, make_grid
from .common import (
    baseline_report,
    energy_law,
    energy_terms,
    quadrature_weights,
    solver_options,
)
from .pushing_grip import grip_pass
from .pushing_guess import PushingGuess, coulomb_sign
from .pushing_model import (
    QD_MAX,
    QDD_MAX,
    PushingModel,
    declare_full,
    declare_minimal,
    grip_wrenches,
    least_grip_use,
)
from .pushing_setup import (
    PushingSetup,
    derive_foothold_yaw,
    derive_locked,
    derive_target_yaw,
    lift_leg,
    setup_pushing,
)

COST_SCALE = 1000.0  # J
#: continuation fractions of the friction scale when the problem file gives none
CONTINUATION = (0.0, 0.5)
#: Ipopt options of the pushing stage over the problem's solver settings: "acceptable" must
#: still mean feasible (Ipopt's default allows 1e-2); MUMPS pivot tolerance 1e-4 for these
#: badly conditioned KKT systems (docs/decisions.md)
SOLVE_OPTIONS: dict[str, Any] = {"acceptable_constr_viol_tol": 1e-7}


def friction_law(problem: Problem, robot: Any) -> str:
    """The friction law a pushing-stage problem is solved with: ``strategy.friction``, else the
    exact Coulomb law in minimal coordinates and the smoothed one in full coordinates; a drive
    without Coulomb friction and gear-mesh loss has no friction law to treat (``smooth``)."""
    lossy = robot.friction.coulomb > 0 or robot.motor.gear_efficiency < 1
    spec = problem.pushing_stage
    default = "coulomb" if spec is None or spec.coordinates == "minimal" else "smooth"
    return (problem.strategy.friction or default) if lossy else "smooth"


@register_stage("pushing_stage")
class PushingStage:
    """The pushing stage of a :class:`Problem` with ``stage: pushing_stage``."""

    def __init__(self, problem: Problem) -> None:
        t0 = time.perf_counter()
        self.problem = problem
        self.setup = setup_pushing(problem)
        self.robot = self.setup.robot
        sp, st = problem.strategy, self.setup
        self.coordinates = st.spec.coordinates
        self.friction = friction_law(problem, self.robot)
        coupler = None
        if self.coordinates == "minimal":
            leg = choose_crank_leg(st.chain, [st.q_start, st.q_target])
            if leg is None:
                raise InputError(
                    "pushing_stage.target",
                    "no chart of the minimal coordinates reaches it from the start (a clinging "
                    "leg's hip angle crosses 0 or 180 deg on the way); split the push or use "
                    "pushing_stage.coordinates: full",
                )
            coupler = CouplerCoordinates(st.chain, st.q_start, leg)
        self.coupler = coupler
        self.model = PushingModel(st, problem.electrical_model == "full", coupler)
        self.bounds = {
            "joint_rate_max": problem.limits.joint_rate_max or QD_MAX,
            "joint_acc_max": problem.limits.joint_acc_max or QDD_MAX,
        }
        self.continuation = self._continuation()
        if problem.margins.friction_use < 1 and self.friction != "coulomb":
            raise InputError(
                "margins.friction_use",
                "needs strategy.friction: coulomb (smooth friction tanh(qd / w) has no "
                "stiction to limit; docs/decisions.md)",
            )
        coul = self.friction == "coulomb"
        fs = 1.0 if self.continuation or (coul and coupler is not None) else None
        key = model_cache.problem_key("pushing-nlp", problem, self.robot)
        cached = model_cache.load("pushing-nlp", key) if key else None
        self._cached: tuple[Any, ...] | None = None  # (the DAE, its functions, structure)
        if cached is not None:
            self.dae, self.boundary, self.layout = cached["declared"]
            self._cached = (self.dae, cached["functions"], cached.get("structure"))
        elif coupler is not None:
            self.dae, self.boundary, self.layout = declare_minimal(
                self.model, self.bounds, fs, coulomb=coul
            )
        else:
            self.dae, self.boundary, self.layout = declare_full(self.model, self.bounds, fs, coul)
        tr = problem.transcription
        self.grid = make_grid(
            tr.method, tr.degree, problem.horizon.nodes, problem.horizon.duration, tr.mesh
        )
        self.guesser = PushingGuess(self.model, self.grid, sp.guess, self.friction == "coulomb")
        self.nlp = self.build_nlp()
        wanted = compile_enabled(problem.solver.compile)
        if key and cached is None and (self.nlp.compiled or not wanted):
            entry = {
                "declared": (self.dae, self.boundary, self.layout),
                "functions": (self.nlp.point_functions, self.nlp.compiled),
                "structure": self.nlp.structure,  # (of this problem's grid: the key has it)
            }
            model_cache.store("pushing-nlp", key, entry)
        self._bounds = (self.nlp.lbx.copy(), self.nlp.ubx.copy())
        self._best: Solution | None = None
        self._last: Solution | None = None
        self.build_time = time.perf_counter() - t0

    def _continuation(self) -> tuple[float, ...]:
        """The friction-continuation fractions (smooth friction on a lossy drive only)."""
        rb = self.robot
        lossy = rb.friction.coulomb > 0 or rb.motor.gear_efficiency < 1
        if self.friction != "smooth" or not lossy:
            return ()
        given = self.problem.strategy.continuation
        return tuple(CONTINUATION if given is None else given)

    def build_nlp(self) -> CollocationNLP:
        """The collocation NLP of the stage's current ``dae`` and ``boundary`` (their per-point
        functions from the model cache when the DAE is the one it gave)."""
        known = self._cached
        return CollocationNLP(
            self.dae,
            self.boundary,
            self.grid,
            cost_scale=COST_SCALE,
            solver_options=self._ipopt_options(),
            parallel=self.problem.strategy.threads,
            compile=self.problem.solver.compile,
            functions=known[1] if known is not None and known[0] is self.dae else None,
            structure=known[2] if known is not None and known[0] is self.dae else None,
        )

    def _ipopt_options(self) -> dict[str, Any]:
        extra = dict(SOLVE_OPTIONS)
        if self.problem.solver.linear_solver == "mumps":
            extra["mumps_pivtol"] = 1e-4
        return solver_options(self.problem, extra)

    # ------------------------------------------------------------------ interface
    @property
    def n_joints(self) -> int:
        return 8

    def motors(self) -> list[str]:
        """Names of the driven motors, ``leg<l>_theta<j>``."""
        return self.setup.motor_names

    def holding_currents(self) -> dict[str, np.ndarray]:
        """No static refusal for the pushing stage (holding needs the chain's split)."""
        return {}

    def resolved(self) -> dict[str, Any]:
        """Every bound and strategy setting the stage resolved from defaults."""
        return {
            "bounds": dict(self.bounds),
            "friction": self.friction,
            "continuation": list(self.continuation),
            "coordinates": self.coordinates,
        }

    def initial_guess(self, perturb: np.ndarray | None = None) -> Guess:
        """Coupler-curve path, quintic timing, minimum-norm currents (:class:`.PushingGuess`)."""
        return self.guesser.initial_guess(self.layout, perturb)

    def reference_motion(self, t: np.ndarray, perturb: np.ndarray | None = None) -> dict:
        """The guess path (``q, qd, qdd`` (8, n)) at times ``t``."""
        return self.guesser.reference_motion(t, perturb)

    def joint_torques(self, i: Any, qd: Any, qdd: Any, sig: Any = None) -> Any:
        """Torques the drives deliver to the links (:meth:`.PushingModel.joint_torques`)."""
        return self.model.joint_torques(i, qd, qdd, sig)

    def plan(self, guess: Guess) -> Plan:
        """Coulomb: friction modes on every joint (minimal coordinates: the chain's modes and
        current signs, :class:`.ChainFrictionModes`); smooth: the friction continuation (a
        cold problem only), else one solve."""
        sp = self.problem.strategy
        if self.friction == "coulomb" and self.coupler is not None:
            modes = self.chain_modes()
            start = (
                FrictionlessSeed("friction_scale", "current_abs_smoothing", modes)
                if guess.lam_x is None
                else Solve()
            )
            return Plan(start, [modes], sp.max_rounds)
        if self.friction == "coulomb":
            use = self.problem.margins.friction_use
            modes = FrictionModes("rate", "friction_sign", widen=sp.widen, use=use)
            return Plan(Solve(), [modes], sp.max_rounds)
        if self.continuation and guess.lam_x is None:
            return Plan(Continuation("friction_scale", self.continuation), [], 1)
        return Plan(Solve(), [], 1)

    def chain_modes(self) -> ChainFrictionModes:
        """The friction-mode updater of the minimal coordinates: the four pitch joints tied to
        the femur-angle rate (``theta2' = xi_0'``, ``theta3' = -xi_0'``), the current signs of
        the exact ``|i|``."""
        cp, st = self.coupler, self.setup
        assert cp is not None
        tied = {1: (0, 1), 2: (0, -1), 5: (0, 1), 6: (0, -1)}
        m, f = self.robot.motor, self.robot.friction
        a = (1 - m.gear_efficiency) * m.gear_ratio * m.torque_constant
        vmap: dict[int, ca.Function] = {}

        def velocity_map(xi: np.ndarray) -> np.ndarray:
            P = xi.shape[1]
            if P not in vmap:
                vmap[P] = cp.velocity_map.map(P)
            return np.array(vmap[P](xi), float).reshape(8, P, 2, order="F").transpose(1, 0, 2)

        def weights(sol: Solution) -> np.ndarray:
            i = self.layout.get(sol, "current")
            W = np.full((8, i.shape[1]), f.coulomb)
            W[st.driven] += a * np.abs(i)
            return W

        blocks = ("coordinate_rate", "rate", "friction_sign", "current", "current_sign")
        sp, use = self.problem.strategy, self.problem.margins.friction_use
        return ChainFrictionModes(blocks, tied, velocity_map, weights, widen=sp.widen, use=use)

    def solve(self, guess: Guess | None = None, interrupted: Any = None) -> Solution:
        """Run :meth:`plan` from ``guess`` (default: :meth:`initial_guess`)."""
        g = guess if guess is not None else self.initial_guess()
        # every solve starts from the bounds without friction modes (a plan leaves its last
        # pattern in the NLP's bounds)
        self.nlp.lbx, self.nlp.ubx = self._bounds[0].copy(), self._bounds[1].copy()
        ctx = SolveContext(self.nlp, self.layout)
        if interrupted is not None:
            ctx.interrupted = interrupted
        plan = self.plan(g)
        sol = run_plan(ctx, plan, g)
        sol = grip_pass(self, sol, self.plan, interrupted)  # the envelope rows if needed
        plan = getattr(self, "grip_plan", plan)
        if self.friction == "coulomb":
            self.modes = plan.updaters[0].modes
            sol.stats["friction_modes_reverted"] = bool(getattr(plan.updaters[0], "reverted", 0))
            sol.stats["friction_law_violation"] = self.friction_law_violation(sol)
        sol.stats["friction"] = self.friction
        self._last = sol
        if sol.success and (self._best is None or sol.objective < self._best.objective):
            self._best = sol
        return sol

    def friction_law_violation(self, sol: Solution) -> float:
        """Largest deviation from Coulomb's law at the points (0 with smooth friction)."""
        from ..ocp.friction_modes import friction_law_violation

        if self.friction != "coulomb":
            return 0.0
        lay = self.layout
        v = friction_law_violation(lay.get(sol, "rate"), lay.get(sol, "friction_sign"))
        if lay.has("current_sign"):  # |i| = s i: s = +-1 and s i >= 0
            i, s = lay.get(sol, "current"), lay.get(sol, "current_sign")
            v = max(v, float(np.abs(np.abs(s) - 1).max()), float(np.maximum(-s * i, 0).max()))
        return v

    # ------------------------------------------------------------------ results
    def split(self, sol: Solution) -> dict[str, np.ndarray]:
        """Named arrays ``q, qd, qdd`` (8, P), ``i, V`` (6, P), ``lambda, gamma`` (6, P);
        ``w`` (8, P) with the pseudo-inverse split, ``sigma`` (8, P) with Coulomb friction."""
        lay = self.layout
        q, qd, qdd = (lay.get(sol, k) for k in ("angle", "rate", "acc"))
        i, V = lay.get(sol, "current"), lay.get(sol, "voltage")
        P = q.shape[1]
        out = {"q": q, "qd": qd, "qdd": qdd, "i": i, "V": V}
        if self.coupler is not None:
            sig = lay.get(sol, "friction_sign") if self.friction == "coulomb" else None
            if "wrench" in lay.blocks:  # grip rows: the wrench is a variable
                out["lambda"] = lay.get(sol, "wrench")
            else:
                out["lambda"] = self.model.constraint_wrench(q, qd, qdd, i, sig)
            out["gamma"] = np.zeros((6, P))
            if sig is not None:
                out["sigma"] = sig
            if self.model.pinv:
                Gm = np.array(self.coupler.velocity_map.map(P)(lay.get(sol, "coordinates")), float)
                al = lay.get(sol, "alpha")
                out["w"] = np.array([Gm[:, 2 * k : 2 * k + 2] @ al[:, k] for k in range(P)]).T
            return out
        out["lambda"], out["gamma"] = lay.get(sol, "wrench"), lay.get(sol, "velocity_correction")
        if self.model.pinv:
            out["w"] = lay.get(sol, "w")
        if self.friction == "coulomb":
            out["sigma"] = lay.get(sol, "friction_sign")
        return out

    def columns(self, sol: Solution) -> dict[str, np.ndarray]:
        """``time`` (s); per joint angle, rate, acc, torque on the link, current and voltage
        (0 at the passive joints); the platform centre (m), yaw (rad) and Z-Y-Z angles in the
        rotated surface frame of Fig. 8(b); the surface wrench on each clinging gripper ({O}
        axes, N and N m) and the loop-closure position residual (m)."""
        sp = self.split(sol)
        cols = pushing_columns(
            self.setup, self.grid.t, sp["q"], sp["qd"], sp["qdd"], sp["i"], sp["V"], sp["lambda"]
        )
        cols.update(grip_columns(self.robot.grip, grip_wrenches(self.model, cols)))
        return cols

    def static_grip_check(self) -> None:
        """Refuse a grip envelope that cannot hold the chain still at the start or the end
        (:class:`InputError` naming the gripper and the component)."""
        coul = self.friction == "coulomb"
        for where, q in (("start", self.setup.q_start), ("target", self.setup.q_target)):
            refuse_envelope(self.robot.grip, least_grip_use(self.model, q, coul), where)

    def energies(self, sol: Solution) -> dict[str, float]:
        """Energy terms (J) of the driven motors, the magnetic energy change, the passive
        joints' friction and rotor work, and the change of kinetic and potential energy."""
        sp = self.split(sol)
        return pushing_energies(
            self.setup,
            self.grid,
            sp["q"],
            sp["qd"],
            sp["qdd"],
            sp["i"],
            sp["V"],
            sp.get("sigma"),
            self._current_abs(sol, sp["i"]),
        )

    def energy_law(self, sol: Solution) -> dict[str, Any]:
        """The law :meth:`energies` booked the losses of ``sol`` with (:func:`energy_law`):
        the NLP's friction signs under Coulomb friction, ``|i|`` exact where the NLP's was
        (:meth:`_exact_current_abs`)."""
        coul = self.friction == "coulomb"
        return energy_law(self.setup.drive, coul, self._exact_current_abs(sol))

    def _exact_current_abs(self, sol: Solution) -> bool:
        """Whether the gear loss of ``sol`` took ``|i|`` as ``s i`` with current signs ``s``
        (the blocks exist and the parameter ``current_abs_smoothing`` was 0)."""
        if "current_sign" not in self.layout.blocks:
            return False
        dae = self.dae
        p = np.asarray(sol.p, float) if np.size(sol.p) else np.asarray(dae.p_default, float)
        return float(p[list(dae.p_names).index("current_abs_smoothing")]) == 0.0

    def _current_abs(self, sol: Solution, i: np.ndarray) -> np.ndarray | None:
        """``|i|`` (6, P) as the NLP's gear loss took it (``s i``), or None (smoothed)."""
        if not self._exact_current_abs(sol):
            return None
        return self.layout.get(sol, "current_sign") * i

    def baseline(self, sol: Solution | None = None) -> dict[str, Any]:
        """The paper's minimum-norm (pseudo-inverse) torque split along the optimised path
        (``sol``, else the best successful solve, else the last, else the guess path).

        Voltages ``R i + L di/dt + k_e n qd`` (di/dt by finite differences on the grid);
        energies with the NLP's quadrature weights, so the objective compares one to one.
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
        i = self.guesser.split_torques(q, qd, qdd, sig)["i"]
        di = np.gradient(i, self.grid.t, axis=1)
        V = np.array(ca.evalf(st.drive.voltage(ca.DM(i), ca.DM(qd[st.driven]), ca.DM(di))))
        w = quadrature_weights(self.grid)
        out = baseline_report(
            kind, self.problem, st.drive, w, V, i, qd[st.driven], qdd[st.driven], tol=1e-9
        )
        if sol is not None:
            obj = out["objective"]
            out["optimum_objective"] = sol.objective
            out["saving_percent"] = 100.0 * (obj - sol.objective) / obj if obj else None
        return out


# ------------------------------------------------------------------------------ columns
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
    """Trajectory columns of a pushing-stage motion (see :meth:`PushingStage.columns`)."""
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
    sigma: np.ndarray | None = None,
    current_abs: np.ndarray | None = None,
) -> dict[str, float]:
    """Energy terms (J) of a pushing-stage motion on the NLP grid, under the law its NLP
    solved: ``sigma`` (8, P) the friction signs of the exact Coulomb law, ``current_abs``
    (6, P) the gear loss's ``|i|`` (``None``: smoothed, see
    :func:`~kamambare_ocp.stages.common.energy_terms`)."""
    w = quadrature_weights(grid)
    drv = st.drive
    sd = None if sigma is None else sigma[st.driven]
    e = energy_terms(drv, w, V, i, qd[st.driven], qdd[st.driven], sd, current_abs)
    L = st.robot.motor.inductance
    e["magnetic_change"] = float(0.5 * L * (i[:, -1] ** 2 - i[:, 0] ** 2).sum())
    qp, qddp = qd[st.passive], qdd[st.passive]
    sp_ = None if sigma is None else ca.DM(sigma[st.passive])
    fr = np.array(ca.evalf(drv.friction_torque(ca.DM(qp), sp_)))
    e["passive_friction"] = float((fr * qp).sum(axis=0) @ w)
    e["passive_rotor_kinetic"] = float((drv.reflected_inertia() * qddp * qp).sum(axis=0) @ w)
    k0, p0 = (float(v) for v in st.chain.energy(q[:, 0], qd[:, 0]))
    k1, p1 = (float(v) for v in st.chain.energy(q[:, -1], qd[:, -1]))
    e["kinetic_change"] = k1 - k0
    e["potential_change"] = p1 - p0
    return e


__all__ = [
    "PushingStage",
    "coulomb_sign",
    "friction_law",
    "PushingSetup",
    "derive_foothold_yaw",
    "derive_locked",
    "derive_target_yaw",
    "lift_leg",
    "pushing_columns",
    "pushing_energies",
    "setup_pushing",
]

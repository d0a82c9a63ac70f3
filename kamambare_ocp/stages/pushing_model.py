"""The pushing stage's model and its NLP declared on the OCP builder, in two formulations.

``minimal`` (:func:`declare_minimal`, default)
    The chain's two coordinates ``xi = [theta2, psi]`` (:mod:`kamambare_ocp.coupler`),
    ``q = q(xi)`` in closed form, the loop closed identically; virtual-work dynamics
    (eqs. 61-64 in these coordinates) with the joint motion lifted as algebraic variables::

        xi' = xi_rate,  xi_rate' = xi_acc,  L i' = V - R i - k_e n qd     (driven joints)
        0   = G(xi)^T (RNEA(q, qd, qdd) - tau_joint(i, qd, qdd))           (2)
        0   = q - q(xi),  qd - G xi_rate,  qdd - G xi_acc - Gdot xi_rate    (24)

    index 1, regular where the weld's Jacobian ``J_c`` loses rank (legs parallel); the
    gripper wrenches are recovered after the solve (:meth:`PushingModel.constraint_wrench`).

``full`` (:func:`declare_full`)
    ``q`` (8), ``qd`` (8), the currents; algebraic ``qdd``, the weld wrench ``lambda`` (6)
    and the velocity correction ``gamma`` (6) of the GGL-stabilised index-2 form::

        q' = qd + J_c(q)^T gamma,  qd' = qdd,  L i' = V - R i - k_e n qd
        0 = RNEA(q, qd, qdd; lambda) - tau_joint,  0 = Phi(q),  0 = J_c(q) qd

``tau_joint = n k_t i - tau_gear - tau_friction - n^2 J_m qdd`` at the driven joints and
``-tau_friction - n^2 J_m qdd`` at the passive ones (:class:`~kamambare_ocp.motor.JointDrive`).
The friction sign is the smoothed ``tanh(qd / w)`` or, with Coulomb friction (full
coordinates), an algebraic ``sigma`` fixed per point by friction modes; an optional NLP
parameter ``friction_scale`` scales the Coulomb friction and the gear-mesh loss (continuation).
``pseudo_inverse`` adds the KKT conditions of the paper's minimum-norm torque split.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..coupler import CouplerCoordinates
from ..grip import envelope_rows, gripper_frame_wrench, least_use_at_rest
from ..kinematics import LegKinematics
from ..motor import smooth_abs
from ..ocp.builder import Layout, OCPBuilder
from ..transcription import DAE, Boundary
from .common import objective_integrand
from .pushing_setup import PushingSetup

QD_MAX = 1.0  # rad/s, default joint-rate bound (the stage moves 0.39 m in 40 s)
QDD_MAX = 20.0  # rad/s^2
QD_SCALE = 0.02
QDD_SCALE = 0.005
LAMBDA_SCALE = np.array([50.0, 50.0, 50.0, 10.0, 10.0, 10.0])
LAMBDA_MAX = 1e4
V_SCALE = 5.0
#: least ``sin^2`` of the angle between the coupler and the follower's crank allowed by the
#: minimal-coordinate chart (coupler.CouplerCoordinates.margin; 0.005: 4 deg)
CHART_MARGIN = 0.005


def selection_matrix(idx: np.ndarray, n: int = 8) -> np.ndarray:
    """``S`` (len(idx), n) with ``S x = x[idx]``."""
    S = np.zeros((len(idx), n))
    S[np.arange(len(idx)), idx] = 1.0
    return S


class PushingModel:
    """The closed chain's torque law and configuration rows of a pushing-stage set-up.

    ``full``: the full electrical model (currents are states); ``pinv``: the pseudo-inverse
    torque split; ``coupler``: the minimal-coordinate chart (None in full coordinates).
    """

    def __init__(self, setup: PushingSetup, full: bool, coupler: CouplerCoordinates | None) -> None:
        self.setup, self.full, self.coupler = setup, full, coupler
        self.pinv = setup.spec.torque_split == "pseudo_inverse"
        self.nd = len(setup.driven)
        self.lowest_offset = self._lowest_offset()
        self.grip = setup.robot.grip
        self._wrench_fn: dict[tuple[int, bool], ca.Function] = {}

    def joint_torques(
        self,
        i: Any,
        qd: Any,
        qdd: Any,
        sig: Any = None,
        friction_scale: Any = 1.0,
        current_abs: Any = None,
    ) -> Any:
        """Torques the drives deliver to the links (8,): motor torque at the driven joints,
        friction and rotor inertia only at the passive ones (``sig`` (8,): the friction sign
        variable, else the smoothed sign; ``current_abs`` (6,): an expression of ``|i|`` for
        the gear-mesh loss, e.g. ``s i`` with the current-sign variable ``s``, else |i|
        smoothed)."""
        st = self.setup
        drv = st.drive
        out = []
        for k in range(8):
            sg = None if sig is None else sig[k]
            if k in st.passive:
                out.append(drv.passive_torque(qd[k], qdd[k], sg, friction_scale))
                continue
            r = int(np.where(st.driven == k)[0][0])
            ia = None if current_abs is None else current_abs[r]
            out.append(drv.link_torque(i[r], qd[k], qdd[k], sg, friction_scale, ia))
        return ca.vertcat(*out)

    def driven(self, v: Any) -> Any:
        """The driven joints' rows of an (8,) expression."""
        return ca.vertcat(*[v[int(k)] for k in self.setup.driven])

    def _lowest_offset(self) -> float:
        """Height (m) of the lowest point of the platform and the locked legs below the
        platform plane (on the closure manifold every such point keeps its offset)."""
        rb = self.setup.robot
        offsets = [0.0]
        self.locked_tip_offsets = []
        for leg, ql in self.setup.locked.items():
            outs = LegKinematics(rb, leg).fk_air(ca.DM(ql))
            offsets += [float(np.array(p_, float).ravel()[2]) for p_ in outs[1:]]
            self.locked_tip_offsets.append(float(np.array(outs[1], float).ravel()[2]))
        return min(offsets)

    def pose_rows(self, b: OCPBuilder, q: Any, prefix: str = "") -> None:
        """Configuration rows of both formulations: the lowest point of the platform and the
        locked legs ``surface`` above the surface (on the closure manifold the platform is
        parallel to it, so one row keeps every point clear), and the optional
        ``singularity_margin`` of both clinging legs."""
        st = self.setup
        T_P = st.chain.kinematics(q)[0]
        b.path(
            prefix + "clearance",
            T_P[2, 3] + self.lowest_offset,
            st.spec.clearance.surface,
            np.inf,
            0.05,
        )
        gc = st.problem.margins.gripper_clearance
        if gc > 0 and self.locked_tip_offsets:  # margins: the locked legs' grippers
            b.path(
                prefix + "gripper_clearance",
                T_P[2, 3] + min(self.locked_tip_offsets),
                gc,
                np.inf,
                0.05,
            )
        mg = st.problem.singularity_margin
        if mg is not None:
            from ..singularity import clinging_leg_singularity_margin_function

            for k, leg in enumerate(st.chain.legs):
                f = clinging_leg_singularity_margin_function(st.robot, leg)
                b.path(
                    f"{prefix}leg{leg}_singularity_margin",
                    f(q[4 * k : 4 * k + 4]),
                    mg,
                    np.inf,
                    max(mg, 1e-3),
                )

    def constraint_wrench(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        qdd: np.ndarray,
        i: np.ndarray,
        sig: np.ndarray | None = None,
    ) -> np.ndarray:
        """The surface wrench on the cut gripper, ``lambda`` (6, P) (N, N m, {O} axes at its
        gripping point), from ``J_c^T lambda = M qdd + b - tau_joint`` by least squares (the
        minimum-norm wrench where ``J_c`` loses rank).  ``sig`` (8, P): the friction signs of
        the exact law (then with the exact ``|i|``), else the smoothed law."""
        cc = self.setup.chain
        P = q.shape[1]
        key = (P, sig is not None)
        if key not in self._wrench_fn:
            qs, qds, qdds = (ca.SX.sym(k, 8) for k in ("q", "qd", "qdd"))
            i_s = ca.SX.sym("i", self.nd)
            sg = ca.SX.sym("sigma", 8)
            if sig is None:
                tau = self.joint_torques(i_s, qds, qdds)
            else:
                tau = self.joint_torques(i_s, qds, qdds, sg, 1.0, ca.fabs(i_s))
            r = cc.rnea_expr(qs, qds, qdds, None)[0] - tau
            self._wrench_fn[key] = ca.Function(
                "wrench_residual", [qs, qds, qdds, i_s, sg], [r, cc.constraint_jacobian(qs)]
            ).map(P)
        sgv = np.zeros((8, P)) if sig is None else sig
        r, J = (np.array(v, float) for v in self._wrench_fn[key](q, qd, qdd, i, sgv))
        lam = np.zeros((6, P))
        for k in range(P):
            lam[:, k] = np.linalg.lstsq(J[:, 8 * k : 8 * k + 8].T, r[:, k], rcond=None)[0]
        return lam


def gripper_frames(model: PushingModel) -> dict[int, np.ndarray]:
    """``{leg: R_A}`` (3, 3): each clinging gripper's frame in {O} (its foothold frame)."""
    cc = model.setup.chain
    return {cc.root_leg: cc.T_O_G[:3, :3], cc.other_leg: cc.T_O_target[:3, :3]}


def declare_grip_rows(
    model: PushingModel,
    b: OCPBuilder,
    q: Any,
    qd: Any,
    qdd: Any,
    tau_j: Any,
    lam: Any = None,
    base: tuple[Any, Any] | None = None,
) -> None:
    """The grippers' envelope rows (:mod:`kamambare_ocp.grip`) on both clinging grippers.

    Minimal coordinates (``lam`` None): the cut gripper's wrench ``lambda`` (6, {O} axes, at
    A) becomes the algebraic block ``wrench`` and the virtual-work rows give way to the full
    dynamics ``M qdd + b - tau_joint - J_c^T lambda = 0`` (8 rows; their projection on the
    motion, ``G^T (...)``, is the virtual work), regular where ``J_c`` has rank 6; full
    coordinates pass their ``wrench`` block and the tree's base reaction ``base`` (the last
    outputs of :meth:`ClosedChain.rnea_expr`, reused).  The root gripper's wrench follows
    from that base reaction (:meth:`ClosedChain.root_wrench`).  One path block
    ``leg<l>_grip`` (pull, shear, peel, twist) per gripper.
    """
    cc = model.setup.chain
    if lam is None:
        lam = b.algebraic(
            "wrench", [f"lambda_{k}" for k in range(6)], lb=-LAMBDA_MAX, ub=LAMBDA_MAX,
            scale=LAMBDA_SCALE,
        )  # fmt: skip
        tau, f_b, n_b = cc.rnea_expr(q, qd, qdd, lam)
        b.residual("dynamics", tau - tau_j)
        base = (f_b, n_b)
    assert base is not None
    w_root, w_other = cc.root_wrench(*base), lam
    frames = gripper_frames(model)
    for leg, w in ((cc.root_leg, w_root), (cc.other_leg, w_other)):
        rows, lb, ub, sc = envelope_rows(model.grip, gripper_frame_wrench(frames[leg], w))
        b.path(f"leg{leg}_grip", rows, lb, ub, sc)


def grip_wrenches(model: PushingModel, cols: dict[str, np.ndarray]) -> dict[int, np.ndarray]:
    """``{leg: (6, P)}``: each clinging gripper's wrench in its own frame, from the saved
    columns ``leg<l>_wrench_*`` ({O} axes)."""
    frames = gripper_frames(model)
    keys = ("fx", "fy", "fz", "mx", "my", "mz")
    return {
        leg: gripper_frame_wrench(R, np.array([cols[f"leg{leg}_wrench_{a}"] for a in keys]))
        for leg, R in frames.items()
    }


def least_grip_use(model: PushingModel, q: np.ndarray, coulomb: bool) -> dict[str, Any]:
    """The least share of the grip envelope that holds the chain still at ``q`` (8,) within
    the current and voltage limits (:func:`kamambare_ocp.grip.least_use_at_rest`): torques
    ``n k_t min(I_max, V_max / R)`` at the driven joints, none at the passive ones; with
    Coulomb friction also the stiction ``friction_use * c`` at every joint (the gear-mesh loss's
    share is left out: a conservative check)."""
    st = model.setup
    cc, rb, lim = st.chain, st.robot, st.problem.limits
    m = rb.motor
    i_max = min(lim.current_max, lim.voltage_max / m.resistance)
    S = ca.DM(selection_matrix(st.driven)).T
    nf = 8 if coulomb else 0
    tau = ca.SX.sym("tau", model.nd + nf)
    lam = ca.SX.sym("lambda", 6)
    z = ca.DM.zeros(8)
    tau_j = S @ tau[: model.nd] + (tau[model.nd :] if nf else 0)
    res = cc.rnea_expr(ca.DM(q), z, z, lam)[0] - tau_j
    _, w_root, w_other = cc.inverse_dynamics(ca.DM(q), z, z, lam)
    balance = ca.Function("grip_balance", [tau, lam], [res, w_root, w_other])
    stic = st.problem.margins.friction_use * rb.friction.coulomb
    tmax = np.r_[np.full(model.nd, m.gear_ratio * m.torque_constant * i_max), np.full(nf, stic)]
    return least_use_at_rest(model.grip, balance, gripper_frames(model), model.nd + nf, tmax)


def declare_minimal(
    model: PushingModel,
    bounds: dict,
    friction_scale: float | None,
    grip: bool = False,
    coulomb: bool = False,
) -> tuple[DAE, Boundary, Layout]:
    """The minimal-coordinate NLP (module docstring) on a builder; ``grip``: with the
    grippers' envelope rows (:func:`declare_grip_rows`); ``coulomb``: the exact Coulomb law
    (algebraic ``friction_sign`` (8) and ``current_sign`` (6) blocks, both fixed or bounded
    per point by the chain's friction modes, :mod:`kamambare_ocp.ocp.chain_modes`)."""

    b = OCPBuilder()
    b.objective(declare_minimal_into(b, model, bounds, friction_scale, grip=grip, coulomb=coulomb))
    return b.build()


@dataclass(frozen=True)
class _MinimalVariables:
    """The symbols of the minimal-coordinate pushing stage's blocks: coordinates ``xi`` (2),
    their rate ``xid`` and acceleration ``xidd``, the lifted joint motion ``q``, ``qd``,
    ``qdd`` (8), the currents ``i`` and voltages ``V`` (6), the pseudo-inverse split's
    ``alpha`` (2) or None, the exact Coulomb law's friction signs ``sig`` (8) and ``|i|``
    expression ``iabs`` (6) or None, and the friction scale ``fs`` (parameter or 1)."""

    xi: Any
    xid: Any
    xidd: Any
    q: Any
    qd: Any
    qdd: Any
    i: Any
    alpha: Any
    sig: Any
    iabs: Any
    V: Any
    fs: Any


def declare_minimal_into(
    b: OCPBuilder,
    model: PushingModel,
    bounds: dict,
    friction_scale: float | None,
    prefix: str = "",
    duration: Any = None,
    nominal_duration: float = 1.0,
    grip: bool = False,
    coulomb: bool = False,
) -> Any:
    """Declare the minimal-coordinate pushing stage on ``b`` with its boundary conditions;
    returns the Lagrange integrand (W).  ``prefix``, ``duration``, ``nominal_duration``: as
    :func:`kamambare_ocp.stages.swing.declare_swing_into` (a phase of a multi-phase NLP);
    ``grip``: as :func:`declare_minimal`."""
    st = model.setup
    T = (lambda e: e) if duration is None else (lambda e: duration * e)
    ts = 1.0 if duration is None else nominal_duration
    v = _declare_minimal_variables(b, model, bounds, friction_scale, prefix, ts, coulomb)
    _declare_minimal_rows(b, model, v, prefix, T, grip)
    drv, qd = st.drive, v.qd
    sig = None if v.sig is None else model.driven(v.sig)
    obj = objective_integrand(st.problem.objective, drv, v.V, v.i, model.driven(qd), sig, v.iabs)
    return T(obj)


def _declare_minimal_variables(
    b: OCPBuilder,
    model: PushingModel,
    bounds: dict,
    friction_scale: float | None,
    P: str,
    ts: float,
    coulomb: bool,
) -> _MinimalVariables:
    """Declare the blocks of the minimal-coordinate stage (names prefixed by ``P``; rate
    scales of the states times ``ts``, the phase's nominal duration)."""
    st, cp, m = model.setup, model.coupler, model.setup.robot.motor
    assert cp is not None
    lim = st.problem.limits
    rs, acs = QD_SCALE, QDD_SCALE
    qd_max, qdd_max = bounds["joint_rate_max"], bounds["joint_acc_max"]
    jl = np.array(st.robot.joint_limits.as_list() * 2)
    names = [P + n for n in st.joint_names]
    mot = [P + n for n in st.motor_names]
    crank = f"{P}leg{cp.crank_leg}_crank_angle"
    th = (max(jl[1, 0], -jl[2, 1]), min(jl[1, 1], -jl[2, 0]))
    xi = b.state(
        P + "coordinates", [P + "femur_angle", crank], lb=[th[0], -np.inf], ub=[th[1], np.inf],
        rate_scale=rs * ts,
    )  # fmt: skip
    xid = b.state(
        P + "coordinate_rate", [P + "femur_angle_rate", f"{crank}_rate"], lb=-qd_max,
        ub=qd_max, scale=rs, rate_scale=acs * ts,
    )  # fmt: skip
    Vm, I = lim.voltage_max, lim.current_max
    if model.full:
        i = b.state(
            P + "current", [f"{n}_current" for n in mot], lb=-I, ub=I,
            rate_scale=m.resistance * ts, mass=m.inductance,
        )  # fmt: skip
    xidd = b.algebraic(
        P + "coordinate_acc", [P + "femur_angle_acc", f"{crank}_acc"], lb=-qdd_max, ub=qdd_max,
        scale=acs,
    )  # fmt: skip
    jlo, jhi = np.full(8, -np.inf), np.full(8, np.inf)
    jrows = [0, 3, 4, 7]  # theta1 and theta4 of both legs (theta2 = -theta3 bounded through xi)
    jlo[jrows], jhi[jrows] = jl[jrows, 0], jl[jrows, 1]
    q = b.algebraic(P + "angle", names, lb=jlo, ub=jhi)
    qd = b.algebraic(P + "rate", [f"{n}_rate" for n in names], lb=-qd_max, ub=qd_max, scale=rs)
    qdd = b.algebraic(P + "acc", [f"{n}_acc" for n in names], scale=acs)
    if not model.full:
        i = b.algebraic(P + "current", [f"{n}_current" for n in mot], lb=-I, ub=I)
    al = (
        b.algebraic(P + "alpha", [P + "alpha_0", P + "alpha_1"], scale=10.0) if model.pinv else None
    )
    sig = iabs = None
    if coulomb:
        sig = b.algebraic(P + "friction_sign", [f"{n}_friction_sign" for n in names], lb=-1, ub=1)
        cs = b.algebraic(P + "current_sign", [f"{n}_current_sign" for n in mot], lb=-1, ub=1)
        # |i| exact (s i, s = +-1 fixed by the current-sign modes) or, for a seeding round,
        # smoothed (the NLP parameter current_abs_smoothing = 1)
        sm = b.parameter(P + "current_abs_smoothing", 0.0)
        iabs = sm * smooth_abs(i) + (1 - sm) * cs * i
    V = b.control(P + "voltage", [f"{n}_voltage" for n in mot], lb=-Vm, ub=Vm, scale=V_SCALE)
    fs = b.parameter(P + "friction_scale", friction_scale) if friction_scale is not None else 1.0
    return _MinimalVariables(xi, xid, xidd, q, qd, qdd, i, al, sig, iabs, V, fs)


def _declare_minimal_rows(
    b: OCPBuilder, model: PushingModel, v: _MinimalVariables, P: str, T: Any, grip: bool
) -> None:
    """Declare the rows of the minimal-coordinate stage on its variables ``v``: the ODEs
    (right-hand sides scaled by ``T``), the dynamics and the maps of the lifted joint motion,
    the configuration rows and the boundary conditions."""
    st, cp, m = model.setup, model.coupler, model.setup.robot.motor
    assert cp is not None
    cc, drv = st.chain, st.drive
    rs, acs = QD_SCALE, QDD_SCALE
    xi, xid, q, qd, qdd, i, V = v.xi, v.xid, v.q, v.qd, v.qdd, v.i, v.V
    q_m, qd_m, qdd_m = cp.motion(xi, xid, v.xidd)
    G = cp.velocity_map(xi)
    tau_j = model.joint_torques(i, qd, qdd, v.sig, v.fs, v.iabs)
    emf = drv.back_emf(model.driven(qd))
    b.ode(P + "coordinates", T(xid))
    b.ode(P + "coordinate_rate", T(v.xidd))
    if model.full:
        b.ode(P + "current", T(V - m.resistance * i - emf))
    if grip:  # the wrench as variables, the full dynamics (declare_grip_rows)
        declare_grip_rows(model, b, q, qd, qdd, tau_j)
    else:
        b.residual(P + "virtual_work", G.T @ (cc.rnea_expr(q, qd, qdd, None)[0] - tau_j))
    b.residual(P + "angle_map", q - q_m)
    b.residual(P + "rate_map", qd - qd_m, rs)
    b.residual(P + "acc_map", qdd - qdd_m, acs)
    if not model.full:
        b.residual(P + "armature", V - m.resistance * i - emf)
    if model.pinv:
        S = ca.DM(selection_matrix(st.driven))
        b.residual(P + "min_norm_split", model.driven(tau_j) - S @ G @ v.alpha)
    b.path(P + "chart_margin", cp.margin(xi), CHART_MARGIN, np.inf, 0.05)
    model.pose_rows(b, q, P)
    xi0, xi1 = cp.coordinates(st.q_start), cp.coordinates(st.q_target)
    b.fix_initial(P + "coordinates", xi0)
    b.fix_initial(P + "coordinate_rate", 0.0)
    if model.full:
        b.initial(P + "steady_current", V - m.resistance * i)
    b.terminal(P + "coordinates", xi - ca.DM(xi1))
    b.terminal(P + "coordinate_rate", xid / rs)


def declare_full(
    model: PushingModel,
    bounds: dict,
    friction_scale: float | None,
    coulomb: bool,
    grip: bool = False,
) -> tuple[DAE, Boundary, Layout]:
    """The full-coordinate NLP (module docstring) on a builder; ``grip``: with the grippers'
    envelope rows (:func:`declare_grip_rows`)."""
    st, m = model.setup, model.setup.robot.motor
    cc, drv = st.chain, st.drive
    b = OCPBuilder()
    q, qd, qdd, lam, gam, i, w, sig, V, fs = _declare_full_variables(
        b, model, bounds, friction_scale, coulomb
    )
    J = cc.constraint_jacobian(q)
    tau_j = model.joint_torques(i, qd, qdd, sig, fs)
    emf = drv.back_emf(model.driven(qd))
    b.ode("angle", qd + J.T @ gam)
    b.ode("rate", qdd)
    if model.full:
        b.ode("current", V - m.resistance * i - emf)
    tau_r, f_b, n_b = cc.rnea_expr(q, qd, qdd, lam)
    b.residual("dynamics", tau_r - tau_j)
    if grip:
        declare_grip_rows(model, b, q, qd, qdd, tau_j, lam, (f_b, n_b))
    if not model.full:
        b.residual("armature", V - m.resistance * i - emf)
    if model.pinv:
        b.residual("feasible_velocity", J @ w)
        b.residual("min_norm_split", model.driven(tau_j) - ca.DM(selection_matrix(st.driven)) @ w)
    b.path("closure", cc.closure(q), 0.0, 0.0, 1e-3)
    b.path("closure_rate", J @ qd, 0.0, 0.0, 1e-3)
    model.pose_rows(b, q)
    sg = None if sig is None else model.driven(sig)
    b.objective(objective_integrand(st.problem.objective, drv, V, i, model.driven(qd), sg))
    N0, Nf = cc.tangent_basis(st.q_start), cc.tangent_basis(st.q_target)
    b.initial("angle", ca.DM(N0.T) @ (q - ca.DM(st.q_start)))
    b.initial("rate", ca.DM(N0.T) @ qd / QD_SCALE)
    b.initial("closure_acc", (J @ qdd + cc.jdot_qd(q, qd)) / QDD_SCALE)
    b.initial("velocity_correction", gam / 1e-3)
    if model.full:
        b.initial("steady_current", V - m.resistance * i - emf)
    b.terminal("angle", ca.DM(Nf.T) @ (q - ca.DM(st.q_target)))
    b.terminal("rate", ca.DM(Nf.T) @ qd / QD_SCALE)
    return b.build()


def _declare_full_variables(
    b: OCPBuilder, model: PushingModel, bounds: dict, friction_scale: float | None, coulomb: bool
) -> tuple[Any, ...]:
    """Declare the blocks of the full-coordinate stage; returns their symbols ``q``, ``qd``,
    ``qdd`` (8), the weld wrench ``lambda`` (6), the velocity correction ``gamma`` (6), the
    currents (6), the pseudo-inverse split's ``w`` (8) or None, the friction signs (8) or
    None, the voltages (6) and the friction scale (parameter or 1)."""
    st, m = model.setup, model.setup.robot.motor
    lim = st.problem.limits
    qd_max, qdd_max = bounds["joint_rate_max"], bounds["joint_acc_max"]
    jl = np.array(st.robot.joint_limits.as_list() * 2)
    names, mot = st.joint_names, st.motor_names
    I, Vm = lim.current_max, lim.voltage_max
    q = b.state("angle", names, lb=jl[:, 0], ub=jl[:, 1], rate_scale=QD_SCALE)
    qd = b.state(
        "rate", [f"{n}_rate" for n in names], lb=-qd_max, ub=qd_max, scale=QD_SCALE,
        rate_scale=QDD_SCALE,
    )  # fmt: skip
    if model.full:
        i = b.state(
            "current", [f"{n}_current" for n in mot], lb=-I, ub=I, rate_scale=m.resistance,
            mass=m.inductance,
        )  # fmt: skip
    qdd = b.algebraic("acc", [f"{n}_acc" for n in names], lb=-qdd_max, ub=qdd_max, scale=QDD_SCALE)
    lam = b.algebraic(
        "wrench",
        [f"lambda_{k}" for k in range(6)],
        lb=-LAMBDA_MAX,
        ub=LAMBDA_MAX,
        scale=LAMBDA_SCALE,
    )
    gam = b.algebraic("velocity_correction", [f"gamma_{k}" for k in range(6)], scale=1e-3)
    if not model.full:
        i = b.algebraic("current", [f"{n}_current" for n in mot], lb=-I, ub=I)
    w = b.algebraic("w", [f"w_{k}" for k in range(8)], scale=10.0) if model.pinv else None
    sig = (
        b.algebraic("friction_sign", [f"{n}_friction_sign" for n in names], lb=-1, ub=1)
        if coulomb
        else None
    )
    V = b.control("voltage", [f"{n}_voltage" for n in mot], lb=-Vm, ub=Vm, scale=V_SCALE)
    fs = b.parameter("friction_scale", friction_scale) if friction_scale is not None else 1.0
    return q, qd, qdd, lam, gam, i, w, sig, V, fs


__all__ = [
    "CHART_MARGIN",
    "PushingModel",
    "QDD_SCALE",
    "QD_MAX",
    "QD_SCALE",
    "declare_full",
    "declare_grip_rows",
    "declare_minimal",
    "grip_wrenches",
    "gripper_frames",
    "least_grip_use",
    "declare_minimal_into",
    "selection_matrix",
]

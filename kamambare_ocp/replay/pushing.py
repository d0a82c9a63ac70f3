"""Forward simulation of the pushing stage: the open-loop response to the saved voltages.

:func:`simulate_pushing` re-simulates the saved motor voltages of a pushing-stage result with
CVODES, independently of the collocation, and compares the motion with the saved one.  The
model is the one of the OCP (the closed chain of :mod:`kamambare_ocp.closed_chain`, the reflected
rotor inertia as armature, the motor, gear-loss and joint-friction torques of
:mod:`kamambare_ocp.motor`, passive hips with friction only), in full coordinates
``x = [q, qd, i]`` (``[q, qd]`` with the quasi-static electrical model), as an index-1 KKT ODE
with Baumgarte stabilisation.  No feedback: the voltages are the saved ones.

The constraints: a regular description of the loop closure
------------------------------------------------------------
The 6-D weld ``Phi(q) = 0`` of the cut gripper (:attr:`ClosedChain.closure`) is singular where
the two clinging legs are parallel in the surface plane (the hip angles theta1 of the diagonal
pair equal, e.g. 1.473 rad at t = 30 s of the paper case).  There all four pitch axes (theta2,
theta3 of both legs) are parallel, the tip can no longer roll about the leg direction, and
``J_c`` loses rank: two sheets of ``Phi = 0`` cross there, the platform-parallel motion and a
branch on which the platform tilts about the common pitch axis.  The KKT matrix is singular on
that curve, the index-1 dynamics have accelerations ~ 1/sigma_min(J_c) and an unstable
eigenvalue ~ 1/sigma_min, and CVODES takes ever smaller steps (docs/decisions.md).  A motion
that crosses the curve with the legs turning relative to each other has no velocity along the
tilted branch, so the physical motion stays on the platform-parallel sheet and is smooth; only
the description is singular.

``closure="regular"`` (default) describes that sheet by six constraints that stay independent
on it (:func:`regular_closure`): the tip position (3) and yaw (1) of the weld, and for each
clinging leg the tilt of its tibia axis (theta4) from its hip axis (theta1) about its pitch axis
(theta2), ``(z_4 x z_1) . z_2`` (= sin(theta2 + theta3) for the DH table of Kamambare I).  Both
tilts zero and the tip position and yaw on target is the weld with the platform parallel to the
surface.  Off the singular curve the two descriptions give the same accelerations; the weld
residuals (position, orientation, ``J_c qd``) are still evaluated along the simulation as the
independent full-coordinate check.  ``closure="weld"`` keeps the 6-D weld (the old model).

What the verification reports
-----------------------------
* the drift over the whole horizon (joints, platform centre, final errors);
* the one-step defects: each segment (a collocation interval, or the stretch between two points
  with linear voltages) re-simulated from the saved state at its start and compared with the
  saved states in it -- the local error of the saved motion, meaningful whatever the stability;
* the stability of the open-loop chain along the saved path: the eigenvalues of the linearised
  dynamics restricted to the constraint manifold (frozen in time; the largest real part is the
  local growth rate, 1/s) and the amplification of the linearised flow from each point to the
  end (largest singular value of the state-transition matrix on that manifold).  With passive
  hips the chain is open-loop unstable over parts of the workspace, and the drift over the whole
  stage is the one-step defects amplified by that.

Voltages (``voltages=``): ``"collocation"`` uses on each interval the polynomial through the
points where the scheme evaluates the dynamics (Radau: its collocation points, degree d - 1, as
:func:`kamambare_ocp.transcription.collocation_errors`); ``"linear"`` interpolates linearly
between points; ``"auto"`` takes ``"collocation"`` when the saved time column is the grid of the
problem's transcription, ``"linear"`` otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..closed_chain import ClosedChain
from ..compiled import choose_flags, compile_enabled, compile_functions
from ..motor import JointDrive
from ..ocp.registry import register_replay
from ..robot import Robot
from ..spatial import position, rotation, rotation_log
from ..spec import Problem
from ..stages.pushing import friction_law
from ..stages.pushing_setup import PushingSetup, setup_pushing
from ..transcription import grid_from_times
from .swing import SIM_SIGN_WIDTH

BAUMGARTE = 5.0  # 1/s, simulation only
CLOSURES = ("regular", "weld")
VOLTAGE_INTERPOLATIONS = ("auto", "collocation", "linear")
#: Largest residual of the regular constraints on a saved path that they may describe (rad, m).
SHEET_TOL = 1e-6
CVODES_OPTIONS = {"abstol": 1e-9, "reltol": 1e-9, "max_num_steps": 20000}


# ------------------------------------------------------------------------------ the model
def regular_closure(cc: ClosedChain) -> ca.Function:
    """``q -> g (6)``: the closed chain with the platform parallel to the surface, by constraints
    that stay independent where the clinging legs are parallel (module docstring).

    ``g = [p_A(q) - A_a (3), yaw residual of the cut gripper, tilt of the root leg, tilt of the
    other leg]``; a leg's tilt is ``(z_4 x z_1) . z_2`` of its joint axes (tibia roll, hip, first
    pitch joint).
    """
    q = ca.SX.sym("q", 8)
    fr = cc._frames(q)  # tree order: root 4, 3, 2, 1; other 1, 2, 3, 4; tip
    T = fr[-1]
    Rt = ca.DM(cc.T_O_target[:3, :3])

    def z(F: ca.SX) -> ca.SX:
        return F[:3, 2]

    tilt_root = ca.dot(ca.cross(z(fr[0]), z(fr[3])), z(fr[2]))
    tilt_other = ca.dot(ca.cross(z(fr[7]), z(fr[4])), z(fr[5]))
    g = ca.vertcat(
        position(T) - ca.DM(cc.T_O_target[:3, 3]),
        rotation_log(rotation(T) @ Rt.T)[2],
        tilt_root,
        tilt_other,
    )
    return ca.Function("regular_closure", [q], [g], ["q"], ["g"])


def constraint_functions(cc: ClosedChain, closure: str = "regular") -> tuple[ca.Function, ...]:
    """``(g, G)``: ``q -> g (6)`` and ``q -> dg/dq (6, 8)`` of the chosen closure."""
    if closure not in CLOSURES:
        raise ValueError(f"closure must be one of {CLOSURES}, got {closure!r}")
    q = ca.SX.sym("q", 8)
    if closure == "weld":
        return cc.closure, cc.constraint_jacobian
    gf = regular_closure(cc)
    G = ca.Function("G", [q], [ca.jacobian(gf(q), q)], ["q"], ["G"])
    return gf, G


def simulation_chain(st: PushingSetup) -> ClosedChain:
    """The closed chain of the setup with the reflected rotor inertia as armature."""
    return ClosedChain(
        st.robot, st.footholds, st.locked, st.foothold_yaw, armature=st.drive.reflected_inertia()
    )


def chain_joint_torques(
    st: PushingSetup,
    i: ca.SX,
    qd: ca.SX,
    drive: JointDrive | None = None,
    extra: ca.SX | None = None,
) -> ca.SX:
    """``(8,)`` torques on the links (N m) from the motors of the driven joints
    (:meth:`JointDrive.drive_torque`, plus ``extra[r]`` on driven joint r when given) and the
    friction of the passive ones; the rotors' inertia is the chain's armature.  ``drive``:
    default the setup's."""
    drv = st.drive if drive is None else drive
    tau = []
    for k in range(8):
        if k in st.passive:
            tau.append(-drv.friction_torque(qd[k]))
        else:
            r = int(np.where(st.driven == k)[0][0])
            t = drv.drive_torque(i[r], qd[k])
            tau.append(t if extra is None else t + extra[r])
    return ca.vertcat(*tau)


def closed_chain_kkt(
    st: PushingSetup,
    full: bool,
    alpha: float = BAUMGARTE,
    closure: str = "regular",
    cc: ClosedChain | None = None,
) -> ca.Function:
    """``(x, V) -> (K, r, di)`` (SX): the KKT matrix ``K = [M G^T; G 0]`` (14, 14), its
    right-hand side ``r = [tau - b; -Gdot qd - 2 alpha G qd - alpha^2 g]`` (14,) and the current
    rates ``di`` (nd,; (0,) with the quasi-static electrical model) of :func:`closed_chain_ode`."""
    cc = cc or simulation_chain(st)
    drv = st.drive
    nd = len(st.driven)
    gf, Gf = constraint_functions(cc, closure)
    x, V = ca.SX.sym("x", 16 + (nd if full else 0)), ca.SX.sym("V", nd)
    q, qd = x[:8], x[8:16]
    qd_d = ca.vertcat(*[qd[int(k)] for k in st.driven])
    i = x[16:] if full else drv.quasi_static_current(V, qd_d)
    tau = chain_joint_torques(st, i, qd)
    G = Gf(q)
    Gqd = G @ qd
    rhs_c = -ca.jacobian(Gqd, q) @ qd
    if alpha:
        rhs_c = rhs_c - 2 * alpha * Gqd - alpha**2 * gf(q)
    K = ca.blockcat([[cc.mass_matrix(q), G.T], [G, ca.SX.zeros(6, 6)]])
    r = ca.vertcat(tau - cc.bias(q, qd), rhs_c)
    di = drv.current_rate(V, i, qd_d) if full else ca.SX(0, 1)
    return ca.Function("closed_chain_kkt", [x, V], [K, r, di], ["x", "V"], ["K", "r", "di"])


def closed_chain_ode(
    st: PushingSetup,
    full: bool,
    alpha: float = BAUMGARTE,
    closure: str = "regular",
    cc: ClosedChain | None = None,
    compile: bool | None = None,  # noqa: A002 - the problem files' word (solver.compile)
) -> ca.Function:
    """``(x, V) -> xdot`` of the closed chain driven by the motor voltages.

    Independent of the collocation: the KKT forward dynamics ``[M G^T; G 0] [qdd; -mu] =
    [tau - b; -Gdot qd - 2 alpha G qd - alpha^2 g]`` with the reflected rotor inertia as
    armature, ``g`` the constraints of ``closure`` (module docstring) and Baumgarte
    stabilisation ``alpha`` (1/s).  ``x = [q, qd, i]`` (full) or ``[q, qd]`` (quasi-static).

    With ``compile`` (None: :func:`kamambare_ocp.compiled.compile_enabled`) the matrix and the
    right-hand side (:func:`closed_chain_kkt`) are compiled with their Jacobian and cached on
    disk, and the system is solved numerically (:func:`numeric_ode`, an MX function); without,
    it is solved symbolically (an SX function, the CasADi virtual machine).  Both are the same
    equations (tests/test_pushing_simulation.py compares them and their Jacobians).
    """
    kkt = closed_chain_kkt(st, full, alpha, closure, cc)
    if compile_enabled(compile):
        jac = kkt.jacobian()  # in the same library: casadi.external finds jac_<name> there
        lib = compile_functions([kkt, jac], "replay", flags=choose_flags(jac))[0]
        if lib is not kkt:  # else no compiler: the symbolic solve below
            return numeric_ode(lib)
    x, V = ca.SX.sym("x", kkt.size1_in(0)), ca.SX.sym("V", kkt.size1_in(1))
    K, r, di = kkt(x, V)
    qdd = ca.solve(K, r)[:8]
    return ca.Function(
        "closed_chain_ode", [x, V], [ca.vertcat(x[8:16], qdd, di)], ["x", "V"], ["xdot"]
    )


def numeric_ode(kkt: ca.Function) -> ca.Function:
    """``(x, V) -> xdot`` (MX) from :func:`closed_chain_kkt`'s ``(K, r, di)``: the KKT system
    solved numerically (CasADi's sparse QR), so the Jacobian CVODES needs is that of ``K`` and
    ``r`` (one call of ``kkt``'s Jacobian and one factorisation), not of a symbolic solve."""
    x, V = ca.MX.sym("x", kkt.size1_in(0)), ca.MX.sym("V", kkt.size1_in(1))
    K, r, di = kkt(x, V)
    qdd = ca.solve(K, r, "qr")[:8]
    return ca.Function(
        "closed_chain_ode", [x, V], [ca.vertcat(x[8:16], qdd, di)], ["x", "V"], ["xdot"]
    )


def project_state(
    gf: ca.Function, Gf: ca.Function, x: np.ndarray, tol: float = 1e-13, max_iter: int = 30
) -> np.ndarray:
    """``x`` with ``q`` moved onto ``g(q) = 0`` (Gauss-Newton, minimum-norm steps) and ``qd``
    onto ``G qd = 0`` (minimum-norm correction); the currents are kept."""
    x = np.array(x, float)
    q = x[:8]
    for _ in range(max_iter):
        r = np.array(gf(q), float).ravel()
        if np.abs(r).max() < tol:
            break
        q = q + np.linalg.lstsq(np.array(Gf(q), float), -r, rcond=None)[0]
    G = np.array(Gf(q), float)
    x[:8] = q
    x[8:16] = x[8:16] - np.linalg.lstsq(G, G @ x[8:16], rcond=None)[0]
    return x


# ------------------------------------------------------------------------------ voltages
@dataclass(frozen=True)
class Segments:
    """The saved voltages as polynomials in the normalised time ``s`` of each segment.

    Segment ``k`` starts at point ``start[k]``, lasts ``duration[k]`` s and ends at point
    ``points[k, -1]``; ``points[k]`` (m,) are the points inside it at the fractions
    ``fractions`` (m,) of the segment; ``V(s) = coeffs[k] @ [1, s, s^2, ...]`` (nd, degree + 1).
    """

    kind: str
    start: np.ndarray
    points: np.ndarray
    fractions: np.ndarray
    duration: np.ndarray
    coeffs: np.ndarray


def voltage_segments(problem: Problem, t: np.ndarray, V: np.ndarray, kind: str) -> Segments:
    """Cut the saved voltages ``V`` (nd, P) on the time column ``t`` into :class:`Segments`."""
    if kind not in VOLTAGE_INTERPOLATIONS:
        raise ValueError(f"voltages must be one of {VOLTAGE_INTERPOLATIONS}, got {kind!r}")
    grid = None
    if kind != "linear":
        tr = problem.transcription
        try:  # the saved grid (it may be nonuniform)
            grid = grid_from_times(tr.method, tr.degree, t)
        except ValueError:
            if kind == "collocation":
                raise ValueError("the saved time column is not a collocation grid") from None
    if grid is None:
        n = len(t) - 1
        idx = np.arange(n)
        coeffs = np.stack([V[:, :-1], V[:, 1:] - V[:, :-1]], axis=2).transpose(1, 0, 2)
        return Segments("linear", idx, (idx + 1)[:, None], np.ones(1), np.diff(t), coeffs)
    m = grid.per_interval
    tau = grid.tau
    # the points where the scheme evaluates the dynamics (Radau: not the interval's start)
    ev = np.arange(1, m + 1) if grid.method == "radau" else np.arange(m + 1)
    Vinv = np.linalg.inv(np.vander(tau[ev], increasing=True))
    N = grid.intervals
    start = np.arange(N) * m
    pts = start[:, None] + np.arange(1, m + 1)[None]
    coeffs = np.stack([V[:, start[k] + ev] @ Vinv.T for k in range(N)])
    return Segments("collocation", start, pts, tau[1:], grid.lengths, coeffs)


def _segment_integrator(f: ca.Function, nx: int, nd: int, seg: Segments) -> ca.Function:
    deg = seg.coeffs.shape[2] - 1
    sym = ca.SX.sym if f.is_a("SXFunction") else ca.MX.sym
    x = sym("x", nx)
    p = sym("p", nd * (deg + 1) + 1)
    s = sym("s")
    C = ca.reshape(p[: nd * (deg + 1)], nd, deg + 1)
    Vs = C @ ca.vertcat(*[s**j for j in range(deg + 1)])
    ode = {"x": x, "p": p, "t": s, "ode": p[-1] * f(x, Vs)}
    return ca.integrator(
        "sim_pushing", "cvodes", ode, 0.0, [float(v) for v in seg.fractions], CVODES_OPTIONS
    )


def _segment_parameters(seg: Segments, k: int) -> np.ndarray:
    return np.r_[seg.coeffs[k].ravel(order="F"), seg.duration[k]]


# ------------------------------------------------------------------------------ stability
def linearised_growth(
    f: ca.Function,
    Gf: ca.Function,
    t: np.ndarray,
    X: np.ndarray,
    V: np.ndarray,
) -> dict[str, np.ndarray]:
    """Stability of the open-loop chain along the saved states ``X`` (nx, P).

    At each point the linearisation ``A = df/dx`` is restricted to the tangent space of the
    constraint manifold ``{g = 0, G qd = 0}`` (an invariant subspace of the Baumgarte-stabilised
    dynamics, so the stabilisation's own eigenvalues -alpha drop out).  Returns ``growth_rate``
    (P,), the largest real part of its eigenvalues (1/s), ``eigenvalues`` (P, n), and
    ``amplification`` (P,), the largest singular value of the state-transition matrix of the
    linearised flow from each point to the end (products of ``expm`` of the mean of ``A`` over
    each stretch), restricted at the start to the tangent space.
    """
    from scipy.linalg import expm, null_space  # here: 0.25 s of import the solves never need

    nx = X.shape[0]
    x = ca.SX.sym("x", nx)
    q, qd = x[:8], x[8:16]
    G = Gf(q)
    C = ca.vertcat(
        ca.horzcat(G, ca.SX.zeros(6, nx - 8)),
        ca.horzcat(ca.jacobian(G @ qd, q), G, ca.SX.zeros(6, nx - 16)),
    )
    sym = ca.SX.sym if f.is_a("SXFunction") else ca.MX.sym
    xs, u = sym("x", nx), sym("V", V.shape[0])
    lin = ca.Function("lin", [xs, u], [ca.jacobian(f(xs, u), xs), ca.Function("C", [x], [C])(xs)])
    P = X.shape[1]
    A = []
    bases = []
    eig = []
    for k in range(P):
        Ak, Ck = (np.array(v, float) for v in lin(X[:, k], V[:, k]))
        B = null_space(Ck)
        e = np.linalg.eigvals(B.T @ Ak @ B)
        eig.append(e[np.argsort(-e.real)])
        A.append(Ak)
        bases.append(B)
    eig = np.array(eig)
    amp = np.zeros(P)
    Psi = np.eye(nx)
    amp[-1] = 1.0
    for k in range(P - 2, -1, -1):
        Psi = Psi @ expm(0.5 * (A[k] + A[k + 1]) * (t[k + 1] - t[k]))
        amp[k] = np.linalg.svd(Psi @ bases[k], compute_uv=False)[0]
    return {"growth_rate": eig[:, 0].real, "eigenvalues": eig, "amplification": amp}


# ------------------------------------------------------------------------------ simulation
def simulate_pushing(
    problem: Problem,
    robot: Robot,
    columns: dict[str, np.ndarray],
    until: float | None = None,
    *,
    voltages: str = "auto",
    closure: str = "regular",
    alpha: float = BAUMGARTE,
    defects: bool = True,
    stability: bool = True,
) -> dict[str, Any]:
    """Re-simulate the saved voltages with CVODES and compare with the saved motion.

    Uses only the columns ``time``, ``<joint>``, ``<joint>_rate``, ``<motor>_current``,
    ``<motor>_voltage`` and ``platform_x/y/z``.  ``until`` (s) stops the simulation over the
    horizon early (the one-step defects and the stability analysis still cover every point).
    ``voltages``, ``closure``: module docstring; ``defects``, ``stability``: compute the one-step
    defects and the linearised stability (otherwise their keys are ``None``).  A solution of the
    exact Coulomb law (:func:`kamambare_ocp.stages.pushing.friction_law`) is simulated with the
    sign smoothed over :data:`~kamambare_ocp.replay.swing.SIM_SIGN_WIDTH` instead of the robot
    file's width: Coulomb's law with stiction, as the OCP's (with the file's 1e-3 rad/s the
    chain held by stiction creeps, 0.3 mm of the paper case's 1.17 mm landing error on the
    uniform mesh); the linearised stability keeps the file's width (a stuck joint would be a
    stiff damper whose ``expm`` overflows).

    Returns (arrays: ``time``, ``q_sim`` (8, n), ``defect_time``, ``defect_joint``,
    ``defect_platform``, ``growth_rate``, ``amplification``):

    * over the horizon (from the saved initial state): ``max_joint_drift`` (rad),
      ``max_platform_drift`` (m), ``final_joint_error``, ``final_platform_error``, and the
      independent check on the 6-D weld ``max_closure_residual`` (m, position),
      ``max_closure_orientation_residual`` (the weld's orientation rows) and
      ``max_closure_rate_residual`` (``|J_c qd|``); ``landing_error`` (m, the simulated platform
      centre at the end from the problem's target, ``None`` if the simulation stopped early);
      ``min_point_height`` (m, the lowest of the chain's points -- gripper joints, knees, joints
      2, hips, platform centre -- above the surface, negative: inside it) and its time;
      ``simulated_until`` (s) and ``failed_at``
      (s, the start of the segment on which CVODES failed, else ``None``);
    * one-step defects: ``max_defect_joint`` (rad), ``max_defect_platform`` (m),
      ``max_defect_rate`` (rad/s), ``max_defect_time`` (s, start of the worst segment),
      ``defect_failures`` (segments on which CVODES failed);
    * stability: ``max_growth_rate`` (1/s) and its time, ``unstable_duration`` (s, time with a
      positive growth rate), ``max_amplification`` and ``max_amplification_from`` (s);
    * ``weld_jacobian_min_sv`` (and its time): the smallest singular value of ``J_c`` along the
      saved path (near 0 where the legs are parallel), ``constraint_jacobian_min_sv`` of the
      constraints used; ``closure``, ``voltages``, ``baumgarte``.
    """
    robot_file = robot  # the linearised stability keeps the file's width (below)
    if friction_law(problem, robot) == "coulomb":  # stiction, as the OCP's exact law
        fr = robot.friction.model_copy(update={"sign_width": SIM_SIGN_WIDTH})
        robot = robot.model_copy(update={"friction": fr})
    st = setup_pushing(problem, robot)
    full = problem.electrical_model == "full"
    cc = simulation_chain(st)
    saved = _saved_motion(st, columns, full)
    closure, gf, Gf = _closure_for(cc, closure, saved.q)
    f = closed_chain_ode(st, full, alpha, closure, cc)
    seg = voltage_segments(problem, saved.t, saved.V, voltages)
    F = _segment_integrator(f, saved.X.shape[0], len(st.motor_names), seg)
    got, X, failed_at = _run_horizon(F, seg, project_state(gf, Gf, saved.X[:, 0]), saved.t, until)
    out = _horizon_report(st, cc, saved, got, X, failed_at)
    out.update({"closure": closure, "voltages": seg.kind, "baumgarte": float(alpha)})
    out.update(dict.fromkeys(("defect_time", "defect_joint", "defect_platform"), None))
    if defects:
        out.update(_one_step_defects(cc, F, seg, gf, Gf, saved))
    out.update(dict.fromkeys(("growth_rate", "amplification"), None))
    if stability:
        # a stuck joint linearised with stiction is a 1e5 N m s/rad damper: expm of it over a
        # stretch overflows; the chain's open-loop stability is that of the file's smooth law
        f_lin = f
        if robot_file is not robot:
            f_lin = closed_chain_ode(setup_pushing(problem, robot_file), full, alpha, closure)
        out.update(_stability(f_lin, gf, Gf, saved))
    out.update(_conditioning(cc, Gf, saved))
    return out


@dataclass(frozen=True)
class _SavedMotion:
    """The saved columns a replay reads: times ``t`` (P,), s; voltages ``V`` (nd, P), V;
    joint angles ``q`` and rates ``qd`` (8, P); the state ``X`` (nx, P) (``[q; qd]``, and the
    currents with the full electrical model); the platform centre ``platform`` (3, P), m."""

    t: np.ndarray
    V: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    X: np.ndarray
    platform: np.ndarray

    @property
    def points(self) -> int:
        return len(self.t)


def _saved_motion(st: PushingSetup, columns: dict[str, np.ndarray], full: bool) -> _SavedMotion:
    """The saved motion of the columns (:class:`_SavedMotion`)."""
    names, mot = st.joint_names, st.motor_names
    t = np.asarray(columns["time"], float)
    V = np.array([columns[f"{k}_voltage"] for k in mot], float)
    q_saved = np.array([columns[k] for k in names], float)
    qd_saved = np.array([columns[f"{k}_rate"] for k in names], float)
    X_saved = np.vstack([q_saved, qd_saved])
    if full:
        X_saved = np.vstack([X_saved, [columns[f"{k}_current"] for k in mot]])
    P_saved = np.array([columns[f"platform_{a}"] for a in "xyz"], float)
    return _SavedMotion(t, V, q_saved, qd_saved, X_saved, P_saved)


def _closure_for(
    cc: ClosedChain, closure: str, q_saved: np.ndarray
) -> tuple[str, ca.Function, ca.Function]:
    """The closure description to simulate with and its functions
    (:func:`constraint_functions`): the regular constraints describe the saved path only if
    its platform stays parallel (residual within :data:`SHEET_TOL`), else the weld."""
    gf, Gf = constraint_functions(cc, closure)
    if closure == "regular":
        P = q_saved.shape[1]
        res = max(np.abs(np.array(gf(q_saved[:, k]), float)).max() for k in range(P))
        if res > SHEET_TOL:
            closure = "weld"
            gf, Gf = constraint_functions(cc, closure)
    return closure, gf, Gf


def _run_horizon(
    F: ca.Function, seg: Segments, x: np.ndarray, t: np.ndarray, until: float | None
) -> tuple[np.ndarray, np.ndarray, float | None]:
    """Integrate segment after segment from the state ``x``: the points reached (indices),
    the simulated states there (nx, n) and the time CVODES failed at (None)."""
    got = [0]
    xs = [x]
    failed_at = None
    for k in range(len(seg.start)):
        if until is not None and t[seg.start[k]] >= until - 1e-12:
            break
        try:
            r = np.array(F(x0=xs[-1], p=_segment_parameters(seg, k))["xf"], float)
        except RuntimeError:
            failed_at = float(t[seg.start[k]])
            break
        got.extend(int(j) for j in seg.points[k])
        xs.extend(r[:, j] for j in range(r.shape[1]))
    return np.array(got), np.array(xs).T, failed_at


def _platform(cc: ClosedChain, q: np.ndarray) -> np.ndarray:
    """The platform centre (3,), m, at the joint angles ``q`` (8,)."""
    return np.array(cc.kinematics(q)[0], float)[:3, 3]


def _horizon_report(
    st: PushingSetup,
    cc: ClosedChain,
    saved: _SavedMotion,
    got_a: np.ndarray,
    X: np.ndarray,
    failed_at: float | None,
) -> dict[str, Any]:
    """The drift over the horizon of the simulated states ``X`` at the saved points ``got_a``
    from the saved motion, the weld residuals, the landing error and the lowest chain point."""
    t = saved.t
    q_sim = X[:8]
    P_sim = np.array([_platform(cc, q_sim[:, j]) for j in range(len(got_a))]).T
    dj = np.abs(q_sim - saved.q[:, got_a]).max(axis=0)
    dp = np.linalg.norm(P_sim - saved.platform[:, got_a], axis=0)
    weld = np.array([np.array(cc.closure(q_sim[:, j]), float).ravel() for j in range(len(got_a))])
    wrate = np.array(
        [
            np.abs(np.array(cc.constraint_jacobian(q_sim[:, j]), float) @ X[8:16, j]).max()
            for j in range(len(got_a))
        ]
    )
    pts = np.array([np.array(cc.points(q_sim[:, j]), float) for j in range(len(got_a))])
    heights = pts[:, 2, :].min(axis=1)  # lowest chain point above the surface at each time
    target = np.asarray(st.spec.target, float)
    return {
        "time": t[got_a],
        "q_sim": q_sim,
        "max_joint_drift": float(dj.max()),
        "max_platform_drift": float(dp.max()),
        "max_closure_residual": float(np.linalg.norm(weld[:, :3], axis=1).max()),
        "final_joint_error": float(dj[-1]),
        "final_platform_error": float(dp[-1]),
        # the simulated platform at the end against the problem's target P(1), m
        "landing_error": float(np.linalg.norm(P_sim[:, -1] - target))
        if failed_at is None
        else None,
        "min_point_height": float(heights.min()),
        "min_point_height_time": float(t[got_a[int(np.argmin(heights))]]),
        "simulated_until": float(t[got_a[-1]]),
        "failed_at": failed_at,
        "max_closure_orientation_residual": float(np.abs(weld[:, 3:]).max()),
        "max_closure_rate_residual": float(wrate.max()),
    }


def _one_step_defects(
    cc: ClosedChain,
    F: ca.Function,
    seg: Segments,
    gf: ca.Function,
    Gf: ca.Function,
    saved: _SavedMotion,
) -> dict[str, Any]:
    """Every segment re-simulated from its saved (projected) start state against the saved
    states in it: the one-step defects (module docstring)."""
    t = saved.t
    n = len(seg.start)
    d_q, d_p, d_qd = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan)
    for k in range(n):
        x0 = project_state(gf, Gf, saved.X[:, seg.start[k]])
        try:
            r = np.array(F(x0=x0, p=_segment_parameters(seg, k))["xf"], float)
        except RuntimeError:
            continue
        pts = seg.points[k]
        d_q[k] = np.abs(r[:8] - saved.q[:, pts]).max()
        d_qd[k] = np.abs(r[8:16] - saved.qd[:, pts]).max()
        d_p[k] = max(
            np.linalg.norm(_platform(cc, r[:8, j]) - saved.platform[:, pts[j]])
            for j in range(len(pts))
        )
    ok = ~np.isnan(d_q)
    worst = int(np.nanargmax(d_q)) if ok.any() else None
    return {
        "defect_time": t[seg.start],
        "defect_joint": d_q,
        "defect_platform": d_p,
        "max_defect_joint": float(np.nanmax(d_q)) if ok.any() else None,
        "max_defect_platform": float(np.nanmax(d_p)) if ok.any() else None,
        "max_defect_rate": float(np.nanmax(d_qd)) if ok.any() else None,
        "max_defect_time": float(t[seg.start[worst]]) if worst is not None else None,
        "defect_failures": int((~ok).sum()),
    }


def _stability(f: ca.Function, gf: ca.Function, Gf: ca.Function, saved: _SavedMotion) -> dict:
    """The stability of the open-loop chain ``f`` along the saved path
    (:func:`linearised_growth` at the projected saved states)."""
    t = saved.t
    Xc = np.array([project_state(gf, Gf, saved.X[:, k]) for k in range(saved.points)]).T
    lg = linearised_growth(f, Gf, t, Xc, saved.V)
    gr, amp = lg["growth_rate"], lg["amplification"]
    pos = gr > 0
    dt = np.diff(t)
    ka, kg = int(np.argmax(amp)), int(np.argmax(gr))
    return {
        "growth_rate": gr,
        "amplification": amp,
        "max_growth_rate": float(gr[kg]),
        "max_growth_rate_time": float(t[kg]),
        "unstable_duration": float(dt[pos[:-1] & pos[1:]].sum()),
        "max_amplification": float(amp[ka]),
        "max_amplification_from": float(t[ka]),
    }


def _conditioning(cc: ClosedChain, Gf: ca.Function, saved: _SavedMotion) -> dict[str, float]:
    """The conditioning of the two constraint descriptions along the saved path: the smallest
    singular values of the weld's Jacobian (and where) and of the constraints used."""
    q = saved.q
    sv_w = np.array(
        [
            np.linalg.svd(np.array(cc.constraint_jacobian(q[:, k])), compute_uv=False)[-1]
            for k in range(saved.points)
        ]
    )
    sv_g = np.array(
        [np.linalg.svd(np.array(Gf(q[:, k])), compute_uv=False)[-1] for k in range(saved.points)]
    )
    return {
        "weld_jacobian_min_sv": float(sv_w.min()),
        "weld_jacobian_min_sv_time": float(saved.t[int(np.argmin(sv_w))]),
        "constraint_jacobian_min_sv": float(sv_g.min()),
    }


register_replay("pushing_stage")(simulate_pushing)

__all__ = [
    "BAUMGARTE",
    "CLOSURES",
    "VOLTAGE_INTERPOLATIONS",
    "Segments",
    "closed_chain_kkt",
    "closed_chain_ode",
    "constraint_functions",
    "linearised_growth",
    "numeric_ode",
    "project_state",
    "regular_closure",
    "simulate_pushing",
    "simulation_chain",
    "voltage_segments",
]

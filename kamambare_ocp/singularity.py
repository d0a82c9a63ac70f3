"""Singularity analysis of Kamambare I (Potts & da Cruz 2011, section 3), re-derived from Table 1.

Everything here is derived again from the DH chain of :mod:`kamambare_ocp.kinematics` (CasADi
symbolic differentiation), and the closed forms below are checked against it in
``tests/test_singularity.py``.  The paper's closed forms use other angle conventions and carry
typos; docs/singularities.md lists every correction.  Notation: ``q = [theta1..theta4]`` (rad),
``c2 = cos(theta2)``, ``s23 = sin(theta2 + theta3)``, ``Lb4 = L4 + L5`` (m).

Leg in the air (eqs. 55-59)
    In the hip frame {E} the tip is ``A - E = -rho (c1, -s1, 0) + zeta (0, 0, 1)`` with

    * ``rho  = L2 + L3 c2 + Lb4 s23``   signed distance of the tip from the hip axis z_E,
    * ``zeta = L3 s2 - Lb4 c23``        height of the tip along z_E (the paper's z_AE),

    and the positional tip Jacobian w.r.t. ``(theta1, theta2, theta3)`` has

        ``det J_pos = -L3 Lb4 cos(theta3) rho``.

    Singular when the tip is on the hip axis (``rho = 0``, the paper's eq. 58) or when the knee is
    fully stretched or folded (``cos(theta3) = 0``: ``|DA| = L3 + Lb4`` or ``|Lb4 - L3|``, the
    workspace boundary, of which the paper's "fully extended horizontally, z_AE = 0" is one
    point).

Pushing stage (eqs. 36-54)
    ``J_q,l`` (3x3) maps ``(theta4, theta3, theta2)`` rates of clinging leg l to the hip velocity
    ``v_E`` in {O}:

        ``det J_q,l = -L2 L3 s2 (L3 c3 + L2 c23)``     (eq. 51 corrected: ``c2 L2 -> c23 L2``).

    ``J_x = J_xp1 J_x2`` (eqs. 42-48).  For two clinging legs ``det J_xp1 = det(Omega_k -
    Omega_j) = 0`` identically (a 3x3 skew matrix): the hip velocities do not see the rotation
    of the platform about the hip-to-hip line.  The missing row comes from the passive hip joint:
    the platform's angular velocity along that line equals the coxa's.  With it
    (``J_x_corrected``), ``det = -|E_k - E_j|^2 sin(theta_P)``: the only direct-kinematics
    singularity left is the Z-Y-Z Euler one (``det J_x2 = -sin(theta_P)``, eq. 54 / Fig. 8).

All lengths are m, angles rad, Jacobian entries m/rad (positional) or 1 (angular).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from functools import lru_cache

import casadi as ca
import numpy as np

from .kinematics import LegKinematics
from .robot import Robot
from .spatial import rotation, zyz_angles

#: ``^O R_O'`` of the rotated Euler reference frame of Fig. 8(b): {O} turned by -pi/2 about x_O,
#: so that z_O' is the climbing direction y_O.  A platform parallel to the surface then has
#: ``theta_P' = pi/2``, as far as it can be from the Z-Y-Z singularity ``theta_P' = 0, pi``.
ROTATED_EULER_FRAME: np.ndarray = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])

#: Frames in which :func:`closed_chain_singularity_measures` reports the Euler-angle measures.
EULER_FRAMES: dict[str, np.ndarray] = {"surface": np.eye(3), "rotated": ROTATED_EULER_FRAME}


# ---------------------------------------------------------------------------------------------
# small helpers
# ---------------------------------------------------------------------------------------------
def _lengths(robot: Robot) -> tuple[float, float, float, float]:
    """``(L1, L2, L3, Lb4)`` in m."""
    L = robot.L
    return L["L1"], L["L2"], L["L3"], L["L4"] + L["L5"]


def _key(robot: Robot) -> str:
    return robot.model_dump_json()


_KIN: dict[tuple[str, int], LegKinematics] = {}


def _kin(robot: Robot, leg: int) -> LegKinematics:
    """A cached :class:`LegKinematics` (its CasADi Functions are built once)."""
    k = (_key(robot), leg)
    if k not in _KIN:
        _KIN[k] = LegKinematics(robot, leg)
    return _KIN[k]


def _as_traj(q_traj: np.ndarray, n: int = 4) -> np.ndarray:
    q = np.atleast_2d(np.asarray(q_traj, dtype=float))
    if q.shape[1] != n:
        raise ValueError(f"trajectory must be (N, {n}), got {q.shape}")
    return q


def _map_eval(f: ca.Function, *args: np.ndarray) -> list[np.ndarray]:
    """Evaluate ``f`` on N samples; outputs as (N, rows, cols) arrays.

    Each input is (N, n_i) for a vector input or (N, r, c) for a matrix input.
    """
    N = args[0].shape[0]
    F = f.map(N)
    ins = []
    for a in args:
        a = np.asarray(a, dtype=float)
        ins.append(ca.DM(a.T) if a.ndim == 2 else ca.DM(np.concatenate(list(a), axis=1)))
    out = F(*ins)
    if not isinstance(out, (list, tuple)):
        out = [out]
    res = []
    for k, o in enumerate(out):
        r, c = f.size_out(k)
        a = np.array(o, dtype=float).reshape(r, N, c)
        res.append(np.transpose(a, (1, 0, 2)))
    return res


def svd_measures(J: np.ndarray) -> dict[str, np.ndarray]:
    """Singular-value measures of a stack of Jacobians.

    Parameters
    ----------
    J
        (N, m, n) stack.

    Returns
    -------
    dict
        ``sigma_min``, ``sigma_max`` (N,), ``cond`` = sigma_max / sigma_min (inf when singular)
        and ``manipulability`` = product of the min(m, n) singular values, i.e.
        ``sqrt(det(J J^T))`` (m <= n) or ``sqrt(det(J^T J))`` (m >= n); for a square J it is
        ``|det J|``.
    """
    s = np.linalg.svd(J, compute_uv=False)
    smin = s[:, -1]
    smax = s[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        cond = np.where(smin > 0.0, smax / np.where(smin > 0, smin, 1.0), np.inf)
    return {
        "sigma_min": smin,
        "sigma_max": smax,
        "cond": cond,
        "manipulability": np.prod(s, axis=1),
    }


# ---------------------------------------------------------------------------------------------
# leg in the air (eqs. 55-59)
# ---------------------------------------------------------------------------------------------
def leg_planar_coordinates(robot: Robot, q):  # noqa: ANN001, ANN201 - SX, DM or ndarray
    """``(rho, zeta)`` of the tip in the leg plane (m): see the module docstring.

    Parameters
    ----------
    robot
        The robot description.
    q
        Joint vector (4,) or a stack (N, 4) (NumPy), or a CasADi 4-vector.

    Returns
    -------
    tuple
        ``rho`` (signed distance from the hip axis; > 0 on the side the coxa points to when the
        tip is beyond the hip) and ``zeta`` (height along z_E = z_P), m.
    """
    _, L2, L3, Lb4 = _lengths(robot)
    if isinstance(q, (ca.SX, ca.MX, ca.DM)):
        t2, t3 = q[1], q[2]
        return (
            L2 + L3 * ca.cos(t2) + Lb4 * ca.sin(t2 + t3),
            L3 * ca.sin(t2) - Lb4 * ca.cos(t2 + t3),
        )
    qa = np.asarray(q, dtype=float)
    t2, t3 = qa[..., 1], qa[..., 2]
    return L2 + L3 * np.cos(t2) + Lb4 * np.sin(t2 + t3), L3 * np.sin(t2) - Lb4 * np.cos(t2 + t3)


def leg_det_closed_form(robot: Robot, q):  # noqa: ANN001, ANN201
    """Closed form of ``det(d p_tip / d(theta1, theta2, theta3))``: ``-L3 Lb4 cos(theta3) rho``.

    Units m^3/rad^3.  Works on NumPy (4,) / (N, 4) arrays and CasADi vectors.
    """
    _, _, L3, Lb4 = _lengths(robot)
    rho, _ = leg_planar_coordinates(robot, q)
    if isinstance(q, (ca.SX, ca.MX, ca.DM)):
        return -L3 * Lb4 * ca.cos(q[2]) * rho
    return -L3 * Lb4 * np.cos(np.asarray(q, dtype=float)[..., 2]) * rho


def leg_det_scale(robot: Robot) -> float:
    """Upper bound of ``|det J_pos|``: ``L3 Lb4 (L2 + L3 + Lb4)`` (m^3), used to normalise."""
    _, L2, L3, Lb4 = _lengths(robot)
    return L3 * Lb4 * (L2 + L3 + Lb4)


def leg_reach_scale(robot: Robot) -> float:
    """Characteristic length of the leg ``L2 + L3 + Lb4`` (m): scales angular Jacobian rows."""
    _, L2, L3, Lb4 = _lengths(robot)
    return L2 + L3 + Lb4


@lru_cache(maxsize=32)
def _leg_function_cached(key: str, leg: int) -> ca.Function:
    robot = Robot.model_validate_json(key)
    kin = _kin(robot, leg)
    q = ca.SX.sym("q", 4)
    p = kin.fk_air(q)[1]
    J_pos = ca.jacobian(p, q[:3])
    J_air = kin.jacobian_air(q)
    J_sp = kin.jacobian_air_spatial(q)
    ell = leg_reach_scale(robot)
    J_sp_scaled = ca.vertcat(ell * J_sp[:3, :], J_sp[3:, :])
    rho, zeta = leg_planar_coordinates(robot, q)
    _, L2, L3, Lb4 = _lengths(robot)
    d_A = ca.sqrt((rho - L2) ** 2 + zeta**2)
    return ca.Function(
        f"leg_singularity_leg{leg}",
        [q],
        [
            J_pos,
            J_air,
            J_sp_scaled,
            ca.det(J_pos),
            leg_det_closed_form(robot, q),
            rho,
            zeta,
            ca.cos(q[2]),
            d_A,
            p,
        ],
        ["q"],
        [
            "J_pos",
            "J_air",
            "J_spatial_scaled",
            "det_J_pos",
            "det_J_pos_closed_form",
            "rho",
            "zeta",
            "cos_theta3",
            "reach_DA",
            "p_tip",
        ],
    )


def leg_singularity_function(robot: Robot, leg: int) -> ca.Function:
    """CasADi Function of the leg-in-the-air singularity quantities.

    ``q (4,) -> J_pos (3, 3), J_air (4, 4), J_spatial_scaled (6, 4), det_J_pos,
    det_J_pos_closed_form, rho, zeta, cos_theta3, reach_DA, p_tip (3,)``

    * ``J_pos``: d p_tip / d(theta1, theta2, theta3) in {P} (m/rad), from the DH chain;
    * ``J_air``: :attr:`LegKinematics.jacobian_air` (eq. 57 analogue, last row ``phi = theta4``);
    * ``J_spatial_scaled``: :attr:`LegKinematics.jacobian_air_spatial` with its angular rows
      multiplied by :func:`leg_reach_scale` so that all entries are in m/rad;
    * ``reach_DA``: distance from joint 2 (D) to the tip (m), in ``[|Lb4 - L3|, L3 + Lb4]``.
    """
    return _leg_function_cached(_key(robot), leg)


def leg_singularity_measures(robot: Robot, leg: int, q_traj: np.ndarray) -> dict[str, np.ndarray]:
    """All leg-in-the-air singularity measures along a trajectory.

    Parameters
    ----------
    robot, leg
        Robot description, leg 1..4.
    q_traj
        Joint trajectory (N, 4), rad (a single (4,) vector is accepted).

    Returns
    -------
    dict[str, numpy.ndarray]
        Every entry has shape (N,):

        * ``det_J_pos`` (m^3), from the DH Jacobian, and ``det_J_pos_closed_form``
          ``= -L3 Lb4 cos(theta3) rho``;
        * ``rho`` (m, tip distance from the hip axis, 0 = eq. 58 singularity), ``cos_theta3``
          (0 = stretched/folded knee), ``zeta`` (m, the paper's z_AE, *not* a singularity
          condition by itself), ``reach_DA`` (m, joint-2-to-tip distance), ``reach_margin`` (m,
          distance of ``reach_DA`` to the nearer of ``|Lb4 - L3|``, ``L3 + Lb4``);
        * ``margin``: the normalised smooth measure of :func:`leg_singularity_margin_function`;
        * for ``J_pos`` (3x3, m/rad), ``J_air`` (4x4, mixed m/rad and 1) and ``J_spatial``
          (6x4 scaled, m/rad): ``<name>_cond``, ``<name>_manipulability``, ``<name>_sigma_min``.
    """
    q = _as_traj(q_traj)
    f = leg_singularity_function(robot, leg)
    J_pos, J_air, J_sp, det, det_cf, rho, zeta, c3, dA, _ = _map_eval(f, q)
    _, _, L3, Lb4 = _lengths(robot)
    out: dict[str, np.ndarray] = {
        "det_J_pos": det[:, 0, 0],
        "det_J_pos_closed_form": det_cf[:, 0, 0],
        "rho": rho[:, 0, 0],
        "zeta": zeta[:, 0, 0],
        "cos_theta3": c3[:, 0, 0],
        "reach_DA": dA[:, 0, 0],
    }
    out["reach_margin"] = np.minimum(L3 + Lb4 - out["reach_DA"], out["reach_DA"] - abs(Lb4 - L3))
    m = leg_singularity_margin_function(robot, leg)
    out["margin"] = _map_eval(m, q)[0][:, 0, 0]
    for name, J in (("J_pos", J_pos), ("J_air", J_air), ("J_spatial", J_sp)):
        sv = svd_measures(J)
        out[f"{name}_cond"] = sv["cond"]
        out[f"{name}_manipulability"] = sv["manipulability"]
        out[f"{name}_sigma_min"] = sv["sigma_min"]
    return out


def leg_singularity_margin_function(
    robot: Robot, leg: int, kind: str = "manipulability", eps: float = 1e-4
) -> ca.Function:
    """Smooth singularity margin of a leg in the air, for OCP constraints ``margin <= m(q)``.

    Parameters
    ----------
    robot, leg
        The robot and leg 1..4.
    kind
        ``"manipulability"`` (default): ``m = sqrt(w^2 + eps^2) - eps`` with the normalised
        manipulability ``w = |det J_pos| / (L3 Lb4 (L2 + L3 + Lb4))`` in [0, 1]; smooth
        everywhere, ``m = 0`` exactly at a singularity and ``m ~ w`` away from it.
        ``"det_squared"``: ``w^2`` (a polynomial in sines and cosines).
    eps
        Smoothing of ``|.|`` (dimensionless), only for ``"manipulability"``.

    Returns
    -------
    casadi.Function
        ``q (4,) -> m`` (scalar, dimensionless; larger = farther from singular).  ``det J_pos``
        is computed from the DH Jacobian, not from the closed form.
    """
    kin = _kin(robot, leg)
    q = ca.SX.sym("q", 4)
    J = ca.jacobian(kin.fk_air(q)[1], q[:3])
    w = ca.det(J) / leg_det_scale(robot)
    if kind == "manipulability":
        m = ca.sqrt(w**2 + eps**2) - eps
    elif kind == "det_squared":
        m = w**2
    else:
        raise ValueError(f"kind must be 'manipulability' or 'det_squared', got {kind!r}")
    return ca.Function(f"leg_singularity_margin_leg{leg}", [q], [m], ["q"], ["margin"])


def leg_singularity_factors_function(robot: Robot, leg: int) -> ca.Function:
    """The two signed factors of ``det J_pos``, for constraints that keep one branch.

    ``q (4,) -> [cos(theta3), rho / (L2 + L3 + Lb4)]`` (2,), dimensionless.  Keeping each factor
    on its nominal side (e.g. ``cos(theta3) >= 0.1`` and ``rho/ell >= 0.1``) stays away from both
    singular sets and keeps the knee branch.
    """
    q = ca.SX.sym("q", 4)
    rho, _ = leg_planar_coordinates(robot, q)
    return ca.Function(
        f"leg_singularity_factors_leg{leg}",
        [q],
        [ca.vertcat(ca.cos(q[2]), rho / leg_reach_scale(robot))],
        ["q"],
        ["factors"],
    )


def eq58_theta2_solutions(robot: Robot, theta3: float) -> np.ndarray:
    """The two hip-pitch angles with the tip on the hip axis (``rho = 0``), eq. 58 re-derived.

    ``rho = 0``  <=>  ``a c2 + b s2 = -L2`` with ``a = L3 + Lb4 s3``, ``b = Lb4 c3``, so
    ``theta2 = atan2(b, a) +- acos(-L2 / sqrt(a^2 + b^2))`` (rad, DH convention), real when
    ``a^2 + b^2 >= L2^2``, i.e. ``s3 >= (L2^2 - L3^2 - Lb4^2) / (2 L3 Lb4)`` (eq. 59 with the
    paper's ``c3`` = DH ``s3``).  Returns ``[nan, nan]`` when there is no solution.
    """
    _, L2, L3, Lb4 = _lengths(robot)
    a = L3 + Lb4 * math.sin(theta3)
    b = Lb4 * math.cos(theta3)
    R = math.hypot(a, b)
    if R < L2 or R == 0.0:
        return np.array([np.nan, np.nan])
    base = math.atan2(b, a)
    d = math.acos(max(-1.0, min(1.0, -L2 / R)))
    return np.array([base + d, base - d])


def paper_eq58_sin_theta2(robot: Robot, theta3_paper: float) -> np.ndarray:
    """The paper's eq. 58 literally: the two values of ``sin(theta2)`` (its own angles).

    The paper measures theta3 from the stretched knee: ``theta3_paper = theta3_DH - pi/2``.
    With that substitution eq. 58 is correct (see :func:`eq58_theta2_solutions`).
    """
    _, L2, L3, Lb4 = _lengths(robot)
    c3, s3 = math.cos(theta3_paper), math.sin(theta3_paper)
    R2 = Lb4**2 + 2 * c3 * L3 * Lb4 + L3**2
    root = math.sqrt(max(0.0, R2 - L2**2))
    return np.array([(s3 * Lb4 * L2 + sgn * (c3 * Lb4 + L3) * root) / R2 for sgn in (1.0, -1.0)])


def paper_eq57_condition(robot: Robot, q: np.ndarray) -> float:
    """The paper's eq. 57 singularity factor ``c23 Lb4 + c2 L3 + L2`` read with DH angles (m).

    Only valid after ``theta3 -> theta3 - pi/2``; kept to document the counterexample.
    """
    _, L2, L3, Lb4 = _lengths(robot)
    t2, t3 = float(q[1]), float(q[2])
    return math.cos(t2 + t3) * Lb4 + math.cos(t2) * L3 + L2


# ---------------------------------------------------------------------------------------------
# pushing stage: J_q (eqs. 38-39, 47), J_x (eqs. 36, 40-48)
# ---------------------------------------------------------------------------------------------
def clinging_hip_position(robot: Robot, leg: int, q: ca.SX, p_A: ca.SX) -> ca.SX:
    """Hip ``E_l`` in {O} of a clinging leg (gripper frame aligned with {O}), CasADi (3,)."""
    kin = _kin(robot, leg)
    T_G_E = kin.gripper_to_hip(q)[-1]
    return p_A + ca.vertcat(0, 0, robot.L["L5"]) + T_G_E[:3, 3]


def clinging_hip_function(robot: Robot, leg: int) -> ca.Function:
    """``q (4,), p_A (3,) -> E (3,)``: hip of a clinging leg in {O} (m), gripper yaw 0."""
    q = ca.SX.sym("q", 4)
    pA = ca.SX.sym("p_A", 3)
    return ca.Function(
        f"hip_clinging_leg{leg}",
        [q, pA],
        [clinging_hip_position(robot, leg, q, pA)],
        ["q", "p_A"],
        ["E"],
    )


def hip_jacobian_clinging_function(robot: Robot, leg: int) -> ca.Function:
    """``J_q,l`` of eqs. 38-39 from the DH chain: ``q (4,) -> J (3, 3)``, m/rad.

    Columns: d E_l / d(theta4, theta3, theta2) in {O} (theta1 is passive and does not move E).
    Closed form (``u = (c4, s4, 0)``, ``t = (-s4, c4, 0)``, ``n = (0, 0, 1)``)::

        col theta4 = (L3 c3 + L2 c23) t
        col theta3 = -(L3 s3 + L2 s23) u + (L3 c3 + L2 c23) n
        col theta2 = -L2 s23 u + L2 c23 n

    (eq. 39 writes ``c3``/``s3`` where the L2 terms need ``c23``/``s23``).
    """
    q = ca.SX.sym("q", 4)
    E = clinging_hip_position(robot, leg, q, ca.DM.zeros(3))
    J = ca.jacobian(E, ca.vertcat(q[3], q[2], q[1]))
    return ca.Function(f"J_q_leg{leg}", [q], [J], ["q"], ["J_q"])


def det_jq_closed_form(robot: Robot, q):  # noqa: ANN001, ANN201
    """``det J_q,l = -L2 L3 s2 (L3 c3 + L2 c23)`` (m^3), eq. 51 corrected.  NumPy (..., 4)."""
    _, L2, L3, _ = _lengths(robot)
    qa = np.asarray(q, dtype=float)
    t2, t3 = qa[..., 1], qa[..., 2]
    return -L2 * L3 * np.sin(t2) * (L3 * np.cos(t3) + L2 * np.cos(t2 + t3))


def paper_eq51_det(robot: Robot, q: np.ndarray) -> float:
    """The paper's eq. 51 literally (DH angles): ``-L2 L3 s2 (c2 L2 + c3 L3)`` (m^3)."""
    _, L2, L3, _ = _lengths(robot)
    t2, t3 = float(q[1]), float(q[2])
    return -L2 * L3 * math.sin(t2) * (math.cos(t2) * L2 + math.cos(t3) * L3)


def jq_det_scale(robot: Robot) -> float:
    """Upper bound of ``|det J_q,l|``: ``L2 L3 (L2 + L3)`` (m^3)."""
    _, L2, L3, _ = _lengths(robot)
    return L2 * L3 * (L2 + L3)


def eq52_theta3_solutions(robot: Robot, theta2: float) -> np.ndarray:
    """The two knee angles with the hip above the tibia axis (``L3 c3 + L2 c23 = 0``), eq. 52.

    ``tan(theta3) = (L3 + L2 c2) / (L2 s2)``: ``theta3 = atan2(L3 + L2 c2, L2 s2) + {0, pi}``
    (rad), i.e. ``c3 = +- s2 / sqrt(L3^2/L2^2 + 2 (L3/L2) c2 + 1)`` -- the paper's eq. 52, which is
    correct; its condition eq. 53 holds for every theta2 when ``L2 != L3``.
    """
    _, L2, L3, _ = _lengths(robot)
    a = math.atan2(L3 + L2 * math.cos(theta2), L2 * math.sin(theta2))
    b = a - math.pi if a > 0 else a + math.pi
    return np.array([a, b])


def clinging_leg_singularity_margin_function(
    robot: Robot, leg: int, eps: float = 1e-4
) -> ca.Function:
    """Smooth inverse-singularity margin of a clinging leg: ``q (4,) -> m`` (dimensionless).

    ``m = sqrt(w^2 + eps^2) - eps`` with ``w = det J_q,l / (L2 L3 (L2 + L3))`` from the DH
    Jacobian; 0 at ``theta2 = 0, pi`` and at eq. 52, larger = farther from singular.
    """
    q = ca.SX.sym("q", 4)
    E = clinging_hip_position(robot, leg, q, ca.DM.zeros(3))
    J = ca.jacobian(E, ca.vertcat(q[3], q[2], q[1]))
    w = ca.det(J) / jq_det_scale(robot)
    return ca.Function(
        f"clinging_margin_leg{leg}", [q], [ca.sqrt(w**2 + eps**2) - eps], ["q"], ["margin"]
    )


def euler_rate_matrix(phi, theta):  # noqa: ANN001, ANN201
    """Eq. 36: ``omega = E(phi, theta) [phi_dot, theta_dot, psi_dot]`` for Z-Y-Z angles.

    ``det E = -sin(theta)``.  CasADi or float inputs; returns a CasADi 3x3.
    """
    c, s = ca.cos(phi), ca.sin(phi)
    st, ct = ca.sin(theta), ca.cos(theta)
    return ca.vertcat(ca.horzcat(0, -s, st * c), ca.horzcat(0, c, st * s), ca.horzcat(1, 0, ct))


def euler_frame_matrix(frame: str | np.ndarray) -> np.ndarray:
    """``^O R_O'`` of an Euler reference frame: ``"surface"``, ``"rotated"`` or a 3x3 array."""
    if isinstance(frame, str):
        if frame not in EULER_FRAMES:
            raise ValueError(f"frame must be one of {sorted(EULER_FRAMES)} or a 3x3 rotation")
        return EULER_FRAMES[frame]
    R = np.asarray(frame, dtype=float)
    if R.shape != (3, 3) or not np.allclose(R.T @ R, np.eye(3), atol=1e-12):
        raise ValueError("frame must be a 3x3 rotation matrix")
    return R


def euler_singularity(
    R_O_P: np.ndarray, frame: str | np.ndarray = "surface"
) -> tuple[np.ndarray, float]:
    """Z-Y-Z angles of the platform in an Euler reference frame and ``det J_x2``.

    Parameters
    ----------
    R_O_P
        (3, 3) platform orientation in {O}.
    frame
        The reference frame {O'} (:func:`euler_frame_matrix`).

    Returns
    -------
    tuple
        ``(phi', theta', psi')`` (3,) rad of ``^O' R_P`` (branch theta' in [0, pi]) and
        ``det J_x2 = det(^O R_O' E(phi', theta')) = -sin(theta')``.
    """
    R_ref = euler_frame_matrix(frame)
    ang = np.array(zyz_angles(ca.DM(R_ref.T @ np.asarray(R_O_P, dtype=float))), dtype=float).ravel()
    E = np.array(euler_rate_matrix(ang[0], ang[1]), dtype=float)
    return ang, float(np.linalg.det(R_ref @ E))


def omega_f(Y):  # noqa: ANN001, ANN201
    """Eq. 41: ``Omega_F`` with ``omega x Y = Omega_F omega``, i.e. ``Omega_F = -[Y]_x``."""
    return ca.vertcat(
        ca.horzcat(0, Y[2], -Y[1]), ca.horzcat(-Y[2], 0, Y[0]), ca.horzcat(Y[1], -Y[0], 0)
    )


def _platform_twist_jacobian(T: ca.SX, q: ca.SX) -> ca.SX:
    """``[omega; v_P]`` (6 x n) of a pose ``T(q)`` w.r.t. q, both in the base frame axes."""
    R = rotation(T)
    cols = []
    for k in range(q.numel()):
        dR = ca.reshape(ca.jacobian(ca.vec(R), q[k]), 3, 3)
        W = dR @ R.T
        cols.append(ca.vertcat(W[2, 1], W[0, 2], W[1, 0]))
    return ca.vertcat(ca.horzcat(*cols), ca.jacobian(T[:3, 3], q))


@lru_cache(maxsize=16)
def _closed_chain_cached(key: str, legs: tuple[int, ...]) -> ca.Function:
    robot = Robot.model_validate_json(key)
    n = len(legs)
    qs = [ca.SX.sym(f"q{l}", 4) for l in legs]
    As = [ca.SX.sym(f"p_A{l}", 3) for l in legs]
    R_ref = ca.SX.sym("R_ref", 3, 3)
    kins = [_kin(robot, l) for l in legs]
    T_list = [k.fk_clinging(q, A, 0) for k, q, A in zip(kins, qs, As, strict=True)]
    T = T_list[0]
    R = rotation(T)
    P = T[:3, 3]
    E = [clinging_hip_position(robot, l, q, A) for l, q, A in zip(legs, qs, As, strict=True)]
    Y = [E_l - P for E_l in E]
    # J_q (eq. 47) and its blocks (eq. 39)
    Jq_blocks = [
        ca.jacobian(E_l, ca.vertcat(q[3], q[2], q[1])) for E_l, q in zip(E, qs, strict=True)
    ]
    Jq = ca.diagcat(*Jq_blocks)
    # J_x2 (eq. 44) in the Euler reference frame {O'}: omega_O = R_ref E(phi', theta') rates
    ang = zyz_angles(R_ref.T @ R)
    Erate = R_ref @ euler_rate_matrix(ang[0], ang[1])
    Jx2 = ca.diagcat(ca.SX.eye(3), Erate)
    # J_xp1 (eq. 48): rows [I, Omega_F(Y_l)] per leg
    Jxp1 = ca.vertcat(*[ca.horzcat(ca.SX.eye(3), omega_f(y)) for y in Y])
    # corrected: the passive hip joint j makes d . omega_P = d . omega_coxa_j
    dvec = Y[1] - Y[0]
    dist = ca.norm_2(dvec)
    d = dvec / dist
    zP = R[:, 2]
    e_a = ca.cross(zP, d)
    e_b = zP
    row_w = ca.horzcat(ca.SX.zeros(1, 3), d.T)
    Jx1_corr7 = ca.vertcat(Jxp1[:6, :], row_w)
    Ok = ca.horzcat(ca.SX.eye(3), omega_f(Y[1]))
    Jx1_corr6 = ca.vertcat(Jxp1[:3, :], e_a.T @ Ok, e_b.T @ Ok, row_w)
    # coxa angular velocity of leg j w.r.t. (theta4, theta3, theta2): platform rotation minus the
    # passive hip joint (theta1 turns about z_E = z_P)
    T_G_E = kins[0].gripper_to_hip(qs[0])[-1]
    W_full = _platform_twist_jacobian(T_G_E, qs[0])[:3, :]  # omega in {G} = {O} axes
    W_coxa = ca.horzcat(W_full[:, 3], W_full[:, 2], W_full[:, 1])
    Jq_row = ca.horzcat(d.T @ W_coxa, ca.SX.zeros(1, 3 * (n - 1)))
    # full 6x4 leg Jacobians (platform twist [omega; v_P] in {O} w.r.t. theta1..theta4)
    J_full = [_platform_twist_jacobian(T_l, q) for T_l, q in zip(T_list, qs, strict=True)]
    # closure of the loop: pose of {P} seen from every leg
    pos_err = ca.vertcat(*[ca.norm_2(T_l[:3, 3] - P) for T_l in T_list])
    rot_err = ca.vertcat(*[ca.norm_fro(T_l[:3, :3] - R) for T_l in T_list])
    return ca.Function(
        "closed_chain_" + "_".join(str(l) for l in legs),
        [*qs, *As, R_ref],
        [
            T,
            Jq,
            Jxp1,
            Jx2,
            Jx1_corr7 @ Jx2,
            Jx1_corr6 @ Jx2,
            ang,
            dist,
            Jq_row,
            ca.horzcat(*J_full),
            pos_err,
            rot_err,
            ca.horzcat(*E),
        ],
        [*(f"q{l}" for l in legs), *(f"p_A{l}" for l in legs), "R_ref"],
        [
            "T_O_P",
            "J_q",
            "J_xp1",
            "J_x2",
            "J_x_corrected",
            "J_x_corrected_square",
            "euler",
            "hip_distance",
            "J_q_row_corrected",
            "J_leg_full",
            "closure_position",
            "closure_rotation",
            "hips",
        ],
    )


def closed_chain_function(robot: Robot, legs: Sequence[int]) -> ca.Function:
    """CasADi Function of the pushing-stage Jacobians for the clinging ``legs`` (2 to 4 legs).

    Inputs ``q<l>`` (4,) per leg, ``p_A<l>`` (3,) per leg (gripping points in {O}, m) and
    ``R_ref`` (3, 3) = ``^O R_O'`` of the Euler reference frame (identity = the surface frame).
    The platform pose is that given by the first leg (``fk_clinging``, gripper yaw 0).

    Outputs (n = number of legs, ``x = [P; phi', theta', psi']`` in {O} / {O'})

    * ``T_O_P`` (4, 4);
    * ``J_q`` (3n, 3n) = diag(J_q,l) (eq. 47, m/rad);
    * ``J_xp1`` (3n, 6) rows ``[I, Omega_F(Y_l)]`` (eq. 48), ``Y_l = E_l - P``;
    * ``J_x2`` (6, 6) = diag(I, R_ref E(phi', theta')) (eq. 44);
    * ``J_x_corrected`` (7, 6): the hip rows of the first two legs and the row
      ``d^T omega`` (``d`` the unit hip-to-hip vector of the first two legs), times ``J_x2``;
    * ``J_x_corrected_square`` (6, 6): the first hip's 3 rows, the second hip's 2 rows normal to
      ``d`` (``e_a = z_P x d``, ``e_b = z_P``) and ``d^T omega``, times ``J_x2``;
      ``det = -|E_2 - E_1|^2 sin(theta')``;
    * ``euler`` (3,): Z-Y-Z angles of ``^O' R_P`` (branch theta' in [0, pi]);
    * ``hip_distance``: ``|E_2 - E_1|`` (m); ``J_q_row_corrected`` (1, 3n): the coxa side of the
      ``d^T omega`` row; ``J_leg_full`` (6, 4n): platform twist Jacobians of each leg;
    * ``closure_position`` (n,) m and ``closure_rotation`` (n,): loop-closure errors of each
      leg's platform pose against the first; ``hips`` (3, n) the hip points in {O}.
    """
    legs_t = tuple(int(l) for l in legs)
    if not 2 <= len(legs_t) <= 4 or len(set(legs_t)) != len(legs_t):
        raise ValueError(f"need 2 to 4 distinct clinging legs, got {legs}")
    return _closed_chain_cached(_key(robot), legs_t)


def closed_chain_singularity_measures(
    robot: Robot,
    legs: Sequence[int],
    q_traj_by_leg: Mapping[int, np.ndarray],
    footholds: Mapping[int, np.ndarray],
) -> dict[str, np.ndarray]:
    """Pushing-stage singularity measures along a trajectory of the closed chain.

    Parameters
    ----------
    robot
        The robot description.
    legs
        The clinging legs, e.g. ``(1, 3)``; the first defines the platform pose.
    q_traj_by_leg
        ``{leg: (N, 4)}`` joint trajectories (rad) of the clinging legs.
    footholds
        ``{leg: (3,)}`` gripping points ``A_l`` in {O} (m); a (N, 3) array per leg is accepted.

    Returns
    -------
    dict[str, numpy.ndarray]
        Every entry (N,).  Inverse kinematics (eqs. 49-53):

        * ``det_Jq_leg<l>`` (m^3, DH Jacobian) and ``det_Jq_leg<l>_closed_form``
          (``-L2 L3 s2 (L3 c3 + L2 c23)``), ``det_Jq`` (product over legs, m^(3n)),
          ``Jq_cond``, ``Jq_sigma_min``;
        * ``sigma_min_leg<l>_full``: smallest singular value of leg l's 6x4 platform-twist
          Jacobian (angular rows scaled by L1, m/rad): 0 when a joint-rate combination of that
          leg leaves the platform still (e.g. hip and tibia axes collinear).

        Direct kinematics (eq. 54), for ``<f>`` in ``surface`` ({O}) and ``rotated`` (Fig. 8(b),
        :data:`ROTATED_EULER_FRAME`):

        * ``theta_P_<f>`` (rad), ``det_Jx2_<f>`` (``= -sin(theta_P)``);
        * ``det_Jx_paper_<f>`` = det(J_xp1 J_x2) (square for two legs; identically 0 up to
          round-off, see the module docstring; NaN for more legs) and ``sigma_min_Jxp1``
          (second-smallest singular value is the first nonzero one);
        * ``det_Jx_corrected_<f>`` (m^2; ``-|E_2 - E_1|^2 sin(theta_P)``),
          ``Jx_corrected_sigma_min_<f>`` (Euler-rate columns and the angular row scaled by L1);
        * ``combined_<f>`` = max(|det_Jq| normalised, |det_Jx_corrected| normalised): near 0
          only where both kinds vanish together (section 3.1.3);

        ``sigma_min_locked_actuators`` (m/rad): smallest singular value of the passive hip-joint
        screws of the legs (6 x n, angular rows scaled by L1); 0 only if the platform could move
        with every actuator locked -- the physical direct-kinematics singularity, which needs
        collinear hip axes and so never occurs with the platform's hips apart;

        and ``closure_position`` (m), ``closure_rotation`` (largest over the legs).
    """
    legs_t = tuple(int(l) for l in legs)
    f = closed_chain_function(robot, legs_t)
    qs = [_as_traj(q_traj_by_leg[l]) for l in legs_t]
    N = qs[0].shape[0]
    if any(q.shape[0] != N for q in qs):
        raise ValueError("all clinging legs need trajectories of the same length")
    As = []
    for l in legs_t:
        A = np.asarray(footholds[l], dtype=float)
        As.append(np.broadcast_to(A, (N, 3)) if A.ndim == 1 else A)
    out: dict[str, np.ndarray] = {}
    for fname, R_ref in EULER_FRAMES.items():
        res = _map_eval(f, *qs, *As, np.broadcast_to(R_ref, (N, 3, 3)))
        if fname == "surface":
            out.update(_inverse_kinematics_measures(robot, legs_t, qs, res))
        detc = _direct_kinematics_measures(robot, fname, res, len(legs_t), out)
        wq = np.abs(out["det_Jq"]) / jq_det_scale(robot) ** len(legs_t)
        wx = np.abs(detc) / out["hip_distance"] ** 2
        out[f"combined_{fname}"] = np.maximum(wq, wx)
    return out


def _direct_kinematics_measures(
    robot: Robot,
    fname: str,
    res: Sequence[np.ndarray],
    n_legs: int,
    out: dict[str, np.ndarray],
) -> np.ndarray:
    """Eq. 54's measures in the Euler frame ``fname`` into ``out``; returns det(J_x corrected).

    ``res``: the outputs of :func:`closed_chain_function` mapped over the N points;
    ``n_legs`` clinging legs (the paper's det(J_xp1 J_x2) is square for two only).
    """
    (_, _, Jxp1, Jx2, Jxc7, Jxc6, ang, _, _, _, _, _, _) = res
    N = ang.shape[0]
    L1 = robot.L["L1"]
    out[f"theta_P_{fname}"] = ang[:, 1, 0]
    out[f"det_Jx2_{fname}"] = np.linalg.det(Jx2)
    if n_legs == 2:
        out[f"det_Jx_paper_{fname}"] = np.linalg.det(Jxp1 @ Jx2)
    else:
        out[f"det_Jx_paper_{fname}"] = np.full(N, np.nan)
    detc = np.linalg.det(Jxc6)
    out[f"det_Jx_corrected_{fname}"] = detc
    S = np.diag([1.0, 1.0, 1.0, L1, L1, L1])
    Jxc7s = Jxc7 @ S
    Jxc7s[:, 6, :] *= L1
    out[f"Jx_corrected_sigma_min_{fname}"] = svd_measures(Jxc7s)["sigma_min"]
    return detc


def _inverse_kinematics_measures(
    robot: Robot, legs: tuple[int, ...], qs: Sequence[np.ndarray], res: Sequence[np.ndarray]
) -> dict[str, np.ndarray]:
    """Eqs. 49-53's measures (frame independent), the locked-actuator measure and the closure
    residuals; ``res`` as in :func:`_direct_kinematics_measures` (surface frame)."""
    (_, Jq, Jxp1, _, _, _, _, dist, _, Jfull, perr, rerr, _) = res
    L1 = robot.L["L1"]
    n = len(legs)
    out: dict[str, np.ndarray] = {}
    for i, l in enumerate(legs):
        blk = Jq[:, 3 * i : 3 * i + 3, 3 * i : 3 * i + 3]
        out[f"det_Jq_leg{l}"] = np.linalg.det(blk)
        out[f"det_Jq_leg{l}_closed_form"] = det_jq_closed_form(robot, qs[i])
        Jl = Jfull[:, :, 4 * i : 4 * i + 4].copy()
        Jl[:, :3, :] *= L1
        out[f"sigma_min_leg{l}_full"] = svd_measures(Jl)["sigma_min"]
    # actuators locked: the platform can only turn about each passive hip axis; it moves iff
    # those screws are dependent (a real type-II singularity)
    xi = np.stack([Jfull[:, :, 4 * i] for i in range(n)], axis=2)
    xi[:, :3, :] *= L1
    out["sigma_min_locked_actuators"] = svd_measures(xi)["sigma_min"]
    out["det_Jq"] = np.prod([out[f"det_Jq_leg{l}"] for l in legs], axis=0)
    sv = svd_measures(Jq)
    out["Jq_cond"] = sv["cond"]
    out["Jq_sigma_min"] = sv["sigma_min"]
    out["sigma_min_Jxp1"] = np.linalg.svd(Jxp1, compute_uv=False)[:, -1]
    out["closure_position"] = perr[:, :, 0].max(axis=1)
    out["closure_rotation"] = rerr[:, :, 0].max(axis=1)
    out["hip_distance"] = dist[:, 0, 0]
    return out


__all__ = [
    "EULER_FRAMES",
    "ROTATED_EULER_FRAME",
    "clinging_hip_function",
    "clinging_hip_position",
    "clinging_leg_singularity_margin_function",
    "closed_chain_function",
    "closed_chain_singularity_measures",
    "det_jq_closed_form",
    "eq52_theta3_solutions",
    "eq58_theta2_solutions",
    "euler_frame_matrix",
    "euler_rate_matrix",
    "euler_singularity",
    "hip_jacobian_clinging_function",
    "jq_det_scale",
    "leg_det_closed_form",
    "leg_det_scale",
    "leg_planar_coordinates",
    "leg_reach_scale",
    "leg_singularity_factors_function",
    "leg_singularity_function",
    "leg_singularity_margin_function",
    "leg_singularity_measures",
    "omega_f",
    "paper_eq51_det",
    "paper_eq57_condition",
    "paper_eq58_sin_theta2",
    "svd_measures",
]

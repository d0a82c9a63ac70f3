"""Inverse kinematics of a Kamambare I leg, re-derived from the DH chain of Table 1.

The paper's closed forms (Potts & da Cruz 2011, eqs. 11-34) carry typos and use another joint
convention; everything here is derived from the modified-DH rows of Table 1 as implemented in
:mod:`kamambare_ocp.kinematics` (the source of truth), and ``docs/paper_corrections.md`` lists
every difference with the paper together with the test that checks it.

Geometry of the DH chain (derived once, used everywhere below)
--------------------------------------------------------------
Write ``ci = cos(theta_i)``, ``s23 = sin(theta2 + theta3)``, ``Lb4 = L4 + L5`` (tibia + gripper).

* Leg in the air, gripper tip ``A`` in the hip frame ``{E}`` (``x_E`` from the hip to the platform
  centre, ``z_E = z_P``)::

      A - E = -rho (c1, -s1, 0) + zeta (0, 0, 1),
      rho  = L2 + L3 c2 + Lb4 s23,        zeta = L3 s2 - Lb4 c23.

  ``theta4`` turns the tibia about its own axis, which contains ``A``: it does not move the tip
  and is the gripper angle ``phi`` of the paper.  In the plane ``(u, w) = (rho - L2, zeta)`` the
  femur and tibia form a planar 2R arm of lengths ``L3`` and ``Lb4`` and relative angle
  ``theta3 - pi/2``, so ``u^2 + w^2 = L3^2 + Lb4^2 + 2 L3 Lb4 s3``.
* Knee ``K`` (joint 3) and tibia direction: ``K - E = -(L2 + L3 c2)(c1, -s1, 0) + L3 s2 z_E`` and
  the surface normal seen from the hip is ``n_E = (K - A)/Lb4 = s23 (c1, -s1, 0) + c23 z_E``.
* Clinging leg: ``^O R_P = Rz(yaw_A + theta4) Ry(-(theta2 + theta3)) Rz(theta1 - beta_l)`` where
  ``beta_l`` is the angle of the leg frame ``{P_l}`` in ``{P}``, and the platform centre is, in the
  gripper-joint frame ``G = A + L5 n``::

      ^G(P - G) = Rz(theta4) (X, L1 s1, Z) + (0, 0, L4),
      X = L3 c3 + Lb2 c23,  Z = L3 s3 + Lb2 s23,  Lb2 = L2 + L1 c1.

Branches
--------
A leg-in-the-air solution is labelled ``(hip, knee)``:

* ``hip = +1`` if ``rho >= 0`` (the leg reaches away from the hip axis on the side of
  ``theta1``), ``-1`` if ``rho < 0`` (``theta1`` turned by pi, the leg folded over the hip axis);
* ``knee = +1`` if ``cos(theta3) >= 0`` (for ``hip = +1``: the knee on the far side of the line
  joint 2 -> tip from the surface, the nominal stance ``q = 0`` is ``(+1, +1)``), ``-1`` otherwise.

Units: metres and radians throughout.  Angles are returned wrapped to ``[-pi, pi)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np

from ..errors import InputError, UnreachableError
from ..kinematics import LegKinematics
from ..planar import PlanarValue, planar_2r_ik, planar_2r_sin3  # noqa: F401 - re-exported
from ..robot import Robot

Branch = tuple[int, int]
"""``(hip, knee)`` signs of a leg-in-the-air solution, each +1 or -1."""


_AIR_BRANCH_ORDER: tuple[Branch, ...] = ((1, 1), (1, -1), (-1, 1), (-1, -1))
_LIMIT_EPS = 1e-9
_STRUCTURE_TOL = 1e-12


# ------------------------------------------------------------------------------------- helpers
def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles to ``[-pi, pi)`` (rad), element-wise."""
    return (np.asarray(a, dtype=float) + math.pi) % (2.0 * math.pi) - math.pi


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _vec3(x: Sequence[float] | np.ndarray, name: str) -> np.ndarray:
    v = np.asarray(x, dtype=float).reshape(-1)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise InputError(name, "must be 3 finite numbers (m)")
    return v


def _homog(T: np.ndarray | ca.DM, name: str) -> np.ndarray:
    M = np.asarray(T, dtype=float)
    if M.shape != (4, 4) or not np.all(np.isfinite(M)):
        raise InputError(name, "must be a finite 4x4 homogeneous transform")
    R = M[:3, :3]
    if np.max(np.abs(R.T @ R - np.eye(3))) > 1e-8 or np.linalg.det(R) < 0:
        raise InputError(name, "rotation block is not a proper rotation matrix")
    return M


def _rotation_angle_between(R1: np.ndarray, R2: np.ndarray) -> float:
    """Angle (rad) of ``R1^T R2``, robust near 0 and pi."""
    # ||R1 - R2||_F = 2 sqrt(2) |sin(angle / 2)|
    f = np.linalg.norm(R1 - R2) / (2.0 * math.sqrt(2.0))
    return 2.0 * math.asin(min(1.0, f))


@dataclass(frozen=True)
class LegGeometry:
    """Numbers of one leg's DH chain (Table 1 lengths, leg frame), validated once.

    Attributes
    ----------
    leg
        Leg number 1..4.
    L1, L2, L3, L4, L5
        Hip-to-centre, coxa, femur, tibia, gripper lengths (m), read from the DH rows.
    beta
        Angle of the leg frame ``{P_l}`` in ``{P}`` (rad): ``x_{P_l} = x_E`` points hip -> centre.
    hip_P
        ``(3,)`` hip ``E_l`` in ``{P}`` (m).
    limits
        ``(4, 2)`` joint ranges of ``theta1..theta4`` (rad).
    """

    leg: int
    L1: float
    L2: float
    L3: float
    L4: float
    L5: float
    beta: float
    hip_P: np.ndarray = field(repr=False)
    limits: np.ndarray = field(repr=False)

    @property
    def Lb4(self) -> float:
        """``L4 + L5``: knee to gripper tip (m)."""
        return self.L4 + self.L5

    @property
    def R_P_E(self) -> np.ndarray:
        """``(3, 3)`` orientation of the hip frame ``{E}`` in ``{P}``."""
        return _rz(self.beta)

    @property
    def reach_max(self) -> float:
        """``L3 + Lb4``: largest distance from joint 2 to the tip (m), eq. 28 corrected."""
        return self.L3 + self.Lb4

    @property
    def reach_min(self) -> float:
        """``|Lb4 - L3|``: smallest distance from joint 2 to the tip (m), eq. 28 corrected."""
        return abs(self.Lb4 - self.L3)

    def within_limits(self, q: np.ndarray, eps: float = _LIMIT_EPS) -> bool:
        """True if ``q`` (4,) lies in the joint ranges (periodic joints always do)."""
        for i in range(4):
            lo, hi = self.limits[i]
            if hi - lo >= 2.0 * math.pi - eps:
                continue
            if not (lo - eps <= q[i] <= hi + eps):
                return False
        return True


_GEOMETRY_CACHE: dict[tuple[int, int], tuple[Robot, LegGeometry, LegKinematics]] = {}


def _cached(robot: Robot, leg: int) -> tuple[LegGeometry, LegKinematics]:
    key = (id(robot), leg)
    hit = _GEOMETRY_CACHE.get(key)
    if hit is not None and hit[0] is robot:
        return hit[1], hit[2]
    kin = LegKinematics(robot, leg)
    geo = _build_geometry(robot, leg, kin)
    if len(_GEOMETRY_CACHE) > 64:
        _GEOMETRY_CACHE.clear()
    _GEOMETRY_CACHE[key] = (robot, geo, kin)
    return geo, kin


def _build_geometry(robot: Robot, leg: int, kin: LegKinematics) -> LegGeometry:
    r = kin.rows
    expected = {  # joint: (alpha_prev, a_prev is free?, d is free?)
        4: (0.0, False, True),
        3: (math.pi / 2, False, False),
        2: (0.0, True, False),
        1: (-math.pi / 2, True, False),
    }
    for j, (alpha, a_free, d_free) in expected.items():
        row = r[j]
        bad = abs(row.alpha_prev - alpha) > _STRUCTURE_TOL
        bad |= (not a_free) and abs(row.a_prev) > _STRUCTURE_TOL
        bad |= (not d_free) and abs(row.d) > _STRUCTURE_TOL
        if bad:
            raise ValueError(
                f"closed-form IK assumes the structure of Table 1; DH row of joint {j} differs"
            )
    pr = robot.platform_row
    if abs(pr.alpha_prev) > _STRUCTURE_TOL or abs(robot.length(pr.d)) > _STRUCTURE_TOL:
        raise ValueError("closed-form IK assumes the platform row of Table 1 (alpha=0, d=0)")
    L1 = robot.length(pr.a_prev)
    beta = kin.beta
    hip = _rz(beta) @ np.array([-L1, 0.0, 0.0])
    return LegGeometry(
        leg=leg,
        L1=L1,
        L2=r[1].a_prev,
        L3=r[2].a_prev,
        L4=r[4].d,
        L5=robot.L["L5"],
        beta=beta,
        hip_P=hip,
        limits=np.array(robot.joint_limits.as_list(), dtype=float),
    )


def leg_geometry(robot: Robot, leg: int) -> LegGeometry:
    """The validated DH numbers of ``leg`` (``ValueError`` if Table 1's structure changed)."""
    return _cached(robot, leg)[0]


# ----------------------------------------------------------------- leg in the air (eqs. 26-34)
@dataclass(frozen=True)
class LegIKSolution:
    """One branch of the leg-in-the-air inverse kinematics.

    Attributes
    ----------
    q
        ``(4,)`` joint angles ``[theta1, theta2, theta3, theta4]`` (rad, wrapped to [-pi, pi)).
    branch
        ``(hip, knee)`` signs, see the module docstring.
    within_limits
        True if ``q`` respects ``robot.joint_limits``.
    """

    q: np.ndarray
    branch: Branch
    within_limits: bool


def _air_reason(rp: float, rm: float, dist_hip: float, geo: LegGeometry) -> str:
    lo, hi = geo.reach_min, geo.reach_max
    eq = "(eq. 28, corrected: |L4+L5-L3| <= dist(joint 2, tip) <= L3+L4+L5)"
    if rp > hi:
        return (
            f"target {rp:.4g} m from the nearest hip-pitch joint (joint 2) position exceeds the "
            f"reach L3+L4+L5 = {hi:.4g} m ({dist_hip:.4g} m from the hip) {eq}"
        )
    if rm < lo:
        return (
            f"target {rm:.4g} m from either hip-pitch joint (joint 2) position is inside the "
            f"dead zone |L4+L5-L3| = {lo:.4g} m {eq}"
        )
    return (
        f"target {rp:.4g} m from the near joint-2 position (inside |L4+L5-L3| = {lo:.4g} m) and "
        f"{rm:.4g} m from the far one (beyond L3+L4+L5 = {hi:.4g} m) {eq}"
    )


def leg_ik_air_all(
    robot: Robot,
    leg: int,
    p_tip_P: Sequence[float] | np.ndarray,
    phi: float = 0.0,
    *,
    tol: float = 1e-9,
    theta1_default: float = 0.0,
) -> list[LegIKSolution]:
    """All closed-form solutions of the leg in the air (paper eqs. 26-34, re-derived).

    Parameters
    ----------
    robot, leg
        Robot description, leg 1..4.
    p_tip_P
        ``(3,)`` gripper tip ``A_l`` in the platform frame ``{P}`` (m).
    phi
        Gripper angle (rad); it is ``theta4`` (the tibia roll does not move the tip).
    tol
        Slack (m) on the reach conditions, so that points on the workspace boundary (up to
        rounding) are accepted; such points have a single (double) knee solution.
    theta1_default
        ``theta1`` (rad) used when the tip lies on the hip axis ``z_E`` (``x^2 + y^2 = 0``,
        eq. 27's condition), where ``theta1`` is arbitrary.

    Returns
    -------
    list of LegIKSolution
        In the order ``(hip, knee) = (+1, +1), (+1, -1), (-1, +1), (-1, -1)``, only the branches
        that exist.  On the reach boundary the two knee branches coincide (both are returned);
        on the hip axis only ``hip = +1`` is returned (both hip signs give the same set).

    Raises
    ------
    UnreachableError
        If no branch reaches the target; the reason names the violated condition (eq. 28).
    """
    geo = leg_geometry(robot, leg)
    p = _vec3(p_tip_P, "p_tip_P")
    if not math.isfinite(phi):
        raise InputError("phi", "must be a finite angle (rad)")
    d = geo.R_P_E.T @ (p - geo.hip_P)  # tip in the hip frame {E}
    rho0 = math.hypot(d[0], d[1])
    zeta = d[2]
    on_axis = rho0 <= 1e-12
    radii = {}
    sols: list[LegIKSolution] = []
    for hip in (1, -1):
        u = hip * rho0 - geo.L2
        r = math.hypot(u, zeta)
        radii[hip] = r
        if r > geo.reach_max + tol or r < geo.reach_min - tol:
            continue
        if on_axis and hip == -1:
            continue
        t1 = theta1_default if on_axis else math.atan2(hip * d[1], -hip * d[0])
        for knee in (1, -1):
            t2, t3 = planar_2r_ik(u, zeta, geo.L3, geo.Lb4, knee)
            q = wrap_angle(np.array([t1, t2, t3, phi]))
            sols.append(LegIKSolution(q, (hip, knee), geo.within_limits(q)))
    if not sols:
        reason = _air_reason(radii[1], radii[-1], float(np.linalg.norm(d)), geo)
        raise UnreachableError("p_tip_P", f"leg {leg}: {reason}")
    return sols


def leg_ik_air(
    robot: Robot,
    leg: int,
    p_tip_P: Sequence[float] | np.ndarray,
    phi: float = 0.0,
    branch: Branch | None = None,
    *,
    tol: float = 1e-9,
) -> np.ndarray:
    """One closed-form solution of the leg in the air.

    Parameters
    ----------
    robot, leg, p_tip_P, phi, tol
        As in :func:`leg_ik_air_all`.
    branch
        ``(hip, knee)`` to return that branch whatever the joint limits; ``None`` for the first
        branch (in :func:`leg_ik_air_all`'s order) within the joint limits.

    Returns
    -------
    numpy.ndarray
        ``(4,)`` joint angles (rad).

    Raises
    ------
    UnreachableError
        Target out of reach, the requested branch does not exist, or (``branch=None``) no
        branch lies within the joint limits.
    """
    if branch is not None:
        branch = _check_branch(branch)
    sols = leg_ik_air_all(robot, leg, p_tip_P, phi, tol=tol)
    if branch is not None:
        for s in sols:
            if s.branch == branch:
                return s.q
        have = ", ".join(str(s.branch) for s in sols)
        raise UnreachableError(
            "branch", f"leg {leg}: branch {branch} does not reach the target (existing: {have})"
        )
    for s in sols:
        if s.within_limits:
            return s.q
    raise UnreachableError(
        "p_tip_P",
        f"leg {leg}: target reachable only outside the joint limits (branches "
        + ", ".join(f"{s.branch} q={np.round(s.q, 3).tolist()}" for s in sols)
        + ")",
    )


def _check_branch(branch: Branch) -> Branch:
    try:
        hip, knee = (int(b) for b in branch)
    except (TypeError, ValueError):
        raise InputError("branch", "must be a pair (hip, knee) of +1/-1") from None
    if hip not in (1, -1) or knee not in (1, -1):
        raise InputError("branch", "must be a pair (hip, knee) of +1/-1")
    return hip, knee


def leg_ik_air_casadi(robot: Robot, leg: int, branch: Branch = (1, 1)) -> ca.Function:
    """Symbolic closed-form IK of one branch: ``(p_tip_P (3), phi) -> q (4)``.

    The closed form of :func:`leg_ik_air_all` (:func:`planar_2r_ik` on CasADi expressions),
    usable inside an NLP.  Outside the workspace ``sin(theta3)`` is clamped to [-1, 1] (the tip
    then points at the target); no check is made, so validate targets numerically first.  Not
    defined on the hip axis (``atan2(0, 0)``).

    Parameters
    ----------
    robot, leg
        As in :func:`leg_ik_air_all`.
    branch
        ``(hip, knee)`` signs.

    Returns
    -------
    casadi.Function
        ``ik_air_leg{leg}(p_tip_P, phi) -> q`` (m, rad).
    """
    hip, knee = _check_branch(branch)
    geo = leg_geometry(robot, leg)
    p = ca.SX.sym("p_tip_P", 3)
    phi = ca.SX.sym("phi")
    d = ca.DM(geo.R_P_E.T) @ (p - ca.DM(geo.hip_P))
    rho0 = ca.sqrt(d[0] ** 2 + d[1] ** 2)
    t1 = ca.atan2(hip * d[1], -hip * d[0])
    t2, t3 = planar_2r_ik(hip * rho0 - geo.L2, d[2], geo.L3, geo.Lb4, knee)
    return ca.Function(
        f"ik_air_leg{leg}", [p, phi], [ca.vertcat(t1, t2, t3, phi)], ["p_tip_P", "phi"], ["q"]
    )


# -------------------------------------------------------------- clinging leg (eqs. 11-25)
@dataclass(frozen=True)
class PlatformIKSolution:
    """A clinging-leg solution for a platform pose, with its consistency measures.

    Attributes
    ----------
    q
        ``(4,)`` joint angles (rad).
    branch
        Branch label (see the function that produced it).
    within_limits
        True if ``q`` respects ``robot.joint_limits``.
    position_error
        ``|P(q) - P_target|`` of the platform centre (m), from the DH chain.
    rotation_error
        Angle of ``^O R_P(q)^T ^O R_P,target`` (rad), from the DH chain.
    knee_error
        Distance (m) of the clinging knee ``A + (L4+L5) n`` from the torus the hip can put the
        knee on (compatibility condition 1; 0 for a consistent pose).
    plane_error
        Angle (rad) of the surface normal out of the leg plane (compatibility condition 2).
    """

    q: np.ndarray
    branch: int | tuple[int, ...]
    within_limits: bool
    position_error: float
    rotation_error: float
    knee_error: float = 0.0
    plane_error: float = 0.0

    @property
    def residual(self) -> float:
        """``max(position_error, rotation_error)`` (m or rad): 0 iff the pose is reproduced."""
        return max(self.position_error, self.rotation_error)

    def weighted_residual(self, orientation_weight: float = 0.3) -> float:
        """The least-squares merit of :func:`numerical_ik`: ``|[dp; w vec(dR)]|`` (m)."""
        fro = 2.0 * math.sqrt(2.0) * math.sin(0.5 * self.rotation_error)
        return math.hypot(self.position_error, orientation_weight * fro)


def _pose_errors(
    kin: LegKinematics, q: np.ndarray, p_A: np.ndarray, yaw_A: float, T: np.ndarray
) -> tuple[float, float]:
    T_q = np.array(kin.fk_clinging(q, p_A, yaw_A), dtype=float)
    return (
        float(np.linalg.norm(T_q[:3, 3] - T[:3, 3])),
        _rotation_angle_between(T_q[:3, :3], T[:3, :3]),
    )


def _theta4_from_rotation(
    geo: LegGeometry, R_O_P: np.ndarray, yaw_A: float, t1: float, t23: float
) -> float:
    """Least-squares ``theta4`` of ``Rz(yaw + theta4) Ry(-t23) Rz(t1 - beta) ~ R_O_P``."""
    K = _rz(-yaw_A) @ R_O_P @ _rz(geo.beta - t1) @ _ry(t23)
    return math.atan2(K[1, 0] - K[0, 1], K[0, 0] + K[1, 1])


def _platform_candidates(
    geo: LegGeometry, T: np.ndarray, p_A: np.ndarray, yaw_A: float, theta1_default: float
) -> list[tuple[int, np.ndarray, float, float]]:
    """Closed-form candidates ``(hip, q, knee_error, plane_error)`` for a platform pose."""
    R = T[:3, :3]
    R_O_E = R @ geo.R_P_E
    E_O = T[:3, 3] + R @ geo.hip_P
    knee_O = p_A + np.array([0.0, 0.0, geo.Lb4])
    b = R_O_E.T @ (knee_O - E_O)  # knee in {E}
    n = R_O_E.T @ np.array([0.0, 0.0, 1.0])  # surface normal in {E}
    rho0 = math.hypot(b[0], b[1])
    out = []
    for hip in (1, -1):
        u = hip * rho0 - geo.L2
        knee_err = abs(math.hypot(u, b[2]) - geo.L3)
        t2 = math.atan2(b[2], u)
        if rho0 > 1e-12:
            t1 = math.atan2(hip * b[1], -hip * b[0])
        else:  # knee on the hip axis: theta1 from the normal (leg plane must contain it)
            if hip == -1:
                continue
            # n_xy = s23 (c1, -s1): take s23 > 0, i.e. (c1, -s1) along n_xy
            t1 = math.atan2(-n[1], n[0]) if math.hypot(n[0], n[1]) > 1e-12 else theta1_default
        c1, s1 = math.cos(t1), math.sin(t1)
        radial = np.array([c1, -s1, 0.0])
        across = np.array([-s1, -c1, 0.0])  # radial x z_E, normal to the leg plane
        plane_err = math.asin(min(1.0, abs(float(n @ across))))
        t23 = math.atan2(float(n @ radial), float(n[2]))
        t4 = _theta4_from_rotation(geo, R, yaw_A, t1, t23)
        q = wrap_angle(np.array([t1, t2, t23 - t2, t4]))
        out.append((hip, q, knee_err, plane_err))
    return out


def platform_ik_all(
    robot: Robot,
    leg: int,
    T_O_P: np.ndarray | ca.DM,
    p_A: Sequence[float] | np.ndarray,
    yaw_A: float = 0.0,
    *,
    tol: float = 1e-9,
    strict: bool = True,
    theta1_default: float = 0.0,
) -> list[PlatformIKSolution]:
    """Inverse kinematics of a clinging leg for a general platform pose (eqs. 11-21, DH-derived).

    The clinging chain fixes the gripper frame at ``p_A`` with the tibia along the surface normal
    ``n = z_O`` (``^O R_A = Rz(yaw_A)``).  A pose ``^O T_P`` has 6 DOF and the leg 4, so a pose is
    reachable by the leg only if two compatibility conditions hold:

    1. the clinging knee ``K = p_A + (L4 + L5) n`` lies on the torus of points the hip can reach
       with coxa and femur: ``(sqrt(b_x^2 + b_y^2) -+ L2)^2 + b_z^2 = L3^2`` (``b`` = knee in
       ``{E}``);
    2. the surface normal lies in the leg plane spanned by ``(c1, -s1, 0)`` and ``z_E``.

    Then ``theta1, theta2`` follow from the knee, ``theta2 + theta3`` from the normal and
    ``theta4`` from the rotation about the normal (the paper instead prescribes
    ``(P_x, P_y, P_z, psi_P)``: see :func:`platform_ik_psi_all`).

    Parameters
    ----------
    robot, leg
        Robot description, leg 1..4.
    T_O_P
        ``(4, 4)`` platform pose in the surface frame ``{O}`` (m).
    p_A
        ``(3,)`` gripping point ``A_l`` in ``{O}`` (m).
    yaw_A
        Gripper frame's turn about the surface normal (rad), 0 in the paper.
    tol
        Tolerance (m and rad) on the compatibility residuals and on the reproduced pose.
    strict
        If True raise :class:`UnreachableError` when the pose is not reproduced within ``tol``;
        if False return the closed-form candidates with their residuals (``knee_error``,
        ``plane_error``, ``position_error``, ``rotation_error``) whatever they are.
    theta1_default
        ``theta1`` (rad) used when the knee and the normal are both on the hip axis.

    Returns
    -------
    list of PlatformIKSolution
        Branch label ``hip`` = +1/-1 (the sign of ``L2 + L3 c2``), best residual first.  For a
        consistent pose there is generically one solution (two if the knee is on the hip axis).

    Raises
    ------
    UnreachableError
        (``strict``) The pose violates condition 1 or 2; the reason gives the residuals.
    """
    geo, kin = _cached(robot, leg)
    T = _homog(T_O_P, "T_O_P")
    pA = _vec3(p_A, "p_A")
    if not math.isfinite(yaw_A):
        raise InputError("yaw_A", "must be a finite angle (rad)")
    sols = []
    for hip, q, k_err, p_err in _platform_candidates(geo, T, pA, yaw_A, theta1_default):
        pe, re = _pose_errors(kin, q, pA, yaw_A, T)
        sols.append(PlatformIKSolution(q, hip, geo.within_limits(q), pe, re, k_err, p_err))
    sols.sort(key=lambda s: s.residual)
    good = [s for s in sols if s.residual <= tol]
    if not strict:
        return sols
    if good:
        return good
    best = min(sols, key=lambda s: s.knee_error + s.plane_error)
    conds = []
    if best.knee_error > tol:
        conds.append(
            f"knee {best.knee_error:.3g} m off the hip's coxa-femur torus (reach condition, "
            f"eqs. 15-17)"
        )
    if best.plane_error > tol:
        conds.append(
            f"surface normal {math.degrees(best.plane_error):.3g} deg out of the leg plane "
            f"(orientation fixed by q, eqs. 23-25)"
        )
    if not conds:
        conds.append(f"pose residual {best.residual:.3g} above tol {tol:.1g}")
    raise UnreachableError(
        "T_O_P",
        f"leg {leg}: platform pose not reachable by a 4-DOF clinging leg: " + "; ".join(conds),
    )


def platform_ik(
    robot: Robot,
    leg: int,
    T_O_P: np.ndarray | ca.DM,
    p_A: Sequence[float] | np.ndarray,
    yaw_A: float = 0.0,
    *,
    tol: float = 1e-9,
    strict: bool = True,
    refine: bool = True,
) -> PlatformIKSolution:
    """The clinging-leg solution for a platform pose (see :func:`platform_ik_all`).

    Parameters
    ----------
    robot, leg, T_O_P, p_A, yaw_A, tol
        As in :func:`platform_ik_all`.
    strict
        True: raise :class:`UnreachableError` if the pose is not reachable by this leg.  False:
        return the best-effort solution with its residual (a least-squares refinement by
        :func:`numerical_ik` if ``refine``).
    refine
        With ``strict=False``, refine the closed form by damped least squares on the pose error.

    Returns
    -------
    PlatformIKSolution
        The within-limits solution of smallest residual (else the smallest residual).
    """
    sols = platform_ik_all(robot, leg, T_O_P, p_A, yaw_A, tol=tol, strict=strict)
    sols = sorted(sols, key=lambda s: (not s.within_limits, s.residual))
    best = sols[0]
    if strict or not refine or best.residual <= tol:
        return best
    res = numerical_ik(
        robot,
        leg,
        np.asarray(T_O_P, dtype=float),
        chain="clinging",
        p_A=p_A,
        yaw_A=yaw_A,
        q0=[s.q for s in sols],
        tol=tol,
        raise_on_failure=False,
    )
    if res.residual < best.weighted_residual():
        return PlatformIKSolution(
            res.q,
            best.branch,
            res.within_limits,
            res.position_error,
            res.rotation_error,
            best.knee_error,
            best.plane_error,
        )
    return best


def platform_ik_position_all(
    robot: Robot,
    leg: int,
    p_P_O: Sequence[float] | np.ndarray,
    theta1: float,
    p_A: Sequence[float] | np.ndarray,
    yaw_A: float = 0.0,
    *,
    tol: float = 1e-9,
) -> list[PlatformIKSolution]:
    """Clinging-leg IK for a platform *position* and a prescribed hip angle (eqs. 11-21, fixed).

    The paper's parameterisation: with ``theta1`` fixed (it sets ``psi_P``, eq. 24) the position
    of the platform centre fixes ``theta4`` (eq. 11), ``theta2`` (eq. 15) and ``theta3`` (eq. 18);
    the orientation ``(phi_P, theta_P)`` is then imposed by the leg (eqs. 23, 25).  With
    ``v = Rz(-yaw_A) (P - A - L5 n)``: ``X = +-sqrt(v_x^2 + v_y^2 - L1^2 s1^2)`` (eq. 13),
    ``theta4 = atan2(v_y, v_x) - atan2(L1 s1, X)``, ``Z = v_z - L4``, ``Lb2 = L2 + L1 c1``,
    ``c2 = (X^2 + Z^2 - L3^2 - Lb2^2) / (2 L3 Lb2)`` (eqs. 15-17) and
    ``theta3 = atan2(k1 Z - k2 X, k1 X + k2 Z)`` with ``k1 = L3 + Lb2 c2, k2 = Lb2 s2``.

    Parameters
    ----------
    robot, leg
        Robot description, leg 1..4.
    p_P_O
        ``(3,)`` platform centre in ``{O}`` (m).
    theta1
        Hip angle (rad).
    p_A, yaw_A
        Gripping point in ``{O}`` (m) and gripper yaw about the normal (rad).
    tol
        Slack on the existence conditions (m^2 for eq. 13, dimensionless on ``|c2| <= 1``).

    Returns
    -------
    list of PlatformIKSolution
        Branch ``(sign of X, sign of theta2)``; up to 4.  ``position_error`` is that of the
        platform centre; ``rotation_error`` is 0 (the orientation is an output, see
        :func:`platform_zyz`).

    Raises
    ------
    UnreachableError
        Eq. 13 (``v_x^2 + v_y^2 < L1^2 s1^2``) or eqs. 16/17 (``|c2| > 1``) violated, or
        ``L2 + L1 c1 = 0`` (joint 2 on the line hip-centre, eq. 15's denominator).
    """
    geo, kin = _cached(robot, leg)
    P = _vec3(p_P_O, "p_P_O")
    pA = _vec3(p_A, "p_A")
    for name, val in (("theta1", theta1), ("yaw_A", yaw_A)):
        if not math.isfinite(val):
            raise InputError(name, "must be a finite angle (rad)")
    v = _rz(-yaw_A) @ (P - pA - np.array([0.0, 0.0, geo.L5]))
    c1, s1 = math.cos(theta1), math.sin(theta1)
    h2 = v[0] ** 2 + v[1] ** 2 - (geo.L1 * s1) ** 2
    if h2 < -tol:
        raise UnreachableError(
            "p_P_O",
            f"leg {leg}: platform centre {math.sqrt(v[0] ** 2 + v[1] ** 2):.4g} m from the "
            f"tibia axis, less than L1|sin(theta1)| = {geo.L1 * abs(s1):.4g} m (eq. 13)",
        )
    Xa = math.sqrt(max(0.0, h2))
    Z = v[2] - geo.L4
    Lb2 = geo.L2 + geo.L1 * c1
    if abs(Lb2) < 1e-12:
        raise UnreachableError(
            "theta1", f"leg {leg}: L2 + L1 cos(theta1) = 0, eq. 15 undefined (joint 2 on x_E)"
        )
    c2 = (Xa**2 + Z**2 - geo.L3**2 - Lb2**2) / (2.0 * geo.L3 * Lb2)
    if abs(c2) > 1.0 + tol:
        r = math.hypot(Xa, Z)
        lo, hi = abs(geo.L3 - abs(Lb2)), geo.L3 + abs(Lb2)
        which = "16" if r > hi else "17"
        raise UnreachableError(
            "p_P_O",
            f"leg {leg}: platform centre {r:.4g} m from the knee in the leg plane, outside "
            f"[{lo:.4g}, {hi:.4g}] m = [|L3 - |Lb2||, L3 + |Lb2|], Lb2 = L2 + L1 c1 "
            f"(eq. {which}, corrected)",
        )
    c2 = min(1.0, max(-1.0, c2))
    sols = []
    for sx in (1, -1):
        X = sx * Xa
        t4 = math.atan2(v[1], v[0]) - math.atan2(geo.L1 * s1, X)
        for s2sign in (1, -1):
            s2 = s2sign * math.sqrt(max(0.0, 1.0 - c2 * c2))
            k1 = geo.L3 + Lb2 * c2
            k2 = Lb2 * s2
            t3 = math.atan2(k1 * Z - k2 * X, k1 * X + k2 * Z)
            q = wrap_angle(np.array([theta1, math.atan2(s2, c2), t3, t4]))
            T_q = np.array(kin.fk_clinging(q, pA, yaw_A), dtype=float)
            pe = float(np.linalg.norm(T_q[:3, 3] - P))
            sols.append(PlatformIKSolution(q, (sx, s2sign), geo.within_limits(q), pe, 0.0))
    return sols


def platform_ik_psi_all(
    robot: Robot,
    leg: int,
    p_P_O: Sequence[float] | np.ndarray,
    psi_P: float,
    p_A: Sequence[float] | np.ndarray,
    yaw_A: float = 0.0,
    *,
    tol: float = 1e-9,
) -> list[PlatformIKSolution]:
    """The paper's platform IK: given ``(P_x, P_y, P_z, psi_P)`` (eqs. 11-21 and 24, corrected).

    Eq. 24 is a tangent relation; from the DH chain ``psi_P = theta1 - beta_l`` modulo pi, so
    ``theta1 = psi_P + beta_l`` and ``psi_P + beta_l + pi`` are both tried
    (:func:`platform_ik_position_all` for each).  Note that ``psi_P`` is undefined at
    ``theta_P = 0`` (platform parallel to the surface, the nominal stance): prefer
    :func:`platform_ik` or :func:`platform_ik_position_all` there.

    Returns
    -------
    list of PlatformIKSolution
        Branch ``(k, sign of X, sign of theta2)`` with ``theta1 = psi_P + beta_l + k pi``.

    Raises
    ------
    UnreachableError
        If neither value of ``theta1`` gives a solution (the reason of the first is given).
    """
    geo = leg_geometry(robot, leg)
    sols: list[PlatformIKSolution] = []
    first: UnreachableError | None = None
    for k in (0, 1):
        t1 = float(wrap_angle(psi_P + geo.beta + k * math.pi))
        try:
            for s in platform_ik_position_all(robot, leg, p_P_O, t1, p_A, yaw_A, tol=tol):
                sols.append(
                    PlatformIKSolution(s.q, (k, *s.branch), s.within_limits, s.position_error, 0.0)
                )
        except UnreachableError as exc:
            first = first or exc
    if not sols:
        assert first is not None
        raise first
    return sols


def platform_zyz(robot: Robot, leg: int, q: Sequence[float], yaw_A: float = 0.0) -> np.ndarray:
    """Z-Y-Z Euler angles ``(phi_P, theta_P, psi_P)`` of a clinging platform (eqs. 22-25, fixed).

    From the DH chain ``^O R_P = Rz(yaw_A + theta4) Ry(-(theta2 + theta3)) Rz(theta1 - beta_l)``,
    i.e. ``cos(theta_P) = +cos(theta2 + theta3)`` (eq. 23 has a minus),
    ``tan(psi_P) = tan(theta1 - beta_l)`` (eq. 24), ``tan(phi_P) = tan(theta4 + yaw_A)``
    (eq. 25).  Returned on the branch ``theta_P`` in ``[0, pi]`` (as
    :func:`kamambare_ocp.spatial.zyz_angles`); singular (only ``phi_P + psi_P`` defined) at
    ``sin(theta2 + theta3) = 0``.

    Returns
    -------
    numpy.ndarray
        ``(3,)`` angles (rad), ``phi_P`` and ``psi_P`` wrapped to ``[-pi, pi)``.
    """
    geo = leg_geometry(robot, leg)
    qq = np.asarray(q, dtype=float).reshape(4)
    phi, theta, psi = qq[3] + yaw_A, -(qq[1] + qq[2]), qq[0] - geo.beta
    theta = float(wrap_angle(theta))
    if theta < 0.0:
        phi, theta, psi = phi + math.pi, -theta, psi + math.pi
    return np.array([float(wrap_angle(phi)), theta, float(wrap_angle(psi))])


# ------------------------------------------------ clinging pose for the initial guess (footholds)
@dataclass(frozen=True)
class ClingingIKSolution:
    """A foothold IK solution: tip exactly at the foothold, tibia as close to the normal as the
    platform pose allows.

    Attributes
    ----------
    q
        ``(4,)`` joint angles (rad).
    branch
        ``(hip, knee)`` of the underlying leg-in-the-air solution.
    within_limits
        True if ``q`` respects ``robot.joint_limits``.
    tibia_tilt
        Angle (rad) between the tibia (tip -> knee) and the surface normal: 0 in a true clinging
        pose.
    position_error, rotation_error
        Pose error of ``fk_clinging(q, p_A, yaw_A)`` against ``T_O_P`` (m, rad); both 0 iff the
        pose is consistent with the foothold (then ``q`` equals :func:`platform_ik`'s).
    """

    q: np.ndarray
    branch: Branch
    within_limits: bool
    tibia_tilt: float
    position_error: float
    rotation_error: float

    @property
    def exact(self) -> bool:
        """True if the clinging chain reproduces the platform pose to 1e-9."""
        return max(self.position_error, self.rotation_error) <= 1e-9


def leg_ik_clinging_all(
    robot: Robot,
    leg: int,
    T_O_P: np.ndarray | ca.DM,
    p_A: Sequence[float] | np.ndarray,
    yaw_A: float = 0.0,
    *,
    tol: float = 1e-9,
) -> list[ClingingIKSolution]:
    """Foothold IK of a leg for a given platform pose: tip at ``p_A``, tibia towards the normal.

    The tip position fixes ``theta1..theta3`` (closed form of :func:`leg_ik_air_all` with the
    foothold expressed in ``{P}``); the tibia direction is then what the geometry gives: it is
    exactly the surface normal only if the pose satisfies the compatibility conditions of
    :func:`platform_ik_all`, otherwise ``tibia_tilt`` reports the misalignment.  ``theta4`` is
    the least-squares turn about the tibia that best matches ``^O R_P`` (exact in a consistent
    pose).

    Parameters
    ----------
    robot, leg
        Robot description, leg 1..4.
    T_O_P
        ``(4, 4)`` platform pose in ``{O}``.
    p_A
        ``(3,)`` foothold in ``{O}`` (m), a point of the climbing surface.
    yaw_A
        Gripper yaw about the normal (rad).
    tol
        Reach slack (m), as in :func:`leg_ik_air_all`.

    Returns
    -------
    list of ClingingIKSolution
        Sorted by (outside the joint limits, tibia tilt).

    Raises
    ------
    UnreachableError
        The foothold is out of the leg's reach (eq. 28).
    """
    geo, kin = _cached(robot, leg)
    T = _homog(T_O_P, "T_O_P")
    pA = _vec3(p_A, "p_A")
    R = T[:3, :3]
    p_tip_P = R.T @ (pA - T[:3, 3])
    try:
        air = leg_ik_air_all(robot, leg, p_tip_P, 0.0, tol=tol)
    except UnreachableError as exc:
        raise UnreachableError("p_A", f"foothold: {exc.reason}") from None
    n_P = R.T @ np.array([0.0, 0.0, 1.0])
    n_E = geo.R_P_E.T @ n_P
    out = []
    for s in air:
        t1, t2, t3, _ = s.q
        c1, s1 = math.cos(t1), math.sin(t1)
        t23 = t2 + t3
        tib_E = math.sin(t23) * np.array([c1, -s1, 0.0]) + math.cos(t23) * np.array([0, 0, 1.0])
        tilt = math.acos(max(-1.0, min(1.0, float(tib_E @ n_E))))
        t4 = _theta4_from_rotation(geo, R, yaw_A, t1, t23)
        q = wrap_angle(np.array([t1, t2, t3, t4]))
        pe, re = _pose_errors(kin, q, pA, yaw_A, T)
        out.append(ClingingIKSolution(q, s.branch, geo.within_limits(q), tilt, pe, re))
    out.sort(key=lambda c: (not c.within_limits, c.tibia_tilt))
    return out


def leg_ik_clinging(
    robot: Robot,
    leg: int,
    T_O_P: np.ndarray | ca.DM,
    p_A: Sequence[float] | np.ndarray,
    yaw_A: float = 0.0,
    branch: Branch | None = None,
    *,
    tol: float = 1e-9,
    max_tibia_tilt: float | None = None,
) -> ClingingIKSolution:
    """The foothold IK used by the initial guess (see :func:`leg_ik_clinging_all`).

    Parameters
    ----------
    robot, leg, T_O_P, p_A, yaw_A, tol
        The foothold problem and the reach slack of :func:`leg_ik_clinging_all`.
    branch
        ``(hip, knee)``, or ``None`` for the within-limits branch with the smallest tibia tilt.
    max_tibia_tilt
        If given (rad), raise :class:`UnreachableError` when the chosen solution's tibia is
        further than this from the surface normal (``0`` + a small tolerance demands a true
        clinging pose).

    Returns
    -------
    ClingingIKSolution
    """
    if branch is not None:
        branch = _check_branch(branch)
    sols = leg_ik_clinging_all(robot, leg, T_O_P, p_A, yaw_A, tol=tol)
    if branch is not None:
        pick = [s for s in sols if s.branch == branch]
        if not pick:
            raise UnreachableError("branch", f"leg {leg}: branch {branch} does not reach p_A")
        best = pick[0]
    else:
        best = sols[0]
    if max_tibia_tilt is not None and best.tibia_tilt > max_tibia_tilt:
        raise UnreachableError(
            "T_O_P",
            f"leg {leg}: with the tip on the foothold the tibia is "
            f"{math.degrees(best.tibia_tilt):.3g} deg from the surface normal (allowed "
            f"{math.degrees(max_tibia_tilt):.3g} deg): the pose is not a clinging pose",
        )
    return best


# ------------------------------------------------------------------------------ numerical IK
@dataclass(frozen=True)
class NumericalIKResult:
    """Result of :func:`numerical_ik`.

    Attributes
    ----------
    q
        ``(4,)`` joint angles (rad) at the end of the returned run.
    residual
        Euclidean norm of the weighted residual vector at ``q``.
    position_error
        Position error (m) of the target point (tip in the air, platform centre clinging).
    rotation_error
        Orientation error angle (rad), 0 for position targets.
    iterations
        Levenberg-Marquardt iterations of the returned run.
    converged
        True if both errors are within ``tol``.
    within_limits
        True if ``q`` respects the joint limits.
    """

    q: np.ndarray
    residual: float
    position_error: float
    rotation_error: float
    iterations: int
    converged: bool
    within_limits: bool


class _ResidualFns:
    """CasADi residual/Jacobian Functions of one leg (built lazily)."""

    def __init__(self, kin: LegKinematics) -> None:
        self.kin = kin

    @cached_property
    def air_pos(self) -> ca.Function:
        q = ca.SX.sym("q", 4)
        t = ca.SX.sym("t", 3)
        r = self.kin.fk_air(q)[1] - t
        return ca.Function("r", [q, t], [r, ca.jacobian(r, q)])

    @cached_property
    def air_pose(self) -> ca.Function:
        q = ca.SX.sym("q", 4)
        t = ca.SX.sym("t", 12)  # position (3), rotation column-major (9)
        w = ca.SX.sym("w")
        T = self.kin.fk_air(q)[0]
        r = ca.vertcat(T[:3, 3] - t[:3], w * (ca.vec(T[:3, :3]) - t[3:]))
        return ca.Function("r", [q, t, w], [r, ca.jacobian(r, q)])

    @cached_property
    def clinging(self) -> ca.Function:
        q = ca.SX.sym("q", 4)
        t = ca.SX.sym("t", 12)
        w = ca.SX.sym("w")
        pA = ca.SX.sym("pA", 3)
        yaw = ca.SX.sym("yaw")
        T = self.kin.fk_clinging(q, pA, yaw)
        r = ca.vertcat(T[:3, 3] - t[:3], w * (ca.vec(T[:3, :3]) - t[3:]))
        return ca.Function("r", [q, t, w, pA, yaw], [r, ca.jacobian(r, q)])


_RESIDUAL_CACHE: dict[int, tuple[LegKinematics, _ResidualFns]] = {}


def _residual_fns(kin: LegKinematics) -> _ResidualFns:
    hit = _RESIDUAL_CACHE.get(id(kin))
    if hit is not None and hit[0] is kin:
        return hit[1]
    fns = _ResidualFns(kin)
    _RESIDUAL_CACHE[id(kin)] = (kin, fns)
    return fns


def _lm(
    fun: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    q0: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    periodic: np.ndarray,
    bounded: bool,
    max_iter: int,
    stop: Callable[[np.ndarray], bool],
) -> tuple[np.ndarray, np.ndarray, int]:
    """Projected Levenberg-Marquardt on ``0.5 |r(q)|^2``; returns ``q, r, iterations``."""

    def project(q: np.ndarray) -> np.ndarray:
        q = np.where(periodic, wrap_angle(q), q)
        if bounded:
            q = np.where(periodic, q, np.clip(q, lo, hi))
        else:
            q = wrap_angle(q)
        return q

    q = project(np.array(q0, dtype=float))
    r, J = fun(q)
    cost = float(r @ r)
    lam = 1e-3
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007
        if stop(r):
            break
        g = J.T @ r
        H = J.T @ J
        D = np.diag(np.maximum(np.diag(H), 1e-9))
        improved = False
        for _ in range(12):
            try:
                step = -np.linalg.solve(H + lam * D, g)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            qn = project(q + step)
            rn, Jn = fun(qn)
            cn = float(rn @ rn)
            if cn < cost:
                q, r, J, cost = qn, rn, Jn, cn
                lam = max(lam / 3.0, 1e-12)
                improved = True
                break
            lam *= 4.0
        if not improved or np.linalg.norm(g) < 1e-16:
            break
    return q, r, it


def numerical_ik(
    robot: Robot,
    leg: int,
    target: Sequence[float] | np.ndarray | ca.DM,
    *,
    chain: str = "air",
    p_A: Sequence[float] | np.ndarray | None = None,
    yaw_A: float = 0.0,
    phi: float | None = None,
    q0: np.ndarray | Sequence[np.ndarray] | None = None,
    orientation_weight: float = 0.3,
    tol: float = 1e-9,
    max_iter: int = 100,
    limits: str = "prefer",
    raise_on_failure: bool = True,
) -> NumericalIKResult:
    """Damped least-squares (Levenberg-Marquardt) IK for targets without a closed form.

    Parameters
    ----------
    robot, leg
        Robot description, leg 1..4.
    target
        ``chain="air"``: the tip position ``(3,)`` in ``{P}`` or a full tip pose ``^P T_A``
        ``(4, 4)``; ``chain="clinging"``: the platform pose ``^O T_P`` ``(4, 4)``.
    chain
        ``"air"`` (leg in the air, :attr:`LegKinematics.fk_air`) or ``"clinging"``
        (:attr:`LegKinematics.fk_clinging`).
    p_A, yaw_A
        Foothold in ``{O}`` (m) and gripper yaw (rad), for ``chain="clinging"``.
    phi
        For a position target in the air: ``theta4`` (rad); the tip does not depend on it.
        ``None`` keeps ``theta4`` of the start point.
    q0
        ``(4,)`` start point, or a list of them; ``None`` uses closed-form candidates (when
        available) and a fixed set of configurations.
    orientation_weight
        Length (m) that scales the rotation residual ``R(q) - R_target`` against the position
        residual.
    tol
        Convergence tolerance on the position error (m) and the rotation angle (rad).
    max_iter
        Iterations per start point.
    limits
        ``"enforce"`` (box-projected iterations only), ``"prefer"`` (try within the limits, then
        without) or ``"ignore"``.  Joints whose range spans 2 pi are periodic.
    raise_on_failure
        Raise :class:`UnreachableError` if no start converges; otherwise return the best.

    Returns
    -------
    NumericalIKResult
        The converged solution (within the limits if possible) of smallest residual.

    Raises
    ------
    UnreachableError
        The residual stays above ``tol`` from every start point.
    """
    geo, kin = _cached(robot, leg)
    if chain not in ("air", "clinging"):
        raise InputError("chain", "must be 'air' or 'clinging'")
    if limits not in ("enforce", "prefer", "ignore"):
        raise InputError("limits", "must be 'enforce', 'prefer' or 'ignore'")
    tgt = np.asarray(target, dtype=float)
    w = float(orientation_weight)
    is_pose = tgt.shape == (4, 4)
    fns = _residual_fns(kin)
    fun, closed = _ik_residual(robot, leg, fns, tgt, chain, p_A, yaw_A, w, seeded=q0 is None)
    seeds = _ik_start_points(geo, q0, closed, None if is_pose else phi)
    lo, hi = geo.limits[:, 0], geo.limits[:, 1]
    periodic = (hi - lo) >= 2.0 * math.pi - _LIMIT_EPS

    def stop(r: np.ndarray) -> bool:
        pe, re = _ik_errors(r, w)
        return pe <= 0.1 * tol and re <= 0.1 * tol

    passes = {"enforce": (True,), "prefer": (True, False), "ignore": (False,)}[limits]
    best: NumericalIKResult | None = None
    for bounded in passes:
        for s in seeds:
            q, r, it = _lm(fun, s, lo, hi, periodic, bounded, max_iter, stop)
            if not is_pose and phi is not None:
                q = q.copy()
                q[3] = float(wrap_angle(phi))
            pe, re = _ik_errors(r, w)
            res = NumericalIKResult(
                q=q,
                residual=float(np.linalg.norm(r)),
                position_error=pe,
                rotation_error=re,
                iterations=it,
                converged=pe <= tol and re <= tol,
                within_limits=geo.within_limits(q),
            )
            if best is None or _better(res, best):
                best = res
        if best is not None and best.converged and best.within_limits:
            break
    assert best is not None
    if not best.converged and raise_on_failure:
        where = " within the joint limits" if limits == "enforce" else ""
        raise UnreachableError(
            "target",
            f"leg {leg}: least-squares residual stays above tol {tol:.1g}{where} from "
            f"{len(seeds)} start points (best: position error {best.position_error:.3g} m, "
            f"rotation error {math.degrees(best.rotation_error):.3g} deg)",
        )
    return best


_Residual = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


def _ik_residual(
    robot: Robot,
    leg: int,
    fns: Any,
    tgt: np.ndarray,
    chain: str,
    p_A: Sequence[float] | np.ndarray | None,
    yaw_A: float,
    w: float,
    *,
    seeded: bool,
) -> tuple[_Residual, list[np.ndarray]]:
    """The residual ``q -> (r, dr/dq)`` of :func:`numerical_ik`'s target and, if ``seeded``,
    the closed-form solutions that seed it (none where no closed form reaches the target)."""
    seeds: list[np.ndarray] = []

    def closed_forms(solve: Callable[[], Sequence[Any]]) -> None:
        if not seeded:
            return
        try:
            seeds.extend(s.q for s in solve())
        except UnreachableError:
            pass

    if chain == "clinging":
        if tgt.shape != (4, 4):
            raise InputError("target", "a clinging target is the platform pose T_O_P (4x4)")
        if p_A is None:
            raise InputError("p_A", "required for chain='clinging'")
        T = _homog(tgt, "target")
        pA = _vec3(p_A, "p_A")
        tvec = np.concatenate([T[:3, 3], T[:3, :3].reshape(-1, order="F")])
        closed_forms(lambda: leg_ik_clinging_all(robot, leg, T, pA, yaw_A))
        if seeded:
            seeds += [s.q for s in platform_ik_all(robot, leg, T, pA, yaw_A, strict=False)]
        return _as_numpy(lambda q: fns.clinging(q, tvec, w, pA, yaw_A)), seeds
    if tgt.shape == (4, 4):
        T = _homog(tgt, "target")
        tvec = np.concatenate([T[:3, 3], T[:3, :3].reshape(-1, order="F")])
        closed_forms(lambda: leg_ik_air_all(robot, leg, T[:3, 3]))
        return _as_numpy(lambda q: fns.air_pose(q, tvec, w)), seeds
    tpos = _vec3(tgt, "target")
    closed_forms(lambda: leg_ik_air_all(robot, leg, tpos))
    return _as_numpy(lambda q: fns.air_pos(q, tpos)), seeds


def _as_numpy(f: Callable[[np.ndarray], Any]) -> _Residual:
    """``f``'s CasADi outputs ``(r, J)`` as a flat residual and a matrix."""

    def fun(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r, J = f(q)
        return np.array(r, dtype=float).ravel(), np.array(J, dtype=float)

    return fun


def _ik_start_points(
    geo: Any,
    q0: np.ndarray | Sequence[np.ndarray] | None,
    closed: list[np.ndarray],
    phi: float | None,
) -> list[np.ndarray]:
    """Start points of :func:`numerical_ik`: ``q0`` (validated), or the closed-form solutions,
    zero, the middle of the joint ranges and six fixed pseudo-random points; ``theta4 = phi``
    when given (a position target)."""
    if q0 is not None:
        arr = np.asarray(q0, dtype=float)
        seeds = [arr] if arr.ndim == 1 else list(arr)
        for s in seeds:
            if s.shape != (4,) or not np.all(np.isfinite(s)):
                raise InputError("q0", "each start point must be 4 finite angles (rad)")
    else:
        seeds = [*closed, np.zeros(4), geo.limits.mean(axis=1)]
        rng = np.random.default_rng(12345)
        for _ in range(6):
            seeds.append(rng.uniform(geo.limits[:, 0], geo.limits[:, 1]))
    if phi is not None:
        seeds = [np.array([s[0], s[1], s[2], phi]) for s in seeds]
    return seeds


def _ik_errors(r: np.ndarray, w: float) -> tuple[float, float]:
    """Position error (m) and rotation angle (rad) of a residual (rotation scaled by ``w``)."""
    pe = float(np.linalg.norm(r[:3]))
    if r.shape[0] == 3:
        return pe, 0.0
    f = np.linalg.norm(r[3:]) / max(w, 1e-300) / (2.0 * math.sqrt(2.0))
    return pe, 2.0 * math.asin(min(1.0, f))


def _better(a: NumericalIKResult, b: NumericalIKResult) -> bool:
    ka = (not a.converged, not a.within_limits, a.residual)
    kb = (not b.converged, not b.within_limits, b.residual)
    return ka < kb


__all__ = [
    "Branch",
    "ClingingIKSolution",
    "LegGeometry",
    "LegIKSolution",
    "NumericalIKResult",
    "PlatformIKSolution",
    "leg_geometry",
    "leg_ik_air",
    "leg_ik_air_all",
    "leg_ik_air_casadi",
    "leg_ik_clinging",
    "leg_ik_clinging_all",
    "numerical_ik",
    "platform_ik",
    "platform_ik_all",
    "platform_ik_position_all",
    "platform_ik_psi_all",
    "planar_2r_ik",
    "planar_2r_sin3",
    "platform_zyz",
    "wrap_angle",
]

"""Workspaces of Kamambare I (Potts & da Cruz 2011, sections 2.5-2.7, eqs. 13, 16, 17, 28, 35).

Derived again from the DH chain of Table 1 (:mod:`kamambare_ocp.kinematics`); the corrections of
the paper's conditions are listed in docs/singularities.md.

Leg in the air (eq. 28 corrected, Fig. 5)
    For a fixed hip angle theta1 the leg moves in the plane through the hip axis z_E; in it the
    tip has coordinates ``(rho, zeta)`` (:func:`kamambare_ocp.singularity.leg_planar_coordinates`)
    with ``(rho - L2, zeta) = L3 e(theta2) + Lb4 (s23, -c23)``: a planar 2R arm (lengths L3 and
    Lb4 = L4 + L5) whose base, joint 2 (D), is ``L2`` from the hip axis.  Without joint limits
    the section ``S`` is the annulus ``|Lb4 - L3| <= |(rho - L2, zeta)| <= L3 + Lb4``; the joint
    limits cut it with arcs of ``theta2 = const`` (radius Lb4 about the knee) and
    ``theta3 = const`` (radius ``sqrt(L3^2 + Lb4^2 + 2 L3 Lb4 s3)`` about D).  The workspace in
    {P} is ``{E + Rz(beta) (-rho c1, rho s1, zeta) : (rho, zeta) in S, theta1 in its range}``, a
    solid of revolution about z_E (a sector of one when theta1 is limited).

Platform (eqs. 13, 16, 17, 35, Fig. 4)
    With two legs clinging the platform stays parallel to the surface (mobility analysis), so
    each clinging leg has ``theta2 = -theta3``: the hip is ``L4 + L5 + L3 s3`` above the
    foothold and ``|rho_c|``, ``rho_c = L2 + L3 c3``, from the tibia axis, and the platform centre
    is ``L1`` further along ``x_E``, which makes the angle theta1 with the coxa.  Hence leg l
    alone admits the centres with height ``z = L4 + L5 + L3 s3`` above its foothold and horizontal
    distance ``h`` from the foothold normal with

        ``h^2 = rho_c^2 + L1^2 + 2 rho_c L1 cos(theta1)``,  theta1 in its range,

    the corrected eqs. 16-17 (``(L1 - |rho_c|)^2 <= h^2 <= (L1 + |rho_c|)^2`` without limits).
    Eq. 35 intersects these sets over the clinging legs (:attr:`PlatformWorkspace.slices`).  The
    legs also share one rigid platform: the exact closed-chain set is the 2-D surface of
    four-bar coupler curves in :attr:`PlatformWorkspace.closed_chain` (two legs only).

The membership tests are exact (closed-form inverse kinematics of the sections); boundary curves
are analytic curves sampled with spacing <= ``resolution`` and cut where they leave the boundary
by bisection on the curve parameter.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from .kinematics import LegKinematics, hip_position_in_platform
from .planar import planar_2r_ik, planar_2r_sin3
from .robot import Robot

TWO_PI = 2.0 * math.pi
#: Offset of the two probe points used to classify a candidate point as boundary, m.
PROBE = 1e-9
#: Bisection tolerance on a curve parameter where a boundary piece ends, rad.
CUT_TOL = 1e-12


# ---------------------------------------------------------------------------------------------
# joint ranges
# ---------------------------------------------------------------------------------------------
def joint_ranges(robot: Robot, use_joint_limits: bool = True) -> list[tuple[float, float] | None]:
    """Ranges of theta1..theta4 (rad); ``None`` = unlimited (a full turn)."""
    if not use_joint_limits:
        return [None, None, None, None]
    out: list[tuple[float, float] | None] = []
    for lo, hi in robot.joint_limits.as_list():
        out.append(None if hi - lo >= TWO_PI - 1e-12 else (float(lo), float(hi)))
    return out


def in_range(theta: np.ndarray, rng: tuple[float, float] | None, tol: float = 0.0) -> np.ndarray:
    """Whether ``theta + 2 pi k`` lies in ``rng`` (within ``tol`` rad) for some integer k."""
    theta = np.asarray(theta, dtype=float)
    if rng is None:
        return np.ones(theta.shape, dtype=bool)
    lo, hi = rng
    width = hi - lo + 2.0 * tol
    if width >= TWO_PI:
        return np.isfinite(theta)
    return np.mod(theta - (lo - tol), TWO_PI) <= width


def _wrap_into(theta: float, rng: tuple[float, float] | None) -> float:
    """``theta + 2 pi k`` inside ``rng`` if one is, else theta wrapped to (-pi, pi]."""
    if rng is not None:
        for k in range(-2, 3):
            t = theta + TWO_PI * k
            if rng[0] <= t <= rng[1]:
                return t
    return math.atan2(math.sin(theta), math.cos(theta))


def _wrap_into_arr(theta: np.ndarray, rng: tuple[float, float] | None) -> np.ndarray:
    """Vectorised :func:`_wrap_into`."""
    theta = np.arctan2(np.sin(theta), np.cos(theta))
    if rng is None:
        return theta
    out = theta.copy()
    for k in (-1, 1):
        alt = theta + TWO_PI * k
        move = ~in_range_strict(out, rng) & (alt >= rng[0]) & (alt <= rng[1])
        out = np.where(move, alt, out)
    return out


def in_range_strict(theta: np.ndarray, rng: tuple[float, float]) -> np.ndarray:
    """Whether theta itself (no 2 pi shift) lies in ``rng``."""
    return (theta >= rng[0]) & (theta <= rng[1])


def _angle_points(rng: tuple[float, float] | None, value: float) -> bool:
    """Whether the angle ``value`` (mod 2 pi) is strictly inside ``rng``."""
    if rng is None:
        return True
    for k in range(-2, 3):
        t = value + TWO_PI * k
        if rng[0] < t < rng[1]:
            return True
    return False


# ---------------------------------------------------------------------------------------------
# boundary extraction from analytic candidate curves
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class BoundaryCurve:
    """A piece of a workspace boundary on one analytic bound, in a 2-D section.

    Attributes
    ----------
    kind
        Which bound is active, in words (e.g. ``"theta2 = max"``, ``"theta3 = -pi/2 (folded)"``).
    joint
        The joint held at a fixed value on this bound (``"theta1"``..``"theta3"``).
    value
        That joint's value, rad.
    t
        (n,) the curve parameter (another joint angle, rad) at the points.
    points
        (n, 2) section coordinates of the points, m.
    center, radius
        Circle of the bound when it is one (m), else ``None``.
    """

    kind: str
    joint: str
    value: float
    t: np.ndarray
    points: np.ndarray
    center: np.ndarray | None = None
    radius: float | None = None


@dataclass
class _Candidate:
    kind: str
    joint: str
    value: float
    fn: Callable[[np.ndarray], np.ndarray]
    t0: float
    t1: float
    speed: float
    center: np.ndarray | None = None
    radius: float | None = None


def _normals(c: _Candidate, t: np.ndarray) -> np.ndarray:
    h = 1e-7
    d = c.fn(t + h) - c.fn(t - h)
    n = np.stack([-d[:, 1], d[:, 0]], axis=1)
    nn = np.linalg.norm(n, axis=1, keepdims=True)
    return n / np.where(nn > 0, nn, 1.0)


Predicate = Callable[[np.ndarray], np.ndarray]


def _is_boundary(
    c: _Candidate, t: np.ndarray, inside: Predicate, domain: Predicate | None = None
) -> np.ndarray:
    p = c.fn(t)
    n = _normals(c, t)
    flag = inside(p + PROBE * n) != inside(p - PROBE * n)
    return flag if domain is None else flag & domain(p)


def _bisect(
    c: _Candidate,
    inside: Predicate,
    t_in: np.ndarray,
    t_out: np.ndarray,
    domain: Predicate | None = None,
) -> np.ndarray:
    """Last parameters on the boundary between ``t_in`` (on it) and ``t_out`` (off it), for all
    the cut points of one curve at once (vectorised bisection to :data:`CUT_TOL`)."""
    a = np.asarray(t_in, dtype=float).copy()
    b = np.asarray(t_out, dtype=float).copy()
    if a.size == 0:
        return a
    for _ in range(200):
        if np.max(np.abs(b - a)) <= CUT_TOL:
            break
        m = 0.5 * (a + b)
        on = _is_boundary(c, m, inside, domain)
        a = np.where(on, m, a)
        b = np.where(on, b, m)
    return a


def _true_runs(flag: np.ndarray) -> list[tuple[int, int]]:
    """Maximal runs of consecutive True entries of ``flag`` (n,) bool, as inclusive ``(i, j)``."""
    n = len(flag)
    runs = []
    i = 0
    while i < n:
        if not flag[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and flag[j + 1]:
            j += 1
        runs.append((i, j))
        i = j + 1
    return runs


def _extract(
    cands: list[_Candidate], inside: Predicate, resolution: float, domain: Predicate | None = None
) -> list[BoundaryCurve]:
    """The pieces of the candidate curves that lie on the boundary of ``{inside}`` (and in
    ``{domain}`` when given)."""
    out: list[BoundaryCurve] = []
    for c in cands:
        if c.t1 <= c.t0 or c.speed <= 0.0:
            continue
        n = max(3, math.ceil((c.t1 - c.t0) * c.speed / resolution) + 1)
        t = np.linspace(c.t0, c.t1, n)
        runs = _true_runs(_is_boundary(c, t, inside, domain))
        starts = [(k, i) for k, (i, _) in enumerate(runs) if i > 0]
        ends = [(k, j) for k, (_, j) in enumerate(runs) if j < n - 1]
        cut_in = np.array([t[i] for _, i in starts] + [t[j] for _, j in ends])
        cut_out = np.array([t[i - 1] for _, i in starts] + [t[j + 1] for _, j in ends])
        cuts = _bisect(c, inside, cut_in, cut_out, domain)
        first = {k: cuts[m] for m, (k, _) in enumerate(starts)}
        last = {k: cuts[len(starts) + m] for m, (k, _) in enumerate(ends)}
        for k, (i, j) in enumerate(runs):
            ts = list(t[i : j + 1])
            if k in first:
                ts.insert(0, first[k])
            if k in last:
                ts.append(last[k])
            tt = np.array(sorted(set(ts)))
            if tt.size >= 2:
                out.append(
                    BoundaryCurve(c.kind, c.joint, c.value, tt, c.fn(tt), c.center, c.radius)
                )
    return out


def _stack_curves(curves: list[BoundaryCurve]) -> tuple[np.ndarray, np.ndarray]:
    """The points (M, 2) of all ``curves`` (section coordinates, m) and their curve index (M,)."""
    if not curves:
        return np.zeros((0, 2)), np.zeros(0, dtype=int)
    pts = np.concatenate([c.points for c in curves])
    ids = np.concatenate([np.full(len(c.points), i) for i, c in enumerate(curves)])
    return pts, ids


def _write_curves_csv(path: Path, curves: list[BoundaryCurve], cols: tuple[str, str]) -> Path:
    """Write ``curves`` to the CSV file ``path``, a row a point; ``cols`` names the two section
    coordinates (m).  Returns ``path``."""
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["curve", "kind", "joint", "joint_value_rad", "t_rad", *cols])
        for i, c in enumerate(curves):
            for t, (a, b) in zip(c.t, c.points, strict=True):
                w.writerow(
                    [i, c.kind, c.joint, f"{c.value:.12g}", f"{t:.12g}", f"{a:.12g}", f"{b:.12g}"]
                )
    return path


def _circle_fn(center: np.ndarray, radius: float) -> Callable[[np.ndarray], np.ndarray]:
    def fn(t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        return np.stack([center[0] + radius * np.cos(t), center[1] + radius * np.sin(t)], axis=1)

    return fn


# ---------------------------------------------------------------------------------------------
# numerical inverse kinematics (independent of the closed forms; used to verify them)
# ---------------------------------------------------------------------------------------------
class LeastSquaresIK:
    """``min_x 0.5 |r(x; p)|^2`` subject to ``lb <= x <= ub``: Ipopt from several seeds, then a
    Gauss-Newton polish.

    Parameters
    ----------
    x, p
        CasADi symbols of the unknowns (n,) and of the parameters.
    r
        Residual expression (m,) in ``x`` and ``p``.
    lb, ub
        Bounds of ``x`` (n,).
    """

    def __init__(self, x: ca.SX, p: ca.SX, r: ca.SX, lb: np.ndarray, ub: np.ndarray) -> None:
        self.lb = np.asarray(lb, dtype=float)
        self.ub = np.asarray(ub, dtype=float)
        opts = {
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.sb": "yes",
            "ipopt.tol": 1e-16,
            "ipopt.acceptable_tol": 1e-14,
            "ipopt.max_iter": 300,
        }
        self.solver = ca.nlpsol("ik", "ipopt", {"x": x, "p": p, "f": 0.5 * ca.sumsqr(r)}, opts)
        self.res = ca.Function("r", [x, p], [r, ca.jacobian(r, x)])

    def polish(self, x: np.ndarray, p: np.ndarray, iters: int = 30) -> tuple[np.ndarray, float]:
        """Gauss-Newton steps kept inside the bounds while they reduce ``|r|``."""
        r, J = (np.array(v, dtype=float) for v in self.res(x, p))
        nr = float(np.linalg.norm(r))
        for _ in range(iters):
            dx = np.linalg.lstsq(J, -r.ravel(), rcond=None)[0]
            xn = np.clip(x + dx, self.lb, self.ub)
            rn, Jn = (np.array(v, dtype=float) for v in self.res(xn, p))
            nn = float(np.linalg.norm(rn))
            if nn >= nr:
                break
            x, r, J, nr = xn, rn, Jn, nn
        return x, nr

    def solve(
        self, p: np.ndarray, seeds: np.ndarray, stop_below: float = 0.0
    ) -> tuple[np.ndarray, float]:
        """Best ``(x, |r|)`` over the seeds (m, n); stops early once ``|r| < stop_below``."""
        best_x, best = np.asarray(seeds[0], dtype=float), math.inf
        for x0 in np.atleast_2d(seeds):
            sol = self.solver(x0=np.clip(x0, self.lb, self.ub), p=p, lbx=self.lb, ubx=self.ub)
            x = np.array(sol["x"], dtype=float).ravel()
            x, nr = self.polish(x, p)
            if nr < best:
                best_x, best = x, nr
            if best < stop_below:
                break
        return best_x, best


def seed_grid(ranges: list[tuple[float, float]], per_joint: int) -> np.ndarray:
    """IK seeds: a grid of ``per_joint`` interior values per range -> (per_joint^n, n), rad."""
    axes = [np.linspace(lo, hi, per_joint + 2)[1:-1] for lo, hi in ranges]
    return np.array(np.meshgrid(*axes, indexing="ij")).reshape(len(ranges), -1).T


def leg_air_ik(robot: Robot, leg: int, use_joint_limits: bool = True) -> LeastSquaresIK:
    """Numerical IK of the tip in {P}: unknowns ``theta1..theta3`` (theta4 does not move the tip),
    parameter the target (3,) in {P}, residual ``p_tip - target`` (m)."""
    kin = LegKinematics(robot, leg)
    x = ca.SX.sym("x", 3)
    p = ca.SX.sym("p", 3)
    r = kin.fk_air(ca.vertcat(x, 0))[1] - p
    rng = [
        rr if rr is not None else (-math.pi, math.pi)
        for rr in joint_ranges(robot, use_joint_limits)[:3]
    ]
    if not use_joint_limits:
        rng = [(-TWO_PI, TWO_PI)] * 3
    return LeastSquaresIK(x, p, r, [a for a, _ in rng], [b for _, b in rng])


def leg_air_ik_seeds(robot: Robot, use_joint_limits: bool = True, per_joint: int = 3) -> np.ndarray:
    """A grid of seeds (per_joint^3, 3) inside the joint ranges."""
    rng = joint_ranges(robot, use_joint_limits)[:3]
    return seed_grid([r if r is not None else (-math.pi, math.pi) for r in rng], per_joint)


def platform_leg_ik(robot: Robot, leg: int, use_joint_limits: bool = True) -> LeastSquaresIK:
    """Numerical IK of a clinging leg holding the platform parallel to the surface, free yaw.

    Unknowns ``q`` (4,), parameters ``[P_target (3), p_A (3)]`` in {O}; residual
    ``[P(q) - P_target; L1 z_P,x; L1 z_P,y]`` (m) from :attr:`LegKinematics.fk_clinging`.
    """
    kin = LegKinematics(robot, leg)
    x = ca.SX.sym("x", 4)
    p = ca.SX.sym("p", 6)
    T = kin.fk_clinging(x, p[3:], 0)
    L1 = robot.L["L1"]
    r = ca.vertcat(T[:3, 3] - p[:3], L1 * T[0, 2], L1 * T[1, 2])
    rng = joint_ranges(robot, use_joint_limits)
    bounds = [rr if rr is not None else (-TWO_PI, TWO_PI) for rr in rng]
    return LeastSquaresIK(x, p, r, [a for a, _ in bounds], [b for _, b in bounds])


# ---------------------------------------------------------------------------------------------
# leg in the air
# ---------------------------------------------------------------------------------------------
def _leg_lengths(robot: Robot) -> tuple[float, float, float]:
    L = robot.L
    return L["L2"], L["L3"], L["L4"] + L["L5"]


def leg_section_contains(
    robot: Robot,
    rho: np.ndarray,
    zeta: np.ndarray,
    use_joint_limits: bool = True,
    tol: float = 0.0,
) -> np.ndarray:
    """Exact test of ``(rho, zeta)`` (m) against the leg-plane section S (theta2, theta3 ranges).

    ``tol`` widens the joint ranges (rad) and the reach (in units of ``s3``).
    """
    L2, L3, Lb4 = _leg_lengths(robot)
    rng = joint_ranges(robot, use_joint_limits)
    u = np.asarray(rho, dtype=float) - L2
    w = np.asarray(zeta, dtype=float)
    s3 = planar_2r_sin3(u, w, L3, Lb4)
    reach = (s3 >= -1.0 - tol) & (s3 <= 1.0 + tol)
    ok = np.zeros(u.shape, dtype=bool)
    for knee in (1, -1):
        th2, th3 = planar_2r_ik(u, w, L3, Lb4, knee)
        ok |= reach & in_range(th3, rng[2], tol) & in_range(th2, rng[1], tol)
    return ok


def leg_section_ik(robot: Robot, rho: float, zeta: float) -> list[tuple[float, float]]:
    """Closed-form ``(theta2, theta3)`` solutions reaching the leg-plane point ``(rho, zeta)``.

    Parameters
    ----------
    robot
        The robot description.
    rho, zeta
        Leg-plane coordinates of the tip (m), see the module docstring.

    Returns
    -------
    list of tuple
        The knee branches ``cos(theta3) >= 0`` and ``<= 0`` (rad, in ``[-pi, pi]``) of
        :func:`kamambare_ocp.planar.planar_2r_ik`; empty when the point is out of reach
        (``|sin(theta3)| > 1 + 1e-12``).
    """
    L2, L3, Lb4 = _leg_lengths(robot)
    u = rho - L2
    if abs(planar_2r_sin3(u, zeta, L3, Lb4)) > 1.0 + 1e-12:
        return []
    out = []
    for knee in (1, -1):
        th2, th3 = planar_2r_ik(u, zeta, L3, Lb4, knee)
        out.append((float(th2), float(th3)))
    return out


def eq28_corrected(robot: Robot, r: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Eq. 28 corrected (no joint limits): reachable iff for ``sigma = +1`` or ``-1``
    ``(Lb4 - L3)^2 <= (r - sigma L2)^2 + z^2 <= (Lb4 + L3)^2``, with ``r = sqrt(x^2 + y^2)``
    the tip's distance from the hip axis and ``z = z_AE`` (m)."""
    L2, L3, Lb4 = _leg_lengths(robot)
    ok = np.zeros(np.shape(r), dtype=bool)
    for sg in (1.0, -1.0):
        d2 = (np.asarray(r) - sg * L2) ** 2 + np.asarray(z) ** 2
        ok |= (d2 >= (Lb4 - L3) ** 2) & (d2 <= (Lb4 + L3) ** 2)
    return ok


def paper_eq28(robot: Robot, r: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Eq. 28 as printed: ``(Lb4 + L3)^2 <= (r - L2)^2 + z^2 <= (Lb4 - L3)^2`` (never true)."""
    L2, L3, Lb4 = _leg_lengths(robot)
    d2 = (np.asarray(r) - L2) ** 2 + np.asarray(z) ** 2
    return (d2 >= (Lb4 + L3) ** 2) & (d2 <= (Lb4 - L3) ** 2)


def paper_eq34(robot: Robot, r: np.ndarray) -> np.ndarray:
    """Eq. 34 as printed: ``x^2 + y^2 >= L2^2`` (not necessary: the tip reaches the hip axis)."""
    return np.asarray(r) ** 2 >= robot.L["L2"] ** 2


def _leg_candidates(robot: Robot, use_joint_limits: bool) -> list[_Candidate]:
    L2, L3, Lb4 = _leg_lengths(robot)
    rng = joint_ranges(robot, use_joint_limits)
    D = np.array([L2, 0.0])
    r2 = rng[1] if rng[1] is not None else (-math.pi, math.pi)
    r3 = rng[2] if rng[2] is not None else (-math.pi, math.pi)
    cands: list[_Candidate] = []
    if rng[1] is not None:
        for name, th2 in (("min", r2[0]), ("max", r2[1])):
            c = D + L3 * np.array([math.cos(th2), math.sin(th2)])
            # tip = c + Lb4 (s23, -c23) = c + Lb4 e(t) with t = theta2 + theta3 - pi/2
            cands.append(
                _Candidate(
                    f"theta2 = {name} ({th2:.4f} rad)",
                    "theta2",
                    th2,
                    _circle_fn(c, Lb4),
                    th2 + r3[0] - math.pi / 2,
                    th2 + r3[1] - math.pi / 2,
                    Lb4,
                    c,
                    Lb4,
                )
            )
    th3_list: list[tuple[str, float]] = []
    if rng[2] is not None:
        th3_list += [
            (f"theta3 = min ({r3[0]:.4f} rad)", r3[0]),
            (f"theta3 = max ({r3[1]:.4f} rad)", r3[1]),
        ]
    for lab, v in (
        ("theta3 = +pi/2 (stretched knee)", math.pi / 2),
        ("theta3 = -pi/2 (folded knee)", -math.pi / 2),
    ):
        if _angle_points(rng[2], v):
            th3_list.append((lab, v))
    for lab, th3 in th3_list:
        R = math.sqrt(max(0.0, L3**2 + Lb4**2 + 2 * L3 * Lb4 * math.sin(th3)))
        delta = math.atan2(-Lb4 * math.cos(th3), L3 + Lb4 * math.sin(th3))
        if R < 1e-12:
            continue
        cands.append(
            _Candidate(lab, "theta3", th3, _circle_fn(D, R), r2[0] + delta, r2[1] + delta, R, D, R)
        )
    return cands


def _mirror(c: _Candidate) -> _Candidate:
    fn0 = c.fn

    def fn(t: np.ndarray) -> np.ndarray:
        p = fn0(t)
        return np.stack([-p[:, 0], p[:, 1]], axis=1)

    center = None if c.center is None else np.array([-c.center[0], c.center[1]])
    return _Candidate(
        c.kind + " [mirrored]", c.joint, c.value, fn, c.t0, c.t1, c.speed, center, c.radius
    )


@dataclass
class LegWorkspace:
    """Workspace of a leg in the air (eq. 28 corrected, Fig. 5).

    Attributes
    ----------
    robot
        The robot description used.
    leg
        Leg number.
    resolution
        Largest spacing of consecutive boundary points, m.
    use_joint_limits
        Whether ``robot.joint_limits`` cut the workspace.
    hip
        (3,) hip E in {P}, m; ``beta`` (rad) the turn of {E} about z_P (``^P R_E = Rz(beta)``).
    theta1_range
        (2,) range of theta1 (rad), ``(-pi, pi)`` when unlimited (full revolution).
    section_curves
        Boundary of the leg-plane section S in ``(rho, zeta)`` (m), signed rho.
    folded_curves
        Boundary, in ``(r = |rho|, zeta)``, of the section of the full solid of revolution
        (``S`` united with its mirror image), i.e. the section at azimuths that both signs of
        rho reach; it is Fig. 5's profile when theta1 is unlimited.
    """

    robot: Robot
    leg: int
    resolution: float
    use_joint_limits: bool
    hip: np.ndarray
    beta: float
    theta1_range: np.ndarray
    section_curves: list[BoundaryCurve] = field(default_factory=list)
    folded_curves: list[BoundaryCurve] = field(default_factory=list)

    # -- membership -------------------------------------------------------------------------
    def contains_section(self, rho: np.ndarray, zeta: np.ndarray, tol: float = 0.0) -> np.ndarray:
        """Exact test of leg-plane points ``(rho, zeta)`` (m) against S."""
        return leg_section_contains(self.robot, rho, zeta, self.use_joint_limits, tol)

    def contains_folded(self, r: np.ndarray, zeta: np.ndarray, tol: float = 0.0) -> np.ndarray:
        """Test of ``(r >= 0, zeta)`` against the folded section (either sign of rho)."""
        r = np.asarray(r, dtype=float)
        return (r >= 0) & (
            self.contains_section(r, zeta, tol) | self.contains_section(-r, zeta, tol)
        )

    def to_hip_frame(self, points_P: np.ndarray) -> np.ndarray:
        """Points (N, 3) from {P} to the hip frame {E}, m."""
        c, s = math.cos(self.beta), math.sin(self.beta)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return (np.atleast_2d(points_P) - self.hip) @ R

    def from_section(self, rho: np.ndarray, zeta: np.ndarray, theta1: np.ndarray) -> np.ndarray:
        """Tip points (N, 3) in {P} of section points at hip angles theta1 (rad)."""
        rho, zeta, theta1 = np.broadcast_arrays(
            np.asarray(rho, float), np.asarray(zeta, float), np.asarray(theta1, float)
        )
        pE = np.stack([-rho * np.cos(theta1), rho * np.sin(theta1), zeta], axis=-1)
        c, s = math.cos(self.beta), math.sin(self.beta)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return pE @ R.T + self.hip

    def contains(self, points_P: np.ndarray, tol: float = 0.0) -> np.ndarray:
        """Exact membership of tip points (N, 3) given in {P} (m) -> (N,) bool."""
        pE = self.to_hip_frame(points_P)
        x, y, z = pE[:, 0], pE[:, 1], pE[:, 2]
        r = np.hypot(x, y)
        rng1 = joint_ranges(self.robot, self.use_joint_limits)[0]
        on_axis = r < 1e-15
        ok = on_axis & self.contains_section(np.zeros_like(r), z, tol)
        for sg, th1 in ((1.0, np.arctan2(y, -x)), (-1.0, np.arctan2(-y, x))):
            ok |= ~on_axis & in_range(th1, rng1, tol) & self.contains_section(sg * r, z, tol)
        return ok

    # -- bounds -----------------------------------------------------------------------------
    def bound_residual(self, curve: BoundaryCurve) -> np.ndarray:
        """Per point of ``curve`` (section coordinates), how far the bound is from equality.

        The distance to the curve's circle (m) and, over the closed-form IK solutions of the
        point, the smallest ``|theta_joint - value|`` (rad, mod 2 pi), whichever is larger.  On
        the singular arcs ``theta3 = +-pi/2`` the knee angle is only defined to ~sqrt(eps) by the
        position, so there the residual is ``|s3(point) - sin(value)|`` (the reach bound
        ``|DA| = L3 + Lb4`` or ``|Lb4 - L3|``) instead.
        """
        mirrored = curve.kind.endswith("[mirrored]")
        p = (
            np.stack([-curve.points[:, 0], curve.points[:, 1]], axis=1)
            if mirrored
            else curve.points
        )
        res = np.zeros(len(p))
        if curve.center is not None:
            c = curve.center * [-1.0, 1.0] if mirrored else curve.center
            res = np.abs(np.linalg.norm(p - c, axis=1) - curve.radius)
        if curve.joint == "theta3" and abs(abs(curve.value) - math.pi / 2) < 1e-15:
            L2, L3, Lb4 = _leg_lengths(self.robot)
            s3 = planar_2r_sin3(p[:, 0] - L2, p[:, 1], L3, Lb4)
            return np.maximum(res, np.abs(s3 - math.sin(curve.value)))
        idx = {"theta2": 0, "theta3": 1}[curve.joint]
        for i, (rho, zeta) in enumerate(p):
            sols = leg_section_ik(self.robot, float(rho), float(zeta))
            if not sols:
                res[i] = math.inf
                continue
            d = min(abs(math.remainder(s[idx] - curve.value, TWO_PI)) for s in sols)
            res[i] = max(res[i], d)
        return res

    # -- samples ----------------------------------------------------------------------------
    def boundary_points(self, folded: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """All boundary points (M, 2) and the index of their curve (M,)."""
        return _stack_curves(self.folded_curves if folded else self.section_curves)

    def surface_points(self, n_theta1: int = 49) -> np.ndarray:
        """Section boundary revolved over the theta1 range: (M, n_theta1, 3) in {P}, m.

        Points with ``rho > 0`` land on the side the coxa points to, those with ``rho < 0`` on
        the other; where both sides' sectors overlap (|theta1| range > pi) some of these surfaces
        are interior (the exact section there is :attr:`folded_curves`).
        """
        pts, _ = self.boundary_points()
        th = np.linspace(self.theta1_range[0], self.theta1_range[1], n_theta1)
        return self.from_section(pts[:, None, 0], pts[:, None, 1], th[None, :])

    def extents(self) -> dict[str, float]:
        """Bounding values of the section: ``rho_min, rho_max, zeta_min, zeta_max`` (m)."""
        pts, _ = self.boundary_points()
        return {
            "rho_min": float(pts[:, 0].min()),
            "rho_max": float(pts[:, 0].max()),
            "zeta_min": float(pts[:, 1].min()),
            "zeta_max": float(pts[:, 1].max()),
        }

    def save(self, directory: str | Path) -> list[Path]:
        """Write ``leg<l>_workspace.npz`` and the boundary CSV files; returns the paths."""
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        paths = []
        sp, sid = self.boundary_points()
        fp, fid = self.boundary_points(folded=True)
        npz = d / f"leg{self.leg}_workspace.npz"
        np.savez(
            npz,
            section_points=sp,
            section_curve=sid,
            section_kinds=np.array([c.kind for c in self.section_curves]),
            folded_points=fp,
            folded_curve=fid,
            folded_kinds=np.array([c.kind for c in self.folded_curves]),
            hip=self.hip,
            beta=self.beta,
            theta1_range=self.theta1_range,
            resolution=self.resolution,
            use_joint_limits=self.use_joint_limits,
        )
        paths.append(npz)
        for name, curves, cols in (
            ("section", self.section_curves, ("rho_m", "zeta_m")),
            ("folded", self.folded_curves, ("r_m", "zeta_m")),
        ):
            paths.append(_write_curves_csv(d / f"leg{self.leg}_{name}_boundary.csv", curves, cols))
        return paths


def compute_leg_workspace(
    robot: Robot, leg: int, resolution: float = 0.005, use_joint_limits: bool = True
) -> LegWorkspace:
    """Workspace of ``leg`` in the air, boundary computed from the analytic bounds.

    Parameters
    ----------
    robot, leg
        Robot description, leg 1..4.
    resolution
        Largest spacing between consecutive boundary points, m (> 0).
    use_joint_limits
        Cut the workspace with ``robot.joint_limits`` (default) or use full turns.

    Returns
    -------
    LegWorkspace
    """
    if not resolution > 0:
        raise ValueError(f"resolution must be > 0, got {resolution}")
    kin = LegKinematics(robot, leg)
    rng1 = joint_ranges(robot, use_joint_limits)[0]
    ws = LegWorkspace(
        robot=robot,
        leg=leg,
        resolution=float(resolution),
        use_joint_limits=use_joint_limits,
        hip=hip_position_in_platform(robot, leg),
        beta=float(kin.beta),
        theta1_range=np.array(rng1 if rng1 is not None else (-math.pi, math.pi)),
    )
    cands = _leg_candidates(robot, use_joint_limits)

    def inside(p: np.ndarray) -> np.ndarray:
        return ws.contains_section(p[:, 0], p[:, 1])

    def inside_fold(p: np.ndarray) -> np.ndarray:
        # symmetric in r, so that the hip axis (interior of the solid) is never a boundary
        return ws.contains_folded(np.abs(p[:, 0]), p[:, 1])

    def right_half(p: np.ndarray) -> np.ndarray:
        return p[:, 0] >= 0.0

    ws.section_curves = _extract(cands, inside, resolution)
    ws.folded_curves = _extract(
        cands + [_mirror(c) for c in cands], inside_fold, resolution, right_half
    )
    return ws


# ---------------------------------------------------------------------------------------------
# platform
# ---------------------------------------------------------------------------------------------
def knee_sphere_bounds(robot: Robot, theta1: float) -> tuple[float, float]:
    """Eqs. 16-17 corrected: ``R_min <= |P - C_l| <= R_max`` (m) for a clinging leg with hip
    angle theta1 (any platform orientation; C_l = A_l + (L4 + L5) n is the knee).

    ``R^2 = (L3 -+ |L2 + L1 c1|)^2 + L1^2 s1^2``.  The paper's forms equal these only while
    ``L2 + L1 c1 >= 0``; beyond, its eq. 16 and 17 swap.
    """
    L = robot.L
    Lb2 = L["L2"] + L["L1"] * math.cos(theta1)
    s = L["L1"] * math.sin(theta1)
    return (
        math.sqrt((L["L3"] - abs(Lb2)) ** 2 + s**2),
        math.sqrt((L["L3"] + abs(Lb2)) ** 2 + s**2),
    )


def paper_eq16_17(robot: Robot, psi: float) -> tuple[float, float]:
    """The paper's eqs. 17 and 16 as printed: ``(R_min^2, R_max^2)`` (m^2)."""
    L = robot.L
    L1, L2, L3 = L["L1"], L["L2"], L["L3"]
    c = math.cos(psi)
    return (L3 - L2) ** 2 - 2 * L1 * c * (L3 - L2) + L1**2, (L3 + L2) ** 2 + 2 * L1 * c * (
        L3 + L2
    ) + L1**2


def _theta3_intervals(robot: Robot, use_joint_limits: bool) -> list[tuple[float, float]]:
    """Knee angles of a clinging leg with the platform parallel (theta2 = -theta3)."""
    rng = joint_ranges(robot, use_joint_limits)
    r2, r3 = rng[1], rng[2]
    if r2 is None and r3 is None:
        return [(-math.pi, math.pi)]
    if r3 is None:
        return [(-r2[1], -r2[0])]
    if r2 is None:
        return [r3]
    out = []
    for k in (-1, 0, 1):
        lo = max(r3[0], -r2[1] + TWO_PI * k)
        hi = min(r3[1], -r2[0] + TWO_PI * k)
        if hi > lo:
            out.append((lo, hi))
    return out


def _cos_range(rng: tuple[float, float] | None) -> tuple[float, float]:
    """Range of ``cos(theta1)`` over a theta1 range."""
    if rng is None:
        return -1.0, 1.0
    lo, hi = rng
    hi_c = (
        1.0
        if any(lo <= TWO_PI * k <= hi for k in range(-2, 3))
        else max(math.cos(lo), math.cos(hi))
    )
    lo_c = (
        -1.0
        if any(lo <= math.pi + TWO_PI * k <= hi for k in range(-2, 3))
        else min(math.cos(lo), math.cos(hi))
    )
    return lo_c, hi_c


def platform_leg_h_bounds(
    robot: Robot, z_rel: float, use_joint_limits: bool = True
) -> list[dict[str, float]]:
    """Corrected eqs. 16-17 for a parallel platform: horizontal-distance bounds at one height.

    Parameters
    ----------
    robot
        The robot description.
    z_rel
        Height of the platform centre above the foothold, m.
    use_joint_limits
        Whether the joint ranges apply.

    Returns
    -------
    list of dict
        One entry per knee branch reaching that height: ``theta3`` (rad), ``rho`` (= L2 + L3 c3,
        m), ``h_min`` and ``h_max`` (m) with ``h^2 = rho^2 + L1^2 + 2 rho L1 cos(theta1)``.
    """
    L = robot.L
    L1, L2, L3 = L["L1"], L["L2"], L["L3"]
    s3 = (z_rel - L["L4"] - L["L5"]) / L3
    if abs(s3) > 1.0:
        return []
    rng = joint_ranges(robot, use_joint_limits)
    c_lo, c_hi = _cos_range(rng[0])
    a = math.asin(max(-1.0, min(1.0, s3)))
    out = []
    seen = set()
    for th3 in (a, math.pi - a):
        for lo, hi in _theta3_intervals(robot, use_joint_limits):
            t = None
            for k in range(-2, 3):
                if lo <= th3 + TWO_PI * k <= hi:
                    t = th3 + TWO_PI * k
            if t is None or round(t, 14) in seen:
                continue
            seen.add(round(t, 14))
            rho = L2 + L3 * math.cos(t)
            hs = [math.sqrt(max(0.0, rho**2 + L1**2 + 2 * rho * L1 * c)) for c in (c_lo, c_hi)]
            out.append({"theta3": t, "rho": rho, "h_min": min(hs), "h_max": max(hs)})
    return out


def platform_leg_section_contains(
    robot: Robot, h: np.ndarray, z_rel: np.ndarray, use_joint_limits: bool = True, tol: float = 0.0
) -> np.ndarray:
    """Exact test of ``(h, z_rel)`` (m) against one clinging leg's section (parallel platform).

    ``tol`` is in m on h and in units of s3 on the height.
    """
    L = robot.L
    L1, L2, L3 = L["L1"], L["L2"], L["L3"]
    rng = joint_ranges(robot, use_joint_limits)
    c_lo, c_hi = _cos_range(rng[0])
    h = np.asarray(h, dtype=float)
    s3 = (np.asarray(z_rel, dtype=float) - L["L4"] - L["L5"]) / L3
    reach = (s3 >= -1.0 - tol) & (s3 <= 1.0 + tol)
    a = np.arcsin(np.clip(s3, -1.0, 1.0))
    ok = np.zeros(h.shape, dtype=bool)
    for th3 in (a, math.pi - a):
        valid = in_range(th3, rng[2]) & in_range(-th3, rng[1])
        rho = L2 + L3 * np.cos(th3)
        h1 = np.sqrt(np.maximum(0.0, rho**2 + L1**2 + 2 * rho * L1 * c_lo))
        h2 = np.sqrt(np.maximum(0.0, rho**2 + L1**2 + 2 * rho * L1 * c_hi))
        ok |= reach & valid & (h >= np.minimum(h1, h2) - tol) & (h <= np.maximum(h1, h2) + tol)
    return ok


def _platform_leg_candidates(robot: Robot, use_joint_limits: bool) -> list[_Candidate]:
    L = robot.L
    L1, L2, L3 = L["L1"], L["L2"], L["L3"]
    z0 = L["L4"] + L["L5"]
    rng = joint_ranges(robot, use_joint_limits)
    c_lo, c_hi = _cos_range(rng[0])
    cands: list[_Candidate] = []

    def hfun(c: float) -> Callable[[np.ndarray], np.ndarray]:
        def fn(t: np.ndarray) -> np.ndarray:
            t = np.asarray(t, dtype=float)
            rho = L2 + L3 * np.cos(t)
            return np.stack(
                [np.sqrt(np.maximum(0.0, rho**2 + L1**2 + 2 * rho * L1 * c)), z0 + L3 * np.sin(t)],
                axis=1,
            )

        return fn

    def seg(th3: float) -> Callable[[np.ndarray], np.ndarray]:
        rho = L2 + L3 * math.cos(th3)

        def fn(t: np.ndarray) -> np.ndarray:  # t = theta1
            t = np.asarray(t, dtype=float)
            return np.stack(
                [
                    np.sqrt(np.maximum(0.0, rho**2 + L1**2 + 2 * rho * L1 * np.cos(t))),
                    np.full(t.shape, z0 + L3 * math.sin(th3)),
                ],
                axis=1,
            )

        return fn

    a1_lo, a1_hi = math.acos(c_hi), math.acos(c_lo)  # |theta1| at cos = c_hi, c_lo
    for lo, hi in _theta3_intervals(robot, use_joint_limits):
        for c, a1 in ((c_hi, a1_lo), (c_lo, a1_hi)):
            cands.append(
                _Candidate(
                    f"|theta1| = {a1:.4f} rad", "theta1", a1, hfun(c), lo, hi, math.sqrt(2) * L3
                )
            )
        ends: list[tuple[str, float]] = []
        if hi - lo < TWO_PI - 1e-12:
            ends += [(f"theta3 = {lo:.4f} rad (limit)", lo), (f"theta3 = {hi:.4f} rad (limit)", hi)]
        for v, lab in (
            (math.pi / 2, "theta3 = +pi/2 (top)"),
            (-math.pi / 2, "theta3 = -pi/2 (bottom)"),
        ):
            for k in range(-1, 2):
                if lo < v + TWO_PI * k < hi:
                    ends.append((lab, v + TWO_PI * k))
        for lab, th3 in ends:
            if a1_hi - a1_lo > 0:
                cands.append(_Candidate(lab, "theta3", th3, seg(th3), a1_lo, a1_hi, L2 + L3))
    return cands


@dataclass(frozen=True)
class PlatformLegSection:
    """The platform centres one clinging leg admits (parallel platform, free yaw).

    A solid of revolution about the foothold normal; ``curves`` bound its section in
    ``(h, z_rel)``: horizontal distance from the normal and height above the foothold (m).
    """

    leg: int
    foothold: np.ndarray
    curves: list[BoundaryCurve]
    z_range: tuple[float, float]


@dataclass(frozen=True)
class PlatformSlice:
    """Horizontal slice ``P_z = z`` (m, in {O}) of the intersection of the legs' sets (eq. 35).

    ``curves`` carry points ``(x, y)`` in {O}; ``kind`` starts with ``"leg <l>:"``, the leg whose
    bound is active, and ``center``/``radius`` give that leg's circle.
    """

    z: float
    curves: list[BoundaryCurve]


@dataclass(frozen=True)
class ClosedChainCurve:
    """Platform centres of the two-leg closed chain at one height: a four-bar coupler curve.

    Attributes
    ----------
    z
        Height of the platform centre in {O}, m.
    branches
        Knee branch of each leg (0: ``theta3 = asin(s3)``, 1: ``pi - asin(s3)``).
    assembly
        +1 / -1, the two assembly modes of the four-bar.
    u
        (n,) the crank angle (rad): direction of the first hip seen from its foothold.
    points
        (n, 3) platform centres in {O}, m; ``yaw`` (n,) platform yaw, rad.
    q_by_leg
        ``{leg: (n, 4)}`` the joint angles of both legs, rad.
    """

    z: float
    branches: tuple[int, int]
    assembly: int
    u: np.ndarray
    points: np.ndarray
    yaw: np.ndarray
    q_by_leg: dict[int, np.ndarray]


def closed_chain_configuration(
    robot: Robot,
    legs: tuple[int, int],
    footholds: Mapping[int, np.ndarray],
    z: float,
    u: np.ndarray,
    branches: tuple[int, int] = (0, 0),
    assembly: int = 1,
    use_joint_limits: bool = True,
) -> tuple[np.ndarray, np.ndarray, dict[int, np.ndarray], np.ndarray]:
    """Closed-form configurations of the two-leg closed chain with the platform parallel.

    Parameters
    ----------
    robot, legs, footholds
        The robot, the two clinging legs and their gripping points in {O} (m).
    z
        Platform-centre height in {O}, m.
    u
        (n,) crank angles, rad: ``E_j,xy = A_j,xy + |rho_j| e(u)``.
    branches, assembly
        Knee branch per leg and assembly mode (see :class:`ClosedChainCurve`).
    use_joint_limits
        Whether the configurations must respect the joint ranges.

    Returns
    -------
    tuple
        ``P`` (n, 3) m, ``yaw`` (n,) rad, ``{leg: q (n, 4)}`` rad and ``valid`` (n,) bool (NaN
        where the chain does not close or a joint leaves its range).
    """
    L = robot.L
    L2, L3 = L["L2"], L["L3"]
    rng = joint_ranges(robot, use_joint_limits)
    u = np.atleast_1d(np.asarray(u, dtype=float))
    n = u.size
    j, k = legs
    A = {l: np.asarray(footholds[l], dtype=float) for l in legs}
    hips = {l: hip_position_in_platform(robot, l) for l in legs}
    nan = np.full(n, np.nan)
    th3 = {}
    for l, b in zip(legs, branches, strict=True):
        s3 = (z - A[l][2] - L["L4"] - L["L5"]) / L3
        if abs(s3) > 1.0:
            return (
                np.full((n, 3), np.nan),
                nan,
                {l: np.full((n, 4), np.nan) for l in legs},
                np.zeros(n, bool),
            )
        a = math.asin(s3)
        t = a if b == 0 else math.pi - a
        th3[l] = _wrap_into(t, rng[2])
    rho = {l: L2 + L3 * math.cos(th3[l]) for l in legs}
    rj, rk = abs(rho[j]), abs(rho[k])
    dh = hips[k][:2] - hips[j][:2]
    Dh = float(np.linalg.norm(dh))
    Ej = A[j][:2] + rj * np.stack([np.cos(u), np.sin(u)], axis=1)
    v = A[k][:2] - Ej
    d = np.linalg.norm(v, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        aa = (Dh**2 - rk**2 + d**2) / (2 * d)
        hh = np.sqrt(Dh**2 - aa**2)
        ev = v / d[:, None]
        Ek = (
            Ej + aa[:, None] * ev + assembly * hh[:, None] * np.stack([-ev[:, 1], ev[:, 0]], axis=1)
        )
    w = Ek - Ej
    yaw = np.arctan2(w[:, 1], w[:, 0]) - math.atan2(dh[1], dh[0])
    cy, sy = np.cos(yaw), np.sin(yaw)
    hx, hy = hips[j][0], hips[j][1]
    P = np.stack(
        [Ej[:, 0] - (cy * hx - sy * hy), Ej[:, 1] - (sy * hx + cy * hy), np.full(n, z)], axis=1
    )
    q_by_leg: dict[int, np.ndarray] = {}
    valid = np.isfinite(hh) & (d > 0)
    for l, E in ((j, Ej), (k, Ek)):
        off = E - A[l][:2]
        sg = 1.0 if rho[l] >= 0 else -1.0
        th4 = np.arctan2(sg * off[:, 1], sg * off[:, 0])
        toP = P[:, :2] - E
        th1 = _wrap_into_arr(np.arctan2(toP[:, 1], toP[:, 0]) - th4, rng[0])
        th4 = _wrap_into_arr(th4, rng[3])
        valid &= in_range(th1, rng[0]) & in_range(th4, rng[3]) & (abs(rho[l]) > 1e-12)
        valid &= bool(in_range(np.array(th3[l]), rng[2])) and bool(
            in_range(np.array(-th3[l]), rng[1])
        )
        q_by_leg[l] = np.stack([th1, np.full(n, -th3[l]), np.full(n, th3[l]), th4], axis=1)
    P[~valid] = np.nan
    yaw = np.where(valid, np.arctan2(np.sin(yaw), np.cos(yaw)), np.nan)
    for l in legs:
        q_by_leg[l][~valid] = np.nan
    return P, yaw, q_by_leg, valid


@dataclass
class PlatformWorkspace:
    """Workspace of the platform centre for given footholds (eqs. 13, 16, 17, 35, Fig. 4).

    Attributes
    ----------
    robot
        The robot description used.
    footholds
        ``{leg: (3,)}`` gripping points in {O}, m.
    resolution
        Largest spacing of boundary points and of the slice heights, m.
    use_joint_limits
        Whether the joint ranges apply.
    leg_sections
        ``{leg: PlatformLegSection}``: each clinging leg alone (corrected eqs. 16-17).
    slices
        Horizontal slices of the intersection over the legs (eq. 35).
    closed_chain
        Coupler curves of the rigid two-leg chain (exactly two legs; else empty).
    """

    robot: Robot
    footholds: dict[int, np.ndarray]
    resolution: float
    use_joint_limits: bool
    leg_sections: dict[int, PlatformLegSection] = field(default_factory=dict)
    slices: list[PlatformSlice] = field(default_factory=list)
    closed_chain: list[ClosedChainCurve] = field(default_factory=list)

    @property
    def legs(self) -> tuple[int, ...]:
        """The clinging legs."""
        return tuple(sorted(self.footholds))

    def contains_leg(self, leg: int, points_O: np.ndarray, tol: float = 0.0) -> np.ndarray:
        """Exact membership of platform centres (N, 3) in {O} in leg ``leg``'s set -> (N,)."""
        p = np.atleast_2d(points_O)
        A = self.footholds[leg]
        h = np.hypot(p[:, 0] - A[0], p[:, 1] - A[1])
        return platform_leg_section_contains(
            self.robot, h, p[:, 2] - A[2], self.use_joint_limits, tol
        )

    def contains(self, points_O: np.ndarray, tol: float = 0.0) -> np.ndarray:
        """Membership in the intersection over the clinging legs (eq. 35) -> (N,) bool."""
        p = np.atleast_2d(points_O)
        ok = np.ones(len(p), dtype=bool)
        for leg in self.legs:
            ok &= self.contains_leg(leg, p, tol)
        return ok

    def z_range(self) -> tuple[float, float]:
        """Heights (m, in {O}) where every leg admits some centre."""
        lo = max(self.footholds[l][2] + self.leg_sections[l].z_range[0] for l in self.legs)
        hi = min(self.footholds[l][2] + self.leg_sections[l].z_range[1] for l in self.legs)
        return lo, hi

    def section_bound_residual(self, curve: BoundaryCurve) -> np.ndarray:
        """How far the points ``(h, z_rel)`` of a per-leg section curve are from its bound (m).

        ``theta1`` curves: ``|h - sqrt(rho_c^2 + L1^2 + 2 rho_c L1 cos(value))|`` with ``rho_c``
        from the height (the nearer knee branch); ``theta3`` segments:
        ``|z_rel - (L4 + L5 + L3 sin(value))|``.
        """
        L = self.robot.L
        L1, L2, L3 = L["L1"], L["L2"], L["L3"]
        h, z = curve.points[:, 0], curve.points[:, 1]
        if curve.joint == "theta3":
            return np.abs(z - (L["L4"] + L["L5"] + L3 * math.sin(curve.value)))
        s3 = np.clip((z - L["L4"] - L["L5"]) / L3, -1.0, 1.0)
        res = np.full(len(h), np.inf)
        for c3 in (np.sqrt(1.0 - s3**2), -np.sqrt(1.0 - s3**2)):
            rho = L2 + L3 * c3
            hb = np.sqrt(np.maximum(0.0, rho**2 + L1**2 + 2 * rho * L1 * math.cos(curve.value)))
            res = np.minimum(res, np.abs(h - hb))
        return res

    def slice_bound_residual(self, sl: PlatformSlice, curve: BoundaryCurve) -> np.ndarray:
        """|h_l - bound| (m) at the points of a slice curve, with the bound recomputed in closed
        form (:func:`platform_leg_h_bounds`) for the curve's leg at the slice height."""
        leg = int(curve.kind.split(":")[0].split()[1])
        A = self.footholds[leg]
        h = np.hypot(curve.points[:, 0] - A[0], curve.points[:, 1] - A[1])
        bounds = platform_leg_h_bounds(self.robot, sl.z - A[2], self.use_joint_limits)
        vals = np.array([b[key] for b in bounds for key in ("h_min", "h_max")])
        return np.min(np.abs(h[:, None] - vals[None, :]), axis=1)

    def closed_chain_points(self) -> np.ndarray:
        """All closed-chain platform centres (M, 3), m."""
        if not self.closed_chain:
            return np.zeros((0, 3))
        return np.concatenate([c.points for c in self.closed_chain])

    def save(self, directory: str | Path) -> list[Path]:
        """Write ``platform_workspace.npz`` and CSV files of every boundary; returns the paths."""
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        paths: list[Path] = []
        arrays: dict[str, np.ndarray] = {
            "legs": np.array(self.legs),
            "footholds": np.array([self.footholds[l] for l in self.legs]),
            "resolution": np.array(self.resolution),
        }
        for leg, sec in self.leg_sections.items():
            pts, ids = _stack_curves(sec.curves)
            arrays[f"leg{leg}_section_points"] = pts
            arrays[f"leg{leg}_section_curve"] = ids
            p = d / f"platform_leg{leg}_section_boundary.csv"
            paths.append(_write_curves_csv(p, sec.curves, ("h_m", "z_rel_m")))
        rows = [
            (sl.z, i, c.kind, x, y)
            for sl in self.slices
            for i, c in enumerate(sl.curves)
            for x, y in c.points
        ]
        arrays["slices"] = np.array([(r[0], r[1], r[3], r[4]) for r in rows]).reshape(-1, 4)
        p = d / "platform_slices.csv"
        with p.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["z_m", "curve", "kind", "x_m", "y_m"])
            for z, i, kind, x, y in rows:
                w.writerow([f"{z:.12g}", i, kind, f"{x:.12g}", f"{y:.12g}"])
        paths.append(p)
        if self.closed_chain:
            j, k = self.legs
            p = d / "platform_closed_chain.csv"
            cc = []
            with p.open("w", newline="") as fh:
                w = csv.writer(fh)
                head = ["curve", "branch_j", "branch_k", "assembly", "u_rad", "x_m", "y_m", "z_m"]
                head += ["yaw_rad"] + [f"leg{l}_theta{i}_rad" for l in (j, k) for i in (1, 2, 3, 4)]
                w.writerow(head)
                for i, c in enumerate(self.closed_chain):
                    for n in range(len(c.u)):
                        row = [
                            i,
                            *c.branches,
                            c.assembly,
                            c.u[n],
                            *c.points[n],
                            c.yaw[n],
                            *c.q_by_leg[j][n],
                            *c.q_by_leg[k][n],
                        ]
                        cc.append([float(v) for v in row])
                        w.writerow([f"{v:.12g}" if isinstance(v, float) else v for v in row])
            arrays["closed_chain"] = np.array(cc)
            paths.append(p)
        npz = d / "platform_workspace.npz"
        np.savez(npz, **arrays)
        paths.insert(0, npz)
        return paths


def _closed_chain_curves(
    robot: Robot,
    legs: tuple[int, int],
    footholds: Mapping[int, np.ndarray],
    z: float,
    resolution: float,
    use_joint_limits: bool,
) -> list[ClosedChainCurve]:
    """Coupler curves at height z for every knee-branch pair and assembly mode."""
    L = robot.L
    out = []
    for bj in (0, 1):
        for bk in (0, 1):
            if bj == 1 and _branch_theta3(robot, footholds[legs[0]], z, 0) == _branch_theta3(
                robot, footholds[legs[0]], z, 1
            ):
                continue
            th3j = _branch_theta3(robot, footholds[legs[0]], z, bj)
            rj = abs(L["L2"] + L["L3"] * math.cos(th3j))
            n = max(73, math.ceil(TWO_PI * max(rj, 0.05) * 4 / resolution) + 1)
            u = np.linspace(-math.pi, math.pi, n)
            for asm in (1, -1):

                def cfg(uu: np.ndarray, bj: int = bj, bk: int = bk, asm: int = asm) -> tuple:
                    return closed_chain_configuration(
                        robot, legs, footholds, z, uu, (bj, bk), asm, use_joint_limits
                    )

                runs = _true_runs(cfg(u)[3])
                if not runs:
                    continue
                # a run that wraps through u = +-pi is joined with the first one
                if len(runs) > 1 and runs[0][0] == 0 and runs[-1][1] == n - 1:
                    i0, j0 = runs.pop()
                    i1, j1 = runs[0]
                    runs[0] = (i0 - n, j1)
                starts = [(k, i % n) for k, (i, _) in enumerate(runs) if i != 0]
                ends = [(k, j) for k, (_, j) in enumerate(runs) if j < n - 1]
                lo = np.array([u[i] for _, i in starts] + [u[j] for _, j in ends])
                hi = np.array([u[i - 1] for _, i in starts] + [u[j + 1] for _, j in ends])
                for _ in range(200):
                    if lo.size == 0 or np.max(np.abs(hi - lo)) < CUT_TOL:
                        break
                    m = 0.5 * (lo + hi)
                    ok = cfg(m)[3]
                    lo = np.where(ok, m, lo)
                    hi = np.where(ok, hi, m)
                first = {k: lo[m] for m, (k, _) in enumerate(starts)}
                last = {k: lo[len(starts) + m] for m, (k, _) in enumerate(ends)}
                for k, (i, j) in enumerate(runs):
                    if i < 0:
                        us = list(u[i + n : n - 1] - TWO_PI) + list(u[0 : j + 1])
                    else:
                        us = list(u[i : j + 1])
                    if k in first:
                        us.insert(0, first[k] - (TWO_PI if i < 0 else 0.0))
                    if k in last:
                        us.append(last[k])
                    uu = np.array(us)
                    P2, yaw2, qs2, keep = cfg(uu)
                    if keep.sum() >= 2:
                        out.append(
                            ClosedChainCurve(
                                z,
                                (bj, bk),
                                asm,
                                uu[keep],
                                P2[keep],
                                yaw2[keep],
                                {l: qs2[l][keep] for l in legs},
                            )
                        )
    return out


def _branch_theta3(robot: Robot, A: np.ndarray, z: float, b: int) -> float:
    L = robot.L
    s3 = max(-1.0, min(1.0, (z - A[2] - L["L4"] - L["L5"]) / L["L3"]))
    a = math.asin(s3)
    return a if b == 0 else math.pi - a


def compute_platform_workspace(
    robot: Robot,
    footholds: Mapping[int, np.ndarray],
    resolution: float = 0.01,
    use_joint_limits: bool = True,
    closed_chain: bool = True,
) -> PlatformWorkspace:
    """Workspace of the platform centre for the clinging legs ``footholds`` (parallel platform).

    Parameters
    ----------
    robot
        The robot description.
    footholds
        ``{leg: (3,)}`` gripping points in {O}, m (1 to 4 legs).
    resolution
        Largest spacing between boundary points and between slice heights, m.
    use_joint_limits
        Cut with ``robot.joint_limits`` (theta4 must span a full turn).
    closed_chain
        Also compute the exact rigid-platform set (two legs only).

    Returns
    -------
    PlatformWorkspace
    """
    if not resolution > 0:
        raise ValueError(f"resolution must be > 0, got {resolution}")
    if not footholds or not set(footholds) <= {1, 2, 3, 4}:
        raise ValueError(f"footholds must map legs 1..4 to points, got {sorted(footholds)}")
    rng = joint_ranges(robot, use_joint_limits)
    if rng[3] is not None:
        raise NotImplementedError("the platform workspace assumes theta4 spans a full turn")
    fh = {int(l): np.asarray(a, dtype=float).reshape(3) for l, a in footholds.items()}
    ws = PlatformWorkspace(robot, fh, float(resolution), use_joint_limits)
    cands = _platform_leg_candidates(robot, use_joint_limits)

    def inside_sec(p: np.ndarray) -> np.ndarray:
        return platform_leg_section_contains(robot, p[:, 0], p[:, 1], use_joint_limits)

    curves = _extract(cands, inside_sec, resolution)
    zs_all = np.concatenate([c.points[:, 1] for c in curves]) if curves else np.zeros(1)
    zr = (float(zs_all.min()), float(zs_all.max()))
    for l, A in fh.items():
        ws.leg_sections[l] = PlatformLegSection(l, A, curves, zr)
    zlo, zhi = ws.z_range()
    if zhi > zlo:
        n = max(2, math.ceil((zhi - zlo) / resolution) + 1)
        # stay a hair inside the extreme heights, where a slice degenerates to a circle
        zs = np.linspace(zlo + 1e-9, zhi - 1e-9, n)
        for z in zs:
            slice_cands: list[_Candidate] = []
            for l in ws.legs:
                A = fh[l]
                for b in platform_leg_h_bounds(robot, z - A[2], use_joint_limits):
                    for key in ("h_min", "h_max"):
                        R = b[key]
                        if R > 1e-12:
                            slice_cands.append(
                                _Candidate(
                                    f"leg {l}: {key} (theta3 = {b['theta3']:.4f} rad)",
                                    "theta1",
                                    math.nan,
                                    _circle_fn(A[:2], R),
                                    -math.pi,
                                    math.pi,
                                    R,
                                    A[:2].copy(),
                                    R,
                                )
                            )

            def inside_all(p: np.ndarray, z: float = float(z)) -> np.ndarray:
                pts = np.column_stack([p, np.full(len(p), z)])
                return ws.contains(pts)

            ws.slices.append(PlatformSlice(float(z), _extract(slice_cands, inside_all, resolution)))
        if closed_chain and len(ws.legs) == 2:
            for z in zs:
                ws.closed_chain += _closed_chain_curves(
                    robot, ws.legs, fh, float(z), resolution, use_joint_limits
                )  # type: ignore[arg-type]
    return ws


__all__ = [
    "BoundaryCurve",
    "ClosedChainCurve",
    "LeastSquaresIK",
    "LegWorkspace",
    "PlatformLegSection",
    "PlatformSlice",
    "PlatformWorkspace",
    "closed_chain_configuration",
    "compute_leg_workspace",
    "compute_platform_workspace",
    "eq28_corrected",
    "in_range",
    "joint_ranges",
    "knee_sphere_bounds",
    "leg_air_ik",
    "leg_air_ik_seeds",
    "leg_section_contains",
    "leg_section_ik",
    "seed_grid",
    "paper_eq16_17",
    "paper_eq28",
    "paper_eq34",
    "platform_leg_h_bounds",
    "platform_leg_ik",
    "platform_leg_section_contains",
]

"""Minimal coordinates of the pushing-stage closed chain (mobility 2), symbolic in CasADi.

Two clinging legs keep the platform parallel to the surface (docs/closed_chain.md): in each leg
theta3 = -theta2 (tibia normal), the hip is ``h = L4 + L5 - L3 sin(theta2)`` above the surface
and ``rho = L2 + L3 cos(theta2)`` from its foothold.  Seen from above, the footholds ``A_r``,
``A_a`` and the hips ``E_r``, ``E_a`` form a planar four-bar: ground link ``A_r A_a``, cranks
of length ``rho`` about each foothold, coupler ``E_r E_a`` of the fixed length ``D`` (the
diagonal between the two hips of the platform).  The chain's two coordinates are

    ``xi = [theta2, psi]``  (rad): the common femur angle and the crank angle of one leg, the
                             *crank leg* ``c``: ``psi`` = direction of ``E_c - A_c`` in {O}
                             (from +x, about +z).  The other leg is the *follower* ``f``.

Everything else follows in closed form (:meth:`CouplerCoordinates.joint_angles`):

* ``E_c = A_c + rho (cos psi, sin psi)``;
* ``E_f`` = intersection of the circles ``|E - A_f| = rho`` and ``|E - E_c| = D`` on the branch
  of the reference configuration (``sqrt(D^2 - a^2)``, ``a`` the foot of the intersection
  chord).  The chart is singular where the circles touch, ``D^2 = a^2``: the coupler is
  aligned with the follower's crank, i.e. the follower's hip angle theta1 is 0 or 180 deg
  (its coxa along the platform diagonal).  There the crank angle stops being a coordinate;
  the chain itself is regular there (``J_c`` keeps rank 6; a chart on the other leg's crank
  covers it).  :attr:`margin` gives ``sin^2`` of the angle between coupler and follower crank,
  and the crank leg is chosen as the one that keeps the follower farthest from it at the
  reference configurations (:func:`choose_crank_leg`);
* the platform yaw is the angle from ``e_a - e_r`` (hips in {P}) to ``E_a - E_r``, its centre
  ``P = E_r - R(yaw) e_r`` at height ``h``;
* per leg, from the clinging inverse kinematics (:func:`kamambare_ocp.stance.clinging_pose_ik`,
  in closed form): ``theta1`` from the azimuth of the foothold seen from the hip, ``theta2``,
  ``theta3 = -theta2``, ``theta4`` from the gripper yaw.

Angles computed with ``atan2`` are taken relative to their values at the reference
configuration, so the map is smooth (no 2 pi jumps) within +-180 deg of it.  The map satisfies
the loop closure identically: ``Phi(q(xi)) = 0`` to round-off (tested against
:class:`~kamambare_ocp.closed_chain.ClosedChain`, its Newton projection and the null space of
``J_c``).  No Euler angles appear, so the platform's Z-Y-Z singularity of eq. 54 (Fig. 8) is not
part of this formulation.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from .closed_chain import ClosedChain
from .kinematics import LegKinematics, hip_position_in_platform
from .robot import Robot

Expr = ca.SX | ca.MX


def _rel_angle(c: Expr, s: Expr, ref: float) -> Expr:
    """``ref + wrap(atan2(s, c) - ref)``: the angle of ``(c, s)`` continuous about ``ref``."""
    cr, sr = math.cos(ref), math.sin(ref)
    return ref + ca.atan2(s * cr - c * sr, c * cr + s * sr)


class CouplerCoordinates:
    """The map ``xi = [theta2, psi] -> q`` (8, :class:`ClosedChain` order) and its derivatives.

    Parameters
    ----------
    chain
        The closed chain (footholds, gripper yaws, locked legs).
    q_ref
        ``(8,)`` a configuration on the closure (rad) that fixes the assembly branch (which
        side of the line crank hip -> follower foothold the follower's hip lies) and the
        2 pi offsets.
    crank_leg
        The leg whose crank angle is ``psi`` (default: the chain's root leg).
    """

    def __init__(self, chain: ClosedChain, q_ref: np.ndarray, crank_leg: int | None = None) -> None:
        self.chain = chain
        self.robot: Robot = chain.robot
        q_ref = np.asarray(q_ref, float)
        self.q_ref = q_ref
        r, a = chain.legs
        self.legs = (r, a)
        c = r if crank_leg is None else int(crank_leg)
        if c not in (r, a):
            raise ValueError(f"crank leg {c} is not clinging")
        self.crank_leg, self.follower_leg = c, (a if c == r else r)
        self.e = {k: hip_position_in_platform(self.robot, k)[:2] for k in (r, a)}
        self.A = {k: chain.footholds[k][:2] for k in (r, a)}
        self.beta = {k: LegKinematics(self.robot, k).beta for k in (r, a)}
        self.D = float(np.linalg.norm(self.e[a] - self.e[r]))
        T_P, _, hips = (np.array(v, float) for v in chain.kinematics(q_ref))
        self.yaw_ref = math.atan2(T_P[1, 0], T_P[0, 0])
        H = {r: hips[:2, 0], a: hips[:2, 1]}
        E_c, E_f = H[self.crank_leg], H[self.follower_leg]
        # assembly branch: the side of the line E_c -> A_f on which E_f lies
        d = self.A[self.follower_leg] - E_c
        side = d[0] * (E_f - E_c)[1] - d[1] * (E_f - E_c)[0]
        self.branch = 1.0 if side >= 0 else -1.0
        # the reference's own theta2 of both legs must agree (both knees outside)
        if abs(q_ref[1] - q_ref[5]) > 1e-6 or abs(q_ref[1] + q_ref[2]) > 1e-6:
            raise ValueError(
                "the reference configuration is not a parallel-platform clinging pose "
                f"(theta2 = {q_ref[1]:.4f}, {q_ref[5]:.4f}; theta3 = {q_ref[2]:.4f})"
            )
        xi = ca.SX.sym("xi", 2)
        xid = ca.SX.sym("xi_rate", 2)
        xidd = ca.SX.sym("xi_acc", 2)
        q = self.joint_angles(xi)
        G = ca.jacobian(q, xi)
        qd = G @ xid
        gd = ca.jacobian(qd, xi) @ xid
        self.q_of = ca.Function("q_of_xi", [xi], [q], ["xi"], ["q"])
        self.velocity_map = ca.Function("G_of_xi", [xi], [G], ["xi"], ["G"])
        self.motion = ca.Function(
            "joint_motion",
            [xi, xid, xidd],
            [q, qd, G @ xidd + gd],
            ["xi", "xi_rate", "xi_acc"],
            ["q", "qd", "qdd"],
        )
        self.margin = ca.Function(
            "dead_point_margin", [xi], [self._dead_point(xi)[0]], ["xi"], ["margin"]
        )
        self.xi_ref = np.zeros(2)
        self.xi_ref = self.coordinates(q_ref)

    # ------------------------------------------------------------------ the map
    def _dead_point(self, xi: Expr) -> tuple[Expr, Expr, Expr, Expr]:
        """``(s, E_c, d = A_f - E_c, a |d|)``: ``s = (D^2 - a^2) / D^2`` (``sin^2`` of the angle
        at ``E_c`` between the coupler and the line to ``A_f``; zero where the circles touch)."""
        L = self.robot.L
        rho = L["L2"] + L["L3"] * ca.cos(xi[0])
        E_c = ca.DM(self.A[self.crank_leg]) + rho * ca.vertcat(ca.cos(xi[1]), ca.sin(xi[1]))
        d = ca.DM(self.A[self.follower_leg]) - E_c
        d2 = ca.dot(d, d)
        # foot of the chord along E_c -> A_f, times |d|: a |d| = (D^2 - rho^2 + |d|^2) / 2
        ad = 0.5 * (self.D**2 - rho**2 + d2)
        return 1.0 - ad**2 / (self.D**2 * d2), E_c, d, ad

    def joint_angles(self, xi: Expr) -> Expr:
        """``q (8,)`` (rad) of the configuration with coordinates ``xi`` (2,)."""
        r, a_leg = self.legs
        th2 = xi[0]
        s_dead, E_c, d, ad = self._dead_point(xi)
        d2 = ca.dot(d, d)
        # E_f = E_c + (a/|d|) d + branch * (hh/|d|) perp(d),  hh = sqrt(D^2 - a^2) = D sqrt(s)
        perp = ca.vertcat(-d[1], d[0])
        E_f = E_c + (ad / d2) * d + self.branch * self.D * ca.sqrt(s_dead / d2) * perp
        E = {self.crank_leg: E_c, self.follower_leg: E_f}
        E_r, E_a = E[r], E[a_leg]
        c_vec = E_a - E_r  # world direction of the coupler
        e_vec = ca.DM(self.e[a_leg] - self.e[r])
        cy = ca.dot(e_vec, c_vec)
        sy = e_vec[0] * c_vec[1] - e_vec[1] * c_vec[0]
        yaw = _rel_angle(cy, sy, self.yaw_ref)
        q = []
        for k, E in ((r, E_r), (a_leg, E_a)):
            # theta1 (stance.clinging_pose_ik): d_E = R_z(-(yaw + beta)) (A - E),
            # cos theta1 = -d_E[0] / rho, sin theta1 = d_E[1] / rho
            g = yaw + self.beta[k]
            v = ca.DM(self.A[k]) - E
            dEx = ca.cos(g) * v[0] + ca.sin(g) * v[1]
            dEy = -ca.sin(g) * v[0] + ca.cos(g) * v[1]
            off = 0 if k == r else 4
            th1 = _rel_angle(-dEx, dEy, float(self.q_ref[off]))
            th4 = self._theta4(k, yaw, th1, th2, float(self.q_ref[off + 3]))
            q += [th1, th2, -th2, th4]
        return ca.vertcat(*q)

    def _theta4(self, leg: int, yaw: Expr, th1: Expr, th2: Expr, ref: float) -> Expr:
        """theta4 that gives the gripper its foothold yaw (the closed form of
        :func:`kamambare_ocp.stance.clinging_pose_ik`): the gripper yaw with theta4 = 0 minus
        the foothold frame's yaw."""
        kin = LegKinematics(self.robot, leg)
        T_PA = kin.fk_air(ca.vertcat(th1, th2, -th2, 0))[0]
        Rz = ca.vertcat(ca.horzcat(ca.cos(yaw), -ca.sin(yaw)), ca.horzcat(ca.sin(yaw), ca.cos(yaw)))
        col = Rz @ T_PA[:2, 0]  # first column of ^O R_A (its yaw; the tibia is normal)
        gy = self.chain.foothold_yaw[leg]
        c, s = math.cos(gy), math.sin(gy)
        # theta4 = yaw0 - gripper_yaw
        return _rel_angle(col[0] * c + col[1] * s, col[1] * c - col[0] * s, ref)

    # ------------------------------------------------------------------ numerics
    def coordinates(self, q: np.ndarray) -> np.ndarray:
        """``xi`` (2,) of a configuration on the closure (rad); ``psi`` within +-pi of the
        reference's."""
        c = self.crank_leg
        hips = np.array(self.chain.kinematics(np.asarray(q, float))[2], float)
        v = hips[:2, 0 if c == self.legs[0] else 1] - self.A[c]
        psi = math.atan2(v[1], v[0])
        p0 = float(self.xi_ref[1])
        return np.array([float(q[1]), p0 + (psi - p0 + math.pi) % (2 * math.pi) - math.pi])

    def __call__(self, xi: np.ndarray) -> np.ndarray:
        """Numeric ``q (8,)`` at ``xi`` (2,)."""
        return np.array(self.q_of(np.asarray(xi, float)), float).ravel()


def covers(chart: CouplerCoordinates, q: np.ndarray, tol: float = 1e-9) -> bool:
    """Whether the chart reaches the configuration ``q`` (8,): its assembly branch is the
    reference's, so ``chart(chart.coordinates(q)) == q`` (rad, to ``tol``)."""
    q = np.asarray(q, float)
    return bool(np.abs(chart(chart.coordinates(q)) - q).max() <= tol)


def choose_crank_leg(chain: ClosedChain, configurations: list[np.ndarray]) -> int | None:
    """The crank leg whose chart reaches every one of ``configurations`` (each (8,) on the
    closure; the first fixes the branch) and keeps the largest
    :attr:`CouplerCoordinates.margin` (the smallest over them); ``None`` when no chart
    reaches them all (a follower's hip crosses its dead point between them on either
    chart)."""
    best = None
    for leg in chain.legs:
        m = CouplerCoordinates(chain, configurations[0], leg)
        if not all(covers(m, q) for q in configurations):
            continue
        worst = min(float(m.margin(m.coordinates(q))) for q in configurations)
        if best is None or worst > best[0]:
            best = (worst, leg)
    return None if best is None else best[1]


__all__ = ["CouplerCoordinates", "choose_crank_leg", "covers"]

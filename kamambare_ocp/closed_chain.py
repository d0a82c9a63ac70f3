"""Closed-chain dynamics of the pushing stage: two diagonal legs clinging (CasADi, symbolic).

Topology (docs/closed_chain.md)
-------------------------------
The kinematic loop ``surface -> leg r -> platform -> leg a -> surface`` is cut at the gripper of
the second clinging leg.  The spanning tree is one serial chain of 8 revolute joints:

* root: the surface, at the gripper joint frame ``G_r = A_r + L5 n`` of the *root* leg ``r``
  (the lower-numbered clinging leg, leg 1 in the paper's example), oriented as its foothold frame
  (``^O R_A = Rz(yaw_A)``, identity in the paper);
* leg r as a clinging chain (Table 1 rows, surface -> platform): joints theta4, theta3, theta2,
  theta1 of leg r, bodies tibia, femur, coxa and the hip body;
* the hip body of leg r carries the platform and the two *locked* legs in the air (section 5,
  condition 2) as one rigid composite body: their masses and inertias count;
* leg a (the other clinging leg) as an air chain from the platform to its gripper (joints
  theta1..theta4 of leg a, bodies coxa, femur, tibia, gripper); the tip is its gripping point
  ``A_a``.

The gripper of the root leg is welded to the surface and is not part of the tree (its weight goes
straight into the surface; it is added back when the reaction at its gripping point is reported).

Loop closure: the tip frame of leg a equals its foothold frame (a 6-D weld),

    ``Phi(q) = [p_A(q) - A_a ; vee_skew(R_A(q) R_target^T)] = 0``   (3 position + 3 orientation),

with the constraint Jacobian ``J_c(q)`` (6 x 8) of the tip twist ``[v_A; omega]`` in {O} axes
(linear first), so that the conjugate multiplier ``lambda = [f; n]`` is the wrench the surface
applies on gripper a at ``A_a``, in {O} axes.  ``rank J_c = 6`` at every configuration met in the
pushing stage: mobility ``8 - 6 = 2`` (platform height and the four-bar angle).

Generalised coordinates (the state ordering)
--------------------------------------------
``q = [leg r theta1, theta2, theta3, theta4, leg a theta1, theta2, theta3, theta4]`` (rad), the
paper's angles, e.g. ``leg1_theta1 .. leg1_theta4, leg3_theta1 .. leg3_theta4``.  The tree order
is ``[r4, r3, r2, r1, a1, a2, a3, a4]``; :data:`TREE_ORDER` maps one to the other (an involution).
Torques are conjugate to ``q``.

Dynamics
--------
``M(q) qdd + b(q, qd) = tau + J_c(q)^T lambda``, with ``b`` the Coriolis, centrifugal and gravity
terms (gravity ``robot.gravity()`` in {O}) and ``tau`` the joint torques on the links.  An
optional ``armature`` (diagonal, kg m^2) is added to ``M``: the reflected rotor inertia
``n^2 J_m`` of the gear motors in the OCP.  Constrained forward dynamics (KKT)::

    [ M   J_c^T ] [  qdd    ]   [ tau - b                                   ]
    [ J_c   0   ] [ -lambda ] = [ -Jdot qd - 2 alpha J_c qd - alpha^2 Phi_p ]

(``alpha`` = 0: exact; ``alpha`` > 0: Baumgarte stabilisation, used by the simulation).

Passive joints (section 5, condition 3) are a matter of the caller: the hip joints theta1 of both
clinging legs get no motor torque, only the joint friction of eq. 60 (and, in the OCP, the
reflected inertia of their unpowered gear motor).  See :mod:`kamambare_ocp.stages.pushing`.

All functions are SX CasADi Functions, built once per instance.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from .dynamics import Body, SerialChain, air_chain, clinging_chain, forward_kinematics_chain, rnea
from .kinematics import JOINT_NAMES
from .robot import Robot
from .spatial import position, rot_z, rotation, rotation_log

#: ``q_tree = q[TREE_ORDER]`` and ``q = q_tree[TREE_ORDER]`` (the permutation is an involution).
TREE_ORDER = np.array([3, 2, 1, 0, 4, 5, 6, 7])

#: Index of joint ``theta_j`` of the root leg (``ROOT``) and of the other leg (``OTHER``) in q.
ROOT = {1: 0, 2: 1, 3: 2, 4: 3}
OTHER = {1: 4, 2: 5, 3: 6, 4: 7}


@dataclass(frozen=True)
class RigidBody:
    """Mass (kg), centre of mass (3,) and inertia about it (3, 3) in some frame."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray

    def transformed(self, T: np.ndarray) -> RigidBody:
        """The same body seen from a frame in which the current frame is ``T`` (4, 4)."""
        R = T[:3, :3]
        return RigidBody(self.mass, R @ self.com + T[:3, 3], R @ self.inertia @ R.T)


def combine(bodies: list[RigidBody]) -> RigidBody:
    """One rigid body from several (parallel-axis theorem), all in the same frame."""
    m = sum(b.mass for b in bodies)
    if m <= 0:
        return RigidBody(0.0, np.zeros(3), np.zeros((3, 3)))
    c = sum(b.mass * b.com for b in bodies) / m
    inertia = np.zeros((3, 3))
    for b in bodies:
        d = b.com - c
        inertia += b.inertia + b.mass * (d @ d * np.eye(3) - np.outer(d, d))
    return RigidBody(m, c, inertia)


def platform_body(robot: Robot, locked: Mapping[int, np.ndarray]) -> RigidBody:
    """The platform with the locked legs as one rigid body, in the platform frame {P}.

    The platform's own mass and (isotropic) inertia are those of Table 2 row L1, centred at P
    (ASSUMPTION, the same as tests/pinocchio_reference.py).  Each locked leg contributes its air
    chain bodies (coxa, femur, tibia, gripper) at the given joint angles ``[theta1..theta4]``.
    """
    link = robot.links["L1"]
    parts = [RigidBody(link.mass, np.zeros(3), link.inertia * np.eye(3))]
    for leg, q in locked.items():
        ch = air_chain(robot, leg)
        frames = forward_kinematics_chain(ch, ca.DM(np.asarray(q, float)))
        for body, T in zip(ch.bodies, frames[:-1], strict=False):
            Tn = np.array(ca.evalf(T), dtype=float)
            parts.append(RigidBody(body.mass, body.com, body.inertia).transformed(Tn))
    return combine(parts)


def closed_chain_tree(
    robot: Robot, root_leg: int, other_leg: int, locked: Mapping[int, np.ndarray]
) -> tuple[SerialChain, np.ndarray]:
    """The 8-joint spanning tree (tree order) and ``^J T_P``, the platform frame in the root
    leg's hip joint frame."""
    cr = clinging_chain(robot, root_leg)
    ca_ = air_chain(robot, other_leg)
    T_J_P = np.asarray(cr.tip, float)
    pb = platform_body(robot, locked).transformed(T_J_P)
    hip = cr.bodies[3]
    bodies = [
        *cr.bodies[:3],
        Body("platform", hip.placement, hip.axis_sign, pb.mass, pb.com, pb.inertia),
    ]
    first = ca_.bodies[0]
    bodies.append(
        Body(
            first.name,
            T_J_P @ first.placement,
            first.axis_sign,
            first.mass,
            first.com,
            first.inertia,
        )
    )
    bodies.extend(ca_.bodies[1:])
    return SerialChain(tuple(bodies), np.asarray(ca_.tip, float)), T_J_P


class ClosedChain:
    """Symbolic model of the closed chain formed by two clinging legs.

    Parameters
    ----------
    robot
        The robot description.
    footholds
        ``{leg: (3,)}`` gripping points in {O} (m) of the two clinging legs (a diagonal pair).
    locked
        ``{leg: (4,)}`` joint angles ``theta1..theta4`` (rad) of the legs in the air, locked
        to the platform (their mass and inertia are added to it).  May be empty.
    foothold_yaw
        ``{leg: yaw}`` (rad) of each foothold frame about the surface normal (0: ``^O R_A = I``,
        the paper's assumption, eqs. 2-4).
    armature
        Inertia added to the diagonal of M (kg m^2), scalar or (8,) in q order.
    """

    def __init__(
        self,
        robot: Robot,
        footholds: Mapping[int, np.ndarray],
        locked: Mapping[int, np.ndarray] | None = None,
        foothold_yaw: Mapping[int, float] | None = None,
        armature: float | np.ndarray = 0.0,
    ) -> None:
        legs = sorted(int(k) for k in footholds)
        if legs not in ([1, 3], [2, 4]):
            raise ValueError(f"the clinging legs must be a diagonal pair, got {legs}")
        self.robot = robot
        self.root_leg, self.other_leg = legs
        self.legs = (self.root_leg, self.other_leg)
        self.footholds = {k: np.asarray(v, float).reshape(-1) for k, v in footholds.items()}
        for k, v in self.footholds.items():
            if v.size == 2:
                self.footholds[k] = np.r_[v, 0.0]
        self.locked = {int(k): np.asarray(v, float) for k, v in (locked or {}).items()}
        self.foothold_yaw = {k: 0.0 for k in legs}
        if foothold_yaw:
            self.foothold_yaw.update({int(k): float(v) for k, v in foothold_yaw.items()})
        self.armature = np.broadcast_to(np.asarray(armature, float), (8,)).copy()
        self.chain, self.T_J_P = closed_chain_tree(
            robot, self.root_leg, self.other_leg, self.locked
        )
        L5 = robot.L["L5"]
        y0 = self.foothold_yaw[self.root_leg]
        self.T_O_G = np.eye(4)
        self.T_O_G[:3, :3] = np.array(ca.evalf(rot_z(y0)))
        self.T_O_G[:3, 3] = self.footholds[self.root_leg] + np.array([0.0, 0.0, L5])
        ya = self.foothold_yaw[self.other_leg]
        self.T_O_target = np.eye(4)
        self.T_O_target[:3, :3] = np.array(ca.evalf(rot_z(ya)))
        self.T_O_target[:3, 3] = self.footholds[self.other_leg]
        self.gravity_O = np.array(robot.gravity(), float)
        self.gravity_base = self.T_O_G[:3, :3].T @ self.gravity_O

    # ------------------------------------------------------------------ names and indices
    @property
    def joint_names(self) -> list[str]:
        """``leg<l>_theta<j>`` in q order."""
        return [f"leg{leg}_{j}" for leg in self.legs for j in JOINT_NAMES]

    def index(self, leg: int, joint: int) -> int:
        """Position of ``theta_joint`` of ``leg`` in q."""
        if leg == self.root_leg:
            return ROOT[joint]
        if leg == self.other_leg:
            return OTHER[joint]
        raise ValueError(f"leg {leg} is not clinging")

    @staticmethod
    def to_tree(v: ca.SX) -> ca.SX:
        """q order -> tree order (also tree -> q)."""
        return ca.vertcat(*[v[int(k)] for k in TREE_ORDER])

    # ------------------------------------------------------------------ kinematics
    def _frames(self, q: ca.SX) -> list[ca.SX]:
        """World placements of the 8 joint frames (tree order) and of the tip A_a."""
        fr = forward_kinematics_chain(self.chain, self.to_tree(q))
        T0 = ca.DM(self.T_O_G)
        return [T0 @ T for T in fr]

    def _platform_T(self, q: ca.SX) -> ca.SX:
        return self._frames(q)[3] @ ca.DM(self.T_J_P)

    @cached_property
    def kinematics(self) -> ca.Function:
        """``q -> T_O_P (4,4), T_O_A (4,4) of the cut gripper, hips (3, 2) in leg order``."""
        q = ca.SX.sym("q", 8)
        fr = self._frames(q)
        T_P = fr[3] @ ca.DM(self.T_J_P)
        T_A = fr[-1]
        E_r = position(fr[3])
        E_a = position(fr[4])  # joint 1 of the other leg sits at its hip
        return ca.Function(
            "closed_chain_kinematics",
            [q],
            [T_P, T_A, ca.horzcat(E_r, E_a)],
            ["q"],
            ["T_O_P", "T_O_A", "hips"],
        )

    @cached_property
    def points(self) -> ca.Function:
        """``q -> points (3, k)`` in {O}: for each clinging leg its gripper joint G, knee, joint 2
        (D) and hip (E), then the platform centre; names in :attr:`point_names`."""
        q = ca.SX.sym("q", 8)
        fr = self._frames(q)
        # tree frames: 0 = joint 4 of root (at G_r), 1 = joint 3 (knee), 2 = joint 2 (D),
        # 3 = joint 1 (hip E_r); 4 = joint 1 of other (hip E_a), 5 = joint 2 (D_a),
        # 6 = joint 3 (knee_a), 7 = joint 4 (G_a)
        pts = [position(fr[k]) for k in (0, 1, 2, 3, 7, 6, 5, 4)]
        pts.append(position(fr[3] @ ca.DM(self.T_J_P)))
        return ca.Function("closed_chain_points", [q], [ca.horzcat(*pts)], ["q"], ["p"])

    @property
    def point_names(self) -> list[str]:
        """Names of the columns of :attr:`points`."""
        out = []
        for leg in self.legs:
            out += [
                f"leg{leg}_gripper_joint",
                f"leg{leg}_knee",
                f"leg{leg}_joint2",
                f"leg{leg}_hip",
            ]
        return out + ["platform"]

    @cached_property
    def closure(self) -> ca.Function:
        """``q -> Phi (6)``: tip position error (m) and ``vee((R R_t^T - R_t R^T) / 2)`` ({O} axes,
        so that ``dPhi/dt = J_c qd`` on the manifold: consistent Baumgarte terms)."""
        q = ca.SX.sym("q", 8)
        T = self._frames(q)[-1]
        Rt = ca.DM(self.T_O_target[:3, :3])
        r = ca.vertcat(
            position(T) - ca.DM(self.T_O_target[:3, 3]), rotation_log(rotation(T) @ Rt.T)
        )
        return ca.Function("closure", [q], [r], ["q"], ["phi"])

    @cached_property
    def constraint_jacobian(self) -> ca.Function:
        """``q -> J_c (6, 8)``: rows ``[v_A; omega]`` of the cut gripper in {O} axes."""
        q = ca.SX.sym("q", 8)
        T = self._frames(q)[-1]
        R = rotation(T)
        Jv = ca.jacobian(position(T), q)
        cols = []
        for k in range(8):
            W = ca.reshape(ca.jacobian(ca.vec(R), q[k]), 3, 3) @ R.T
            cols.append(ca.vertcat(W[2, 1], W[0, 2], W[1, 0]))
        return ca.Function("J_c", [q], [ca.vertcat(Jv, ca.horzcat(*cols))], ["q"], ["J"])

    @cached_property
    def jdot_qd(self) -> ca.Function:
        """``(q, qd) -> Jdot_c qd (6)``."""
        q, qd = ca.SX.sym("q", 8), ca.SX.sym("qd", 8)
        Jqd = self.constraint_jacobian(q) @ qd
        return ca.Function("Jdot_qd", [q, qd], [ca.jacobian(Jqd, q) @ qd], ["q", "qd"], ["a"])

    # ------------------------------------------------------------------ dynamics
    def rnea_expr(
        self, q: ca.SX, qd: ca.SX, qdd: ca.SX, lam: ca.SX | None, gravity: bool = True
    ) -> tuple[ca.SX, ca.SX, ca.SX]:
        """RNEA of the tree with the wrench ``lam = [f; n]`` ({O} axes, at A_a) on the cut gripper.

        Returns ``tau`` (8, q order, armature term included) with ``tau = M qdd + b - J_c^T lam``,
        and the force and moment (at G_r, {O} axes) that the surface exerts on the root tibia.
        """
        z3 = ca.SX.zeros(3)
        g = ca.DM(self.gravity_base) if gravity else z3
        tip = None
        if lam is not None:
            RA = rotation(self._frames(q)[-1])
            tip = ca.vertcat(RA.T @ lam[:3], RA.T @ lam[3:])
        tau_t, fb, nb = rnea(
            self.chain, self.to_tree(q), self.to_tree(qd), self.to_tree(qdd), z3, z3, z3, z3, g, tip
        )
        R0 = ca.DM(self.T_O_G[:3, :3])
        tau = self.to_tree(tau_t) + ca.DM(self.armature) * qdd
        return tau, R0 @ fb, R0 @ nb

    @cached_property
    def mass_matrix(self) -> ca.Function:
        """``q -> M (8, 8)`` (kg m^2, armature included)."""
        q, a = ca.SX.sym("q", 8), ca.SX.sym("qdd", 8)
        tau, _, _ = self.rnea_expr(q, ca.SX.zeros(8), a, None, gravity=False)
        return ca.Function("M", [q], [ca.jacobian(tau, a)], ["q"], ["M"])

    @cached_property
    def bias(self) -> ca.Function:
        """``(q, qd) -> b (8)``: Coriolis, centrifugal and gravity torques (N m)."""
        q, qd = ca.SX.sym("q", 8), ca.SX.sym("qd", 8)
        tau, _, _ = self.rnea_expr(q, qd, ca.SX.zeros(8), None)
        return ca.Function("b", [q, qd], [tau], ["q", "qd"], ["b"])

    @cached_property
    def inverse_dynamics(self) -> ca.Function:
        """``(q, qd, qdd, lambda) -> tau (8), wrench_root (6), wrench_other (6)``.

        ``tau = M qdd + b - J_c^T lambda`` are the joint torques that produce the motion when the
        surface applies ``lambda`` on the cut gripper.  The wrenches ``[f; n]`` (N, N m) are those
        the surface applies on each clinging gripper at its gripping point, in {O} axes:
        ``wrench_other = lambda``; ``wrench_root`` is the root reaction of the RNEA moved from
        G_r to A_r, plus the weight of the root leg's (welded) gripper.
        """
        q, qd, qdd, lam = (
            ca.SX.sym(k, n) for k, n in (("q", 8), ("qd", 8), ("qdd", 8), ("lambda", 6))
        )
        tau, f, n = self.rnea_expr(q, qd, qdd, lam)
        w_root = self._root_wrench(f, n)
        return ca.Function(
            "closed_chain_id",
            [q, qd, qdd, lam],
            [tau, w_root, lam],
            ["q", "qd", "qdd", "lambda"],
            ["tau", "wrench_root", "wrench_other"],
        )

    def root_wrench(self, f: ca.SX, n: ca.SX) -> ca.SX:
        """Surface wrench ``[f; n]`` (6,) on the root gripper at A_r ({O} axes) from the
        tree's base reaction at G_r (the last two outputs of :meth:`rnea_expr`)."""
        return self._root_wrench(f, n)

    def _root_wrench(self, f: ca.SX, n: ca.SX) -> ca.SX:
        """Surface wrench on the root gripper at A_r from the tree's base reaction at G_r."""
        L5 = self.robot.L["L5"]
        m5 = self.robot.links["L5"].mass
        zG = ca.DM(self.T_O_G[:3, 2])
        g = ca.DM(self.gravity_O)
        # the gripper (A_r -> G_r, centre of mass at mid-segment) is static:
        #   F_surf + m5 g - f = 0,  n_surf + (c5 - A) x m5 g - [n + (G - A) x f] = 0
        f_s = f - m5 * g
        n_s = n + ca.cross(L5 * zG, f) - ca.cross(0.5 * L5 * zG, m5 * g)
        return ca.vertcat(f_s, n_s)

    def kkt(self, q: ca.SX, qd: ca.SX, tau: ca.SX, alpha: float = 0.0) -> tuple[ca.SX, ca.SX]:
        """Constrained forward dynamics (expressions): ``qdd, lambda``."""
        M = self.mass_matrix(q)
        b = self.bias(q, qd)
        J = self.constraint_jacobian(q)
        rhs_c = -self.jdot_qd(q, qd)
        if alpha:
            rhs_c = rhs_c - 2 * alpha * (J @ qd) - alpha**2 * self.closure(q)
        K = ca.blockcat([[M, J.T], [J, ca.SX.zeros(6, 6)]])
        sol = ca.solve(K, ca.vertcat(tau - b, rhs_c))
        return sol[:8], -sol[8:]

    @cached_property
    def forward_dynamics(self) -> ca.Function:
        """``(q, qd, tau) -> qdd (8), lambda (6)`` by the KKT system (exact, no stabilisation)."""
        q, qd, tau = (ca.SX.sym(k, 8) for k in ("q", "qd", "tau"))
        qdd, lam = self.kkt(q, qd, tau)
        return ca.Function(
            "closed_chain_fd", [q, qd, tau], [qdd, lam], ["q", "qd", "tau"], ["qdd", "lambda"]
        )

    @cached_property
    def energy(self) -> ca.Function:
        """``(q, qd) -> kinetic, potential`` (J); the potential is zero at the origin of {O}.

        The kinetic energy includes the armature; the root gripper (welded) is left out.
        """
        q, qd = ca.SX.sym("q", 8), ca.SX.sym("qd", 8)
        ke = 0.5 * ca.dot(qd, self.mass_matrix(q) @ qd)
        fr = self._frames(q)
        g = ca.DM(self.gravity_O)
        pe = 0
        for body, T in zip(self.chain.bodies, fr[:-1], strict=True):
            c = position(T) + rotation(T) @ ca.DM(body.com)
            pe = pe - body.mass * ca.dot(g, c)
        return ca.Function(
            "closed_chain_energy", [q, qd], [ke, pe], ["q", "qd"], ["kinetic", "potential"]
        )

    # ------------------------------------------------------------------ numerics
    def project(
        self,
        q0: np.ndarray,
        tol: float = 1e-13,
        max_iter: int = 50,
        fixed: np.ndarray | None = None,
    ) -> np.ndarray:
        """Newton (Gauss-Newton, minimum-norm step) projection of ``q0`` onto ``Phi(q) = 0``.

        ``fixed`` (8,) bool: coordinates that are not changed.  Raises ``RuntimeError`` if the
        projection does not converge.
        """
        q = np.array(q0, dtype=float)
        free = np.ones(8, bool) if fixed is None else ~np.asarray(fixed, bool)
        for _ in range(max_iter):
            r = np.array(self.closure(q), dtype=float).ravel()
            if np.abs(r).max() < tol:
                return q
            J = np.array(self._closure_jac(q), dtype=float)[:, free]
            dq = np.linalg.lstsq(J, -r, rcond=None)[0]
            q[free] += dq
        r = np.array(self.closure(q), dtype=float).ravel()
        if np.abs(r).max() < 1e3 * tol:
            return q
        raise RuntimeError(f"closure projection did not converge (|Phi| = {np.abs(r).max():.2e})")

    @cached_property
    def _closure_jac(self) -> ca.Function:
        q = ca.SX.sym("q", 8)
        return ca.Function("dphi", [q], [ca.jacobian(self.closure(q), q)])

    def tangent_basis(self, q: np.ndarray) -> np.ndarray:
        """Orthonormal basis (8, 8 - rank) of the null space of ``J_c(q)``."""
        J = np.array(self.constraint_jacobian(q), dtype=float)
        _, s, Vt = np.linalg.svd(J)
        rank = int((s > 1e-9 * s[0]).sum())
        return Vt[rank:].T

    def configuration(self, q_by_leg: Mapping[int, np.ndarray]) -> np.ndarray:
        """q (8,) from ``{leg: [theta1..theta4]}`` of the two clinging legs."""
        return np.r_[
            np.asarray(q_by_leg[self.root_leg], float), np.asarray(q_by_leg[self.other_leg], float)
        ]

    def platform_pose(self, q: np.ndarray) -> tuple[np.ndarray, float]:
        """Platform centre (3,) and yaw (rad, about the surface normal) at a configuration."""
        T = np.array(self.kinematics(q)[0], dtype=float)
        return T[:3, 3], math.atan2(T[1, 0], T[0, 0])


def min_norm_split(
    M: np.ndarray,
    b: np.ndarray,
    J: np.ndarray,
    qdd: np.ndarray,
    tau_passive: np.ndarray,
    driven: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The paper's minimum-norm (pseudo-inverse) split of the actuator torques (eq. 64).

    Solves ``min |tau_a|^2`` subject to ``M qdd + b = S^T tau_a + tau_passive + J^T lambda``
    (``S`` selects the ``driven`` joints).  KKT: ``tau_a = S w`` with ``J w = 0``, i.e. the
    actuator torques lie in the image of the feasible velocities; equivalently
    ``tau_a = (N^T S^T)^+ N^T (M qdd + b - tau_passive)``, ``N`` a null-space basis of ``J``.

    Returns ``tau_a`` (n_driven,), ``lambda`` (6,), ``w`` (8,).
    """
    driven = np.asarray(driven, int)
    S = np.zeros((len(driven), 8))
    S[np.arange(len(driven)), driven] = 1.0
    r = M @ qdd + b - tau_passive
    nd = len(driven)
    # unknowns [tau_a (nd), lambda (6), w (8)]
    K = np.zeros((8 + 6 + nd, nd + 6 + 8))
    rhs = np.zeros(8 + 6 + nd)
    K[:8, :nd] = S.T
    K[:8, nd : nd + 6] = J.T
    rhs[:8] = r
    K[8:14, nd + 6 :] = J
    K[14:, :nd] = np.eye(nd)
    K[14:, nd + 6 :] = -S
    sol = np.linalg.solve(K, rhs) if K.shape[0] == K.shape[1] else np.linalg.lstsq(K, rhs)[0]
    return sol[:nd], sol[nd : nd + 6], sol[nd + 6 :]


def wrench_transform(
    f: np.ndarray, n: np.ndarray, p_from: np.ndarray, p_to: np.ndarray
) -> np.ndarray:
    """Move a wrench ``[f; n]`` (moment about ``p_from``) to the point ``p_to``."""
    return np.r_[f, n + np.cross(p_from - p_to, f)]


__all__ = [
    "OTHER",
    "ROOT",
    "TREE_ORDER",
    "ClosedChain",
    "RigidBody",
    "closed_chain_tree",
    "combine",
    "min_norm_split",
    "platform_body",
    "wrench_transform",
]

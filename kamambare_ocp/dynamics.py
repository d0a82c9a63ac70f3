"""Rigid-body dynamics of a leg by recursive Newton-Euler (eqs. 65-72) in CasADi.

A leg is a serial chain of revolute joints on a moving base (the platform in the air, the surface
when it clings).  Body ``k``'s frame is its *joint frame*: ``^{k-1}T_k = placement_k Rz(s_k q_k)``
with a constant ``placement_k`` and axis sign ``s_k = +-1`` (the paper's angle turns the body
about ``+z`` when the chain runs surface -> platform and about ``-z`` when it runs platform ->
gripper, eqs. 8-10).  Velocities are classical (as in the paper and Tsai 1999): angular velocity
and velocity of the frame origin, both in the body frame; spatial vectors are ordered
``[linear; angular]`` as in Pinocchio.

Everything is symbolic (SX) so that the transcription can expand it into Ipopt's graph.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from .kinematics import LegKinematics
from .robot import Robot
from .spatial import hx, hz, inv_homog, position, rotation, tx, tz


@dataclass(frozen=True)
class Body:
    """A rigid body of a serial chain.

    Attributes
    ----------
    name
        Link name.
    placement
        ``(4, 4)`` constant transform from the parent joint frame to this joint frame at q = 0.
    axis_sign
        +1 if the joint turns the body about ``+z`` of its joint frame, -1 about ``-z``.
    mass
        kg.
    com
        ``(3,)`` centre of mass in the joint frame, m.
    inertia
        ``(3, 3)`` inertia about the centre of mass in the joint frame, kg m^2.
    """

    name: str
    placement: np.ndarray
    axis_sign: float
    mass: float
    com: np.ndarray
    inertia: np.ndarray


@dataclass(frozen=True)
class SerialChain:
    """A serial chain of revolute joints: ``bodies[k]`` follows joint ``k``.

    ``tip`` is the constant transform from the last joint frame to the tip frame.
    """

    bodies: tuple[Body, ...]
    tip: np.ndarray

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.bodies)


def _dm(T: ca.DM | np.ndarray) -> np.ndarray:
    return np.array(ca.DM(T), dtype=float)


def _link_inertia(robot: Robot, key: str) -> tuple[float, float]:
    link = robot.links[key]
    return link.mass, link.inertia


def air_chain(robot: Robot, leg: int) -> SerialChain:
    """The leg in the air: base = platform frame {P}, joints 1, 2, 3, 4, tip = gripper point A.

    The joint vector is the paper's ``[theta1, theta2, theta3, theta4]``.
    """
    k = LegKinematics(robot, leg)
    L = robot.L
    rows = k.rows
    # Row k of Table 1 is ^{k-1}T_k = X_k Rz(theta_k) Z_k, with X_k = RotX(alpha) TransX(a) and
    # Z_k = TransZ(d).
    # Its inverse (platform side -> gripper side) is Z_k^-1 Rz(-theta_k) X_k^-1.
    X = {j: _dm(hx(rows[j].alpha_prev) @ tx(rows[j].a_prev)) for j in (1, 2, 3, 4)}
    Z = {j: _dm(tz(rows[j].d)) for j in (1, 2, 3, 4)}
    Xi = {j: np.linalg.inv(X[j]) for j in X}
    Zi = {j: np.linalg.inv(Z[j]) for j in Z}
    T_P_E = _dm(k.T_P_Pl) @ np.linalg.inv(_dm(k.platform_row))
    placements = {
        1: T_P_E @ Zi[1],
        2: Xi[1] @ Zi[2],
        3: Xi[2] @ Zi[3],
        4: Xi[3] @ Zi[4],
    }
    # DH link frames relative to the joint frames: D = J1 X1^-1 (coxa), C = J2 X2^-1 (femur),
    # B = J3 X3^-1 (tibia), G = J4 X4^-1 (gripper).
    # Centres of mass (ASSUMPTION: mid-segment) in the DH link frames:
    com_dh = {
        1: np.array([L["L2"] / 2, 0.0, 0.0]),  # coxa: D -> E along +x_D
        2: np.array([L["L3"] / 2, 0.0, 0.0]),  # femur: C -> D along +x_C
        3: np.array([0.0, 0.0, -L["L4"] / 2]),  # tibia: G -> B along +z_B, B at the knee
        4: np.array([0.0, 0.0, -L["L5"] / 2]),  # gripper: A -> G along +z_G
    }
    keys = {1: "L2", 2: "L3", 3: "L4", 4: "L5"}
    bodies = []
    for j in (1, 2, 3, 4):
        F = Xi[j]  # joint frame -> DH link frame
        m, inertia = _link_inertia(robot, keys[j])
        com = (F @ np.r_[com_dh[j], 1.0])[:3]
        Ic = F[:3, :3] @ (inertia * np.eye(3)) @ F[:3, :3].T
        bodies.append(Body(robot.links[keys[j]].name, placements[j], -1.0, m, com, Ic))
    tip = Xi[4] @ _dm(tz(-L["L5"]))
    return SerialChain(tuple(bodies), tip)


def clinging_chain(robot: Robot, leg: int) -> SerialChain:
    """The clinging leg: base = gripper frame G (fixed to the surface), joints 4, 3, 2, 1.

    Bodies are tibia, femur, coxa and a massless hip body; the tip is the leg frame ``{P_l}``
    turned to the platform frame {P}.  The joint vector is ``[theta4, theta3, theta2, theta1]``.
    """
    k = LegKinematics(robot, leg)
    L = robot.L
    rows = k.rows
    keys = {4: "L4", 3: "L3", 2: "L2"}
    com_dh = {
        4: np.array([0.0, 0.0, -L["L4"] / 2]),
        3: np.array([L["L3"] / 2, 0.0, 0.0]),
        2: np.array([L["L2"] / 2, 0.0, 0.0]),
    }
    bodies = []
    for j in (4, 3, 2, 1):
        placement = _dm(rows[j].fixed_before())
        if j in keys:
            m, inertia = _link_inertia(robot, keys[j])
            com, Ic = com_dh[j], inertia * np.eye(3)
            name = robot.links[keys[j]].name
        else:
            m, com, Ic, name = 0.0, np.zeros(3), np.zeros((3, 3)), "hip"
        bodies.append(Body(name, placement, 1.0, m, com, Ic))
    tip = _dm(k.platform_row) @ np.linalg.inv(_dm(k.T_P_Pl))
    return SerialChain(tuple(bodies), tip)


def _joint_transform(body: Body, qk: ca.SX) -> tuple[ca.SX, ca.SX]:
    T = ca.DM(body.placement) @ hz(body.axis_sign * qk)
    return rotation(T), position(T)


def rnea(
    chain: SerialChain,
    q: ca.SX,
    qd: ca.SX,
    qdd: ca.SX,
    base_omega: ca.SX,
    base_vel: ca.SX,
    base_omegadot: ca.SX,
    base_acc: ca.SX,
    gravity_base: ca.SX,
    tip_wrench: ca.SX | None = None,
) -> tuple[ca.SX, ca.SX, ca.SX]:
    """Recursive Newton-Euler with a moving base (eqs. 65-72).

    Parameters
    ----------
    chain
        The serial chain.
    q, qd, qdd
        ``(n,)`` joint angles (rad), rates (rad/s), accelerations (rad/s^2).
    base_omega, base_vel
        ``(3,)`` angular velocity (rad/s) and velocity of the base origin (m/s), base frame.
    base_omegadot, base_acc
        ``(3,)`` angular acceleration and classical acceleration of the base origin, base frame.
    gravity_base
        ``(3,)`` gravity in the base frame, m/s^2.
    tip_wrench
        ``(6,)`` optional wrench ``[f; n]`` that the environment applies on the tip body at the
        tip frame origin, in the tip frame.

    Returns
    -------
    tau
        ``(n,)`` joint torques (N m) conjugate to ``q``.
    base_force, base_moment
        ``(3,)`` force (N) and moment (N m) that the base exerts on the chain, at the base origin,
        in the base frame.
    """
    n = chain.n
    ez = ca.DM([0, 0, 1])
    w, v = base_omega, base_vel
    wd = base_omegadot
    a = base_acc - gravity_base
    Rs, ps, ws, wds, F, N = [], [], [], [], [], []
    for k, body in enumerate(chain.bodies):
        R, p = _joint_transform(body, q[k])
        s = body.axis_sign
        zq = s * qd[k] * ez
        a = R.T @ (a + ca.cross(wd, p) + ca.cross(w, ca.cross(w, p)))
        v = R.T @ (v + ca.cross(w, p))
        w_new = R.T @ w + zq
        wd = R.T @ wd + ca.cross(R.T @ w, zq) + s * qdd[k] * ez
        w = w_new
        c = ca.DM(body.com)
        Ic = ca.DM(body.inertia)
        ac = a + ca.cross(wd, c) + ca.cross(w, ca.cross(w, c))
        F.append(body.mass * ac)
        N.append(Ic @ wd + ca.cross(w, Ic @ w))
        Rs.append(R)
        ps.append(p)
        ws.append(w)
        wds.append(wd)
    f = ca.SX.zeros(3)
    m = ca.SX.zeros(3)
    if tip_wrench is not None:
        Rt = ca.DM(chain.tip[:3, :3])
        pt = ca.DM(chain.tip[:3, 3])
        f = -(Rt @ tip_wrench[:3])
        m = -(Rt @ tip_wrench[3:]) + ca.cross(pt, f)
    tau = [None] * n
    for k in reversed(range(n)):
        c = ca.DM(chain.bodies[k].com)
        if k + 1 < n:
            Rn, pn = Rs[k + 1], ps[k + 1]
            fn, mn = Rn @ f, Rn @ m
            m_new = N[k] + mn + ca.cross(c, F[k]) + ca.cross(pn, fn)
            f_new = F[k] + fn
        else:
            m_new = N[k] + m + ca.cross(c, F[k])
            f_new = F[k] + f
        f, m = f_new, m_new
        tau[k] = chain.bodies[k].axis_sign * m[2]
    R0, p0 = Rs[0], ps[0]
    base_force = R0 @ f
    base_moment = R0 @ m + ca.cross(p0, base_force)
    return ca.vertcat(*tau), base_force, base_moment


def forward_kinematics_chain(chain: SerialChain, q: ca.SX) -> list[ca.SX]:
    """Joint-frame placements ``^base T_k`` for k = 1..n followed by the tip frame."""
    T = ca.SX.eye(4)
    out = []
    for k, body in enumerate(chain.bodies):
        T = T @ ca.DM(body.placement) @ hz(body.axis_sign * q[k])
        out.append(T)
    out.append(T @ ca.DM(chain.tip))
    return out


def energies(
    chain: SerialChain, q: ca.SX, qd: ca.SX, T_world_base: ca.SX, gravity_world: ca.SX
) -> tuple[ca.SX, ca.SX]:
    """Kinetic (J) and potential (J) energy of the chain's links on a *fixed* base."""
    frames = forward_kinematics_chain(chain, q)
    ke = 0
    pe = 0
    J_list = []
    for k, body in enumerate(chain.bodies):
        Tw = T_world_base @ frames[k]
        pc = position(Tw) + rotation(Tw) @ ca.DM(body.com)
        vc = ca.jacobian(pc, q) @ qd
        J_list.append(vc)
        # angular velocity in world from rotation derivative
        R = rotation(Tw)
        Rdot = ca.reshape(ca.jacobian(ca.vec(R), q) @ qd, 3, 3)
        W = Rdot @ R.T
        ww = ca.vertcat(W[2, 1], W[0, 2], W[1, 0])
        Iw = R @ ca.DM(body.inertia) @ R.T
        ke = ke + 0.5 * body.mass * ca.dot(vc, vc) + 0.5 * ca.dot(ww, Iw @ ww)
        pe = pe - body.mass * ca.dot(ca.DM(gravity_world), pc)
    return ke, pe


class LegDynamics:
    """CasADi Functions of a leg's dynamics (air chain, base = platform).

    Parameters
    ----------
    robot
        Robot description.
    leg
        Leg number 1..4.
    """

    def __init__(self, robot: Robot, leg: int) -> None:
        self.robot = robot
        self.leg = leg

    @cached_property
    def chain(self) -> SerialChain:
        """The leg's :func:`air_chain` (built on first use)."""
        return air_chain(self.robot, self.leg)

    @cached_property
    def inverse_dynamics_moving_base(self) -> ca.Function:
        """``(q, qd, qdd, omega, v, omegadot, a, g) -> tau, f_base, n_base`` (see :func:`rnea`)."""
        s = {k: ca.SX.sym(k, 4) for k in ("q", "qd", "qdd")}
        b = {k: ca.SX.sym(k, 3) for k in ("omega", "v", "omegadot", "a", "g")}
        tau, fb, nb = rnea(
            self.chain, s["q"], s["qd"], s["qdd"], b["omega"], b["v"], b["omegadot"], b["a"], b["g"]
        )
        names = ["q", "qd", "qdd", "omega", "v", "omegadot", "a", "g"]
        return ca.Function(
            f"rnea_moving_base_leg{self.leg}",
            [s["q"], s["qd"], s["qdd"], b["omega"], b["v"], b["omegadot"], b["a"], b["g"]],
            [tau, fb, nb],
            names,
            ["tau", "base_force", "base_moment"],
        )

    @cached_property
    def inverse_dynamics(self) -> ca.Function:
        """Fixed platform: ``(q, qd, qdd, g_P) -> tau (4,)``, gravity in {P}."""
        q, qd, qdd = (ca.SX.sym(k, 4) for k in ("q", "qd", "qdd"))
        g = ca.SX.sym("g", 3)
        z = ca.SX.zeros(3)
        tau, _, _ = rnea(self.chain, q, qd, qdd, z, z, z, z, g)
        return ca.Function(
            f"rnea_leg{self.leg}", [q, qd, qdd, g], [tau], ["q", "qd", "qdd", "g"], ["tau"]
        )

    @cached_property
    def mass_matrix(self) -> ca.Function:
        """``q -> M (4, 4)``, kg m^2 (columns of RNEA with unit accelerations; CRBA equivalent)."""
        q, qdd = ca.SX.sym("q", 4), ca.SX.sym("qdd", 4)
        z = ca.SX.zeros(3)
        tau, _, _ = rnea(self.chain, q, ca.SX.zeros(4), qdd, z, z, z, z, z)
        M = ca.jacobian(tau, qdd)
        return ca.Function(f"mass_matrix_leg{self.leg}", [q], [M], ["q"], ["M"])

    @cached_property
    def bias(self) -> ca.Function:
        """``(q, qd, g_P) -> b (4,)``: Coriolis, centrifugal and gravity torques, N m."""
        q, qd = ca.SX.sym("q", 4), ca.SX.sym("qd", 4)
        g = ca.SX.sym("g", 3)
        z = ca.SX.zeros(3)
        tau, _, _ = rnea(self.chain, q, qd, ca.SX.zeros(4), z, z, z, z, g)
        return ca.Function(f"bias_leg{self.leg}", [q, qd, g], [tau], ["q", "qd", "g"], ["b"])

    @cached_property
    def forward_dynamics(self) -> ca.Function:
        """``(q, qd, tau, g_P) -> qdd``: ``M^-1 (tau - b)`` (ABA equivalent)."""
        q, qd, tau = (ca.SX.sym(k, 4) for k in ("q", "qd", "tau"))
        g = ca.SX.sym("g", 3)
        qdd = ca.solve(self.mass_matrix(q), tau - self.bias(q, qd, g))
        return ca.Function(
            f"fd_leg{self.leg}", [q, qd, tau, g], [qdd], ["q", "qd", "tau", "g"], ["qdd"]
        )

    @cached_property
    def tip_frame(self) -> ca.Function:
        """``q -> T_P_A``: tip placement from the chain (must equal the kinematics module's)."""
        q = ca.SX.sym("q", 4)
        return ca.Function("tip", [q], [forward_kinematics_chain(self.chain, q)[-1]], ["q"], ["T"])

    def energy(self, T_O_P: np.ndarray, gravity_O: np.ndarray) -> ca.Function:
        """``(q, qd) -> kinetic, potential`` (J) on a platform fixed at ``T_O_P``."""
        q, qd = ca.SX.sym("q", 4), ca.SX.sym("qd", 4)
        ke, pe = energies(self.chain, q, qd, ca.DM(T_O_P), ca.DM(gravity_O))
        return ca.Function("energy", [q, qd], [ke, pe], ["q", "qd"], ["kinetic", "potential"])


__all__ = [
    "Body",
    "LegDynamics",
    "SerialChain",
    "air_chain",
    "clinging_chain",
    "energies",
    "forward_kinematics_chain",
    "inv_homog",
    "rnea",
]

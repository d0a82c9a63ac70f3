"""Denavit-Hartenberg kinematics of Kamambare I in CasADi (symbolic, SX).

Frames (paper's names, Table 1 and Fig. 3), per leg ``l``:

* ``{O}``   surface frame: z normal to the surface (away from it), y the climbing direction.
* ``A_l``   the gripping point on the surface.
* ``G_l``   gripper/tibia joint frame, ``A_l + L5 n``: the base of the DH chain of Table 1.  The
  paper assumes ``^O R_A = ^A R_B = I`` (eqs. 2-4), so a clinging gripper frame is aligned with {O}.
* ``B_l, C_l, D_l, E_l`` the frames of links 4 (tibia), 3 (femur), 2 (coxa) and of the hip on the
  platform; ``B`` and ``C`` share the knee origin, ``D`` is at joint 2, ``E`` at joint 1.
* ``P_l``  the platform centre seen from leg l (last row of Table 1); ``{P}`` the platform frame,
  ``^P R_{P_l} = Rz(beta_l)``.

Joint vector of a leg: ``q = [theta1, theta2, theta3, theta4]`` (rad), joint 1 at the hip.

Two chains use the same DH rows:

* clinging (pushing stage, eqs. 1-7): ``^O T_P = ^O T_G  prod_rows DH  ^E T_P_l  ^P_l T_P``;
* in the air (eqs. 8-10): the inverse, from the platform to the gripper.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from .robot import Robot
from .spatial import dh_modified, homog, hz, inv_homog, position, rotation, tz

JOINT_NAMES = ("theta1", "theta2", "theta3", "theta4")


@dataclass(frozen=True)
class DHRowValues:
    """A DH row with numeric lengths."""

    joint: int
    alpha_prev: float
    a_prev: float
    d: float

    def transform(self, theta: ca.SX) -> ca.SX:
        """``^{i-1}T_i(theta)`` of this row (surface side -> platform side)."""
        return dh_modified(self.alpha_prev, self.a_prev, theta, self.d)

    def fixed_before(self) -> ca.DM:
        """``RotX(alpha) TransX(a) TransZ(d)``: the part of the row that does not move.

        ``RotZ(theta)`` and ``TransZ(d)`` commute, so ``^{i-1}T_i = fixed_before() RotZ(theta)``.
        """
        return ca.DM(dh_modified(self.alpha_prev, self.a_prev, 0.0, self.d))


class LegKinematics:
    """Symbolic kinematics of one leg of Kamambare I.

    Parameters
    ----------
    robot
        The robot description.
    leg
        Leg number 1..4 (sets where its hip sits on the platform).
    """

    def __init__(self, robot: Robot, leg: int) -> None:
        if leg not in (1, 2, 3, 4):
            raise ValueError(f"leg must be 1..4, got {leg}")
        self.robot = robot
        self.leg = leg
        self.L = robot.L
        rows = {r.joint: r for r in robot.dh_table}
        self.rows = {
            j: DHRowValues(
                j, rows[j].alpha_prev, robot.length(rows[j].a_prev), robot.length(rows[j].d)
            )
            for j in (4, 3, 2, 1)
        }
        pr = robot.platform_row
        self.platform_row = dh_modified(
            pr.alpha_prev, robot.length(pr.a_prev), 0.0, robot.length(pr.d)
        )
        gamma = math.radians(robot.platform.corner_angle_deg[leg])
        #: angle of the leg frame {P_l} in {P}: x_{P_l} points from the hip E_l to the centre P.
        self.beta = gamma + math.pi
        self.T_P_Pl = ca.DM(hz(self.beta))

    # ------------------------------------------------------------------ building blocks
    def gripper_to_hip(self, q: ca.SX) -> list[ca.SX]:
        """Transforms ``^G T_B, ^G T_C, ^G T_D, ^G T_E`` (clinging chain, Table 1)."""
        T = ca.SX.eye(4)
        out = []
        for j in (4, 3, 2, 1):
            T = T @ self.rows[j].transform(q[j - 1])
            out.append(T)
        return out

    def T_G_P(self, q: ca.SX) -> ca.SX:
        """``^G T_P``: platform frame {P} seen from the gripper frame of this leg."""
        T_G_E = self.gripper_to_hip(q)[-1]
        return T_G_E @ self.platform_row @ inv_homog(self.T_P_Pl)

    def T_P_frames(self, q: ca.SX) -> dict[str, ca.SX]:
        """Leg frames seen from {P} (leg in the air): E, D, C (knee), G (gripper joint), A (tip)."""
        T_P_G = inv_homog(self.T_G_P(q))
        frames_G = dict(zip(("B", "C", "D", "E"), self.gripper_to_hip(q), strict=True))
        out = {k: T_P_G @ v for k, v in frames_G.items()}
        out["G"] = T_P_G
        out["A"] = T_P_G @ tz(-self.L["L5"])
        return out

    # ------------------------------------------------------------------ casadi functions
    @cached_property
    def fk_air(self) -> ca.Function:
        """Leg in the air (eqs. 8-10): ``q (4,) -> T_P_A, p_tip, p_gripper_joint, p_knee,
        p_joint2, p_hip``.

        ``T_P_A`` (4, 4) is the gripper-tip frame; the positions (3,) are the tip A, the gripper
        joint G, the knee C (joint 3), joint 2 (D) and the hip E (joint 1), all in {P}, m.
        """
        q = ca.SX.sym("q", 4)
        fr = self.T_P_frames(q)
        return ca.Function(
            f"fk_air_leg{self.leg}",
            [q],
            [
                fr["A"],
                position(fr["A"]),
                position(fr["G"]),
                position(fr["C"]),
                position(fr["D"]),
                position(fr["E"]),
            ],
            ["q"],
            ["T_P_A", "p_tip", "p_gripper_joint", "p_knee", "p_joint2", "p_hip"],
        )

    @cached_property
    def fk_clinging(self) -> ca.Function:
        """Clinging leg (eqs. 1-7): ``q, p_A (3), yaw_A -> T_O_P (4x4)`` of the platform.

        ``p_A`` is the gripping point in {O}; ``yaw_A`` the gripper frame's turn about the surface
        normal (0 in the paper, ``^O R_A = I``).
        """
        q = ca.SX.sym("q", 4)
        pA = ca.SX.sym("p_A", 3)
        yaw = ca.SX.sym("yaw_A")
        T_O_G = homog(ca.SX(hz(yaw)[:3, :3]), pA + ca.vertcat(0, 0, self.L["L5"]))
        T = T_O_G @ self.T_G_P(q)
        return ca.Function(
            f"fk_clinging_leg{self.leg}", [q, pA, yaw], [T], ["q", "p_A", "yaw_A"], ["T_O_P"]
        )

    @cached_property
    def jacobian_air(self) -> ca.Function:
        """Gripper Jacobian (eq. 57, corrected): ``q -> J (4x4)``.

        Rows: d p_tip / dq in {P} (3 rows) and the gripper angle ``phi = theta4`` (last row).
        """
        q = ca.SX.sym("q", 4)
        p = self.fk_air(q)[1]
        J = ca.vertcat(ca.jacobian(p, q), ca.horzcat(0, 0, 0, 1))
        return ca.Function(f"jac_air_leg{self.leg}", [q], [J], ["q"], ["J"])

    @cached_property
    def jacobian_air_spatial(self) -> ca.Function:
        """Tip Jacobian in {P}: ``q -> J (6, 4)``, rows ``[omega; v]`` (angular first).

        ``omega`` is the gripper's angular velocity and ``v`` the velocity of the tip point, both
        in {P} axes (Pinocchio's LOCAL_WORLD_ALIGNED frame Jacobian with its rows swapped).
        """
        q = ca.SX.sym("q", 4)
        T = self.fk_air(q)[0]
        R = rotation(T)
        p = position(T)
        Jv = ca.jacobian(p, q)
        cols = []
        for k in range(4):
            dR = ca.jacobian(ca.vec(R), q[k])
            dR = ca.reshape(dR, 3, 3)
            W = dR @ R.T
            cols.append(ca.vertcat(W[2, 1], W[0, 2], W[1, 0]))
        return ca.Function(
            f"jacs_air_leg{self.leg}", [q], [ca.vertcat(ca.horzcat(*cols), Jv)], ["q"], ["J"]
        )

    def numeric(self, name: str, *args: np.ndarray) -> list[np.ndarray]:
        """Evaluate one of the Functions on numbers, returning NumPy arrays."""
        f = getattr(self, name)
        res = f(*args)
        if not isinstance(res, (list, tuple)):
            res = [res]
        return [np.array(r, dtype=float) for r in res]


def hip_position_in_platform(robot: Robot, leg: int) -> np.ndarray:
    """Hip ``E_l`` in {P}, m (3,)."""
    g = math.radians(robot.platform.corner_angle_deg[leg])
    L1 = robot.length(robot.platform_row.a_prev)  # the hip -> centre distance of Table 1
    return np.array([L1 * math.cos(g), L1 * math.sin(g), 0.0])


__all__ = ["JOINT_NAMES", "LegKinematics", "hip_position_in_platform"]

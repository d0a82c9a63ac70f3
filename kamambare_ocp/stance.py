"""Stance geometry: clinging poses of a leg and where footholds can be.

A clinging leg has its gripper on the surface and its tibia normal to it (section 5, condition
1).  With the platform parallel to the surface (what two clinging legs impose, see
docs/closed_chain.md) the coxa is parallel to the surface too (joint 1's axis is the platform
normal), so the knee sits ``L4 + L5`` above the foothold and the femur spans the height
difference between the knee and the hip: the foothold's horizontal distance from the hip is

    ``rho = L2 + sigma sqrt(L3^2 - (L4 + L5 - h)^2)``,  ``sigma = +1`` (knee outside, default)

with ``h`` the platform height.  Footholds reachable in the clinging pose lie on that circle.
Derived from the DH chain of Table 1; checked against the forward kinematics in the tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import UnreachableError
from .kinematics import LegKinematics, hip_position_in_platform
from .robot import Robot

#: Tolerance on the foothold circle, m.
FOOTHOLD_TOL = 1e-6


@dataclass(frozen=True)
class PlanarPose:
    """A platform pose parallel to the surface: centre (m) and yaw (rad) in {O}."""

    position: np.ndarray
    yaw: float

    def matrix(self) -> np.ndarray:
        """``^O T_P`` (4, 4)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        T = np.eye(4)
        T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
        T[:3, 3] = self.position
        return T


def hip_in_world(robot: Robot, leg: int, pose: PlanarPose) -> np.ndarray:
    """Hip ``E_l`` in {O}, m (3,)."""
    T = pose.matrix()
    return T[:3, :3] @ hip_position_in_platform(robot, leg) + T[:3, 3]


def foothold_radius(robot: Robot, height: float, sigma: int = 1) -> float:
    """Horizontal hip-to-foothold distance of a clinging leg at platform height ``height`` (m).

    Raises :class:`UnreachableError` when the femur cannot span the height difference.
    """
    L = robot.L
    dz = L["L4"] + L["L5"] - height
    if abs(dz) > L["L3"]:
        raise UnreachableError(
            "platform height",
            f"{height:.4f} m puts the hip {abs(dz):.4f} m from the knee height; the femur is "
            f"only {L['L3']:.3f} m long",
        )
    return L["L2"] + sigma * math.sqrt(L["L3"] ** 2 - dz**2)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def clinging_pose_ik(
    robot: Robot,
    leg: int,
    pose: PlanarPose,
    foothold: np.ndarray,
    gripper_yaw: float | None = None,
    theta4: float | None = None,
    field: str = "foothold",
    tol: float = FOOTHOLD_TOL,
    sigma: int = 1,
) -> np.ndarray:
    """Joint angles ``[theta1..theta4]`` (rad) of a leg clinging at ``foothold``.

    Parameters
    ----------
    robot, leg
        The robot and leg number.
    pose
        Platform pose (parallel to the surface).
    foothold
        ``(2,)`` or ``(3,)`` gripping point on the surface in {O}, m.
    gripper_yaw
        Yaw of the gripper frame about the surface normal in {O}, rad (0: ``^O R_A = I``).
    theta4
        Alternatively, the gripper angle ``phi = theta4`` itself (the paper's phi, section 5).
        Exactly one of ``gripper_yaw`` and ``theta4`` is given; neither means ``theta4 = 0``.
    field
        Field name used in the error message.
    tol
        Accepted distance from the foothold circle, m.
    sigma
        +1: knee outside the hip (the default stance), -1: the folded branch.

    Raises
    ------
    UnreachableError
        If the foothold is not on the circle the clinging pose can reach, or violates limits.
    """
    L = robot.L
    A = np.array([foothold[0], foothold[1], 0.0])
    E = hip_in_world(robot, leg, pose)
    h = float(pose.position[2])
    rho_needed = foothold_radius(robot, h, sigma)
    R = pose.matrix()[:3, :3]
    k = LegKinematics(robot, leg)
    # A - E in the hip frame {E}: {E} = {P} turned by beta about z and moved to the hip
    cb, sb = math.cos(k.beta), math.sin(k.beta)
    R_P_E = np.array([[cb, -sb, 0], [sb, cb, 0], [0, 0, 1]])
    d_E = (R @ R_P_E).T @ (A - E)
    rho = math.hypot(d_E[0], d_E[1])
    if abs(rho - abs(rho_needed)) > tol:
        where = f"({A[0]:.4f}, {A[1]:.4f}) is {rho:.4f} m from hip {leg}"
        pose_at = f"the clinging pose at platform height {h:.4f} m"
        reason = (
            f"{where}; {pose_at} reaches only {abs(rho_needed):.4f} m"
            if rho > abs(rho_needed)
            else f"{where}, too close: {pose_at} needs {abs(rho_needed):.4f} m"
        )
        raise UnreachableError(field, reason)
    # tibia normal: theta2 + theta3 = 0, rho_s = L2 + L3 c2 = sigma-signed, zeta = L3 s2 - Lb4
    Lb4 = L["L4"] + L["L5"]
    s2 = (Lb4 - h) / L["L3"]
    c2 = (rho_needed - L["L2"]) / L["L3"]
    th2 = math.atan2(s2, c2)
    th3 = -th2
    rho_s = rho_needed
    # A - E = -rho_s (c1, -s1, 0) in {E}
    c1 = -d_E[0] / rho_s
    s1 = d_E[1] / rho_s
    th1 = math.atan2(s1, c1)
    q = np.array([th1, th2, th3, 0.0])
    if gripper_yaw is not None:
        if theta4 is not None:
            raise ValueError("give gripper_yaw or theta4, not both")
        T_PA = np.array(k.fk_air(q)[0])
        R_OA = R @ T_PA[:3, :3]
        yaw0 = math.atan2(R_OA[1, 0], R_OA[0, 0])
        q[3] = _wrap(yaw0 - gripper_yaw)
    elif theta4 is not None:
        q[3] = theta4
    check_joint_limits(robot, q, field)
    return q


def check_joint_limits(robot: Robot, q: np.ndarray, field: str) -> None:
    """Raise :class:`UnreachableError` if ``q`` (4,) violates the joint limits."""
    for j, (lo, hi) in enumerate(robot.joint_limits.as_list()):
        if not lo - 1e-9 <= q[j] <= hi + 1e-9:
            raise UnreachableError(
                field,
                f"needs theta{j + 1} = {math.degrees(q[j]):.1f} deg, outside the joint range "
                f"[{math.degrees(lo):.0f}, {math.degrees(hi):.0f}] deg",
            )


def tibia_normal_ik(
    robot: Robot, leg: int, pose: PlanarPose, tip: np.ndarray, theta4: float, sigma: int = 1
) -> np.ndarray:
    """Joint angles that put the tip at ``tip`` (3,) in {O} with the tibia normal to the surface.

    Only the horizontal position of the tip is matched; the tip height follows from the femur
    spanning the knee-hip height difference: returns ``(q (4,), tip_height)``.
    Used for initial guesses of the swing.
    """
    L = robot.L
    E = hip_in_world(robot, leg, pose)
    k = LegKinematics(robot, leg)
    cb, sb = math.cos(k.beta), math.sin(k.beta)
    R_P_E = np.array([[cb, -sb, 0], [sb, cb, 0], [0, 0, 1]])
    R = pose.matrix()[:3, :3]
    d_E = (R @ R_P_E).T @ (np.asarray(tip, float) - E)
    rho = math.hypot(d_E[0], d_E[1])
    c2 = (sigma * rho - L["L2"]) / L["L3"]
    c2 = max(-1.0, min(1.0, c2))
    s2 = math.sqrt(1 - c2**2)
    th2 = math.atan2(s2, c2)
    c1 = -d_E[0] / (sigma * rho)
    s1 = d_E[1] / (sigma * rho)
    return np.array([math.atan2(s1, c1), th2, -th2, theta4])


__all__ = [
    "FOOTHOLD_TOL",
    "PlanarPose",
    "check_joint_limits",
    "clinging_pose_ik",
    "foothold_radius",
    "hip_in_world",
    "tibia_normal_ik",
]

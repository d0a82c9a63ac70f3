"""The pushing stage's set-up: footholds, platform yaws, locked legs and the end
configurations of the closed chain, derived from the problem file (:func:`setup_pushing`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..closed_chain import ClosedChain
from ..errors import InputError, UnreachableError
from ..kinematics import LegKinematics
from ..motor import JointDrive
from ..paper_example import swing_footholds
from ..robot import Robot
from ..spec import Problem, PushingStage
from ..stance import PlanarPose, clinging_pose_ik, foothold_radius, hip_in_world


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


# ------------------------------------------------------------------------------ derivations
def derive_target_yaw(
    robot: Robot,
    footholds: dict[int, np.ndarray],
    target: np.ndarray,
    start_yaw: float,
    foothold_yaw: dict[int, float] | None = None,
) -> float:
    """Platform yaw (rad) at ``target`` for which both clinging legs reach their footholds.

    The first leg's hip is ``rho(h)`` from its foothold and ``L1`` from the centre: two
    candidates; the one where both legs' clinging IK holds, nearest to ``start_yaw``, is kept.
    """
    legs = sorted(footholds)
    rho = foothold_radius(robot, float(target[2]))
    L1 = robot.L["L1"]
    A = np.asarray(footholds[legs[0]], float)[:2]
    P = np.asarray(target, float)[:2]
    d = float(np.linalg.norm(P - A))
    a = (rho**2 - L1**2 + d**2) / (2 * d)
    hh2 = rho**2 - a**2
    if hh2 < 0:
        raise UnreachableError("pushing_stage.target", "the first leg cannot reach the target")
    best = None
    for sgn in (1.0, -1.0):
        m = A + a * (P - A) / d
        perp = np.array([-(P - A)[1], (P - A)[0]]) / d
        E = m + sgn * math.sqrt(hh2) * perp
        e = hip_in_world(robot, legs[0], PlanarPose(np.zeros(3), 0.0))[:2]
        yaw = _wrap(math.atan2(E[1] - P[1], E[0] - P[0]) - math.atan2(e[1], e[0]))
        pose = PlanarPose(np.asarray(target, float), yaw)
        try:
            for leg in legs:
                clinging_pose_ik(robot, leg, pose, footholds[leg], gripper_yaw=0.0, tol=1e-6)
        except UnreachableError:
            continue
        dist = abs(_wrap(yaw - start_yaw))
        if best is None or dist < best[0]:
            best = (dist, yaw)
    if best is None:
        raise UnreachableError("pushing_stage.target", "no platform yaw lets both legs cling")
    return best[1]


def derive_foothold_yaw(
    robot: Robot,
    footholds: dict[int, np.ndarray],
    start: np.ndarray,
    start_yaw: float,
    target: np.ndarray,
    target_yaw: float,
) -> dict[int, float]:
    """Gripper-frame yaw (rad) of each clinging foothold that centres its tibia roll theta4.

    The paper's ``^O R_A = I`` (eqs. 2-4) is kept for the first leg (frame {O} sits at its
    foothold).  For the second leg it makes theta4 pass through +-180 deg in the paper's
    example (from -127.8 deg to -206.2 deg, outside the joint range); a gripper can grasp at
    any yaw about the normal, so the yaw is chosen that puts theta4 symmetric about 0 between
    the start and the target configuration (the change of theta4 is the short way round,
    which is what the continuous coupler motion does: checked in the tests).
    """
    legs = sorted(footholds)
    out = {legs[0]: 0.0}
    for leg in legs[1:]:
        q0 = clinging_pose_ik(
            robot, leg, PlanarPose(start, start_yaw), footholds[leg], gripper_yaw=0.0
        )
        q1 = clinging_pose_ik(
            robot, leg, PlanarPose(target, target_yaw), footholds[leg], gripper_yaw=0.0
        )
        t0 = q0[3]
        t1 = t0 + _wrap(q1[3] - t0)
        # theta4 = yaw0 - gripper_yaw: a gripper yaw c shifts theta4 by -c
        out[leg] = _wrap(0.5 * (t0 + t1))
    return out


def lift_leg(robot: Robot, leg: int, pose: PlanarPose, q: np.ndarray, lift: float) -> np.ndarray:
    """Raise a clinging leg's tip ``lift`` m off the surface, the tibia kept normal (theta3 =
    -theta2), theta1 and theta4 kept (Newton on theta2)."""
    kin = LegKinematics(robot, leg)
    T = pose.matrix()
    qq = np.array(q, float)
    for _ in range(50):
        z = float((T[:3, :3] @ np.array(kin.fk_air(qq)[1]).ravel() + T[:3, 3])[2])
        h = 1e-7
        q2 = qq.copy()
        q2[1] += h
        q2[2] -= h
        z2 = float((T[:3, :3] @ np.array(kin.fk_air(q2)[1]).ravel() + T[:3, 3])[2])
        step = (lift - z) / ((z2 - z) / h)
        qq[1] += step
        qq[2] -= step
        if abs(step) < 1e-14:
            break
    return qq


def derive_locked(
    robot: Robot, clinging: list[int], target: np.ndarray, target_yaw: float, lift: float
) -> dict[int, np.ndarray]:
    """Locked angles of the legs in the air: at the end pose their tips are ``lift`` above the
    footholds the swing stage starts from (paper_example.swing_footholds), tibia normal,
    theta4 = 0."""
    air = [k for k in (1, 2, 3, 4) if k not in clinging]
    pose = PlanarPose(np.asarray(target, float), target_yaw)
    out = {}
    for leg in air:
        foot, _ = swing_footholds(robot, leg, pose)
        q = clinging_pose_ik(robot, leg, pose, foot, theta4=0.0)
        out[leg] = lift_leg(robot, leg, pose, q, lift)
    return out


# ------------------------------------------------------------------------------ set-up
@dataclass
class PushingSetup:
    """Everything resolved from the problem file before the NLP is built."""

    problem: Problem
    robot: Robot
    spec: PushingStage
    chain: ClosedChain
    footholds: dict[int, np.ndarray]
    foothold_yaw: dict[int, float]
    locked: dict[int, np.ndarray]
    yaw_start: float
    yaw_target: float
    q_start: np.ndarray
    q_target: np.ndarray
    drive: JointDrive
    driven: np.ndarray
    passive: np.ndarray
    joint_names: list[str]
    extras: dict[str, Any] = field(default_factory=dict)

    @property
    def motor_names(self) -> list[str]:
        return [self.joint_names[k] for k in self.driven]


def setup_pushing(problem: Problem, robot: Robot | None = None) -> PushingSetup:
    """Resolve footholds, end configurations, locked legs and the closed-chain model."""
    robot = robot or problem.resolved_robot()
    spec = problem.pushing_stage
    if spec is None:
        raise InputError("pushing_stage", "missing section")
    legs = sorted(spec.clinging)
    footholds = {k: np.array([*spec.clinging[k], 0.0]) for k in legs}
    start, target = np.array(spec.start), np.array(spec.target)
    y0 = math.radians(spec.start_yaw_deg)
    if spec.target_yaw_deg is None:
        y1 = derive_target_yaw(robot, footholds, target, y0)
    else:
        y1 = math.radians(spec.target_yaw_deg)
    if spec.foothold_yaw_deg:
        fy = {k: math.radians(spec.foothold_yaw_deg.get(k, 0.0)) for k in legs}
    else:
        fy = {k: 0.0 for k in legs}
    if spec.locked:
        locked = {k: np.array(v, float) for k, v in spec.locked.items()}
    else:
        locked = derive_locked(robot, legs, target, y1, spec.locked_lift)
    q_ends = []
    for name, P, yaw in (("start", start, y0), ("target", target, y1)):
        pose = PlanarPose(P, yaw)
        q_leg = {
            k: clinging_pose_ik(
                robot, k, pose, footholds[k], gripper_yaw=fy[k], field=f"pushing_stage.{name}"
            )
            for k in legs
        }
        q_ends.append(np.r_[q_leg[legs[0]], q_leg[legs[1]]])
    cc = ClosedChain(robot, footholds, locked, fy)
    q_start = cc.project(q_ends[0])
    q_target = cc.project(q_ends[1])
    passive = np.array(sorted(4 * k + (j - 1) for k in (0, 1) for j in spec.passive_joints))
    driven = np.array([k for k in range(8) if k not in passive])
    return PushingSetup(
        problem,
        robot,
        spec,
        cc,
        footholds,
        fy,
        locked,
        y0,
        y1,
        q_start,
        q_target,
        JointDrive.from_robot(robot),
        driven,
        passive,
        cc.joint_names,
    )


__all__ = [
    "PushingSetup",
    "derive_foothold_yaw",
    "derive_locked",
    "derive_target_yaw",
    "lift_leg",
    "setup_pushing",
]

"""The geometry of the paper's example (section 5, Table 3), derived where the paper is silent.

The paper gives P(0) = [0.392, 0, 0.231] m, P(1) = [0.392, 0.39, 0.231] m, frame {O} at the
foothold A_1, legs 1 and 3 clinging.  It gives neither leg 3's foothold nor the platform's
orientation.  Derivation (docs/closed_chain.md):

1. Two clinging legs keep the platform parallel to the surface; at platform height h each
   foothold lies at the horizontal distance ``rho(h)`` from its hip (stance.foothold_radius).
2. At P(0) the hip E_1 is L1 from P(0) and rho from A_1: two triangle solutions; likewise at P(1).
3. The diagonal hips are symmetric about P: E_3 = 2P - E_1.  A_3 must be rho from E_3 at both
   ends: the intersection of two circles.
4. Of the candidates, the one whose hip yaw angles stay inside the joint range at both ends, with
   the smallest platform turn, is kept (it is unique for the default robot).

For the swing stage, the platform rests at P(1); a swinging leg steps 0.39 m along +y (the
platform's advance): its two footholds are the chord of length 0.39 m parallel to y of the
foothold circle about its hip, on the outer side.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import UnreachableError
from .kinematics import hip_position_in_platform
from .robot import Robot
from .stance import PlanarPose, clinging_pose_ik, foothold_radius, hip_in_world

P0 = np.array([0.392, 0.0, 0.231])
P1 = np.array([0.392, 0.39, 0.231])
STEP = 0.39


def _circle_intersections(c0: np.ndarray, r0: float, c1: np.ndarray, r1: float) -> list[np.ndarray]:
    d = float(np.linalg.norm(c1 - c0))
    if d > r0 + r1 or d < abs(r0 - r1) or d == 0:
        return []
    a = (r0**2 - r1**2 + d**2) / (2 * d)
    h = math.sqrt(max(r0**2 - a**2, 0.0))
    m = c0 + a * (c1 - c0) / d
    perp = np.array([-(c1 - c0)[1], (c1 - c0)[0]]) / d
    return [m + h * perp, m - h * perp]


def _yaw_from_hip(robot: Robot, leg: int, P: np.ndarray, E: np.ndarray) -> float:
    e = hip_position_in_platform(robot, leg)[:2]
    a = math.atan2(E[1] - P[1], E[0] - P[0]) - math.atan2(e[1], e[0])
    return (a + math.pi) % (2 * math.pi) - math.pi


@dataclass(frozen=True)
class PushingGeometry:
    """Footholds (m, in {O}) and platform yaw (rad) at both ends of the paper's pushing stage."""

    footholds: dict[int, np.ndarray]
    yaw_start: float
    yaw_target: float
    q_start: dict[int, np.ndarray]
    q_target: dict[int, np.ndarray]


def pushing_geometry(
    robot: Robot, start: np.ndarray = P0, target: np.ndarray = P1
) -> PushingGeometry:
    """Leg 3's foothold and the platform yaw at P(0), P(1) for legs 1 and 3 clinging, A_1 = 0."""
    if abs(start[2] - target[2]) > 1e-12:
        raise ValueError("the derivation assumes the same platform height at both ends")
    rho = foothold_radius(robot, float(start[2]))
    L1 = robot.L["L1"]
    A1 = np.zeros(2)
    best = None
    for E10 in _circle_intersections(A1, rho, start[:2], L1):
        for E11 in _circle_intersections(A1, rho, target[:2], L1):
            E30, E31 = 2 * start[:2] - E10, 2 * target[:2] - E11
            for A3 in _circle_intersections(E30, rho, E31, rho):
                y0 = _yaw_from_hip(robot, 1, start, E10)
                y1 = _yaw_from_hip(robot, 1, target, E11)
                try:
                    qs = {
                        1: clinging_pose_ik(robot, 1, PlanarPose(start, y0), A1, gripper_yaw=0.0),
                        3: clinging_pose_ik(robot, 3, PlanarPose(start, y0), A3, gripper_yaw=0.0),
                    }
                    g3 = _gripper_yaw(robot, 3, PlanarPose(start, y0), qs[3])
                    qt = {
                        1: clinging_pose_ik(robot, 1, PlanarPose(target, y1), A1, gripper_yaw=0.0),
                        3: clinging_pose_ik(robot, 3, PlanarPose(target, y1), A3, gripper_yaw=g3),
                    }
                except UnreachableError:
                    continue
                turn = abs(y1 - y0)
                if best is None or turn < best[0]:
                    best = (turn, A3, y0, y1, qs, qt)
    if best is None:
        raise UnreachableError("pushing_stage", "no leg-3 foothold reaches both P(0) and P(1)")
    _, A3, y0, y1, qs, qt = best
    return PushingGeometry({1: np.r_[A1, 0.0], 3: np.r_[A3, 0.0]}, y0, y1, qs, qt)


def _gripper_yaw(robot: Robot, leg: int, pose: PlanarPose, q: np.ndarray) -> float:
    from .kinematics import LegKinematics

    T = pose.matrix() @ np.array(LegKinematics(robot, leg).fk_air(q)[0])
    return math.atan2(T[1, 0], T[0, 0])


def swing_footholds(
    robot: Robot, leg: int, pose: PlanarPose, step: float = STEP
) -> tuple[np.ndarray, np.ndarray]:
    """Start and target footholds (2,) of a step of ``step`` m along +y about the leg's hip."""
    rho = foothold_radius(robot, float(pose.position[2]))
    E = hip_in_world(robot, leg, pose)
    half = step / 2
    dx = math.sqrt(rho**2 - half**2)
    side = math.copysign(1.0, E[0] - pose.position[0])
    start = np.array([E[0] + side * dx, E[1] - half])
    target = np.array([E[0] + side * dx, E[1] + half])
    return start, target


#: s: where the pushing stage's optimum on the paper's uniform N = 100 grid moves (some joint
#: rate above 1e-4 rad/s: 0-2.8 s and from 35.86 s, rounded out to its 0.4 s grid) and how its
#: mesh grows over the hold between (docs/performance.md, "The pushing stage's mesh")
PUSHING_MOVING = ((0.0, 2.8), (35.6, 40.0))


def hold_mesh(
    duration: float,
    moving: tuple[tuple[float, float], tuple[float, float]] = PUSHING_MOVING,
    h: float = 0.4,
    growth: float = 2.0,
    h_max: float = 4.0,
) -> list[float]:
    """Interval boundaries (fractions of ``duration``, s) of width ``h`` over the two windows
    of ``moving`` (s; the first from 0, the second to the end) and, over the hold between them,
    widths growing by ``growth`` from ``h`` at both sides up to ``h_max`` and equal widths of at
    most ``h_max`` in the middle; rounded to 12 decimals."""
    (a0, a), (b, b1) = moving
    if a0 != 0.0 or b1 != duration or not 0 < a < b < duration:
        raise ValueError("the moving windows must start at 0, end at the duration and not meet")
    left = list(np.linspace(0.0, a, round(a / h) + 1))
    right = list(np.linspace(b, duration, round((duration - b) / h) + 1))
    w = h * growth
    while w < h_max and right[0] - left[-1] > 2 * w + h_max:
        left.append(left[-1] + w)
        right.insert(0, right[0] - w)
        w *= growth
    n = math.ceil((right[0] - left[-1]) / h_max - 1e-9)
    mid = np.linspace(left[-1], right[0], n + 1)
    t = np.r_[left[:-1], mid, right[1:]]
    return [round(float(v) / duration, 12) for v in t]  # decimals a problem file can hold


__all__ = [
    "P0",
    "P1",
    "PUSHING_MOVING",
    "STEP",
    "PushingGeometry",
    "hold_mesh",
    "pushing_geometry",
    "swing_footholds",
]

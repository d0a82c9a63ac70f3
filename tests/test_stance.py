"""Clinging poses, the foothold circle, and the paper example's derived geometry."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from kamambare_ocp.errors import UnreachableError
from kamambare_ocp.kinematics import LegKinematics
from kamambare_ocp.motor import JointDrive
from kamambare_ocp.paper_example import P0, P1, pushing_geometry, swing_footholds
from kamambare_ocp.robot import load_robot
from kamambare_ocp.stance import PlanarPose, clinging_pose_ik, foothold_radius, hip_in_world

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def robot():  # noqa: ANN201
    return load_robot()


def _tip_frame(robot, leg, pose, q):  # noqa: ANN001, ANN202
    return pose.matrix() @ np.array(LegKinematics(robot, leg).fk_air(q)[0])


@pytest.mark.parametrize("leg", [1, 2, 3, 4])
def test_clinging_pose_matches_forward_kinematics(robot, leg) -> None:  # noqa: ANN001
    rng = np.random.default_rng(leg)
    done = 0
    for _ in range(60):
        pose = PlanarPose(
            np.r_[rng.uniform(-0.5, 0.5, 2), rng.uniform(0.15, 0.33)],
            rng.uniform(-math.pi, math.pi),
        )
        rho = foothold_radius(robot, pose.position[2])
        E = hip_in_world(robot, leg, pose)
        ang = rng.uniform(-math.pi, math.pi)
        A = E[:2] + rho * np.array([math.cos(ang), math.sin(ang)])
        yaw = rng.uniform(-1, 1)
        try:
            q = clinging_pose_ik(robot, leg, pose, A, gripper_yaw=yaw)
        except UnreachableError:
            continue  # outside the joint ranges
        T = _tip_frame(robot, leg, pose, q)
        assert np.allclose(T[:3, 3], [A[0], A[1], 0.0], atol=1e-12)
        assert np.allclose(T[:3, 2], [0, 0, 1], atol=1e-12)  # tibia and gripper normal
        assert math.isclose(math.atan2(T[1, 0], T[0, 0]), yaw, abs_tol=1e-12)
        done += 1
    assert done > 10


def test_foothold_off_the_circle_is_refused(robot) -> None:  # noqa: ANN001
    pose = PlanarPose(P1.copy(), 0.3)
    E = hip_in_world(robot, 2, pose)
    with pytest.raises(UnreachableError) as exc:
        clinging_pose_ik(robot, 2, pose, E[:2] + [0.0, 0.30], field="f")
    assert (
        exc.value.field == "f"
        and "too close" in exc.value.reason
        and "needs 0.347" in exc.value.reason
    )
    with pytest.raises(UnreachableError, match="femur"):
        foothold_radius(robot, 0.75)


def test_pushing_geometry_closes_both_ends(robot) -> None:  # noqa: ANN001
    g = pushing_geometry(robot)
    for P, yaw, qs in ((P0, g.yaw_start, g.q_start), (P1, g.yaw_target, g.q_target)):
        pose = PlanarPose(P, yaw)
        for leg in (1, 3):
            T = _tip_frame(robot, leg, pose, qs[leg])
            assert np.allclose(T[:3, 3], g.footholds[leg], atol=1e-12)
            assert np.allclose(T[:3, 2], [0, 0, 1], atol=1e-12)
    # the same gripper of leg 3 at both ends (welded to the surface)
    a = _tip_frame(robot, 3, PlanarPose(P0, g.yaw_start), g.q_start[3])
    b = _tip_frame(robot, 3, PlanarPose(P1, g.yaw_target), g.q_target[3])
    assert np.allclose(a, b, atol=1e-12)
    assert math.isclose(math.degrees(abs(g.q_start[1][0])), 105.95, abs_tol=0.01)


def test_shipped_leg_problem_matches_derivation(robot) -> None:  # noqa: ANN001
    d = yaml.safe_load((ROOT / "problems" / "leg_on_air.yaml").read_text())
    spec = d["leg_on_air"]
    g = pushing_geometry(robot)
    assert math.isclose(spec["platform"]["yaw_deg"], math.degrees(g.yaw_target), abs_tol=1e-9)
    assert np.allclose(spec["platform"]["position"], P1)
    assert np.allclose(spec["clinging"][3], g.footholds[3][:2], atol=1e-9)
    pose = PlanarPose(P1, g.yaw_target)
    for sw in spec["swing"]:
        s, t = swing_footholds(robot, sw["leg"], pose)
        assert np.allclose(sw["start"], s, atol=1e-9) and np.allclose(sw["target"], t, atol=1e-9)
        assert math.isclose(t[1] - s[1], 0.39, abs_tol=1e-12)


def test_gear_efficiency_motoring_and_backdriven(robot) -> None:  # noqa: ANN001
    drv = JointDrive.from_robot(robot)
    m = robot.motor
    kn = m.gear_ratio * m.torque_constant
    for i, qd in ((1.0, 0.5), (-1.0, -0.5)):  # motoring: exactly eta
        tau = float(drv.link_torque(i, qd, 0.0)) + float(drv.friction_torque(qd))
        assert math.isclose(tau, m.gear_efficiency * kn * i, rel_tol=1e-3)  # |i| smoothed
    for i, qd in ((1.0, -0.5), (-1.0, 0.5)):  # back-driven: loss still dissipative
        loss = float(drv.gear_loss_torque(i, qd)) * qd
        assert loss > 0
        tau = float(drv.link_torque(i, qd, 0.0)) + float(drv.friction_torque(qd))
        assert math.isclose(tau, (2 - m.gear_efficiency) * kn * i, rel_tol=1e-3)


def test_emf_constant_must_equal_torque_constant() -> None:
    from kamambare_ocp.errors import InputError

    with pytest.raises(InputError, match="robot.motor"):
        load_robot(overrides={"motor": {"emf_constant": 0.03}})

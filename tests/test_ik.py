"""Inverse kinematics (:mod:`kamambare_ocp.ik`) against the DH chain, and the paper's equations.

Every closed form is checked by running the DH forward kinematics of
:class:`kamambare_ocp.kinematics.LegKinematics` (the source of truth) on the returned joints.  The
``test_eqNN_*`` tests check the statements of ``docs/paper_corrections.md``: each evaluates the
paper's printed formula and the DH-derived one on random configurations.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from kamambare_ocp.errors import InputError, UnreachableError
from kamambare_ocp.kinematics import LegKinematics
from kamambare_ocp.paper import ik
from kamambare_ocp.robot import load_robot
from kamambare_ocp.spatial import dh_modified, hz, to_numpy, tx, zyz_angles, zyz_matrix

LEGS = (1, 2, 3, 4)
N = 200  # random samples per test and leg
FK_TOL = 1e-10


# ------------------------------------------------------------------------------------ helpers
@pytest.fixture(scope="module")
def kins(robot):
    return {leg: LegKinematics(robot, leg) for leg in LEGS}


def tip(kin: LegKinematics, q: np.ndarray) -> np.ndarray:
    return np.array(kin.fk_air(q)[1], dtype=float).ravel()


def T_air(kin: LegKinematics, q: np.ndarray) -> np.ndarray:
    return np.array(kin.fk_air(q)[0], dtype=float)


def T_cling(kin: LegKinematics, q, p_A, yaw) -> np.ndarray:
    return np.array(kin.fk_clinging(q, p_A, yaw), dtype=float)


def same_angles(a: np.ndarray, b: np.ndarray, tol: float = 1e-8) -> bool:
    return bool(np.all(np.abs(ik.wrap_angle(np.asarray(a) - np.asarray(b))) < tol))


def tip_in_hip_frame(robot, leg, kin, q) -> np.ndarray:
    geo = ik.leg_geometry(robot, leg)
    return geo.R_P_E.T @ (tip(kin, q) - geo.hip_P)


def random_q(rng, n, robot=None):
    if robot is None:
        return rng.uniform(-np.pi, np.pi, size=(n, 4))
    lims = np.array(robot.joint_limits.as_list())
    return rng.uniform(lims[:, 0], lims[:, 1], size=(n, 4))


def planar_lengths(robot) -> tuple[float, float, float]:
    """``L2, L3, Lb4 = L4 + L5`` (m), read from the description (not from :mod:`.ik`)."""
    L = robot.L
    return L["L2"], L["L3"], L["L4"] + L["L5"]


def air_samples(robot, rng, kins, leg, n=N):
    """``n`` random ``q`` (rad, anywhere), each with the tip of ``leg`` in its hip frame {E} (3,)
    and the signed leg-plane distance ``rho = L2 + L3 c2 + Lb4 s23`` (m) of the DH chain."""
    L2, L3, Lb4 = planar_lengths(robot)
    for q in random_q(rng, n):
        rho = L2 + L3 * math.cos(q[1]) + Lb4 * math.sin(q[1] + q[2])
        yield q, tip_in_hip_frame(robot, leg, kins[leg], q), rho


def rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    k = axis / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


# ----------------------------------------------------------------------- leg in the air (26-34)
@pytest.mark.parametrize("leg", LEGS)
def test_air_ik_every_branch_reproduces_target_and_round_trips(robot, rng, kins, leg):
    kin = kins[leg]
    worst = 0.0
    for q in random_q(rng, N):
        p = tip(kin, q)
        sols = ik.leg_ik_air_all(robot, leg, p, q[3])
        assert 1 <= len(sols) <= 4
        for s in sols:
            worst = max(worst, float(np.linalg.norm(tip(kin, s.q) - p)))
            assert s.q[3] == pytest.approx(ik.wrap_angle(q[3]), abs=1e-15)
        assert any(same_angles(s.q, q) for s in sols), (q, [s.q for s in sols])
    assert worst < FK_TOL


@pytest.mark.parametrize("leg", LEGS)
def test_air_ik_branch_labels_and_limits(robot, rng, kins, leg):
    """Branch labels are (sign rho, sign cos theta3); within_limits is honest; default in limits."""
    kin, geo = kins[leg], ik.leg_geometry(robot, leg)
    L2, L3, Lb4 = geo.L2, geo.L3, geo.Lb4
    for q in random_q(rng, N, robot):
        p = tip(kin, q)
        sols = ik.leg_ik_air_all(robot, leg, p, q[3])
        labels = [s.branch for s in sols]
        assert len(set(labels)) == len(labels)
        for s in sols:
            t1, t2, t3, _ = s.q
            rho = L2 + L3 * math.cos(t2) + Lb4 * math.sin(t2 + t3)
            assert s.branch[0] == (1 if rho >= -1e-12 else -1)
            assert s.branch[1] == (1 if math.cos(t3) >= -1e-12 else -1)
            assert s.within_limits == geo.within_limits(s.q)
        q_def = ik.leg_ik_air(robot, leg, p, q[3])  # q is within limits, so a branch is
        assert geo.within_limits(q_def)
        assert np.linalg.norm(tip(kin, q_def) - p) < FK_TOL
        for s in sols:
            assert np.array_equal(ik.leg_ik_air(robot, leg, p, q[3], branch=s.branch), s.q)


def test_air_ik_generic_target_has_four_branches(robot, kins):
    q = np.array([0.3, 0.4, -0.6, 0.2])
    sols = ik.leg_ik_air_all(robot, 1, tip(kins[1], q), 0.2)
    assert [s.branch for s in sols] == [(1, 1), (1, -1), (-1, 1), (-1, -1)]
    assert len({tuple(np.round(s.q, 9)) for s in sols}) == 4


def test_air_ik_too_far_is_refused_naming_eq28(robot):
    geo = ik.leg_geometry(robot, 1)
    p = geo.hip_P + geo.R_P_E @ np.array([-0.93, 0.0, 0.0])  # 0.93 m out from the hip
    with pytest.raises(UnreachableError) as e:
        ik.leg_ik_air_all(robot, 1, p)
    assert e.value.field == "p_tip_P"
    msg = str(e.value)
    assert "eq. 28" in msg and "exceeds the reach" in msg and "0.93 m from the hip" in msg
    assert "\n" not in msg


def test_air_ik_dead_zone_is_refused_naming_eq28():
    # Kamambare I has L2 = |L4+L5-L3|, so its dead zone never hides a target from both hip
    # branches; a robot with a short femur has a real one.
    r = load_robot({"links": {"L3": {"length": 0.1}, "L4": {"length": 0.4}}})
    geo = ik.leg_geometry(r, 2)
    with pytest.raises(UnreachableError) as e:
        ik.leg_ik_air_all(r, 2, geo.hip_P)  # the hip itself: 0.1 m from joint 2 < 0.5 m
    assert "dead zone" in str(e.value) and "eq. 28" in str(e.value)


def test_air_ik_near_dead_zone_only_hides_the_hip_branch(robot, kins):
    """A tip next to joint 2 (at theta1 = 0) is reached only with the leg over the hip axis."""
    geo = ik.leg_geometry(robot, 1)
    p = geo.hip_P + geo.R_P_E @ np.array([-geo.L2 - 0.03, 0.0, 0.02])
    sols = ik.leg_ik_air_all(robot, 1, p)
    assert {s.branch[0] for s in sols} == {-1}
    for s in sols:
        assert np.linalg.norm(tip(kins[1], s.q) - p) < FK_TOL
    with pytest.raises(UnreachableError, match=r"branch \(1, 1\) does not reach"):
        ik.leg_ik_air(robot, 1, p, branch=(1, 1))


@pytest.mark.parametrize("leg", LEGS)
def test_air_ik_reach_boundary_solvable_just_outside_refused(robot, rng, kins, leg):
    kin, geo = kins[leg], ik.leg_geometry(robot, leg)
    for _ in range(50):
        t1, t4 = rng.uniform(-np.pi, np.pi, 2)
        t2 = rng.uniform(-1.3, 1.3)  # rho = L2 + (L3 + Lb4) c2 > 0: the hip = +1 branch
        # theta3 = pi/2: leg stretched, tip at L3 + Lb4 from joint 2 (outer sphere)
        q = np.array([t1, t2, math.pi / 2, t4])
        p = tip(kin, q)
        sols = ik.leg_ik_air_all(robot, leg, p, t4)
        near = [s for s in sols if s.branch[0] == 1]
        assert len(near) == 2 and same_angles(near[0].q, near[1].q, 1e-6)
        for s in sols:
            assert np.linalg.norm(tip(kin, s.q) - p) < FK_TOL
        # push the tip 1 um further out from joint 2: refused
        D = geo.hip_P + geo.R_P_E @ (
            -geo.L2 * np.array([math.cos(t1), -math.sin(t1), 0.0])
        )  # joint 2 in {P}
        p_out = D + (p - D) * (1 + 1e-6 / geo.reach_max)
        with pytest.raises(UnreachableError, match="exceeds the reach"):
            ik.leg_ik_air_all(robot, leg, p_out, t4)


def test_air_ik_inner_boundary_solvable_just_inside_refused():
    r = load_robot({"links": {"L3": {"length": 0.1}, "L4": {"length": 0.4}}})
    kin, geo = LegKinematics(r, 3), ik.leg_geometry(r, 3)
    for t2 in np.linspace(-1.0, 1.0, 7):
        q = np.array([0.2, t2, -math.pi / 2, 0.0])  # folded: tip |Lb4 - L3| from joint 2
        p = tip(kin, q)
        sols = ik.leg_ik_air_all(r, 3, p)
        assert any(same_angles(s.q, q, 1e-6) for s in sols)
        for s in sols:
            assert np.linalg.norm(tip(kin, s.q) - p) < FK_TOL
        D = geo.hip_P + geo.R_P_E @ (-geo.L2 * np.array([math.cos(0.2), -math.sin(0.2), 0.0]))
        p_in = D + (p - D) * (1 - 1e-6 / geo.reach_min)
        with pytest.raises(UnreachableError, match="eq. 28"):
            ik.leg_ik_air_all(r, 3, p_in)


def test_air_ik_on_hip_axis_uses_theta1_default(robot, kins):
    geo = ik.leg_geometry(robot, 4)
    p = geo.hip_P + np.array([0.0, 0.0, -0.5])
    sols = ik.leg_ik_air_all(robot, 4, p, theta1_default=0.7)
    assert sols and {s.branch[0] for s in sols} == {1}
    for s in sols:
        assert s.q[0] == pytest.approx(0.7)
        assert np.linalg.norm(tip(kins[4], s.q) - p) < FK_TOL


@pytest.mark.parametrize("leg", (1, 3))
def test_air_ik_casadi_matches_numpy(robot, rng, kins, leg):
    funs = {b: ik.leg_ik_air_casadi(robot, leg, b) for b in ik._AIR_BRANCH_ORDER}
    for q in random_q(rng, 100):
        p = tip(kins[leg], q)
        for s in ik.leg_ik_air_all(robot, leg, p, q[3]):
            qc = np.array(funs[s.branch](p, q[3]), dtype=float).ravel()
            assert same_angles(qc, s.q, 1e-9)


def test_air_ik_input_validation(robot):
    with pytest.raises(InputError, match="3 finite numbers"):
        ik.leg_ik_air_all(robot, 1, [0.1, 0.2])
    with pytest.raises(InputError, match="branch"):
        ik.leg_ik_air(robot, 1, [0.5, 0.5, -0.2], branch=(2, 1))
    with pytest.raises(ValueError, match="leg must be"):
        ik.leg_ik_air_all(robot, 5, [0.5, 0.5, -0.2])


# -------------------------------------------------------------- clinging leg (11-25)
def _random_cling(rng, n):
    qs = rng.uniform(-np.pi, np.pi, size=(n, 4))
    pAs = rng.uniform(-0.5, 0.5, size=(n, 3)) * np.array([1, 1, 0])
    yaws = rng.uniform(-np.pi, np.pi, size=n)
    return zip(qs, pAs, yaws, strict=True)


@pytest.mark.parametrize("leg", LEGS)
def test_platform_ik_reproduces_pose_and_round_trips(robot, rng, kins, leg):
    kin = kins[leg]
    worst = 0.0
    for q, pA, yaw in _random_cling(rng, N):
        T = T_cling(kin, q, pA, yaw)
        sols = ik.platform_ik_all(robot, leg, T, pA, yaw)
        for s in sols:
            Tq = T_cling(kin, s.q, pA, yaw)
            worst = max(worst, float(np.max(np.abs(Tq - T))))
            assert s.knee_error < 1e-9 and s.plane_error < 1e-7
        assert any(same_angles(s.q, q) for s in sols)
        best = ik.platform_ik(robot, leg, T, pA, yaw)
        assert best.residual < FK_TOL
    assert worst < FK_TOL


def test_platform_ik_general_pose_is_refused_with_residuals(robot, kins):
    kin = kins[1]
    q = np.array([0.2, 0.3, -0.5, 0.1])
    pA = np.array([0.1, -0.2, 0.0])
    T = T_cling(kin, q, pA, 0.0)
    # 1) lift the platform 2 cm along the normal: the knee leaves the hip's torus
    T1 = T.copy()
    T1[2, 3] += 0.02
    with pytest.raises(UnreachableError) as e:
        ik.platform_ik(robot, 1, T1, pA)
    assert e.value.field == "T_O_P" and "torus" in str(e.value) and "4-DOF" in str(e.value)
    # 2) turn the platform about the hip's leg-plane normal: the surface normal leaves the plane
    geo = ik.leg_geometry(robot, 1)
    R_O_E = T[:3, :3] @ geo.R_P_E
    radial_E = np.array([math.cos(q[0]), -math.sin(q[0]), 0.0])
    axis = R_O_E @ radial_E  # rotating about the radial tilts the leg plane
    E = T[:3, 3] + T[:3, :3] @ geo.hip_P
    R = rotation_about(axis, 0.05)
    T2 = np.eye(4)
    T2[:3, :3] = R @ T[:3, :3]
    T2[:3, 3] = E + R @ (T[:3, 3] - E)
    with pytest.raises(UnreachableError, match="out of the leg plane"):
        ik.platform_ik(robot, 1, T2, pA)
    # non-strict: the residual is reported, and the least-squares refinement lowers it
    raw = ik.platform_ik(robot, 1, T1, pA, strict=False, refine=False)
    ref = ik.platform_ik(robot, 1, T1, pA, strict=False, refine=True)
    assert raw.residual > 1e-3 and 1e-3 < raw.knee_error <= 0.02
    assert ref.weighted_residual() < raw.weighted_residual()


@pytest.mark.parametrize("leg", LEGS)
def test_foothold_clinging_ik_exact_on_consistent_poses(robot, rng, kins, leg):
    """Tip at the foothold with the tibia normal: equals platform_ik on a consistent pose."""
    kin = kins[leg]
    for q, pA, yaw in _random_cling(rng, N // 2):
        T = T_cling(kin, q, pA, yaw)
        sols = ik.leg_ik_clinging_all(robot, leg, T, pA, yaw)
        exact = [s for s in sols if s.exact]
        assert exact and any(same_angles(s.q, q) for s in exact)
        for s in exact:
            assert s.tibia_tilt < 1e-6
        for s in sols:  # every branch puts the tip on the foothold
            tip_O = T[:3, :3] @ tip(kin, s.q) + T[:3, 3]
            assert np.linalg.norm(tip_O - pA) < FK_TOL


def test_foothold_clinging_ik_on_inconsistent_pose(robot, kins):
    """Paper's start pose (P_z = 0.231, platform parallel): tip exact, tibia tilt reported."""
    kin = kins[1]
    T = np.eye(4)
    T[:3, 3] = [0.392, 0.0, 0.231]
    geo = ik.leg_geometry(robot, 1)
    hip_O = T[:3, 3] + geo.hip_P
    # consistent foothold: knee on the torus, (d_h - L2)^2 + (Lb4 - H)^2 = L3^2
    H = hip_O[2]
    d_h = geo.L2 + math.sqrt(geo.L3**2 - (geo.Lb4 - H) ** 2)
    out = -geo.R_P_E[:, 0]  # radial direction (theta1 = 0) in {O} = {P}
    pA = np.array([hip_O[0], hip_O[1], 0.0]) + d_h * out
    s = ik.leg_ik_clinging(robot, 1, T, pA)
    assert s.exact and s.tibia_tilt < 1e-7 and s.branch == (1, 1)
    assert same_angles(s.q, ik.platform_ik(robot, 1, T, pA).q)
    # 5 cm further out: still reachable, tibia tilted, pose residual reported
    pA2 = pA + 0.05 * out
    s2 = ik.leg_ik_clinging(robot, 1, T, pA2)
    assert not s2.exact and s2.tibia_tilt > 0.05
    tip_O = T[:3, :3] @ tip(kin, s2.q) + T[:3, 3]
    assert np.linalg.norm(tip_O - pA2) < FK_TOL
    with pytest.raises(UnreachableError, match="not a clinging pose"):
        ik.leg_ik_clinging(robot, 1, T, pA2, max_tibia_tilt=1e-6)
    with pytest.raises(UnreachableError) as e:
        ik.leg_ik_clinging(robot, 1, T, pA + 2.0 * out)
    assert e.value.field == "p_A" and "eq. 28" in str(e.value)


@pytest.mark.parametrize("leg", LEGS)
def test_platform_position_ik_every_branch_valid(robot, rng, kins, leg):
    """Eqs. 11-21 (corrected): position + theta1 -> 4 branches, each reproducing the position."""
    kin = kins[leg]
    for q, pA, yaw in _random_cling(rng, N // 2):
        T = T_cling(kin, q, pA, yaw)
        sols = ik.platform_ik_position_all(robot, leg, T[:3, 3], q[0], pA, yaw)
        assert len(sols) == 4
        for s in sols:
            assert np.linalg.norm(T_cling(kin, s.q, pA, yaw)[:3, 3] - T[:3, 3]) < FK_TOL
            assert s.position_error < FK_TOL
        assert any(same_angles(s.q, q) for s in sols)


@pytest.mark.parametrize("leg", LEGS)
def test_platform_psi_ik_round_trip(robot, rng, kins, leg):
    kin = kins[leg]
    for q, pA, yaw in _random_cling(rng, N // 4):
        T = T_cling(kin, q, pA, yaw)
        psi = ik.platform_zyz(robot, leg, q, yaw)[2]
        sols = ik.platform_ik_psi_all(robot, leg, T[:3, 3], psi, pA, yaw)
        assert any(same_angles(s.q, q) for s in sols)
        for s in sols:
            Ts = T_cling(kin, s.q, pA, yaw)
            assert np.linalg.norm(Ts[:3, 3] - T[:3, 3]) < FK_TOL
            # the psi of the solution's own orientation is psi (mod pi: eq. 24 is a tangent)
            psi_s = np.array(zyz_angles(Ts[:3, :3])).ravel()[2]
            assert abs(math.sin(psi_s - psi)) < 1e-7


def test_eq13_16_17_platform_position_existence(robot, kins):
    geo = ik.leg_geometry(robot, 1)
    pA = np.zeros(3)
    # eq. 13: platform centre on the tibia axis with theta1 != 0
    with pytest.raises(UnreachableError, match=r"eq\. 13"):
        ik.platform_ik_position_all(robot, 1, [0.0, 0.0, 0.6], 0.5, pA)
    # eq. 16: stretched limit solvable, 1 um further refused
    q = np.array([0.3, 0.0, 0.4, 0.2])  # theta2 = 0: coxa+platform arm aligned with the femur
    P = T_cling(kins[1], q, pA, 0.0)[:3, 3]
    sols = ik.platform_ik_position_all(robot, 1, P, q[0], pA)
    assert all(s.position_error < FK_TOL for s in sols)
    G = pA + np.array([0, 0, geo.L5 + geo.L4])  # knee (origin of the planar problem)
    P_out = G + (P - G) * (1 + 1e-6 / np.linalg.norm(P - G))
    with pytest.raises(UnreachableError, match=r"eq\. 16"):
        ik.platform_ik_position_all(robot, 1, P_out, q[0], pA)
    # eq. 17: folded limit (theta2 = pi)
    q = np.array([0.3, math.pi, 0.4, 0.2])
    P = T_cling(kins[1], q, pA, 0.0)[:3, 3]
    assert ik.platform_ik_position_all(robot, 1, P, q[0], pA)
    P_in = G + (P - G) * (1 - 1e-6 / np.linalg.norm(P - G))
    with pytest.raises(UnreachableError, match=r"eq\. 17"):
        ik.platform_ik_position_all(robot, 1, P_in, q[0], pA)


# -------------------------------------------------------------------------------- numerical IK
def test_numerical_ik_position_pose_and_clinging(robot, rng, kins):
    kin = kins[2]
    for q in random_q(rng, 10, robot):
        p = tip(kin, q)
        r = ik.numerical_ik(robot, 2, p, phi=q[3])
        assert r.converged and r.position_error < 1e-9 and r.q[3] == pytest.approx(q[3])
        assert np.linalg.norm(tip(kin, r.q) - p) < 1e-9
        T = T_air(kin, q)
        r = ik.numerical_ik(robot, 2, T)
        assert r.converged and np.max(np.abs(T_air(kin, r.q) - T)) < 1e-8
        pA = np.array([0.05, 0.1, 0.0])
        Tc = T_cling(kin, q, pA, 0.3)
        r = ik.numerical_ik(robot, 2, Tc, chain="clinging", p_A=pA, yaw_A=0.3)
        assert r.converged and np.max(np.abs(T_cling(kin, r.q, pA, 0.3) - Tc)) < 1e-8
        r = ik.numerical_ik(robot, 2, Tc, chain="clinging", p_A=pA, yaw_A=0.3, q0=q + 0.05)
        assert r.converged and same_angles(r.q, q, 1e-7)


def test_numerical_ik_general_pose_refused(robot, kins):
    q = np.array([0.3, 0.2, -0.4, 0.5])
    T = T_air(kins[1], q)
    T[:3, :3] = rotation_about(np.array([1.0, 0.0, 0.0]), 0.2) @ T[:3, :3]
    with pytest.raises(UnreachableError) as e:
        ik.numerical_ik(robot, 1, T)
    assert e.value.field == "target" and "residual stays above" in str(e.value)
    r = ik.numerical_ik(robot, 1, T, raise_on_failure=False)
    assert not r.converged and r.rotation_error > 1e-3


def test_numerical_ik_respects_limits_where_possible(robot, rng, kins):
    kin, geo = kins[1], ik.leg_geometry(robot, 1)
    # a target reachable only outside the joint limits (every closed-form branch outside)
    for q in random_q(rng, 2000):
        p = tip(kin, q)
        if not any(s.within_limits for s in ik.leg_ik_air_all(robot, 1, p)):
            break
    else:
        pytest.fail("no target outside the joint limits found")
    r = ik.numerical_ik(robot, 1, p, limits="prefer")
    assert r.converged and not r.within_limits
    with pytest.raises(UnreachableError, match="within the joint limits"):
        ik.numerical_ik(robot, 1, p, limits="enforce")
    # a target with a within-limits branch: the solution is within the limits
    q = np.array([0.1, 0.2, -0.3, 0.0])
    r = ik.numerical_ik(robot, 1, tip(kin, q), limits="enforce", q0=np.zeros(4))
    assert r.converged and geo.within_limits(r.q)


# ------------------------------------------------------------ the paper's equations (docs)
def _paper_eq5(q):
    t1, t2, t3, t4 = q
    c1, s1, c4, s4 = math.cos(t1), math.sin(t1), math.cos(t4), math.sin(t4)
    c23, s23 = math.cos(t2 + t3), math.sin(t2 + t3)
    return np.array(
        [
            [c4 * c23 * c1 + s4 * s1, -c4 * c23 * s1 + s4 * c1, c4 * s23],
            [s4 * c23 * c1 - c4 * s1, -s4 * c23 * s1 - c4 * c1, s4 * s23],
            [s23 * c1, -s23 * s1, -c23],
        ]
    )


def _paper_eq6(q, L):
    t1, t2, t3, t4 = q
    c1, s1, c3, s3 = math.cos(t1), math.sin(t1), math.cos(t3), math.sin(t3)
    c4, s4 = math.cos(t4), math.sin(t4)
    c23, s23 = math.cos(t2 + t3), math.sin(t2 + t3)
    L1, L2, L3, L4 = L["L1"], L["L2"], L["L3"], L["L4"]
    return np.array(
        [
            (c4 * c23 * c1 + s4 * s1) * L1 + c4 * (c23 * L2 + c3 * L3),
            (s4 * c23 * c1 - c4 * s1) * L1 + s4 * (c23 * L2 + c3 * L3),
            s23 * c1 * L1 + s23 * L2 + s3 * L3 + L4,
        ]
    )


def _chain_G_Pl(robot, q, alpha1):
    """``^G T_{P_l}`` of Table 1 with the alpha of joint 1's row set to ``alpha1``."""
    L = robot.L
    T = (
        dh_modified(0.0, 0.0, q[3], L["L4"])
        @ dh_modified(math.pi / 2, 0.0, q[2], 0.0)
        @ dh_modified(0.0, L["L3"], q[1], 0.0)
        @ dh_modified(alpha1, L["L2"], q[0], 0.0)
        @ tx(L["L1"])
    )
    return to_numpy(T)


def test_eq5_eq6_match_table1_only_with_alpha_plus_half_pi(robot, rng, kins):
    kin = kins[1]
    for q in random_q(rng, N):
        T_dh = to_numpy(kin.T_G_P(q) @ hz(kin.beta))  # ^G T_{P_l}: undo the leg frame
        T_plus = _chain_G_Pl(robot, q, +math.pi / 2)
        assert np.allclose(T_dh, _chain_G_Pl(robot, q, -math.pi / 2), atol=1e-12)
        assert np.allclose(_paper_eq5(q), T_plus[:3, :3], atol=1e-12)
        assert np.allclose(_paper_eq6(q, robot.L), T_plus[:3, 3], atol=1e-12)
        # against Table 1 (alpha = -pi/2) the terms in s1 change sign
        t1, _, _, t4 = q
        c1, s1, c4, s4 = math.cos(t1), math.sin(t1), math.cos(t4), math.sin(t4)
        c23 = math.cos(q[1] + q[2])
        x_E = np.array(
            [c4 * c23 * c1 - s4 * s1, s4 * c23 * c1 + c4 * s1, math.sin(q[1] + q[2]) * c1]
        )
        assert np.allclose(T_dh[:3, 0], x_E, atol=1e-12)
        assert T_dh[2, 2] == pytest.approx(c23, abs=1e-12)  # eq. 5 has -c23
        assert np.allclose(T_dh[:3, 3] - _paper_eq6(q, robot.L), 0, atol=1e-12) == (abs(s1) < 1e-12)


def test_eq9_is_eq5_transposed_and_table1_gives_the_dh_rotation(robot, rng, kins):
    kin = kins[3]
    geo = ik.leg_geometry(robot, 3)
    for q in random_q(rng, N):
        R_P_A = T_air(kin, q)[:3, :3]
        R_E_A = geo.R_P_E.T @ R_P_A
        R_dh = to_numpy(zyz_matrix(q[3], -(q[1] + q[2]), q[0]))  # ^G R_{P_l}, Table 1
        assert np.allclose(R_E_A, R_dh.T, atol=1e-12)
        assert np.allclose(R_E_A, _chain_G_Pl(robot, q, -math.pi / 2)[:3, :3].T, atol=1e-12)


def test_eq10_has_a_sign_typo_and_another_convention(robot, rng, kins):
    L2, L3, Lb4 = planar_lengths(robot)
    n_bad = 0
    for q, d, rho in air_samples(robot, rng, kins, 2):
        t1, t2, t3, _ = q
        zeta = L3 * math.sin(t2) - Lb4 * math.cos(t2 + t3)
        assert np.allclose(d, [-rho * math.cos(t1), rho * math.sin(t1), zeta], atol=1e-12)
        # paper's eq. 10 with theta3' = theta3 - pi/2 and x flipped ...
        t3p = t3 - math.pi / 2
        rp = math.cos(t2 + t3p) * Lb4 + math.cos(t2) * L3 + L2
        z_printed = math.sin(t2 + t3p) * Lb4 - math.sin(t2) * L3
        z_fixed = math.sin(t2 + t3p) * Lb4 + math.sin(t2) * L3
        assert np.allclose([-rp * math.cos(t1), rp * math.sin(t1), z_fixed], d, atol=1e-12)
        n_bad += abs(z_printed - d[2]) > 1e-6  # ... matches only with +s2 L3
    assert n_bad > 0.95 * N


def test_eq22_entry_22_typo(rng):
    for phi, th, psi in rng.uniform(-np.pi, np.pi, size=(N, 3)):
        R = to_numpy(zyz_matrix(phi, th, psi))
        sp, cp, ct, ss, cs = (
            math.sin(phi),
            math.cos(phi),
            math.cos(th),
            math.sin(psi),
            math.cos(psi),
        )
        assert R[1, 1] == pytest.approx(-sp * ct * ss + cp * cs, abs=1e-12)
        printed = -sp * ct * ss + cp * ss
        assert (abs(R[1, 1] - printed) < 1e-9) == (abs(cp * (cs - ss)) < 1e-9)


@pytest.mark.parametrize("leg", LEGS)
def test_eqs23_25_zyz_of_the_clinging_platform(robot, rng, kins, leg):
    kin, geo = kins[leg], ik.leg_geometry(robot, leg)
    for q, pA, yaw in _random_cling(rng, N // 2):
        R = T_cling(kin, q, pA, yaw)[:3, :3]
        phi, th, psi = np.array(zyz_angles(R)).ravel()
        assert np.allclose(ik.wrap_angle(ik.platform_zyz(robot, leg, q, yaw) - [phi, th, psi]), 0)
        c23 = math.cos(q[1] + q[2])
        assert math.cos(th) == pytest.approx(c23, abs=1e-12)  # eq. 23 printed: -c23
        assert math.sin(psi - (q[0] - geo.beta)) == pytest.approx(0, abs=1e-9)  # eq. 24
        assert math.sin(phi - (q[3] + yaw)) == pytest.approx(0, abs=1e-9)  # eq. 25


def test_eq11_15_18_match_table1_with_theta1_for_psi(robot, rng, kins):
    """Eqs. 11, 15, 18 as printed (psi_P -> theta1, leg frame = {P}), against the DH chain."""
    kin = kins[1]
    L = robot.L
    L1, L2, L3, L4, L5 = (L[k] for k in ("L1", "L2", "L3", "L4", "L5"))
    for q in random_q(rng, N):
        pA = np.zeros(3)
        P = T_cling(kin, q, pA, 0.0)[:3, 3]
        t1, t2, t3, t4 = q
        s1, c1 = math.sin(t1), math.cos(t1)
        x, y, z = P[0], P[1], P[2] - L5 - L4  # x_PAB, y_PAB, z_PAB (B = the point A + L5 n)
        Lb2 = c1 * L1 + L2
        X = L3 * math.cos(t3) + Lb2 * math.cos(t2 + t3)  # sign picked by eq. 11's +-
        rt = math.sqrt(x * x + y * y - (s1 * L1) ** 2)
        c4 = [(y * s1 * L1 + sg * x * rt) / (x * x + y * y) for sg in (1, -1)]
        assert c4[0 if X >= 0 else 1] == pytest.approx(math.cos(t4), abs=1e-9)  # eq. 11
        c2 = (x * x + y * y + z * z - L3**2 - Lb2**2 - (s1 * L1) ** 2) / (2 * L3 * Lb2)
        assert c2 == pytest.approx(math.cos(t2), abs=1e-9)  # eq. 15
        k2 = L3**2 + 2 * math.cos(t2) * L3 * Lb2 + Lb2**2
        rt18 = math.sqrt(max(0.0, k2 - z * z))
        s3 = [
            ((math.cos(t2) * Lb2 + L3) * z + sg * math.sin(t2) * Lb2 * rt18) / k2 for sg in (1, -1)
        ]
        assert s3[1 if X >= 0 else 0] == pytest.approx(math.sin(t3), abs=1e-9)  # eq. 18


def test_eq26_27_match_table1_in_dh_convention(robot, rng, kins):
    L2, L3, Lb4 = planar_lengths(robot)
    for q, (x, y, z), rho in air_samples(robot, rng, kins, 4):
        t1, _, t3, _ = q
        assert math.tan(t1) == pytest.approx(-y / x, rel=1e-6, abs=1e-9)  # eq. 26: -y/x
        sg = -1 if rho >= 0 else 1  # eq. 27's +- is minus the hip branch
        r = math.hypot(x, y)
        c3p = (x * x + y * y + sg * 2 * L2 * r + z * z + L2**2 - Lb4**2 - L3**2) / (2 * Lb4 * L3)
        assert c3p == pytest.approx(math.sin(t3), abs=1e-9)  # cos(theta3 - pi/2)


def test_eq28_printed_inequalities_are_reversed(robot, rng, kins):
    L2, L3, Lb4 = planar_lengths(robot)
    for _, (x, y, z), rho in air_samples(robot, rng, kins, 1):
        m = (math.copysign(math.hypot(x, y), rho) - L2) ** 2 + z * z
        printed = (Lb4 + L3) ** 2 <= m <= (Lb4 - L3) ** 2
        corrected = (Lb4 - L3) ** 2 - 1e-12 <= m <= (Lb4 + L3) ** 2 + 1e-12
        assert corrected and not printed


def _paper_eq29(z, c3p, s3p, L3, Lb4, Ln):
    """Eq. 29's two values of sin(theta2); printed with ``Ln = L4``, correct with ``Ln = Lb4``."""
    arg = Ln**2 + 2 * c3p * Ln * L3 + L3**2 - z * z
    if arg < 0:
        return [math.nan, math.nan]
    den = Lb4**2 + 2 * c3p * L3 * Ln + L3**2
    return [(z * (c3p * Ln + L3) + sg * s3p * Ln * math.sqrt(arg)) / den for sg in (1, -1)]


def test_eq29_needs_lbar4_everywhere(robot, rng, kins):
    L2, L3, Lb4 = planar_lengths(robot)
    L4 = robot.L["L4"]
    printed_ok = 0
    for q, (_, _, z), rho in air_samples(robot, rng, kins, 1):
        t2, t3 = q[1], q[2]
        c3p, s3p = math.sin(t3), -math.cos(t3)  # paper's theta3' = theta3 - pi/2

        fixed = _paper_eq29(z, c3p, s3p, L3, Lb4, Ln=Lb4)
        u = rho - L2
        assert fixed[1 if u >= 0 else 0] == pytest.approx(math.sin(t2), abs=1e-9)
        printed_ok += any(
            abs(v - math.sin(t2)) < 1e-6 for v in _paper_eq29(z, c3p, s3p, L3, Lb4, Ln=L4)
        )
    assert printed_ok < 0.05 * N


def test_eq30_34_conditions(robot, kins):
    L = robot.L
    L2, L3, L4, Lb4 = L["L2"], L["L3"], L["L4"], L["L4"] + L["L5"]
    # eq. 33 excludes a value of cos(theta3) outside [-1, 1]: vacuous (with L4 or L4 + L5)
    assert (L4**2 + L3**2) / (2 * L4 * L3) > 1 and (Lb4**2 + L3**2) / (2 * Lb4 * L3) > 1
    kin = kins[1]
    # eq. 34 (x^2 + y^2 >= L2^2) is not necessary: theta2 = 90 deg, s23 = -0.2 gives rho < L2
    q = np.array([0.2, math.pi / 2, -math.pi / 2 - math.asin(0.2), 0.0])
    x, y, z = tip_in_hip_frame(robot, 1, kin, q)
    assert x * x + y * y < L2**2
    sols = ik.leg_ik_air_all(robot, 1, tip(kin, q))
    assert any(same_angles(s.q, q) for s in sols)
    # "z_AE != 0" (after eq. 34) is not necessary: the stretched horizontal leg has z = 0
    q = np.array([0.0, 0.0, math.pi / 2, 0.0])
    assert tip_in_hip_frame(robot, 1, kin, q)[2] == pytest.approx(0, abs=1e-15)
    sols = ik.leg_ik_air_all(robot, 1, tip(kin, q))
    assert all(np.linalg.norm(tip(kin, s.q) - tip(kin, q)) < FK_TOL for s in sols)
    # eq. 30 is always true once eq. 28 holds: Lb4^2 + 2 s3 Lb4 L3 + L3^2 - z^2 = u^2 >= 0
    q = np.array([0.4, -0.3, 0.5, 0.0])
    x, y, z = tip_in_hip_frame(robot, 1, kin, q)
    u = math.hypot(x, y) - L2
    val = Lb4**2 + 2 * math.sin(q[2]) * Lb4 * L3 + L3**2 - z * z
    assert val == pytest.approx(u * u, abs=1e-12)


def test_eq11_disagrees_with_the_papers_own_eq6(robot, rng):
    """Eq. 11 fits Table 1 (above) but not eq. 6 (alpha = +pi/2), where the s1 terms flip."""
    L = robot.L
    L1, L2, L3 = L["L1"], L["L2"], L["L3"]
    wrong = 0
    for q in random_q(rng, N):
        t1, t2, t3, t4 = q
        x, y, _ = _paper_eq6(q, robot.L)
        s1, c1 = math.sin(t1), math.cos(t1)
        X = L3 * math.cos(t3) + (L2 + L1 * c1) * math.cos(t2 + t3)
        rt = math.sqrt(max(0.0, x * x + y * y - (s1 * L1) ** 2))
        c4 = (y * s1 * L1 + (1 if X >= 0 else -1) * x * rt) / (x * x + y * y)
        wrong += abs(c4 - math.cos(t4)) > 1e-6
    assert wrong > 0.9 * N


def test_eq16_17_swap_when_lbar2_is_negative(robot, kins):
    """For L2 + L1 c1 < 0 (theta1 > 109.5 deg) the printed bound of eq. 16 is the minimum."""
    L = robot.L
    L1, L2, L3 = L["L1"], L["L2"], L["L3"]
    t1 = math.radians(115.0)
    assert L2 + L1 * math.cos(t1) < 0
    pA = np.zeros(3)
    q = np.array([t1, math.pi, 0.4, 0.2])  # femur folded back over the coxa+platform arm
    P = T_cling(kins[1], q, pA, 0.0)[:3, 3]
    x, y, z = P[0], P[1], P[2] - L["L5"] - L["L4"]
    r2 = x * x + y * y + z * z
    printed_max = (L3 + L2) ** 2 + 2 * L1 * math.cos(t1) * (L3 + L2) + L1**2
    assert r2 > printed_max + 1e-3  # eq. 16 as printed would refuse it
    sols = ik.platform_ik_position_all(robot, 1, P, t1, pA)
    assert any(same_angles(s.q, q) for s in sols)
    assert all(s.position_error < FK_TOL for s in sols)


def test_eq19_21_z_pab_zero_is_solvable(robot, kins):
    """The paper's extra condition z_PAB != 0 is not needed: theta2 = theta3 = 0 gives Z = 0."""
    q = np.array([0.4, 0.0, 0.0, -0.3])
    pA = np.array([0.2, 0.1, 0.0])
    P = T_cling(kins[2], q, pA, 0.0)[:3, 3]
    L = robot.L
    assert P[2] - pA[2] - L["L5"] - L["L4"] == pytest.approx(0.0, abs=1e-14)
    sols = ik.platform_ik_position_all(robot, 2, P, q[0], pA)
    # theta2 = 0 is also the stretched (eq. 16) boundary: the angle is sqrt(eps)-conditioned
    assert any(same_angles(s.q, q, 1e-6) for s in sols)
    assert all(s.position_error < FK_TOL for s in sols)

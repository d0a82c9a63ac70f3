"""Singularity analysis (section 3 of the paper) against the DH chain.

Every closed form of :mod:`kamambare_ocp.singularity` is checked against the CasADi Jacobians of
the DH chain, the Jacobians against finite differences, and every paper condition that carries a
typo gets a numerical counterexample (docs/singularities.md lists them).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from kamambare_ocp import singularity as sing
from kamambare_ocp.kinematics import LegKinematics
from kamambare_ocp.spatial import zyz_matrix
from kamambare_ocp.workspace import closed_chain_configuration

ROUND_OFF = 1e-15  # m^3: |det| at a singular configuration (entries ~ 0.1 m)


def lengths(robot):
    L = robot.L
    return L["L1"], L["L2"], L["L3"], L["L4"] + L["L5"]


def num(x):
    """A constant CasADi expression as a NumPy array."""
    return np.array(ca.evalf(x), dtype=float)


def random_q(rng, n):
    return rng.uniform(-math.pi, math.pi, (n, 4))


def fd_jacobian(f, x, h=1e-6):
    x = np.asarray(x, dtype=float)
    cols = []
    for k in range(x.size):
        e = np.zeros_like(x)
        e[k] = h
        cols.append((np.asarray(f(x + e)) - np.asarray(f(x - e))) / (2 * h))
    return np.stack(cols, axis=-1)


@pytest.fixture(scope="module")
def stance(robot):
    """A two-leg (1, 3) closed-chain configuration from the closed-form coupler curve."""
    L1, L2, L3, Lb4 = lengths(robot)
    h = 0.3
    rho = L2 + L3 * math.cos(math.asin((h - Lb4) / L3))
    A = {}
    for leg in (1, 3):
        g = math.radians(robot.platform.corner_angle_deg[leg])
        A[leg] = np.array([(L1 + 0.7 * rho) * math.cos(g), (L1 + 0.7 * rho) * math.sin(g), 0.0])
    return A, h


# ---------------------------------------------------------------------------------------------
# leg in the air
# ---------------------------------------------------------------------------------------------
def test_leg_planar_coordinates_match_fk(robot, rng):
    kin = LegKinematics(robot, 2)
    for q in random_q(rng, 20):
        out = kin.fk_air(q)
        p, hip = np.array(out[1]).ravel(), np.array(out[5]).ravel()
        R_PE = num(zyz_matrix(kin.beta, 0.0, 0.0))
        pE = R_PE.T @ (p - hip)
        rho, zeta = sing.leg_planar_coordinates(robot, q)
        expect = -rho * np.array([math.cos(q[0]), -math.sin(q[0]), 0.0]) + [0, 0, zeta]
        assert np.allclose(pE, expect, atol=1e-14)


def test_leg_det_closed_form_matches_dh_jacobian(robot, rng, record_error):
    q = random_q(rng, 200)
    m = sing.leg_singularity_measures(robot, 1, q)
    err = np.abs(m["det_J_pos"] - m["det_J_pos_closed_form"]).max()
    assert record_error("det J_pos closed form vs DH", err) < 1e-15
    # manipulability of the square Jacobians = |det|; J_air's last row (0, 0, 0, 1)
    assert np.allclose(m["J_pos_manipulability"], np.abs(m["det_J_pos"]), atol=1e-16)
    assert np.allclose(m["J_air_manipulability"], np.abs(m["det_J_pos"]), atol=1e-16)
    assert np.all(m["margin"] >= 0) and np.all(m["margin"] <= 1)


def test_leg_jacobians_vs_finite_differences(robot, rng, record_error):
    kin = LegKinematics(robot, 3)
    f = sing.leg_singularity_function(robot, 3)
    for q in random_q(rng, 10):
        J = np.array(f(q)[0])
        Jfd = fd_jacobian(lambda x, q=q: np.array(kin.fk_air(np.r_[x, q[3]])[1]).ravel(), q[:3])
        record_error("J_pos vs finite differences", np.abs(J - Jfd).max())
        assert np.allclose(J, Jfd, atol=1e-9)
        Jq = np.array(sing.hip_jacobian_clinging_function(robot, 3)(q))
        hipf = sing.clinging_hip_function(robot, 3)

        def hip(x, q=q, hipf=hipf):
            qq = np.array([q[0], x[2], x[1], x[0]])
            return np.array(hipf(qq, np.zeros(3))).ravel()

        Jqfd = fd_jacobian(hip, np.array([q[3], q[2], q[1]]))
        record_error("J_q vs finite differences", np.abs(Jq - Jqfd).max())
        assert np.allclose(Jq, Jqfd, atol=1e-9)


@pytest.mark.parametrize("theta3", [math.pi / 2, -math.pi / 2])
def test_stretched_and_folded_knee_are_singular(robot, rng, theta3):
    """cos(theta3) = 0: missing from eq. 57's condition; not z_AE = 0 (eq. 34 text, Fig. 11)."""
    q = random_q(rng, 30)
    q[:, 2] = theta3
    m = sing.leg_singularity_measures(robot, 1, q)
    assert np.abs(m["det_J_pos"]).max() < ROUND_OFF
    assert np.abs(m["zeta"]).min() > 1e-3  # singular with the tip well off z_AE = 0
    _, _, L3, Lb4 = lengths(robot)
    reach = L3 + Lb4 if theta3 > 0 else abs(Lb4 - L3)
    assert np.allclose(m["reach_DA"], reach, atol=1e-15)  # the workspace boundary


def test_z_AE_zero_is_not_singular(robot):
    """Counterexample to the paper's "singularity due to z_AE = 0": zeta = 0, det != 0."""
    _, L2, L3, Lb4 = lengths(robot)
    theta3 = 0.3
    # zeta = L3 s2 - Lb4 c23 = 0  <=>  s2 (L3 + Lb4 s3) = Lb4 c3 c2
    theta2 = math.atan2(Lb4 * math.cos(theta3), L3 + Lb4 * math.sin(theta3))
    q = np.array([0.2, theta2, theta3, 0.0])
    m = sing.leg_singularity_measures(robot, 1, q)
    assert abs(m["zeta"][0]) < 1e-15
    assert abs(m["det_J_pos"][0]) > 0.1 * sing.leg_det_scale(robot)


@pytest.mark.parametrize("theta3", [math.pi / 4, 0.0, -0.6, 1.2, -1.4])
def test_eq58_solutions_are_singular_and_match_paper(robot, theta3):
    """Eq. 58 (rho = 0): our two theta2 make det vanish; the paper's formula, read with
    theta3_paper = theta3 - pi/2, gives the same sines (Figs. 9-10 use theta3_paper = -pi/4)."""
    sols = sing.eq58_theta2_solutions(robot, theta3)
    assert np.all(np.isfinite(sols))
    for t2 in sols:
        q = np.array([0.4, t2, theta3, 0.0])
        m = sing.leg_singularity_measures(robot, 1, q)
        assert abs(m["rho"][0]) < 1e-15
        assert abs(m["det_J_pos"][0]) < ROUND_OFF
    paper = sing.paper_eq58_sin_theta2(robot, theta3 - math.pi / 2)
    assert np.allclose(np.sort(np.sin(sols)), np.sort(paper), atol=1e-14)


def test_eq59_condition_always_holds_for_table2(robot):
    """Eq. 59 (c3_paper = s3 >= (L2^2 - L3^2 - Lb4^2)/(2 L3 Lb4)) is -1 <= s3 for Table 2,
    because L2 = Lb4 - L3: the tip reaches the hip axis at every knee angle."""
    _, L2, L3, Lb4 = lengths(robot)
    assert abs((L2**2 - L3**2 - Lb4**2) / (2 * L3 * Lb4) + 1.0) < 1e-15
    for t3 in np.linspace(-math.pi, math.pi, 37):
        assert np.all(np.isfinite(sing.eq58_theta2_solutions(robot, t3)))


def test_paper_eq57_condition_counterexample(robot):
    """Eq. 57's factor c23 Lb4 + c2 L3 + L2 read with DH angles vanishes at a regular point."""
    _, L2, L3, Lb4 = lengths(robot)
    q = np.array([0.0, math.acos(-L2 / (L3 + Lb4)), 0.0, 0.0])  # theta3 = 0
    assert abs(sing.paper_eq57_condition(robot, q)) < 1e-15
    m = sing.leg_singularity_measures(robot, 1, q)
    assert abs(m["det_J_pos"][0]) > 0.1 * sing.leg_det_scale(robot)


def test_margin_function_smooth_and_zero_at_singularities(robot, rng):
    f = sing.leg_singularity_margin_function(robot, 1)
    q = ca.SX.sym("q", 4)
    grad = ca.Function("g", [q], [ca.gradient(f(q), q)])
    singular = [np.array([0.1, 0.5, math.pi / 2, 0.0]), np.array([0.1, 0.5, -math.pi / 2, 0.3])]
    singular += [np.array([0.0, t2, 0.7, 0.0]) for t2 in sing.eq58_theta2_solutions(robot, 0.7)]
    for qs in singular:
        assert float(f(qs)) < 1e-12
        assert np.all(np.isfinite(np.array(grad(qs))))
    vals = np.array([float(f(x)) for x in random_q(rng, 50)])
    assert np.all((vals >= 0) & (vals <= 1))
    sq = sing.leg_singularity_margin_function(robot, 1, kind="det_squared")
    x = random_q(rng, 1)[0]
    w = sing.leg_det_closed_form(robot, x) / sing.leg_det_scale(robot)
    assert abs(float(sq(x)) - w**2) < 1e-15
    fac = sing.leg_singularity_factors_function(robot, 1)
    c3, r = np.array(fac(x)).ravel()
    _, _, L3, Lb4 = lengths(robot)
    assert (
        abs(-L3 * Lb4 * c3 * r * sing.leg_reach_scale(robot) / sing.leg_det_scale(robot) - w)
        < 1e-14
    )
    with pytest.raises(ValueError):
        sing.leg_singularity_margin_function(robot, 1, kind="nope")


# ---------------------------------------------------------------------------------------------
# pushing stage
# ---------------------------------------------------------------------------------------------
def test_det_jq_closed_form_matches_dh(robot, rng, record_error):
    f = sing.hip_jacobian_clinging_function(robot, 2)
    q = random_q(rng, 100)
    dets = np.array([np.linalg.det(np.array(f(x))) for x in q])
    err = np.abs(dets - sing.det_jq_closed_form(robot, q)).max()
    assert record_error("det J_q closed form vs DH", err) < 1e-16


@pytest.mark.parametrize("theta2", [0.0, math.pi, -math.pi])
def test_theta2_zero_pi_singular(robot, rng, theta2):
    """Eq. 51's first factor: coxa aligned with the femur (Fig. 6)."""
    f = sing.hip_jacobian_clinging_function(robot, 1)
    for q in random_q(rng, 10):
        q[1] = theta2
        assert abs(np.linalg.det(np.array(f(q)))) < ROUND_OFF


@pytest.mark.parametrize("theta2", [0.3, 1.0, -0.8, 2.5])
def test_eq52_two_solutions_are_singular(robot, theta2):
    """Eq. 52 (hip above the tibia axis, Fig. 7) is right; eq. 51 as printed is not."""
    f = sing.hip_jacobian_clinging_function(robot, 1)
    _, L2, L3, _ = lengths(robot)
    sols = sing.eq52_theta3_solutions(robot, theta2)
    assert abs(abs(sols[0] - sols[1]) - math.pi) < 1e-15
    paper_c3 = abs(math.sin(theta2)) / math.sqrt(L3**2 / L2**2 + 2 * L3 / L2 * math.cos(theta2) + 1)
    assert np.allclose(np.sort(np.cos(sols)), [-paper_c3, paper_c3], atol=1e-15)
    # eq. 53 holds for every theta2 when L2 != L3
    assert math.cos(theta2) > -(L3**2 / L2**2 + 1) / (2 * L3 / L2)
    for t3 in sols:
        q = np.array([0.5, theta2, t3, 0.2])
        assert abs(np.linalg.det(np.array(f(q)))) < ROUND_OFF
        assert abs(sing.paper_eq51_det(robot, q)) > 1e-3 * sing.jq_det_scale(robot)  # missed
        hipE = np.array(sing.clinging_hip_function(robot, 1)(q, np.zeros(3))).ravel()
        assert np.hypot(hipE[0], hipE[1]) < 1e-15  # E on the tibia axis


def test_paper_eq51_counterexample(robot):
    """Eq. 51 as printed vanishes at c2 L2 + c3 L3 = 0 where the true det does not."""
    _, L2, L3, _ = lengths(robot)
    t2 = 1.0
    q = np.array([0.0, t2, math.acos(-math.cos(t2) * L2 / L3), 0.0])
    assert abs(sing.paper_eq51_det(robot, q)) < 1e-16
    assert abs(sing.det_jq_closed_form(robot, q)) > 0.05 * sing.jq_det_scale(robot)


def test_euler_frame_singularity():
    """det J_x2 = -sin(theta'); the parallel platform sits on the singularity in {O} and at
    theta' = pi/2 in the rotated frame of Fig. 8(b), whose singular set is z_P || y_O only."""
    for yaw in np.linspace(-3, 3, 7):
        R = num(zyz_matrix(yaw, 0.0, 0.0))
        ang, det = sing.euler_singularity(R, "surface")
        assert ang[1] == 0.0 and abs(det) < 1e-16
        ang, det = sing.euler_singularity(R, "rotated")
        assert abs(ang[1] - math.pi / 2) < 1e-15 and abs(det + 1.0) < 1e-15
    # the rotated frame is singular when the platform normal is the climbing direction ...
    R_up = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]).T  # z_P = y_O
    assert abs(sing.euler_singularity(R_up, "rotated")[1]) < 1e-15
    assert abs(sing.euler_singularity(R_up, "surface")[0][1] - math.pi / 2) < 1e-15
    # ... but not for every theta_P = pi/2 (the paper's statement): z_P = x_O is regular
    R_side = np.array([[0.0, 0, -1], [0, 1, 0], [1, 0, 0]]).T
    assert abs(sing.euler_singularity(R_side, "surface")[0][1] - math.pi / 2) < 1e-15
    assert abs(abs(sing.euler_singularity(R_side, "rotated")[1]) - 1.0) < 1e-15
    for theta in np.linspace(0, math.pi, 9):
        E = np.array(sing.euler_rate_matrix(0.7, theta))
        assert abs(np.linalg.det(E) + math.sin(theta)) < 1e-15


def test_eq23_sign_counterexample(robot):
    """Eq. 23 (c theta_P = -c theta23) is wrong in the DH chain: q = 0 has the platform parallel
    to the surface (theta_P = 0), eq. 23 would give pi."""
    kin = LegKinematics(robot, 1)
    T = np.array(kin.fk_clinging(np.zeros(4), np.zeros(3), 0))
    ang, _ = sing.euler_singularity(T[:3, :3])
    assert ang[1] == 0.0
    for q in np.random.default_rng(3).uniform(-1.5, 1.5, (10, 4)):
        T = np.array(kin.fk_clinging(q, np.zeros(3), 0))
        ang, _ = sing.euler_singularity(T[:3, :3])
        assert abs(math.cos(ang[1]) - math.cos(q[1] + q[2])) < 1e-14
        # ^O R_P = Rz(theta4) Ry(-theta23) Rz(theta1 - beta_l): eqs. 24-25 up to beta_l
        R = num(zyz_matrix(q[3], -(q[1] + q[2]), q[0] - kin.beta))
        assert np.allclose(R, T[:3, :3], atol=1e-14)


def test_paper_jx_is_identically_singular_and_corrected_is_not(robot, stance, record_error):
    A, h = stance
    u = np.linspace(-3, 3, 25)
    P, yaw, qs, ok = closed_chain_configuration(robot, (1, 3), A, h, u)
    assert ok.sum() > 3
    qs = {leg: q[ok] for leg, q in qs.items()}
    m = sing.closed_chain_singularity_measures(robot, (1, 3), qs, A)
    assert record_error("closed-chain closure (coupler curve)", m["closure_position"].max()) < 1e-12
    assert m["closure_rotation"].max() < 1e-12
    # det(Omega_3 - Omega_1) = 0 for any pair of hips: J_xp1 has rank 5
    assert np.abs(m["det_Jx_paper_rotated"]).max() < 1e-15
    assert m["sigma_min_Jxp1"].max() < 1e-14
    # with the passive hip row: -|E3 - E1|^2 sin(theta')
    L1 = robot.L["L1"]
    assert np.allclose(m["det_Jx_corrected_rotated"], -((2 * L1) ** 2), atol=1e-14)
    assert np.allclose(m["det_Jx_corrected_surface"], 0.0, atol=1e-15)
    assert np.allclose(m["theta_P_rotated"], math.pi / 2, atol=1e-14)
    assert np.all(m["Jx_corrected_sigma_min_rotated"] > 1e-3)
    assert np.all(m["sigma_min_locked_actuators"] > 0.1)  # no physical type-II singularity
    # combined: never both singular in the rotated frame
    assert np.all(m["combined_rotated"] > 0.1)
    for leg in (1, 3):
        assert np.allclose(m[f"det_Jq_leg{leg}"], m[f"det_Jq_leg{leg}_closed_form"], atol=1e-16)
        assert np.all(m[f"sigma_min_leg{leg}_full"] > 1e-3)


def test_closed_chain_velocity_relation(robot, stance, record_error):
    """J_q dq = J_x dx (eq. 45) and the corrected row along a closed-chain motion."""
    A, h = stance
    f = sing.closed_chain_function(robot, (1, 3))
    R_ref = sing.ROTATED_EULER_FRAME
    eps = 1e-6
    ug = np.linspace(-math.pi, math.pi, 61)
    ok = closed_chain_configuration(robot, (1, 3), A, h, ug)[3]
    good = [ug[i] for i in range(1, 60) if ok[i - 1] and ok[i] and ok[i + 1]]
    assert len(good) >= 3
    for u0, dz in ((good[0], 0.0), (good[len(good) // 2], 1.0), (good[-1], 0.5)):
        pts = []
        for s in (-1, 1):
            z = h + s * eps * dz
            uu = u0 + s * eps
            P, yaw, qs, ok = closed_chain_configuration(robot, (1, 3), A, z, np.array([uu]))
            assert ok[0]
            T = np.array(LegKinematics(robot, 1).fk_clinging(qs[1][0], A[1], 0))
            ang, _ = sing.euler_singularity(T[:3, :3], "rotated")
            pts.append((np.r_[T[:3, 3], ang], qs))
        dx = (pts[1][0] - pts[0][0]) / 2
        dq = {leg: (pts[1][1][leg][0] - pts[0][1][leg][0]) / 2 for leg in (1, 3)}
        q0 = {leg: (pts[1][1][leg][0] + pts[0][1][leg][0]) / 2 for leg in (1, 3)}
        out = f(q0[1], q0[3], A[1], A[3], R_ref)
        Jq, Jxp1, Jx2 = (np.array(out[k]) for k in (1, 2, 3))
        Jxc, row = np.array(out[4]), np.array(out[8])
        dqa = np.r_[dq[1][[3, 2, 1]], dq[3][[3, 2, 1]]]
        lhs, rhs = Jq @ dqa, Jxp1 @ Jx2 @ dx
        record_error("J_q dq - J_x dx (closed chain, FD)", np.abs(lhs - rhs).max() / eps)
        assert np.allclose(lhs, rhs, atol=1e-7 * eps)
        assert abs((row @ dqa)[0] - (Jxc @ dx)[6]) < 1e-7 * eps


def test_jx_rows_vs_finite_differences(robot, stance):
    """Rows of J_xp1 J_x2: d E_l / d x_p for x_p = [P, Euler angles in {O'}]."""
    A, h = stance
    f = sing.closed_chain_function(robot, (1, 3))
    P, yaw, qs, ok = closed_chain_configuration(robot, (1, 3), A, h, np.array([0.5]))
    q1, q3 = qs[1][0], qs[3][0]
    for frame in ("rotated", sing.EULER_FRAMES["rotated"] @ num(zyz_matrix(0.3, 0.4, 0.5))):
        R_ref = sing.euler_frame_matrix(frame)
        out = f(q1, q3, A[1], A[3], R_ref)
        T = np.array(out[0])
        ang = np.array(out[6]).ravel()
        Jx = np.array(out[2]) @ np.array(out[3])
        hips = np.array(out[12])
        Y = hips - T[:3, 3:4]
        Yp = T[:3, :3].T @ Y  # hips in {P}

        def E(x, Yp=Yp, R_ref=R_ref):
            R = R_ref @ num(zyz_matrix(x[3], x[4], x[5]))
            return np.concatenate([x[:3] + R @ Yp[:, i] for i in range(2)])

        x0 = np.r_[T[:3, 3], ang]
        assert np.allclose(E(x0), hips.T.ravel(), atol=1e-14)
        assert np.allclose(fd_jacobian(E, x0), Jx, atol=1e-9)


def test_measures_shapes_and_validation(robot, stance):
    A, h = stance
    P, yaw, qs, ok = closed_chain_configuration(robot, (1, 3), A, h, np.linspace(-3, 3, 9))
    qs = {leg: q[ok] for leg, q in qs.items()}
    m = sing.closed_chain_singularity_measures(robot, [1, 3], qs, A)
    n = int(ok.sum())
    assert all(v.shape == (n,) for v in m.values())
    leg = sing.leg_singularity_measures(robot, 4, np.zeros(4))
    assert all(v.shape == (1,) for v in leg.values())
    with pytest.raises(ValueError):
        sing.closed_chain_function(robot, (1,))
    with pytest.raises(ValueError):
        sing.leg_singularity_measures(robot, 1, np.zeros((3, 3)))
    with pytest.raises(ValueError):
        sing.euler_frame_matrix("nope")


def test_clinging_margin_function(robot):
    f = sing.clinging_leg_singularity_margin_function(robot, 1)
    assert float(f(np.array([0.1, 0.0, 0.4, 0.2]))) < 1e-12
    t3 = sing.eq52_theta3_solutions(robot, 0.9)[0]
    assert float(f(np.array([0.1, 0.9, t3, 0.2]))) < 1e-12
    assert float(f(np.array([0.1, 0.9, -0.9, 0.2]))) > 0.1

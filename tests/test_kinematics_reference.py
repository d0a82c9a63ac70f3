"""Kinematics of :mod:`kamambare_ocp.kinematics` (and the chains of :mod:`.dynamics`) vs Pinocchio.

The Pinocchio models of ``pinocchio_reference`` are built independently from the DH rows; here
frame placements and Jacobians are compared at many random configurations.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
from pinocchio_reference import LEGS, TOL, air_model, clinging_model, frame_T, inv, rows, rz, tr

from kamambare_ocp.dynamics import air_chain, clinging_chain, forward_kinematics_chain
from kamambare_ocp.kinematics import LegKinematics, hip_position_in_platform

N_SAMPLES = 300


def _all_configs(robot, rng: np.random.Generator, n: int = N_SAMPLES) -> np.ndarray:
    """``n`` random ``[theta1..theta4]``: half within the joint limits, half in [-pi, pi]."""
    lims = np.array(robot.joint_limits.as_list())
    inside = rng.uniform(lims[:, 0], lims[:, 1], size=(n // 2, 4))
    anywhere = rng.uniform(-np.pi, np.pi, size=(n - n // 2, 4))
    return np.vstack([inside, anywhere])


def _np(x) -> np.ndarray:
    return np.array(ca.DM(x), dtype=float)


@pytest.fixture(scope="module")
def frames_fun():
    """``q -> T_P_E, T_P_D, T_P_C, T_P_B, T_P_G, T_P_A`` from LegKinematics.T_P_frames."""
    cache = {}

    def get(robot, leg):
        if leg not in cache:
            k = LegKinematics(robot, leg)
            q = ca.SX.sym("q", 4)
            fr = k.T_P_frames(q)
            cache[leg] = ca.Function("frames", [q], [fr[n] for n in "EDCBGA"])
        return cache[leg]

    return get


@pytest.mark.parametrize("leg", LEGS)
def test_air_frames_match_pinocchio(robot, rng, record_error, frames_fun, leg):
    """Every DH frame of the flying leg (E, D, C, B, G, A) and fk_air's points, in {P}."""
    k = LegKinematics(robot, leg)
    frames = frames_fun(robot, leg)
    model = air_model(robot, leg)
    data = model.createData()
    err = 0.0
    for q in _all_configs(robot, rng):
        pin.framesForwardKinematics(model, data, q)
        ref = {n: frame_T(model, data, n) for n in "EDCBGA"}
        ours = dict(zip("EDCBGA", (_np(T) for T in frames(q)), strict=True))
        for n in "EDCBGA":
            err = max(err, np.abs(ours[n] - ref[n]).max())
        T_A, p_tip, p_g, p_knee, p_j2, p_hip = (_np(x) for x in k.fk_air(q))
        err = max(
            err,
            np.abs(T_A - ref["A"]).max(),
            np.abs(p_tip.ravel() - ref["A"][:3, 3]).max(),
            np.abs(p_g.ravel() - ref["G"][:3, 3]).max(),
            np.abs(p_knee.ravel() - ref["C"][:3, 3]).max(),
            np.abs(p_knee.ravel() - ref["B"][:3, 3]).max(),  # B and C share the knee origin
            np.abs(p_j2.ravel() - ref["D"][:3, 3]).max(),
            np.abs(p_hip.ravel() - ref["E"][:3, 3]).max(),
        )
    assert record_error("kinematics: air frames E..A (m)", err) < TOL


def test_air_hips_on_square_corners(robot):
    """The hip E_l sits at distance L1 from P at the corner angle (reference and
    kinematics.hip_position_in_platform); P is at +L1 along x_E (last row of Table 1)."""
    L1 = robot.L["L1"]
    for leg in LEGS:
        m = air_model(robot, leg)
        d = m.createData()
        pin.framesForwardKinematics(m, d, np.zeros(4))
        T = frame_T(m, d, "E")
        a = np.radians(robot.platform.corner_angle_deg[leg])
        np.testing.assert_allclose(T[:3, 3], L1 * np.array([np.cos(a), np.sin(a), 0]), atol=1e-12)
        np.testing.assert_allclose(hip_position_in_platform(robot, leg), T[:3, 3], atol=1e-12)
        np.testing.assert_allclose((inv(T) @ np.r_[0, 0, 0, 1.0])[:3], [L1, 0, 0], atol=1e-12)


@pytest.mark.parametrize("leg", LEGS)
def test_air_chain_frames_match_pinocchio(robot, rng, record_error, leg):
    """dynamics.air_chain's joint frames and tip (the RNEA's geometry) vs Pinocchio's joints/A."""
    chain = air_chain(robot, leg)
    q_s = ca.SX.sym("q", 4)
    f = ca.Function("fk", [q_s], forward_kinematics_chain(chain, q_s))
    model = air_model(robot, leg)
    data = model.createData()
    err = 0.0
    for q in _all_configs(robot, rng)[:100]:
        pin.framesForwardKinematics(model, data, q)
        out = [_np(T) for T in f(q)]
        for j in range(4):
            err = max(err, np.abs(out[j] - data.oMi[j + 1].homogeneous).max())
        err = max(err, np.abs(out[4] - frame_T(model, data, "A")).max())
    assert record_error("kinematics: air_chain joint frames (m)", err) < TOL


@pytest.mark.parametrize("leg", LEGS)
def test_air_jacobians_match_pinocchio(robot, rng, record_error, leg):
    """jacobian_air_spatial = [omega; v] of the tip frame A in {P}, i.e. Pinocchio's
    LOCAL_WORLD_ALIGNED frame Jacobian (rows swapped); jacobian_air = its translational rows plus
    the gripper angle row d(phi)/dq = [0, 0, 0, 1]."""
    k = LegKinematics(robot, leg)
    model = air_model(robot, leg)
    data = model.createData()
    fid = model.getFrameId("A")
    err_s = err_t = 0.0
    for q in _all_configs(robot, rng):
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
        Js = _np(k.jacobian_air_spatial(q))
        Jt = _np(k.jacobian_air(q))
        err_s = max(err_s, np.abs(Js[:3] - J[3:]).max(), np.abs(Js[3:] - J[:3]).max())
        err_t = max(err_t, np.abs(Jt[:3] - J[:3]).max(), np.abs(Jt[3] - [0, 0, 0, 1]).max())
    assert record_error("kinematics: tip spatial Jacobian", err_s) < TOL
    assert record_error("kinematics: tip translational Jacobian", err_t) < TOL


@pytest.mark.parametrize("leg", LEGS)
def test_joint4_turns_the_gripper_about_minus_z(robot, rng, leg):
    """In the air joint 4 turns the gripper about -z_G = -z_A (inverse of Table 1's +z turn): in
    the tip frame, the joint-4 column of the tip Jacobian is a pure rotation (0, 0, -1)."""
    k = LegKinematics(robot, leg)
    model = air_model(robot, leg)
    data = model.createData()
    fid = model.getFrameId("A")
    for q in _all_configs(robot, rng)[:20]:
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)
        np.testing.assert_allclose(J[:, 3], [0, 0, 0, 0, 0, -1.0], atol=1e-12)
        R = _np(k.fk_air(q)[0])[:3, :3]
        Js = _np(k.jacobian_air_spatial(q))
        np.testing.assert_allclose(R.T @ Js[:3, 3], [0, 0, -1.0], atol=1e-12)
        np.testing.assert_allclose(Js[3:, 3], 0.0, atol=1e-12)


@pytest.mark.parametrize("leg", LEGS)
def test_clinging_frames_match_pinocchio(robot, rng, record_error, leg):
    """Clinging chain: ^G T_B .. ^G T_E (gripper_to_hip), ^G T_P (T_G_P), fk_clinging's ^O T_P and
    clinging_chain's frames vs the Pinocchio clinging model (q reversed: [t4, t3, t2, t1])."""
    k = LegKinematics(robot, leg)
    q_s = ca.SX.sym("q", 4)
    g2h = ca.Function("g2h", [q_s], [*k.gripper_to_hip(q_s), k.T_G_P(q_s)])
    chain = clinging_chain(robot, leg)
    qc_s = ca.SX.sym("qc", 4)
    fchain = ca.Function("fkc", [qc_s], forward_kinematics_chain(chain, qc_s))
    model = clinging_model(robot, leg)
    data = model.createData()
    L5 = robot.L["L5"]
    err_g = err_o = err_c = 0.0
    for q in _all_configs(robot, rng):
        qc = q[::-1].copy()
        pin.framesForwardKinematics(model, data, qc)
        ref = {n: frame_T(model, data, n) for n in ("B", "C", "D", "E", "P")}
        ours = [_np(T) for T in g2h(q)]
        for T, n in zip(ours, ("B", "C", "D", "E", "P"), strict=True):
            err_g = max(err_g, np.abs(T - ref[n]).max())
        pA = rng.normal(scale=0.5, size=3)
        yaw = rng.uniform(-np.pi, np.pi)
        T_O_G = tr(*pA) @ rz(yaw) @ tr(z=L5)
        T_O_P = _np(k.fk_clinging(q, pA, yaw))
        err_o = max(err_o, np.abs(T_O_P - T_O_G @ ref["P"]).max())
        out = [_np(T) for T in fchain(qc)]
        for j, n in enumerate(("B", "C", "D", "E")):
            err_c = max(err_c, np.abs(out[j] - ref[n]).max())
        err_c = max(err_c, np.abs(out[4] - ref["P"]).max())
    assert record_error("kinematics: clinging frames G->B..P (m)", err_g) < TOL
    assert record_error("kinematics: fk_clinging O->P (m)", err_o) < TOL
    assert record_error("kinematics: clinging_chain frames (m)", err_c) < TOL


@pytest.mark.parametrize("leg", LEGS)
def test_reference_models_are_mutually_inverse(robot, rng, leg):
    """Self-check of the reference: clinging ^G T_P == inverse of air ^P T_G, frame by frame."""
    ma, mc = air_model(robot, leg), clinging_model(robot, leg)
    da, dc = ma.createData(), mc.createData()
    for q in _all_configs(robot, rng)[:50]:
        pin.framesForwardKinematics(ma, da, q)
        pin.framesForwardKinematics(mc, dc, q[::-1].copy())
        T_G_P = frame_T(mc, dc, "P")
        np.testing.assert_allclose(T_G_P @ frame_T(ma, da, "G"), np.eye(4), atol=1e-12)
        for n in "EDCB":
            np.testing.assert_allclose(
                T_G_P @ frame_T(ma, da, n), frame_T(mc, dc, n), atol=1e-12, err_msg=n
            )
        np.testing.assert_allclose(
            T_G_P @ frame_T(ma, da, "A"), frame_T(mc, dc, "A"), atol=1e-12, err_msg="A"
        )


@pytest.mark.parametrize("leg", LEGS)
def test_fk_clinging_inverts_fk_air(robot, rng, record_error, leg):
    """Place the platform from a clinging leg (foothold p_A, yaw), then fly the same leg with the
    same angles from that platform: the tip lands on p_A with ^O R_A = Rz(yaw) (eqs. 2-4, 8)."""
    k = LegKinematics(robot, leg)
    err = 0.0
    for q in _all_configs(robot, rng):
        pA = rng.normal(scale=0.5, size=3)
        yaw = rng.uniform(-np.pi, np.pi)
        T_O_P = _np(k.fk_clinging(q, pA, yaw))
        T_O_A = T_O_P @ _np(k.fk_air(q)[0])
        err = max(err, np.abs(T_O_A - tr(*pA) @ rz(yaw)).max())
    assert record_error("kinematics: fk_clinging o fk_air round trip (m)", err) < TOL


def test_reference_matches_table1_multiplied_by_hand(robot, rng):
    """Self-check of the reference against Table 1 multiplied out by hand:
    ^G T_E = Rz(t4) Tz(L4) Rx(pi/2) Rz(t3) Tx(L3) Rz(t2) Rx(-pi/2) Tx(L2) Rz(t1), P_l = E Tx(L1).

    (The paper's closed forms, eqs. 5-6, differ from this product of its own Table 1 by the sign
    of the s1 terms and of the third column; the code follows Table 1.)"""
    L = robot.L
    R = rows(robot)
    assert [R[j].d for j in (4, 3, 2, 1)] == [L["L4"], 0, 0, 0]
    mc = clinging_model(robot, 1)
    dc = mc.createData()
    for q in _all_configs(robot, rng)[:50]:
        t1, t2, t3, t4 = q
        c1, s1, c4, s4 = np.cos(t1), np.sin(t1), np.cos(t4), np.sin(t4)
        c3, s3 = np.cos(t3), np.sin(t3)
        c23, s23 = np.cos(t2 + t3), np.sin(t2 + t3)
        R_GE = np.array(
            [
                [c4 * c23 * c1 - s4 * s1, -c4 * c23 * s1 - s4 * c1, -c4 * s23],
                [s4 * c23 * c1 + c4 * s1, -s4 * c23 * s1 + c4 * c1, -s4 * s23],
                [s23 * c1, -s23 * s1, c23],
            ]
        )
        reach = c3 * L["L3"] + c23 * L["L2"]
        p_E = np.array([c4 * reach, s4 * reach, L["L4"] + s3 * L["L3"] + s23 * L["L2"]])
        pin.framesForwardKinematics(mc, dc, q[::-1].copy())
        T_E = frame_T(mc, dc, "E")
        np.testing.assert_allclose(T_E[:3, :3], R_GE, atol=1e-12)
        np.testing.assert_allclose(T_E[:3, 3], p_E, atol=1e-12)
        np.testing.assert_allclose(
            frame_T(mc, dc, "P_l")[:3, 3], p_E + L["L1"] * R_GE[:, 0], atol=1e-12
        )
        # knee and joint 2 (the points the centres of mass are put between)
        np.testing.assert_allclose(frame_T(mc, dc, "C")[:3, 3], [0, 0, L["L4"]], atol=1e-12)
        np.testing.assert_allclose(
            frame_T(mc, dc, "D")[:3, 3],
            [c4 * c3 * L["L3"], s4 * c3 * L["L3"], L["L4"] + s3 * L["L3"]],
            atol=1e-12,
        )

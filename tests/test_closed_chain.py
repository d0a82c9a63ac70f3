"""Closed-chain dynamics of the pushing stage (kamambare_ocp.closed_chain) vs Pinocchio.

The Pinocchio model is built here from the robot description alone (DH rows, link data and
platform corners, through the builders of ``pinocchio_reference``): the same tree -- surface at
leg 1's gripper joint, leg 1's clinging joints theta4..theta1 (``JointModelRZ``), the platform,
the bodies of legs 2 and 4 at their locked angles (placed by Pinocchio's own forward kinematics of
``pinocchio_reference.air_model`` and appended to the hip body with Pinocchio's inertia algebra;
``pin.buildReducedModel`` crashes in pin 4.1), leg 3 as an air chain -- and the loop closed by a
``RigidConstraintModel(CONTACT_6D)`` between leg 3's gripper frame and its foothold frame.
Pinocchio's configuration is in tree order ``[1.4, 1.3, 1.2, 1.1, 3.1, 3.2, 3.3, 3.4]``
(``closed_chain.TREE_ORDER`` maps it to the package's ``[1.1..1.4, 3.1..3.4]``).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
from pinocchio_reference import (
    LINK_OF_BODY_CLINGING,
    _add_air_leg,
    _inertia,
    air_model,
    beta,
    inv,
    origin,
    platform_row,
    rows,
    rz,
    se3,
    tr,
)

from kamambare_ocp.closed_chain import TREE_ORDER, ClosedChain, min_norm_split
from kamambare_ocp.paper_example import pushing_geometry

TOL = 1e-8
N_STATES = 25


def _np(x) -> np.ndarray:
    return np.array(ca.DM(x), dtype=float)


def build_pinocchio(robot, footholds, locked, yaw3: float = 0.0):
    """Pinocchio model (world = {O}) of the closed chain with legs 1 and 3 clinging."""
    R = rows(robot)
    L5 = robot.L["L5"]
    model = pin.Model()
    model.name = "kamambare_pushing"
    # clinging leg 1 (as in pinocchio_reference.clinging_model), base at G_1 = A_1 + L5 n
    ends = {
        4: (origin(inv(R[4].Z)), origin(R[3].X @ R[3].Z)),
        3: (np.zeros(3), origin(R[2].X @ R[2].Z)),
        2: (np.zeros(3), origin(R[1].X @ R[1].Z)),
    }
    prev = 0
    T_base = tr(*(np.asarray(footholds[1], float) + np.array([0.0, 0.0, L5])))
    ids = {}
    for j in (4, 3, 2, 1):
        placement = R[j].X @ R[j].Z
        if prev == 0:
            placement = T_base @ placement
        jid = model.addJoint(prev, pin.JointModelRZ(), se3(placement), f"leg1_joint{j}")
        if j in LINK_OF_BODY_CLINGING:
            inertia = _inertia(robot, LINK_OF_BODY_CLINGING[j], 0.5 * (ends[j][0] + ends[j][1]))
        else:
            inertia = pin.Inertia.Zero()
        model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
        ids[(1, j)] = jid
        prev = jid
    hip = ids[(1, 1)]
    T_E_P = platform_row(robot) @ rz(-beta(robot, 1))
    model.appendBodyToJoint(hip, _inertia(robot, "L1", np.zeros(3)), se3(T_E_P))
    model.addFrame(pin.Frame("P", hip, se3(T_E_P), pin.FrameType.OP_FRAME))
    # the locked legs: their bodies at the locked angles, merged by Pinocchio's inertia algebra
    for leg in sorted(locked):
        leg_model = air_model(robot, leg)
        leg_data = leg_model.createData()
        pin.forwardKinematics(leg_model, leg_data, np.asarray(locked[leg], float))
        for j in range(1, leg_model.njoints):
            inertia_P = leg_data.oMi[j].act(leg_model.inertias[j])
            model.appendBodyToJoint(hip, inertia_P, se3(T_E_P))
    ids3 = _add_air_leg(model, robot, 3, hip, T_E_P)
    G_to_A = inv(R[4].X) @ tr(z=-L5)
    model.addFrame(pin.Frame("A3", ids3[4], se3(G_to_A), pin.FrameType.OP_FRAME))
    model.gravity = pin.Motion(np.array(robot.gravity(), float), np.zeros(3))
    reduced = model
    jA = reduced.frames[reduced.getFrameId("A3")].parentJoint
    T_target = rz(yaw3)
    T_target[:3, 3] = np.asarray(footholds[3], float)
    cm = pin.RigidConstraintModel(
        pin.ContactType.CONTACT_6D,
        reduced,
        jA,
        se3(G_to_A),
        0,
        se3(T_target),
        pin.ReferenceFrame.LOCAL_WORLD_ALIGNED,
    )
    return reduced, cm


@pytest.fixture(scope="module")
def setup(robot):
    geo = pushing_geometry(robot)
    locked = {2: np.array([2.2, 0.9, -1.2, 0.3]), 4: np.array([-1.9, 0.5, -0.4, -0.7])}
    cc = ClosedChain(robot, geo.footholds, locked)
    model, cm = build_pinocchio(robot, geo.footholds, locked)
    q0 = cc.configuration(geo.q_start)
    return cc, model, cm, geo, q0


def _states(cc: ClosedChain, q0: np.ndarray, rng: np.random.Generator, n: int):
    out = []
    while len(out) < n:
        q = cc.project(q0 + rng.normal(scale=0.15, size=8))
        N = cc.tangent_basis(q)
        qd = N @ rng.normal(scale=1.0, size=N.shape[1])
        out.append((q, qd))
    return out


def test_tree_and_mass_data(robot, setup, record_error):
    """Same total mass, kinematics (tip and platform frames), M and b as Pinocchio."""
    cc, model, _, _, q0 = setup
    data = model.createData()
    total = sum(b.mass for b in cc.chain.bodies)
    assert total == pytest.approx(pin.computeTotalMass(model), abs=1e-12)
    # platform + 2 locked legs + leg 3 + leg 1 without its (welded) gripper
    L = robot.links
    expect = L["L1"].mass + 4 * (L["L2"].mass + L["L3"].mass + L["L4"].mass + L["L5"].mass)
    assert total == pytest.approx(expect - L["L5"].mass, abs=1e-12)
    rng = np.random.default_rng(7)
    err = 0.0
    for q in q0 + rng.normal(scale=0.5, size=(20, 8)):
        qp = q[TREE_ORDER]
        pin.framesForwardKinematics(model, data, qp)
        T_P, T_A, _ = (_np(x) for x in cc.kinematics(q))
        err = max(err, np.abs(T_P - data.oMf[model.getFrameId("P")].homogeneous).max())
        err = max(err, np.abs(T_A - data.oMf[model.getFrameId("A3")].homogeneous).max())
        M = _np(cc.mass_matrix(q))
        Mp = pin.crba(model, data, qp)
        Mp = np.triu(Mp) + np.triu(Mp, 1).T
        err = max(err, np.abs(M - Mp[np.ix_(TREE_ORDER, TREE_ORDER)]).max())
        qd = rng.normal(size=8)
        b = _np(cc.bias(q, qd)).ravel()
        bp = pin.rnea(model, data, qp, qd[TREE_ORDER], np.zeros(8))[TREE_ORDER]
        err = max(err, np.abs(b - bp).max())
    record_error("closed_chain kinematics/M/b vs pin", err)
    assert err < 1e-10


def test_constraint_jacobian_vs_pinocchio_and_fd(setup, rng, record_error):
    """J_c equals Pinocchio's LOCAL_WORLD_ALIGNED frame Jacobian of A3 and the finite
    differences of the closure; Jdot qd equals the finite difference of J_c qd along qd."""
    cc, model, _, _, q0 = setup
    data = model.createData()
    fid = model.getFrameId("A3")
    err_pin = err_fd = err_jd = 0.0
    for q in q0 + rng.normal(scale=0.3, size=(10, 8)):
        qp = q[TREE_ORDER]
        pin.computeJointJacobians(model, data, qp)
        pin.framesForwardKinematics(model, data, qp)
        Jp = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        J = _np(cc.constraint_jacobian(q))
        err_pin = max(err_pin, np.abs(J - Jp[:, TREE_ORDER]).max())
        # position rows: d p_A / dq by central differences
        h = 1e-6
        for k in range(8):
            e = np.zeros(8)
            e[k] = h
            dp = (_np(cc.kinematics(q + e)[1]) - _np(cc.kinematics(q - e)[1]))[:3, 3] / (2 * h)
            err_fd = max(err_fd, np.abs(dp - J[:3, k]).max())
        qd = rng.normal(size=8)
        jd = _np(cc.jdot_qd(q, qd)).ravel()
        fd = (
            _np(cc.constraint_jacobian(q + h * qd)) @ qd
            - _np(cc.constraint_jacobian(q - h * qd)) @ qd
        ) / (2 * h)
        err_jd = max(err_jd, np.abs(jd - fd).max())
    record_error("closed_chain J_c vs pin", err_pin)
    record_error("closed_chain J_c vs fd", err_fd)
    record_error("closed_chain Jdot qd vs fd", err_jd)
    assert err_pin < 1e-12
    assert err_fd < 1e-8
    assert err_jd < 1e-7


def test_rank_and_mobility(setup, rng):
    """rank J_c = 6 on the closure manifold (mobility 2) and the platform stays parallel."""
    cc, _, _, _, q0 = setup
    for q, _ in _states(cc, q0, rng, 10):
        s = np.linalg.svd(_np(cc.constraint_jacobian(q)), compute_uv=False)
        assert s[-1] > 1e-3
        assert cc.tangent_basis(q).shape == (8, 2)
        T_P = _np(cc.kinematics(q)[0])
        assert abs(T_P[2, 2] - 1.0) < 1e-12  # z_P normal to the surface


def test_constrained_dynamics_vs_pinocchio(setup, rng, record_error):
    """At random consistent states and torques, the KKT accelerations and the constraint wrench
    equal pin.constraintDynamics (lambda_c = the wrench on leg 3's gripper at A3, world axes)."""
    cc, model, cm, _, q0 = setup
    data = model.createData()
    cd = cm.createData()
    models = pin.StdVec_RigidConstraintModel()
    models.append(cm)
    datas = pin.StdVec_RigidConstraintData()
    datas.append(cd)
    pin.initConstraintDynamics(model, data, models, datas)
    prox = pin.ProximalSettings(1e-14, 1e-12, 50)  # accuracy, mu, max_iter
    err_a = err_l = err_c = 0.0
    for q, qd in _states(cc, q0, rng, N_STATES):
        qp, vp = q[TREE_ORDER], qd[TREE_ORDER]
        pin.framesForwardKinematics(model, data, qp)
        close = data.oMf[model.getFrameId("A3")].homogeneous
        err_c = max(err_c, np.abs(close - cc.T_O_target).max())
        tau = rng.normal(scale=5.0, size=8)
        qdd, lam = (_np(x).ravel() for x in cc.forward_dynamics(q, qd, tau))
        a_pin = pin.constraintDynamics(model, data, qp, vp, tau[TREE_ORDER], models, datas, prox)
        lam_pin = np.array(data.lambda_c).ravel()
        err_a = max(err_a, np.abs(qdd - a_pin[TREE_ORDER]).max())
        err_l = max(err_l, np.abs(lam - lam_pin).max() / max(1.0, np.abs(lam).max()))
    record_error("closed_chain qdd vs pin.constraintDynamics", err_a)
    record_error("closed_chain lambda vs pin.constraintDynamics (rel)", err_l)
    assert err_c < 1e-12
    assert err_a < TOL
    assert err_l < TOL


def test_inverse_dynamics_and_reactions(robot, setup, rng, record_error):
    """Inverse dynamics returns the torques back; the two gripper wrenches and gravity balance
    the rate of change of the total momentum (Pinocchio's centroidal dynamics)."""
    cc, model, _, _, q0 = setup
    data = model.createData()
    m5 = robot.links["L5"].mass
    L5 = robot.L["L5"]
    g = np.array(robot.gravity())
    A1, A3 = cc.footholds[1], cc.footholds[3]
    err_tau = err_f = err_n = 0.0
    for q, qd in _states(cc, q0, rng, 10):
        tau = rng.normal(scale=5.0, size=8)
        qdd, lam = (_np(x).ravel() for x in cc.forward_dynamics(q, qd, tau))
        tau_back, w1, w3 = (_np(x).ravel() for x in cc.inverse_dynamics(q, qd, qdd, lam))
        err_tau = max(err_tau, np.abs(tau_back - tau).max())
        qp, vp, ap = q[TREE_ORDER], qd[TREE_ORDER], qdd[TREE_ORDER]
        pin.centerOfMass(model, data, qp, vp, ap)
        m = pin.computeTotalMass(model)
        c = data.com[0]
        dh = pin.computeCentroidalMomentumTimeVariation(model, data, qp, vp, ap)
        # external forces: the two surface wrenches, gravity on the tree and on gripper 1
        f = w1[:3] + w3[:3] + (m + m5) * g
        err_f = max(err_f, np.abs(f - dh.linear).max())
        c5 = A1 + np.array([0.0, 0.0, L5 / 2])
        n = (
            w1[3:]
            + np.cross(A1 - c, w1[:3])
            + w3[3:]
            + np.cross(A3 - c, w3[:3])
            + np.cross(c5 - c, m5 * g)
        )
        err_n = max(err_n, np.abs(n - dh.angular).max())
    record_error("closed_chain inverse dynamics round trip", err_tau)
    record_error("closed_chain momentum balance force", err_f)
    record_error("closed_chain momentum balance moment", err_n)
    assert err_tau < 1e-9
    assert err_f < 1e-8
    assert err_n < 1e-8


def test_power_balance(setup, rng, record_error):
    """d/dt (kinetic + potential) = tau . qd along the constrained dynamics (the constraint
    wrench does no work), and the kinetic energy is 1/2 qd^T M qd of Pinocchio."""
    cc, model, _, _, q0 = setup
    data = model.createData()
    q, qd, tau = ca.SX.sym("q", 8), ca.SX.sym("qd", 8), ca.SX.sym("tau", 8)
    ke, pe = cc.energy(q, qd)
    qdd, _ = cc.forward_dynamics(q, qd, tau)
    E = ke + pe
    dE = ca.jacobian(E, q) @ qd + ca.jacobian(E, qd) @ qdd
    f = ca.Function("dE", [q, qd, tau], [dE, ke])
    err = err_ke = 0.0
    for qq, vv in _states(cc, q0, rng, 10):
        t = rng.normal(scale=5.0, size=8)
        dEv, kev = (float(x) for x in f(qq, vv, t))
        err = max(err, abs(dEv - t @ vv))
        pin.computeKineticEnergy(model, data, qq[TREE_ORDER], vv[TREE_ORDER])
        err_ke = max(err_ke, abs(kev - data.kinetic_energy))
    record_error("closed_chain power balance", err)
    assert err < 1e-9
    assert err_ke < 1e-12


def test_energy_conserved_in_free_motion(setup, record_error):
    """With zero joint torques, a CVODES integration of the KKT dynamics (no stabilisation)
    conserves the energy and the closure over 0.5 s of fall."""
    cc, _, _, _, q0 = setup
    x = ca.SX.sym("x", 16)
    qdd, _ = cc.kkt(x[:8], x[8:], ca.SX.zeros(8))
    F = ca.integrator(
        "free",
        "cvodes",
        {"x": x, "ode": ca.vertcat(x[8:], qdd)},
        0.0,
        0.5,
        {"abstol": 1e-12, "reltol": 1e-12},
    )
    xf = _np(F(x0=np.r_[q0, np.zeros(8)])["xf"]).ravel()
    e0 = sum(float(v) for v in cc.energy(q0, np.zeros(8)))
    ef = sum(float(v) for v in cc.energy(xf[:8], xf[8:]))
    assert float(cc.energy(xf[:8], xf[8:])[0]) > 1e-3  # it really moved
    record_error("closed_chain free-fall energy drift", abs(ef - e0))
    assert abs(ef - e0) < 1e-7
    assert np.abs(_np(cc.closure(xf[:8]))).max() < 1e-8


def test_min_norm_split(setup, rng):
    """The minimum-norm split balances the dynamics, has the least norm of all balancing
    splits, and is independent of the null-space basis (eq. 64 with the pseudo-inverse)."""
    cc, _, _, _, q0 = setup
    driven = np.array([1, 2, 3, 5, 6, 7])  # theta1 of both legs passive
    for q, qd in _states(cc, q0, rng, 5):
        M = _np(cc.mass_matrix(q))
        b = _np(cc.bias(q, qd)).ravel()
        J = _np(cc.constraint_jacobian(q))
        N = cc.tangent_basis(q)
        qdd = N @ rng.normal(size=2) - np.linalg.pinv(J) @ _np(cc.jdot_qd(q, qd)).ravel()
        tp = np.zeros(8)
        tp[[0, 4]] = rng.normal(scale=0.1, size=2)
        ta, lam, _ = min_norm_split(M, b, J, qdd, tp, driven)
        full = tp.copy()
        full[driven] += ta
        np.testing.assert_allclose(M @ qdd + b, full + J.T @ lam, atol=1e-10)
        A = N.T[:, driven]
        ref = np.linalg.pinv(A) @ (N.T @ (M @ qdd + b - tp))
        np.testing.assert_allclose(ta, ref, atol=1e-10)
        # any other balancing split: ta + z with A z = 0 is longer
        Z = np.linalg.svd(A)[2][2:].T
        other = ta + Z @ rng.normal(size=Z.shape[1])
        assert np.linalg.norm(other) > np.linalg.norm(ta)

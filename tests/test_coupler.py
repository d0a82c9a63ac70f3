"""Minimal coordinates of the pushing-stage chain (kamambare_ocp.coupler) against the
closed-chain model: the map closes the loop, its Jacobian spans ker J_c, its accelerations
satisfy the acceleration-level closure, and the minimal-coordinate DAE reproduces the KKT
forward dynamics of :class:`ClosedChain` (itself checked against Pinocchio's constraint
dynamics in test_closed_chain.py)."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from kamambare_ocp.coupler import CouplerCoordinates, choose_crank_leg
from kamambare_ocp.spec import load_problem
from kamambare_ocp.stages.pushing import PushingStage, setup_pushing

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "pushing_stage.yaml"


@pytest.fixture(scope="module")
def setup():
    return setup_pushing(load_problem(PROBLEM))


def _samples(cp: CouplerCoordinates, xi1: np.ndarray, n: int, seed: int = 1) -> list[np.ndarray]:
    """Random coordinates around the segment from the reference to ``xi1``, inside the chart
    (margin > 0.02) and the femur range."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        xi = cp.xi_ref + rng.uniform() * (xi1 - cp.xi_ref) + rng.normal(size=2) * [0.3, 0.3]
        xi[0] = np.clip(xi[0], -0.9, 1.2)
        if float(cp.margin(xi)) > 0.02:
            out.append(xi)
    return out


@pytest.mark.parametrize("crank", [1, 3])
def test_map_closes_the_loop(setup, crank):
    """q(xi) satisfies the 6 closure equations to round-off, passes through the start and the
    target configurations, and coordinates(q(xi)) = xi."""
    cc = setup.chain
    cp = CouplerCoordinates(cc, setup.q_start, crank)
    np.testing.assert_allclose(cp(cp.xi_ref), setup.q_start, atol=1e-12)
    xi1 = cp.coordinates(setup.q_target)
    if crank == 3:  # chart 1 has the start 2.4 deg from its edge, but covers the target too
        np.testing.assert_allclose(cp(xi1), setup.q_target, atol=1e-12)
    for xi in _samples(cp, xi1, 40):
        q = cp(xi)
        assert np.abs(np.array(cc.closure(q), float)).max() < 1e-12
        np.testing.assert_allclose(cp.coordinates(q), xi, atol=1e-12)
        assert q[1] == pytest.approx(q[5]) and q[2] == pytest.approx(-q[1])


def test_velocity_map_spans_the_null_space(setup):
    """G = dq/dxi: J_c G = 0, rank 2 (= mobility), and G matches central differences."""
    cc = setup.chain
    cp = CouplerCoordinates(cc, setup.q_start, 3)
    xi1 = cp.coordinates(setup.q_target)
    h = 1e-6
    for xi in _samples(cp, xi1, 20, seed=2):
        G = np.array(cp.velocity_map(xi), float)
        J = np.array(cc.constraint_jacobian(cp(xi)), float)
        assert np.abs(J @ G).max() < 1e-12
        assert np.linalg.matrix_rank(G, tol=1e-8) == 2
        fd = np.column_stack([(cp(xi + h * e) - cp(xi - h * e)) / (2 * h) for e in np.eye(2)])
        np.testing.assert_allclose(G, fd, atol=1e-7)


def test_accelerations_satisfy_the_closure(setup):
    """qdd = G xi_acc + Gdot xi_rate: J_c qdd + Jdot qd = 0, and qdd equals the central
    difference of qd along xi(t) = xi + xi_rate t + xi_acc t^2 / 2."""
    cc = setup.chain
    cp = CouplerCoordinates(cc, setup.q_start, 3)
    xi1 = cp.coordinates(setup.q_target)
    rng = np.random.default_rng(3)
    h = 1e-5
    for xi in _samples(cp, xi1, 20, seed=4):
        xid, xidd = rng.normal(size=2) * 0.3, rng.normal(size=2)
        q, qd, qdd = (np.array(v, float).ravel() for v in cp.motion(xi, xid, xidd))
        J = np.array(cc.constraint_jacobian(q), float)
        jd = np.array(cc.jdot_qd(q, qd), float).ravel()
        assert np.abs(J @ qdd + jd).max() < 1e-11

        np.testing.assert_allclose(
            qdd, (_rate(cp, xi, xid, xidd, h) - _rate(cp, xi, xid, xidd, -h)) / (2 * h), atol=1e-6
        )


def _rate(cp, xi, xid, xidd, t: float) -> np.ndarray:
    """qd at time t along xi(t) = xi + xid t + xidd t^2 / 2."""
    x = xi + xid * t + 0.5 * xidd * t**2
    return np.array(cp.motion(x, xid + xidd * t, xidd)[1], float).ravel()


def test_crank_leg_choice(setup):
    """The paper's start has leg 3's coxa 6.4 deg from the platform diagonal: the chart on
    leg 1's crank is near its edge there, so leg 3's crank is the coordinate."""
    cc = setup.chain
    assert choose_crank_leg(cc, [setup.q_start, setup.q_target]) == 3
    m1 = CouplerCoordinates(cc, setup.q_start, 1)
    m3 = CouplerCoordinates(cc, setup.q_start, 3)
    assert float(m1.margin(m1.xi_ref)) < 0.01 < float(m3.margin(m3.xi_ref))


def test_minimal_dae_matches_kkt_forward_dynamics(setup):
    """At random states and motor currents, the 8 algebraic equations of the minimal DAE,
    solved for (xi_acc, lambda), give the joint accelerations and the constraint wrench of
    the KKT forward dynamics of the full closed chain with the same joint torques (the
    smoothed friction law: the exact one leaves the friction signs to the modes)."""
    problem = load_problem(PROBLEM).with_overrides(
        horizon={"nodes": 3}, transcription={"mesh": None}, strategy={"friction": "smooth"}
    )
    ocp = PushingStage(problem)
    assert ocp.coordinates == "minimal"
    cp = ocp.coupler
    d = ocp.dae
    nd = len(ocp.setup.driven)
    from kamambare_ocp.closed_chain import ClosedChain

    st = ocp.setup
    cc_arm = ClosedChain(
        st.robot, st.footholds, st.locked, st.foothold_yaw, armature=st.drive.reflected_inertia()
    )
    rng = np.random.default_rng(5)
    xi1 = cp.coordinates(setup.q_target)
    z_sym = ca.SX.sym("z", d.nz)
    for xi in _samples(cp, xi1, 8, seed=6):
        xid = rng.normal(size=2) * 0.05
        i = rng.normal(size=nd) * 0.5
        x = np.r_[xi, xid, i]
        # joint torques from the drive model at this state need qdd (rotor inertia is in
        # the armature of cc_arm): evaluate them with qdd = 0 and the armature separately
        q, qd, _ = (np.array(v, float).ravel() for v in cp.motion(xi, xid, np.zeros(2)))
        tau = np.array(
            ca.evalf(ocp.joint_torques(ca.DM(i), ca.DM(qd), ca.DM.zeros(8))), float
        ).ravel()
        qdd_ref, lam_ref = (np.array(v, float).ravel() for v in cc_arm.forward_dynamics(q, qd, tau))
        # solve the DAE's algebraic equations by Newton for z
        res = ca.Function("r", [z_sym], [d.alg(x, z_sym, np.zeros(nd), 0.0, *d.args())])
        jac = ca.Function(
            "j", [z_sym], [ca.jacobian(d.alg(x, z_sym, np.zeros(nd), 0.0, *d.args()), z_sym)]
        )
        z = np.zeros(d.nz)
        for _ in range(20):
            r = np.array(res(z), float).ravel()
            z -= np.linalg.lstsq(np.array(jac(z), float), r, rcond=None)[0]
        assert np.abs(np.array(res(z), float)).max() < 1e-9
        sp = ocp.split(_Sol(x[:, None], z[:, None], np.zeros((nd, 1))))
        np.testing.assert_allclose(sp["qdd"][:, 0], qdd_ref, atol=1e-8)
        np.testing.assert_allclose(
            sp["lambda"][:, 0], lam_ref, atol=1e-8 * max(1, abs(lam_ref).max())
        )


class _Sol:
    """The arrays of a one-point solution (what PushingStage.split reads)."""

    def __init__(self, x: np.ndarray, z: np.ndarray, u: np.ndarray) -> None:
        self.x, self.z, self.u = x, z, u

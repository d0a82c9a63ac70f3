"""Dynamics of :mod:`kamambare_ocp.dynamics` vs Pinocchio's RNEA, CRBA and ABA.

The Pinocchio models (``pinocchio_reference``) are built from the robot description alone.  The
air-chain joints turn about ``-z`` (RevoluteUnaligned axis (0, 0, -1)), so Pinocchio's ``q, v, a,
tau`` are the paper's theta, thetad, thetadd and joint torques without any sign change.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
from pinocchio_reference import LEGS, TOL, air_model, air_model_free_flyer, clinging_model, frame_T

from kamambare_ocp.dynamics import LegDynamics, SerialChain, clinging_chain, rnea

N_SAMPLES = 200


def _np(x) -> np.ndarray:
    return np.array(ca.DM(x), dtype=float).ravel()


def _sample(rng: np.random.Generator):
    """Random q (anywhere), qd, qdd and a gravity vector of 9.81 m/s^2 in a random direction."""
    q = rng.uniform(-np.pi, np.pi, 4)
    qd = rng.normal(scale=2.0, size=4)
    qdd = rng.normal(scale=5.0, size=4)
    g = rng.normal(size=3)
    g *= 9.81 / np.linalg.norm(g)
    return q, qd, qdd, g


def _set_gravity(model: pin.Model, g: np.ndarray) -> None:
    model.gravity = pin.Motion(np.asarray(g, float), np.zeros(3))


def _scale(x: np.ndarray) -> float:
    return max(1.0, float(np.abs(x).max()))


def _rnea_function(chain: SerialChain, name: str) -> ca.Function:
    """``(q, qd, qdd, g, w) -> (tau, base force, base moment)``: :func:`rnea` on ``chain`` at
    rest (base fixed) with gravity ``g`` and the wrench ``w = [f; n]`` at the chain's tip."""
    s = {k: ca.SX.sym(k, 4) for k in ("q", "qd", "qdd")}
    g_s, w_s = ca.SX.sym("g", 3), ca.SX.sym("w", 6)
    z = ca.SX.zeros(3)
    out = rnea(chain, s["q"], s["qd"], s["qdd"], z, z, z, z, g_s, tip_wrench=w_s)
    return ca.Function(name, [s["q"], s["qd"], s["qdd"], g_s, w_s], list(out))


def _pin_rnea_with_wrench(
    model: pin.Model,
    data: pin.Data,
    frame: pin.Frame,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    w: np.ndarray,
) -> tuple[np.ndarray, pin.Force]:
    """pin.rnea with the wrench ``w = [f; n]`` (6,) exerted at ``frame`` (in its axes), and the
    wrench joint 1 transmits to its body, in the frame of joint 1's parent."""
    fext = pin.StdVec_Force()
    for _j in range(model.njoints):
        fext.append(pin.Force.Zero())
    fext[frame.parentJoint] = frame.placement.act(pin.Force(w[:3], w[3:]))
    ref = pin.rnea(model, data, q, qd, qdd, fext)
    return ref, data.liMi[1].act(data.f[1])


def _base_error(f_o: np.ndarray, n_o: np.ndarray, base: pin.Force) -> float:
    """Relative error of our base force and moment against the wrench Pinocchio transmits."""
    return max(
        np.abs(f_o - base.linear).max() / _scale(base.linear),
        np.abs(n_o - base.angular).max() / _scale(base.angular),
    )


@pytest.fixture(scope="module")
def leg_dynamics(robot):
    return {leg: LegDynamics(robot, leg) for leg in LEGS}


@pytest.fixture
def air(robot, leg_dynamics, leg) -> tuple[LegDynamics, pin.Model, pin.Data]:
    """The parametrised ``leg`` on a fixed platform: our LegDynamics, and Pinocchio's air model
    with its data."""
    model = air_model(robot, leg)
    return leg_dynamics[leg], model, model.createData()


# ------------------------------------------------------------------------------ reference checks
@pytest.mark.parametrize("leg", LEGS)
def test_reference_mass_data(robot, rng, leg):
    """Self-check of the reference: each body's centre of mass is the middle of its segment (tip
    A - G, G - knee, knee - joint 2, joint 2 - hip) and the masses are those of Table 2."""
    model = air_model(robot, leg)
    data = model.createData()
    segs = {1: ("D", "E"), 2: ("C", "D"), 3: ("G", "B"), 4: ("A", "G")}
    keys = {1: "L2", 2: "L3", 3: "L4", 4: "L5"}
    for q in rng.uniform(-np.pi, np.pi, (20, 4)):
        pin.framesForwardKinematics(model, data, q)
        for j in (1, 2, 3, 4):
            a, b = (frame_T(model, data, n)[:3, 3] for n in segs[j])
            com = data.oMi[j].act(model.inertias[j].lever)
            np.testing.assert_allclose(com, 0.5 * (a + b), atol=1e-12)
            assert np.linalg.norm(a - b) == pytest.approx(robot.links[keys[j]].length)
            assert model.inertias[j].mass == robot.links[keys[j]].mass
            np.testing.assert_allclose(
                model.inertias[j].inertia, robot.links[keys[j]].inertia * np.eye(3), atol=1e-15
            )


# ------------------------------------------------------------------------------ fixed platform
@pytest.mark.parametrize("leg", LEGS)
def test_inverse_dynamics_matches_pin_rnea(rng, record_error, air):
    """inverse_dynamics (fixed platform, gravity in {P}) and bias vs pin.rnea."""
    dyn, model, data = air
    err = err_b = 0.0
    for _ in range(N_SAMPLES):
        q, qd, qdd, g = _sample(rng)
        _set_gravity(model, g)
        ref = pin.rnea(model, data, q, qd, qdd)
        err = max(err, np.abs(_np(dyn.inverse_dynamics(q, qd, qdd, g)) - ref).max() / _scale(ref))
        nle = pin.rnea(model, data, q, qd, np.zeros(4))
        err_b = max(err_b, np.abs(_np(dyn.bias(q, qd, g)) - nle).max() / _scale(nle))
    assert record_error("dynamics: inverse_dynamics vs rnea (rel)", err) < TOL
    assert record_error("dynamics: bias vs rnea(qdd=0) (rel)", err_b) < TOL


@pytest.mark.parametrize("leg", LEGS)
def test_mass_matrix_matches_pin_crba(rng, record_error, air):
    """mass_matrix vs pin.crba (upper triangle symmetrised); M is symmetric positive definite."""
    dyn, model, data = air
    err = 0.0
    for q in rng.uniform(-np.pi, np.pi, (N_SAMPLES, 4)):
        Mp = pin.crba(model, data, q)
        Mp = np.triu(Mp) + np.triu(Mp, 1).T
        M = np.array(dyn.mass_matrix(q), dtype=float)
        err = max(err, np.abs(M - Mp).max() / _scale(Mp))
        np.testing.assert_allclose(M, M.T, atol=1e-14)
        assert np.linalg.eigvalsh(M).min() > 0
    assert record_error("dynamics: mass_matrix vs crba (rel)", err) < TOL


@pytest.mark.parametrize("leg", LEGS)
def test_forward_dynamics_matches_pin_aba(rng, record_error, air):
    """forward_dynamics vs pin.aba at random torques (and rnea o aba = identity)."""
    dyn, model, data = air
    err = 0.0
    for _ in range(N_SAMPLES):
        q, qd, _, g = _sample(rng)
        tau = rng.normal(scale=3.0, size=4)
        _set_gravity(model, g)
        ref = pin.aba(model, data, q, qd, tau)
        ours = _np(dyn.forward_dynamics(q, qd, tau, g))
        err = max(err, np.abs(ours - ref).max() / _scale(ref))
        np.testing.assert_allclose(
            _np(dyn.inverse_dynamics(q, qd, ours, g)), tau, atol=1e-9 * _scale(tau)
        )
    assert record_error("dynamics: forward_dynamics vs aba (rel)", err) < TOL


@pytest.mark.parametrize("leg", LEGS)
def test_tip_wrench_and_base_reaction_fixed_platform(rng, record_error, air):
    """rnea on the air chain with an external wrench at the tip A vs pin.rnea with fext, and the
    reported base force/moment vs the wrench Pinocchio transmits through joint 1 (data.f[1])."""
    dyn, model, data = air
    f = _rnea_function(dyn.chain, "rnea_tip")
    frame_A = model.frames[model.getFrameId("A")]
    err_t = err_b = 0.0
    for _ in range(N_SAMPLES):
        q, qd, qdd, g = _sample(rng)
        w = rng.normal(scale=5.0, size=6)
        _set_gravity(model, g)
        ref, base = _pin_rnea_with_wrench(model, data, frame_A, q, qd, qdd, w)
        t_o, f_o, n_o = (_np(x) for x in f(q, qd, qdd, g, w))
        err_t = max(err_t, np.abs(t_o - ref).max() / _scale(ref))
        err_b = max(err_b, _base_error(f_o, n_o, base))
    assert record_error("dynamics: air rnea with tip wrench (rel)", err_t) < TOL
    assert record_error("dynamics: air base reaction, fixed platform (rel)", err_b) < TOL


# ------------------------------------------------------------------------------ moving platform
@pytest.mark.parametrize("platform_mass", [False, True], ids=["massless_root", "massive_root"])
@pytest.mark.parametrize("leg", LEGS)
def test_moving_base_matches_free_flyer_rnea(
    robot, rng, record_error, leg_dynamics, leg, platform_mass
):
    """inverse_dynamics_moving_base vs pin.rnea on the free-flyer model.

    Our base motion is classical (omega, v of the origin, omegadot, classical acceleration a of
    the origin, all in {P}); Pinocchio's free-flyer v = [v; w] local and spatial a with
    a_lin = a - w x v.  Pinocchio's first 6 torques are the wrench [f; n] across the root joint:
    with a massless root they are our base force/moment; with the Table 2 platform at P they are
    ours plus the platform's own Newton-Euler wrench m (a - g_P), I omegadot + w x I w.
    """
    dyn = leg_dynamics[leg]
    model = air_model_free_flyer(robot, leg, platform_mass=platform_mass)
    data = model.createData()
    m_p = robot.links["L1"].mass
    I_p = robot.links["L1"].inertia * np.eye(3)
    err_t = err_f = err_n = 0.0
    for _ in range(N_SAMPLES):
        q, qd, qdd, g_w = _sample(rng)
        quat = pin.Quaternion(rng.normal(size=4)).normalized()
        R = quat.matrix()
        pos = rng.normal(size=3)
        w, v, wd, a = (rng.normal(scale=s, size=3) for s in (1.0, 1.0, 3.0, 3.0))
        g_P = R.T @ g_w
        _set_gravity(model, g_w)
        q_pin = np.r_[pos, quat.coeffs(), q]
        v_pin = np.r_[v, w, qd]
        a_pin = np.r_[a - np.cross(w, v), wd, qdd]
        ref = pin.rnea(model, data, q_pin, v_pin, a_pin)
        tau, fb, nb = (
            _np(x) for x in dyn.inverse_dynamics_moving_base(q, qd, qdd, w, v, wd, a, g_P)
        )
        if platform_mass:
            fb = fb + m_p * (a - g_P)
            nb = nb + I_p @ wd + np.cross(w, I_p @ w)
        err_t = max(err_t, np.abs(tau - ref[6:]).max() / _scale(ref[6:]))
        err_f = max(err_f, np.abs(fb - ref[:3]).max() / _scale(ref[:3]))
        err_n = max(err_n, np.abs(nb - ref[3:6]).max() / _scale(ref[3:6]))
    tag = "massive" if platform_mass else "massless"
    assert record_error(f"dynamics: moving-base tau vs free-flyer ({tag}, rel)", err_t) < TOL
    assert record_error(f"dynamics: base force vs free-flyer ({tag}, rel)", err_f) < TOL
    assert record_error(f"dynamics: base moment vs free-flyer ({tag}, rel)", err_n) < TOL


@pytest.mark.parametrize("leg", LEGS)
def test_moving_base_at_rest_reduces_to_fixed(robot, rng, leg_dynamics, leg):
    """Base at rest: the moving-base RNEA equals inverse_dynamics; a base acceleration a is the
    same as gravity g - a (equivalence principle)."""
    dyn = leg_dynamics[leg]
    z = np.zeros(3)
    for _ in range(20):
        q, qd, qdd, g = _sample(rng)
        a = rng.normal(size=3)
        t0 = _np(dyn.inverse_dynamics(q, qd, qdd, g))
        t1 = _np(dyn.inverse_dynamics_moving_base(q, qd, qdd, z, z, z, z, g)[0])
        t2 = _np(dyn.inverse_dynamics_moving_base(q, qd, qdd, z, z, z, a, g + a)[0])
        np.testing.assert_allclose(t1, t0, atol=1e-12)
        np.testing.assert_allclose(t2, t0, atol=1e-12)


# ------------------------------------------------------------------------------ clinging chain
@pytest.mark.parametrize("leg", LEGS)
def test_clinging_chain_matches_pin_rnea(robot, rng, record_error, leg):
    """clinging_chain through rnea (gripper fixed on the surface, gravity in G, a wrench on the
    hip body at P exerted by the platform) vs pin.rnea on the clinging model, q = [t4, t3, t2, t1];
    the base force/moment vs the wrench Pinocchio transmits through joint 4."""
    f = _rnea_function(clinging_chain(robot, leg), "rnea_cling")
    model = clinging_model(robot, leg)
    data = model.createData()
    frame_P = model.frames[model.getFrameId("P")]
    err_t = err_b = err_m = 0.0
    for k in range(N_SAMPLES):
        q, qd, qdd, g = _sample(rng)
        w = rng.normal(scale=5.0, size=6) if k % 2 else np.zeros(6)
        _set_gravity(model, g)
        ref, base = _pin_rnea_with_wrench(model, data, frame_P, q, qd, qdd, w)
        t_o, f_o, n_o = (_np(x) for x in f(q, qd, qdd, g, w))
        err_t = max(err_t, np.abs(t_o - ref).max() / _scale(ref))
        err_b = max(err_b, _base_error(f_o, n_o, base))
        if k < 50:
            Mp = pin.crba(model, data, q)
            Mp = np.triu(Mp) + np.triu(Mp, 1).T
            M = np.column_stack(
                [_np(f(q, np.zeros(4), e, np.zeros(3), np.zeros(6))[0]) for e in np.eye(4)]
            )
            err_m = max(err_m, np.abs(M - Mp).max() / _scale(Mp))
    assert record_error("dynamics: clinging rnea vs pin.rnea (rel)", err_t) < TOL
    assert record_error("dynamics: clinging base reaction (rel)", err_b) < TOL
    assert record_error("dynamics: clinging mass matrix vs crba (rel)", err_m) < TOL

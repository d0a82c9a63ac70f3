"""Energy balance of one leg in the air driven by its four DC motors (full electrical model).

States ``x = [q, qd, i]`` (4 joints each), voltage input ``V(t)`` (smooth, |V| <= 12 V):

* ``di/dt = JointDrive.current_rate(V, i, qd)``;
* ``(M(q) + n^2 J_m I) qdd = n k_t i - tau_gear(i, qd) - tau_friction(qd) - b(q, qd, g_P)``, i.e.
  ``JointDrive.link_torque(i, qd, qdd) = M qdd + b`` solved for ``qdd`` (link_torque contains
  ``-n^2 J_m qdd``).

Quadratures integrate every power term of :meth:`JointDrive.powers` (summed over the joints);
CVODES (BDF, the smoothed sign makes the system stiff) with tolerances 1e-12.  The balance

    ``int V i = int copper + int gear_loss + int friction + D(L i^2 / 2) + D(n^2 J_m qd^2 / 2)
    + D(kinetic + potential of LegDynamics.energy)``

must hold to 1e-6 relative, and so must its two halves (``int link = D(kinetic + potential)``,
``int rotor_kinetic = D(n^2 J_m qd^2 / 2)``).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from kamambare_ocp.dynamics import LegDynamics
from kamambare_ocp.motor import JointDrive

V_MAX = 12.0
HORIZON = 0.12  # s
N_GRID = 24
REL_TOL = 1e-6
TERMS = ("electrical", "copper", "gear_loss", "friction", "rotor_kinetic", "link")


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def platform_on_wall(yaw: float = 0.3) -> np.ndarray:
    """^O T_P: platform parallel to the wall (z_P = z_O), at the paper's start point, turned."""
    T = np.eye(4)
    T[:3, :3] = _rz(yaw)
    T[:3, 3] = (0.392, 0.0, 0.231)  # ^O P(0) of section 5
    return T


def voltage(t: ca.SX) -> ca.SX:
    """Smooth voltages, |V_j| <= 12 V: a ramped-in sum of two sines per joint, with sign changes
    (so joint rates cross zero and the smoothed friction and gear loss switch)."""
    ramp = 1 - ca.exp(-((t / 0.005) ** 2))
    f1 = np.array([9.0, 13.0, 7.0, 17.0])
    f2 = np.array([23.0, 5.0, 29.0, 11.0])
    ph = np.array([0.0, 1.0, 2.0, 3.0])
    out = []
    for j in range(4):
        s = 0.7 * ca.sin(2 * math.pi * f1[j] * t + ph[j]) + 0.3 * ca.sin(2 * math.pi * f2[j] * t)
        out.append(V_MAX * 0.95 * ramp * s)
    return ca.vertcat(*out)


def simulate(robot, leg: int, q0: np.ndarray, qd0: np.ndarray, i0: np.ndarray):
    """Integrate the leg; returns the grid, states (12 x N) and accumulated quadratures (6 x N)."""
    dyn = LegDynamics(robot, leg)
    drive = JointDrive.from_robot(robot)
    T_O_P = platform_on_wall()
    g_O = np.array(robot.gravity())
    g_P = T_O_P[:3, :3].T @ g_O

    t = ca.SX.sym("t")
    q, qd, i = ca.SX.sym("q", 4), ca.SX.sym("qd", 4), ca.SX.sym("i", 4)
    V = voltage(t)
    M = dyn.mass_matrix(q)
    b = dyn.bias(q, qd, g_P)
    qdd_free = ca.SX.sym("qdd", 4)
    # link_torque(i, qd, qdd) = M qdd + b is linear in qdd: solve it exactly
    resid = drive.link_torque(i, qd, qdd_free) - (M @ qdd_free + b)
    A = ca.jacobian(resid, qdd_free)
    rhs0 = ca.substitute(resid, qdd_free, ca.SX.zeros(4))
    qdd = ca.solve(A, -rhs0)
    # ... which is (M + n^2 J_m I) qdd = n k_t i - gear loss - friction - b:
    rhs = drive.gear_torque(i) - drive.gear_loss_torque(i, qd) - drive.friction_torque(qd) - b
    check = ca.Function(
        "check",
        [q, qd, i],
        [A + M + drive.reflected_inertia() * ca.SX.eye(4), qdd - ca.solve(A, -rhs)],
    )
    pw = drive.powers(V, i, qd, qdd)
    quad = ca.vertcat(*[ca.sum1(pw[k]) for k in TERMS])
    x = ca.vertcat(q, qd, i)
    ode = ca.vertcat(qd, qdd, drive.current_rate(V, i, qd))
    grid = np.linspace(0.0, HORIZON, N_GRID + 1)
    F = ca.integrator(
        "F",
        "cvodes",
        {"x": x, "t": t, "ode": ode, "quad": quad},
        0.0,
        grid[1:],
        {
            "abstol": 1e-12,
            "reltol": 1e-12,
            "quad_err_con": True,
            "max_num_steps": 200000,
        },
    )
    sol = F(x0=np.r_[q0, qd0, i0])
    X = np.hstack([np.r_[q0, qd0, i0][:, None], np.array(sol["xf"])])
    Q = np.hstack([np.zeros((len(TERMS), 1)), np.array(sol["qf"])])
    Vf = ca.Function("V", [t], [V])
    energy = dyn.energy(T_O_P, g_O)
    return grid, X, Q, Vf, energy, drive, check


@pytest.fixture(scope="module", params=[1, 3], ids=["leg1", "leg3"])
def run(request, robot):
    q0 = np.array([0.2, 0.6, -1.2, 0.3])
    qd0 = np.array([0.0, 0.3, -0.2, 0.0])
    i0 = np.zeros(4)
    return simulate(robot, request.param, q0, qd0, i0)


def test_model_assumptions(robot, run):
    """k_e = k_t (SI), the ODE's qdd solves link_torque = M qdd + b, |V| <= 12 V on the horizon."""
    assert robot.motor.emf_constant == robot.motor.torque_constant
    grid, X, _, Vf, _, _, check = run
    for k in range(0, X.shape[1], 4):
        A_plus, dq = check(X[:4, k], X[4:8, k], X[8:, k])
        assert np.abs(np.array(A_plus)).max() < 1e-12  # d link_torque / d qdd = -(n^2 J_m) I
        assert np.abs(np.array(dq)).max() < 1e-9
    tt = np.linspace(0.0, HORIZON, 2001)
    v = np.hstack([np.array(Vf(tk)) for tk in tt])
    assert np.abs(v).max() <= V_MAX
    assert (np.diff(np.sign(v), axis=1) != 0).any(axis=1).all()  # every voltage changes sign


def test_the_simulation_is_not_trivial(run):
    """The joints move both ways and carry current (the balance below is not 0 = 0)."""
    _, X, Q, *_ = run
    qd = X[4:8]
    assert (qd.max(axis=1) > 0.05).all() and (qd.min(axis=1) < -0.05).all()
    assert np.abs(X[8:]).max() > 0.5
    assert Q[TERMS.index("copper"), -1] > 0.1


def _balance(run):
    grid, X, Q, Vf, energy, drive, _ = run
    m = drive.motor
    q, qd, i = X[:4], X[4:8], X[8:]
    ke, pe = (
        np.array([float(energy(q[:, k], qd[:, k])[n]) for k in range(len(grid))]) for n in (0, 1)
    )
    mech = ke + pe
    magnetic = 0.5 * m.inductance * (i**2).sum(axis=0)
    rotor = 0.5 * drive.reflected_inertia() * (qd**2).sum(axis=0)
    I = dict(zip(TERMS, Q, strict=True))
    return I, mech - mech[0], magnetic - magnetic[0], rotor - rotor[0]


def test_energy_balance(run, record_error):
    """int V i = int (copper + gear + friction) + D magnetic + D rotor + D (kinetic + potential)."""
    I, d_mech, d_mag, d_rot = _balance(run)
    rhs = I["copper"] + I["gear_loss"] + I["friction"] + d_mag + d_rot + d_mech
    scale = np.abs(I["electrical"]).max() + I["copper"][-1]
    err = np.abs(I["electrical"] - rhs).max() / scale
    record_error("energy: electrical = losses + stored (rel)", err)
    assert err < REL_TOL


def test_link_and_rotor_power_integrate_to_stored_energy(run, record_error):
    """int tau qd = D(kinetic + potential) of the links; int n^2 J_m qdd qd = D rotor energy."""
    I, d_mech, _, d_rot = _balance(run)
    e_link = np.abs(I["link"] - d_mech).max() / max(np.abs(d_mech).max(), 1e-3)
    e_rot = np.abs(I["rotor_kinetic"] - d_rot).max() / max(np.abs(d_rot).max(), 1e-3)
    record_error("energy: int link power = D(KE+PE) (rel)", e_link)
    record_error("energy: int rotor power = D rotor KE (rel)", e_rot)
    assert e_link < REL_TOL
    assert e_rot < REL_TOL


def test_losses_dissipate(run):
    """Copper, gear and friction losses never produce energy (their integrals never decrease)."""
    I, *_ = _balance(run)
    for k in ("copper", "gear_loss", "friction"):
        assert (np.diff(I[k]) >= -1e-12).all(), k

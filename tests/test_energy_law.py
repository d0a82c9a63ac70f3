"""The losses are booked under the law a stage's NLP solved (``energy_terms`` with the
solution's friction signs and ``|i|``), against the closed forms of
:func:`kamambare_ocp.verification.loss_powers` and against the smoothed booking."""

from __future__ import annotations

import numpy as np
import pytest

from kamambare_ocp.motor import JointDrive
from kamambare_ocp.robot import load_robot
from kamambare_ocp.stages.common import energy_law, energy_terms
from kamambare_ocp.verification import loss_powers

ROBOT = load_robot()
DRIVE = JointDrive.from_robot(ROBOT)
W = DRIVE.friction.sign_width


def _motion() -> tuple[np.ndarray, ...]:
    """Two joints on 5 points: standing (qd = 0, any sign in [-1, 1]), creeping below the
    smoothing width, moving fast; currents of both signs, some below 1 mA."""
    qd = np.array([[0.0, 0.3 * W, -0.2 * W, 2.0, -1.5], [0.0, 0.0, 5 * W, -0.8 * W, 0.4]])
    sign = np.where(qd > 0, 1.0, np.where(qd < 0, -1.0, np.array([[0.4], [-0.9]])))
    i = np.array([[0.5, -2e-4, 1.2, -0.7, 3e-4], [-1.1, 0.2, -5e-4, 0.9, 2.0]])
    m = ROBOT.motor
    V = m.resistance * i + m.emf_constant * m.gear_ratio * qd  # steady current: di/dt = 0
    qdd = np.full_like(qd, 0.2)
    return V, i, qd, qdd, sign


@pytest.mark.parametrize("exact_abs", [False, True])
def test_booking_with_the_nlps_signs_is_the_closed_form(exact_abs: bool) -> None:
    V, i, qd, qdd, sign = _motion()
    w = np.array([0.1, 0.2, 0.3, 0.2, 0.1])
    ia = np.abs(i) if exact_abs else None
    e = energy_terms(DRIVE, w, V, i, qd, qdd, sign, ia)
    law = energy_law(DRIVE, True, exact_abs)
    for term, p in loss_powers(ROBOT, law, i, qd).items():
        assert e[term] == pytest.approx(float(p.sum(axis=0) @ w), rel=1e-13), term
    # the motor's balance holds under the same law (V i = R i^2 + n k i qd pointwise here)
    rhs = sum(e[k] for k in ("copper", "gear_loss", "friction", "rotor_kinetic", "link"))
    assert e["electrical"] == pytest.approx(rhs, rel=1e-13)
    # creeping joints lose the full Coulomb torque, which the smoothed booking underrates
    smooth = energy_terms(DRIVE, w, V, i, qd, qdd)
    assert e["friction"] > smooth["friction"] and e["gear_loss"] > smooth["gear_loss"]


def test_a_standing_joint_loses_nothing_whatever_its_sign() -> None:
    V, i, qd, qdd, sign = _motion()
    w = np.array([1.0, 0, 0, 0, 0])  # the first point only: both joints stand
    e = energy_terms(DRIVE, w, V, i, qd, qdd, sign, np.abs(i))
    assert e["gear_loss"] == 0.0 and e["friction"] == 0.0 and e["link"] == 0.0


def test_the_smoothed_law_given_explicitly_is_the_default_booking() -> None:
    V, i, qd, qdd, _ = _motion()
    w = np.array([0.1, 0.2, 0.3, 0.2, 0.1])
    eps = energy_law(DRIVE, False, False)["current_abs_eps_A"]
    given = energy_terms(DRIVE, w, V, i, qd, qdd, np.tanh(qd / W), np.sqrt(i**2 + eps**2) - eps)
    default = energy_terms(DRIVE, w, V, i, qd, qdd)
    for k, v in default.items():
        assert given[k] == pytest.approx(v, rel=1e-12, abs=1e-15), k

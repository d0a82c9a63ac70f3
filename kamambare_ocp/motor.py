"""DC motor, gearbox and joint friction at every joint; energy bookkeeping.

Per joint (joint angle ``q``, rate ``qd``, acceleration ``qdd``, armature current ``i``, voltage
``V``), with ``n`` the gear ratio, ``eta`` the gear efficiency and SI constants ``k_t = k_e``:

* armature (electrical equation):  ``V = R i + L di/dt + k_e n qd``;
* quasi-static armature (``L`` neglected, ``L/R`` ~ 0.1 ms):  ``i = (V - k_e n qd) / R``;
* torque on the link:  ``tau = n k_t i - tau_gear - tau_friction - n^2 J_m qdd``.

**Gear efficiency when the motor is driven backwards.**  A constant factor ``tau = eta n k_t i``
is right while the motor drives the load, but when the load drives the motor (current and rate of
opposite signs: lowering the leg, braking) it would make the gearbox *create* energy.  The loss is
modelled instead as a load-dependent Coulomb meshing friction

    ``tau_gear = (1 - eta) n k_t |i| sgn(qd)``,

which equals the catalogue efficiency exactly when motoring (``tau = eta n k_t i``), always
dissipates (``tau_gear qd >= 0``), keeps the energy balance exact, and is smooth once ``|.|`` and
``sgn`` are smoothed.  When back-driven it gives an output torque ``(2 - eta) n k_t i`` against
the ``n k_t i / eta`` of the reverse-efficiency rule (1.25 vs 1.33 for eta = 0.75).

Joint friction (eq. 60): ``tau_friction = c sgn(qd) + b qd`` with ``sgn(x) ~ tanh(x / w)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .robot import Friction, Motor, Robot

#: Smoothing of |i| in the gear loss, A.  sqrt(i^2 + eps^2) - eps (0 at i = 0, >= 0).
CURRENT_ABS_EPS = 1e-3


def smooth_sign(x: ca.SX, width: float) -> ca.SX:
    """``tanh(x / width)``: the sign function of eq. 60 smoothed over ``width``."""
    return ca.tanh(x / width)


def smooth_abs(x: ca.SX, eps: float = CURRENT_ABS_EPS) -> ca.SX:
    """``sqrt(x^2 + eps^2) - eps``: |x| smoothed near 0, exact to ``eps`` elsewhere, >= 0."""
    return ca.sqrt(x**2 + eps**2) - eps


def _is_one(friction_scale: ca.SX | float) -> bool:
    """Whether a friction scale is the number 1 (the model itself, not a parameter)."""
    return not isinstance(friction_scale, ca.SX) and friction_scale == 1.0


@dataclass(frozen=True)
class JointDrive:
    """Motor + gearbox + friction of one joint.

    Parameters
    ----------
    motor, friction
        Constants from the robot description.
    """

    motor: Motor
    friction: Friction

    @classmethod
    def from_robot(cls, robot: Robot) -> JointDrive:
        """The drive shared by every joint of the robot."""
        return cls(robot.motor, robot.friction)

    # --- torques (N m) ---------------------------------------------------------------------
    def gear_torque(self, i: ca.SX) -> ca.SX:
        """Ideal gearbox output torque ``n k_t i``."""
        return self.motor.gear_ratio * self.motor.torque_constant * i

    def gear_loss_torque(
        self,
        i: ca.SX,
        qd: ca.SX,
        sign: ca.SX | None = None,
        current_abs: ca.SX | None = None,
        friction_scale: ca.SX | float = 1.0,
    ) -> ca.SX:
        """Meshing loss ``s (1 - eta) n k_t |i| sgn(qd)`` (dissipative in both directions), N m.

        ``sign``: the friction sign (``None``: ``tanh(qd / w)``); ``current_abs``: ``|i|``
        (``None``: :func:`smooth_abs`); ``friction_scale`` ``s`` as in :meth:`link_torque`.
        """
        m = self.motor
        # the plain law keeps its own order of operations: the smoothed stages' generated code,
        # and so their compiled libraries' digests and their results' last bits, stay the same
        if sign is None and current_abs is None and _is_one(friction_scale):
            return (
                (1 - m.gear_efficiency)
                * m.gear_ratio
                * m.torque_constant
                * smooth_abs(i)
                * smooth_sign(qd, self.friction.sign_width)
            )
        sg = smooth_sign(qd, self.friction.sign_width) if sign is None else sign
        ia = smooth_abs(i) if current_abs is None else current_abs
        nk = m.gear_ratio * m.torque_constant
        return friction_scale * (1 - m.gear_efficiency) * nk * ia * sg

    def friction_torque(
        self, qd: ca.SX, sign: ca.SX | None = None, friction_scale: ca.SX | float = 1.0
    ) -> ca.SX:
        """Eq. 60, ``s c sgn(qd) + b qd``, N m (``sign``, ``friction_scale`` ``s`` as in
        :meth:`gear_loss_torque`)."""
        f = self.friction
        if sign is None and _is_one(friction_scale):  # the plain law's own order (see above)
            return f.coulomb * smooth_sign(qd, f.sign_width) + f.viscous * qd
        sg = smooth_sign(qd, f.sign_width) if sign is None else sign
        return friction_scale * f.coulomb * sg + f.viscous * qd

    def reflected_inertia(self) -> float:
        """``n^2 J_m`` seen at the joint, kg m^2."""
        return self.motor.gear_ratio**2 * self.motor.rotor_inertia

    def drive_torque(self, i: ca.SX, qd: ca.SX) -> ca.SX:
        """Torque delivered to the link without the rotor's inertia (which a simulation puts
        into the mass matrix as armature): ``n k_t i - tau_gear - tau_friction``, smoothed sign,
        N m."""
        return self.gear_torque(i) - self.gear_loss_torque(i, qd) - self.friction_torque(qd)

    def link_torque(
        self,
        i: ca.SX,
        qd: ca.SX,
        qdd: ca.SX,
        sign: ca.SX | None = None,
        friction_scale: ca.SX | float = 1.0,
        current_abs: ca.SX | None = None,
    ) -> ca.SX:
        """Torque delivered to the link: ``n k_t i - tau_gear - tau_friction - n^2 J_m qdd``.

        ``sign``: the friction sign; ``None`` is the smoothed ``tanh(qd / w)`` of eq. 60, a
        variable ``sigma`` in [-1, 1] the set-valued Coulomb law (friction modes).
        ``friction_scale`` multiplies the Coulomb friction and the gear-mesh loss (a
        continuation parameter; 1 is the model).  ``current_abs``: an exact expression of
        ``|i|`` for the gear-mesh loss (e.g. ``s i`` with a current-sign mode ``s``, A); None
        is :func:`smooth_abs`.
        """
        if sign is None and current_abs is None and _is_one(friction_scale):
            return self.drive_torque(i, qd) - self.reflected_inertia() * qdd
        m, f = self.motor, self.friction
        sg = smooth_sign(qd, f.sign_width) if sign is None else sign
        nk = m.gear_ratio * m.torque_constant
        ia = smooth_abs(i) if current_abs is None else current_abs
        gear_loss = self.gear_loss_torque(i, qd, sg, ia, friction_scale)
        return (
            nk * i
            - gear_loss
            - self.friction_torque(qd, sg, friction_scale)
            - self.reflected_inertia() * qdd
        )

    def passive_torque(
        self, qd: ca.SX, qdd: ca.SX, sign: ca.SX | None = None, friction_scale=1.0
    ) -> ca.SX:
        """Torque an unpowered joint's drive delivers to the link: friction and rotor inertia
        only, ``-tau_friction - n^2 J_m qdd`` (``sign``, ``friction_scale`` as in
        :meth:`link_torque`)."""
        if sign is None and _is_one(friction_scale):
            return -self.friction_torque(qd) - self.reflected_inertia() * qdd
        sg = smooth_sign(qd, self.friction.sign_width) if sign is None else sign
        return -self.friction_torque(qd, sg, friction_scale) - self.reflected_inertia() * qdd

    def current_for_torque(
        self, torque: np.ndarray, qd: np.ndarray, qdd: np.ndarray, iterations: int = 50
    ) -> np.ndarray:
        """Motor currents (A) that deliver the link ``torque`` (N m) at rates ``qd`` and
        accelerations ``qdd`` (arrays of one shape): the inverse of :meth:`link_torque` with the
        smoothed sign, by fixed-point iteration on the (small) gear-mesh loss."""
        fr = np.array(ca.evalf(self.friction_torque(ca.DM(qd))))
        req = torque + fr + self.reflected_inertia() * qdd
        kn = self.motor.gear_ratio * self.motor.torque_constant
        i = req / kn
        for _ in range(iterations):
            gl = np.array(ca.evalf(self.gear_loss_torque(ca.DM(i), ca.DM(qd))))
            i = (req + gl) / kn
        return i

    # --- electrical ------------------------------------------------------------------------
    def back_emf(self, qd: ca.SX) -> ca.SX:
        """``k_e n qd``, V."""
        return self.motor.emf_constant * self.motor.gear_ratio * qd

    def current_rate(self, V: ca.SX, i: ca.SX, qd: ca.SX) -> ca.SX:
        """``di/dt = (V - R i - k_e n qd) / L``, A/s (full electrical model)."""
        m = self.motor
        return (V - m.resistance * i - self.back_emf(qd)) / m.inductance

    def quasi_static_current(self, V: ca.SX, qd: ca.SX) -> ca.SX:
        """``i = (V - k_e n qd) / R`` (inductance neglected), A."""
        return (V - self.back_emf(qd)) / self.motor.resistance

    def voltage(self, i: ca.SX, qd: ca.SX, di: ca.SX | float = 0.0) -> ca.SX:
        """``V = R i + L di/dt + k_e n qd``, V."""
        m = self.motor
        return m.resistance * i + m.inductance * di + self.back_emf(qd)

    # --- power (W) -------------------------------------------------------------------------
    def powers(
        self,
        V: ca.SX,
        i: ca.SX,
        qd: ca.SX,
        qdd: ca.SX,
        sign: ca.SX | None = None,
        current_abs: ca.SX | None = None,
    ) -> dict[str, ca.SX]:
        """Power terms of one joint (W), all elementwise, under the law of :meth:`link_torque`
        with ``sign`` and ``current_abs`` (``None``: smoothed).

        ``electrical = copper + d/dt(L i^2 / 2) + gear_loss + friction + rotor_kinetic + link``,
        where ``link = tau qd`` is the mechanical power delivered to the link and
        ``rotor_kinetic = n^2 J_m qdd qd``.  The magnetic term needs ``di/dt`` and is left to the
        caller (it integrates to ``L (i_f^2 - i_0^2) / 2``).
        """
        m = self.motor
        tau = self.link_torque(i, qd, qdd, sign, current_abs=current_abs)
        return {
            "electrical": V * i,
            "copper": m.resistance * i**2,
            "gear_loss": self.gear_loss_torque(i, qd, sign, current_abs) * qd,
            "friction": self.friction_torque(qd, sign) * qd,
            "rotor_kinetic": self.reflected_inertia() * qdd * qd,
            "link": tau * qd,
        }


__all__ = ["CURRENT_ABS_EPS", "JointDrive", "smooth_abs", "smooth_sign"]

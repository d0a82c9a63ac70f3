"""The leg-plane 2R problem of a Kamambare I leg: the femur-tibia arm from joint 2 to the tip.

In the leg plane, with the tip at ``(u, w)`` from joint 2 (``u = rho - L2``, ``w = zeta``),
``u^2 + w^2 = L3^2 + Lb4^2 + 2 L3 Lb4 sin(theta3)`` with ``Lb4 = L4 + L5``; the knee branch is
the sign of ``cos(theta3)``.  One closed form, used by the workspace computations and by the
paper's inverse kinematics (:mod:`kamambare_ocp.paper.ik`).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

PlanarValue = float | np.ndarray | ca.SX
"""A leg-plane coordinate or angle: a float, a NumPy array or a CasADi expression."""


def planar_2r_sin3(u: PlanarValue, w: PlanarValue, L3: float, Lb4: float) -> PlanarValue:
    """``sin(theta3)`` of the femur-tibia arm with its tip at ``(u, w)`` from joint 2, unclamped.

    From ``u^2 + w^2 = L3^2 + Lb4^2 + 2 L3 Lb4 s3`` (see above): the tip is within the
    reach of the arm iff ``|s3| <= 1`` (eq. 28 corrected).

    Parameters
    ----------
    u, w
        Tip in the leg plane relative to joint 2 (m): ``u = rho - L2``, ``w = zeta``.  Floats,
        NumPy arrays (broadcast together) or CasADi expressions.
    L3, Lb4
        Femur length and knee-to-tip length ``L4 + L5`` (m).

    Returns
    -------
    float, numpy.ndarray or casadi.SX
        ``s3`` (dimensionless), of the broadcast shape of ``u`` and ``w``.
    """
    return (u * u + w * w - L3 * L3 - Lb4 * Lb4) / (2.0 * L3 * Lb4)


def planar_2r_ik(
    u: PlanarValue, w: PlanarValue, L3: float, Lb4: float, knee: int
) -> tuple[PlanarValue, PlanarValue]:
    """``(theta2, theta3)`` placing the femur-tibia tip at ``(u, w)`` from joint 2.

    The one closed form of the planar 2R problem of the leg (see above), used by every
    leg-in-the-air solver: ``s3`` of :func:`planar_2r_sin3` clamped to [-1, 1] (outside the
    reach the arm points at the target), ``c3 = knee sqrt(1 - s3^2)``,
    ``theta3 = atan2(s3, c3)`` and ``theta2 = atan2(k1 w + k2 u, k1 u - k2 w)`` with
    ``k1 = L3 + Lb4 s3``, ``k2 = Lb4 c3``.

    Parameters
    ----------
    u, w
        Tip in the leg plane relative to joint 2 (m), as in :func:`planar_2r_sin3`.  NumPy input
        (floats or arrays, broadcast together) gives NumPy output; CasADi input a CasADi
        expression.
    L3, Lb4
        Femur length and knee-to-tip length ``L4 + L5`` (m).
    knee
        Knee branch, the sign (+1 or -1) of ``cos(theta3)`` (see Branches in the module
        docstring).

    Returns
    -------
    theta2, theta3
        Joint angles (rad) in ``[-pi, pi]``, of the broadcast shape of ``u`` and ``w`` (NumPy
        scalars for scalar input).  With the tip on joint 2 (only possible if ``L3 == Lb4``)
        ``theta2`` is free and returned as 0 (not checked in the CasADi form).
    """
    s3 = planar_2r_sin3(u, w, L3, Lb4)
    symbolic = isinstance(s3, (ca.SX, ca.MX))
    sqrt, atan2 = (ca.sqrt, ca.atan2) if symbolic else (np.sqrt, np.arctan2)
    s3 = ca.fmin(1, ca.fmax(-1, s3)) if symbolic else np.clip(s3, -1.0, 1.0)
    c3 = knee * sqrt(1.0 - s3 * s3)
    k1 = L3 + Lb4 * s3
    k2 = Lb4 * c3
    t2 = atan2(k1 * w + k2 * u, k1 * u - k2 * w)
    if not symbolic:
        t2 = np.where(k1 * k1 + k2 * k2 < 1e-24, 0.0, t2)[()]
    return t2, atan2(s3, c3)


__all__ = ["PlanarValue", "planar_2r_ik", "planar_2r_sin3"]

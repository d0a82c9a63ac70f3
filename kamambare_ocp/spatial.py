"""Rigid-body transforms and spatial-vector algebra in CasADi (SX/MX) and NumPy alike.

Homogeneous transforms are 4x4 matrices.  Where the package stacks a velocity "twist" it says
which order it uses (Pinocchio's ``Motion`` is linear first, ``[v; omega]``).
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np

Sym = Any  # casadi SX / MX / DM or numpy array


def rot_x(a: Sym) -> Sym:
    """Rotation about x by angle ``a`` (rad), 3x3."""
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, -s), ca.horzcat(0, s, c))


def rot_y(a: Sym) -> Sym:
    """Rotation about y by angle ``a`` (rad), 3x3."""
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(c, 0, s), ca.horzcat(0, 1, 0), ca.horzcat(-s, 0, c))


def rot_z(a: Sym) -> Sym:
    """Rotation about z by angle ``a`` (rad), 3x3."""
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


def homog(R: Sym, p: Sym) -> Sym:
    """4x4 homogeneous transform from a 3x3 rotation and a 3-vector."""
    return ca.vertcat(ca.horzcat(R, ca.reshape(p, 3, 1)), ca.horzcat(0, 0, 0, 1))


def trans(x: Sym = 0, y: Sym = 0, z: Sym = 0) -> Sym:
    """Pure translation, 4x4."""
    return homog(ca.DM.eye(3), ca.vertcat(x, y, z))


def tx(a: Sym) -> Sym:
    """Translation along x, 4x4."""
    return trans(a, 0, 0)


def tz(d: Sym) -> Sym:
    """Translation along z, 4x4."""
    return trans(0, 0, d)


def hx(a: Sym) -> Sym:
    """Rotation about x as a 4x4 transform."""
    return homog(rot_x(a), ca.DM.zeros(3))


def hz(a: Sym) -> Sym:
    """Rotation about z as a 4x4 transform."""
    return homog(rot_z(a), ca.DM.zeros(3))


def rotation(T: Sym) -> Sym:
    """Rotation block of a 4x4 transform."""
    return T[:3, :3]


def position(T: Sym) -> Sym:
    """Translation block of a 4x4 transform."""
    return T[:3, 3]


def inv_homog(T: Sym) -> Sym:
    """Inverse of a rigid transform."""
    R = T[:3, :3]
    p = T[:3, 3]
    return homog(R.T, -R.T @ p)


def dh_modified(alpha_prev: Sym, a_prev: Sym, theta: Sym, d: Sym) -> Sym:
    """Craig's modified DH transform ``RotX(alpha) TransX(a) RotZ(theta) TransZ(d)``.

    With numbers for ``alpha_prev``, ``a_prev`` and ``d`` (a robot's DH row) the product is
    written out entry by entry (the same values; one matrix instead of four products, which
    made up a quarter of a swing stage's build)."""
    if not all(isinstance(v, (int, float)) for v in (alpha_prev, a_prev, d)):
        return hx(alpha_prev) @ tx(a_prev) @ hz(theta) @ tz(d)
    c, s = ca.cos(theta), ca.sin(theta)
    cal, sal = math.cos(alpha_prev), math.sin(alpha_prev)
    return ca.vertcat(
        ca.horzcat(c, -s, 0, a_prev),
        ca.horzcat(cal * s, cal * c, -sal, -sal * d),
        ca.horzcat(sal * s, sal * c, cal, cal * d),
        ca.horzcat(0, 0, 0, 1),
    )


def skew(v: Sym) -> Sym:
    """Cross-product matrix of a 3-vector."""
    return ca.vertcat(
        ca.horzcat(0, -v[2], v[1]), ca.horzcat(v[2], 0, -v[0]), ca.horzcat(-v[1], v[0], 0)
    )


def zyz_matrix(phi: Sym, theta: Sym, psi: Sym) -> Sym:
    """Z-Y-Z Euler rotation ``Rz(phi) Ry(theta) Rz(psi)`` (eq. 22, corrected entry (2,2))."""
    return rot_z(phi) @ rot_y(theta) @ rot_z(psi)


def zyz_angles(R: Sym) -> Sym:
    """Z-Y-Z Euler angles (phi, theta, psi) of a rotation, branch theta in [0, pi] (eqs. 23-25).

    Singular at theta = 0, pi (eq. 54 / Fig. 8), where only phi + psi (or phi - psi) is defined.
    """
    theta = ca.atan2(ca.sqrt(R[2, 0] ** 2 + R[2, 1] ** 2), R[2, 2])
    phi = ca.atan2(R[1, 2], R[0, 2])
    psi = ca.atan2(R[2, 1], -R[2, 0])
    return ca.vertcat(phi, theta, psi)


def rotation_log(R: Sym) -> Sym:
    """The vee of (R - R^T)/2, i.e. sin(angle) * axis: smooth, zero at R = I.

    It is also zero for every half-turn, so it is an orientation residual only near I.
    """
    return 0.5 * ca.vertcat(R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1])


def to_numpy(x: Sym) -> np.ndarray:
    """Evaluate a constant CasADi expression to a NumPy array."""
    return np.array(ca.DM(x), dtype=float)

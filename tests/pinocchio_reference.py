"""Independent Pinocchio models of a Kamambare I leg, built straight from the robot description.

Nothing here uses :mod:`kamambare_ocp.dynamics` or :mod:`kamambare_ocp.kinematics`: the joint
placements are rebuilt with NumPy from the rows of Table 1 (``robot.dh_table``,
``robot.platform_row``), the link data of Table 2 and the platform corner angles, so that the
comparison against our CasADi models is a real cross-check.

Conventions
-----------
Modified DH row (Craig): ``^{i-1}T_i = RotX(alpha) TransX(a) RotZ(theta) TransZ(d)``.  Because
``RotZ`` and ``TransZ`` commute, this is the constant placement ``X = RotX(alpha) TransX(a)
TransZ(d)`` followed by a revolute joint about ``+z``: that is how the *clinging* chain (surface
-> platform, joints 4, 3, 2, 1) is built.

The *air* chain (platform -> gripper, joints 1, 2, 3, 4) runs the rows backwards.  With
``X_j = RotX(alpha_j) TransX(a_j)`` and ``Z_j = TransZ(d_j)``, the inverse of row ``j`` is
``Z_j^-1 RotZ(-theta_j) X_j^-1``, so

    ``^P T_G = ^P T_E Z_1^-1 R(-t1) X_1^-1 Z_2^-1 R(-t2) X_2^-1 Z_3^-1 R(-t3) X_3^-1 Z_4^-1
    R(-t4) X_4^-1``

with ``^P T_E = RotZ(beta_l) (platform row)^-1`` and ``beta_l = corner_angle_l + pi``.  The joints
turn by ``-theta`` about ``+z``; they are modelled as ``pin.JointModelRevoluteUnaligned`` with axis
``(0, 0, -1)`` so that the Pinocchio configuration IS the paper's ``theta`` (and its torques are
conjugate to ``theta``) -- no sign flipping of ``q``, ``v``, ``a`` or ``tau`` anywhere.  The frame
of joint ``j`` (after the motion) is ``J_j = F_j Z_j^-1 RotZ(-theta_j)``; the DH frame on the
gripper side of joint ``j`` is ``J_j X_j^-1`` (D after joint 1, C after joint 2, B after joint 3, G
after joint 4), the tip ``A = G TransZ(-L5)``.

Mass data (YAML comments): each link's centre of mass is the middle of its segment -- gripper
L5 from the tip A to G, tibia L4 from G to the knee (origin of B and C), femur L3 from the knee to
joint 2 (origin of D), coxa L2 from joint 2 to the hip joint 1 (origin of E) -- and the Table 2
moment of inertia is isotropic about the centre of mass (hence the same in every frame).

Model summary
-------------
* :func:`air_model` -- fixed base = platform frame {P} (gravity in {P}), joints theta1..theta4.
* :func:`air_model_free_flyer` -- the same leg on a free-flyer root body = the platform (massless
  by default; ``platform_mass=True`` gives it the Table 2 mass and isotropic inertia at P).
  Pinocchio's free-flyer velocity is ``[v; w]`` of the root in its local frame and its
  acceleration is *spatial*: ``a_lin = a_classical - w x v``.  ``rnea(...)[:6]`` is the wrench
  ``[f; n]`` the root joint transmits to the subtree, at the root origin, in the root frame.
* :func:`clinging_model` -- fixed base = gripper frame G (= A + L5 n), joints theta4, theta3,
  theta2, theta1 about ``+z`` (``pin.JointModelRZ``), tibia, femur, coxa and a massless hip body,
  a frame ``"P"`` at the platform centre.

Frame names: ``"E" "D" "C" "B" "G" "A"`` (DH frames of the paper) plus ``"P_l"``/``"P"`` in the
clinging model; joint frames are ``"joint1".."joint4"`` (Pinocchio joint names).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from kamambare_ocp.robot import Robot

LINK_OF_BODY_AIR = {1: "L2", 2: "L3", 3: "L4", 4: "L5"}  # body after joint j (platform -> gripper)
LINK_OF_BODY_CLINGING = {4: "L4", 3: "L3", 2: "L2"}  # body after joint j (surface -> platform)

#: The legs the reference comparisons run on.
LEGS = (1, 2, 3, 4)
#: Largest disagreement with the reference a comparison accepts (relative for dynamics, m or
#: m/rad for kinematics).
TOL = 1e-9


# --------------------------------------------------------------------------- plain NumPy SE(3)
def rx(a: float) -> np.ndarray:
    """4x4 rotation about x."""
    c, s = math.cos(a), math.sin(a)
    T = np.eye(4)
    T[1:3, 1:3] = [[c, -s], [s, c]]
    return T


def rz(a: float) -> np.ndarray:
    """4x4 rotation about z."""
    c, s = math.cos(a), math.sin(a)
    T = np.eye(4)
    T[0:2, 0:2] = [[c, -s], [s, c]]
    return T


def tr(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> np.ndarray:
    """4x4 translation."""
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def inv(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 transform."""
    R, p = T[:3, :3], T[:3, 3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ p
    return out


def se3(T: np.ndarray) -> pin.SE3:
    """NumPy 4x4 -> pin.SE3."""
    return pin.SE3(np.array(T[:3, :3]), np.array(T[:3, 3]))


def origin(T: np.ndarray) -> np.ndarray:
    """Origin of a 4x4 transform."""
    return np.array(T[:3, 3])


# --------------------------------------------------------------------------- description data
@dataclass(frozen=True)
class Row:
    """A DH row with numbers: ``X = RotX(alpha) TransX(a)``, ``Z = TransZ(d)``."""

    alpha: float
    a: float
    d: float

    @property
    def X(self) -> np.ndarray:
        return rx(self.alpha) @ tr(x=self.a)

    @property
    def Z(self) -> np.ndarray:
        return tr(z=self.d)

    def T(self, theta: float) -> np.ndarray:
        """``^{i-1}T_i(theta)``."""
        return self.X @ rz(theta) @ self.Z


def rows(robot: Robot) -> dict[int, Row]:
    """Table 1 rows by joint number, lengths resolved."""
    return {
        r.joint: Row(float(r.alpha_prev), robot.length(r.a_prev), robot.length(r.d))
        for r in robot.dh_table
    }


def platform_row(robot: Robot) -> np.ndarray:
    """``^E T_{P_l}`` (last row of Table 1, no joint)."""
    pr = robot.platform_row
    return Row(float(pr.alpha_prev), robot.length(pr.a_prev), robot.length(pr.d)).T(0.0)


def beta(robot: Robot, leg: int) -> float:
    """Angle of the leg frame {P_l} in {P}: corner angle + pi."""
    return math.radians(robot.platform.corner_angle_deg[leg]) + math.pi


def T_P_E(robot: Robot, leg: int) -> np.ndarray:
    """Hip frame E of the leg seen from the platform frame {P}."""
    return rz(beta(robot, leg)) @ inv(platform_row(robot))


def _inertia(robot: Robot, key: str, com: np.ndarray) -> pin.Inertia:
    link = robot.links[key]
    return pin.Inertia(link.mass, np.asarray(com, float), link.inertia * np.eye(3))


def _fixed_frame(model: pin.Model, name: str, joint: int, T: np.ndarray) -> None:
    model.addFrame(pin.Frame(name, joint, se3(T), pin.FrameType.OP_FRAME))


def _gravity(model: pin.Model, g: np.ndarray | None) -> None:
    model.gravity = pin.Motion(np.zeros(3) if g is None else np.asarray(g, float), np.zeros(3))


# --------------------------------------------------------------------------- leg in the air
def _add_air_leg(
    model: pin.Model, robot: Robot, leg: int, parent: int, T_parent_P: np.ndarray
) -> dict[int, int]:
    """Append joints 1..4 of ``leg`` to ``parent`` whose frame sees {P} as ``T_parent_P``."""
    R = rows(robot)
    L5 = robot.L["L5"]
    axis = np.array([0.0, 0.0, -1.0])
    # placement of joint j relative to the previous joint frame (see module docstring)
    placements = {
        1: T_parent_P @ T_P_E(robot, leg) @ inv(R[1].Z),
        2: inv(R[1].X) @ inv(R[2].Z),
        3: inv(R[2].X) @ inv(R[3].Z),
        4: inv(R[3].X) @ inv(R[4].Z),
    }
    # DH frame on the gripper side of joint j, in the joint frame J_j: D, C, B, G
    side = {j: inv(R[j].X) for j in (1, 2, 3, 4)}
    A_in_G = tr(z=-L5)
    # Segment end points in each joint frame J_j (theta-independent: they lie on the joint axis
    # or on the body).  E_j = origin of F_j in J_j = Z_j (theta-free since RotZ keeps z-points).
    # coxa (body 1): D -> E ; femur (2): C -> D ; tibia (3): G -> knee (B/C origin) ;
    # gripper (4): A -> G.
    #   D in J1 = side[1]; E in J1 = R[1].Z
    #   C in J2 = side[2]; D in J2 = R[2].Z
    #   knee = C origin = R[3].Z origin in J3; G in J3 = B Z_4^-1 (origin of J4 on joint 4's axis)
    #   G in J4 = side[4]; A in J4 = G TransZ(-L5)
    ends = {
        1: (origin(side[1]), origin(R[1].Z)),
        2: (origin(side[2]), origin(R[2].Z)),
        3: (origin(side[3] @ inv(R[4].Z)), origin(R[3].Z)),
        4: (origin(side[4] @ A_in_G), origin(side[4])),
    }
    ids = {}
    prev = parent
    for j in (1, 2, 3, 4):
        jid = model.addJoint(
            prev,
            pin.JointModelRevoluteUnaligned(axis),
            se3(placements[j]),
            f"joint{j}",
        )
        com = 0.5 * (ends[j][0] + ends[j][1])
        model.appendBodyToJoint(jid, _inertia(robot, LINK_OF_BODY_AIR[j], com), pin.SE3.Identity())
        ids[j] = jid
        prev = jid
    # DH frames: E is fixed to the parent (platform), D/C/B/G to the bodies after joints 1..4
    _fixed_frame(model, "E", parent, T_parent_P @ T_P_E(robot, leg))
    for j, name in zip((1, 2, 3, 4), ("D", "C", "B", "G"), strict=True):
        _fixed_frame(model, name, ids[j], side[j])
    _fixed_frame(model, "A", ids[4], side[4] @ A_in_G)
    return ids


def air_model(robot: Robot, leg: int, gravity_P: np.ndarray | None = None) -> pin.Model:
    """Leg in the air on a fixed platform: base = {P}, ``q = [theta1..theta4]``, gravity in {P}."""
    model = pin.Model()
    model.name = f"kamambare_leg{leg}_air"
    _add_air_leg(model, robot, leg, 0, np.eye(4))
    _gravity(model, gravity_P)
    return model


def air_model_free_flyer(
    robot: Robot, leg: int, gravity_world: np.ndarray | None = None, platform_mass: bool = False
) -> pin.Model:
    """The leg on a free-flyer platform (root joint frame = {P}).

    ``q = [p (3), quat xyzw (4), theta1..theta4]``, ``v = [v_P; w_P (local), thetad]``.  The root
    body is massless unless ``platform_mass`` (then mass and isotropic inertia of Table 2 at P).
    """
    model = pin.Model()
    model.name = f"kamambare_leg{leg}_free_flyer"
    root = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "platform")
    if platform_mass:
        model.appendBodyToJoint(root, _inertia(robot, "L1", np.zeros(3)), pin.SE3.Identity())
    _fixed_frame(model, "P", root, np.eye(4))
    _add_air_leg(model, robot, leg, root, np.eye(4))
    _gravity(model, gravity_world)
    return model


# --------------------------------------------------------------------------- clinging leg
def clinging_model(robot: Robot, leg: int, gravity_G: np.ndarray | None = None) -> pin.Model:
    """Clinging leg: base = gripper frame G, ``q = [theta4, theta3, theta2, theta1]`` about +z.

    Bodies: tibia (after joint 4, frame B), femur (C), coxa (D), massless hip (E).  Frames
    ``B C D E`` (DH frames), ``P_l`` and ``P`` (platform centre, platform orientation) and ``A``
    (gripping point, on the base).
    """
    R = rows(robot)
    model = pin.Model()
    model.name = f"kamambare_leg{leg}_clinging"
    # Segment end points in each DH frame F_j (body after joint j): tibia in B from the point of
    # joint 4's axis at G (Z_4^-1) to the knee (origin of C = X_3 Z_3); femur in C from the knee
    # to joint 2 (origin of D = X_2 Z_2); coxa in D from joint 2 to joint 1 (origin of E).
    ends = {
        4: (origin(inv(R[4].Z)), origin(R[3].X @ R[3].Z)),
        3: (np.zeros(3), origin(R[2].X @ R[2].Z)),
        2: (np.zeros(3), origin(R[1].X @ R[1].Z)),
    }
    ids = {}
    prev = 0
    for j, name in zip((4, 3, 2, 1), ("B", "C", "D", "E"), strict=True):
        jid = model.addJoint(prev, pin.JointModelRZ(), se3(R[j].X @ R[j].Z), f"joint{j}")
        if j in LINK_OF_BODY_CLINGING:
            com = 0.5 * (ends[j][0] + ends[j][1])
            inertia = _inertia(robot, LINK_OF_BODY_CLINGING[j], com)
        else:
            inertia = pin.Inertia.Zero()
        model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
        _fixed_frame(model, name, jid, np.eye(4))
        ids[j] = jid
        prev = jid
    T_E_Pl = platform_row(robot)
    _fixed_frame(model, "P_l", ids[1], T_E_Pl)
    _fixed_frame(model, "P", ids[1], T_E_Pl @ rz(-beta(robot, leg)))
    _fixed_frame(model, "A", 0, tr(z=-robot.L["L5"]))
    _gravity(model, gravity_G)
    return model


def frame_T(model: pin.Model, data: pin.Data, name: str) -> np.ndarray:
    """4x4 placement of a frame after ``pin.framesForwardKinematics``."""
    return data.oMf[model.getFrameId(name)].homogeneous


__all__ = [
    "LEGS",
    "TOL",
    "T_P_E",
    "air_model",
    "air_model_free_flyer",
    "beta",
    "clinging_model",
    "frame_T",
    "inv",
    "platform_row",
    "rows",
    "rx",
    "rz",
    "se3",
    "tr",
]

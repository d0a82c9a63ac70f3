"""The robot description as URDF, for the rest of the robotics ecosystem.

Generated from the same serial chains as the dynamics (:func:`kamambare_ocp.dynamics.air_chain`):
the platform is the root link ``platform`` (mass and isotropic inertia of Table 2's L1 at its
centre P); each leg ``l`` hangs from it by four revolute joints ``leg<l>_joint1..4`` about the
joint frame's ``-z`` axis (so the URDF joint value IS the paper's ``theta``, eqs. 8-10), with the
links ``leg<l>_coxa, _femur, _tibia, _gripper`` (mass at mid-segment, Table 2 inertia) and the
massless frame links of the paper: ``leg<l>_E`` (hip, on the platform), ``_D``, ``_C``, ``_B``,
``_G`` (DH frames of Table 1) and ``_A`` (the gripper tip).

Joint limits are the description's ranges; ``effort`` is the stall torque at the joint at the
nominal 12 V (``n k_t V / R``), ``velocity`` the no-load joint speed at 12 V (``V / (k_e n)``);
``<dynamics>`` carries the joint friction of eq. 60 (Coulomb ``friction``, viscous ``damping``).
URDF has no field for the reflected rotor inertia ``n^2 J_m`` nor for the gearbox loss; they stay
in the YAML description.  A URDF has no gravity: the surface's inclination is the caller's.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from .dynamics import air_chain
from .kinematics import LegKinematics
from .robot import Robot, load_robot

#: Voltage at which the URDF's effort and velocity limits are stated, V.
NOMINAL_VOLTAGE = 12.0
BODY_NAMES = ("coxa", "femur", "tibia", "gripper")
#: DH frame on the far side of joint j, in the joint frame (see dynamics.air_chain).
FRAME_AFTER_JOINT = {1: "D", 2: "C", 3: "B", 4: "G"}


def rpy(R: np.ndarray) -> tuple[float, float, float]:
    """URDF roll-pitch-yaw of a rotation: ``R = Rz(yaw) Ry(pitch) Rx(roll)``, rad."""
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    if math.hypot(R[0, 0], R[1, 0]) < 1e-12:  # gimbal lock: put everything into roll
        return math.atan2(-R[1, 2], R[1, 1]), pitch, 0.0
    return math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])


def _num(x: float) -> str:
    v = float(x)
    return "0" if abs(v) < 1e-15 else repr(v)  # below 1e-15: rounding noise of cos(pi/2)


def _origin(T: np.ndarray) -> str:
    xyz = " ".join(_num(v) for v in T[:3, 3])
    r = " ".join(_num(v) for v in rpy(T[:3, :3]))
    return f'<origin xyz="{xyz}" rpy="{r}"/>'


def _inertial(mass: float, com: np.ndarray, inertia: np.ndarray) -> str:
    I = inertia
    return (
        f'<inertial><origin xyz="{" ".join(_num(v) for v in com)}" rpy="0 0 0"/>'
        f'<mass value="{_num(mass)}"/>'
        f'<inertia ixx="{_num(I[0, 0])}" ixy="{_num(I[0, 1])}" ixz="{_num(I[0, 2])}" '
        f'iyy="{_num(I[1, 1])}" iyz="{_num(I[1, 2])}" izz="{_num(I[2, 2])}"/></inertial>'
    )


def _fixed(name: str, parent: str, T: np.ndarray) -> list[str]:
    return [
        f'  <link name="{name}"/>',
        f'  <joint name="{name}_fixed" type="fixed"><parent link="{parent}"/>'
        f'<child link="{name}"/>{_origin(T)}</joint>',
    ]


def _leg(robot: Robot, leg: int) -> list[str]:
    chain = air_chain(robot, leg)
    kin = LegKinematics(robot, leg)
    m = robot.motor
    effort = m.gear_ratio * m.torque_constant * NOMINAL_VOLTAGE / m.resistance
    velocity = NOMINAL_VOLTAGE / (m.emf_constant * m.gear_ratio)
    fr = robot.friction
    lines = []
    T_P_E = np.array(kin.T_P_Pl, float) @ np.linalg.inv(np.array(kin.platform_row, float))
    lines += _fixed(f"leg{leg}_E", "platform", T_P_E)
    parent = "platform"
    for j, (body, name) in enumerate(zip(chain.bodies, BODY_NAMES, strict=True), start=1):
        lo, hi = robot.joint_limits.as_list()[j - 1]
        link = f"leg{leg}_{name}"
        lines.append(f'  <link name="{link}">{_inertial(body.mass, body.com, body.inertia)}</link>')
        lines.append(
            f'  <joint name="leg{leg}_joint{j}" type="revolute"><parent link="{parent}"/>'
            f'<child link="{link}"/>{_origin(body.placement)}'
            f'<axis xyz="0 0 {_num(body.axis_sign)}"/>'
            f'<limit lower="{_num(lo)}" upper="{_num(hi)}" effort="{_num(effort)}" '
            f'velocity="{_num(velocity)}"/>'
            f'<dynamics damping="{_num(fr.viscous)}" friction="{_num(fr.coulomb)}"/></joint>'
        )
        row = kin.rows[j]
        X = np.array(
            [
                [1, 0, 0, row.a_prev],
                [0, math.cos(row.alpha_prev), -math.sin(row.alpha_prev), 0],
                [0, math.sin(row.alpha_prev), math.cos(row.alpha_prev), 0],
                [0, 0, 0, 1],
            ],
            float,
        )
        lines += _fixed(f"leg{leg}_{FRAME_AFTER_JOINT[j]}", link, np.linalg.inv(X))
        parent = link
    lines += _fixed(f"leg{leg}_A", parent, chain.tip)
    return lines


def generate_urdf(robot: Robot | None = None) -> str:
    """The URDF text of a robot description (default: the shipped Kamambare I)."""
    robot = robot or load_robot()
    P = robot.links["L1"]
    lines = [
        '<?xml version="1.0"?>',
        "<!-- Generated by kamambare_ocp.urdf from the robot description; do not edit. -->",
        f"<robot name={quoteattr(robot.name)}>",
        f'  <link name="platform">{_inertial(P.mass, np.zeros(3), P.inertia * np.eye(3))}</link>',
    ]
    for leg in (1, 2, 3, 4):
        lines += _leg(robot, leg)
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def write_urdf(robot_file: str | Path | None = None, out: str | Path | None = None) -> str:
    """Write the URDF of ``robot_file`` (default: the shipped robot) to ``out``.

    Returns the path written, or the URDF text itself when ``out`` is None.
    """
    robot = load_robot(path=robot_file) if robot_file else load_robot()
    text = generate_urdf(robot)
    if out is None:
        return text.rstrip("\n")
    target = Path(out)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-urdf-", suffix=".urdf", dir=target.parent)
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.replace(tmp, target)
    return str(target)


__all__ = ["NOMINAL_VOLTAGE", "generate_urdf", "rpy", "write_urdf"]

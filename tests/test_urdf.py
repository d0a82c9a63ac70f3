"""The URDF generated from the robot description, loaded by Pinocchio's own URDF parser, against
the CasADi models: frame placements (kinematics.fk_air), RNEA and CRBA (dynamics.LegDynamics)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from kamambare_ocp.cli import main
from kamambare_ocp.dynamics import LegDynamics
from kamambare_ocp.errors import EXIT_BAD_INPUT, EXIT_OK
from kamambare_ocp.kinematics import LegKinematics
from kamambare_ocp.urdf import generate_urdf

SHIPPED = Path(__file__).resolve().parents[1] / "kamambare_ocp" / "data" / "kamambare_i.urdf"
TOL = 1e-9
#: fk_air outputs after T_P_A: tip, gripper joint, knee, joint 2, hip -> the URDF frame links
POINT_FRAMES = ("A", "G", "C", "D", "E")


@pytest.fixture(scope="module")
def model() -> pin.Model:
    return pin.buildModelFromUrdf(str(SHIPPED))


def test_shipped_urdf_is_generated_from_the_description(robot) -> None:  # noqa: ANN001
    assert SHIPPED.read_text() == generate_urdf(robot)


def test_urdf_structure(model: pin.Model, robot) -> None:  # noqa: ANN001
    assert model.nq == 16 and model.nv == 16
    lo, hi = np.array(robot.joint_limits.as_list()).T
    for leg in (1, 2, 3, 4):
        for j in (1, 2, 3, 4):
            iq = model.idx_qs[model.getJointId(f"leg{leg}_joint{j}")]
            assert model.lowerPositionLimit[iq] == lo[j - 1]
            assert model.upperPositionLimit[iq] == hi[j - 1]
    masses = sum(robot.links[k].mass for k in ("L2", "L3", "L4", "L5"))
    total = robot.links["L1"].mass + 4 * masses
    assert abs(sum(inertia.mass for inertia in model.inertias) - total) < 1e-12


def _leg_indices(model: pin.Model, leg: int) -> list[int]:
    return [model.idx_qs[model.getJointId(f"leg{leg}_joint{j}")] for j in (1, 2, 3, 4)]


def test_urdf_matches_casadi_model(model: pin.Model, robot, rng, record_error) -> None:  # noqa: ANN001
    data = model.createData()
    kins = {leg: LegKinematics(robot, leg) for leg in (1, 2, 3, 4)}
    dyns = {leg: LegDynamics(robot, leg) for leg in (1, 2, 3, 4)}
    lo, hi = np.array(robot.joint_limits.as_list()).T
    for _ in range(5):
        q = np.concatenate([rng.uniform(lo, hi) for _ in range(4)])
        v, a = rng.normal(size=16), rng.normal(size=16)
        g = rng.normal(size=3) * 5.0
        model.gravity = pin.Motion(g, np.zeros(3))
        tau = pin.rnea(model, data, q, v, a)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        pin.framesForwardKinematics(model, data, q)
        for leg in (1, 2, 3, 4):
            ix = _leg_indices(model, leg)
            out = kins[leg].numeric("fk_air", q[ix])
            T_A = data.oMf[model.getFrameId(f"leg{leg}_A")].homogeneous
            err = record_error("urdf frame placement", np.abs(T_A - out[0]).max())
            for name, p in zip(POINT_FRAMES, out[1:], strict=True):
                x = data.oMf[model.getFrameId(f"leg{leg}_{name}")].translation
                err = max(err, record_error("urdf frame placement", np.abs(x - p.ravel()).max()))
            assert err < TOL
            t_ref = np.array(dyns[leg].inverse_dynamics(q[ix], v[ix], a[ix], g)).ravel()
            e_t = np.abs(tau[ix] - t_ref).max() / max(1.0, np.abs(t_ref).max())
            assert record_error("urdf RNEA (relative)", e_t) < TOL
            M_ref = np.array(dyns[leg].mass_matrix(q[ix]))
            e_m = np.abs(M[np.ix_(ix, ix)] - M_ref).max() / np.abs(M_ref).max()
            assert record_error("urdf CRBA (relative)", e_m) < TOL
            others = [i for i in range(16) if i not in ix]
            assert np.abs(M[np.ix_(ix, others)]).max() < 1e-14  # legs on a fixed platform


def test_urdf_command(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    out = tmp_path / "robot.urdf"
    assert main(["urdf", "--out", str(out)]) == EXIT_OK
    assert out.read_text() == SHIPPED.read_text()
    assert main(["urdf", str(tmp_path / "missing.yaml")]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "missing.yaml" in err[0]

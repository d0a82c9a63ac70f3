"""Gripper envelope (kamambare_ocp.grip, robot.grip) and the OCP margins (problem margins:).

The pushing-stage solves use N = 6 of the paper's case with the smooth drive model (gear
efficiency 1, no Coulomb friction: no continuation); the swing solve N = 8 of the paper's case.
The reported wrench is checked against the closed chain's own constrained forward dynamics (the
KKT system of closed_chain.py, a different computation from the OCP's residual rows).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from kamambare_ocp.cli import main
from kamambare_ocp.closed_chain import ClosedChain, min_norm_split
from kamambare_ocp.errors import EXIT_BAD_INPUT, InputError
from kamambare_ocp.grip import COMPONENTS, envelope_use, gripper_frame_wrench
from kamambare_ocp.ocp.friction_modes import mode_bounds
from kamambare_ocp.results import check_static_grip, solve_problem
from kamambare_ocp.robot import Grip
from kamambare_ocp.spec import load_problem
from kamambare_ocp.stages import make_stage
from kamambare_ocp.stages.swing_grip import swing_base_wrench_values

ROOT = Path(__file__).resolve().parents[1]
PUSH = ROOT / "problems" / "pushing_stage.yaml"
SWING = ROOT / "problems" / "leg_on_air.yaml"
SMOOTH = {
    "robot": {"motor": {"gear_efficiency": 1.0}, "friction": {"coulomb": 0.0}},
    "solver": {"print_level": 0, "max_iter": 600},
    "transcription": {"mesh": None},  # equal intervals at the small N (the file's mesh: N = 30)
}
#: an envelope below the optimum's 25 N m of peel moment; at rest the chain needs 7.97 N m
TIGHT = {"peel_moment": 10.0, "safety_factor": 1.0}


def _push(**grip):  # noqa: ANN003
    p = load_problem(PUSH)
    extra = {"robot": {**SMOOTH["robot"], "grip": grip}} if grip else {}
    return p.with_overrides(horizon={"nodes": 6}, **{**SMOOTH, **extra})


@pytest.fixture(scope="module")
def pushed():
    res = solve_problem(_push(), verify=False)
    assert res.success
    return res


@pytest.fixture(scope="module")
def pushed_tight():
    res = solve_problem(_push(**TIGHT), verify=False)
    assert res.success, res.summary["status"]
    return res


# ------------------------------------------------------------------------------ envelope
def test_envelope_use_closed_form() -> None:
    """Shares of the capacity, by hand: pull 20/100, shear 30/(0.5 * -20 + 120), peel
    hypot(3, 4)/50, twist 5/25; the frame rotation leaves the norms alone."""
    g = Grip()
    w = np.array([[18.0], [24.0], [-20.0], [3.0], [4.0], [-5.0]])
    u = envelope_use(g, w)
    assert u["pull"][0] == pytest.approx(0.2)
    assert u["shear"][0] == pytest.approx(30.0 / 110.0)
    assert u["peel"][0] == pytest.approx(0.1)
    assert u["twist"][0] == pytest.approx(0.2)
    c, s = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    u2 = envelope_use(g, gripper_frame_wrench(R, w))
    for k in COMPONENTS:
        assert u2[k][0] == pytest.approx(u[k][0])
    assert envelope_use(g, np.array([[1.0], [0], [-300.0], [0], [0], [0]]))["shear"][0] == np.inf


@pytest.mark.parametrize("case", ["pushed", "pushed_tight"])
def test_reported_wrench_equals_closed_chain_forward_dynamics(case, request) -> None:  # noqa: ANN001
    """The reported wrench equals the reaction of the closed chain's KKT forward dynamics
    driven by the solution's joint torques: recovered after the solve (default envelope, not
    reached: no rows) and an algebraic variable of the NLP with the full dynamics (tight)."""
    res = request.getfixturevalue(case)
    rounds = [r["strategy"] for r in res.summary["solver_rounds"]]
    assert any(r.startswith("grip_rows/") for r in rounds) == (case == "pushed_tight")
    # the iterations count both passes, as the rounds list them
    assert sum(r["iterations"] for r in res.summary["solver_rounds"]) == res.summary["iterations"]
    p = res.problem
    ocp = make_stage(p)
    cols = res.columns
    cc = ocp.setup.chain
    names = ocp.setup.joint_names
    q = np.array([cols[n] for n in names])
    qd = np.array([cols[f"{n}_rate"] for n in names])
    qdd = np.array([cols[f"{n}_acc"] for n in names])
    i = np.array([cols[f"{n}_current"] for n in ocp.motors()])
    P = q.shape[1]
    tau = np.column_stack(
        [
            np.array(ocp.model.joint_torques(i[:, k], qd[:, k], qdd[:, k]), float).ravel()
            for k in range(P)
        ]
    )
    qdd_fd, lam_fd = (np.array(v, float) for v in cc.forward_dynamics.map(P)(q, qd, tau))
    other = cc.other_leg
    lam = np.array([cols[f"leg{other}_wrench_{a}"] for a in ("fx", "fy", "fz", "mx", "my", "mz")])
    assert np.abs(lam - lam_fd).max() < 1e-5 * max(1.0, np.abs(lam).max())
    assert np.abs(qdd - qdd_fd).max() < 1e-6


def test_summary_reports_the_envelope(pushed) -> None:
    s = pushed.summary["grip"]
    assert set(s["grippers"]) == {"leg1", "leg3"}
    assert s["holds"] and s["allowed_use"] == pytest.approx(1 / 1.5)
    for leg in (1, 3):
        col = pushed.columns[f"leg{leg}_grip_use"]
        assert s["grippers"][f"leg{leg}"]["max_use"] == pytest.approx(col.max())


def test_tight_envelope_holds_everywhere_and_costs(pushed, pushed_tight) -> None:
    """Peel moment <= 10 N m (the default optimum uses about 25 N m at N = 100): every limit
    holds at every point and the optimum pays for it."""
    assert pushed.summary["grip"]["grippers"]["leg1"]["peel"]["max_use"] * 50.0 > 10.0
    cols = pushed_tight.columns
    for leg in (1, 3):
        assert cols[f"leg{leg}_grip_use"].max() <= 1.0 + 1e-6
    assert pushed_tight.summary["grip"]["holds"]
    assert pushed_tight.objective > 1.2 * pushed.objective


def test_envelope_that_cannot_hold_at_rest_is_refused(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    """Peel moment <= 5 N m: the chain needs 7.97 N m at rest; exit 2 before solving, naming
    the gripper and the component."""
    with pytest.raises(InputError) as exc:
        check_static_grip(make_stage(_push(peel_moment=5.0, safety_factor=1.0)))
    assert exc.value.field == "robot.grip.peel_moment"
    assert "leg 1 gripper" in str(exc.value) or "leg 3 gripper" in str(exc.value)
    d = yaml.safe_load(PUSH.read_text())
    d["horizon"]["nodes"] = 4
    d["transcription"].pop("mesh", None)
    d["robot"] = {"grip": {"shear_adhesion": 10.0, "friction": 0.0, "safety_factor": 1.0}}
    f = tmp_path / "p.yaml"
    f.write_text(yaml.safe_dump(d))
    assert main(["solve", str(f), "--quiet", "--out", str(tmp_path)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "robot.grip.shear_adhesion" in err[0] and "gripper" in err[0]


# ------------------------------------------------------------------------------ margins
def test_friction_use_bounds_the_stuck_sign() -> None:
    lb, ub = np.full(4, -9.0), np.full(4, 9.0)
    M = np.array([[0, 1]])
    lo, hi = mode_bounds(lb, ub, (2, 2), np.array([0]), np.array([1]), M, use=0.5)
    assert (lo[1], hi[1]) == (-0.5, 0.5)  # stuck: a share of the cone
    assert (lo[3], hi[3]) == (1.0, 1.0)  # sliding: the full friction
    assert (lo[0], hi[0], lo[2], hi[2]) == (0.0, 0.0, 0.0, 9.0)


def test_swing_with_margins_solves_within_them() -> None:
    """friction_use 0.5 and gripper_clearance 0.04 m on the paper's swing (N = 8): solved,
    stuck joints within half the cone, the grippers above the clearance profile, and more
    copper than without the margins (5.0536 J, tests/data/regression_values)."""
    margins = {"friction_use": 0.5, "gripper_clearance": 0.04}
    p = load_problem(SWING).with_overrides(
        horizon={"nodes": 8}, solver={"print_level": 0}, margins=margins
    )
    ocp = make_stage(p)
    sol = ocp.solve()
    assert sol.success
    sp = ocp.split(sol)
    mi = ocp.model.moving_index()
    stuck = np.abs(sp["qd"][mi]) < 1e-7
    assert np.abs(sp["sigma"][mi][stuck]).max() <= 0.5 + 1e-8
    prof = 0.04 * (1 - (2 * ocp.grid.t / ocp.grid.duration - 1) ** 8)
    for tip in ocp.tip_positions(sp["q"]).values():
        assert (tip[2] - prof).min() > -1e-7
    assert (ocp.tip_positions(sp["q"])[2][2] - 0.04).min() < 0  # the ends are on the surface
    assert sol.objective > 5.0536 * (1 + 1e-3)


def test_friction_use_needs_coulomb_friction() -> None:
    p = load_problem(PUSH).with_overrides(
        horizon={"nodes": 4}, transcription={"mesh": None}, margins={"friction_use": 0.5}
    )
    with pytest.raises(InputError) as exc:  # smooth friction has no stiction to limit
        make_stage(p.with_overrides(strategy={"friction": "smooth"}))
    assert exc.value.field == "margins.friction_use"


# ------------------------------------------------------------------------------ swing
def _swing_at_rest(ocp, attr: str) -> dict:  # noqa: ANN001
    st = ocp.setup
    q = np.concatenate([getattr(lm, attr) for lm in st.legs])[:, None]
    z = np.zeros_like(q)
    return ocp.holding.wrenches(swing_base_wrench_values(ocp.holding, ocp.model, q, z, z))


def test_holding_reactions_equal_the_closed_chain_min_norm_split() -> None:
    """The swing's holding-gripper wrenches (per-leg RNEA and the platform's balance) equal
    the minimum-norm torque split of the closed chain of the holding legs with the swinging
    legs locked at their footholds (closed_chain.py: another tree, the KKT of eq. 64)."""
    ocp = make_stage(load_problem(SWING).with_overrides(horizon={"nodes": 4}))
    st, hr = ocp.setup, ocp.holding
    T = st.pose.matrix()
    for attr in ("q_start", "q_target"):
        wg = _swing_at_rest(ocp, attr)
        yaw = {}
        for leg in hr.legs:
            R = T[:3, :3] @ hr.R_PA[leg]
            yaw[leg] = math.atan2(R[1, 0], R[0, 0])
        locked = {lm.leg: getattr(lm, attr) for lm in st.legs}
        feet = {leg: np.r_[a, 0.0] for leg, a in st.spec.clinging.items()}
        cc = ClosedChain(st.robot, feet, locked, yaw)
        q = cc.configuration(st.clinging_q)
        assert np.abs(np.array(cc.closure(q), float)).max() < 1e-10
        M = np.array(cc.mass_matrix(q), float)
        b = np.array(cc.bias(q, np.zeros(8)), float).ravel()
        J = np.array(cc.constraint_jacobian(q), float)
        _, lam, _ = min_norm_split(M, b, J, np.zeros(8), np.zeros(8), np.arange(8))
        z8 = np.zeros(8)
        _, w_root, w_other = (
            np.array(v, float).ravel() for v in cc.inverse_dynamics(q, z8, z8, lam)
        )
        for leg, ref in ((cc.root_leg, w_root), (cc.other_leg, w_other)):
            mine = hr.wrench_O(leg, np.asarray(wg[leg]).reshape(6, 1)).ravel()
            assert np.abs(mine - ref).max() < 1e-9


def test_swing_reports_and_limits_the_holding_grippers() -> None:
    """Swing N = 8 with the peel moment limited to 1 % above what the legs at rest need (the
    unconstrained optimum needs 8 % more on the way): the holding grippers' use is in the
    columns and the summary, the limit holds at every point, and the optimum pays for it
    (5.0536 J without, tests/data/regression_values)."""
    p = load_problem(SWING).with_overrides(horizon={"nodes": 8}, solver={"print_level": 0})
    rest = _swing_at_rest(make_stage(p), "q_start").values()
    limit = 1.01 * 50.0 * max(envelope_use(Grip(), w)["peel"][0] for w in rest)
    tight = p.with_overrides(robot={"grip": {"peel_moment": limit, "safety_factor": 1.0}})
    res = solve_problem(tight, verify=False)
    assert res.success and res.summary["grip"]["holds"]
    assert set(res.summary["grip"]["grippers"]) == {"leg1", "leg3"}
    assert any(r["strategy"].startswith("grip_rows/") for r in res.summary["solver_rounds"])
    # the iterations count both passes, as the rounds list them
    assert sum(r["iterations"] for r in res.summary["solver_rounds"]) == res.summary["iterations"]
    for k in (1, 3):
        assert res.columns[f"leg{k}_grip_peel"].max() <= 1 + 1e-6
    assert res.objective > 5.0536 * (1 + 1e-4)

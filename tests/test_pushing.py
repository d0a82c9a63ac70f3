"""The pushing stage (kamambare_ocp.stages.pushing): problem file, geometry, guess and small
solves with their re-simulation.

The small solves use N = 10 intervals of the paper's case with the full drive (gear-mesh loss
and Coulomb joint friction): the default formulation (minimal coordinates, the exact Coulomb law
and |i| by the chain's friction modes), the smoothed law reached by the friction continuation
(friction="smooth") and the full-coordinate form with set-valued friction modes
(PushingStage(coordinates="full", friction="coulomb")); the cross-check of the two
formulations and the guess-only checks use the smooth drive model (gear efficiency 1, no
Coulomb friction).
"""

from __future__ import annotations

import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from kamambare_ocp.closed_chain import TREE_ORDER
from kamambare_ocp.errors import UnreachableError
from kamambare_ocp.paper_example import P0, P1, hold_mesh, pushing_geometry
from kamambare_ocp.replay import replay as simulate_columns
from kamambare_ocp.replay.pushing import simulate_pushing
from kamambare_ocp.spec import load_problem
from kamambare_ocp.stages.pushing import (
    PushingStage,
    derive_foothold_yaw,
    derive_locked,
    derive_target_yaw,
    pushing_columns,
    pushing_energies,
    setup_pushing,
)
from kamambare_ocp.transcription import quadrature_weights
from kamambare_ocp.verification import loss_powers

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "pushing_stage.yaml"
SMALL = {
    "robot": {"motor": {"gear_efficiency": 1.0}, "friction": {"coulomb": 0.0}},
    "solver": {"print_level": 0, "max_iter": 400},
    "transcription": {"mesh": None},  # equal intervals at the small N (the file's mesh: N = 30)
}
FULL = {"solver": {"print_level": 0, "max_iter": 400}, "transcription": {"mesh": None}}


@pytest.fixture(scope="module")
def problem():
    return load_problem(PROBLEM)


@pytest.fixture(scope="module")
def geometry(robot):
    return pushing_geometry(robot)


# ------------------------------------------------------------------------------ problem file
def test_yaml_mesh_is_its_derivation(problem):
    """Table 3's 0.4 s intervals (N = 100) over the windows where the N = 100 optimum moves,
    0-2.8 s and 35.6-40 s; over the hold between, widths doubling from 0.4 s to at most 4 s."""
    assert problem.horizon.nodes == 30
    assert problem.transcription.mesh == tuple(hold_mesh(40.0))  # the same decimals
    h = 40.0 * np.diff(problem.transcription.mesh)
    t = 40.0 * np.asarray(problem.transcription.mesh[:-1])
    moving = (t < 2.8 - 1e-9) | (t >= 35.6 - 1e-9)
    np.testing.assert_allclose(h[moving], 0.4, atol=1e-10)
    assert h.max() <= 4.0 + 1e-10 and h.sum() == pytest.approx(40.0, abs=1e-10)
    assert np.all(h[1:] / h[:-1] <= 2 + 1e-9) and np.all(h[:-1] / h[1:] <= 2 + 1e-9)
    with pytest.raises(ValueError):
        hold_mesh(40.0, ((0.0, 30.0), (20.0, 40.0)))


def test_nodes_option_gives_equal_intervals(problem):
    """``--nodes N`` replaces the file's mesh (made for its own N) by N equal intervals."""
    from kamambare_ocp.cli import _overrides, build_parser

    args = build_parser().parse_args(["solve", str(PROBLEM), "--nodes", "12"])
    p = problem.with_overrides(**_overrides(args))
    assert p.horizon.nodes == 12 and p.transcription.mesh is None


def test_yaml_is_the_papers_case(problem):
    """Table 3 "Movement of the Platform" and section 5."""
    assert problem.stage == "pushing_stage"
    assert problem.horizon.duration == 40.0
    assert problem.limits.current_max == 3.5
    assert problem.limits.voltage_max == 12.0
    ps = problem.pushing_stage
    assert sorted(ps.clinging) == [1, 3]
    assert ps.clinging[1] == (0.0, 0.0)
    np.testing.assert_array_equal(ps.start, P0)
    np.testing.assert_array_equal(ps.target, P1)
    assert ps.passive_joints == (1,)
    assert sorted(ps.locked) == [2, 4]


def test_yaml_equals_derivation(robot, problem, geometry):
    """Every derived number of the problem file equals its derivation."""
    ps = problem.pushing_stage
    np.testing.assert_allclose(ps.clinging[3], geometry.footholds[3][:2], atol=1e-12)
    assert ps.start_yaw_deg == pytest.approx(math.degrees(geometry.yaw_start), abs=1e-12)
    assert ps.target_yaw_deg == pytest.approx(math.degrees(geometry.yaw_target), abs=1e-12)
    fh = {k: np.array([*v, 0.0]) for k, v in ps.clinging.items()}
    y1 = derive_target_yaw(robot, fh, P1, geometry.yaw_start)
    assert y1 == pytest.approx(geometry.yaw_target, abs=1e-9)
    fy = derive_foothold_yaw(robot, fh, P0, geometry.yaw_start, P1, geometry.yaw_target)
    for k, v in ps.foothold_yaw_deg.items():
        assert v == pytest.approx(math.degrees(fy[k]), abs=1e-9)
    locked = derive_locked(robot, [1, 3], P1, geometry.yaw_target, ps.locked_lift)
    for k, v in ps.locked.items():
        np.testing.assert_allclose(v, locked[k], atol=1e-9)


def test_setup_matches_geometry(problem, geometry):
    """The end configurations from the problem file equal paper_example's, except leg 3's
    tibia roll, shifted by its gripper yaw into the joint range."""
    st = setup_pushing(problem)
    for q, ref in ((st.q_start, geometry.q_start), (st.q_target, geometry.q_target)):
        np.testing.assert_allclose(q[:4], ref[1], atol=1e-9)
        np.testing.assert_allclose(q[4:7], ref[3][:3], atol=1e-9)
        shift = math.radians(problem.pushing_stage.foothold_yaw_deg[3])
        d = (q[7] - (ref[3][3] - shift) + math.pi) % (2 * math.pi) - math.pi
        assert abs(d) < 1e-9
        assert abs(q[7]) < math.radians(40.0)
    cc = st.chain
    for q, P, yaw in ((st.q_start, P0, geometry.yaw_start), (st.q_target, P1, geometry.yaw_target)):
        assert np.abs(np.array(cc.closure(q))).max() < 1e-12
        pos, y = cc.platform_pose(q)
        np.testing.assert_allclose(pos, P, atol=1e-9)
        assert y == pytest.approx(yaw, abs=1e-9)


def test_straight_line_is_not_a_coupler_path(robot, problem):
    """The mid-point of the straight line P(0) -> P(1) at constant height cannot be reached
    by the closed chain with the platform parallel (mobility 2: a coupler curve)."""
    fh = {k: np.array([*v, 0.0]) for k, v in problem.pushing_stage.clinging.items()}
    with pytest.raises(UnreachableError):
        derive_target_yaw(robot, fh, 0.5 * (P0 + P1), 0.0)


def test_guess_paths(problem):
    """Both guess paths close the loop, start and end at rest in the end configurations, and
    leg 3's tibia roll goes the short way round inside its range."""
    for strategy in ("constant_height", "lifted"):
        p = problem.with_overrides(horizon={"nodes": 6}, strategy={"guess": strategy}, **SMALL)
        ocp = PushingStage(p)
        cc = ocp.setup.chain
        t = ocp.grid.t
        ref = ocp.reference_motion(t)
        q, qd, qdd = ref["q"], ref["qd"], ref["qdd"]
        for k in range(len(t)):
            assert np.abs(np.array(cc.closure(q[:, k]))).max() < 1e-11
            J = np.array(cc.constraint_jacobian(q[:, k]))
            assert np.abs(J @ qd[:, k]).max() < 1e-10
            jd = np.array(cc.jdot_qd(q[:, k], qd[:, k])).ravel()
            assert np.abs(J @ qdd[:, k] + jd).max() < 1e-9
        np.testing.assert_allclose(q[:, 0], ocp.setup.q_start, atol=1e-12)
        np.testing.assert_allclose(q[:, -1], ocp.setup.q_target, atol=1e-9)
        assert np.abs(qd[:, [0, -1]]).max() < 1e-12
        assert np.all(np.abs(np.diff(q[7])) < 0.5)
        assert np.abs(q[7]).max() < math.pi
        z = [np.array(cc.kinematics(q[:, k])[0])[2, 3] for k in range(len(t))]
        if strategy == "constant_height":
            np.testing.assert_allclose(z, 0.231, atol=1e-9)
        else:
            assert max(z) > 0.3


# ------------------------------------------------------------------------------ small solves
@pytest.fixture(scope="module")
def solved(problem):
    """Minimal coordinates, smoothed friction by continuation."""
    p = problem.with_overrides(horizon={"nodes": 10}, strategy={"friction": "smooth"}, **FULL)
    ocp = PushingStage(p)
    sol = ocp.solve()
    return p, ocp, sol, ocp.columns(sol)


@pytest.fixture(scope="module")
def solved_exact(problem):
    """The default formulation: minimal coordinates, the exact Coulomb law by friction modes."""
    p = problem.with_overrides(horizon={"nodes": 10}, **FULL)
    ocp = PushingStage(p)
    sol = ocp.solve()
    return p, ocp, sol, ocp.columns(sol)


@pytest.fixture(scope="module")
def solved_full(problem):
    """The full-coordinate formulation (GGL closure) with set-valued Coulomb friction."""
    p = problem.with_overrides(horizon={"nodes": 10}, **FULL)
    ocp = PushingStage(
        p.with_overrides(strategy={"friction": "coulomb"}, pushing_stage={"coordinates": "full"})
    )
    sol = ocp.solve()
    return p, ocp, sol, ocp.columns(sol)


@pytest.fixture(params=["solved", "solved_exact", "solved_full"])
def each_solve(request):
    return request.getfixturevalue(request.param)


def test_solve_status_and_constraints(each_solve):
    p, ocp, sol, cols = each_solve
    assert sol.success, sol.status
    assert sol.max_constraint_violation < 1e-6
    assert cols["closure_residual"].max() < 1e-8
    lim = p.limits
    for m in ocp.motors():
        assert np.abs(cols[f"{m}_current"]).max() <= lim.current_max + 1e-6
        assert np.abs(cols[f"{m}_voltage"]).max() <= lim.voltage_max + 1e-6
    jl = ocp.robot.joint_limits.as_list()
    for name in ocp.setup.joint_names:
        lo, hi = jl[int(name[-1]) - 1]
        assert lo - 1e-7 <= cols[name].min() and cols[name].max() <= hi + 1e-7
    # at rest at both ends, in the end configurations
    q = np.array([cols[n] for n in ocp.setup.joint_names])
    np.testing.assert_allclose(q[:, 0], ocp.setup.q_start, atol=1e-7)
    np.testing.assert_allclose(q[:, -1], ocp.setup.q_target, atol=1e-7)
    rates = np.array([cols[f"{n}_rate"] for n in ocp.setup.joint_names])
    assert np.abs(rates[:, [0, -1]]).max() < 1e-7
    # the paper's average speed along y: 0.39 m in 40 s
    v = (cols["platform_y"][-1] - cols["platform_y"][0]) / cols["time"][-1]
    assert v == pytest.approx(0.39 / 40.0, abs=1e-8)
    # the platform stays parallel (rotated-frame Euler theta = pi/2, far from singular)
    np.testing.assert_allclose(cols["platform_theta"], math.pi / 2, atol=1e-8)


def test_passive_joints_carry_no_motor_torque(each_solve):
    """theta1 of both legs: no current, no voltage; the link torque is only the joint
    friction (smoothed sign, or the Coulomb sign sigma of the friction modes) and the rotor
    inertia of the unpowered motor."""
    _, ocp, sol, cols = each_solve
    drv = ocp.setup.drive
    f = ocp.robot.friction
    sig = ocp.split(sol).get("sigma")
    for leg in (1, 3):
        n = f"leg{leg}_theta1"
        assert n not in ocp.motors()
        assert np.all(cols[f"{n}_current"] == 0.0)
        assert np.all(cols[f"{n}_voltage"] == 0.0)
        qd, qdd = cols[f"{n}_rate"], cols[f"{n}_acc"]
        if sig is None:
            fr = np.array(ca.evalf(drv.friction_torque(ca.DM(qd)))).ravel()
        else:
            fr = f.coulomb * sig[ocp.setup.joint_names.index(n)] + f.viscous * qd
        np.testing.assert_allclose(
            cols[f"{n}_torque"], -fr - drv.reflected_inertia() * qdd, atol=1e-7
        )


def test_default_is_minimal_with_exact_friction(solved_exact):
    """The default solve: minimal coordinates, the exact law, seeded by the frictionless
    problem; its rounds add up."""
    _, ocp, sol, _ = solved_exact
    assert ocp.coordinates == "minimal" and ocp.friction == "coulomb"
    rounds = sol.stats["rounds"]
    assert rounds[0]["strategy"] == "frictionless_seed"
    assert sol.iterations == sum(r["iterations"] for r in rounds)


def test_smooth_friction_runs_the_continuation(solved):
    """``friction: smooth`` runs the friction continuation; its rounds add up."""
    _, ocp, sol, _ = solved
    assert ocp.coordinates == "minimal" and ocp.friction == "smooth"
    rounds = sol.stats["rounds"]
    assert [r["fraction"] for r in rounds] == [*ocp.continuation, 1.0]
    assert all(r["status"] == "Solve_Succeeded" for r in rounds)
    assert sol.iterations == sum(r["iterations"] for r in rounds)


def test_minimal_and_full_coordinates_agree(problem):
    """Cross-check of the two formulations of the closed chain on the frictionless drive: the
    same optimum to the discretisation difference at N = 10 (the full form's velocity
    correction gamma is O(h^k), not zero, on 4 s intervals): the objective, and the hanging
    pose where the chain waits at zero current (4-32 s); the final climb lasts two intervals
    and differs by centimetres between the two discretisations."""
    p = problem.with_overrides(horizon={"nodes": 10}, **SMALL)
    res = {}
    for c in ("minimal", "full"):
        ocp = PushingStage(p.with_overrides(pushing_stage={"coordinates": c}))
        sol = ocp.solve()
        assert sol.success, (c, sol.status)
        res[c] = (sol.objective, ocp.columns(sol))
    (j_m, c_m), (j_f, c_f) = res["minimal"], res["full"]
    assert j_m == pytest.approx(j_f, rel=0.01)
    hold = (c_m["time"] > 4.0) & (c_m["time"] < 32.0)
    for a in "xyz":
        assert np.abs(c_m[f"platform_{a}"] - c_f[f"platform_{a}"])[hold].max() < 1e-3


def test_wrench_columns_balance_gravity_at_rest(solved):
    """At the start of the guess (at rest, zero acceleration) the two gripper wrenches carry
    the robot's weight and its moment about the origin."""
    _, ocp, _, _ = solved
    cols = _guess_columns(ocp)
    rb = ocp.robot
    m = sum(b.mass for b in ocp.setup.chain.chain.bodies) + rb.links["L5"].mass
    g = np.array(rb.gravity())
    f = np.array([cols[f"leg1_wrench_f{a}"][0] + cols[f"leg3_wrench_f{a}"][0] for a in "xyz"])
    np.testing.assert_allclose(f + m * g, 0.0, atol=1e-9)
    # moments about O: the gripper wrenches at A1 = O and A3, gravity at the centre of mass
    w1 = np.array([cols[f"leg1_wrench_{a}"][0] for a in ("fx", "fy", "fz", "mx", "my", "mz")])
    w3 = np.array([cols[f"leg3_wrench_{a}"][0] for a in ("fx", "fy", "fz", "mx", "my", "mz")])
    A3 = ocp.setup.footholds[3]
    q0 = ocp.setup.q_start
    c5 = np.array([0.0, 0.0, rb.L["L5"] / 2])  # the welded gripper of leg 1
    n = w1[3:] + w3[3:] + np.cross(A3, w3[:3])
    com = _tree_com(ocp.setup.chain, q0)
    n += np.cross(com, (m - rb.links["L5"].mass) * g) + np.cross(c5, rb.links["L5"].mass * g)
    np.testing.assert_allclose(n, 0.0, atol=1e-9)


@pytest.fixture(params=["solved_exact", "solved_full"])
def each_coulomb(request):
    return request.getfixturevalue(request.param)


def test_coulomb_friction_law_holds(each_coulomb):
    """Every point obeys Coulomb's law with stiction: sigma = sgn(qd) where the joint moves,
    |sigma| <= 1 where it stands; the friction modes are consistent with the rates."""
    _, ocp, sol, _ = each_coulomb
    assert ocp.friction == "coulomb"
    assert sol.stats["friction_law_violation"] < 1e-9
    sp = ocp.split(sol)
    assert np.all(np.abs(sp["sigma"]) <= 1 + 1e-9)
    M = ocp.modes
    assert np.all(sp["qd"][M == 0] == pytest.approx(0.0, abs=1e-9))
    assert np.all(sp["qd"] * M >= -1e-9)
    assert sol.iterations == sum(r["iterations"] for r in sol.stats["rounds"])


#: the law of the losses each formulation's NLP solved (summary.json ``energy_law``)
LAWS = {
    "solved": ("tanh(qd/w)", "sqrt(i^2+eps^2)-eps"),
    "solved_exact": ("set-valued", "|i|"),
    "solved_full": ("set-valued", "sqrt(i^2+eps^2)-eps"),
}


@pytest.mark.parametrize("name", list(LAWS))
def test_losses_are_booked_under_the_law_the_nlp_solved(name, request):
    """The gear-mesh and friction losses of ``energies`` equal the CSV's rates and currents
    integrated under the recorded law, written out independently (verification.loss_powers:
    ``|qd|`` for the set-valued sign, ``|i|`` where the current signs are exact); the exact law
    books more gear loss than the smoothed one would on the same motion."""
    _, ocp, sol, cols = request.getfixturevalue(name)
    law = ocp.energy_law(sol)
    assert (law["friction_sign"], law["current_abs"]) == LAWS[name]
    e = ocp.energies(sol)
    mot = ocp.motors()
    i = np.array([cols[f"{m}_current"] for m in mot])
    qd = np.array([cols[f"{m}_rate"] for m in mot])
    w = quadrature_weights(ocp.grid)
    for term, power in loss_powers(ocp.robot, law, i, qd).items():
        assert e[term] == pytest.approx(float(power.sum(axis=0) @ w), rel=1e-12, abs=1e-12), term
    smoothed = {"friction_sign": "tanh(qd/w)", "current_abs": "sqrt(i^2+eps^2)-eps"}
    smooth_law = {**law, **smoothed}
    gear_smoothed = float(loss_powers(ocp.robot, smooth_law, i, qd)["gear_loss"].sum(axis=0) @ w)
    if name == "solved_exact":
        assert e["gear_loss"] > gear_smoothed * (1 + 1e-4)


def test_optimal_split_beats_pseudo_inverse(each_solve):
    _, ocp, sol, _ = each_solve
    b = ocp.baseline()
    assert b["objective"] >= sol.objective * (1 - 1e-6)
    assert b["saving_percent"] >= -1e-4
    e = ocp.energies(sol)
    assert e["copper"] == pytest.approx(sol.objective, rel=1e-9)


def test_simulation_of_the_solution_keeps_the_closure(each_solve):
    """Re-simulating the optimum's voltages keeps the loop closed over the whole stage.  Its
    drift from the optimum is large at N = 10 (4 s intervals); the paper's case at N = 100
    stays within millimetres (docs/closed_chain.md)."""
    p, ocp, _, cols = each_solve
    sim = simulate_columns(p, ocp.robot, cols)
    assert sim["max_closure_residual"] < 1e-6
    assert sim["failed_at"] is None and sim["simulated_until"] == pytest.approx(40.0)


def _tree_com(cc, q: np.ndarray) -> np.ndarray:
    """Centre of mass of the tree's bodies in {O} (from the tree frames)."""
    import casadi as ca

    from kamambare_ocp.dynamics import forward_kinematics_chain

    fr = forward_kinematics_chain(cc.chain, ca.DM(q[TREE_ORDER]))
    tot, mc = 0.0, np.zeros(3)
    for body, T in zip(cc.chain.bodies, fr[:-1], strict=True):
        Tw = cc.T_O_G @ np.array(ca.evalf(T), float)
        mc += body.mass * (Tw[:3, :3] @ body.com + Tw[:3, 3])
        tot += body.mass
    return mc / tot


def _guess_columns(ocp: PushingStage) -> dict[str, np.ndarray]:
    g = ocp.initial_guess()
    sp = ocp.split(g)
    return pushing_columns(
        ocp.setup, ocp.grid.t, sp["q"], sp["qd"], sp["qdd"], sp["i"], sp["V"], sp["lambda"]
    )


def test_simulation_follows_a_consistent_motion_and_converges(problem):
    """The guess is a dynamically consistent motion (inverse dynamics along the coupler path,
    minimum-norm currents): re-simulating its voltages over the first quarter of the stage
    stays on it, closer with finer grids (the voltages are piecewise linear between points).
    Over the whole 40 s the open-loop chain with passive hips drifts (docs/closed_chain.md)."""
    drift = []
    for n in (10, 20):
        p = problem.with_overrides(horizon={"nodes": n}, **SMALL)
        ocp = PushingStage(p)
        sim = simulate_pushing(p, ocp.robot, _guess_columns(ocp), until=10.0)
        assert sim["failed_at"] is None
        assert sim["max_closure_residual"] < 1e-8
        drift.append(sim["max_platform_drift"])
    assert drift[0] < 1e-3
    assert drift[1] < 0.5 * drift[0]


@pytest.mark.parametrize("coordinates", ["minimal", "full"])
def test_pseudo_inverse_constraints_equal_min_norm_split(problem, coordinates):
    """The KKT form of the minimum-norm split in the DAE (tau_a = S w with w a feasible
    velocity: J_c w = 0, or w = G alpha in minimal coordinates) holds on the guess built by
    closed_chain.min_norm_split, and the baseline of that path equals its cost."""
    p = problem.with_overrides(
        horizon={"nodes": 4}, pushing_stage={"torque_split": "pseudo_inverse"}, **SMALL
    )
    ocp = PushingStage(p.with_overrides(pushing_stage={"coordinates": coordinates}))
    g = ocp.initial_guess()
    for k in range(g.x.shape[1]):
        r = np.array(ocp.dae.alg(g.x[:, k], g.z[:, k], g.u[:, k], 0.0, *ocp.dae.args())).ravel()
        assert np.abs(r).max() < 1e-10
    sp = ocp.split(g)
    e = pushing_energies(ocp.setup, ocp.grid, sp["q"], sp["qd"], sp["qdd"], sp["i"], sp["V"])
    assert ocp.baseline()["objective"] == pytest.approx(e["copper"], rel=1e-9)

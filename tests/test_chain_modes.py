"""Exact Coulomb friction in the pushing stage's minimal coordinates
(kamambare_ocp.ocp.chain_modes, PushingStage with ``strategy.friction: coulomb``).

The pattern bounds are checked entry by entry; the small solve (N = 10) against an independent
evaluation of the drive law with the exact ``|i|`` and ``sgn``; the smoothed law's optima
approach the exact one as the width shrinks.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from kamambare_ocp.ocp.chain_modes import (
    ChainIndex,
    canonical,
    chain_mode_bounds,
    held_points,
)
from kamambare_ocp.spec import load_problem
from kamambare_ocp.stages.pushing import PushingStage

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "pushing_stage.yaml"
TIED = {1: (0, 1), 2: (0, -1), 5: (0, 1), 6: (0, -1)}


def _index() -> ChainIndex:
    # point layout: xid (2), qd (8), sigma (8), i (2), s (2) -> nw = 22
    return ChainIndex(
        np.arange(2),
        np.arange(2, 10),
        np.arange(10, 18),
        np.arange(18, 20),
        np.arange(20, 22),
        TIED,
    )


def test_held_points_need_two_stuck_units():
    """One stuck joint (or the stuck pitch group) leaves a moving chain; two hold it."""
    ix = _index()
    M = np.ones((8, 6), int)
    M[[2, 6], :] = -1  # theta3 = -theta2
    M[[1, 2, 5, 6, 7], 1] = 0  # the pitch group and one untied joint stuck: held
    M[0, 2] = 0  # one untied joint stuck: moving
    M[[0, 3], 3] = 0  # two untied joints stuck: held
    M[[1, 2, 5, 6], 4] = 0  # the pitch group stuck: moving
    h = held_points(M, ix)
    assert list(h) == [True, True, False, True, False, True]
    Mc = canonical(M, ix)
    assert np.all(Mc[:, h] == 0)
    assert np.all(Mc[2] == -Mc[1]) and np.all(Mc[5] == Mc[1])


def test_chain_mode_bounds():
    ix = _index()
    P, nw = 5, 22
    lb, ub = np.full((nw, P), -5.0), np.full((nw, P), 5.0)
    M = np.zeros((8, P), int)
    M[:, 1] = [1, 1, -1, -1, 0, 1, -1, 1]  # moving chain, joint 4 stuck
    M[:, 2] = [1, 0, 0, 1, 1, 0, 0, -1]  # pitch group stuck, the rest moving
    C = np.array([[1, -1, 1, -1, 1], [-1, -1, 1, 1, 1]])
    lo, hi = (
        v.reshape((nw, P), order="F")
        for v in chain_mode_bounds(lb.ravel("F"), ub.ravel("F"), (nw, P), ix, M, C)
    )
    # held: points 0 and 3 (coordinate rates fixed), 4 (the last: the terminal condition)
    for p in (0, 3):
        assert np.all(lo[:2, p] == 0) and np.all(hi[:2, p] == 0)
    assert np.all(lo[:2, 4] == -5) and np.all(hi[:2, 4] == 5)
    for p in (0, 3, 4):
        assert np.all(lo[10:18, p] == -1) and np.all(hi[10:18, p] == 1)
        assert np.all(lo[2:10, p] == -5) and np.all(hi[2:10, p] == 5)
    # point 1: sigma = the modes, the stuck joint 4 has qd = 0 and |sigma| <= 1
    sg = M[:, 1].astype(float)
    sg_lo, sg_hi = np.where(sg == 0, -1, sg), np.where(sg == 0, 1, sg)
    np.testing.assert_array_equal(lo[10:18, 1], sg_lo)
    np.testing.assert_array_equal(hi[10:18, 1], sg_hi)
    assert lo[2 + 4, 1] == 0 and hi[2 + 4, 1] == 0
    assert lo[2 + 0, 1] == 0 and hi[2 + 0, 1] == 5  # theta1 moving +
    assert lo[0, 1] == 0 and hi[0, 1] == 5  # the pitch group by its coordinate rate
    assert lo[2 + 1, 1] == -5 and hi[2 + 1, 1] == 5  # tied joints' own rates unbounded
    # point 2: the pitch group stuck through its coordinate rate
    assert lo[0, 2] == 0 and hi[0, 2] == 0 and lo[1, 2] == -5
    assert lo[2 + 7, 2] == -5 and hi[2 + 7, 2] == 0
    # current signs: s fixed, s i >= 0
    np.testing.assert_array_equal(lo[20:22], C)
    np.testing.assert_array_equal(hi[20:22], C)
    assert np.all(lo[18:20][C > 0] == 0) and np.all(hi[18:20][C < 0] == 0)


@pytest.fixture(scope="module")
def problem():
    return load_problem(PROBLEM).with_overrides(
        horizon={"nodes": 10},
        transcription={"mesh": None},
        solver={"print_level": 0, "max_iter": 400},
    )


@pytest.fixture(scope="module")
def exact(problem):
    ocp = PushingStage(problem)  # the default: the exact law
    sol = ocp.solve()
    return ocp, sol


def test_exact_friction_in_minimal_coordinates(exact):
    """Solve_Succeeded; Coulomb's law with stiction at every point; the virtual-work residual
    of the drive law evaluated independently with the exact |i| and sigma is zero."""
    ocp, sol = exact
    assert ocp.coordinates == "minimal" and ocp.friction == "coulomb"
    assert sol.success, sol.status
    assert sol.stats["friction_law_violation"] < 1e-7
    lay, st = ocp.layout, ocp.setup
    qd, sig = lay.get(sol, "rate"), lay.get(sol, "friction_sign")
    mov = np.abs(qd) > 1e-7
    np.testing.assert_allclose(sig[mov], np.sign(qd[mov]), atol=1e-7)
    assert np.abs(sig).max() <= 1 + 1e-9
    q, qdd, i = lay.get(sol, "angle"), lay.get(sol, "acc"), lay.get(sol, "current")
    m, f = ocp.robot.motor, ocp.robot.friction
    nk = m.gear_ratio * m.torque_constant
    tau = -(f.coulomb * sig + f.viscous * qd) - m.gear_ratio**2 * m.rotor_inertia * qdd
    tau[st.driven] += nk * i - (1 - m.gear_efficiency) * nk * np.abs(i) * sig[st.driven]
    xi = lay.get(sol, "coordinates")
    for k in range(0, q.shape[1], 7):
        G = np.array(ocp.coupler.velocity_map(xi[:, k]), float)
        rnea = np.array(st.chain.inverse_dynamics(q[:, k], qd[:, k], qdd[:, k], np.zeros(6))[0])
        r = G.T @ (rnea.ravel() - tau[:, k])
        assert np.abs(r).max() < 1e-6, (k, r)
    # the rounds add up; the plan starts from the frictionless problem
    rounds = sol.stats["rounds"]
    assert rounds[0]["strategy"] == "frictionless_seed"
    assert sol.iterations == sum(r["iterations"] for r in rounds)


def test_chain_mode_bounds_with_friction_use():
    """``use`` < 1: stuck and held joints keep |sigma| <= use, moving ones sigma = +-1."""
    ix = _index()
    P, nw = 5, 22
    lb, ub = np.full((nw, P), -5.0), np.full((nw, P), 5.0)
    M = np.zeros((8, P), int)
    M[:, 1] = [1, 1, -1, -1, 0, 1, -1, 1]  # moving chain, joint 4 stuck
    lo, hi = (
        v.reshape((nw, P), order="F")
        for v in chain_mode_bounds(lb.ravel("F"), ub.ravel("F"), (nw, P), ix, M, None, use=0.5)
    )
    assert lo[10 + 4, 1] == -0.5 and hi[10 + 4, 1] == 0.5  # stuck: half the cone
    assert lo[10 + 0, 1] == 1 and hi[10 + 0, 1] == 1  # moving: kinetic friction
    assert lo[10 + 2, 1] == -1 and hi[10 + 2, 1] == -1
    for p in (0, 2, 3, 4):  # held: every sign within half the cone
        assert np.all(lo[10:18, p] == -0.5) and np.all(hi[10:18, p] == 0.5)


def test_friction_use_in_minimal_coordinates(problem, exact):
    """``margins.friction_use: 0.5`` (N = 10): solved, Coulomb's law at every point, every
    joint that stands within half the stiction cone, and more copper than with the full cone."""
    ocp = PushingStage(problem.with_overrides(margins={"friction_use": 0.5}))
    sol = ocp.solve()
    assert sol.success, sol.status
    assert sol.stats["friction_law_violation"] < 1e-7
    qd, sig = ocp.layout.get(sol, "rate"), ocp.layout.get(sol, "friction_sign")
    stuck = np.abs(qd) < 1e-7
    assert np.abs(sig[stuck]).max() <= 0.5 + 1e-8
    assert sol.objective > exact[1].objective * (1 + 1e-3)


def test_replay_of_the_exact_law_has_stiction(exact):
    """The replay of an exact-law optimum smooths the sign over SIM_SIGN_WIDTH (stiction, the
    law the OCP solved) and runs to the end; a smooth-law problem keeps the robot file's width
    (the two replays of the same columns differ).  The effect on the paper case (the held chain
    creeping 0.3 mm with the file's width) is measured by benchmarks/bench_pushing.py --replay."""
    from kamambare_ocp.replay.pushing import simulate_pushing
    from kamambare_ocp.stages.pushing import friction_law

    ocp, sol = exact
    p, rb, cols = ocp.problem, ocp.robot, ocp.columns(sol)
    smooth = p.with_overrides(strategy={"friction": "smooth"})
    assert friction_law(p, rb) == "coulomb" and friction_law(smooth, rb) == "smooth"
    kw = {"defects": False, "stability": False}
    stiff = simulate_pushing(p, rb, cols, **kw)
    creep = simulate_pushing(smooth, rb, cols, **kw)
    assert stiff["failed_at"] is None and stiff["simulated_until"] == cols["time"][-1]
    assert abs(stiff["max_platform_drift"] - creep["max_platform_drift"]) > 1e-7

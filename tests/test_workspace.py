"""Workspaces (sections 2.5-2.7 of the paper) against the DH chain and a numerical IK.

Boundary points must meet their bound with equality; points 1e-6 m inside a boundary must have a
numerical IK solution (FK residual < 1e-9 m) and points 1e-6 m outside must not (the least
distance the numerical IK reaches stays > 0).  The numerical IK (Ipopt from a grid of seeds) is
independent of the closed forms it checks.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from kamambare_ocp import workspace as ws_mod
from kamambare_ocp.kinematics import LegKinematics
from kamambare_ocp.singularity import leg_planar_coordinates

OFFSET = 1e-6  # m, how far inside / outside the boundary the probe points are
FK_TOL = 1e-9  # m, IK residual that counts as a solution


def lengths(robot):
    L = robot.L
    return L["L1"], L["L2"], L["L3"], L["L4"] + L["L5"]


def mid_normal(curve):
    """Midpoint of a boundary piece and its unit normal (section coordinates)."""
    k = len(curve.t) // 2
    p = curve.points[k]
    d = curve.points[min(k + 1, len(curve.t) - 1)] - curve.points[max(k - 1, 0)]
    n = np.array([-d[1], d[0]])
    return p, n / np.linalg.norm(n)


def long_pieces(curves, min_len=0.01):
    out = []
    for c in curves:
        if np.linalg.norm(np.diff(c.points, axis=0), axis=1).sum() >= min_len:
            out.append(c)
    return out


def section_probes(curves, contains):
    """For every long boundary piece: the curve and its two probes ``(x, inside)``, the points
    OFFSET m inside and outside its midpoint (section coordinates), ``inside`` by ``contains``."""
    for c in long_pieces(curves):
        p, n = mid_normal(c)
        probes = []
        for sgn in (1.0, -1.0):
            x = p + sgn * OFFSET * n
            probes.append((x, bool(contains(x[:1], x[1:])[0])))
        yield c, probes


@pytest.fixture(scope="module")
def leg_ws(robot):
    return ws_mod.compute_leg_workspace(robot, 1, resolution=0.005)


@pytest.fixture(scope="module")
def leg_ws_free(robot):
    return ws_mod.compute_leg_workspace(robot, 2, resolution=0.01, use_joint_limits=False)


@pytest.fixture(scope="module")
def footholds(robot):
    """Legs 1 and 3 on the surface, 0.7 of the nominal coxa-femur reach beyond the hips."""
    L1, L2, L3, Lb4 = lengths(robot)
    rho = L2 + L3 * math.cos(math.asin((0.3 - Lb4) / L3))
    A = {}
    for leg in (1, 3):
        g = math.radians(robot.platform.corner_angle_deg[leg])
        A[leg] = np.array([(L1 + 0.7 * rho) * math.cos(g), (L1 + 0.7 * rho) * math.sin(g), 0.0])
    return A


@pytest.fixture(scope="module")
def plat_ws(robot, footholds):
    return ws_mod.compute_platform_workspace(robot, footholds, resolution=0.03)


# ---------------------------------------------------------------------------------------------
# leg in the air
# ---------------------------------------------------------------------------------------------
def test_leg_boundary_meets_bounds_with_equality(leg_ws, leg_ws_free, record_error):
    for ws in (leg_ws, leg_ws_free):
        assert ws.section_curves
        for c in ws.section_curves + ws.folded_curves:
            res = ws.bound_residual(c)
            record_error("leg boundary: bound residual (m or rad)", res.max())
            assert res.max() < 1e-9, c.kind
            circle = np.abs(np.linalg.norm(c.points - c.center, axis=1) - c.radius)
            assert circle.max() < 1e-12
            gaps = np.linalg.norm(np.diff(c.points, axis=0), axis=1)
            assert gaps.max() <= ws.resolution * (1 + 1e-9)


def test_leg_boundary_kinds(leg_ws, leg_ws_free, robot):
    kinds = {c.kind.split(" (")[0] for c in leg_ws.section_curves}
    assert {"theta2 = min", "theta2 = max", "theta3 = min", "theta3 = max"} <= kinds
    assert "theta3 = -pi/2" in kinds  # folded knee: the singular arc inside the joint range
    free = {c.kind for c in leg_ws_free.section_curves}
    assert free == {"theta3 = +pi/2 (stretched knee)", "theta3 = -pi/2 (folded knee)"}
    _, L2, L3, Lb4 = lengths(robot)
    e = leg_ws_free.extents()
    assert abs(e["rho_max"] - (L2 + L3 + Lb4)) < 1e-12
    assert abs(e["zeta_max"] - (L3 + Lb4)) < 1e-6


def test_leg_inside_outside_numerical_ik(robot, leg_ws, record_error):
    """theta1 = 0 keeps the probe in one sector (the other sign of rho needs |theta1| = pi)."""
    ik = ws_mod.leg_air_ik(robot, 1)
    seeds = ws_mod.leg_air_ik_seeds(robot, per_joint=3)
    for c, probes in section_probes(leg_ws.section_curves, leg_ws.contains_section):
        for x, inside in probes:
            target = leg_ws.from_section(x[0], x[1], 0.0)
            assert bool(leg_ws.contains(target[None])[0]) == inside
            q, res = ik.solve(target, seeds, stop_below=1e-12 if inside else 0.0)
            if inside:
                record_error("leg IK residual just inside", res)
                assert res < FK_TOL, c.kind
                fk = np.array(LegKinematics(robot, 1).fk_air(np.r_[q, 0.0])[1]).ravel()
                assert np.linalg.norm(fk - target) < FK_TOL
                assert np.all(q >= ws_mod.leg_air_ik(robot, 1).lb - 1e-15)
            else:
                assert res > 0.3 * OFFSET, c.kind
        # one of the two probes is inside, the other outside
        assert probes[0][1] != probes[1][1]


def test_leg_free_inside_outside_numerical_ik(robot, leg_ws_free):
    ik = ws_mod.leg_air_ik(robot, 2, use_joint_limits=False)
    seeds = ws_mod.leg_air_ik_seeds(robot, use_joint_limits=False, per_joint=2)
    seeds = np.vstack([seeds, seeds + [0.0, 2.0, 0.0], seeds + [0.0, 0.0, -2.0]])
    for c, probes in section_probes(leg_ws_free.folded_curves, leg_ws_free.contains_folded):
        for x, inside in probes:
            target = leg_ws_free.from_section(x[0], x[1], 0.3)
            q, res = ik.solve(target, seeds, stop_below=1e-12 if inside else 0.0)
            assert (res < FK_TOL) == inside, (c.kind, res)
            if not inside:
                assert res > 0.3 * OFFSET


def test_membership_agrees_with_fk(robot, leg_ws, rng):
    kin = LegKinematics(robot, 1)
    lim = np.array(robot.joint_limits.as_list())
    q = rng.uniform(lim[:, 0], lim[:, 1], (300, 4))
    tips = np.array([np.array(kin.fk_air(x)[1]).ravel() for x in q])
    assert leg_ws.contains(tips, tol=1e-12).all()
    rho, zeta = leg_planar_coordinates(robot, q)
    assert leg_ws.contains_section(rho, zeta, tol=1e-12).all()
    # joint angles out of range give points outside only sometimes; the far field never
    assert not leg_ws.contains(np.array([[2.0, 0.0, 0.0], [0.0, 0.0, 1.5]])).any()


def test_eq28_corrected_and_paper_eq28_eq34(robot, leg_ws_free, rng):
    """Eq. 28 corrected = the unlimited folded section; eq. 28 as printed is empty; eq. 34 is
    violated by reachable tips near the hip axis."""
    r = rng.uniform(0, 0.9, 4000)
    z = rng.uniform(-0.8, 0.8, 4000)
    corr = ws_mod.eq28_corrected(robot, r, z)
    assert np.array_equal(corr, leg_ws_free.contains_folded(r, z))
    assert corr.sum() > 1000
    assert not ws_mod.paper_eq28(robot, r, z).any()
    # eq. 34 counterexample: a tip 0.02 m from the hip axis, reachable within the joint ranges
    _, L2, _, _ = lengths(robot)
    target_E = np.array([-0.02, 0.0, -0.35])
    ws = ws_mod.compute_leg_workspace(robot, 1, resolution=0.05)
    target = ws.from_section(0.02, -0.35, 0.0)
    assert ws.contains(target[None])[0]
    assert not ws_mod.paper_eq34(robot, np.hypot(*target_E[:2]))
    ik = ws_mod.leg_air_ik(robot, 1)
    _, res = ik.solve(target, ws_mod.leg_air_ik_seeds(robot), stop_below=1e-12)
    assert res < FK_TOL
    assert 0.02 < L2


def test_leg_save(tmp_path, leg_ws):
    paths = leg_ws.save(tmp_path / "leg")
    assert [p.name for p in paths] == [
        "leg1_workspace.npz",
        "leg1_section_boundary.csv",
        "leg1_folded_boundary.csv",
    ]
    data = np.load(paths[0])
    n = sum(len(c.t) for c in leg_ws.section_curves)
    assert data["section_points"].shape == (n, 2)
    assert len(paths[1].read_text().splitlines()) == n + 1


# ---------------------------------------------------------------------------------------------
# platform
# ---------------------------------------------------------------------------------------------
def test_knee_sphere_bounds_eq16_17(robot, rng):
    """Corrected eqs. 16-17 hold for every q at fixed theta1; equality at theta2 = 0 / pi; the
    printed forms fail once L2 + L1 c1 < 0 (theta1 = 115 deg, inside the joint range).  Eq. 13
    (horizontal distance from the knee axis >= L1 |s1|) holds."""
    L1, L2, L3, Lb4 = lengths(robot)
    kin = LegKinematics(robot, 1)
    for th1 in (0.3, 1.0, math.radians(115.0)):
        lo, hi = ws_mod.knee_sphere_bounds(robot, th1)
        q = rng.uniform(-math.pi, math.pi, (50, 4))
        q[:, 0] = th1
        for x in q:
            P = np.array(kin.fk_clinging(x, np.zeros(3), 0))[:3, 3]
            d = np.linalg.norm(P - [0, 0, Lb4])
            assert lo - 1e-12 <= d <= hi + 1e-12
            assert np.hypot(P[0], P[1]) >= L1 * abs(math.sin(th1)) - 1e-12  # eq. 13
        ds = []
        for t2 in (0.0, math.pi):
            P = np.array(kin.fk_clinging([th1, t2, 0.4, 0.1], np.zeros(3), 0))[:3, 3]
            ds.append(np.linalg.norm(P - [0, 0, Lb4]))
        assert abs(max(ds) - hi) < 1e-12 and abs(min(ds) - lo) < 1e-12
    pmin2, pmax2 = ws_mod.paper_eq16_17(robot, math.radians(115.0))
    lo, hi = ws_mod.knee_sphere_bounds(robot, math.radians(115.0))
    assert hi**2 > pmax2 + 1e-3  # a reachable point beyond the printed eq. 16
    assert abs(hi**2 - pmin2) < 1e-12 and abs(lo**2 - pmax2) < 1e-12  # 16 and 17 swapped
    for th1 in (0.0, 0.8):
        pmin2, pmax2 = ws_mod.paper_eq16_17(robot, th1)
        lo, hi = ws_mod.knee_sphere_bounds(robot, th1)
        assert abs(lo**2 - pmin2) < 1e-12 and abs(hi**2 - pmax2) < 1e-12


def test_platform_leg_section_bounds(plat_ws, record_error):
    sec = plat_ws.leg_sections[1]
    kinds = {c.joint for c in sec.curves}
    assert kinds == {"theta1", "theta3"}
    for c in sec.curves:
        res = plat_ws.section_bound_residual(c)
        record_error("platform leg section: bound residual", res.max())
        assert res.max() < 1e-12, c.kind


def test_platform_leg_inside_outside_numerical_ik(robot, plat_ws, footholds, record_error):
    leg = 1
    A = footholds[leg]
    ik = ws_mod.platform_leg_ik(robot, leg)
    seeds = ws_mod.seed_grid(robot.joint_limits.as_list(), 2)
    kin = LegKinematics(robot, leg)
    for c in long_pieces(plat_ws.leg_sections[leg].curves):
        p, n = mid_normal(c)
        for sgn in (1.0, -1.0):
            x = p + sgn * OFFSET * n
            P = A + np.array([x[0] * math.cos(0.7), x[0] * math.sin(0.7), x[1]])
            inside = bool(plat_ws.contains_leg(leg, P[None])[0])
            q, res = ik.solve(np.r_[P, A], seeds, stop_below=1e-12 if inside else 0.0)
            if inside:
                T = np.array(kin.fk_clinging(q, A, 0))
                record_error("platform leg IK residual just inside", res)
                assert np.linalg.norm(T[:3, 3] - P) < FK_TOL and abs(T[2, 2] - 1) < FK_TOL
            else:
                assert res > 0.1 * OFFSET, c.kind


def test_platform_slices(robot, plat_ws, footholds, record_error):
    """Eq. 35: slice boundaries on the recomputed bounds; probes decided by the legs' IK."""
    assert plat_ws.slices
    iks = {leg: ws_mod.platform_leg_ik(robot, leg) for leg in footholds}
    seeds = ws_mod.seed_grid(robot.joint_limits.as_list(), 2)
    checked = 0
    for sl in plat_ws.slices[:: max(1, len(plat_ws.slices) // 4)]:
        for c in sl.curves:
            res = plat_ws.slice_bound_residual(sl, c)
            record_error("platform slice: bound residual", res.max())
            assert res.max() < 1e-12
            p, n = mid_normal(c)
            leg = int(c.kind.split(":")[0].split()[1])
            for sgn in (1.0, -1.0):
                P = np.r_[p + sgn * OFFSET * n, sl.z]
                inside = bool(plat_ws.contains(P[None])[0])
                if inside:
                    for other in footholds:
                        _, r = iks[other].solve(np.r_[P, footholds[other]], seeds, 1e-12)
                        assert r < FK_TOL
                else:
                    _, r = iks[leg].solve(np.r_[P, footholds[leg]], seeds, 0.0)
                    assert r > 0.1 * OFFSET
            checked += 1
    assert checked >= 4


def test_closed_chain_points_close_the_loop(robot, plat_ws, footholds, record_error):
    assert plat_ws.closed_chain
    kins = {leg: LegKinematics(robot, leg) for leg in footholds}
    P = plat_ws.closed_chain_points()
    assert plat_ws.contains(P, tol=1e-9).all()  # the rigid chain lies inside eq. 35's set
    worst = 0.0
    for c in plat_ws.closed_chain[::3]:
        for i in range(0, len(c.u), max(1, len(c.u) // 5)):
            Ts = [
                np.array(kins[leg].fk_clinging(c.q_by_leg[leg][i], footholds[leg], 0))
                for leg in footholds
            ]
            for T in Ts:
                worst = max(worst, np.abs(T[:3, 3] - c.points[i]).max())
                worst = max(worst, np.abs(T[:3, :3] - Ts[0][:3, :3]).max(), abs(T[2, 2] - 1.0))
            lim = np.array(robot.joint_limits.as_list())
            for leg in footholds:
                q = c.q_by_leg[leg][i]
                assert np.all(q >= lim[:, 0] - 1e-12) and np.all(q <= lim[:, 1] + 1e-12)
    assert record_error("closed chain: FK residual", worst) < FK_TOL


def test_platform_save_and_validation(tmp_path, robot, plat_ws, footholds):
    paths = plat_ws.save(tmp_path / "plat")
    names = [p.name for p in paths]
    assert names[0] == "platform_workspace.npz"
    assert {"platform_slices.csv", "platform_closed_chain.csv"} <= set(names)
    data = np.load(paths[0])
    assert data["footholds"].shape == (2, 3)
    assert data["closed_chain"].shape[1] == 9 + 8
    with pytest.raises(ValueError):
        ws_mod.compute_platform_workspace(robot, footholds, resolution=0.0)
    with pytest.raises(ValueError):
        ws_mod.compute_platform_workspace(robot, {7: np.zeros(3)})
    with pytest.raises(ValueError):
        ws_mod.compute_leg_workspace(robot, 1, resolution=-1.0)


def test_plots(tmp_path, leg_ws, plat_ws, robot, footholds):
    from kamambare_ocp import plots_workspace as pw
    from kamambare_ocp.singularity import (
        closed_chain_singularity_measures,
        leg_singularity_measures,
    )

    out = [
        pw.plot_leg_workspace_section(leg_ws, tmp_path / "a.png"),
        pw.plot_leg_workspace_3d(leg_ws, tmp_path / "b.png", n_theta1=9),
        pw.plot_platform_workspace(plat_ws, tmp_path / "c.png"),
        pw.plot_platform_slices(plat_ws, tmp_path / "d.png", n_slices=2),
    ]
    q = np.column_stack([np.linspace(-1, 1, 20), np.linspace(0, 1, 20), np.zeros(20), np.zeros(20)])
    out.append(
        pw.plot_leg_singularity_measures(leg_singularity_measures(robot, 1, q), tmp_path / "e.png")
    )
    c = plat_ws.closed_chain[0]
    m = closed_chain_singularity_measures(robot, (1, 3), c.q_by_leg, footholds)
    out.append(
        pw.plot_closed_chain_singularity_measures(m, tmp_path / "f.png", t=np.arange(len(c.u)))
    )
    for p in out:
        assert p.exists() and p.stat().st_size > 1000

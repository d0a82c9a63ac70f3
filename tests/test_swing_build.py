"""The swing's build: the rest pose cached by the digest of its NLP, and the stage moved onto
another mesh (mesh refinement) reusing its model, rows and compiled functions.

* ``rest_pose``: a second build of the same problem reads the pose from the cache (this
  process, then the disk), bit-identical to the solved one; another problem has another key.
* ``SwingStage.on_mesh``: the NLP on the new mesh has the rows and values of a stage built
  from scratch on that mesh (the same selection), shares its per-point functions with the
  old NLP, and solves to the same optimum.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import kamambare_ocp.stages.swing_guess as sg
from kamambare_ocp.spec import load_problem
from kamambare_ocp.stages import make_stage

ROOT = Path(__file__).resolve().parents[1]


def _problem(nodes: int = 10, **changes):  # noqa: ANN003, ANN202
    p = load_problem(ROOT / "problems" / "leg_on_air.yaml")
    return p.with_overrides(horizon={"nodes": nodes}, solver={"print_level": 0}, **changes)


def test_rest_pose_is_cached_by_its_nlp(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("KAMAMBARE_OCP_CACHE", str(tmp_path))
    monkeypatch.setattr(sg, "_REST", {})
    calls = []
    solve = sg._solve_rest
    monkeypatch.setattr(sg, "_solve_rest", lambda *a: calls.append(1) or solve(*a))
    q1 = make_stage(_problem()).guesser.rest_pose()
    files = list((tmp_path / "rest_pose").glob("*.json"))
    assert len(calls) == 1 and len(files) == 1
    sg._REST.clear()  # a new process: from the disk
    q2 = make_stage(_problem(nodes=12)).guesser.rest_pose()  # the grid is not in the key
    assert len(calls) == 1 and np.array_equal(q1, q2)
    moved = {"leg_on_air": {"clearance": {"surface": 0.025}}}
    make_stage(_problem(**moved)).guesser.rest_pose()
    assert len(calls) == 2 and len(list((tmp_path / "rest_pose").glob("*.json"))) == 2
    files[0].write_text("not json")  # a damaged entry is solved again, never trusted
    sg._REST.clear()
    q3 = make_stage(_problem()).guesser.rest_pose()
    assert len(calls) == 3 and np.array_equal(q1, q3)


def test_stage_on_another_mesh_equals_a_fresh_build() -> None:
    old = make_stage(_problem())
    mesh = np.r_[0.0, 0.02, 0.05, np.linspace(0.1, 0.9, 9), 0.95, 1.0]
    new = old.on_mesh(mesh)
    fresh = make_stage(
        _problem(nodes=len(mesh) - 1, transcription={"mesh": [float(v) for v in mesh]})
    )
    assert fresh.selection == old.selection  # (else the fresh NLP would differ in its rows)
    assert new.grid.intervals == 13 and np.allclose(new.grid.mesh, mesh, rtol=0, atol=1e-15)
    assert new.nlp.point_functions is old.nlp.point_functions
    assert new.problem.horizon.nodes == 13 and old.grid.intervals == 10
    w = fresh.nlp.pack(fresh.initial_guess())
    np.testing.assert_array_equal(new.nlp.pack(new.initial_guess()), w)
    g_new = np.array(new.nlp._g_fn(w, new.nlp.p_value)).ravel()
    g_fresh = np.array(fresh.nlp._g_fn(w, fresh.nlp.p_value)).ravel()
    np.testing.assert_allclose(g_new, g_fresh, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(new.nlp.lbx, fresh.nlp.lbx)
    a, b = new.solve(), fresh.solve()
    assert a.success and b.success
    assert a.iterations == b.iterations and a.objective == pytest.approx(b.objective, rel=1e-12)


def test_modified_dh_written_out_equals_the_product_of_its_four_transforms() -> None:
    """``spatial.dh_modified`` with a numeric DH row (the robot's) writes the transform out
    entry by entry: the same values, to the last bit, as ``RotX TransX RotZ TransZ`` (the
    general product it keeps for symbolic rows), for a symbolic and a numeric angle."""
    import math

    import casadi as ca
    import numpy as np

    from kamambare_ocp.spatial import dh_modified, hx, hz, tx, tz

    th = ca.SX.sym("theta")
    for alpha, a, d in ((0.3, 0.1, 0.05), (math.pi / 2, 0.0, 0.2), (-math.pi / 2, 0.13, 0.0)):
        new = ca.Function("new", [th], [dh_modified(alpha, a, th, d)])
        old = ca.Function("old", [th], [hx(alpha) @ tx(a) @ hz(th) @ tz(d)])
        for v in (0.0, 0.7, -2.1, 1e-3):
            np.testing.assert_array_equal(np.array(new(v)), np.array(old(v)))
        np.testing.assert_array_equal(
            np.array(ca.DM(dh_modified(alpha, a, 0.4, d))), np.array(old(0.4))
        )
    alpha = ca.SX.sym("alpha")  # a symbolic row: the general product
    f = ca.Function("sym", [alpha, th], [dh_modified(alpha, 0.1, th, 0.05)])
    ref = np.array(ca.DM(hx(0.3) @ tx(0.1) @ hz(0.7) @ tz(0.05)))
    np.testing.assert_array_equal(np.array(f(0.3, 0.7)), ref)


def test_swing_solves_with_mumps_workspace_at_twice_its_estimate() -> None:
    """With Coulomb friction the swing's Ipopt runs MUMPS with AMD and no matching and its
    workspace at twice MUMPS's estimate (``mumps_mem_percent`` 100, Ipopt's default 1000:
    4-12 % less CPU on the paper's refinement path, the same iterations; docs/performance.md);
    the problem's own solver settings stay."""
    stage = make_stage(load_problem(ROOT / "problems" / "leg_on_air.yaml").with_overrides(
        horizon={"nodes": 4}, solver={"print_level": 0}))  # fmt: skip
    opts = stage.nlp.options
    assert opts["mumps_mem_percent"] == 100
    assert opts["mumps_pivot_order"] == 0 and opts["mumps_permuting_scaling"] == 0
    assert opts["tol"] == stage.problem.solver.tol

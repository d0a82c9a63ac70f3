"""The OCP core: the builder's named blocks and layout, NLP parameters, and strategies that
change a problem without rebuilding its NLP."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from kamambare_ocp.ocp.builder import OCPBuilder
from kamambare_ocp.ocp.strategies import Continuation, Plan, Solve, SolveContext, run_plan
from kamambare_ocp.spec import load_problem
from kamambare_ocp.stages import make_stage, registered
from kamambare_ocp.transcription import CollocationNLP, make_grid

ROOT = Path(__file__).resolve().parents[1]


def _cart(builder: OCPBuilder) -> OCPBuilder:
    """A damped cart ``x'' = u - c x'`` from 0 to 1 in 1 s at rest, cost ``int u^2``; ``c`` an
    NLP parameter."""
    b = builder
    x = b.state("position", ["x"], lb=-5, ub=5)
    v = b.state("velocity", ["v"], lb=-10, ub=10)
    a = b.algebraic("acc", ["a"], lb=-100, ub=100)
    u = b.control("force", ["u"], lb=-50, ub=50, scale=2.0)
    c = b.parameter("damping", 0.0)
    b.ode("position", v)
    b.ode("velocity", a)
    b.residual("newton", a - (u - c * v))
    b.path("speed_limit", v, -3.0, 3.0)
    b.fix_initial("position", 0.0)
    b.fix_initial("velocity", 0.0)
    b.terminal("position", x - 1.0)
    b.terminal("velocity", v)
    b.objective(u**2)
    return b


def _nlp() -> tuple[CollocationNLP, object]:
    dae, bnd, layout = _cart(OCPBuilder()).build()
    nlp = CollocationNLP(dae, bnd, make_grid("radau", 3, 10, 1.0), solver_options={"tol": 1e-10})
    return nlp, layout


def test_layout_names_every_block() -> None:
    dae, bnd, lay = _cart(OCPBuilder()).build()
    assert dae.x_names == ("x", "v") and dae.z_names == ("a",) and dae.u_names == ("u",)
    assert dae.p_names == ("damping",)
    assert list(lay.point_index("force")) == [3] and list(lay.point_index("acc")) == [2]
    assert lay.row_blocks["newton"].group == "residual"
    assert lay.row_blocks["speed_limit"].size == 1
    with pytest.raises(KeyError, match="no block 'speed'"):
        lay.block("speed")
    g = lay.guess({"position": np.linspace(0, 1, 5), "force": 2.0}, 5)
    assert np.allclose(lay.get(g, "position"), np.linspace(0, 1, 5)[None])
    assert np.allclose(lay.unpack(g)["force"], 2.0) and np.allclose(lay.unpack(g)["velocity"], 0)
    assert np.isnan(bnd.x0_fixed).sum() == 0 and bnd.terminal is not None
    # the algebraic rows are named after their blocks (a block of several rows: name[k])
    assert dae.alg_names == ("newton",)
    b = _cart(OCPBuilder())
    b.residual("pair", ca.vertcat(b.symbol("acc"), b.symbol("acc")))
    assert b.build()[0].alg_names == ("newton", "pair[0]", "pair[1]")


def test_collocation_error_names_its_rows() -> None:
    """The estimate's report names the state and algebraic row that reach each maximum."""
    from kamambare_ocp.transcription import collocation_errors

    nlp, lay = _nlp()
    sol = nlp.solve(lay.guess({}, nlp.grid.points))
    det = collocation_errors(nlp.dae, sol).as_dict()
    assert det["ode"]["row"] in ("x", "v") and det["algebraic"]["row"] == "newton"


def test_a_builder_refuses_an_incomplete_problem() -> None:
    b = OCPBuilder()
    b.state("x", 1)
    b.objective(ca.SX(0))
    with pytest.raises(ValueError, match="without ode"):
        b.build()
    with pytest.raises(ValueError, match="declared twice"):
        b.state("x", 1)


def test_solution_matches_the_closed_form_and_unpacks_by_name() -> None:
    """Without damping the optimum is ``u = 6 - 12 t`` (cost 12)."""
    nlp, lay = _nlp()
    g = lay.guess({}, nlp.grid.points)
    sol = nlp.solve(g)
    assert sol.success
    u = lay.unpack(sol)["force"][0]
    t = nlp.grid.t
    assert np.abs(u[1:] - (6 - 12 * t[1:])).max() < 1e-6
    assert sol.objective == pytest.approx(12.0, rel=1e-8)


def test_a_parameter_changes_the_optimum_without_a_rebuild() -> None:
    nlp, lay = _nlp()
    g = lay.guess({}, nlp.grid.points)
    built = CollocationNLP.constructions
    j0 = nlp.solve(g).objective
    nlp.set_parameter("damping", 2.0)
    s1 = nlp.solve(g)
    assert CollocationNLP.constructions == built
    assert s1.success and s1.objective > j0 + 1.0
    assert np.array_equal(s1.p, [2.0])
    with pytest.raises(KeyError, match="no NLP parameter"):
        nlp.set_parameter("mass", 1.0)


def test_bounds_are_edited_by_name() -> None:
    nlp, lay = _nlp()
    lay.set_bounds(nlp.lbx, nlp.ubx, "force", lb=-1.0, ub=1.0)
    view = lay.bounds_view(nlp.ubx, nlp.grid.points)
    assert np.allclose(view[lay.point_index("force")], 1.0 / 2.0)  # scaled by the block's 2
    sol = nlp.solve(lay.guess({}, nlp.grid.points))
    assert not sol.success or np.abs(lay.get(sol, "force")).max() <= 1 + 1e-6


def test_continuation_rounds_build_no_nlp() -> None:
    """A continuation over an NLP parameter: one NLP, a round per fraction, each recorded."""
    nlp, lay = _nlp()
    ctx = SolveContext(nlp, lay)
    built = CollocationNLP.constructions
    sol = run_plan(
        ctx, Plan(Continuation("damping", (0.0, 0.5)), [], 1), lay.guess({}, nlp.grid.points)
    )
    assert CollocationNLP.constructions == built
    assert [r["fraction"] for r in sol.stats["rounds"]] == [0.0, 0.5, 1.0]
    assert sol.iterations == sum(r["iterations"] for r in sol.stats["rounds"])
    assert nlp.parameter("damping") == 1.0
    ref = SolveContext(nlp, lay)
    direct = run_plan(ref, Plan(Solve(), [], 1), lay.guess({}, nlp.grid.points))
    assert sol.objective == pytest.approx(direct.objective, rel=1e-7)


def test_registry_knows_both_stages() -> None:
    assert {"leg_on_air", "pushing_stage"} <= set(registered())


def test_friction_mode_rounds_build_no_nlp() -> None:
    """The swing's friction-mode rounds edit bounds of one NLP (screening off, so nothing is
    added to it)."""
    p = load_problem(ROOT / "problems" / "leg_on_air.yaml").with_overrides(
        horizon={"nodes": 8}, solver={"print_level": 0}, strategy={"screening": False}
    )
    stage = make_stage(p)
    built = CollocationNLP.constructions
    sol = stage.solve()
    assert sol.success
    assert len(sol.stats["rounds"]) >= 2  # the paper's case changes modes at least once
    assert CollocationNLP.constructions == built


def test_pushing_continuation_builds_one_nlp() -> None:
    p = load_problem(ROOT / "problems" / "pushing_stage.yaml").with_overrides(
        horizon={"nodes": 4},
        transcription={"mesh": None},
        solver={"print_level": 0, "max_iter": 300},
        strategy={"friction": "smooth"},
    )
    built = CollocationNLP.constructions
    stage = make_stage(p)
    sol = stage.solve()
    assert CollocationNLP.constructions == built + 1
    assert [r["fraction"] for r in sol.stats["rounds"]][-1] == 1.0
    assert stage.nlp.parameter("friction_scale") == 1.0

"""The stage-form NLP (kamambare_ocp.stage_form) is the collocation NLP reordered: Ipopt solves
it to the same optimum as the collocation NLP (the swing on the air, N = 6)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from kamambare_ocp.spec import load_problem
from kamambare_ocp.stage_form import StageFormNLP
from kamambare_ocp.stages import make_stage

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "leg_on_air.yaml"


def test_stage_form_solves_the_same_nlp():
    p = load_problem(PROBLEM).with_overrides(
        horizon={"nodes": 6}, solver={"print_level": 0}, strategy={"friction": "smooth"}
    )
    stage = make_stage(p)
    nlp = stage.nlp
    guess = stage.initial_guess()
    ref = nlp.solve(guess)
    sf = StageFormNLP(nlp, "ipopt")
    # the stage vector holds every point-major variable, the nodes after the first twice
    perm = sf._perm
    assert np.array_equal(np.unique(perm), np.arange(nlp.lbx.size))
    assert perm.size == nlp.lbx.size + nlp.grid.intervals * nlp.dae.nx
    sol = sf.solve(guess)
    assert ref.success and sol.success, (ref.status, sol.status)
    assert sol.objective == pytest.approx(ref.objective, rel=1e-6)
    np.testing.assert_allclose(sol.x, ref.x, atol=1e-5)

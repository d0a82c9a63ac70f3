"""The swing NLP's derivative structure grows linearly with the mesh: every constraint row
couples the variables of one interval (its points and the boundary point before it), the
Hessian of the Lagrangian is block diagonal over the points, and the nonzeros per interval
do not depend on N.  That is what makes a linear cost per iteration possible (with a fill-
reducing ordering: the swing's MUMPS options, ``SwingStage.fast_ordering``,
docs/performance.md)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kamambare_ocp.mesh import uniform_mesh
from kamambare_ocp.spec import load_problem
from kamambare_ocp.stages import make_stage
from kamambare_ocp.stages.swing import MUMPS_OPTIONS

ROOT = Path(__file__).resolve().parents[1]


def _swing(N: int):  # noqa: ANN202
    p = load_problem(ROOT / "problems" / "leg_on_air.yaml").with_overrides(
        horizon={"nodes": N},
        transcription={"mesh": [float(v) for v in uniform_mesh(N)]},
        solver={"print_level": 0},
    )
    return make_stage(p)


def _pattern(sp) -> tuple[np.ndarray, np.ndarray]:  # noqa: ANN001
    rows, cols = sp.get_triplet()
    return np.asarray(rows), np.asarray(cols)


def test_swing_kkt_is_banded_and_linear_in_the_mesh(monkeypatch) -> None:  # noqa: ANN001
    from kamambare_ocp.stages.swing import SwingStage

    monkeypatch.setattr(SwingStage, "fast_ordering", True)
    counts = {}
    for N in (4, 8, 12):
        st = _swing(N)
        nlp = st.nlp
        nw, m = nlp._nw, nlp.grid.per_interval
        r, c = _pattern(nlp.jac_sparsity)
        point = c // nw
        lo = np.full(nlp.jac_sparsity.size1(), np.iinfo(int).max)
        hi = np.full(nlp.jac_sparsity.size1(), -1)
        np.minimum.at(lo, r, point)
        np.maximum.at(hi, r, point)
        used = hi >= 0
        # one interval's points (m) and the node before them: a span of at most m points
        assert (hi[used] - lo[used]).max() <= m
        # and the span never crosses an interval: both ends in [k m, (k + 1) m] for some k
        k = lo[used] // m
        assert np.all(hi[used] <= (k + 1) * m)
        hr, hc = _pattern(nlp.hess_sparsity)
        assert np.all(hr // nw == hc // nw)  # block diagonal over the points
        counts[N] = (len(r), len(hr))
        # with fast_ordering the swing's solves use the fill-reducing ordering
        assert all(nlp.options[k] == v for k, v in MUMPS_OPTIONS.items())
    # nonzeros affine in N: the same number per added interval
    (j4, h4), (j8, h8), (j12, h12) = counts[4], counts[8], counts[12]
    assert j12 - j8 == j8 - j4 > 0 and h12 - h8 == h8 - h4 > 0


def test_skipping_the_refinement_step_keeps_the_solution(monkeypatch) -> None:  # noqa: ANN001
    """The swing's ``min_refinement_steps`` 0 (one back-solve per iteration instead of two)
    ends where Ipopt's default one refinement step does: the same rounds, iterations and
    optimum."""
    import kamambare_ocp.stages.swing as swing

    assert swing.MUMPS_OPTIONS["min_refinement_steps"] == 0
    out = {}
    for steps in (0, 1):
        monkeypatch.setattr(
            swing, "MUMPS_OPTIONS", {**swing.MUMPS_OPTIONS, "min_refinement_steps": steps}
        )
        st = _swing(12)
        sol = st.solve()
        assert sol.success
        out[steps] = sol
    a, b = out[0], out[1]
    assert [r["iterations"] for r in a.stats["rounds"]] == [
        r["iterations"] for r in b.stats["rounds"]
    ]
    assert abs(a.objective - b.objective) <= 1e-9 * abs(b.objective)
    np.testing.assert_allclose(a.x, b.x, rtol=1e-6, atol=1e-8)

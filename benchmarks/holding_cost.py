"""Copper loss of holding the pushing stage's chain still at P(0) and P(1) (docs/closed_chain.md).

For each end configuration of ``problems/pushing_stage.yaml``: the gravity torques ``b(q, 0)``
are carried by the six driven motors (``n k_t i``), the loop-closure wrench ``J_c^T lambda``
and, optionally, the joint friction ``f`` with ``|f_j| <= c (+ (1 - eta) n k_t |i_j|)``
(Coulomb stiction at every joint, plus the gear-mesh stiction at the driven ones).  Prints the
least copper loss ``R sum i^2`` (W) without friction help (the minimum-norm split, closed form)
and with each friction cap (SLSQP, several starts).

Run: ``python benchmarks/holding_cost.py``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from kamambare_ocp.closed_chain import min_norm_split
from kamambare_ocp.spec import load_problem
from kamambare_ocp.stages.pushing_setup import setup_pushing

ROOT = Path(__file__).resolve().parents[1]


def least_copper(st, q: np.ndarray, gear_share: float | None) -> float:  # noqa: ANN001
    """Least holding copper loss (W) at ``q``; ``gear_share=None``: no friction help."""
    cc, m, fr = st.chain, st.robot.motor, st.robot.friction
    kt = m.gear_ratio * m.torque_constant
    b = np.array(cc.bias(q, np.zeros(8)), float).ravel()
    J = np.array(cc.constraint_jacobian(q), float)
    tau, lam, _ = min_norm_split(np.zeros((8, 8)), b, J, np.zeros(8), np.zeros(8), st.driven)
    if gear_share is None:
        return float(m.resistance * np.sum((tau / kt) ** 2))
    nd = len(st.driven)
    S = np.zeros((nd, 8))
    S[np.arange(nd), st.driven] = 1.0

    def balance(x: np.ndarray) -> np.ndarray:
        return S.T @ (kt * x[:nd]) + x[nd : nd + 8] + J.T @ x[nd + 8 :] - b

    def cap(x: np.ndarray) -> np.ndarray:
        c = np.full(8, fr.coulomb)
        c[st.driven] += gear_share * kt * np.abs(x[:nd])
        return c**2 - x[nd : nd + 8] ** 2

    cons = [{"type": "eq", "fun": balance}, {"type": "ineq", "fun": cap}]
    best = np.inf
    for scale in (1.0, 0.8, 0.6, 0.4, 0.2):
        r = minimize(
            lambda x: m.resistance * np.sum(x[:nd] ** 2),
            np.r_[scale * tau / kt, np.zeros(8), lam],
            constraints=cons,
            method="SLSQP",
            options={"maxiter": 500, "ftol": 1e-12},
        )
        if r.success:
            best = min(best, float(r.fun))
    return best


def main() -> None:
    st = setup_pushing(load_problem(ROOT / "problems" / "pushing_stage.yaml"))
    eta = st.robot.motor.gear_efficiency
    print("| pose | no friction help, W | Coulomb stiction, W | Coulomb + gear-mesh, W |")
    print("|---|---|---|---|")
    for name, q in (("P(0)", st.q_start), ("P(1)", st.q_target)):
        cells = [least_copper(st, q, g) for g in (None, 0.0, 1.0 - eta)]
        print(f"| {name} | " + " | ".join(f"{c:.2f}" for c in cells) + " |")


if __name__ == "__main__":
    main()

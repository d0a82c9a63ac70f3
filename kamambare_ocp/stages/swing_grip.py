"""The holding legs' gripper wrenches during a swing, and their envelope rows.

The swing models only the swinging legs, the platform still.  The clinging (holding) legs and
the platform stand still too, so their statics give the reactions (docs/decisions.md, "The
swing's holding legs"):

* each holding leg ``l`` is its air chain (base = platform {P}, tip = gripper A) at rest with
  the surface's wrench ``w_l`` (6,, gripper = tip frame) on its gripper: RNEA gives its joint
  torques ``tau_l = tau0_l + A_l w_l`` and the force it needs from the platform
  ``b_l = b0_l + B_l w_l`` (at P, {P} axes), affine in ``w_l``;
* the platform's balance: its weight, minus what every leg (holding and swinging) needs from it,
  is zero: ``B_1 w_1 + B_3 w_3 = m_P g - b0_1 - b0_3 - sum_s b_s(t)``, with ``b_s`` the base
  reaction of swinging leg ``s`` from its RNEA (gravity and inertia of the moving leg);
* the chain is statically indeterminate (12 unknowns, 6 rows): the holding motors carry the
  load with the **least sum of squared joint torques** (least copper; the paper's minimum-norm
  split, eq. 64), which fixes ``w = c + K W(t)`` with constant ``c`` (12,), ``K`` (12, 6)
  (the configuration of the holding legs does not change during the swing).

The map is unique where the closed chain of the holding legs is regular (``[A; E]`` of full
rank; the same condition as ``rank J_c = 6`` of the pushing stage).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from ..dynamics import LegDynamics, rnea
from ..grip import envelope_rows, envelope_use, refuse_envelope
from ..ocp.strategies import SolveContext, run_plan
from .common import with_grip_pass

WRENCH_KEYS = ("fx", "fy", "fz", "mx", "my", "mz")


class HoldingReactions:
    """The affine map from the swinging legs' base reactions to the holding grippers' wrenches.

    Parameters
    ----------
    setup
        A :class:`~kamambare_ocp.stages.swing.SwingSetup` (its ``clinging_q``: the holding
        legs' joint angles, ``gravity_P``, ``pose``).
    """

    def __init__(self, setup: Any) -> None:
        self.setup = setup
        rb = setup.robot
        self.grip = rb.grip
        self.legs = sorted(setup.clinging_q)
        g = np.asarray(setup.gravity_P, float)
        z, z4 = ca.DM.zeros(3), ca.DM.zeros(4)
        tau0, A, b0, B, self.R_PA = [], [], [], [], {}
        for leg in self.legs:
            dyn = LegDynamics(rb, leg)
            q = ca.DM(setup.clinging_q[leg])
            w = ca.SX.sym("w", 6)
            tau, fb, nb = rnea(dyn.chain, q, z4, z4, z, z, z, z, ca.DM(g), w)
            base = ca.vertcat(fb, nb)
            f = ca.Function("holding", [w], [tau, base, ca.jacobian(tau, w), ca.jacobian(base, w)])
            t0, b0_, A_, B_ = (np.array(v, float) for v in f(np.zeros(6)))
            tau0.append(t0.ravel())
            b0.append(b0_.ravel())
            A.append(A_)
            B.append(B_)
            T = np.array(setup.kinematics(leg).fk_air(q)[0], float)
            self.R_PA[leg] = T[:3, :3]
        n = len(self.legs)
        self.tau0 = np.concatenate(tau0)
        self.A = np.zeros((4 * n, 6 * n))
        for k in range(n):
            self.A[4 * k : 4 * k + 4, 6 * k : 6 * k + 6] = A[k]
        self.E = np.hstack(B)
        m_P = rb.links["L1"].mass
        self.W0 = np.r_[m_P * g, np.zeros(3)] - sum(b0)
        self.c, self.K, self.condition = self._min_norm_map()

    #: the attributes :meth:`numeric` keeps (all but ``setup`` and ``grip``)
    NUMERIC = ("legs", "tau0", "A", "E", "W0", "c", "K", "condition", "R_PA")

    def numeric(self) -> dict[str, Any]:
        """The map's numbers (what :meth:`restored` needs besides the setup)."""
        return {k: getattr(self, k) for k in self.NUMERIC}

    @classmethod
    def restored(cls, setup: Any, numeric: dict[str, Any]) -> HoldingReactions:
        """The map of ``setup`` from its :meth:`numeric` (e.g. a model cache), not rebuilt."""
        out = cls.__new__(cls)
        out.setup, out.grip = setup, setup.robot.grip
        for k in cls.NUMERIC:
            setattr(out, k, numeric[k])
        return out

    def _min_norm_map(self) -> tuple[np.ndarray, np.ndarray, float]:
        """``w = c + K W_s``: least ``|tau0 + A w|^2`` subject to ``E w = W0 - W_s``."""
        A, E = self.A, self.E
        m = A.shape[1]
        KKT = np.block([[A.T @ A, E.T], [E, np.zeros((6, 6))]])
        cond = float(np.linalg.cond(KKT))
        rhs0 = np.r_[-A.T @ self.tau0, self.W0]
        c = np.linalg.solve(KKT, rhs0)[:m]
        K = -np.linalg.solve(KKT, np.r_[np.zeros((m, 6)), np.eye(6)])[:m]
        return c, K, cond

    def swing_base_wrench(self, model: Any, q4: Any, qd4: Any, qdd4: Any) -> Any:
        """``sum_s b_s`` (6,, {P}, at P): what the swinging legs need from the platform
        (RNEA base reactions of their motion under gravity)."""
        st = self.setup
        g = ca.DM(st.gravity_P)
        z = ca.DM.zeros(3)
        tot = 0
        for k, lm in enumerate(st.legs):
            sl = slice(4 * k, 4 * k + 4)
            _, fb, nb = lm.dyn.inverse_dynamics_moving_base(
                q4[sl], qd4[sl], qdd4[sl], z, z, z, z, g
            )
            tot = tot + ca.vertcat(fb, nb)
        return tot

    def wrenches(self, W_s: Any) -> dict[int, Any]:
        """``{leg: w (6,)}`` in each holding gripper's frame from ``W_s`` (6,) (expression) or
        (6, P) (array)."""
        if isinstance(W_s, np.ndarray):
            w = self.c[:, None] + self.K @ W_s.reshape(6, -1)
        else:
            w = ca.DM(self.c) + ca.DM(self.K) @ W_s
        return {leg: w[6 * k : 6 * k + 6] for k, leg in enumerate(self.legs)}

    def wrench_O(self, leg: int, wg: np.ndarray) -> np.ndarray:
        """A gripper-frame wrench (6, P) in {O} axes (still at A)."""
        R = self.setup.pose.matrix()[:3, :3] @ self.R_PA[leg]
        return np.vstack([R @ wg[:3], R @ wg[3:]])


def declare_holding_grip_rows(model: Any, b: Any, prefix: str = "") -> HoldingReactions | None:
    """The holding grippers' envelope rows on a swing builder (``robot.grip.enforce``): one
    path block ``<prefix>leg<l>_grip`` per holding leg.  Returns the map (None without holding
    legs)."""
    st = model.setup
    if not st.clinging_q:
        return None
    hr = HoldingReactions(st)
    if hr.grip.enforce:
        W_s = hr.swing_base_wrench(model, model.q4, model.qd4, model.qdd4)
        for leg, wg in hr.wrenches(W_s).items():
            rows, lb, ub, sc = envelope_rows(hr.grip, wg)
            b.path(f"{prefix}leg{leg}_grip", rows, lb, ub, sc)
    return hr


def holding_columns(hr: HoldingReactions, model: Any, sp: dict[str, np.ndarray]) -> dict:
    """Columns ``leg<l>_wrench_*`` ({O} axes, at A) of the holding grippers and their
    gripper-frame wrenches ``{leg: (6, P)}``, of a motion ``sp`` (``SwingStage.split``)."""
    W = swing_base_wrench_values(hr, model, sp["q"], sp["qd"], sp["qdd"])
    cols: dict[str, np.ndarray] = {}
    wg = hr.wrenches(W)
    for leg, w in wg.items():
        for a, row in zip(WRENCH_KEYS, hr.wrench_O(leg, w), strict=True):
            cols[f"leg{leg}_wrench_{a}"] = row
    return {"columns": cols, "gripper": wg}


def swing_base_wrench_values(
    hr: HoldingReactions, model: Any, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray
) -> np.ndarray:
    """``sum_s b_s`` (6, P) at the points of a motion (full joint arrays (n, P))."""
    n = model.n
    qs, qds, qdds = (ca.SX.sym(k, n) for k in ("q", "qd", "qdd"))
    f = ca.Function("swing_base", [qs, qds, qdds], [hr.swing_base_wrench(model, qs, qds, qdds)])
    return np.array(f.map(q.shape[1])(q, qd, qdd), float)


def swing_grip_pass(stage: Any, sol: Any, interrupted: Any = None) -> Any:
    """Verify a swing's optimum against the holding grippers' envelope; if it leaves it,
    rebuild the NLP with the rows (``stage.grip_rows``) and solve again with the stage's plan
    from its initial guess.  Without the rows the NLP is about 1.5 times faster per
    iteration (N = 30: 4.7 s against 7.3 s); an optimum that keeps within the envelope is
    also the optimum with the rows.  The rounds of both passes are in ``stats["rounds"]`` and in
    ``iterations`` and ``solve_time``."""
    hr = stage.holding
    if hr is None or not hr.grip.enforce or stage.grip_rows or not sol.success:
        return sol
    cols = stage.columns(sol)
    worst = max(float(v.max()) for k, v in cols.items() if k.endswith("_grip_use"))
    if worst <= (1 + 1e-6) / hr.grip.safety_factor:
        return sol
    stage.grip_rows = True
    stage.nlp = stage.build_nlp(stage.selection)
    g0 = stage.initial_guess()
    ctx = SolveContext(stage.nlp, stage.layout, rebuild=stage.build_nlp)
    if interrupted is not None:
        ctx.interrupted = interrupted
    sol2 = run_plan(ctx, stage.plan(), g0)
    stage.nlp = ctx.nlp
    sol2 = with_grip_pass(sol, sol2, worst)  # the rounds of both passes
    return sol2


def static_holding_check(hr: HoldingReactions | None, model: Any) -> None:
    """Refuse an envelope that the holding grippers exceed with the swinging legs at rest at
    their start or target footholds (InputError naming the gripper and the component)."""
    if hr is None:
        return
    st = model.setup
    for where, attr in (("start footholds", "q_start"), ("target footholds", "q_target")):
        q = np.concatenate([getattr(lm, attr) for lm in st.legs])[:, None]
        z = np.zeros_like(q)
        wg = hr.wrenches(swing_base_wrench_values(hr, model, q, z, z))
        uses = {
            leg: {c: float(u[0]) for c, u in envelope_use(hr.grip, w).items()}
            for leg, w in wg.items()
        }
        leg, comp = max(
            ((lg, c) for lg in uses for c in uses[lg]), key=lambda lc: uses[lc[0]][lc[1]]
        )
        least = {"use": uses[leg][comp], "leg": leg, "component": comp, "uses": uses}
        refuse_envelope(hr.grip, least, where)


__all__ = [
    "HoldingReactions",
    "declare_holding_grip_rows",
    "holding_columns",
    "static_holding_check",
    "swing_grip_pass",
    "swing_base_wrench_values",
]

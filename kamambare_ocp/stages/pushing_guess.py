"""Initial guesses of the pushing stage: a coupler-curve path, quintic timing, and the
minimum-norm (pseudo-inverse) torque split along it for the currents.

``constant_height`` (default): the plain coupler curve with the platform height interpolated
from start to target; ``lifted``: the platform raised to the height of least holding loss in
the middle of the stage (:meth:`PushingGuess.holding_heights`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from ..closed_chain import ROOT, min_norm_split
from ..motor import CURRENT_ABS_EPS
from ..transcription import Grid, Guess
from .common import quintic, smooth_bump
from .pushing_model import selection_matrix

if TYPE_CHECKING:
    from ..ocp.builder import Layout
    from .pushing_model import PushingModel

#: fraction of t_f over which the lifted guess rises (and, at the end, comes down)
LIFT_RAMP = 0.15


def coulomb_sign(qd: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Friction signs of a motion without stiction: ``sgn(qd)``, 0 where ``|qd| <= tol``."""
    return np.where(np.abs(qd) > tol, np.sign(qd), 0.0)


class PushingGuess:
    """Guess paths and the minimum-norm split of a pushing-stage model on a grid."""

    def __init__(self, model: PushingModel, grid: Grid, strategy: str, coulomb: bool) -> None:
        self.model, self.grid, self.coulomb = model, grid, coulomb
        self.strategy = "constant_height" if strategy == "default" else strategy
        if self.strategy not in ("constant_height", "lifted"):
            raise ValueError(f"strategy.guess {strategy!r} is not a pushing-stage guess")
        self._lift: float | None = None

    @property
    def setup(self) -> Any:
        return self.model.setup

    # ------------------------------------------------------------------ paths
    def _march(self, t: np.ndarray, c: np.ndarray, cd: np.ndarray, cdd: np.ndarray) -> dict:
        """Joint motion with the root leg's (theta2, theta3, theta4) prescribed as ``c, cd, cdd``
        (3, n): the other coordinates by Newton projection onto the closure (marched in small
        steps to stay on the branch), rates and accelerations from ``[J_c; E] qd = [0; cd]``
        and ``[J_c; E] qdd = [-Jdot qd; cdd]``."""
        cc = self.setup.chain
        idx = [ROOT[2], ROOT[3], ROOT[4]]
        fixed = np.zeros(8, bool)
        fixed[idx] = True
        E = selection_matrix(np.array(idx))
        n = len(t)
        qs, qds, qdds = (np.zeros((8, n)) for _ in range(3))
        q = self.setup.q_start.copy()
        c_prev = q[idx].copy()
        for k in range(n):
            steps = max(1, int(math.ceil(np.abs(c[:, k] - c_prev).max() / 0.02)))
            for a in np.linspace(0.0, 1.0, steps + 1)[1:]:
                qt = q.copy()
                qt[idx] = c_prev + a * (c[:, k] - c_prev)
                q = cc.project(qt, fixed=fixed)
            c_prev = c[:, k].copy()
            K = np.vstack([np.array(cc.constraint_jacobian(q), float), E])
            qd = np.linalg.lstsq(K, np.r_[np.zeros(6), cd[:, k]], rcond=None)[0]
            jd = np.array(cc.jdot_qd(q, qd), float).ravel()
            qdd = np.linalg.lstsq(K, np.r_[-jd, cdd[:, k]], rcond=None)[0]
            qs[:, k], qds[:, k], qdds[:, k] = q, qd, qdd
        return {"q": qs, "qd": qds, "qdd": qdds}

    def _theta2(self, h: np.ndarray) -> np.ndarray:
        """theta2 of a clinging leg (knee-outside branch) at platform height h."""
        L = self.setup.robot.L
        s2 = (L["L4"] + L["L5"] - h) / L["L3"]
        return np.arctan2(s2, np.sqrt(np.clip(1 - s2**2, 0.0, 1.0)))

    def _height(self, t: np.ndarray, lift: float | None) -> tuple[np.ndarray, ...]:
        """Platform height (m) and its two time derivatives along the guess."""
        T = self.grid.duration
        sig, dsig, ddsig = quintic(np.clip(t / T, 0.0, 1.0))
        h0, h1 = float(self.setup.spec.start[2]), float(self.setup.spec.target[2])
        h, hd, hdd = h0 + (h1 - h0) * sig, (h1 - h0) * dsig / T, (h1 - h0) * ddsig / T**2
        if lift is None:
            return h, hd, hdd
        Tr = LIFT_RAMP * T
        up, dup, ddup = quintic(np.clip(t / Tr, 0.0, 1.0))
        dn, ddn, dddn = quintic(np.clip((T - t) / Tr, 0.0, 1.0))
        r = up * dn
        rd = dup / Tr * dn - up * ddn / Tr
        rdd = ddup / Tr**2 * dn - 2 * dup * ddn / Tr**2 + up * dddn / Tr**2
        return (
            h * (1 - r) + lift * r,
            hd * (1 - r) + (lift - h) * rd,
            hdd * (1 - r) - 2 * hd * rd + (lift - h) * rdd,
        )

    def _fixed_coordinates(self, t: np.ndarray, lift: float | None) -> tuple[np.ndarray, ...]:
        T = self.grid.duration
        q0, q1 = self.setup.q_start, self.setup.q_target
        sig, dsig, ddsig = quintic(np.clip(t / T, 0.0, 1.0))
        dsig, ddsig = dsig / T, ddsig / T**2
        h, hd, hdd = self._height(t, lift)
        eps = 1e-6  # theta2(h) and its derivatives by central differences in h
        th = self._theta2(h)
        d1 = (self._theta2(h + eps) - self._theta2(h - eps)) / (2 * eps)
        d2 = (self._theta2(h + eps) - 2 * th + self._theta2(h - eps)) / eps**2
        th_d, th_dd = d1 * hd, d2 * hd**2 + d1 * hdd
        k4 = ROOT[4]
        c = np.vstack([th, -th, q0[k4] + (q1[k4] - q0[k4]) * sig])
        cd = np.vstack([th_d, -th_d, (q1[k4] - q0[k4]) * dsig])
        cdd = np.vstack([th_dd, -th_dd, (q1[k4] - q0[k4]) * ddsig])
        return c, cd, cdd

    def coupler_path(self, t: np.ndarray, lift: float | None = None) -> dict[str, np.ndarray]:
        """The coupler path: leg 1's theta4 by a quintic in time, the platform height
        interpolated (``lift`` None) or raised to ``lift`` (m).  ``q, qd, qdd`` (8, n)."""
        c, cd, cdd = self._fixed_coordinates(t, lift)
        return self._march(t, c, cd, cdd)

    def holding_heights(self, heights: np.ndarray | None = None) -> list[float]:
        """Platform heights (m) sorted by their static holding copper loss (minimum-norm split)
        half-way along the crank, avoiding |theta2| < 5 deg and poses outside the joint or
        current limits."""
        st = self.setup
        L = st.robot.L
        h0 = float(st.spec.start[2])
        if heights is None:
            heights = np.linspace(h0, L["L4"] + L["L5"] + 0.9 * L["L3"], 25)
        found = []
        tt = np.array([0.0, 0.5 * self.grid.duration])
        jl = np.array(st.robot.joint_limits.as_list() * 2)
        for h in heights:
            if abs(self._theta2(np.array(h))) < math.radians(5.0):
                continue
            try:
                c, _, _ = self._fixed_coordinates(tt, float(h))
                q = self._march(tt, c, np.zeros_like(c), np.zeros_like(c))["q"][:, -1:]
            except RuntimeError:
                continue
            if np.any(q[:, 0] < jl[:, 0]) or np.any(q[:, 0] > jl[:, 1]):
                continue
            i = self.split_torques(q, np.zeros_like(q), np.zeros_like(q))["i"]
            if np.abs(i).max() <= st.problem.limits.current_max:
                found.append((float((i**2).sum()), float(h)))
        return [h for _, h in sorted(found)]

    def _lift_height(self) -> float:
        """The best holding height through which the whole path can be assembled."""
        if self._lift is None:
            self._lift = float(self.setup.spec.start[2])
            for h in self.holding_heights()[:6]:
                try:
                    self.coupler_path(np.linspace(0.0, self.grid.duration, 41), h)
                except RuntimeError:
                    continue
                self._lift = h
                break
        return self._lift

    def reference_motion(self, t: np.ndarray, perturb: np.ndarray | None = None) -> dict:
        """The guess path of :attr:`strategy`; ``perturb`` (8,) adds ``perturb sin(pi s)`` to
        the joint angles, re-projected onto the closure."""
        lift = self._lift_height() if self.strategy == "lifted" else None
        ref = self.coupler_path(t, lift)
        if perturb is None or not np.any(perturb):
            return ref
        cc = self.setup.chain
        bump = smooth_bump(np.clip(t / self.grid.duration, 0.0, 1.0))
        q, scale = ref["q"], 1.0
        for _ in range(4):  # halve the perturbation until every point projects
            try:
                qp = np.array(
                    [cc.project(q[:, k] + scale * perturb * bump[k]) for k in range(len(t))]
                ).T
                break
            except RuntimeError:
                scale *= 0.5
        else:
            return ref
        qdp = np.gradient(qp, t, axis=1)
        for k in range(len(t)):
            N = cc.tangent_basis(qp[:, k])
            qdp[:, k] = N @ (N.T @ qdp[:, k])
        qdp[:, 0] = qdp[:, -1] = 0.0
        return {"q": qp, "qd": qdp, "qdd": np.gradient(qdp, t, axis=1)}

    # ------------------------------------------------------------------ torques
    def split_torques(
        self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, sig: np.ndarray | None = None
    ) -> dict[str, np.ndarray]:
        """The minimum-norm split along a motion: link torques of the driven joints, the
        constraint wrench and the multiplier ``w``, and the currents that deliver the torques
        (inverse motor model with the inductance neglected).  ``sig`` (8, P): the friction
        signs (Coulomb model), else the smoothed ``sgn(qd)``."""
        st = self.setup
        cc, drv = st.chain, st.drive
        P = q.shape[1]
        tau_a, lam, w = np.zeros((len(st.driven), P)), np.zeros((6, P)), np.zeros((8, P))
        if sig is None:
            fr = np.array(ca.evalf(drv.friction_torque(ca.DM(qd))))
        else:
            f = st.robot.friction
            fr = f.coulomb * sig + f.viscous * qd
        tp_all = -fr - drv.reflected_inertia() * qdd
        for k in range(P):
            M = np.array(cc.mass_matrix(q[:, k]), float)
            b = np.array(cc.bias(q[:, k], qd[:, k]), float).ravel()
            J = np.array(cc.constraint_jacobian(q[:, k]), float)
            tp = np.zeros(8)
            tp[st.passive] = tp_all[st.passive, k]
            tau_a[:, k], lam[:, k], w[:, k] = min_norm_split(M, b, J, qdd[:, k], tp, st.driven)
        if sig is None:
            i = drv.current_for_torque(tau_a, qd[st.driven], qdd[st.driven])
        else:
            i = self._coulomb_current(tau_a + fr[st.driven], qdd[st.driven], sig[st.driven])
        return {"tau_a": tau_a, "lambda": lam, "w": w, "i": i}

    def _coulomb_current(self, req: np.ndarray, qdd: np.ndarray, sig: np.ndarray) -> np.ndarray:
        """Currents for ``n k_t i - (1 - eta) n k_t |i| sigma = req + n^2 J_m qdd`` (|i|
        smoothed as in the model) by fixed-point iteration."""
        drv, m = self.setup.drive, self.setup.robot.motor
        req = req + drv.reflected_inertia() * qdd
        kn = m.gear_ratio * m.torque_constant
        a = (1 - m.gear_efficiency) * kn
        i = req / kn
        for _ in range(50):
            i = (req + a * (np.sqrt(i**2 + CURRENT_ABS_EPS**2) - CURRENT_ABS_EPS) * sig) / kn
        return i

    # ------------------------------------------------------------------ the guess
    def minimal_coordinates(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> tuple:
        """``xi, xi_rate, xi_acc`` (2, P) of a joint motion on the closure (least squares on
        ``qd = G xi_rate`` and ``qdd - Gdot xi_rate = G xi_acc``)."""
        cp = self.model.coupler
        P = q.shape[1]
        xi = np.array([cp.coordinates(q[:, k]) for k in range(P)]).T
        xi[1] = np.unwrap(xi[1])
        xid, xidd = np.zeros((2, P)), np.zeros((2, P))
        for k in range(P):
            G = np.array(cp.velocity_map(xi[:, k]), float)
            xid[:, k] = np.linalg.lstsq(G, qd[:, k], rcond=None)[0]
            gd = np.array(cp.motion(xi[:, k], xid[:, k], np.zeros(2))[2], float).ravel()
            xidd[:, k] = np.linalg.lstsq(G, qdd[:, k] - gd, rcond=None)[0]
        return xi, xid, xidd

    def initial_guess(self, layout: Layout, perturb: np.ndarray | None = None) -> Guess:
        """Coupler-curve path, quintic timing, minimum-norm currents, by block name."""
        st, t = self.setup, self.grid.t
        ref = self.reference_motion(t, perturb)
        q, qd, qdd = ref["q"], ref["qd"], ref["qdd"]
        sig = coulomb_sign(qd) if self.coulomb else None
        sp = self.split_torques(q, qd, qdd, sig)
        V = np.array(ca.evalf(st.drive.voltage(ca.DM(sp["i"]), ca.DM(qd[st.driven]))))
        vals: dict[str, np.ndarray] = {"current": sp["i"], "voltage": V}
        if self.model.coupler is not None:
            cp, P = self.model.coupler, len(t)
            xi, xid, xidd = self.minimal_coordinates(q, qd, qdd)
            qm, qdm, qddm = (np.array(v, float) for v in cp.motion.map(P)(xi, xid, xidd))
            vals.update(coordinates=xi, coordinate_rate=xid, coordinate_acc=xidd)
            vals.update(angle=qm, rate=qdm, acc=qddm)
            if "wrench" in layout.blocks:  # grip rows: the wrench is a variable
                vals["wrench"] = sp["lambda"]
            if sig is not None:
                vals["friction_sign"] = sig
                vals["current_sign"] = np.where(sp["i"] < 0, -1.0, 1.0)
            if self.model.pinv:
                G = [np.array(cp.velocity_map(xi[:, k]), float) for k in range(P)]
                vals["alpha"] = np.array(
                    [np.linalg.lstsq(G[k], sp["w"][:, k], rcond=None)[0] for k in range(P)]
                ).T
        else:
            vals.update(angle=q, rate=qd, acc=qdd, wrench=sp["lambda"])
            if self.model.pinv:
                vals["w"] = sp["w"]
            if sig is not None:
                vals["friction_sign"] = sig
        return layout.guess(vals, len(t))


__all__ = ["LIFT_RAMP", "PushingGuess", "coulomb_sign"]

"""Set-valued Coulomb friction by friction modes, shared by the stages.

A friction mode ``M`` per joint and grid point fixes the Coulomb sign: ``M = +-1`` sets the
friction-sign variable ``sigma = +-1`` and bounds the rate ``+-qd >= 0``; ``M = 0`` (stuck)
fixes ``qd = 0`` and leaves ``-1 <= sigma <= 1``.  Every mode pattern is a smooth NLP that obeys
Coulomb's law with stiction exactly; an active-set iteration on the bound multipliers
(:func:`update_modes`) changes the pattern between warm-started solves.  The stages own the
variable layout: ``nw`` variables per point, ``P`` points, and the indices (within a point's
variables) of the rates ``iqd`` and of the friction signs ``isg`` (one row per joint with a mode).
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: multiplier threshold of a friction-mode switch (scaled NLP)
MODE_TOL = 1e-6
#: a joint in a moving mode slower than this (rad/s) counts as standing for a mode switch
#: (swing, N = 100, both legs: 1e-7 -> 25 iterations, 3.93 J; 1e-4 -> 31 iterations in 2
#: rounds, 3.84 J)
STAND_TOL = 1e-4


def mode_bounds(
    lbx: np.ndarray,
    ubx: np.ndarray,
    shape: tuple[int, int],
    iqd: np.ndarray,
    isg: np.ndarray,
    M: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Variable bounds ``(lbx, ubx)`` (nw P,) with the rates and signs fixed by the modes.

    Parameters
    ----------
    lbx, ubx
        The bounds without modes (nw P,), points stacked (Fortran order of (nw, P)).
    shape
        ``(nw, P)``.
    iqd, isg
        Indices of the rates and of the friction signs within a point's variables (m,) each.
    M
        Modes (m, P) in {-1, 0, 1}.
    """
    lo = lbx.reshape(shape, order="F").copy()
    hi = ubx.reshape(shape, order="F").copy()
    pos, neg, still = M > 0, M < 0, M == 0
    lo[iqd] = np.where(pos | still, 0.0, lo[iqd])
    hi[iqd] = np.where(neg | still, 0.0, hi[iqd])
    lo[isg] = np.where(pos, 1.0, -1.0)
    hi[isg] = np.where(neg, -1.0, 1.0)
    return lo.ravel("F"), hi.ravel("F")


def update_modes(
    M: np.ndarray,
    lam_x: np.ndarray,
    shape: tuple[int, int],
    iqd: np.ndarray,
    isg: np.ndarray,
    qd: np.ndarray,
    sigma: np.ndarray,
) -> tuple[np.ndarray, int]:
    """One active-set step on the friction modes from a solution's bound multipliers.

    A joint in a moving mode that stands still (``|qd| < STAND_TOL``) and whose fixed friction
    sign or rate bound is pushed towards less friction becomes stuck; a stuck joint on the
    verge of slipping (``sigma = +-1``) whose rate is pushed in that direction starts moving.
    The first point stays stuck (rest).  Returns the new modes (m, P) and the number of changes.

    ``lam_x`` (nw P,) are the bound multipliers, ``qd`` and ``sigma`` (m, P) the solution's
    rates (rad/s) and friction signs.
    """
    lam = lam_x.reshape(shape, order="F")
    lq, ls_ = lam[iqd], lam[isg]
    at0 = np.abs(qd) < STAND_TOL
    M2 = M.copy()
    M2[(M == 1) & at0 & ((ls_ < -MODE_TOL) | (lq < -MODE_TOL))] = 0
    M2[(M == -1) & at0 & ((ls_ > MODE_TOL) | (lq > MODE_TOL))] = 0
    M2[(M == 0) & (sigma > 1 - 1e-6) & (lq > MODE_TOL)] = 1
    M2[(M == 0) & (sigma < -1 + 1e-6) & (lq < -MODE_TOL)] = -1
    M2[:, 0] = 0
    return M2, int((M2 != M).sum())


def widen_modes(M: np.ndarray, factor: int) -> np.ndarray:
    """Each run of a moving mode extended by ``factor`` times its length on both sides (into
    stuck points only, never the first point)."""
    out = M.copy()
    P = M.shape[1]
    for r in range(M.shape[0]):
        row = M[r]
        k = 0
        while k < P:
            if row[k] == 0:
                k += 1
                continue
            e = k
            while e < P and row[e] == row[k]:
                e += 1
            ext = factor * (e - k)
            lo, hi = max(1, k - ext), min(P, e + ext)
            seg = out[r, lo:hi]
            seg[seg == 0] = row[k]
            k = e
    return out


def friction_law_violation(
    qd: np.ndarray, sigma: np.ndarray, sigma_all: np.ndarray | None = None
) -> float:
    """Largest deviation from Coulomb's law: ``|sigma - sgn(qd)|`` where the joint moves
    (|qd| > 1e-7 rad/s), ``max(|sigma| - 1, 0)`` everywhere (over ``sigma_all`` if given, e.g.
    the signs of joints that carry no mode)."""
    mov = np.abs(qd) > 1e-7
    e1 = np.abs(sigma - np.sign(qd))[mov].max(initial=0.0)
    s = sigma if sigma_all is None else sigma_all
    e2 = np.maximum(np.abs(s) - 1, 0).max(initial=0.0)
    return float(max(e1, e2))


class FrictionModeMixin:
    """The friction-mode methods of a stage OCP.

    The stage provides ``self.nlp`` (its :class:`~kamambare_ocp.transcription.CollocationNLP`),
    ``self._base_lbx``, ``self._base_ubx`` (the bounds without modes), ``self.friction`` and
    two methods: ``_mode_layout() -> (nw, P, iqd, isg)`` (the variable layout, see the module
    docstring) and ``_mode_values(sol) -> (qd, sigma, sigma_all)`` (the rates and friction
    signs, (m, P), of a solution or guess; ``sigma_all`` every friction sign, or None).
    """

    modes: np.ndarray | None
    friction: str
    nlp: Any
    _base_lbx: np.ndarray
    _base_ubx: np.ndarray

    def _mode_layout(self) -> tuple[int, int, np.ndarray, np.ndarray]:
        raise NotImplementedError

    def _mode_values(self, sol: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        raise NotImplementedError

    def modes_of(self, g: Any, tol: float = 1e-9) -> np.ndarray:
        """Friction modes (m, P) read off a trajectory: the sign of the rate, 0 where the joint
        stands still and at the first point (at rest by the boundary conditions)."""
        qd = self._mode_values(g)[0]
        M = np.where(np.abs(qd) > tol, np.sign(qd), 0).astype(int)
        M[:, 0] = 0
        return M

    def _apply_modes(self, M: np.ndarray) -> None:
        """Bounds of the rates and friction signs for the modes ``M`` (:func:`mode_bounds`)."""
        self.modes = np.asarray(M, int)
        nw, P, iqd, isg = self._mode_layout()
        self.nlp.lbx, self.nlp.ubx = mode_bounds(
            self._base_lbx, self._base_ubx, (nw, P), iqd, isg, self.modes
        )

    def _update_modes(self, sol: Any) -> tuple[np.ndarray, int]:
        """One active-set step on the friction modes (:func:`update_modes`)."""
        nw, P, iqd, isg = self._mode_layout()
        qd, sg, _ = self._mode_values(sol)
        assert self.modes is not None
        return update_modes(self.modes, sol.lam_x, (nw, P), iqd, isg, qd, sg)

    def friction_law_violation(self, sol: Any) -> float:
        """Largest deviation from Coulomb's law at the points (:func:`friction_law_violation`);
        0 with the smoothed friction model."""
        if self.friction != "coulomb":
            return 0.0
        qd, sg, sg_all = self._mode_values(sol)
        return friction_law_violation(qd, sg, sg_all)


__all__ = [
    "FrictionModeMixin",
    "MODE_TOL",
    "STAND_TOL",
    "friction_law_violation",
    "mode_bounds",
    "update_modes",
    "widen_modes",
]

"""Set-valued Coulomb friction by friction modes, shared by the stages.

A friction mode ``M`` per joint and grid point fixes the Coulomb sign: ``M = +-1`` sets the
friction-sign variable ``sigma = +-1`` and bounds the rate ``+-qd >= 0``; ``M = 0`` (stuck)
fixes ``qd = 0`` and leaves ``-1 <= sigma <= 1``.  Every mode pattern is a smooth NLP that obeys
Coulomb's law with stiction exactly; an active-set iteration on the bound multipliers
(:func:`update_modes`) changes the pattern between warm-started solves
(:class:`~kamambare_ocp.ocp.strategies.FrictionModes`).  The functions take the variable layout
as ``nw`` variables per point, ``P`` points, and the indices (within a point's variables) of
the rates ``iqd`` and of the friction signs ``isg`` (one row per joint with a mode).
"""

from __future__ import annotations

import numpy as np

#: multiplier threshold of a friction-mode switch (scaled NLP)
MODE_TOL = 1e-6
#: a joint in a moving mode slower than this (rad/s) counts as standing for a mode switch
#: (docs/decisions.md)
STAND_TOL = 1e-4


def mode_bounds(
    lbx: np.ndarray,
    ubx: np.ndarray,
    shape: tuple[int, int],
    iqd: np.ndarray,
    isg: np.ndarray,
    M: np.ndarray,
    use: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Variable bounds ``(lbx, ubx)`` (nw P,) with the rates and signs fixed by the modes;
    a stuck joint's sign within ``+-use`` (``margins.friction_use``: the share of the stiction
    cone the optimum may rely on; a moving joint's sign is the full ``+-1``).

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
    use
        Share of the stiction cone a stuck joint may use, (0, 1].
    """
    lo = lbx.reshape(shape, order="F").copy()
    hi = ubx.reshape(shape, order="F").copy()
    pos, neg, still = M > 0, M < 0, M == 0
    lo[iqd] = np.where(pos | still, 0.0, lo[iqd])
    hi[iqd] = np.where(neg | still, 0.0, hi[iqd])
    lo[isg] = np.where(pos, 1.0, np.where(neg, -1.0, -use))
    hi[isg] = np.where(neg, -1.0, np.where(pos, 1.0, use))
    return lo.ravel("F"), hi.ravel("F")


def update_modes(
    M: np.ndarray,
    lam_x: np.ndarray,
    shape: tuple[int, int],
    iqd: np.ndarray,
    isg: np.ndarray,
    qd: np.ndarray,
    sigma: np.ndarray,
    use: float = 1.0,
) -> tuple[np.ndarray, int]:
    """One active-set step on the friction modes from a solution's bound multipliers.

    A joint in a moving mode that stands still (``|qd| < STAND_TOL``) and whose fixed friction
    sign or rate bound is pushed towards less friction becomes stuck; a stuck joint on the
    verge of slipping (``sigma = +-use``, the share of the stiction cone it may use) whose
    rate is pushed in that direction starts moving.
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
    M2[(M == 0) & (sigma > use - 1e-6) & (lq > MODE_TOL)] = 1
    M2[(M == 0) & (sigma < -use + 1e-6) & (lq < -MODE_TOL)] = -1
    M2[:, 0] = 0
    return M2, int((M2 != M).sum())


def joined_runs(M_old: np.ndarray, M_new: np.ndarray) -> np.ndarray:
    """Points that became stuck beside a point stuck before and after: ``(k, 3)`` rows
    ``(joint, point, neighbour)`` (the left neighbour when both are).

    Such a point joins a stuck run (a moving run's end that stood, e.g. a stop creeping by a
    point per active-set round); its friction sign was the moving mode's ``+-1`` and is free
    now.  The run's sign is the better start for it (:class:`~kamambare_ocp.ocp.strategies.
    FrictionModes` ``sign_from_run``): the optimum moves it there across its whole cone.
    """
    out = []
    stuck_both = (M_old == 0) & (M_new == 0)
    for r, p in np.argwhere((M_old != 0) & (M_new == 0)):
        for q in (p - 1, p + 1):
            if 0 <= q < M_new.shape[1] and stuck_both[r, q]:
                out.append((r, p, q))
                break
    return np.array(out, dtype=int).reshape(-1, 3)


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


__all__ = [
    "MODE_TOL",
    "STAND_TOL",
    "friction_law_violation",
    "joined_runs",
    "mode_bounds",
    "update_modes",
    "widen_modes",
]

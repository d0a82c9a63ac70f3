"""Pieces shared by the stage OCPs: motor columns, energies, objective integrands."""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import casadi as ca
import numpy as np

from ..motor import CURRENT_ABS_EPS, JointDrive
from ..spec import Objective
from ..transcription import quadrature_weights  # noqa: F401 - re-exported to the stages

#: smoothing of max(P, 0) in the no-regeneration objective, W
REGEN_SMOOTHING = 1e-3


def objective_integrand(
    objective: Objective,
    drive: JointDrive,
    V: ca.SX,
    i: ca.SX,
    qd: ca.SX,
    sign: ca.SX | None = None,
    current_abs: ca.SX | None = None,
) -> ca.SX:
    """Integrand (W) of the selected objective, summed over the motors in ``V, i, qd``.

    ``copper``: ``sum R i^2``; ``copper_friction``: plus gear and joint friction losses under
    the law of the stage's dynamics (``sign``, ``current_abs`` as in
    :meth:`JointDrive.link_torque`; ``None`` smoothed); ``electrical``: ``sum V i``
    (regeneration recovered); ``electrical_no_regen``: ``sum max(V i, 0)`` (smoothed), i.e.
    energy fed back by a motor is lost.
    """
    R = drive.motor.resistance
    if objective == "copper":
        return ca.sum1(R * i**2)
    if objective == "copper_friction":
        gear = drive.gear_loss_torque(i, qd, sign, current_abs)
        loss = R * i**2 + gear * qd + drive.friction_torque(qd, sign) * qd
        return ca.sum1(loss)
    p = V * i
    if objective == "electrical":
        return ca.sum1(p)
    if objective == "electrical_no_regen":
        return ca.sum1(0.5 * (p + ca.sqrt(p**2 + REGEN_SMOOTHING**2)))
    raise ValueError(f"unknown objective {objective!r}")


def solver_options(problem: Any, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """Ipopt options of a problem's ``solver`` section, updated by a stage's ``extra``."""
    pr = problem.solver
    opts = {
        "max_iter": pr.max_iter,
        "tol": pr.tol,
        "print_level": pr.print_level,
        "linear_solver": pr.linear_solver,
    }
    if pr.max_wall_time is not None:
        opts["max_wall_time"] = pr.max_wall_time
    opts.update(extra or {})
    return opts


def power_function(
    drive: JointDrive, n: int, signed: bool = False, current_abs: bool = False
) -> ca.Function:
    """``(V, i, qd, qdd[, sign][, current_abs]) -> power terms (n,) each``: electrical, copper,
    gear_loss, friction, rotor_kinetic, link (see :meth:`JointDrive.powers`); ``signed`` /
    ``current_abs``: the friction sign and ``|i|`` are inputs (the law of a stage's NLP), else
    smoothed."""
    V, i, qd, qdd = (ca.SX.sym(k, n) for k in ("V", "i", "qd", "qdd"))
    sg = ca.SX.sym("sign", n) if signed else None
    ia = ca.SX.sym("current_abs", n) if current_abs else None
    p = drive.powers(V, i, qd, qdd, sg, ia)
    names = list(p)
    ins = [V, i, qd, qdd] + [x for x in (sg, ia) if x is not None]
    in_names = ["V", "i", "qd", "qdd"] + (["sign"] if signed else [])
    in_names += ["current_abs"] if current_abs else []
    return ca.Function("powers", ins, [p[k] for k in names], in_names, names)


#: ``summary.json`` ``energy_law`` values: the friction sign of the set-valued Coulomb law (the
#: NLP's sign variables, ``sgn(qd)`` wherever a joint moves) or the smoothed one, and ``|i|``
#: exact or smoothed
SIGN_LAWS = ("set-valued", "tanh(qd/w)")
CURRENT_ABS_LAWS = ("|i|", "sqrt(i^2+eps^2)-eps")


def energy_law(drive: JointDrive, exact_sign: bool, exact_current_abs: bool) -> dict[str, Any]:
    """How a stage's friction and gear losses are booked (``summary.json`` ``energy_law``): the
    law its NLP solved.  ``friction_sign`` (:data:`SIGN_LAWS`) with the smoothing width
    ``sign_width_rad_s``; ``current_abs`` (:data:`CURRENT_ABS_LAWS`) with ``current_abs_eps_A``.
    The losses per joint are ``c s(qd) qd + b qd^2`` and ``(1 - eta) n k_t a(i) s(qd) qd``."""
    return {
        "friction_sign": SIGN_LAWS[0] if exact_sign else SIGN_LAWS[1],
        "sign_width_rad_s": float(drive.friction.sign_width),
        "current_abs": CURRENT_ABS_LAWS[0] if exact_current_abs else CURRENT_ABS_LAWS[1],
        "current_abs_eps_A": CURRENT_ABS_EPS,
    }


def energy_terms(
    drive: JointDrive,
    w: np.ndarray,
    V: np.ndarray,
    i: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    sign: np.ndarray | None = None,
    current_abs: np.ndarray | None = None,
) -> dict[str, float]:
    """Integrals (J) of the power terms over the grid with quadrature weights ``w`` (P,).

    ``V, i, qd, qdd`` are ``(n, P)``; ``sign`` (n, P): the friction sign of the solution (the
    set-valued Coulomb law: +-1 where a joint moves, anything in [-1, 1] where it stands,
    ``qd = 0``), ``current_abs`` (n, P): the ``|i|`` its gear loss used; ``None`` is the smoothed
    law (``tanh(qd / w)``, :func:`~kamambare_ocp.motor.smooth_abs`).  Adds ``regenerated`` (J
    fed back, >= 0) and ``electrical_positive`` (J drawn from the supply when regeneration is
    lost).
    """
    n, P = V.shape
    f = power_function(drive, n, sign is not None, current_abs is not None).map(P)
    out = f(V, i, qd, qdd, *[x for x in (sign, current_abs) if x is not None])
    names = ["electrical", "copper", "gear_loss", "friction", "rotor_kinetic", "link"]
    res = {k: float(np.array(v).sum(axis=0) @ w) for k, v in zip(names, out, strict=True)}
    pe = V * i
    res["electrical_positive"] = float(np.maximum(pe, 0).sum(axis=0) @ w)
    res["regenerated"] = float(-np.minimum(pe, 0).sum(axis=0) @ w)
    res["copper_friction"] = res["copper"] + res["gear_loss"] + res["friction"]
    return res


def smooth_bump(s: np.ndarray) -> np.ndarray:
    """``sin(pi s)``: a perturbation that vanishes at both ends."""
    return np.sin(np.pi * s)


def quintic(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rest-to-rest quintic ``10 s^3 - 15 s^4 + 6 s^5`` and its first two derivatives."""
    return (
        10 * s**3 - 15 * s**4 + 6 * s**5,
        30 * s**2 - 60 * s**3 + 30 * s**4,
        60 * s - 180 * s**2 + 120 * s**3,
    )


def combine_rounds(
    sol: Any, rounds: list[dict[str, Any]], t0: float, key: str = "rounds", **extra: Any
) -> Any:
    """The last :class:`~kamambare_ocp.transcription.Solution` of a sequence of solves with
    the iterations of all ``rounds`` added up, the wall time since ``t0`` (``time.perf_counter``)
    and the rounds (and ``extra``) in its stats under ``key``."""
    stats = dict(sol.stats)
    stats[key] = rounds
    stats.update(extra)
    return dataclasses.replace(
        sol,
        iterations=sum(r["iterations"] for r in rounds),
        solve_time=time.perf_counter() - t0,
        stats=stats,
    )


#: which energy term each objective of the problem file minimises (see :func:`energy_terms`)
OBJECTIVE_TERMS = {
    "copper": "copper",
    "copper_friction": "copper_friction",
    "electrical": "electrical",
    "electrical_no_regen": "electrical_positive",
}


def baseline_report(
    kind: str,
    problem: Any,
    drive: JointDrive,
    w: np.ndarray,
    V: np.ndarray,
    i: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    tol: float = 0.0,
) -> dict[str, Any]:
    """The energy report of a reference motion (a stage's baseline): its objective value (J,
    the problem's objective), every energy term, the peak current (A) and voltage (V), and
    whether they are within the problem's limits (to ``tol``).  Arrays as in
    :func:`energy_terms`."""
    e = energy_terms(drive, w, V, i, qd, qdd)
    lim = problem.limits
    i_max, v_max = float(np.abs(i).max()), float(np.abs(V).max())
    return {
        "kind": kind,
        "objective": e[OBJECTIVE_TERMS[problem.objective]],
        "energies": e,
        "max_abs_current": i_max,
        "max_abs_voltage": v_max,
        "within_limits": bool(i_max <= lim.current_max + tol and v_max <= lim.voltage_max + tol),
    }


def with_grip_pass(sol: Any, sol2: Any, worst: float) -> Any:
    """The optimum ``sol2`` of the pass with the grip envelope's rows, carrying the rounds,
    the iterations and the solve time of both passes (``sol``: the pass without the rows) and
    the worst envelope use without them in its stats."""
    first = list(sol.stats.get("rounds", []))
    rounds = first + [{**r, "strategy": f"grip_rows/{r['strategy']}"} for r in sol2.stats["rounds"]]
    total = sum(int(r["iterations"]) for r in rounds)
    out = dataclasses.replace(sol2, iterations=total, solve_time=sol.solve_time + sol2.solve_time)
    out.stats["rounds"] = rounds
    out.stats["grip_use_without_rows"] = worst
    return out

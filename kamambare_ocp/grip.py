"""The grippers' holding envelope: rows of the OCP, the share of the envelope used, and the
static check that refuses an envelope the robot cannot satisfy even at rest.

The wrench ``w = [f; m]`` (N, N m) is the one the surface applies on a clinging gripper at its
gripping point A; in the gripper's own frame (``w_g = [R_A^T f; R_A^T m]``, z along the surface
normal, away from the surface) its components are

* ``pull``: the pull-off force ``-f_z`` (``f_z > 0``: the gripper is pressed on the surface);
* ``shear``: ``|(f_x, f_y)|`` against ``friction * f_z + shear_adhesion`` (Coulomb friction
  plus what claws, spines or adhesion hold at zero normal force, a second-order cone);
* ``peel``: the in-plane moment ``|(m_x, m_y)|`` that peels the gripper off;
* ``twist``: ``|m_z|`` about the normal.

The robot description's ``grip`` section (:class:`~kamambare_ocp.robot.Grip`) gives the
capacities; the constraint keeps every component's *share of the capacity* at or below
``1 / safety_factor``.  The norms are smoothed (``sqrt(x^2 + y^2 + eps^2)``), which only
tightens the rows (by ``SHEAR_EPS``, ``MOMENT_EPS``).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from .errors import InputError
from .robot import Grip

COMPONENTS = ("pull", "shear", "peel", "twist")
#: N, smoothing of the shear norm (the row is tighter by at most this)
SHEAR_EPS = 1e-2
#: N m, smoothing of the peel-moment norm
MOMENT_EPS = 1e-3
#: row scales (N, N, N m, N m)
ROW_SCALE = (10.0, 10.0, 1.0, 1.0)


def gripper_frame_wrench(R_A: np.ndarray, w: Any) -> Any:
    """The wrench ``w`` (6,) or (6, P) given in {O} axes, in the gripper frame ``R_A`` (3, 3)
    (CasADi expressions or NumPy arrays)."""
    if isinstance(w, np.ndarray):
        return np.vstack([R_A.T @ w[:3], R_A.T @ w[3:]])
    R = ca.DM(R_A)
    return ca.vertcat(R.T @ w[:3], R.T @ w[3:])


def envelope_rows(grip: Grip, wg: Any) -> tuple[Any, list[float], list[float], list[float]]:
    """Path rows (4,) of one gripper's wrench ``wg`` (6,, gripper frame) with bounds and scales:
    pull-off ``f_z >= -F/s``, shear and peel slack ``>= 0``, twist ``|m_z| <= T/s``."""
    s = grip.safety_factor
    shear = ca.sqrt(wg[0] ** 2 + wg[1] ** 2 + SHEAR_EPS**2)
    peel = ca.sqrt(wg[3] ** 2 + wg[4] ** 2 + MOMENT_EPS**2)
    rows = ca.vertcat(
        wg[2],
        (grip.friction * wg[2] + grip.shear_adhesion) / s - shear,
        grip.peel_moment / s - peel,
        wg[5],
    )
    t = grip.twist_moment / s
    return rows, [-grip.pull_off / s, 0.0, 0.0, -t], [np.inf, np.inf, np.inf, t], list(ROW_SCALE)


def envelope_use(grip: Grip, wg: np.ndarray) -> dict[str, np.ndarray]:
    """Share of the capacity used by each component (P,) of wrenches ``wg`` (6, P), gripper
    frame; the constraint keeps each at or below ``1 / safety_factor``.  Shear with a capacity
    ``friction f_z + shear_adhesion <= 0`` counts as ``inf`` (unless there is no shear)."""
    wg = np.asarray(wg, float).reshape(6, -1)
    shear = np.hypot(wg[0], wg[1])
    cap = grip.friction * wg[2] + grip.shear_adhesion
    with np.errstate(divide="ignore", invalid="ignore"):
        su = np.where(cap > 0, shear / np.where(cap > 0, cap, 1.0), np.where(shear > 0, np.inf, 0))
    return {
        "pull": np.maximum(-wg[2], 0.0) / grip.pull_off,
        "shear": su,
        "peel": np.hypot(wg[3], wg[4]) / grip.peel_moment,
        "twist": np.abs(wg[5]) / grip.twist_moment,
    }


def grip_columns(grip: Grip, wrenches: dict[int, np.ndarray]) -> dict[str, np.ndarray]:
    """Trajectory columns ``leg<l>_grip_<component>`` (share of the capacity used) and
    ``leg<l>_grip_use`` (the largest) of gripper-frame wrenches ``{leg: (6, P)}``."""
    cols: dict[str, np.ndarray] = {}
    for leg, wg in wrenches.items():
        use = envelope_use(grip, wg)
        for c in COMPONENTS:
            cols[f"leg{leg}_grip_{c}"] = use[c]
        cols[f"leg{leg}_grip_use"] = np.max(np.vstack([use[c] for c in COMPONENTS]), axis=0)
    return cols


def grip_summary(grip: Grip, columns: dict[str, np.ndarray]) -> dict[str, Any] | None:
    """``summary.json["grip"]``: per gripper and component the largest share of the capacity
    used and when, the allowed share ``1 / safety_factor`` and whether it holds (1e-6)."""
    legs = sorted(int(k[3]) for k in columns if k.endswith("_grip_use"))
    if not legs:
        return None
    t = columns["time"]
    allowed = 1.0 / grip.safety_factor
    out: dict[str, Any] = {"allowed_use": allowed, "enforced": grip.enforce, "grippers": {}}
    worst = 0.0
    for leg in legs:
        per: dict[str, Any] = {}
        for c in COMPONENTS:
            v = columns[f"leg{leg}_grip_{c}"]
            k = int(np.argmax(v))
            per[c] = {"max_use": float(v[k]), "time_s": float(t[k])}
        m = float(columns[f"leg{leg}_grip_use"].max())
        per["max_use"] = m
        worst = max(worst, m)
        out["grippers"][f"leg{leg}"] = per
    out["max_use"] = worst
    out["holds"] = bool(worst <= allowed * (1 + 1e-6))
    return out


def least_use_at_rest(
    grip: Grip,
    balance: ca.Function,
    frames: dict[int, np.ndarray],
    n_torque: int,
    torque_max: np.ndarray,
) -> dict[str, Any]:
    """The torque split at rest that uses the least of the envelope (largest share over both
    grippers and components), by a small NLP.

    ``balance(tau, lambda) -> (residual (n,), {leg: wrench (6,) in {O}})`` as one Function with
    outputs ``[residual, w_leg_a, w_leg_b]`` in the order of ``frames`` (``{leg: R_A}``);
    ``tau`` (``n_torque``,) within ``+-torque_max``.  Returns ``use`` (the least largest
    share), ``leg`` and ``component`` of the most binding one and the uses there.
    """
    tau, lam, t = ca.SX.sym("tau", n_torque), ca.SX.sym("lambda", 6), ca.SX.sym("t")
    outs = balance(tau, lam)
    res, ws = outs[0], outs[1:]
    g, lbg, ubg, names = [res / 10.0], [0.0] * res.numel(), [0.0] * res.numel(), []
    for (leg, R), w in zip(frames.items(), ws, strict=True):
        wg = gripper_frame_wrench(R, w)
        shear = ca.sqrt(wg[0] ** 2 + wg[1] ** 2 + SHEAR_EPS**2)
        peel = ca.sqrt(wg[3] ** 2 + wg[4] ** 2 + MOMENT_EPS**2)
        g += [
            -wg[2] / grip.pull_off - t,
            shear - t * (grip.friction * wg[2] + grip.shear_adhesion),
            peel / grip.peel_moment - t,
            wg[5] / grip.twist_moment - t,
            -wg[5] / grip.twist_moment - t,
        ]
        names += [(leg, c) for c in ("pull", "shear", "peel", "twist", "twist")]
        lbg += [-np.inf] * 5
        ubg += [0.0] * 5
    x = ca.vertcat(tau, lam, t)
    solver = ca.nlpsol(
        "least_grip_use",
        "ipopt",
        {"x": x, "f": t, "g": ca.vertcat(*g)},
        {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-10}},
    )
    tm = np.asarray(torque_max, float)
    lbx = np.r_[-tm, np.full(6, -1e4), 0.0]
    ubx = np.r_[tm, np.full(6, 1e4), 1e3]
    r = solver(x0=np.r_[np.zeros(n_torque + 6), 1.0], lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    ok = solver.stats()["success"]
    lam_g = np.array(r["lam_g"], float).ravel()[res.numel() :]
    k = int(np.argmax(lam_g))
    leg, comp = names[k]
    xv = np.array(r["x"], float).ravel()
    wv = [
        np.array(w, float).ravel() for w in balance(xv[:n_torque], xv[n_torque : n_torque + 6])[1:]
    ]
    uses = {
        lg: {
            c: float(u[0])
            for c, u in envelope_use(grip, gripper_frame_wrench(R, w[:, None])).items()
        }
        for (lg, R), w in zip(frames.items(), wv, strict=True)
    }
    return {"use": float(xv[-1]) if ok else np.inf, "leg": leg, "component": comp, "uses": uses}


def refuse_envelope(grip: Grip, least: dict[str, Any], where: str) -> None:
    """Raise :class:`InputError` naming the gripper and the component when the least share of
    the envelope at rest (:func:`least_use_at_rest` or a fixed split) exceeds the allowed one."""
    allowed = 1.0 / grip.safety_factor
    if least["use"] <= allowed * (1 + 1e-6):
        return
    leg, comp = least["leg"], least["component"]
    field = {
        "pull": "pull_off",
        "shear": "shear_adhesion",
        "peel": "peel_moment",
        "twist": "twist_moment",
    }[comp]
    u = least["uses"].get(leg, {}).get(comp, least["use"])
    raise InputError(
        f"robot.grip.{field}",
        f"the leg {leg} gripper cannot hold the robot still at the {where}: its {comp} needs "
        f"{100 * u:.0f} % of the envelope, {100 * allowed:.0f} % allowed (safety factor "
        f"{grip.safety_factor:g})",
    )


__all__ = [
    "COMPONENTS",
    "MOMENT_EPS",
    "SHEAR_EPS",
    "envelope_rows",
    "envelope_use",
    "grip_columns",
    "grip_summary",
    "gripper_frame_wrench",
    "least_use_at_rest",
    "refuse_envelope",
]

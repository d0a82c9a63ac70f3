"""Verification of a saved result: does the trajectory do what the summary claims?

:func:`verify_columns` (the ``verify`` command, through
:func:`kamambare_ocp.results.verify_result`) checks a result with the package's models but none
of the solver's code paths:

* **re-simulation** (the stage's registered replay, :func:`kamambare_ocp.replay.replay`,
  CVODES): the saved voltages drive the robot model open loop from the saved initial state; the
  drift is stated at the gripper tips (swing) or the platform centre (pushing stage) as a
  Euclidean distance in metres, over the stage and at the end against the problem's target
  foothold / target platform position (the landing error), and in joint radians; a simulated
  gripper (swing) or chain point (pushing stage) below the surface ``z = 0`` by more than
  :attr:`Tolerances.surface_m` is a penetration;
* **poses**: the saved start and end configurations against the problem's footholds (swing:
  gripper tips by forward kinematics of the saved angles, ``theta4 = phi``) or its platform
  start and target (pushing stage: position and yaw by forward kinematics, the loop closure of
  the saved angles), both at rest; the saved tip / platform columns against the forward
  kinematics of the saved angles;
* **electrical equation**: the saved currents against the saved voltages and rates through
  ``V = R i + L di/dt + k_e n qd``, discretised as the transcription does (Radau: the derivative
  of the interval's polynomial at its collocation points; Hermite-Simpson and trapezoidal: their
  defect equations), in volts; pointwise for the quasi-static model;
* **energies**: ``summary.json``'s copper and electrical energies and objective against the
  integrals of the CSV's currents and voltages with quadrature weights recomputed here (the
  integrals of the interval's Lagrange basis, i.e. the transcription's rule); the exact integral
  of the interpolated powers (Gauss-Legendre) is reported as the discretisation uncertainty of
  those energies; when the summary records its ``energy_law``, the gear-mesh and joint friction
  losses too, recomputed from the CSV's rates and currents under that law;
* **checksum**: the SHA-256 of ``trajectory.csv`` stored in the summary at save time binds the
  two files.

The acceptance (:func:`failures`) is the same wherever a report is judged.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError
from .kinematics import JOINT_NAMES
from .robot import Robot, robot_from_dict
from .spec import Problem, problem_from_dict
from .transcription import grid_from_times, lagrange_basis

SUMMARY = "summary.json"
TRAJECTORY = "trajectory.csv"
#: key of the trajectory checksum in ``summary.json``
CHECKSUM_KEY = "trajectory_sha256"


@dataclass(frozen=True)
class Tolerances:
    """What a result may be off by and still pass.

    Attributes
    ----------
    position_m
        Gripper tip (swing) or platform centre (pushing stage) against the saved motion and the
        problem's targets, m (a foothold a user accepts: 1 mm).
    joint_rad
        Joint angles against the saved ones, rad (secondary: 10 mrad, ~1.5 mm at the tip of an
        extended leg).
    surface_m
        Depth below the surface ``z = 0`` counted as penetration, m: of a gripper in flight
        (its saved height above ``replay.swing.CONTACT_BAND``) or a chain point.  At lift-off
        and touch-down a gripper's depth (the replay has no contact: it meets the surface early
        or late) counts against ``position_m``, as its landing error does.
    rest_rate
        Joint rates at both ends (the stages start and end at rest), rad/s.
    voltage_v
        Residual of the electrical equation, V.
    energy_rel
        Relative difference of a summary energy from its recomputation.
    """

    position_m: float = 1e-3
    joint_rad: float = 1e-2
    surface_m: float = 1e-5
    rest_rate: float = 1e-6
    voltage_v: float = 1e-4
    energy_rel: float = 1e-6

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise InputError(name, f"must be a positive finite number, got {value!r}")


# ------------------------------------------------------------------------------ helpers
def _grid(problem: Problem, t: np.ndarray):  # noqa: ANN202 - Grid or None
    """The saved grid, read from the time column (it may be nonuniform); None if it is not a
    grid of the problem's scheme."""
    tr = problem.transcription
    try:
        return grid_from_times(tr.method, tr.degree, t)
    except ValueError:
        return None


def _motor_names(problem: Problem, summary: dict[str, Any]) -> list[str]:
    motors = summary.get("motors")
    if isinstance(motors, dict) and motors:
        return list(motors)
    if problem.stage == "leg_on_air":
        return [f"leg{s.leg}_{j}" for s in problem.leg_on_air.swing for j in JOINT_NAMES]
    raise InputError(SUMMARY, "no 'motors' section naming the driven motors")


def _stack(columns: dict[str, np.ndarray], names: list[str], suffix: str = "") -> np.ndarray:
    try:
        return np.array([columns[f"{k}{suffix}"] for k in names], float)
    except KeyError as exc:
        raise InputError(TRAJECTORY, f"missing column {exc.args[0]}") from None


def interval_weights(tau: np.ndarray) -> np.ndarray:
    """Integrals over [0, 1] of the Lagrange basis on the points ``tau`` (exact, by
    Gauss-Legendre with enough points): the quadrature rule of the transcriptions."""
    x, w = np.polynomial.legendre.leggauss(len(tau) + 1)
    return (0.5 * w) @ lagrange_basis(tau, 0.5 * (x + 1))


def file_checksum(path: str | Path) -> str:
    """SHA-256 (hex) of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


# ------------------------------------------------------------------------------ checks
def check_electrical(
    problem: Problem, robot: Robot, summary: dict[str, Any], columns: dict[str, np.ndarray]
) -> dict[str, Any]:
    """Largest residual (V) of ``V = R i + L di/dt + k_e n qd`` on the saved columns.

    Full model: discretised as the transcription discretises ``di/dt`` (module docstring);
    quasi-static: at every point.  Returns ``max_residual_v`` and the motor and time of it.
    """
    m = robot.motor
    mot = _motor_names(problem, summary)
    t = np.asarray(columns["time"], float)
    V, i = _stack(columns, mot, "_voltage"), _stack(columns, mot, "_current")
    qd = _stack(columns, mot, "_rate")
    f = V - m.resistance * i - m.emf_constant * m.gear_ratio * qd  # = L di/dt
    if problem.electrical_model == "quasi_static":
        res, where = np.abs(f), np.arange(len(t))
    else:
        g = _grid(problem, t)
        if g is None:
            raise InputError(TRAJECTORY, "the time column is not the grid of the problem")
        L, tau = m.inductance, g.tau
        rows, where = [], []
        for k, h in enumerate(g.lengths):  # per interval: the grid may be nonuniform
            idx = g.interval_points(k)
            if g.method == "radau":
                D = _diff_matrix(tau)[1:]
                rows.append(L * (i[:, idx] @ D.T) / h - f[:, idx[1:]])
                where.extend(idx[1:])
            elif g.method == "hermite_simpson":
                a, c, b = idx
                r1 = L * (i[:, b] - i[:, a]) / h - (f[:, a] + 4 * f[:, c] + f[:, b]) / 6
                r2 = L * (i[:, c] - 0.5 * (i[:, a] + i[:, b])) / h - (f[:, a] - f[:, b]) / 8
                rows.append(np.column_stack([r1, r2]))
                where.extend([c, c])
            else:
                a, b = idx
                rows.append((L * (i[:, b] - i[:, a]) / h - 0.5 * (f[:, a] + f[:, b]))[:, None])
                where.append(b)
        res, where = np.abs(np.hstack(rows)), np.array(where)
    r, c = np.unravel_index(int(np.argmax(res)), res.shape)
    return {
        "max_residual_v": float(res.max()),
        "worst_motor": mot[r],
        "worst_time_s": float(t[where[c]]),
    }


def _diff_matrix(tau: np.ndarray) -> np.ndarray:
    """``D[i, j] = l_j'(tau_i)`` of the Lagrange basis on ``tau`` (finite-difference-free)."""
    n = len(tau)
    D = np.zeros((n, n))
    for j in range(n):
        others = [r for r in range(n) if r != j]
        poly = np.poly1d([1.0])
        for r in others:
            poly = poly * np.poly1d([1.0, -tau[r]]) / (tau[j] - tau[r])
        D[:, j] = poly.deriv()(tau)
    return D


def check_energies(
    problem: Problem, robot: Robot, summary: dict[str, Any], columns: dict[str, np.ndarray]
) -> dict[str, Any]:
    """The summary's copper and electrical energies (J) and objective against the CSV.

    Returns per term the summary's value, the recomputed one, their relative difference, and
    ``discretisation_uncertainty`` (relative difference between the rule and the exact integral
    of the interpolated powers).
    """
    mot = _motor_names(problem, summary)
    t = np.asarray(columns["time"], float)
    V, i = _stack(columns, mot, "_voltage"), _stack(columns, mot, "_current")
    R = robot.motor.resistance
    g = _grid(problem, t)
    if g is None:
        raise InputError(TRAJECTORY, "the time column is not the grid of the problem")
    wl = interval_weights(g.tau)
    xg, wg = np.polynomial.legendre.leggauss(2 * len(g.tau) + 2)
    B = lagrange_basis(g.tau, 0.5 * (xg + 1))
    law = summary.get("energy_law")
    qd = _stack(columns, mot, "_rate") if law else None
    rule = {"copper": 0.0, "electrical": 0.0}
    rule.update(dict.fromkeys(("gear_loss", "friction") if law else (), 0.0))
    exact = dict.fromkeys(rule, 0.0)
    for k, h in enumerate(g.lengths):  # per interval: the grid may be nonuniform
        idx = g.interval_points(k)
        ik, vk = i[:, idx], V[:, idx]
        ig, vg = ik @ B.T, vk @ B.T
        pw = {"copper": R * ik**2, "electrical": vk * ik}
        pg = {"copper": R * ig**2, "electrical": vg * ig}
        if law:
            pw.update(loss_powers(robot, law, ik, qd[:, idx]))
            pg.update(loss_powers(robot, law, ig, qd[:, idx] @ B.T))
        for term in rule:
            rule[term] += h * float(pw[term].sum(axis=0) @ wl)
            exact[term] += 0.5 * h * float(pg[term].sum(axis=0) @ wg)
    saved = summary.get("energies_J") or {}
    out: dict[str, Any] = {}
    for term, value in rule.items():
        s = saved.get(term)
        out[term] = {
            "summary_J": s,
            "recomputed_J": value,
            "relative_difference": _rel(s, value),
            "discretisation_uncertainty": abs(exact[term] - value) / max(abs(value), 1e-12),
        }
    obj_name = summary.get("objective_name", problem.objective)
    if obj_name in rule:
        s = summary.get("objective")
        out["objective"] = {
            "summary_J": s,
            "recomputed_J": rule[obj_name],
            "relative_difference": _rel(s, rule[obj_name]),
        }
    return out


def loss_powers(
    robot: Robot, law: dict[str, Any], i: np.ndarray, qd: np.ndarray
) -> dict[str, np.ndarray]:
    """Gear-mesh and joint friction loss powers (W, the shape of ``i`` and ``qd``: A, rad/s)
    under a summary's ``energy_law``, written out here from the robot's constants:
    ``friction = c s(qd) qd + b qd^2`` and ``gear_loss = (1 - eta) n k_t a(i) s(qd) qd``, where
    ``s(qd) qd`` is ``|qd|`` for the set-valued sign (the NLP's sign is ``sgn(qd)`` wherever
    a joint moves, and the product vanishes where it stands) or ``tanh(qd / w) qd``, and
    ``a(i)`` is ``|i|`` or ``sqrt(i^2 + eps^2) - eps``."""
    try:
        exact_sign = law["friction_sign"] == "set-valued"
        sq = np.abs(qd) if exact_sign else np.tanh(qd / float(law["sign_width_rad_s"])) * qd
        eps = float(law["current_abs_eps_A"])
        a = np.abs(i) if law["current_abs"] == "|i|" else np.sqrt(i**2 + eps**2) - eps
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(SUMMARY, f"energy_law is not a law of the losses ({exc})") from None
    m, f = robot.motor, robot.friction
    gear = (1 - m.gear_efficiency) * m.gear_ratio * m.torque_constant * a * sq
    return {"gear_loss": gear, "friction": f.coulomb * sq + f.viscous * qd**2}


def _max_distance(d: np.ndarray, axis: int) -> float:
    """Largest Euclidean norm along ``axis`` (inf if a column is missing or not finite)."""
    n = np.linalg.norm(d, axis=axis)
    return float(n.max()) if np.isfinite(n).all() else math.inf


def _rel(saved: Any, value: float) -> float:
    if not isinstance(saved, (int, float)) or not math.isfinite(saved):
        return math.inf
    return abs(saved - value) / max(abs(value), 1e-12)


def check_poses(problem: Problem, robot: Robot, columns: dict[str, np.ndarray]) -> dict[str, Any]:
    """The saved start and end configurations against the problem (m, rad, rad/s)."""
    if problem.stage == "leg_on_air":
        return _swing_poses(problem, robot, columns)
    return _pushing_poses(problem, robot, columns)


def _swing_poses(problem: Problem, robot: Robot, columns: dict[str, np.ndarray]) -> dict[str, Any]:
    from .replay.swing import swing_tips

    spec = problem.leg_on_air
    names = [f"leg{s.leg}_{j}" for s in spec.swing for j in JOINT_NAMES]
    q, qd = _stack(columns, names), _stack(columns, names, "_rate")
    tips = swing_tips(robot, problem, q)
    # the ends the problem asks for: its given angles (a lifted start, gait.py) or the footholds
    phi = math.radians(spec.gripper_angle_deg)
    given = {
        which: np.column_stack(
            [np.asarray(getattr(sw, f"{which}_angles") or np.nan * np.ones(4)) for sw in spec.swing]
        ).T.reshape(-1, 1)
        for which in ("start", "target")
    }
    ends = {w: swing_tips(robot, problem, np.nan_to_num(g)) for w, g in given.items()}
    start, end, col = 0.0, 0.0, 0.0
    th4 = []
    for sw in spec.swing:
        p = tips[sw.leg]
        p0 = ends["start"][sw.leg][:, 0] if sw.start_angles else np.array([*sw.start, 0.0])
        p1 = ends["target"][sw.leg][:, 0] if sw.target_angles else np.array([*sw.target, 0.0])
        start = max(start, float(np.linalg.norm(p[:, 0] - p0)))
        end = max(end, float(np.linalg.norm(p[:, -1] - p1)))
        saved = np.array([columns.get(f"leg{sw.leg}_tip_{a}", np.nan) for a in "xyz"], float)
        col = max(col, _max_distance(saved - p, axis=0))
        th4.append(sw.start_angles[3] if sw.start_angles else phi)
    q4 = q[3::4]
    return {
        "start_tip_error_m": start,
        "end_tip_error_m": end,
        "gripper_angle_error_rad": float(np.abs(q4[:, [0, -1]] - np.array(th4)[:, None]).max()),
        "end_rate_rad_s": float(np.abs(qd[:, [0, -1]]).max()),
        "tip_columns_error_m": col,
    }


def _pushing_poses(
    problem: Problem, robot: Robot, columns: dict[str, np.ndarray]
) -> dict[str, Any]:
    from .stages.pushing_setup import setup_pushing

    st = setup_pushing(problem, robot)
    cc = st.chain
    q, qd = _stack(columns, st.joint_names), _stack(columns, st.joint_names, "_rate")
    spec = st.spec
    ends = []
    for k, P, yaw in ((0, spec.start, st.yaw_start), (-1, spec.target, st.yaw_target)):
        p, y = cc.platform_pose(q[:, k])
        dy = (y - yaw + math.pi) % (2 * math.pi) - math.pi
        ends.append((float(np.linalg.norm(p - np.asarray(P, float))), abs(dy)))
    plat = np.array([np.array(cc.kinematics(q[:, k])[0], float)[:3, 3] for k in range(q.shape[1])])
    saved = np.array([columns.get(f"platform_{a}", np.nan) for a in "xyz"], float).T
    weld = np.array([np.array(cc.closure(q[:, k]), float).ravel() for k in range(q.shape[1])])
    return {
        "start_platform_error_m": ends[0][0],
        "end_platform_error_m": ends[1][0],
        "start_yaw_error_rad": ends[0][1],
        "end_yaw_error_rad": ends[1][1],
        "end_rate_rad_s": float(np.abs(qd[:, [0, -1]]).max()),
        "closure_position_error_m": float(np.linalg.norm(weld[:, :3], axis=1).max()),
        "closure_orientation_error_rad": float(np.abs(weld[:, 3:]).max()),
        "platform_columns_error_m": _max_distance(saved - plat, axis=1),
    }


def resimulate(problem: Problem, robot: Robot, columns: dict[str, np.ndarray]) -> dict[str, Any]:
    """The open-loop re-simulation's report without its arrays (see the stage simulations)."""
    from .replay import replay

    if not all(np.isfinite(np.asarray(v, float)).all() for v in columns.values()):
        return {"failed_at": 0.0, "error": f"{TRAJECTORY} holds values that are not finite"}
    try:
        out = replay(problem, robot, columns)
    except RuntimeError as exc:  # CVODES gave up (the swing integrates without a fallback)
        return {"failed_at": 0.0, "error": f"integrator failure ({str(exc)[:120]})"}
    return {k: v for k, v in out.items() if not isinstance(v, np.ndarray)}


def tolerances_from(args: Any) -> Tolerances:
    """The :class:`Tolerances` of a command line (``--tolerance``, ``--joint-tolerance``,
    ``--surface-tolerance``; the other fields at their defaults)."""
    return Tolerances(
        position_m=args.tolerance,
        joint_rad=args.joint_tolerance,
        surface_m=args.surface_tolerance,
    )


# ------------------------------------------------------------------------------ acceptance
def failures(report: dict[str, Any], tol: Tolerances) -> list[str]:
    """Every reason the report fails, in words (empty: verified)."""
    out: list[str] = []

    def over(value: Any, limit: float, what: str, unit: str, scale: float = 1.0) -> None:
        if value is None:
            return
        if not (isinstance(value, (int, float)) and math.isfinite(value)) or value > limit:
            out.append(f"{what} {_fmt(value, scale)} {unit} exceeds {_fmt(limit, scale)} {unit}")

    sim = report.get("resimulation") or {}
    if sim.get("error"):
        out.append(f"the re-simulation could not run: {sim['error']}")
    elif sim.get("failed_at") is not None:
        out.append(
            f"the re-simulation stopped at t = {sim['failed_at']:.3g} s (integrator failure)"
        )
    mm = 1e3
    over(sim.get("landing_error"), tol.position_m, "landing error", "mm", mm)
    for key, what in (("max_tip_drift", "gripper drift"), ("max_platform_drift", "platform drift")):
        over(sim.get(key), tol.position_m, what, "mm", mm)
    over(sim.get("max_joint_drift"), tol.joint_rad, "joint drift", "rad")
    tip = "min_tip_height_in_flight" if "contact_depth" in sim else "min_tip_height"
    for key, what in ((tip, "gripper"), ("min_point_height", "chain point")):
        z = sim.get(key)
        if z is not None and not z >= -tol.surface_m:
            out.append(f"the re-simulated {what} goes {_fmt(-z, mm)} mm into the surface")
    depth = sim.get("contact_depth")
    if depth is not None and not depth <= tol.position_m:
        out.append(
            f"the re-simulated gripper meets the surface {_fmt(depth, mm)} mm deep at lift-off or "
            f"touch-down, beyond {_fmt(tol.position_m, mm)} mm"
        )
    poses = report.get("poses") or {}
    for key, value in poses.items():
        if key.endswith("_m"):
            over(value, tol.position_m, key[:-2].replace("_", " "), "mm", mm)
        elif key.endswith("_rad"):
            over(value, tol.joint_rad, key[:-4].replace("_", " "), "rad")
        elif key.endswith("_rad_s"):
            over(value, tol.rest_rate, key[:-6].replace("_", " "), "rad/s")
    el = report.get("electrical") or {}
    over(el.get("max_residual_v"), tol.voltage_v, "electrical-equation residual", "V")
    for term, e in (report.get("energies") or {}).items():
        over(e.get("relative_difference"), tol.energy_rel, f"{term} energy: summary vs CSV", "")
    ck = report.get("checksum") or {}
    if not ck.get("match"):
        out.append(ck.get("reason", "trajectory checksum not verified"))
    return out


def _fmt(value: Any, scale: float = 1.0) -> str:
    try:
        return f"{float(value) * scale:.3g}"
    except (TypeError, ValueError):
        return repr(value)


def verify_columns(
    summary: dict[str, Any],
    columns: dict[str, np.ndarray],
    tol: Tolerances | None = None,
    *,
    checksum: str | None = None,
    simulate: bool = True,
) -> dict[str, Any]:
    """Check a result held in memory; ``checksum``: the SHA-256 of its CSV file (``None``:
    the binding is not checked).  Returns the report with ``passed`` and ``failures``."""
    tol = tol or Tolerances()
    if not isinstance(summary, dict):
        raise InputError(SUMMARY, "not a JSON object")
    try:
        problem = problem_from_dict(summary["problem"])
        robot = robot_from_dict(summary["robot"])  # exactly the parameters that were used
    except KeyError as exc:
        raise InputError(SUMMARY, f"missing key {exc.args[0]!r}") from None
    report: dict[str, Any] = {"tolerances": asdict(tol)}
    report["poses"] = check_poses(problem, robot, columns)
    report["electrical"] = check_electrical(problem, robot, summary, columns)
    report["energies"] = check_energies(problem, robot, summary, columns)
    if checksum is None:
        report["checksum"] = {"match": True, "reason": "not checked (result in memory)"}
    else:
        stored = summary.get(CHECKSUM_KEY)
        report["checksum"] = {"stored": stored, "file": checksum, "match": stored == checksum}
        if stored is None:
            report["checksum"]["reason"] = f"{SUMMARY} holds no checksum of {TRAJECTORY}"
        elif stored != checksum:
            report["checksum"]["reason"] = f"{TRAJECTORY} is not the trajectory of {SUMMARY}"
    report["resimulation"] = resimulate(problem, robot, columns) if simulate else None
    report["failures"] = failures(report, tol)
    report["passed"] = not report["failures"]
    return report


def flat_report(report: dict[str, Any]) -> dict[str, Any]:
    """The report with the re-simulation's figures at the top (``summary.json["verification"]``:
    ``max_joint_drift``, ``landing_error``, ... beside ``poses``, ``electrical``, ``energies``,
    ``checksum``, ``failures``, ``passed``, ``tolerances``)."""
    rest = {k: v for k, v in report.items() if k != "resimulation"}
    return {**(report.get("resimulation") or {}), **rest}


__all__ = [
    "CHECKSUM_KEY",
    "flat_report",
    "Tolerances",
    "check_electrical",
    "check_energies",
    "loss_powers",
    "check_poses",
    "failures",
    "file_checksum",
    "interval_weights",
    "resimulate",
    "verify_columns",
]

"""Initial guesses of the swing: a consistent motion with its currents, friction signs and
voltages from the model.

``rest`` (default): the holding pose of least copper loss (:meth:`SwingGuess.rest_pose`)
reached and left by rest-to-rest quintics as fast as ``V_max`` allows.  ``reference``: the tip
on the straight foothold chord with the tibia normal to the surface, timed by one quintic.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from ..atomic import write_text
from ..compiled import cache_dir
from ..stance import tibia_normal_ik
from ..transcription import Grid, Guess
from .common import quintic, smooth_bump

if TYPE_CHECKING:
    from .swing_rows import SwingRows

#: Ipopt options of the rest-pose NLP (part of its cache key)
REST_OPTIONS: dict[str, Any] = {"print_level": 0, "sb": "yes", "max_iter": 200, "tol": 1e-10}
#: peak rate of a guess move as a fraction of the no-load speed at V_max (docs/decisions.md)
GUESS_SPEED_FRACTION = 1.0


class SwingGuess:
    """Guesses and inverse models of a swing: ``model`` a :class:`.swing.SwingModel` (typed
    ``Any`` here so that the modules do not import each other), its candidate rows, the grid
    and the guess strategy."""

    def __init__(self, model: Any, rows: SwingRows, grid: Grid, strategy: str) -> None:
        self.model, self.rows, self.grid = model, rows, grid
        self.strategy = "rest" if strategy == "default" else strategy
        if self.strategy not in ("rest", "reference"):
            raise ValueError(f"strategy.guess {strategy!r} is not a swing guess")
        self._cache: Guess | None = None
        self._rest: np.ndarray | None = None

    def on_grid(self, grid: Grid) -> SwingGuess:
        """The same guesses on another grid (the rest pose carried over)."""
        out = SwingGuess(self.model, self.rows, grid, self.strategy)
        out._rest = self._rest
        return out

    @property
    def setup(self) -> Any:
        return self.model.setup

    @property
    def rest(self) -> np.ndarray | None:
        """The rest pose (n,) once :meth:`rest_pose` found it, else None."""
        return None if self._rest is None else self._rest.copy()

    def seed(self, rest: np.ndarray | None, guess: Guess) -> None:
        """Take the rest pose and the initial guess of this grid as known (a model cache's:
        what :meth:`rest_pose` and :meth:`initial_guess` gave for the same problem)."""
        self._rest = None if rest is None else np.asarray(rest, float).copy()
        self._cache = guess

    def _ends(self) -> tuple[np.ndarray, np.ndarray]:
        legs = self.setup.legs
        return np.concatenate([lm.q_start for lm in legs]), np.concatenate(
            [lm.q_target for lm in legs]
        )

    # ------------------------------------------------------------------ inverse models
    def link_torques(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Joint torques on the links (RNEA), N m, (n, P)."""
        st = self.setup
        P = q.shape[1]
        tau = np.zeros_like(q)
        g = ca.repmat(ca.DM(st.gravity_P), 1, P)
        for k, lm in enumerate(st.legs):
            sl = slice(4 * k, 4 * k + 4)
            tau[sl] = np.array(lm.dyn.inverse_dynamics.map(P)(q[sl], qd[sl], qdd[sl], g))
        return tau

    def currents_for(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Motor currents (A) that produce a joint motion (inverse dynamics + the robot file's
        smoothed friction model; at rest the friction does not help)."""
        tau = self.link_torques(q, qd, qdd)
        return self.setup.drive.current_for_torque(tau, qd, qdd, iterations=30)

    def coulomb_currents(
        self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, tol: float = 1e-9
    ) -> tuple[np.ndarray, np.ndarray]:
        """Currents (A) and friction signs of a joint motion under Coulomb's law with stiction.

        Moving joints: ``sigma = sgn(qd)``; joints at rest: the friction in the cone that needs
        the least current (it holds the load alone when it can).  ``|i|`` exact (not smoothed).
        """
        rb = self.setup.robot
        m, f = rb.motor, rb.friction
        nk = m.gear_ratio * m.torque_constant
        a = (1 - m.gear_efficiency) * nk
        r = (
            self.link_torques(q, qd, qdd)
            + f.viscous * qd
            + self.setup.drive.reflected_inertia() * qdd
        )
        mov = np.abs(qd) > tol
        sig = np.where(mov, np.sign(qd), 0.0)
        rp = r + f.coulomb * sig  # moving: nk i - a |i| sigma = r + c sigma
        i_mov = rp / (nk - a * sig * np.sign(rp))
        held = np.abs(r) <= f.coulomb  # at rest: least |i| with |sigma| <= 1
        i_rest = np.where(held, 0.0, np.sign(r) * (np.abs(r) - f.coulomb) / (nk + a))
        s_rest = np.where(held, -r / f.coulomb if f.coulomb > 0 else 0.0, -np.sign(r))
        return np.where(mov, i_mov, i_rest), np.where(mov, sig, s_rest)

    # ------------------------------------------------------------------ rest pose
    def _holding_cost(self) -> Any:
        """``sum R i^2`` (W) that holds the legs still at the symbolic pose ``q``."""
        md, st = self.model, self.setup
        m, f = st.robot.motor, st.robot.friction
        nk = m.gear_ratio * m.torque_constant
        z = ca.SX.zeros(4)
        tau = ca.vertcat(
            *[
                lm.dyn.inverse_dynamics(md.q4[4 * k : 4 * k + 4], z, z, ca.DM(st.gravity_P))
                for k, lm in enumerate(st.legs)
            ]
        )
        if md.friction == "coulomb":  # stuck joints: friction helps up to c + (1 - eta) n k_t |i|
            a = (1 - m.gear_efficiency) * nk
            i = ca.fmax(ca.sqrt(tau**2 + 1e-12) - f.coulomb, 0) / (nk + a)
        else:
            i = tau / nk
        return m.resistance * ca.sumsqr(i)

    def rest_pose(self, seeds: int = 0) -> np.ndarray:
        """The holding pose of least copper loss that satisfies every posture constraint.

        A small NLP in the moving joint angles: minimise the copper loss of the currents that
        hold the legs still against gravity (with the friction assist of stuck joints under
        Coulomb friction), subject to the joint limits and the geometric rows and neighbour
        distances at mid-swing; from the mid-chord, start and target poses and ``seeds``
        random poses.  Returns the full joint vector (n,).
        """
        if self._rest is not None and seeds == 0:
            return self._rest.copy()
        md, st = self.model, self.setup
        mi = md.moving_index()
        g, glb, gub = self.rows.geometry_rows()
        nlp = {"x": md.q, "f": self._holding_cost(), "g": ca.substitute(g, md.s, 0.5)}
        jl = np.array(st.robot.joint_limits.as_list() * len(st.legs))[mi]
        q0, qf = (v[mi] for v in self._ends())
        mid = self.reference_motion(np.array([0.5 * self.grid.duration]))["q"][mi, 0]
        rng = np.random.default_rng(12345)
        starts = [mid, q0, qf] + [rng.uniform(jl[:, 0], jl[:, 1]) for _ in range(seeds)]
        key = rest_pose_key(nlp, jl, glb, gub, starts)
        best = _cached_rest(key)
        if best is None or len(best) != len(mi):
            best = _solve_rest(nlp, jl, glb, gub, starts)
            _store_rest(key, best)
        out = md.held(1)[:, 0]
        out[mi] = best
        if seeds == 0:
            self._rest = out.copy()
        return out

    # ------------------------------------------------------------------ motions
    def transition_time(self, q_from: np.ndarray, q_to: np.ndarray) -> float:
        """Duration (s) of a rest-to-rest quintic whose peak rate is
        :data:`GUESS_SPEED_FRACTION` of the no-load speed at ``V_max``, at least two intervals
        and at most a fifth of ``t_f``."""
        m = self.setup.robot.motor
        w_nl = self.setup.problem.limits.voltage_max / (m.emf_constant * m.gear_ratio)
        T = 1.875 * float(np.abs(q_to - q_from).max()) / (GUESS_SPEED_FRACTION * w_nl)
        h = self.grid.duration / self.grid.intervals
        return float(np.clip(T, 2 * h, 0.2 * self.grid.duration))

    def rest_motion(self, t: np.ndarray, q_rest: np.ndarray) -> dict[str, np.ndarray]:
        """Start -> rest pose, hold, rest -> target, each move a rest-to-rest quintic of
        :meth:`transition_time`."""
        T = self.grid.duration
        q0, qf = self._ends()
        T1, T2 = self.transition_time(q0, q_rest), self.transition_time(q_rest, qf)
        q0, qf, qr = q0[:, None], qf[:, None], q_rest[:, None]
        a1, da1, dda1 = quintic(np.clip(t / T1, 0, 1))
        a2, da2, dda2 = quintic(np.clip((t - (T - T2)) / T2, 0, 1))
        return {
            "q": q0 + (qr - q0) * a1 + (qf - qr) * a2,
            "qd": (qr - q0) * da1 / T1 + (qf - qr) * da2 / T2,
            "qdd": (qr - q0) * dda1 / T1**2 + (qf - qr) * dda2 / T2**2,
        }

    def reference_motion(self, t: np.ndarray, perturb: np.ndarray | None = None) -> dict:
        """Tip on the straight chord between the footholds, the tibia normal to the surface,
        timed by a rest-to-rest quintic (``perturb`` (n,) adds ``perturb sin(pi s)``).
        Returns ``q, qd, qdd`` each ``(n, len(t))``."""
        st = self.setup
        T = self.grid.duration
        s = t / T
        sig, dsig, ddsig = quintic(s)
        out: dict[str, list[np.ndarray]] = {"q": [], "qd": [], "qdd": []}
        eps = 1e-6
        for k, lm in enumerate(st.legs):

            def q_of(sv: float, lm: Any = lm) -> np.ndarray:
                tip = lm.start + sv * (lm.target - lm.start)
                th4 = lm.q_start[3] + sv * (lm.q_target[3] - lm.q_start[3])
                return tibia_normal_ik(st.robot, lm.leg, st.pose, tip, th4)

            Q = np.unwrap(np.array([q_of(v) for v in sig]).T, axis=1)
            dQ = np.array([(q_of(v + eps) - q_of(v - eps)) / (2 * eps) for v in sig]).T
            ddQ = np.array([(q_of(v + eps) - 2 * q_of(v) + q_of(v - eps)) / eps**2 for v in sig]).T
            dQ_t = dQ * dsig / T
            ddQ_t = ddQ * (dsig / T) ** 2 + dQ * ddsig / T**2
            if perturb is not None:
                pk = perturb[4 * k : 4 * k + 4, None]
                Q = Q + pk * smooth_bump(s)
                dQ_t = dQ_t + pk * np.pi * np.cos(np.pi * s) / T
                ddQ_t = ddQ_t - pk * np.pi**2 * np.sin(np.pi * s) / T**2
            out["q"].append(Q)
            out["qd"].append(dQ_t)
            out["qdd"].append(ddQ_t)
        return {k: np.vstack(v) for k, v in out.items()}

    def guess_from_motion(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> Guess:
        """A consistent guess from a joint motion (full joint arrays): currents (and friction
        signs) from the model, voltages from the armature equation (inductance neglected)."""
        md = self.model
        mi = md.moving_index()
        if md.friction == "coulomb":
            i, sig = self.coulomb_currents(q, qd, qdd)
        else:
            i, sig = self.currents_for(q, qd, qdd), None
        V = np.array(ca.evalf(self.setup.drive.voltage(ca.DM(i), ca.DM(qd))))
        x = np.vstack([q[mi], qd[mi], i]) if md.full else np.vstack([q[mi], qd[mi]])
        z = qdd[mi] if sig is None else np.vstack([qdd[mi], sig])
        return Guess(x, z, V)

    def initial_guess(self, perturb: np.ndarray | None = None) -> Guess:
        """The guess of :attr:`strategy` on the grid; ``perturb`` (n,) shifts the rest pose
        (``rest``) or adds a bump to the reference (``reference``)."""
        if perturb is None and self._cache is not None:
            return self._cache
        t = self.grid.t
        if self.strategy == "rest":
            qr = self.rest_pose()
            if perturb is not None:
                st = self.setup
                jl = np.array(st.robot.joint_limits.as_list() * len(st.legs))
                qr = np.clip(qr + perturb, jl[:, 0], jl[:, 1])
                qr[3::4] = self.model.theta4
            ref = self.rest_motion(t, qr)
        else:
            ref = self.reference_motion(t, perturb)
        g = self.guess_from_motion(ref["q"], ref["qd"], ref["qdd"])
        if perturb is None:
            self._cache = g
        return g


def _solve_rest(
    nlp: dict[str, Any], jl: np.ndarray, glb: Any, gub: Any, starts: list[np.ndarray]
) -> np.ndarray:
    """The best feasible local minimum of the rest-pose NLP from each start (the first start
    when none succeeds)."""
    solver = ca.nlpsol(
        "rest",
        "ipopt",
        nlp,
        {
            "print_time": False,
            "ipopt": {"print_level": 0, "sb": "yes", "max_iter": 200, "tol": 1e-10},
        },
    )
    best = (np.inf, starts[0])
    for s0 in starts:
        r = solver(x0=s0, lbx=jl[:, 0], ubx=jl[:, 1], lbg=glb, ubg=gub)
        gv = np.array(r["g"]).ravel()
        viol = max(np.max(glb - gv, initial=0), np.max(gv - gub, initial=0))
        if solver.stats()["success"] and viol < 1e-6 and float(r["f"]) < best[0] - 1e-12:
            best = (float(r["f"]), np.array(r["x"]).ravel())
    return np.asarray(best[1], float)


def rest_pose_key(nlp: dict[str, Any], *arrays: Any) -> str:
    """A digest of the rest-pose NLP (its serialized functions, CasADi's version) and of its
    bounds and starts: equal keys solve the same NLP from the same points."""
    f = ca.Function("rest_pose", [nlp["x"]], [nlp["f"], nlp["g"]])
    h = hashlib.sha256(f.serialize().encode())
    h.update(f"{ca.__version__} {sorted(REST_OPTIONS.items())}".encode())
    for a in arrays:
        h.update(np.ascontiguousarray(np.asarray(a, float)).tobytes())
        h.update(b"|")
    return h.hexdigest()


#: rest poses of this process by key (a second stage of the same problem skips the disk)
_REST: dict[str, np.ndarray] = {}


def _rest_file(key: str) -> Path:
    return cache_dir() / "rest_pose" / f"{key}.json"


def _cached_rest(key: str) -> np.ndarray | None:
    """The rest pose stored under ``key`` (this process, then the disk cache), or None."""
    if key in _REST:
        return _REST[key].copy()
    try:
        q = np.array([float.fromhex(v) for v in json.loads(_rest_file(key).read_text())])
    except (OSError, ValueError, TypeError):
        return None
    _REST[key] = q
    return q.copy()


def _store_rest(key: str, q: np.ndarray) -> None:
    """Keep ``q`` under ``key`` (bit-exact hex floats; the disk copy written atomically; a
    cache that cannot be written is skipped)."""
    _REST[key] = np.asarray(q, float).copy()
    try:
        path = _rest_file(key)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text(path, json.dumps([float(v).hex() for v in q]))
    except OSError:
        pass


__all__ = ["GUESS_SPEED_FRACTION", "SwingGuess", "rest_pose_key"]

"""The swing's candidate path rows and neighbour pairs, and their screening.

Path rows (per swinging leg, at every point): the gripper lifts at least a parabola in time
of height ``tip_height`` and, with ``margins.gripper_clearance`` ``c``, at least the flat-top
profile ``c (1 - (2 s - 1)^8)`` (``s = t / t_f``: 0 at the footholds, 0.83 c at s = 0.1);
the gripper joint and the knee stay ``surface`` above the surface;
the gripper stays in a corridor around its foothold chord and below ``max_height``; the knee,
gripper joint and tip stay on the outer side of the hip.  With the quasi-static model the
current limits are path rows; with a ``singularity_margin`` the leg's singularity measure.
Neighbour pairs (at the interval boundaries): squared distances of collision points of
adjacent legs at least ``neighbour^2``.

Screening: only rows with a slack below a margin along the initial guess enter the NLP; after
a solve every candidate is checked (:meth:`SwingRows.violations`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from ..kinematics import LegKinematics

if TYPE_CHECKING:
    from ..ocp.builder import OCPBuilder
    from ..transcription import Grid

ADJACENT = {1: (2, 4), 2: (1, 3), 3: (2, 4), 4: (1, 3)}
COLLISION_POINTS = ("knee", "mid_tibia", "gripper_joint", "tip", "mid_femur")
#: path rows kept when their smallest slack along the guess is below this (m)
SCREEN_MARGIN = 0.09
#: neighbour pairs kept when their distance along the guess is below clearance + this, m
NEIGHBOUR_MARGIN = 0.08
#: current-limit rows (quasi-static model) kept when the guess comes this close to I_max, A
CURRENT_MARGIN = 1.0
#: a dropped row counts as violated at the solution beyond this (its own units)
SCREEN_TOL = 1e-7


@dataclass(frozen=True)
class Row:
    """One candidate path row: bounds, scale, name and kind (``geometry``: m, screenable;
    ``current``: A, screenable; ``singularity``: always kept)."""

    lb: float
    ub: float
    scale: float
    name: str
    kind: str = "geometry"


def leg_points(kin: LegKinematics, q: Any, T_O_P: np.ndarray) -> dict[str, dict[str, Any]]:
    """Collision points of a leg in {P} (``"P"``) and in {O} (``"O"``), m."""
    outs = kin.fk_air(q)
    p = dict(zip(("tip", "gripper_joint", "knee", "joint2", "hip"), outs[1:6], strict=True))
    p["mid_femur"] = 0.5 * (p["knee"] + p["joint2"])
    p["mid_tibia"] = 0.5 * (p["knee"] + p["gripper_joint"])
    R, o = ca.DM(T_O_P[:3, :3]), ca.DM(T_O_P[:3, 3])
    return {"P": p, "O": {k: R @ v + o for k, v in p.items()}}


class SwingRows:
    """Every candidate path row and neighbour pair of a swing (expressions of the symbols
    ``q, qd, V, s`` of ``model``, a :class:`.swing.SwingModel`), their evaluation, screening
    and declaration on a builder.

    ``numeric`` (from :meth:`numeric` of the same problem's rows, e.g. a model cache): the rows,
    the pairs' names and the evaluation functions as given; the expressions (``points``,
    ``exprs``, ``pairs``), which only a declaration needs, are then built on first use.
    """

    def __init__(self, model: Any, numeric: dict[str, Any] | None = None) -> None:
        self.model = model
        self._sx: dict[str, Any] | None = None
        if numeric is None:
            self._symbolic()
        else:
            self.rows: list[Row] = list(numeric["rows"])
            self.pair_names: list[str] = list(numeric["pair_names"])
            self._rows_fn, self._pairs_fn = numeric["rows_fn"], numeric["pairs_fn"]

    def _symbolic(self) -> dict[str, Any]:
        """Build the expressions (once), the rows and the evaluation functions."""
        if self._sx is not None:
            return self._sx
        model = self.model
        st = model.setup
        T = st.pose.matrix()
        points = {
            lm.leg: leg_points(lm.kin, model.q4[4 * k : 4 * k + 4], T)
            for k, lm in enumerate(st.legs)
        }
        clinging = {}
        for leg, qc in st.clinging_q.items():
            pts = leg_points(st.kinematics(leg), ca.DM(qc), T)["O"]
            clinging[leg] = {k: np.array(ca.evalf(v)).ravel() for k, v in pts.items()}
        self._sx = {"points": points, "clinging_points": clinging, "exprs": []}
        self.rows = []
        for lm in st.legs:
            self._leg_rows(lm)
        self._model_rows()
        self._sx["pairs"], self.pair_names = self._pairs()
        md = model
        self._rows_fn = ca.Function(
            "all_rows", [md.q, md.qd, md.V, md.s], [ca.vertcat(*self.exprs)]
        )
        self._pairs_fn = (
            ca.Function("all_pairs", [md.q], [ca.vertcat(*self.pairs)]) if self.pairs else None
        )
        return self._sx

    @property
    def points(self) -> dict[int, dict[str, dict[str, Any]]]:
        """The swinging legs' collision points (:func:`leg_points`) on the model's symbols."""
        return self._symbolic()["points"]

    @property
    def clinging_points(self) -> dict[int, dict[str, np.ndarray]]:
        """The holding legs' collision points in {O}, m."""
        return self._symbolic()["clinging_points"]

    @property
    def exprs(self) -> list[Any]:
        """The candidate rows' expressions (in the order of :attr:`rows`)."""
        return self._symbolic()["exprs"]

    @property
    def pairs(self) -> list[Any]:
        """The neighbour pairs' expressions (in the order of :attr:`pair_names`)."""
        return self._symbolic()["pairs"]

    def numeric(self) -> dict[str, Any]:
        """What evaluation and screening need (the ``numeric`` of the constructor)."""
        return {
            "rows": list(self.rows),
            "pair_names": list(self.pair_names),
            "rows_fn": self._rows_fn,
            "pairs_fn": self._pairs_fn,
        }

    def _add(self, expr: Any, lb: float, ub: float, scale: float, name: str, kind="geometry"):
        self.exprs.append(expr)
        self.rows.append(Row(lb, ub, scale, name, kind))

    def _leg_rows(self, lm: Any) -> None:
        cl = self.model.setup.spec.clearance
        s = self.model.s
        O, Pp = self.points[lm.leg]["O"], self.points[lm.leg]["P"]
        tag = f"leg{lm.leg}"
        self._add(O["tip"][2] - cl.tip_height * 4 * s * (1 - s), 0.0, np.inf, 0.05, f"{tag}_lift")
        gc = self.model.setup.problem.margins.gripper_clearance
        if gc > 0:  # margins: a flat-top profile, 0 at the footholds, gc from 10 % of the swing
            prof = 1 - (2 * s - 1) ** 8
            self._add(O["tip"][2] - gc * prof, 0.0, np.inf, 0.05, f"{tag}_gripper_clearance")
        for name in ("gripper_joint", "knee"):
            self._add(O[name][2], cl.surface, np.inf, 0.05, f"{tag}_{name}_clearance")
        chord = lm.target - lm.start
        length = float(np.linalg.norm(chord[:2]))
        # a lift in place (no chord): the corridor is a square about the foothold
        c_dir = np.array([chord[0], chord[1], 0.0]) / length if length > 1e-9 else np.r_[0, 1, 0.0]
        n_dir = np.array([-c_dir[1], c_dir[0], 0.0])
        rel = O["tip"] - ca.DM(lm.start)
        self._add(
            ca.dot(rel, ca.DM(n_dir)), -cl.corridor, cl.corridor, 0.05, f"{tag}_corridor_normal"
        )
        self._add(
            ca.dot(rel, ca.DM(c_dir)),
            -cl.corridor,
            length + cl.corridor,
            0.05,
            f"{tag}_corridor_along",
        )
        self._add(O["tip"][2], -np.inf, cl.max_height, 0.05, f"{tag}_ceiling")
        out_dir = Pp["joint2"] - Pp["hip"]
        L2 = self.model.setup.robot.L["L2"]
        for name in ("knee", "gripper_joint", "tip"):
            self._add(
                ca.dot(Pp[name] - Pp["hip"], out_dir) / L2,
                0.0,
                np.inf,
                0.05,
                f"{tag}_{name}_outward",
            )

    def _model_rows(self) -> None:
        md, st = self.model, self.model.setup
        if not md.full:
            I = st.problem.limits.current_max
            for r, nm_ in enumerate(md.joint_names):
                self._add(md.i_expr[r], -I, I, 1.0, f"{nm_}_current_limit", "current")
        if st.problem.singularity_margin is not None:
            from ..singularity import leg_singularity_margin_function

            m_ = st.problem.singularity_margin
            for k, lm in enumerate(st.legs):
                f = leg_singularity_margin_function(st.robot, lm.leg)
                self._add(
                    f(md.q4[4 * k : 4 * k + 4]), m_, np.inf, max(m_, 1e-3),
                    f"leg{lm.leg}_singularity_margin", "singularity",
                )  # fmt: skip

    def _pairs(self) -> tuple[list[Any], list[str]]:
        st = self.model.setup
        d2 = st.spec.clearance.neighbour**2
        pairs, names = [], []
        swinging = [lm.leg for lm in st.legs]
        for lm in st.legs:
            for other in ADJACENT[lm.leg]:
                for a in COLLISION_POINTS:
                    pa = self.points[lm.leg]["O"][a]
                    if other in self.clinging_points:
                        for b in COLLISION_POINTS:
                            pairs.append(ca.sumsqr(pa - ca.DM(self.clinging_points[other][b])) - d2)
                            names.append(f"leg{lm.leg}_{a}-leg{other}_{b}")
                    elif other in swinging and other > lm.leg:
                        for b in COLLISION_POINTS:
                            pairs.append(ca.sumsqr(pa - self.points[other]["O"][b]) - d2)
                            names.append(f"leg{lm.leg}_{a}-leg{other}_{b}")
        return pairs, names

    # ------------------------------------------------------------------ evaluation
    def everything(self) -> tuple[list[int], list[int]]:
        return list(range(len(self.rows))), list(range(len(self.pair_names)))

    def values(self, sp: dict[str, np.ndarray], grid: Grid) -> tuple[np.ndarray, np.ndarray]:
        """Every candidate row at the points (n_rows, P) and pair at the nodes, of a motion
        ``sp`` (full joint arrays ``q, qd`` and voltages ``V``, as ``SwingStage.split``)."""
        mi = self.model.moving_index()
        q, qd = sp["q"][mi], sp["qd"][mi]
        S = grid.t / grid.duration
        vals = np.array(self._rows_fn.map(q.shape[1])(q, qd, sp["V"], S[None, :]))
        qn = q[:, grid.node_indices]
        pv = np.array(self._pairs_fn.map(qn.shape[1])(qn)) if self._pairs_fn else np.zeros((0, 1))
        return vals, pv

    def screen(self, guess: Any, grid: Grid) -> tuple[list[int], list[int]]:
        """Rows and pairs near activity along a guess (its ``split``-like arrays)."""
        vals, pv = self.values(self.model_split(guess), grid)
        rows = []
        for r, row in enumerate(self.rows):
            slack = np.minimum(vals[r] - row.lb, row.ub - vals[r]).min()
            margin = SCREEN_MARGIN if row.kind == "geometry" else CURRENT_MARGIN
            if row.kind == "singularity" or slack < margin:
                rows.append(r)
        d = self.model.setup.spec.clearance.neighbour
        dist = np.sqrt(np.maximum(pv + d**2, 0.0)).min(axis=1) if pv.size else np.zeros(0)
        return rows, [k for k in range(len(dist)) if dist[k] < d + NEIGHBOUR_MARGIN]

    def model_split(self, g: Any) -> dict[str, np.ndarray]:
        """Full joint arrays of a guess in the declared layout order (angle, rate; voltage)."""
        md = self.model
        mi = md.moving_index()
        P = g.x.shape[1]
        q = md.held(P)
        qd = np.zeros((md.n, P))
        q[mi], qd[mi] = g.x[: md.nm], g.x[md.nm : 2 * md.nm]
        return {"q": q, "qd": qd, "V": g.u}

    def violations(self, sp: dict[str, np.ndarray], grid: Grid) -> tuple[list[int], list[int]]:
        """Rows and pairs of the complete problem that a motion violates."""
        vals, pv = self.values(sp, grid)
        bad_rows = [
            r
            for r, row in enumerate(self.rows)
            if np.maximum(row.lb - vals[r], vals[r] - row.ub).max() > SCREEN_TOL
        ]
        bad_pairs = [k for k in range(pv.shape[0]) if pv[k].min() < -SCREEN_TOL]
        return bad_rows, bad_pairs

    def check_complete(self, sp: dict[str, np.ndarray], grid: Grid) -> dict[str, float]:
        """Largest violation of every path row (all points) and neighbour pair (all nodes)."""
        vals, pv = self.values(sp, grid)
        lb = np.array([r.lb for r in self.rows])[:, None]
        ub = np.array([r.ub for r in self.rows])[:, None]
        path = float(np.maximum(np.maximum(lb - vals, vals - ub), 0).max(initial=0.0))
        return {"path": path, "neighbour": float(np.maximum(-pv, 0).max(initial=0.0))}

    # ------------------------------------------------------------------ declaration
    def declare(self, b: OCPBuilder, rows: list[int], pairs: list[int], prefix: str = "") -> None:
        """The selected rows (one block ``clearance``) and pairs (``neighbours``) on ``b``
        (names after ``prefix``)."""
        if rows:
            sel = [self.rows[r] for r in rows]
            b.path(
                prefix + "clearance",
                ca.vertcat(*[self.exprs[r] for r in rows]),
                [r.lb for r in sel],
                [r.ub for r in sel],
                [r.scale for r in sel],
            )
        if pairs:
            b.node_path(
                prefix + "neighbours",
                ca.vertcat(*[self.pairs[k] for k in pairs]),
                0.0,
                np.inf,
                0.01,
            )

    def geometry_rows(self) -> tuple[Any, np.ndarray, np.ndarray]:
        """The geometric rows and every pair as one expression of ``q`` and ``s`` with bounds
        (for the rest-pose NLP of the guess)."""
        geo = [r for r, row in enumerate(self.rows) if row.kind != "current"]
        g = [self.exprs[r] for r in geo] + list(self.pairs)
        lb = [self.rows[r].lb for r in geo] + [0.0] * len(self.pairs)
        ub = [self.rows[r].ub for r in geo] + [np.inf] * len(self.pairs)
        return (ca.vertcat(*g) if g else ca.SX(0, 1)), np.array(lb, float), np.array(ub, float)


__all__ = ["ADJACENT", "COLLISION_POINTS", "Row", "SwingRows", "leg_points"]

"""The gait planner: the phase sequence of a trot climb (Fig. 2 / Fig. 13), derived and checked.

A cycle ``c`` is a push on the clinging pair ``A`` (the other pair ``B`` rides locked) and the
swing of ``B`` to its next footholds; between cycles the pair ``A`` lifts into the pose it rides
in during the next push, on ``B``.  Pairs alternate: 1-3, 2-4, 1-3, ...  Every derived value is
computed by the code that derives the paper's case (:mod:`kamambare_ocp.paper_example`,
:mod:`kamambare_ocp.stages.pushing_setup`):

* push ``c`` moves the platform by the stride along +y, from ``(P_{c-1}, yaw_{c-1})`` to
  ``P_c`` with the yaw of :func:`derive_target_yaw`; cycle 1 from the paper's start derives
  A_3 and both yaws with :func:`pushing_geometry` (it reproduces problems/pushing_stage.yaml);
* the locked legs: :func:`derive_locked` (tip ``lift`` above the footholds its swing starts
  from, tibia normal); gripper yaws of the first push: :func:`derive_foothold_yaw`, of later
  pushes: the yaw the gripper landed with (theta4 is continuous);
* swing ``c``: footholds on the chord of :func:`swing_footholds` at ``(P_c, yaw_c)`` (cycle 1:
  the footholds of problems/leg_on_air.yaml); it starts from exactly the locked pose (lifted)
  and lands in the clinging pose; theta4 is held (its value in the locked pose);
* lift ``c``: the pair that pushed leaves its footholds for the locked pose of push ``c + 1``;
* a push that no chart of the minimal coordinates covers (:func:`coupler.choose_crank_leg`:
  on the way both clinging hips cross their dead points, as in every push on 2-4 from the
  paper's start) is split into two halves that meet at rest where one hip has crossed and the
  other not yet (``c<c>_push_a``, ``c<c>_push_b``, half the duration and bounds each).

Every phase's end poses are checked before anything is solved: reachable, within the joint
ranges, clear of singularities by ``singularity_margin``; consecutive phases join (platform pose
and all 16 joint angles).  A climb that cannot be planned raises :class:`InputError` naming
the cycle and the reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .climb_spec import ClimbSpec, PhaseTiming
from .coupler import CouplerCoordinates, choose_crank_leg
from .errors import InputError
from .kinematics import LegKinematics
from .paper_example import pushing_geometry, swing_footholds
from .robot import Robot
from .spec import Problem, problem_from_dict
from .stages.pushing_setup import (
    derive_foothold_yaw,
    derive_locked,
    derive_target_yaw,
    setup_pushing,
)
from .stance import PlanarPose, check_joint_limits, clinging_pose_ik

LEGS = (1, 2, 3, 4)
#: consecutive planned phases must join to this (rad, m)
PLAN_JOIN_TOL = 1e-9
#: default joint-rate bounds (rad/s) of the stages (pushing_model.QD_MAX, swing.QD_MAX)
RATE_MAX = {"push": 1.0, "swing": 3.0, "lift": 3.0}


@dataclass(frozen=True)
class PlannedPhase:
    """One phase of a climb: its stage problem and its planned end configurations.

    ``start_angles`` / ``end_angles``: theta1..theta4 (rad) of every leg; ``start_pose`` /
    ``end_pose``: the platform; ``bounds``: least and largest duration (s) in the joint solve.
    """

    name: str
    kind: str  # "push", "swing" or "lift"
    cycle: int
    problem: Problem
    start_angles: dict[int, np.ndarray]
    end_angles: dict[int, np.ndarray]
    start_pose: PlanarPose
    end_pose: PlanarPose
    bounds: tuple[float, float]
    clinging: tuple[int, ...]

    @property
    def duration(self) -> float:
        """The sequential solve's duration, s."""
        return self.problem.horizon.duration


@dataclass(frozen=True)
class ClimbPlan:
    """The planned phases of a climb, its height (m) and its total time (s)."""

    spec: ClimbSpec
    robot: Robot
    phases: tuple[PlannedPhase, ...]
    height: float
    total_time: float
    footholds: list[dict[str, Any]] = field(default_factory=list)


def _gripper_yaw(robot: Robot, leg: int, pose: PlanarPose, q: np.ndarray) -> float:
    """Yaw (rad) of the gripper frame about the surface normal in {O} at joint angles ``q``."""
    T = pose.matrix() @ np.array(LegKinematics(robot, leg).fk_air(q)[0])
    return math.atan2(T[1, 0], T[0, 0])


def _tip(robot: Robot, leg: int, pose: PlanarPose, q: np.ndarray) -> np.ndarray:
    T = pose.matrix()
    return T[:3, :3] @ np.array(LegKinematics(robot, leg).fk_air(q)[1]).ravel() + T[:3, 3]


def _common(spec: ClimbSpec, kind: str, duration: float) -> dict[str, Any]:
    lim = spec.limits.push if kind == "push" else spec.limits.swing
    tr = spec.transcription.model_dump()
    if tr.get("mesh_tolerance") is None:  # every phase on the joint NLP's grid: no refinement
        tr["mesh_tolerance"] = "off"  # (the polish refines, climb_polish.polish_problem)
    out: dict[str, Any] = {
        "robot": spec.robot,
        "horizon": {"duration": duration, "nodes": spec.nodes},
        "transcription": tr,
        "electrical_model": "full",
        "objective": "copper",
        "limits": lim.model_dump(),
        "singularity_margin": spec.singularity_margin,
        "solver": spec.solver.model_dump(),
        "strategy": {"threads": spec.threads},
    }
    # smooth friction, every row: the joint NLP is one solve (friction modes and screening are
    # one stage's active-set loops)
    out["strategy"]["friction"] = "smooth"
    if kind != "push":
        out["strategy"]["screening"] = False
    return out


def _timing(spec: ClimbSpec, kind: str) -> PhaseTiming:
    return {"push": spec.timing.push, "swing": spec.timing.swing, "lift": spec.timing.lift}[kind]


class _Planner:
    """State of the trot while the phases are derived (see the module docstring)."""

    def __init__(self, spec: ClimbSpec) -> None:
        self.spec = spec
        self.robot = spec.resolved_robot()
        self.phases: list[PlannedPhase] = []
        self.footholds: list[dict[str, Any]] = []
        st = spec.start
        P0 = np.array(st.position, float)
        self.step = np.array([0.0, spec.stride.length, 0.0])
        if st.footholds is None:
            g = pushing_geometry(self.robot, P0, P0 + self.step)
            self.feet = {k: np.asarray(v, float)[:2] for k, v in g.footholds.items()}
            self.yaw = g.yaw_start
            self.first_target_yaw: float | None = g.yaw_target
        else:
            self.feet = {k: np.array(v, float) for k, v in st.footholds.items()}
            self.yaw = math.radians(st.yaw_deg or 0.0)
            self.first_target_yaw = None
        self.P = P0
        self.pair = tuple(sorted(self.feet))
        self.angles: dict[int, np.ndarray] = {}
        self.grip_yaw: dict[int, float] = {}
        for k, a in self.feet.items():
            self.footholds.append({"leg": k, "cycle": 0, "x": float(a[0]), "y": float(a[1])})

    def other(self) -> tuple[int, ...]:
        return tuple(k for k in LEGS if k not in self.pair)

    # ------------------------------------------------------------------ phases
    def push(self, c: int, locked: dict[int, np.ndarray] | None) -> list[PlannedPhase]:
        """Push ``c`` on ``self.pair``; ``locked``: the riding legs' angles (None: derive).

        One phase, or two halves that meet at rest at the middle pose when no chart of the
        minimal coordinates reaches the target from the start (a clinging leg's hip angle
        crosses its dead point, 0 or 180 deg, on the way; in a translation the two legs cross
        it at different fractions, so each half has a chart): ``c<c>_push_a``, ``_push_b``,
        each with half the duration and half the bounds."""
        rb, pair = self.robot, self.pair
        target = self.P + self.step
        feet3 = {k: np.r_[self.feet[k], 0.0] for k in pair}
        if c == 1 and self.first_target_yaw is not None:
            y1 = self.first_target_yaw
        else:
            y1 = derive_target_yaw(rb, feet3, target, self.yaw)
        if c == 1:
            fy = derive_foothold_yaw(rb, feet3, self.P, self.yaw, target, y1)
        else:
            fy = {k: self.grip_yaw[k] for k in pair}
        if locked is None:
            locked = derive_locked(rb, list(pair), target, y1, self.spec.stride.lift)
        p0, p1 = PlanarPose(self.P, self.yaw), PlanarPose(target, y1)
        whole = self._push_problem(f"c{c}_push", c, p0, p1, fy, locked, 1.0)
        if whole is not None:
            phases = [self._push_phase(whole, c, p0, p1, locked, 1.0)]
        else:
            pm = self._middle_pose(c, p0, p1, fy, locked)
            phases = []
            for name, a, b in ((f"c{c}_push_a", p0, pm), (f"c{c}_push_b", pm, p1)):
                pr = self._push_problem(name, c, a, b, fy, locked, 0.5)
                assert pr is not None  # _middle_pose checked both halves
                phases.append(self._push_phase(pr, c, a, b, locked, 0.5))
        self.P, self.yaw = target, y1
        return phases

    def _middle_pose(
        self, c: int, p0: PlanarPose, p1: PlanarPose, fy: dict, locked: dict
    ) -> PlanarPose:
        """The pose where a push that no chart covers is split: on the start's chart (the
        crank leg that covers the start), at the femur angle of the start, the crank angle
        in the middle of those from which a chart reaches the target (one leg has crossed its
        dead point, the other not yet)."""
        pr = self._push_problem(f"c{c}_push", c, p0, p1, fy, locked, 1.0, check=False)
        assert pr is not None
        st = setup_pushing(pr, self.robot)
        q0, q1 = st.q_start, st.q_target
        good: list[tuple[float, PlanarPose]] = []
        for leg in st.chain.legs:
            chart = CouplerCoordinates(st.chain, q0, leg)
            xi0, xi1 = chart.coordinates(q0), chart.coordinates(q1)
            for f in np.linspace(0.04, 0.96, 24):
                qm = chart(np.array([xi0[0], xi0[1] + f * (xi1[1] - xi0[1])]))
                if not np.all(np.isfinite(qm)):
                    continue
                if choose_crank_leg(st.chain, [q0, qm]) is None:
                    continue
                if choose_crank_leg(st.chain, [qm, q1]) is None:
                    continue
                T = np.array(st.chain.kinematics(qm)[0], float)
                good.append((f, PlanarPose(T[:3, 3], math.atan2(T[1, 0], T[0, 0]))))
            if good:
                return good[len(good) // 2][1]
        raise InputError(
            f"cycle {c}",
            "the push crosses dead points of the minimal coordinates that no split avoids",
        )

    def _push_problem(
        self, name: str, c: int, p0: PlanarPose, p1: PlanarPose, fy: dict, locked: dict,
        share: float, check: bool = True,
    ) -> Problem | None:  # fmt: skip
        """The pushing-stage problem from ``p0`` to ``p1`` (``share`` of the push's duration),
        or (``check``) ``None`` when no chart of the minimal coordinates reaches ``p1`` from
        ``p0``."""
        pair = self.pair
        data = {
            "name": name,
            "stage": "pushing_stage",
            "description": f"Cycle {c}: push on legs {pair[0]}-{pair[1]}.",
            **_common(self.spec, "push", _timing(self.spec, "push").duration * share),
            "pushing_stage": {
                "clinging": {k: tuple(self.feet[k]) for k in pair},
                "start": tuple(p0.position),
                "target": tuple(p1.position),
                "start_yaw_deg": math.degrees(p0.yaw),
                "target_yaw_deg": math.degrees(p1.yaw),
                "foothold_yaw_deg": {k: math.degrees(v) for k, v in fy.items()},
                "locked": {k: tuple(float(a) for a in v) for k, v in locked.items()},
                "locked_lift": self.spec.stride.lift,
            },
        }
        pr = problem_from_dict(data)
        if not check:
            return pr
        st = setup_pushing(pr, self.robot)
        if choose_crank_leg(st.chain, [st.q_start, st.q_target]) is None:
            return None
        return pr

    def _push_phase(
        self, pr: Problem, c: int, p0: PlanarPose, p1: PlanarPose, locked: dict, share: float
    ) -> PlannedPhase:
        """The planned phase of a push problem (its end configurations from its setup)."""
        pair = self.pair
        st = setup_pushing(pr, self.robot)
        q0 = {leg: st.q_start[4 * i : 4 * i + 4] for i, leg in enumerate(pair)}
        q1 = {leg: st.q_target[4 * i : 4 * i + 4] for i, leg in enumerate(pair)}
        start = {**q0, **{k: np.array(v) for k, v in locked.items()}}
        end = {**q1, **{k: np.array(v) for k, v in locked.items()}}
        return self._phase(pr, "push", c, start, end, p0, p1, pair, share)

    def swing(self, c: int, start: dict[int, np.ndarray], hold: dict[int, np.ndarray]) -> Any:
        """Swing ``c`` of the legs not in ``self.pair`` from ``start`` to their next footholds."""
        rb, pose = self.robot, PlanarPose(self.P, self.yaw)
        legs, swing, end = self.other(), [], {}
        for leg in legs:
            a, b = swing_footholds(rb, leg, pose, self.spec.stride.length)
            qt = clinging_pose_ik(
                rb, leg, pose, b, theta4=float(start[leg][3]), field=f"swing.leg{leg}.target"
            )
            end[leg] = qt
            swing.append(
                {
                    "leg": leg,
                    "start": tuple(a),
                    "target": tuple(b),
                    "start_angles": tuple(float(v) for v in start[leg]),
                    "target_angles": tuple(float(v) for v in qt),
                }
            )
            self.feet[leg] = np.array(b, float)
            self.grip_yaw[leg] = _gripper_yaw(rb, leg, pose, qt)
            self.footholds.append({"leg": leg, "cycle": c, "x": float(b[0]), "y": float(b[1])})
        pr = self._legs_problem(f"c{c}_swing", "swing", c, swing, hold)
        return self._phase(
            pr, "swing", c, {**hold, **start}, {**hold, **end}, pose, pose, self.pair
        )

    def lift(self, c: int, start: dict[int, np.ndarray], hold: dict[int, np.ndarray]) -> Any:
        """Lift ``c``: the pair that pushed leaves its footholds for the locked pose of the
        next push (on the other pair); returns the phase and those locked angles."""
        rb, pose = self.robot, PlanarPose(self.P, self.yaw)
        nxt = self.other()
        target = self.P + self.step
        feet3 = {k: np.r_[self.feet[k], 0.0] for k in nxt}
        y2 = derive_target_yaw(rb, feet3, target, self.yaw)
        locked = derive_locked(rb, list(nxt), target, y2, self.spec.stride.lift)
        legs, swing = self.pair, []
        for leg in legs:
            q = np.array(locked[leg], float)
            q[3] = start[leg][3]  # theta4 is held in the air
            check_joint_limits(rb, q, f"lift.leg{leg}")
            locked[leg] = q
            tip = _tip(rb, leg, pose, q)
            swing.append(
                {
                    "leg": leg,
                    "start": tuple(self.feet[leg]),
                    "target": (float(tip[0]), float(tip[1])),
                    "start_angles": tuple(float(v) for v in start[leg]),
                    "target_angles": tuple(float(v) for v in q),
                }
            )
        self.pair = nxt
        pr = self._legs_problem(f"c{c}_lift", "lift", c, swing, hold)
        ph = self._phase(pr, "lift", c, {**hold, **start}, {**hold, **locked}, pose, pose, nxt)
        return ph, {k: locked[k] for k in legs}

    def _legs_problem(self, name: str, kind: str, c: int, swing: list, hold: dict) -> Problem:
        holders = sorted(hold)
        data = {
            "name": name,
            "stage": "leg_on_air",
            "description": f"Cycle {c}: {kind} of legs {swing[0]['leg']}-{swing[1]['leg']}.",
            **_common(self.spec, kind, _timing(self.spec, kind).duration),
            "leg_on_air": {
                "platform": {"position": tuple(self.P), "yaw_deg": math.degrees(self.yaw)},
                "clinging": {k: tuple(self.feet[k]) for k in holders},
                "clinging_angles": {k: tuple(float(v) for v in hold[k]) for k in holders},
                "swing": swing,
            },
        }
        return problem_from_dict(data)

    def _phase(self, pr, kind, c, start, end, p0, p1, clinging, share=1.0) -> PlannedPhase:  # noqa: ANN001
        tm = _timing(self.spec, kind)
        lo = max(tm.min * share, self._least_duration(kind, start, end, pr))
        if pr.horizon.duration < lo:
            raise InputError(
                f"timing.{kind}.duration",
                f"{pr.horizon.duration:g} s is too short for the joint-rate and voltage limits "
                f"(at least {lo:.3g} s)",
            )
        return PlannedPhase(
            pr.name, kind, c, pr, start, end, p0, p1 or p0, (lo, tm.max * share), tuple(clinging)
        )

    def _least_duration(self, kind: str, start: dict, end: dict, pr: Problem) -> float:
        """Least duration (s) of a rest-to-rest move within the joint-rate bound and the
        no-load speed at ``voltage_max``: the largest joint change over the rate cap."""
        m = self.robot.motor
        cap = min(RATE_MAX[kind], pr.limits.voltage_max / (m.emf_constant * m.gear_ratio))
        dq = max(float(np.abs(end[k] - start[k]).max()) for k in LEGS)
        return dq / cap


def _check_margins(plan_phase: PlannedPhase, robot: Robot, margin: float | None) -> None:
    """Every planned end pose clear of the singularities by ``margin``."""
    if margin is None:
        return
    from .singularity import (
        clinging_leg_singularity_margin_function,
        leg_singularity_margin_function,
    )

    for where, angles in (("start", plan_phase.start_angles), ("end", plan_phase.end_angles)):
        for leg, q in angles.items():
            if leg in plan_phase.clinging:
                f = clinging_leg_singularity_margin_function(robot, leg)
            else:
                f = leg_singularity_margin_function(robot, leg)
            mv = float(f(q))
            if mv < margin:
                raise InputError(
                    "singularity_margin",
                    f"leg {leg} at the {where} of {plan_phase.name} is {mv:.3g} from a "
                    f"singularity (margin {margin:g})",
                )


def check_joins(phases: list[PlannedPhase] | tuple[PlannedPhase, ...], tol: float) -> float:
    """Largest jump (rad, m) of any joint angle or the platform pose between consecutive
    planned phases; raises :class:`InputError` when one exceeds ``tol``."""
    worst = 0.0
    for a, b in zip(phases[:-1], phases[1:], strict=True):
        jumps = [float(np.abs(a.end_angles[k] - b.start_angles[k]).max()) for k in LEGS]
        jumps.append(float(np.abs(a.end_pose.position - b.start_pose.position).max()))
        jumps.append(abs(a.end_pose.yaw - b.start_pose.yaw))
        worst = max(worst, max(jumps))
        if max(jumps) > tol:
            raise InputError(f"cycle {b.cycle}", f"{b.name} does not start where {a.name} ends")
    return worst


def plan_climb(spec: ClimbSpec) -> ClimbPlan:
    """Derive and check every phase of the climb (module docstring).

    Raises :class:`InputError` ``cycle <c>: <reason>`` when a cycle cannot be planned.
    """
    try:
        pl = _Planner(spec)
    except InputError as exc:
        raise InputError("cycle 1", f"{exc.reason} ({exc.field}, the start)") from None
    K = spec.n_cycles
    locked: dict[int, np.ndarray] | None = None
    for c in range(1, K + 1):
        try:
            pushes = pl.push(c, locked)
            pl.phases.extend(pushes)
            push = pushes[-1]
            hold = {k: push.end_angles[k] for k in push.clinging}
            riding = {k: push.end_angles[k] for k in LEGS if k not in push.clinging}
            swing = pl.swing(c, riding, hold)
            pl.phases.append(swing)
            if c < K:
                held = {k: swing.end_angles[k] for k in riding}
                lift, locked = pl.lift(c, hold, held)
                pl.phases.append(lift)
            for ph in pl.phases[-(len(pushes) + 2) :]:
                _check_margins(ph, pl.robot, spec.singularity_margin)
        except InputError as exc:
            where = f" ({exc.field})" if exc.field else ""
            raise InputError(f"cycle {c}", f"{exc.reason}{where}") from None
    check_joins(pl.phases, PLAN_JOIN_TOL)
    height = K * spec.stride.length
    total = _total_time(spec, pl.phases, height)
    return ClimbPlan(spec, pl.robot, tuple(pl.phases), height, total, pl.footholds)


def _total_time(spec: ClimbSpec, phases: list[PlannedPhase], height: float) -> float:
    seq = sum(ph.duration for ph in phases)
    if spec.timing.average_speed is None:
        return seq
    total = height / spec.timing.average_speed
    lo = sum(ph.bounds[0] for ph in phases)
    hi = sum(ph.bounds[1] for ph in phases)
    if total < lo:
        raise InputError(
            "timing.average_speed",
            f"{spec.timing.average_speed:g} m/s is too fast for the limits: the {len(phases)} "
            f"phases need at least {lo:.4g} s, {height / lo:.4g} m/s at most",
        )
    if total > hi:
        raise InputError(
            "timing.average_speed",
            f"{spec.timing.average_speed:g} m/s is too slow for the phase bounds (at most "
            f"{hi:.4g} s in all)",
        )
    return total


def sequential_phases(plan: ClimbPlan) -> list[Problem]:
    """The stage problems of the sequential solve: the planned durations, scaled to the total
    time when ``average_speed`` fixes it."""
    seq = sum(ph.duration for ph in plan.phases)
    f = plan.total_time / seq
    if abs(f - 1.0) < 1e-12:
        return [ph.problem for ph in plan.phases]
    return [ph.problem.with_overrides(horizon={"duration": ph.duration * f}) for ph in plan.phases]


__all__ = [
    "ClimbPlan",
    "PLAN_JOIN_TOL",
    "PlannedPhase",
    "check_joins",
    "plan_climb",
    "sequential_phases",
]

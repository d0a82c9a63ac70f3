"""The robot's geometry along a saved motion: what the animations and the viewer draw.

A *scene* is read from a results directory: one stage (``summary.json`` + ``trajectory.csv``) or
a directory of ordered phase results (a cycle: ``cycle_summary.json`` lists its stages in order;
any ``*_summary.json`` with a ``stages`` list works the same, and without one the
sub-directories holding a stage result are taken in name order).  Every drawn point comes from
the package's forward kinematics (:class:`kamambare_ocp.kinematics.LegKinematics`) evaluated on
the saved joint angles:

* pushing stage: the platform pose ``^O T_P`` is the clinging chain of the first clinging leg
  from its foothold (``fk_clinging``), every leg's points are ``^O T_P`` times its air-chain
  points (``fk_air``); the riding legs hold their locked angles;
* leg in the air: the platform stands at the problem's pose, the clinging legs hold their
  clinging pose (:func:`kamambare_ocp.stance.clinging_pose_ik`, as the stage builds it), the
  swinging legs follow the saved angles.

Nothing here imports matplotlib: :mod:`kamambare_ocp.animate` and :mod:`kamambare_ocp.viewer`
draw a scene.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError
from .kinematics import LegKinematics, hip_position_in_platform
from .robot import Robot, robot_from_dict
from .stance import PlanarPose, clinging_pose_ik

LEGS = (1, 2, 3, 4)
#: Names of the drawn joint points of a leg, platform -> surface: hip (joint 1), joint 2,
#: knee (joint 3), gripper joint (joint 4) and the gripper tip A.
POINT_NAMES = ("hip", "joint2", "knee", "gripper_joint", "tip")
CLINGING, SWINGING, LOCKED = "clinging", "swinging", "locked"
#: A sample is part of a hold when every joint rate is below this fraction of the phase's peak.
HOLD_FRACTION = 0.02


@dataclass(frozen=True)
class Phase:
    """One stage of a motion, on its saved time grid (``K`` samples).

    Attributes
    ----------
    name, stage
        Result name and stage kind (``"pushing_stage"`` or ``"leg_on_air"``).
    t0
        Start of the phase on the scene's clock, s.
    time
        ``(K,)`` time since the phase's start, s.
    q
        Joint angles ``[theta1..theta4]`` of every leg, ``{leg: (K, 4)}``, rad.
    roles
        ``{leg: "clinging" | "swinging" | "locked"}``.
    footholds
        Gripping points of the clinging legs in {O}, ``{leg: (3,)}``, m.
    T_O_P
        ``(K, 4, 4)`` platform pose in the surface frame {O}.
    energy
        ``(K,)`` electrical energy drawn since the phase's start, ``int sum_k V_k i_k dt`` by
        the trapezoid rule on the saved samples, J.
    moving
        ``(K,)`` False where the phase holds still (every joint rate below
        :data:`HOLD_FRACTION` of the phase's peak rate).
    """

    name: str
    stage: str
    t0: float
    time: np.ndarray
    q: dict[int, np.ndarray]
    roles: dict[int, str]
    footholds: dict[int, np.ndarray]
    T_O_P: np.ndarray
    energy: np.ndarray
    moving: np.ndarray

    @property
    def duration(self) -> float:
        """Length of the phase, s."""
        return float(self.time[-1] - self.time[0])


@dataclass(frozen=True)
class Scene:
    """A robot and its ordered phases; see the module docstring."""

    robot: Robot
    phases: tuple[Phase, ...]
    title: str

    @property
    def duration(self) -> float:
        """Total time of the motion, s."""
        last = self.phases[-1]
        return last.t0 + last.duration

    def inclination(self) -> float:
        """Surface inclination from the horizontal, rad."""
        return math.radians(self.robot.surface.inclination_deg)

    def world_rotation(self) -> np.ndarray:
        """``(3, 3)`` rotation from {O} to the drawing frame (z up, against gravity).

        ``R_x(inclination)``: it maps the gravity direction ``-(0, sin a, cos a)`` of {O} to
        ``-z``; on a wall the climbing direction ``y_O`` points up.
        """
        a = self.inclination()
        c, s = math.cos(a), math.sin(a)
        return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])

    def leg_points(self, phase: Phase, k: int) -> dict[int, np.ndarray]:
        """Joint points of every leg at sample ``k``: ``{leg: (5, 3)}`` in {O}, m.

        Rows follow :data:`POINT_NAMES`; from :meth:`LegKinematics.fk_air` and ``T_O_P``.
        """
        T = phase.T_O_P[k]
        out = {}
        for leg in LEGS:
            pts_P = air_points(self.robot, leg, phase.q[leg][k : k + 1])[0]
            out[leg] = pts_P @ T[:3, :3].T + T[:3, 3]
        return out

    def platform_outline(self, phase: Phase, k: int) -> np.ndarray:
        """The platform's corners (the four hips, in leg order round the square) in {O}, (4, 3)."""
        T = phase.T_O_P[k]
        hips = np.array([hip_position_in_platform(self.robot, leg) for leg in outline_order(self)])
        return hips @ T[:3, :3].T + T[:3, 3]


def outline_order(scene_or_robot: Scene | Robot) -> list[int]:
    """Legs sorted by their corner angle, so the hips trace the platform's outline."""
    robot = scene_or_robot.robot if isinstance(scene_or_robot, Scene) else scene_or_robot
    return sorted(LEGS, key=lambda leg: robot.platform.corner_angle_deg[leg] % 360.0)


_FK_CACHE: dict[tuple[str, int], Any] = {}


def air_points(robot: Robot, leg: int, q: np.ndarray) -> np.ndarray:
    """Joint points of a leg in {P} from :meth:`LegKinematics.fk_air`: ``(K, 5, 3)``, m.

    ``q`` is ``(K, 4)``, rad.  Rows follow :data:`POINT_NAMES`.
    """
    key = (robot.model_dump_json(), leg)
    if key not in _FK_CACHE:
        _FK_CACHE[key] = LegKinematics(robot, leg).fk_air
    fk = _FK_CACHE[key]
    q = np.atleast_2d(np.asarray(q, float))
    out = fk.map(q.shape[0])(q.T)
    tip, grip, knee, j2, hip = (np.array(v, float).T for v in out[1:])
    return np.stack([hip, j2, knee, grip, tip], axis=1)


# ------------------------------------------------------------------------------ loading
def _leg_columns(cols: dict[str, np.ndarray], leg: int) -> np.ndarray | None:
    names = [f"leg{leg}_theta{j}" for j in (1, 2, 3, 4)]
    if not all(n in cols for n in names):
        return None
    return np.column_stack([cols[n] for n in names])


def _energy(cols: dict[str, np.ndarray]) -> np.ndarray:
    t = cols["time"]
    power = np.zeros_like(t)
    for name in cols:
        if name.endswith("_voltage"):
            cur = cols.get(name[: -len("_voltage")] + "_current")
            if cur is not None:
                power = power + cols[name] * cur
    steps = 0.5 * (power[1:] + power[:-1]) * np.diff(t)
    return np.concatenate([[0.0], np.cumsum(steps)])


def _moving(cols: dict[str, np.ndarray]) -> np.ndarray:
    rates = [v for k, v in cols.items() if k.endswith("_rate")]
    if not rates:
        return np.ones_like(cols["time"], dtype=bool)
    speed = np.max(np.abs(np.vstack(rates)), axis=0)
    peak = float(speed.max())
    if peak <= 0.0:
        return np.zeros_like(speed, dtype=bool)
    return speed > HOLD_FRACTION * peak


def _pushing_phase(robot: Robot, spec: dict[str, Any], cols: dict[str, np.ndarray]) -> tuple:
    clinging = {int(k): np.array([*v, 0.0][:3], float) for k, v in spec["clinging"].items()}
    yaw_deg = spec.get("foothold_yaw_deg") or {}
    root = min(clinging)
    K = len(cols["time"])
    q = {}
    roles = {}
    for leg in LEGS:
        if leg in clinging:
            q[leg] = _leg_columns(cols, leg)
            roles[leg] = CLINGING
        else:
            locked = spec["locked"][str(leg)] if str(leg) in spec["locked"] else None
            if locked is None:
                raise InputError(f"pushing_stage.locked.{leg}", "no angles for a riding leg")
            q[leg] = np.tile(np.asarray(locked, float), (K, 1))
            roles[leg] = LOCKED
        if q[leg] is None:
            raise InputError(TRAJECTORY_FIELD, f"no joint angles of clinging leg {leg}")
    fk = LegKinematics(robot, root).fk_clinging.map(K)
    yaw = math.radians(float(yaw_deg.get(str(root), 0.0)))
    T = np.array(fk(q[root].T, np.tile(clinging[root], (K, 1)).T, np.full(K, yaw)), float)
    T_O_P = T.reshape(4, K, 4).transpose(1, 0, 2)
    return q, roles, clinging, T_O_P


def _swing_phase(robot: Robot, spec: dict[str, Any], cols: dict[str, np.ndarray]) -> tuple:
    pose = PlanarPose(
        np.asarray(spec["platform"]["position"], float),
        math.radians(float(spec["platform"]["yaw_deg"])),
    )
    K = len(cols["time"])
    clinging = {int(k): np.array([*v, 0.0][:3], float) for k, v in spec["clinging"].items()}
    q, roles = {}, {}
    for leg in LEGS:
        if leg in clinging:
            qc = clinging_pose_ik(robot, leg, pose, clinging[leg], theta4=0.0)
            q[leg] = np.tile(qc, (K, 1))
            roles[leg] = CLINGING
        else:
            q[leg] = _leg_columns(cols, leg)
            roles[leg] = SWINGING
            if q[leg] is None:
                raise InputError(TRAJECTORY_FIELD, f"no joint angles of swinging leg {leg}")
    T_O_P = np.tile(pose.matrix(), (K, 1, 1))
    return q, roles, clinging, T_O_P


TRAJECTORY_FIELD = "trajectory.csv"


def load_phase(directory: Path, t0: float = 0.0) -> tuple[Robot, Phase]:
    """One stage result directory as a :class:`Phase` starting at ``t0`` (s)."""
    from .results import StageResult

    res = StageResult.load(directory)
    s = res.summary
    try:
        robot = robot_from_dict(s["robot"])
        stage = s["stage"]
        spec = s["problem"][stage]
    except (KeyError, TypeError):
        raise InputError(
            str(directory / "summary.json"), "no robot, stage or problem in the summary"
        ) from None
    cols = res.columns
    if stage == "pushing_stage":
        q, roles, feet, T = _pushing_phase(robot, spec, cols)
    elif stage == "leg_on_air":
        q, roles, feet, T = _swing_phase(robot, spec, cols)
    else:
        raise InputError(str(directory / "summary.json"), f"unknown stage {stage!r}")
    t = cols["time"] - cols["time"][0]
    phase = Phase(s["name"], stage, t0, t, q, roles, feet, T, _energy(cols), _moving(cols))
    return robot, phase


def phase_directories(directory: Path) -> list[Path]:
    """The stage result directories of ``directory`` in order (see the module docstring)."""
    if (directory / "summary.json").is_file():
        return [directory]
    for summary in sorted(directory.glob("*_summary.json")):
        try:
            stages = json.loads(summary.read_text()).get("stages")
        except (OSError, json.JSONDecodeError, AttributeError):
            continue
        if isinstance(stages, list) and stages:
            out = []
            for st in stages:
                name = st.get("name") if isinstance(st, dict) else None
                if name and (directory / name / "summary.json").is_file():
                    out.append(directory / name)
            if out:
                return out
    subs = sorted(p for p in directory.iterdir() if (p / "summary.json").is_file())
    if not subs:
        raise InputError(
            str(directory), "not a results directory (no summary.json, no stage results in it)"
        )
    return subs


def load_scene(directory: str | Path) -> Scene:
    """Read a stage or a multi-phase results directory (raises :class:`InputError`)."""
    d = Path(directory)
    if not d.is_dir():
        raise InputError(str(d), "not a results directory (no such directory)")
    phases = []
    robot = None
    t0 = 0.0
    for sub in phase_directories(d):
        robot, ph = load_phase(sub, t0)
        phases.append(ph)
        t0 += ph.duration
    assert robot is not None
    return Scene(robot, tuple(phases), d.resolve().name)


# ------------------------------------------------------------------------------ drawn geometry
@dataclass(frozen=True)
class PhaseGeometry:
    """Every drawn point of a phase in the drawing frame, m.

    ``legs``: ``(K, 4, 5, 3)`` joint points (legs 1..4, :data:`scene.POINT_NAMES`);
    ``outline``: ``(K, 4, 3)`` platform corners; ``centre``: ``(K, 3)`` platform centre.
    """

    legs: np.ndarray
    outline: np.ndarray
    centre: np.ndarray


def phase_geometry(scene: Scene, index: int) -> PhaseGeometry:
    """The drawn points of phase ``index`` (forward kinematics, then the world rotation)."""
    ph = scene.phases[index]
    W = scene.world_rotation()
    R = np.einsum("ij,kjl->kil", W, ph.T_O_P[:, :3, :3])
    p = ph.T_O_P[:, :3, 3] @ W.T
    legs = np.stack([air_points(scene.robot, leg, ph.q[leg]) for leg in LEGS], axis=1)
    legs = np.einsum("kij,kpnj->kpni", R, legs) + p[:, None, None, :]
    hips = legs[:, [leg - 1 for leg in outline_order(scene)], 0, :]
    return PhaseGeometry(legs, hips, p)


def scene_bounds(scene: Scene, geoms: list[PhaseGeometry]) -> tuple[np.ndarray, np.ndarray]:
    """Corners ``(lo, hi)`` (3,) of a box holding every drawn point and the footholds, m."""
    pts = [g.legs.reshape(-1, 3) for g in geoms]
    W = scene.world_rotation()
    for ph in scene.phases:
        pts += [np.array(list(ph.footholds.values())).reshape(-1, 3) @ W.T]
    allp = np.vstack(pts)
    return allp.min(axis=0) - 0.08, allp.max(axis=0) + 0.08


def surface_corners(scene: Scene, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The drawn surface patch: the box's extent on the plane ``z_O = 0``, (4, 3) world."""
    W = scene.world_rotation()
    corners = np.array(
        [[a, b, c] for a in (lo[0], hi[0]) for b in (lo[1], hi[1]) for c in (lo[2], hi[2])]
    )
    in_O = corners @ W  # world -> {O}
    x0, x1 = in_O[:, 0].min(), in_O[:, 0].max()
    y0, y1 = in_O[:, 1].min(), in_O[:, 1].max()
    patch = np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]])
    return patch @ W.T


# ------------------------------------------------------------------------------ frames
@dataclass(frozen=True)
class FrameRef:
    """One drawn frame: sample ``k`` of phase ``phase`` (index into :attr:`Scene.phases`).

    ``rate`` is how many seconds of motion the animation plays per second (the speed-up) and
    ``hold`` tells whether the frame is in a hold played faster.
    """

    phase: int
    k: int
    rate: float
    hold: bool


@dataclass(frozen=True)
class Timing:
    """Playback of a scene: frames per second and the speed-ups of motion and of holds."""

    fps: float
    speed: float
    hold_speed: float


def default_timing(
    scene: Scene, fps: float = 10.0, speed: float | None = None, hold_speed: float | None = None
) -> Timing:
    """Playback speeds: motion at ``speed`` (default: so it plays in at most 8 s, never slower
    than real time), holds at ``hold_speed`` (default: all holds together in about 3 s, at
    least 10 times ``speed``)."""
    moving_t, hold_t = 0.0, 0.0
    for ph in scene.phases:
        dt = np.diff(ph.time)
        mv = ph.moving[1:] | ph.moving[:-1]
        moving_t += float(dt[mv].sum())
        hold_t += float(dt[~mv].sum())
    sp = speed if speed is not None else max(1.0, moving_t / 8.0)
    hs = hold_speed if hold_speed is not None else max(10.0 * sp, hold_t / 3.0)
    return Timing(float(fps), float(sp), float(max(hs, sp)))


def frame_schedule(scene: Scene, timing: Timing) -> list[FrameRef]:
    """The frames to draw: through every phase, a step of ``speed / fps`` seconds of motion per
    frame while the robot moves and ``hold_speed / fps`` while it holds (a hold step never jumps
    over the start of the next motion); the last sample of each phase is always drawn.

    A frame shows the saved sample nearest to its time (no interpolation: the picture is the
    result); where the samples are sparser than the frames a sample is shown for several frames,
    so the playback speed stays what the caption says."""
    frames: list[FrameRef] = []
    for i, ph in enumerate(scene.phases):
        t = float(ph.time[0])
        end = float(ph.time[-1])
        starts = ph.time[1:][ph.moving[1:] & ~ph.moving[:-1]]
        while True:
            k = int(np.argmin(np.abs(ph.time - t)))
            hold = not bool(ph.moving[k])
            rate = timing.hold_speed if hold else timing.speed
            frames.append(FrameRef(i, k, rate, hold))
            if t >= end:
                break
            step = rate / timing.fps
            if hold:
                nxt = starts[starts > t + 1e-12]
                if nxt.size:
                    step = min(step, float(nxt[0]) - t)
            t = min(end, t + step)
    return frames


def energy_so_far(scene: Scene, ref: FrameRef) -> float:
    """Electrical energy drawn from the start of the motion to the frame, J."""
    before = sum(float(p.energy[-1]) for p in scene.phases[: ref.phase])
    return before + float(scene.phases[ref.phase].energy[ref.k])


def caption(scene: Scene, ref: FrameRef) -> str:
    """The frame's caption: phase, time, energy so far and the playback speed."""
    ph = scene.phases[ref.phase]
    t = ph.t0 + float(ph.time[ref.k])
    n = len(scene.phases)
    where = f"phase {ref.phase + 1}/{n}: {ph.name}" if n > 1 else ph.name
    play = f"hold, played at x{ref.rate:.3g}" if ref.hold else f"motion at x{ref.rate:.3g}"
    return (
        f"{where} | t = {t:5.2f} s of {scene.duration:.1f} s | "
        f"net electrical energy {energy_so_far(scene, ref):6.2f} J | {play}"
    )


__all__ = [
    "CLINGING",
    "FrameRef",
    "Timing",
    "caption",
    "default_timing",
    "energy_so_far",
    "frame_schedule",
    "LOCKED",
    "POINT_NAMES",
    "SWINGING",
    "Phase",
    "PhaseGeometry",
    "Scene",
    "air_points",
    "load_phase",
    "load_scene",
    "outline_order",
    "phase_directories",
    "phase_geometry",
    "scene_bounds",
    "surface_corners",
]

"""Problem files: YAML validated into typed, frozen objects before any model is built.

A problem file has a ``name``, a ``stage`` (``leg_on_air`` or ``pushing_stage``), the common
sections below, and the section of its stage.  ``robot`` overrides the shipped robot description
field by field.  Every error is an :class:`~kamambare_ocp.errors.InputError` that names the field.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictBool,
    ValidationError,
    field_validator,
    model_validator,
)

from .errors import InputError
from .limits import MAX_MULTISTART_RUNS, MAX_NODES, MAX_POINTS
from .robot import Robot, deep_merge, default_robot_dict, format_validation_error, robot_from_dict
from .strict import Integer, IntKey, Name, Number, load_yaml

TranscriptionMethod = Literal["radau", "hermite_simpson", "trapezoidal"]
ElectricalModel = Literal["full", "quasi_static"]
Objective = Literal["copper", "copper_friction", "electrical", "electrical_no_regen"]


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Horizon(_Spec):
    """Duration of the stage (s) and number of collocation intervals."""

    duration: Number = Field(gt=0, description="t_f, s")
    nodes: Integer = Field(ge=2, le=MAX_NODES, description="N, number of intervals")


class Transcription(_Spec):
    """Direct collocation scheme.  ``radau`` (Legendre-Gauss-Radau, L-stable) is the default."""

    method: TranscriptionMethod = "radau"
    degree: Integer = Field(
        default=3, ge=1, le=9, description="collocation points per interval (radau)"
    )
    mesh: tuple[Number, ...] | None = Field(
        default=None,
        description="interval boundaries as fractions of the duration, from 0 to 1, "
        "horizon.nodes + 1 of them (None: equal intervals)",
    )
    mesh_tolerance: Annotated[Number, Field(gt=0)] | Literal["off"] | None = Field(
        default=None,
        description="refine the mesh (kamambare_ocp.mesh) until every interval's error "
        "estimate (mesh_error, dimensionless) is at most this; None: the stage's default "
        "(swing 1e-4, pushing stage off), written resolved into summary.json; 'off': none",
    )
    max_intervals: int = Field(
        default=400, ge=2, le=5000, description="bound on the refined mesh's intervals"
    )
    mesh_error: Literal["slow", "ode", "all"] = Field(
        default="slow",
        description="what mesh_tolerance bounds: 'slow', the ODE part of the collocation error "
        "estimate over the state rows slower than duration / max_intervals (the local error "
        "of the angles and rates; not the motor currents, L/R = 0.1 ms, whose estimate stays "
        "O(1) at a voltage step at any h); 'ode', over every state row; 'all', with the "
        "algebraic part (O(1) where a friction mode switches inside an interval)",
    )

    @field_validator("mesh")
    @classmethod
    def _mesh(cls, v: tuple[float, ...] | None) -> tuple[float, ...] | None:
        if v is None:
            return v
        if len(v) < 2 or abs(v[0]) > 1e-12 or abs(v[-1] - 1.0) > 1e-12:
            raise ValueError("the interval boundaries must run from 0 to 1")
        if any(b <= a for a, b in zip(v[:-1], v[1:], strict=True)):
            raise ValueError("the interval boundaries must increase strictly")
        return v


class Limits(_Spec):
    """Motor limits, the same for every driven motor, and the joints' rate and acceleration
    bounds (``None``: the stage's default, written resolved into ``summary.json``)."""

    current_max: Number = Field(gt=0, description="I_max, A")
    voltage_max: Number = Field(gt=0, description="V_max, V")
    joint_rate_max: Number | None = Field(
        default=None, gt=0, description="|theta'| bound, rad/s (swing 3, pushing stage 1)"
    )
    joint_acc_max: Number | None = Field(
        default=None, gt=0, description="|theta''| bound, rad/s^2 (swing 100, pushing stage 20)"
    )


class Strategy(_Spec):
    """How the NLP is solved: the friction law and the solve strategies (README, "Solve
    strategies").  ``None`` fields take the stage's default (written resolved into
    ``summary.json``)."""

    friction: Literal["coulomb", "smooth"] | None = Field(
        default=None,
        description="'coulomb': set-valued sign with friction modes (default of the swing and "
        "the minimal-coordinate pushing stage); 'smooth': the robot file's "
        "tanh(qd / sign_width) (default of the full-coordinate pushing stage)",
    )
    continuation: tuple[Number, ...] | None = Field(
        default=None,
        description="fractions of the Coulomb friction and gear-mesh loss solved in turn before "
        "the problem itself (smooth friction; pushing-stage default [0.0, 0.5], swing [])",
    )
    screening: StrictBool = Field(
        default=True, description="only path rows near activity along the guess, verified"
    )
    max_rounds: Integer = Field(default=8, ge=1, le=50, description="solves of the active-set loop")
    widen: Integer = Field(
        default=2, ge=0, le=10, description="retries of an infeasible friction-mode pattern"
    )
    guess: Literal["default", "rest", "reference", "constant_height", "lifted"] = Field(
        default="default",
        description="initial guess: swing 'rest' (default) or 'reference'; pushing stage "
        "'constant_height' (default) or 'lifted'",
    )
    threads: Integer = Field(default=1, ge=1, le=16, description="threads of the per-point maps")

    @field_validator("continuation")
    @classmethod
    def _fractions(cls, v: tuple[Number, ...] | None) -> tuple[Number, ...] | None:
        if v is not None and any(not 0.0 <= a < 1.0 for a in v):
            raise ValueError("continuation fractions must be in [0, 1)")
        return v


class Margins(_Spec):
    """Robustness margins of the optimum (README, "Margins").  The singularity margin stays
    the top-level ``singularity_margin`` field (docs/decisions.md)."""

    friction_use: Number = Field(
        default=1.0,
        gt=0,
        le=1,
        description="share of the Coulomb (stiction) cone a standing joint may rely on: stuck "
        "joints keep |sigma| <= friction_use (Coulomb friction modes only)",
    )
    gripper_clearance: Number = Field(
        default=0.0,
        ge=0,
        description="m, least height of a gripper in the air above the surface away from its "
        "footholds (swing: a flat-top profile in time; pushing stage: the locked legs' grippers)",
    )


class Solver(_Spec):
    """Ipopt settings."""

    max_iter: Integer = Field(default=1000, ge=1)
    tol: Number = Field(default=1e-8, gt=0)
    print_level: Integer = Field(default=5, ge=0, le=12)
    linear_solver: str = Field(
        default="mumps", description="Ipopt's linear solver; only those this build provides"
    )
    max_wall_time: Number | None = Field(
        default=None, gt=0, description="s, Ipopt's wall-time limit per round (None: none)"
    )
    compile: StrictBool = Field(
        default=True,
        description="compile the per-point functions to C, cached on disk (off: interpreted; "
        "the environment variable KAMAMBARE_OCP_COMPILE=0 turns it off everywhere)",
    )

    @field_validator("linear_solver")
    @classmethod
    def _available(cls, v: str) -> str:
        from .linear_solvers import check_linear_solver

        check_linear_solver(v)
        return v


class MultiStart(_Spec):
    """Extra solves from perturbed initial guesses; the best optimum is kept."""

    runs: Integer = Field(default=0, ge=0, le=MAX_MULTISTART_RUNS)
    seed: Integer = 0
    perturbation: Number = Field(default=0.15, ge=0, description="rad, joint-angle perturbation")


class Clearance(_Spec):
    """Collision margins, m."""

    tip_height: Number = Field(default=0.03, ge=0, description="gripper lift at mid-swing")
    surface: Number = Field(default=0.02, ge=0, description="knee/joints above the surface")
    neighbour: Number = Field(default=0.06, ge=0, description="between legs")
    corridor: Number = Field(
        default=0.08,
        gt=0,
        description="gripper within this distance of its foothold-to-foothold line",
    )
    max_height: Number = Field(
        default=0.15, gt=0, description="gripper at most this far off the surface"
    )


class PlatformPose(_Spec):
    """Platform pose on the surface: centre in {O} (m) and yaw about the normal (deg).

    The mobility analysis (docs/closed_chain.md) shows that two clinging legs keep the platform
    parallel to the surface, so a pose is a position and a yaw.
    """

    position: tuple[Number, Number, Number]
    yaw_deg: Number = 0.0

    @field_validator("position")
    @classmethod
    def _above(cls, v: tuple[Number, Number, Number]) -> tuple[Number, Number, Number]:
        if v[2] <= 0:
            raise ValueError("the platform centre must be above the surface (z > 0)")
        return v


Angles4 = tuple[Number, Number, Number, Number]


class SwingLeg(_Spec):
    """One swinging leg: from its foothold ``start`` to ``target`` (points on the surface, m).

    ``start_angles`` / ``target_angles`` (theta1..theta4, rad; optional) replace the clinging
    pose at that end, e.g. a leg that starts lifted from the pose it was locked in during a
    push (``kamambare_ocp.gait``); theta4 is held during the swing, so both ends need the same.
    """

    leg: Integer = Field(ge=1, le=4)
    start: tuple[Number, Number]
    target: tuple[Number, Number]
    start_angles: Angles4 | None = None
    target_angles: Angles4 | None = None

    @model_validator(mode="after")
    def _moves(self) -> SwingLeg:
        lifted = self.start_angles is not None or self.target_angles is not None
        if self.start == self.target and not lifted:
            raise ValueError(f"leg {self.leg}: target equals start (the leg would not move)")
        return self


class LegOnAir(_Spec):
    """The "leg on the air" stage: the platform still, the listed legs swing."""

    platform: PlatformPose
    swing: tuple[SwingLeg, ...] = Field(min_length=1, max_length=2)
    clinging: dict[IntKey, tuple[Number, Number]] = Field(
        default_factory=dict, description="footholds of the legs that hold the platform"
    )
    gripper_angle_deg: Number = Field(
        default=0.0, description="phi = theta4 of the swinging legs at both ends (section 5: 0)"
    )
    clinging_angles: dict[IntKey, Angles4] = Field(
        default_factory=dict,
        description="joint angles (rad) of clinging legs (missing: the clinging pose, theta4 = 0)",
    )
    clearance: Clearance = Clearance()

    @model_validator(mode="after")
    def _legs(self) -> LegOnAir:
        legs = [s.leg for s in self.swing]
        if len(set(legs)) != len(legs):
            raise ValueError("a leg is listed twice in swing")
        for k in self.clinging:
            if k not in (1, 2, 3, 4):
                raise ValueError(f"clinging: leg {k} does not exist (legs are 1..4)")
            if k in legs:
                raise ValueError(f"clinging: leg {k} cannot both swing and cling")
        for k in self.clinging_angles:
            if k not in self.clinging:
                raise ValueError(f"clinging_angles: leg {k} is not clinging")
        return self


class PushingStage(_Spec):
    """The "pushing stage": two diagonal legs cling, the platform moves (closed chain).

    The closed chain has mobility 2 (docs/closed_chain.md): the platform stays parallel to the
    surface and moves on the coupler surface of a four-bar; the optimiser chooses its path.  The
    start is ``start`` with yaw ``start_yaw_deg``; the end is ``target`` with yaw
    ``target_yaw_deg`` (derived from the footholds when omitted), both at rest.
    """

    clinging: dict[IntKey, tuple[Number, Number]] = Field(description="footholds of the two legs")
    start: tuple[Number, Number, Number] = Field(description="platform centre P(0) in {O}, m")
    target: tuple[Number, Number, Number] = Field(description="platform centre P(1) in {O}, m")
    start_yaw_deg: Number = Field(description="platform yaw at P(0), deg")
    target_yaw_deg: Number | None = Field(
        default=None, description="platform yaw at P(1), deg (None: derived from the footholds)"
    )
    foothold_yaw_deg: dict[IntKey, Number] = Field(
        default_factory=dict,
        description="yaw of each clinging gripper's frame about the surface normal, deg "
        "(missing legs: 0, the paper's ^O R_A = I)",
    )
    locked: dict[IntKey, tuple[Number, Number, Number, Number]] = Field(
        default_factory=dict,
        description="joint angles theta1..theta4 (rad) of the legs in the air, locked to the "
        "platform (missing: derived, the tip locked_lift above its next foothold at the target)",
    )
    locked_lift: Number = Field(
        default=0.05, gt=0, description="m, tip height of a derived locked leg at the target"
    )
    passive_joints: tuple[Integer, ...] = (1,)
    torque_split: Literal["optimal", "pseudo_inverse"] = "optimal"
    coordinates: Literal["minimal", "full"] = Field(
        default="minimal",
        description="closed-chain formulation: 'minimal' (the two coordinates of the four-bar, "
        "closure exact by construction) or 'full' (8 joint angles with the 6 loop-closure "
        "equations, stabilised index-2 form)",
    )
    clearance: Clearance = Clearance()

    @field_validator("clinging")
    @classmethod
    def _pair(cls, v: dict[IntKey, tuple[Number, Number]]) -> dict[IntKey, tuple[Number, Number]]:
        legs = sorted(v)
        if any(k not in (1, 2, 3, 4) for k in legs):
            raise ValueError(f"legs {legs}: a leg that does not exist (legs are 1..4)")
        if legs not in ([1, 3], [2, 4]):
            raise ValueError(f"needs a diagonal pair (1 and 3, or 2 and 4), got {legs}")
        return v

    @field_validator("passive_joints")
    @classmethod
    def _joints(cls, v: tuple[int, ...]) -> tuple[int, ...]:
        if any(j not in (1, 2, 3, 4) for j in v) or len(set(v)) != len(v):
            raise ValueError(f"joints are 1..4, each at most once, got {list(v)}")
        if len(v) > 2:
            raise ValueError("at most 2 passive joints per leg (the chain needs 2 driven DOF)")
        return tuple(sorted(v))

    @model_validator(mode="after")
    def _legs(self) -> PushingStage:
        pair = sorted(self.clinging)
        air = [1, 2, 3, 4]
        for k in pair:
            air.remove(k)
        for k in self.locked:
            if k not in air:
                raise ValueError(f"locked: leg {k} is not one of the legs in the air {air}")
        for k in self.foothold_yaw_deg:
            if k not in pair:
                raise ValueError(f"foothold_yaw_deg: leg {k} is not clinging {pair}")
        return self


class Problem(_Spec):
    """A whole problem file."""

    name: Name
    stage: Literal["leg_on_air", "pushing_stage"]
    description: str = ""
    robot: dict[str, Any] = Field(default_factory=dict)
    horizon: Horizon
    transcription: Transcription = Transcription()
    electrical_model: ElectricalModel = "full"
    objective: Objective = "copper"
    limits: Limits
    singularity_margin: Number | None = Field(default=None, ge=0)
    margins: Margins = Margins()
    solver: Solver = Solver()
    strategy: Strategy = Strategy()
    multistart: MultiStart = MultiStart()
    leg_on_air: LegOnAir | None = None
    pushing_stage: PushingStage | None = None

    @model_validator(mode="after")
    def _stage_section(self) -> Problem:
        tr, n = self.transcription, self.horizon.nodes
        per = {"radau": tr.degree, "hermite_simpson": 2, "trapezoidal": 1}[tr.method]
        if n * per + 1 > MAX_POINTS:
            raise ValueError(
                f"horizon.nodes: {n} intervals of {per} points ({tr.method}) make "
                f"{n * per + 1} collocation points; the limit is {MAX_POINTS}"
            )
        if self.stage == "leg_on_air" and self.leg_on_air is None:
            raise ValueError("stage leg_on_air needs a leg_on_air section")
        if self.stage == "pushing_stage" and self.pushing_stage is None:
            raise ValueError("stage pushing_stage needs a pushing_stage section")
        mesh = self.transcription.mesh
        if mesh is not None and len(mesh) != self.horizon.nodes + 1:
            raise ValueError(
                f"transcription.mesh has {len(mesh)} boundaries, horizon.nodes = "
                f"{self.horizon.nodes} intervals need {self.horizon.nodes + 1}"
            )
        return self

    def resolved_robot(self) -> Robot:
        """The robot description with this problem's overrides applied."""
        return robot_from_dict(deep_merge(default_robot_dict(), self.robot), prefix="robot")

    def with_overrides(self, **changes: Any) -> Problem:
        """A copy with nested fields replaced, e.g. ``with_overrides(horizon={"nodes": 50})``."""
        data = deep_merge(self.model_dump(mode="python"), changes)
        return problem_from_dict(data)


def problem_from_dict(data: Any) -> Problem:
    """Validate a dictionary into a :class:`Problem`; robot overrides are validated too."""
    if not isinstance(data, dict):
        raise InputError("", "a problem file must be a YAML mapping of keys to values")
    try:
        problem = Problem.model_validate(data)
    except ValidationError as exc:
        err = format_validation_error(exc)
        raise err from None
    except RecursionError:
        raise InputError("", "the problem is nested too deeply") from None
    problem.resolved_robot()
    return problem


#: largest input file, bytes (the shipped problems are ~3 kB)
MAX_FILE_BYTES = 1_000_000


def read_yaml(path: str | Path) -> Any:
    """Parse a YAML file strictly (:func:`~kamambare_ocp.strict.load_yaml`).

    Raises :class:`InputError` naming the file if it cannot be read, is not UTF-8 text, is
    larger than :data:`MAX_FILE_BYTES`, is malformed, has a duplicate key, or nests too deeply.
    """
    p = Path(path)
    try:
        if p.is_dir():
            raise InputError(str(p), "is a directory, not a YAML file")
        if p.stat().st_size > MAX_FILE_BYTES:
            raise InputError(str(p), f"larger than {MAX_FILE_BYTES // 1000} kB")
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(
            str(p), f"cannot read file ({exc.strerror or exc.__class__.__name__})"
        ) from None
    except UnicodeDecodeError:
        raise InputError(str(p), "not a UTF-8 text file") from None
    try:
        return load_yaml(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        what = getattr(exc, "problem", None)
        raise InputError(str(p), f"malformed YAML{where}{': ' + what if what else ''}") from None
    except RecursionError:
        raise InputError(str(p), "nested too deeply") from None


#: the kinds of input file, the keys that mark each, and the command that takes it
FILE_KINDS = {
    "problem": (("stage",), "solve"),
    "cycle": (("stages",), "cycle"),
    "sweep": (("vary",), "sweep"),
    "climb": (("cycles", "height"), "climb"),
}


def file_kind(data: Any) -> str | None:
    """Which kind of input file a parsed YAML mapping is, by its marking keys
    (:data:`FILE_KINDS`); None when no kind or several kinds match."""
    if not isinstance(data, dict):
        return None
    kinds = [k for k, (keys, _) in FILE_KINDS.items() if any(key in data for key in keys)]
    if "cycle" in kinds and "climb" in kinds:
        kinds.remove("climb")  # a cycle file may say how many cycles it is
    return kinds[0] if len(kinds) == 1 else None


def check_file_kind(data: Any, path: str | Path, expected: str) -> None:
    """Refuse a file of another kind than ``expected`` (:class:`InputError` naming the file,
    its kind and the command that takes it), before its keys are checked one by one."""
    kind = file_kind(data)
    if kind is not None and kind != expected:
        command = FILE_KINDS[kind][1]
        raise InputError(
            str(path),
            f"is a {kind} file, not a {expected} file (run it with kamambare-ocp {command})",
        )


def load_problem(path: str | Path) -> Problem:
    """Read and validate a problem file (raises :class:`InputError` with a one-line reason)."""
    data = read_yaml(path)
    check_file_kind(data, path, "problem")
    return problem_from_dict(data)


__all__ = [
    "FILE_KINDS",
    "check_file_kind",
    "file_kind",
    "Clearance",
    "ElectricalModel",
    "Horizon",
    "LegOnAir",
    "Limits",
    "Margins",
    "MultiStart",
    "Objective",
    "PlatformPose",
    "Problem",
    "PushingStage",
    "Solver",
    "Strategy",
    "SwingLeg",
    "Transcription",
    "TranscriptionMethod",
    "load_problem",
    "problem_from_dict",
    "read_yaml",
]

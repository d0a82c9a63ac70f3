"""Climb files: a climb up a wall in trot cycles, validated into a typed, frozen object.

A climb file gives the start of the climb (the platform pose and the footholds of the first
clinging pair; omitted values are the paper's, derived by
:func:`kamambare_ocp.paper_example.pushing_geometry`), how far to climb (a number of cycles
or a height), the stride rule, the timing (each phase's duration in the sequential solve,
its bounds in the joint solve, and the average speed that fixes the total time), the motor
limits of each kind of phase, the nodes per phase and the solver settings.  The phases are
derived from it by :mod:`kamambare_ocp.gait`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, ValidationError, field_validator, model_validator

from .errors import InputError
from .robot import deep_merge, default_robot_dict, format_validation_error, robot_from_dict
from .spec import Limits, Solver, Transcription, _Spec, check_file_kind, read_yaml


class ClimbStart(_Spec):
    """Where the climb starts: platform centre (m, {O}), yaw (deg) and the footholds (m) of
    the pair that pushes first; ``None``: derived as in the paper (pushing_geometry)."""

    position: tuple[float, float, float] = (0.392, 0.0, 0.231)
    yaw_deg: float | None = None
    footholds: dict[int, tuple[float, float]] | None = None

    @field_validator("position")
    @classmethod
    def _above(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        if v[2] <= 0:
            raise ValueError("the platform centre must be above the surface (z > 0)")
        return v

    @field_validator("footholds")
    @classmethod
    def _pair(cls, v: dict[int, tuple[float, float]] | None) -> Any:
        if v is not None and sorted(v) not in ([1, 3], [2, 4]):
            raise ValueError(f"needs a diagonal pair (1 and 3, or 2 and 4), got {sorted(v)}")
        return v

    @model_validator(mode="after")
    def _both(self) -> ClimbStart:
        if (self.yaw_deg is None) != (self.footholds is None):
            raise ValueError("give both yaw_deg and footholds, or neither (the paper's)")
        return self


class Stride(_Spec):
    """The stride rule: each push moves the platform ``length`` m along the climbing direction
    (+y of {O}, against gravity); each swing steps its legs the same length along it, on the
    chord of their foothold circle (paper_example.swing_footholds)."""

    length: float = Field(default=0.39, gt=0, le=1.0, description="m per cycle (paper: 0.39)")
    lift: float = Field(
        default=0.05, gt=0, le=0.2, description="m, tip height of a locked leg (paper: 0.05)"
    )


class PhaseTiming(_Spec):
    """Duration (s) of a kind of phase in the sequential solve and its bounds in the joint one."""

    duration: float = Field(gt=0, description="s, the sequential solve's duration")
    min: float = Field(gt=0, description="s, least duration in the joint solve")
    max: float = Field(gt=0, description="s, largest duration in the joint solve")

    @model_validator(mode="after")
    def _order(self) -> PhaseTiming:
        if not self.min <= self.duration <= self.max:
            raise ValueError(
                f"needs min <= duration <= max, got {self.min}, {self.duration}, {self.max}"
            )
        return self


class Timing(_Spec):
    """Phase durations; ``average_speed`` (m/s) fixes the total time (``None``: the sum of the
    sequential durations)."""

    push: PhaseTiming = PhaseTiming(duration=40.0, min=10.0, max=90.0)
    swing: PhaseTiming = PhaseTiming(duration=60.0, min=8.0, max=90.0)
    lift: PhaseTiming = PhaseTiming(duration=10.0, min=3.0, max=30.0)
    average_speed: float | None = Field(default=None, gt=0, description="m/s")


class PhaseLimits(_Spec):
    """Motor limits of the pushing phases and of the swings and lifts (Table 3)."""

    push: Limits = Limits(current_max=3.5, voltage_max=12.0)
    swing: Limits = Limits(current_max=2.8, voltage_max=12.0)


class JointSolve(_Spec):
    """The joint solve's continuation in the smoothing width ``w`` of the friction sign
    ``tanh(qd / w)``: it solves the joint NLP with each of ``sign_widths`` (rad/s) in turn,
    each warm-started from the one before, then with the robot's own width (the result).  A
    sharp sign over long holds (most points have ``|qd| < w``) makes the Lagrangian strongly
    indefinite there; a wider sign first takes the durations and the motion near the optimum
    (docs/decisions.md).  ``()``: one solve with the robot's width."""

    sign_widths: tuple[float, ...] = Field(
        default=(0.01,), description="rad/s, widths solved before the robot's own"
    )
    compile_steps: bool = Field(
        default=False,
        description="compile the NLPs of the continuation's steps too (off: interpreted, no "
        "compile time for a model solved once)",
    )

    @field_validator("sign_widths")
    @classmethod
    def _positive(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if any(not (w > 0 and math.isfinite(w)) for w in v):
            raise ValueError(f"every width must be a positive number (rad/s), got {list(v)}")
        return v


class Polish(_Spec):
    """The per-phase polish after the joint (or the sequential) solve: every phase of the result
    solved again on its own, on a finer mesh, with its optimal duration and its planned end
    poses (so the joins stay exact), for an open-loop replay that ``verify`` passes
    (:mod:`kamambare_ocp.climb_polish`).  ``None`` in the climb file: no polish."""

    nodes: int = Field(default=100, ge=2, le=400, description="intervals of every phase")
    h0: float = Field(
        default=0.005, gt=0, le=1.0, description="s, first and last interval of a push's mesh"
    )
    ratio: float = Field(
        default=1.5, ge=1.0, le=4.0, description="growth of a push's intervals from its ends"
    )
    swing_friction: Literal["coulomb", "smooth"] = Field(
        default="coulomb",
        description="friction law of the polished swings and lifts: 'coulomb' (the stand-alone "
        "swing's friction modes and its mesh refinement) or 'smooth' (the climb's)",
    )


class ClimbSpec(_Spec):
    """A whole climb file."""

    name: str = Field(pattern=r"^[A-Za-z0-9_.-]+$")
    description: str = ""
    robot: dict[str, Any] = Field(default_factory=dict)
    start: ClimbStart = ClimbStart()
    cycles: int | None = Field(default=None, ge=1, le=50)
    height: float | None = Field(default=None, gt=0, description="m to climb")
    stride: Stride = Stride()
    timing: Timing = Timing()
    limits: PhaseLimits = PhaseLimits()
    nodes: int = Field(default=20, ge=2, le=400, description="intervals of every phase")
    transcription: Transcription = Transcription()
    singularity_margin: float | None = Field(default=None, ge=0)
    solver: Solver = Solver()
    joint: JointSolve = JointSolve()
    polish: Polish | None = None
    threads: int = Field(default=1, ge=1, le=16)

    @model_validator(mode="after")
    def _extent(self) -> ClimbSpec:
        if (self.cycles is None) == (self.height is None):
            raise ValueError("give either cycles or height")
        return self

    @property
    def n_cycles(self) -> int:
        """Trot cycles: ``cycles``, or the height over the stride rounded up."""
        if self.cycles is not None:
            return self.cycles
        assert self.height is not None
        return max(1, math.ceil(self.height / self.stride.length - 1e-9))

    def resolved_robot(self) -> Any:
        return robot_from_dict(deep_merge(default_robot_dict(), self.robot), prefix="robot")

    def with_cycles(self, cycles: int) -> ClimbSpec:
        """A copy that climbs ``cycles`` trot cycles."""
        data = self.model_dump(mode="python")
        data.update(cycles=cycles, height=None)
        return climb_from_dict(data)


def climb_from_dict(data: Any) -> ClimbSpec:
    """Validate a mapping into a :class:`ClimbSpec` (raises :class:`InputError`)."""
    if not isinstance(data, dict):
        raise InputError("", "a climb file must be a YAML mapping of keys to values")
    try:
        spec = ClimbSpec.model_validate(data)
    except ValidationError as exc:
        raise format_validation_error(exc) from None
    spec.resolved_robot()
    return spec


def load_climb(path: str | Path) -> ClimbSpec:
    """Read and validate a climb file (raises :class:`InputError` with a one-line reason)."""
    data = read_yaml(path)
    check_file_kind(data, path, "climb")
    return climb_from_dict(data)


__all__ = [
    "ClimbSpec",
    "ClimbStart",
    "JointSolve",
    "PhaseLimits",
    "PhaseTiming",
    "Polish",
    "Stride",
    "Timing",
    "climb_from_dict",
    "load_climb",
]

"""Typed, frozen robot description of Kamambare I, loaded from YAML.

The shipped default is ``kamambare_ocp/data/kamambare_i.yaml``; a problem file can override any
field (see :func:`load_robot`).  All quantities are SI.
"""

from __future__ import annotations

import copy
import math
from importlib import resources
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from .errors import InputError

LINK_KEYS = ("L1", "L2", "L3", "L4", "L5")


class _Frozen(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class DHRow(_Frozen):
    """One row of Table 1 (modified DH): RotX(alpha_prev) TransX(a_prev) RotZ(theta) TransZ(d)."""

    joint: int = Field(ge=1, le=4)
    alpha_prev: float
    a_prev: str | float
    d: str | float


class PlatformRow(_Frozen):
    """Last row of Table 1 (hip E_l -> platform centre P), no joint."""

    alpha_prev: float
    a_prev: str | float
    d: str | float


class Link(_Frozen):
    """A rigid link of Table 2: length (m), mass (kg), principal moment of inertia (kg m^2)."""

    name: str
    length: float = Field(gt=0)
    mass: float = Field(ge=0)
    inertia: float = Field(ge=0)


class Platform(_Frozen):
    """Where the hips sit on the platform (angles of the corners in {P}, degrees)."""

    corner_angle_deg: dict[int, float]
    diagonal_pairs: tuple[tuple[int, int], tuple[int, int]]

    @field_validator("corner_angle_deg")
    @classmethod
    def _four_legs(cls, v: dict[int, float]) -> dict[int, float]:
        if sorted(v) != [1, 2, 3, 4]:
            raise ValueError("needs exactly legs 1, 2, 3, 4")
        return v


class JointLimits(_Frozen):
    """Joint ranges (rad), per joint number of the leg."""

    theta1: tuple[float, float]
    theta2: tuple[float, float]
    theta3: tuple[float, float]
    theta4: tuple[float, float]

    @model_validator(mode="after")
    def _ordered(self) -> JointLimits:
        for k in ("theta1", "theta2", "theta3", "theta4"):
            lo, hi = getattr(self, k)
            if not lo < hi:
                raise ValueError(f"{k}: lower bound {lo} must be below upper bound {hi}")
        return self

    def as_list(self) -> list[tuple[float, float]]:
        """Limits of joints 1..4 in order."""
        return [self.theta1, self.theta2, self.theta3, self.theta4]


class Surface(_Frozen):
    """Climbing surface: inclination from the horizontal (deg) and gravity magnitude (m/s^2)."""

    inclination_deg: float = Field(ge=0.0, le=180.0)
    gravity: float = Field(ge=0.0)

    def gravity_vector(self) -> tuple[float, float, float]:
        """Gravity in {O}: -g (0, sin(incl), cos(incl)); along -y on a wall, -z on a floor."""
        a = math.radians(self.inclination_deg)
        return (0.0, -self.gravity * math.sin(a), -self.gravity * math.cos(a))


class Motor(_Frozen):
    """DC motor + gearbox at a joint.

    Armature: ``V = R i + L di/dt + k_e n qdot``; joint torque ``n k_t i`` less the gear loss, the
    friction and the reflected rotor inertia ``n^2 J_m qddot``.
    """

    resistance: float = Field(gt=0)
    inductance: float = Field(ge=0)
    torque_constant: float = Field(gt=0)
    emf_constant: float = Field(gt=0)
    rotor_inertia: float = Field(ge=0)
    gear_ratio: float = Field(gt=0)
    gear_efficiency: float = Field(gt=0, le=1)

    @model_validator(mode="after")
    def _si_constants(self) -> Motor:
        # In SI units energy conservation makes k_e (V s/rad) equal k_t (N m/A); a mismatch would
        # let the model create or destroy energy.
        if abs(self.emf_constant - self.torque_constant) > 1e-9 * self.torque_constant:
            raise ValueError(
                f"emf_constant {self.emf_constant} V s/rad must equal torque_constant "
                f"{self.torque_constant} N m/A in SI units"
            )
        return self


class Friction(_Frozen):
    """Joint friction of eq. 60: ``c sgn(qdot) + b qdot``, with sgn smoothed by tanh(qdot/width)."""

    coulomb: float = Field(ge=0)
    viscous: float = Field(ge=0)
    sign_width: float = Field(gt=0)


class Robot(_Frozen):
    """The whole robot description."""

    name: str
    dh_table: tuple[DHRow, DHRow, DHRow, DHRow]
    platform_row: PlatformRow
    links: dict[str, Link]
    platform: Platform
    joint_limits: JointLimits
    surface: Surface
    motor: Motor
    friction: Friction

    @field_validator("links")
    @classmethod
    def _five_links(cls, v: dict[str, Link]) -> dict[str, Link]:
        if sorted(v) != sorted(LINK_KEYS):
            raise ValueError(f"needs exactly the links {', '.join(LINK_KEYS)}")
        return v

    @model_validator(mode="after")
    def _resolvable(self) -> Robot:
        for row in (*self.dh_table, self.platform_row):
            for val in (row.a_prev, row.d):
                self.length(val)
        if [r.joint for r in self.dh_table] != [4, 3, 2, 1]:
            raise ValueError("dh_table rows must be joints 4, 3, 2, 1 (surface -> platform)")
        return self

    # -- convenience ------------------------------------------------------------------------
    def length(self, value: str | float) -> float:
        """Resolve a DH entry: a number, ``"0"``, or a link name such as ``"L3"``."""
        if isinstance(value, (int, float)):
            return float(value)
        if value in self.links:
            return self.links[value].length
        try:
            return float(value)
        except ValueError:
            raise ValueError(
                f"unknown length {value!r}; use a number or one of {LINK_KEYS}"
            ) from None

    @property
    def L(self) -> dict[str, float]:
        """Link lengths by key (``L["L3"]``), m."""
        return {k: v.length for k, v in self.links.items()}

    def gravity(self) -> tuple[float, float, float]:
        """Gravity vector in the surface frame {O}, m/s^2."""
        return self.surface.gravity_vector()


def deep_merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for k, v in override.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def default_robot_dict() -> dict[str, Any]:
    """The shipped description as a plain dictionary."""
    text = resources.files("kamambare_ocp").joinpath("data/kamambare_i.yaml").read_text()
    return yaml.safe_load(text)


def format_validation_error(exc: ValidationError, prefix: str = "") -> InputError:
    """Turn the first pydantic error into an :class:`InputError` naming the field."""
    err = exc.errors()[0]
    loc = ".".join(str(p) for p in err["loc"])
    field = f"{prefix}.{loc}" if prefix and loc else (prefix or loc)
    msg = err["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    if err["type"] == "extra_forbidden":
        msg = "unknown key"
    elif err["type"] == "missing":
        msg = "missing field"
    return InputError(field, msg)


def robot_from_dict(data: dict[str, Any], prefix: str = "robot") -> Robot:
    """Validate a description dictionary into a :class:`Robot` (raises :class:`InputError`)."""
    try:
        return Robot.model_validate(data)
    except ValidationError as exc:
        raise format_validation_error(exc, prefix) from None


def load_robot(overrides: dict[str, Any] | None = None, path: str | Path | None = None) -> Robot:
    """Load the default description (or ``path``) and apply field-by-field ``overrides``."""
    if path is not None:
        try:
            data = yaml.safe_load(Path(path).read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise InputError(
                str(path), f"cannot read robot file ({exc.__class__.__name__})"
            ) from None
    else:
        data = default_robot_dict()
    if overrides:
        data = deep_merge(data, overrides)
    return robot_from_dict(data)

"""Typed, frozen robot description of Kamambare I, loaded from YAML.

The shipped default is ``kamambare_ocp/data/kamambare_i.yaml``; a problem file can override any
field (see :func:`load_robot`).  All quantities are SI.
"""

from __future__ import annotations

import copy
import functools
import math
from importlib import resources
from pathlib import Path
from typing import Any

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
from .strict import Integer, IntKey, Number, load_shipped_yaml, load_yaml

LINK_KEYS = ("L1", "L2", "L3", "L4", "L5")


class _Frozen(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class DHRow(_Frozen):
    """One row of Table 1 (modified DH): RotX(alpha_prev) TransX(a_prev) RotZ(theta) TransZ(d)."""

    joint: Integer = Field(ge=1, le=4)
    alpha_prev: Number
    a_prev: str | Number
    d: str | Number


class PlatformRow(_Frozen):
    """Last row of Table 1 (hip E_l -> platform centre P), no joint."""

    alpha_prev: Number
    a_prev: str | Number
    d: str | Number


class Link(_Frozen):
    """A rigid link of Table 2: length (m), mass (kg), principal moment of inertia (kg m^2)."""

    name: str
    length: Number = Field(gt=0)
    mass: Number = Field(ge=0)
    inertia: Number = Field(ge=0)


class Platform(_Frozen):
    """Where the hips sit on the platform (angles of the corners in {P}, degrees)."""

    corner_angle_deg: dict[IntKey, Number]
    diagonal_pairs: tuple[tuple[Integer, Integer], tuple[Integer, Integer]]

    @field_validator("corner_angle_deg")
    @classmethod
    def _four_legs(cls, v: dict[int, float]) -> dict[int, float]:
        if sorted(v) != [1, 2, 3, 4]:
            raise ValueError("needs exactly legs 1, 2, 3, 4")
        return v


class JointLimits(_Frozen):
    """Joint ranges (rad), per joint number of the leg."""

    theta1: tuple[Number, Number]
    theta2: tuple[Number, Number]
    theta3: tuple[Number, Number]
    theta4: tuple[Number, Number]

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

    inclination_deg: Number = Field(ge=0.0, le=180.0)
    gravity: Number = Field(ge=0.0)

    def gravity_vector(self) -> tuple[float, float, float]:
        """Gravity in {O}: -g (0, sin(incl), cos(incl)); along -y on a wall, -z on a floor."""
        a = math.radians(self.inclination_deg)
        return (0.0, -self.gravity * math.sin(a), -self.gravity * math.cos(a))


class Motor(_Frozen):
    """DC motor + gearbox at a joint.

    Armature: ``V = R i + L di/dt + k_e n qdot``; joint torque ``n k_t i`` less the gear loss, the
    friction and the reflected rotor inertia ``n^2 J_m qddot``.
    """

    resistance: Number = Field(gt=0)
    inductance: Number = Field(ge=0)
    torque_constant: Number = Field(gt=0)
    emf_constant: Number = Field(gt=0)
    rotor_inertia: Number = Field(ge=0)
    gear_ratio: Number = Field(gt=0)
    gear_efficiency: Number = Field(gt=0, le=1)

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

    coulomb: Number = Field(ge=0)
    viscous: Number = Field(ge=0)
    sign_width: Number = Field(gt=0)


class Grip(_Frozen):
    """The holding envelope of one gripper, in its own frame (z along the surface normal, away
    from the surface; the wrench is the one the surface applies on the gripper at its gripping
    point A).  Defaults (the paper gives none): docs/assumptions.md, "Gripper envelope".

    Holds when, with ``f_n = f_z`` (> 0 pressed on the surface) and ``s = safety_factor``:
    ``-f_n <= pull_off / s``; ``|f_t| <= (friction f_n + shear_adhesion) / s``;
    ``|(m_x, m_y)| <= peel_moment / s``; ``|m_z| <= twist_moment / s``.
    """

    pull_off: Number = Field(default=100.0, gt=0, description="N, largest pull-off force")
    friction: Number = Field(default=0.5, ge=0, description="friction coefficient of the shear")
    shear_adhesion: Number = Field(
        default=120.0, ge=0, description="N, shear held at zero normal force (claws, adhesion)"
    )
    peel_moment: Number = Field(default=50.0, gt=0, description="N m, in-plane (peel) moment")
    twist_moment: Number = Field(default=25.0, gt=0, description="N m, moment about the normal")
    safety_factor: Number = Field(default=1.5, ge=1, description="every limit divided by it")
    enforce: StrictBool = Field(
        default=True, description="constrain the optimum (false: only report the use)"
    )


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
    grip: Grip = Grip()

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
    def length(self, value: str | Number) -> float:
        """Resolve a DH entry: a number, ``"0"``, or a link name such as ``"L3"``."""
        if isinstance(value, (int, float)):
            return float(value)
        if value in self.links:
            return self.links[value].length
        try:
            out = float(value)
            if not math.isfinite(out):
                raise ValueError
            return out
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
    """The shipped description as a plain dictionary (a copy: the caller may change it)."""
    text = resources.files("kamambare_ocp").joinpath("data/kamambare_i.yaml").read_text()
    return copy.deepcopy(_parsed_yaml(text))


@functools.lru_cache(maxsize=4)
def _parsed_yaml(text: str) -> dict[str, Any]:
    """``text`` parsed (once per text: every problem validation and stage build reads the
    shipped robot file)."""
    return load_shipped_yaml(text)


#: pydantic error types and the words that replace pydantic's own message
_PLAIN = {
    "extra_forbidden": "unknown key",
    "missing": "missing field",
    "model_type": "must be a mapping (key: value pairs)",
    "model_attributes_type": "must be a mapping (key: value pairs)",
    "dict_type": "must be a mapping (key: value pairs)",
    "tuple_type": "must be a list",
    "list_type": "must be a list",
    "string_type": "must be a text",
    "int_type": "must be an integer",
    "int_parsing": "must be an integer",
    "int_from_float": "must be an integer",
    "float_type": "must be a number",
    "float_parsing": "must be a number",
    "finite_number": "must be a finite number",
    "bool_type": "must be true or false",
}


def format_validation_error(exc: ValidationError, prefix: str = "") -> InputError:
    """Turn the first pydantic error into an :class:`InputError` naming the field, in words.

    A mapping key that fails (pydantic's ``[key]`` location) is named as ``field.key``; the
    messages never show pydantic's class names or patterns.
    """
    err = exc.errors(include_url=False)[0]
    parts = [str(p) for p in err["loc"]]
    key = None
    if parts and parts[-1] == "[key]":  # a mapping key failed: name the mapping and the key
        key = parts[-2] if len(parts) > 1 else ""
        parts = parts[:-2]
    loc = ".".join(parts)
    field = f"{prefix}.{loc}" if prefix and loc else (prefix or loc)
    kind = err["type"]
    msg = str(err["msg"])
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    elif msg.startswith("Assertion failed, "):
        msg = msg[len("Assertion failed, ") :]
    elif kind in _PLAIN:
        msg = _PLAIN[kind]
    elif kind == "literal_error":
        msg = "must be one of " + msg.split("Input should be ", 1)[-1]
    elif kind in ("too_short", "too_long"):
        msg = msg.replace("Tuple should", "must").replace("List should", "must")
        msg = msg.replace(" after validation", "")
    elif msg.startswith("Input should be "):
        msg = "must be " + msg[len("Input should be ") :]
    if key is not None:
        msg = f"key {key!r}: {msg}"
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
            data = load_yaml(Path(path).read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
            raise InputError(
                str(path), f"cannot read robot file ({exc.__class__.__name__})"
            ) from None
    else:
        data = default_robot_dict()
    if overrides:
        data = deep_merge(data, overrides)
    return robot_from_dict(data)

"""Sweep files: a base problem and the fields to vary, validated into points before any solve.

A sweep file names a base problem (a stage problem file, relative to the sweep file), fixed
``overrides`` and the fields to ``vary``, all by their dotted names in the problem schema
(``robot.motor.gear_ratio``, ``horizon.duration``, ``limits.current_max``,
``leg_on_air.swing.0.target``, ...).  A varied field is a list of values or a range
``{start, stop, num | step, log, integer}``; ``sample`` combines them as a full ``grid``
(Cartesian product), ``zip`` (lists of one length, varied together), or ``random`` /
``latin_hypercube`` with ``samples`` points drawn with ``seed`` (a range is then the interval
``[start, stop]``, a list a set to draw from).  Every point is resolved into a validated
:class:`~kamambare_ocp.spec.Problem`; a bad point raises :class:`InputError` naming the point
and the field.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from .errors import InputError
from .robot import deep_merge, default_robot_dict, format_validation_error
from .spec import Problem, check_file_kind, load_problem, problem_from_dict, read_yaml

SampleKind = Literal["grid", "zip", "random", "latin_hypercube"]

#: Most points one sweep file may define (a guard against a typo such as ``num: 1e6``).
MAX_POINTS = 100_000


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Range(_Spec):
    """Values from ``start`` to ``stop`` (both included): ``num`` values or a ``step``.

    ``log`` spaces them geometrically; ``integer`` rounds them to integers (e.g.
    ``horizon.nodes``).  For ``random`` and ``latin_hypercube`` sampling the range is the interval
    the samples are drawn from, and ``num`` / ``step`` are not given.
    """

    start: float
    stop: float
    num: int | None = Field(default=None, ge=1, le=MAX_POINTS)
    step: float | None = Field(default=None, gt=0)
    log: bool = False
    integer: bool = False

    @model_validator(mode="after")
    def _consistent(self) -> Range:
        if self.num is not None and self.step is not None:
            raise ValueError("give num or step, not both")
        if self.log and (self.start <= 0 or self.stop <= 0):
            raise ValueError("a log range needs start > 0 and stop > 0")
        if self.step is not None and self.log:
            raise ValueError("a log range is given by num, not step")
        if self.step is not None and self.stop < self.start:
            raise ValueError("a range with a step needs stop >= start")
        return self

    def values(self) -> list[float | int]:
        """The values of a ``grid`` / ``zip`` range."""
        if self.step is not None:
            n = int(np.floor((self.stop - self.start) / self.step + 1e-9)) + 1
            if n > MAX_POINTS:
                raise ValueError(f"{n} values, more than {MAX_POINTS}")
            vals = self.start + self.step * np.arange(n)
        else:
            n = 1 if self.num is None else self.num
            if self.log:
                vals = np.geomspace(self.start, self.stop, n)
            else:
                vals = np.linspace(self.start, self.stop, n)
        return self._typed(vals)

    def from_unit(self, u: np.ndarray) -> list[float | int]:
        """Values for samples ``u`` (m,) in [0, 1) mapped onto the interval."""
        if self.log:
            lo, hi = np.log(self.start), np.log(self.stop)
            vals = np.exp(lo + u * (hi - lo))
        else:
            vals = self.start + u * (self.stop - self.start)
        return self._typed(vals)

    def _typed(self, vals: np.ndarray) -> list[float | int]:
        if self.integer:
            return [int(round(float(v))) for v in vals]
        return [float(v) for v in vals]


class SweepSpec(_Spec):
    """A whole sweep file."""

    name: str = Field(pattern=r"^[A-Za-z0-9_.-]+$")
    description: str = ""
    problem: str = Field(description="the base problem file, relative to the sweep file")
    overrides: dict[str, Any] = Field(
        default_factory=dict, description="fixed changes of the base, by dotted field name"
    )
    vary: dict[str, list[Any] | Range] = Field(min_length=1)
    sample: SampleKind = "grid"
    samples: int | None = Field(
        default=None, ge=1, le=MAX_POINTS, description="points of random / latin_hypercube"
    )
    seed: int = 0
    warm_start: bool = Field(
        default=False,
        description="seed each point from the nearest solved point (default: every point from "
        "the stage's own initial guess, as a single solve)",
    )

    @field_validator("vary", mode="before")
    @classmethod
    def _fields(cls, v: Any) -> Any:
        # one message per varied field (a union would report every alternative)
        if not isinstance(v, dict):
            return v
        out: dict[str, Any] = {}
        for field, spec in v.items():
            if isinstance(spec, dict):
                try:
                    out[field] = Range.model_validate(spec)
                except ValidationError as exc:
                    raise format_validation_error(exc, f"vary.{field}") from None
            elif isinstance(spec, (list, tuple)):
                out[field] = list(spec)
            else:
                raise InputError(
                    f"vary.{field}", "a list of values or a range {start, stop, num | step}"
                )
        return out

    @model_validator(mode="after")
    def _sampling(self) -> SweepSpec:
        drawn = self.sample in ("random", "latin_hypercube")
        if drawn and self.samples is None:
            raise ValueError(f"sample {self.sample} needs samples (the number of points)")
        if not drawn and self.samples is not None:
            raise ValueError(f"samples is for random or latin_hypercube, not {self.sample}")
        for field, spec in self.vary.items():
            if isinstance(spec, list) and not spec:
                raise ValueError(f"vary.{field}: an empty list of values")
            if isinstance(spec, Range):
                given = spec.num is not None or spec.step is not None
                if drawn and given:
                    raise ValueError(
                        f"vary.{field}: {self.sample} draws from [start, stop]; "
                        "num and step are for grid and zip"
                    )
                if not drawn and not given:
                    raise ValueError(f"vary.{field}: a range needs num or step")
        return self


@dataclass(frozen=True)
class SweepPoint:
    """One resolved point of a sweep.

    Attributes
    ----------
    index
        Position in the sweep (0-based).
    values
        The varied fields' values, by dotted name.
    problem
        The validated problem of this point (named ``point_id``).
    key
        Hash of the resolved problem (every field except name and description, and the whole
        resolved robot): equal keys are the same solve.
    """

    index: int
    values: dict[str, Any]
    problem: Problem
    key: str

    @property
    def point_id(self) -> str:
        """Directory name of the point: ``<index>_<key>``."""
        return f"{self.index:03d}_{self.key}"


# ------------------------------------------------------------------------------ field paths
def _find_key(node: dict[Any, Any], part: str) -> Any:
    for k in node:
        if str(k) == part:
            return k
    return None


def _set_path(data: Any, parts: list[str], value: Any, field: str, prefix: str = "") -> None:
    """Set ``data[parts[0]][parts[1]]... = value``; the path must exist already."""
    node = data
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        where = prefix + ".".join(parts[: depth + 1])
        if isinstance(node, dict):
            k = _find_key(node, part)
            if k is None:
                raise InputError(field, f"not a field of the problem ({where} does not exist)")
        elif isinstance(node, (list, tuple)):
            if not part.isdigit() or int(part) >= len(node):
                raise InputError(field, f"{where}: not an index of a list of {len(node)}")
            k = int(part)
        else:
            raise InputError(field, f"not a field of the problem ({where} is inside a value)")
        if last:
            node[k] = copy.deepcopy(value)
        else:
            if isinstance(node[k], tuple):
                node[k] = list(node[k])
            node = node[k]


def _diff(base: Any, new: Any) -> Any:
    """The part of ``new`` that differs from ``base`` (dicts recursively, the rest whole)."""
    if isinstance(base, dict) and isinstance(new, dict):
        out = {}
        for k, v in new.items():
            if k not in base:
                out[k] = v
            else:
                d = _diff(base[k], v)
                if d is not _SAME:
                    out[k] = d
        return out if out else _SAME
    return _SAME if base == new else new


_SAME = object()


def apply_fields(base: Problem, values: dict[str, Any]) -> dict[str, Any]:
    """The base problem as a dictionary with the dotted fields set to ``values``.

    ``robot.*`` fields are set in the resolved robot description and kept as the smallest
    override of the shipped one.  Raises :class:`InputError` for a field that does not exist.
    """
    data = base.model_dump(mode="python")
    default_robot = default_robot_dict()
    robot = deep_merge(default_robot, base.robot)
    touched_robot = False
    for field, value in values.items():
        parts = field.split(".")
        if not all(parts):
            raise InputError(field, "not a dotted field name")
        if parts[0] == "robot":
            if len(parts) == 1:
                raise InputError(field, "name a field of the robot, e.g. robot.motor.gear_ratio")
            _set_path(robot, parts[1:], value, field, "robot.")
            touched_robot = True
        else:
            _set_path(data, parts, value, field)
    if touched_robot:
        d = _diff(default_robot, robot)
        data["robot"] = {} if d is _SAME else d
    return data


def problem_key(problem: Problem) -> str:
    """Hash (12 hex digits) of a resolved problem, its name and description left out."""
    dump = problem.model_dump(mode="json")
    dump.pop("name", None)
    dump.pop("description", None)
    dump["robot"] = problem.resolved_robot().model_dump(mode="json")
    text = json.dumps(dump, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def _point_label(values: dict[str, Any]) -> str:
    return ", ".join(f"{k} = {v!r}" for k, v in values.items())


def resolve_point(base: Problem, values: dict[str, Any], index: int, sweep: str) -> SweepPoint:
    """Validate one point; :class:`InputError` names the point and the field."""
    label = _point_label(values)
    try:
        data = apply_fields(base, values)
        data["description"] = f"{sweep} point {index}: {label}"
        data["name"] = "point"
        problem = problem_from_dict(data)
    except InputError as exc:
        raise InputError(f"point {index} ({label}): {exc.field}", exc.reason) from None
    key = problem_key(problem)
    point_id = SweepPoint(index, dict(values), problem, key).point_id
    return SweepPoint(index, dict(values), problem.model_copy(update={"name": point_id}), key)


# ------------------------------------------------------------------------------ sampling
def point_values(spec: SweepSpec) -> list[dict[str, Any]]:
    """The varied values of every point, in sweep order."""
    fields = list(spec.vary)
    if spec.sample in ("grid", "zip"):
        columns = []
        for f in fields:
            s = spec.vary[f]
            try:
                columns.append(list(s) if isinstance(s, list) else s.values())
            except ValueError as exc:
                raise InputError(f"vary.{f}", str(exc)) from None
        if spec.sample == "zip":
            lengths = {f: len(c) for f, c in zip(fields, columns, strict=True)}
            if len(set(lengths.values())) > 1:
                raise InputError("vary", f"zip needs values of one length, got {lengths}")
            combos = list(zip(*columns, strict=True))
        else:
            total = int(np.prod([len(c) for c in columns]))
            if total > MAX_POINTS:
                raise InputError("vary", f"the grid has {total} points, more than {MAX_POINTS}")
            combos = list(itertools.product(*columns))
    else:
        n = int(spec.samples or 0)
        rng = np.random.default_rng(spec.seed)
        if spec.sample == "latin_hypercube":
            from scipy.stats import qmc

            unit = qmc.LatinHypercube(d=len(fields), seed=rng).random(n)
        else:
            unit = rng.random((n, len(fields)))
        cols = []
        for j, f in enumerate(fields):
            s = spec.vary[f]
            if isinstance(s, Range):
                cols.append(s.from_unit(unit[:, j]))
            else:
                idx = np.minimum((unit[:, j] * len(s)).astype(int), len(s) - 1)
                cols.append([s[i] for i in idx])
        combos = list(zip(*cols, strict=True))
    return [dict(zip(fields, c, strict=True)) for c in combos]


def sweep_points(base: Problem, spec: SweepSpec) -> list[SweepPoint]:
    """Resolve and validate every point (the fixed overrides first)."""
    if spec.overrides:
        try:
            base = problem_from_dict(apply_fields(base, spec.overrides))
        except InputError as exc:
            raise InputError(f"overrides.{exc.field}", exc.reason) from None
    values = point_values(spec)
    return [resolve_point(base, v, i, spec.name) for i, v in enumerate(values)]


def points_from_overrides(
    base: Problem, overrides_list: list[dict[str, Any]], sweep: str = "sweep"
) -> list[SweepPoint]:
    """Points from a list of ``{dotted field: value}`` dictionaries (the Python API)."""
    return [resolve_point(base, dict(v), i, sweep) for i, v in enumerate(overrides_list)]


def load_sweep(path: str | Path) -> tuple[SweepSpec, Problem, list[SweepPoint]]:
    """Read a sweep file, its base problem and every point (all validated)."""
    p = Path(path)
    data = read_yaml(p)
    if not isinstance(data, dict):
        raise InputError(str(p), "a sweep file must be a YAML mapping of keys to values")
    check_file_kind(data, p, "sweep")
    try:
        spec = SweepSpec.model_validate(data)
    except ValidationError as exc:
        raise format_validation_error(exc) from None
    base_path = (p.parent / spec.problem).resolve()
    if not base_path.is_file():
        raise InputError("problem", f"{spec.problem}: no such problem file next to {p.name}")
    base = load_problem(base_path)
    # a sweep's solves run unattended: no Ipopt iteration log unless the file asks for one
    if "solver.print_level" not in spec.overrides:
        base = base.with_overrides(solver={"print_level": 0})
    return spec, base, sweep_points(base, spec)


__all__ = [
    "Range",
    "SweepPoint",
    "SweepSpec",
    "apply_fields",
    "load_sweep",
    "point_values",
    "points_from_overrides",
    "problem_key",
    "resolve_point",
    "sweep_points",
]

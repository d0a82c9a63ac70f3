"""The basic trot cycle of Fig. 13: the pushing stage, then the swing of the other diagonal pair.

A cycle file lists stage problem files (paths relative to the cycle file).  Before anything is
solved, consecutive stages are checked to join up: the platform pose at the end of a pushing
stage is where the next swing holds it, the clinging footholds are the same, and the legs that
rode locked are the ones that swing.  Each stage is then solved and saved under
``<out>/<cycle name>/<stage name>/`` and ``cycle_summary.json`` adds the stages up.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from .errors import InputError
from .robot import format_validation_error
from .spec import Problem, load_problem, read_yaml

JOIN_TOL = 1e-6  # m, rad


class CycleSpec(BaseModel):
    """A cycle file."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    name: str = Field(pattern=r"^[A-Za-z0-9_.-]+$")
    description: str = ""
    stages: tuple[str, ...] = Field(min_length=1)


def load_cycle(path: str | Path) -> tuple[CycleSpec, list[Problem]]:
    """Read a cycle file and its stage problems; check that the stages join up."""
    p = Path(path)
    data = read_yaml(p)
    try:
        spec = CycleSpec.model_validate(data)
    except ValidationError as exc:
        raise format_validation_error(exc) from None
    problems = [load_problem(p.parent / s) for s in spec.stages]
    for k in range(len(problems) - 1):
        check_join(problems[k], problems[k + 1], f"stages.{k + 1}")
    return spec, problems


def check_join(a: Problem, b: Problem, field: str) -> None:
    """Raise :class:`InputError` if stage ``b`` does not start where stage ``a`` ends."""
    if a.stage == "pushing_stage" and b.stage == "leg_on_air":
        ps, lg = a.pushing_stage, b.leg_on_air
        assert ps is not None and lg is not None
        if not np.allclose(ps.target, lg.platform.position, atol=JOIN_TOL):
            raise InputError(
                field,
                f"the swing holds the platform at {lg.platform.position}, "
                f"the push ends at {ps.target}",
            )
        yaw = getattr(ps, "target_yaw_deg", None)
        if yaw is not None and abs(yaw - lg.platform.yaw_deg) > math.degrees(JOIN_TOL):
            raise InputError(
                field,
                f"platform yaw {lg.platform.yaw_deg} deg in the swing, "
                f"{yaw} deg at the end of the push",
            )
        for leg, foot in ps.clinging.items():
            if leg not in lg.clinging or not np.allclose(foot, lg.clinging[leg], atol=JOIN_TOL):
                raise InputError(
                    field, f"leg {leg} clings at {foot} in the push but not in the swing"
                )
        swinging = {s.leg for s in lg.swing}
        riding = {1, 2, 3, 4} - set(ps.clinging)
        if swinging != riding:
            raise InputError(
                field, f"legs {sorted(riding)} ride during the push, legs {sorted(swinging)} swing"
            )
    elif a.stage == b.stage:
        raise InputError(field, f"two {a.stage} stages in a row")


def run_cycle(
    path: str | Path,
    out_dir: str | Path,
    *,
    overrides: dict[str, Any] | None = None,
    force: bool = False,
    log: Callable[[str], None] | None = None,
    render: Callable[..., Any] | None = None,
) -> dict[str, Any]:
    """Solve every stage of a cycle and write the cycle summary; returns it.  ``render`` adds
    each stage's figures (:func:`kamambare_ocp.results.save_result`)."""
    from .results import save_result, solve_problem

    spec, problems = load_cycle(path)
    root = Path(out_dir) / spec.name
    if overrides:
        problems = [pr.with_overrides(**overrides) for pr in problems]
    for pr in problems:
        if (root / pr.name).exists() and not force:
            raise InputError(
                str(root / pr.name), "a result already exists; use --force to replace it"
            )
    stages = []
    energies: dict[str, float] = {}
    ok = True
    for pr in problems:
        res = solve_problem(pr, log=log)
        where = save_result(res, root, force=force, render=render)
        s = res.summary
        stages.append(
            {
                "name": pr.name,
                "stage": pr.stage,
                "success": s["success"],
                "status": s["status"],
                "duration_s": pr.horizon.duration,
                "objective_J": s["objective"],
                "directory": str(where),
            }
        )
        for k, v in s["energies_J"].items():
            energies[k] = energies.get(k, 0.0) + float(v)
        if not res.success:
            ok = False
            break
    disp = None
    push = next((pr for pr in problems if pr.stage == "pushing_stage"), None)
    if push is not None and push.pushing_stage is not None:
        disp = float(
            np.linalg.norm(np.subtract(push.pushing_stage.target, push.pushing_stage.start))
        )
    total_t = sum(st["duration_s"] for st in stages)
    summary = {
        "name": spec.name,
        "success": ok,
        "stages": stages,
        "total_duration_s": total_t,
        "platform_displacement_m": disp,
        "average_speed_over_cycle_m_s": disp / total_t if disp and total_t else None,
        "energies_J": energies,
    }
    root.mkdir(parents=True, exist_ok=True)
    (root / "cycle_summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


__all__ = ["CycleSpec", "check_join", "load_cycle", "run_cycle"]

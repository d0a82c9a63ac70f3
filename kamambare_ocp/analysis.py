"""Workspace and singularity reports behind the ``workspace`` and ``singularities`` commands,
and the singularity measures attached to every solved result."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .errors import InputError
from .measures import singularity_measures, singularity_summary
from .robot import Robot, load_robot, robot_from_dict


def _load_source(path: str | Path) -> tuple[Robot, dict[str, Any] | None, str]:
    """A robot (and the problem dict, if it is a problem file) from a YAML file."""
    from .spec import read_yaml

    p = Path(path)
    data = read_yaml(p)
    if not isinstance(data, dict):
        raise InputError(str(p), "expected a YAML mapping")
    if "stage" in data:
        from .spec import problem_from_dict

        problem = problem_from_dict(data)
        return problem.resolved_robot(), problem.model_dump(mode="json"), problem.name
    if "dh_table" in data:
        return robot_from_dict(data), None, str(data.get("name", p.stem))
    return load_robot(overrides=data), None, p.stem


def workspace_report(path: str | Path, out_root: Path, resolution: float = 0.005) -> list[Path]:
    """Leg workspaces (all four legs) and, for a problem with clinging legs, the platform's.

    Writes data and figures under ``out_root/workspace_<name>/``.
    """
    from .plots_workspace import (
        plot_leg_workspace_3d,
        plot_leg_workspace_section,
        plot_platform_slices,
        plot_platform_workspace,
    )
    from .workspace import compute_leg_workspace, compute_platform_workspace

    if resolution <= 0:
        raise InputError("--resolution", "must be positive")
    robot, problem, name = _load_source(path)
    out = out_root / f"workspace_{name}"
    paths: list[Path] = []
    ws = compute_leg_workspace(robot, 1, resolution)
    paths += ws.save(out)
    paths.append(plot_leg_workspace_section(ws, out / "leg_workspace_section.png"))
    paths.append(plot_leg_workspace_3d(ws, out / "leg_workspace_3d.png"))
    footholds = None
    if problem is not None:
        stage = problem.get(problem["stage"]) or {}
        cl = stage.get("clinging") or {}
        if len(cl) >= 2:
            footholds = {int(k): np.array([v[0], v[1], 0.0]) for k, v in cl.items()}
    if footholds:
        pw = compute_platform_workspace(robot, footholds, max(resolution, 0.01))
        paths += pw.save(out)
        paths.append(plot_platform_workspace(pw, out / "platform_workspace.png"))
        paths.append(plot_platform_slices(pw, out / "platform_workspace_slices.png"))
    return paths


def singularity_report(source: str | Path, out: Path | None) -> list[Path]:
    """Measures and figures for a results directory or a configuration file.

    A configuration file is YAML with ``leg`` (1..4), ``q`` (4 angles, rad, or a list of such)
    and optionally ``robot`` overrides.
    """
    from .plots_singularity import stage_singularity_figure
    from .plots_workspace import plot_singularity_measures
    from .results import StageResult
    from .singularity import leg_singularity_measures

    src = Path(source)
    if src.is_dir():
        res = StageResult.load(src)
        meas = singularity_measures(res.summary, res.columns)
        d = out or src
        d.mkdir(parents=True, exist_ok=True)
        fig = d / "singularities.png"
        figure = stage_singularity_figure(res.summary, res.columns, meas)
        figure.savefig(fig, dpi=110)
    else:
        try:
            data = yaml.safe_load(src.read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise InputError(
                str(src), f"cannot read configuration ({exc.__class__.__name__})"
            ) from None
        if not isinstance(data, dict) or "q" not in data or "leg" not in data:
            raise InputError(str(src), "a configuration needs 'leg' and 'q' (4 angles in rad)")
        unknown = set(data) - {"leg", "q", "robot"}
        if unknown:
            raise InputError(f"{src}.{sorted(unknown)[0]}", "unknown key")
        q = np.atleast_2d(np.asarray(data["q"], dtype=float))
        if q.shape[1] != 4:
            raise InputError(f"{src}.q", "needs 4 joint angles (rad) per configuration")
        leg = int(data["leg"])
        if leg not in (1, 2, 3, 4):
            raise InputError(f"{src}.leg", f"leg {leg} does not exist (legs are 1..4)")
        robot = load_robot(overrides=data.get("robot") or None)
        meas = leg_singularity_measures(robot, leg, q)
        d = out or Path("results") / f"singularities_{src.stem}"
        d.mkdir(parents=True, exist_ok=True)
        fig = d / "singularities.png"
        plot_singularity_measures(meas, fig, None, None, f"Leg {leg}: singularity measures")
    data_path = d / "singularities.csv"
    keys = [k for k, v in meas.items() if np.asarray(v).ndim == 1]
    np.savetxt(
        data_path,
        np.column_stack([np.asarray(meas[k], float) for k in keys]),
        delimiter=",",
        header=",".join(keys),
        comments="",
    )
    return [fig, data_path]


__all__ = ["singularity_measures", "singularity_report", "singularity_summary", "workspace_report"]

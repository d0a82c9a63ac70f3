"""Workspace and singularity reports behind the ``workspace`` and ``singularities`` commands,
and the singularity measures attached to every solved result."""

from __future__ import annotations

import io
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from . import atomic, interrupts
from .errors import InputError
from .limits import MAX_WORKSPACE_RESOLUTION, MIN_WORKSPACE_RESOLUTION
from .measures import singularity_measures, singularity_summary
from .robot import Robot, format_validation_error, load_robot, robot_from_dict
from .strict import Integer, Number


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


def workspace_report(
    path: str | Path, out_root: Path, resolution: float = 0.005, *, force: bool = False
) -> list[Path]:
    """Leg workspaces (all four legs) and, for a problem with clinging legs, the platform's.

    Writes data and figures under ``out_root/workspace_<name>/``, all at once (a temporary
    directory swapped into place, :mod:`kamambare_ocp.atomic`); an existing one is replaced only
    with ``force``.  ``resolution`` (m) is bounded by :mod:`kamambare_ocp.limits`.
    """
    if not (MIN_WORKSPACE_RESOLUTION <= resolution <= MAX_WORKSPACE_RESOLUTION):
        raise InputError(
            "--resolution",
            f"{resolution:g} m is outside {MIN_WORKSPACE_RESOLUTION:g} .. "
            f"{MAX_WORKSPACE_RESOLUTION:g} m",
        )
    robot, problem, name = _load_source(path)
    out_root = atomic.prepare_out(Path(out_root))
    dirname = f"workspace_{name}"
    final = atomic.inside(out_root, dirname)
    with atomic.name_lock(out_root, dirname):
        if final.exists() and not force:
            raise InputError(str(final), "a workspace already exists; use --force to replace it")
        atomic.clean_stale(out_root, dirname, lambda _m: None)
        tmp = atomic.make_temp_dir(out_root, dirname)
        try:
            paths = _workspace_files(robot, problem, tmp, resolution)
            interrupts.check("the workspace")
            with interrupts.deferred():
                atomic.replace_dir(tmp, final)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
    return [final / p.relative_to(tmp) for p in paths]


def _workspace_files(
    robot: Robot, problem: dict[str, Any] | None, out: Path, resolution: float
) -> list[Path]:
    from .plots_workspace import (
        plot_leg_workspace_3d,
        plot_leg_workspace_section,
        plot_platform_slices,
        plot_platform_workspace,
    )
    from .workspace import compute_leg_workspace, compute_platform_workspace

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


class SingularityConfig(BaseModel):
    """A configuration file of ``singularities``: a leg and one or more joint configurations."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    leg: Integer = Field(ge=1, le=4)
    q: tuple[Number, Number, Number, Number] | tuple[tuple[Number, Number, Number, Number], ...]
    robot: dict[str, Any] = Field(default_factory=dict)


def _load_config(src: Path) -> tuple[Robot, int, np.ndarray]:
    from .spec import read_yaml

    data = read_yaml(src)
    if not isinstance(data, dict) or "q" not in data or "leg" not in data:
        raise InputError(str(src), "a configuration needs 'leg' and 'q' (4 angles in rad)")
    if isinstance(data.get("leg"), int) and not isinstance(data["leg"], bool):
        if data["leg"] not in (1, 2, 3, 4):
            raise InputError(f"{src}.leg", f"leg {data['leg']} does not exist (legs are 1..4)")
    q = data.get("q")
    if isinstance(q, list) and q and not any(isinstance(r, list) for r in q) and len(q) != 4:
        raise InputError(f"{src}.q", "needs 4 joint angles (rad) per configuration")
    if isinstance(q, list) and any(isinstance(r, list) and len(r) != 4 for r in q):
        raise InputError(f"{src}.q", "needs 4 joint angles (rad) per configuration")
    try:
        cfg = SingularityConfig.model_validate(data)
    except ValidationError as exc:
        err = format_validation_error(exc)
        raise InputError(f"{src}.{err.field}", err.reason) from None
    robot = load_robot(overrides=cfg.robot or None)
    return robot, cfg.leg, np.atleast_2d(np.asarray(cfg.q, dtype=float))


def _replace_figure(plot: Any, fig: Path, *args: Any) -> None:
    """Draw into a temporary file next to ``fig`` and rename it into place (atomic)."""
    tmp = fig.with_name(f".tmp-{os.getpid()}-{fig.name}")
    try:
        plot(*args[:1], tmp, *args[1:])
        os.chmod(tmp, atomic.file_mode())
        os.replace(tmp, fig)
    finally:
        tmp.unlink(missing_ok=True)


def singularity_report(source: str | Path, out: Path | None) -> list[Path]:
    """Measures and figures for a results directory or a configuration file.

    A configuration file is YAML with ``leg`` (1..4), ``q`` (4 angles, rad, or a list of such)
    and optionally ``robot`` overrides.  Each file is replaced atomically, so that a result's
    own ``singularities.*`` are never left half-written.
    """
    from .plots_save import save_png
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
        _replace_figure(lambda path: save_png(figure, path, dpi=110), fig)
    else:
        robot, leg, q = _load_config(src)
        meas = leg_singularity_measures(robot, leg, q)
        d = out or Path("results") / f"singularities_{src.stem}"
        d.mkdir(parents=True, exist_ok=True)
        fig = d / "singularities.png"
        title = f"Leg {leg}: singularity measures"
        _replace_figure(plot_singularity_measures, fig, meas, None, None, title)
    data_path = d / "singularities.csv"
    keys = [k for k, v in meas.items() if np.asarray(v).ndim == 1]
    buf = io.StringIO()
    np.savetxt(
        buf,
        np.column_stack([np.asarray(meas[k], float) for k in keys]),
        delimiter=",",
        header=",".join(keys),
        comments="",
    )
    atomic.write_text(data_path, buf.getvalue())
    return [fig, data_path]


__all__ = ["singularity_measures", "singularity_report", "singularity_summary", "workspace_report"]

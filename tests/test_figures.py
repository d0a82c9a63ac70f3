"""The figures a reader has to understand: normalised singularity measures with the structural
ones left out, the platform's yaw and tilt instead of Euler angles, the stage named on each."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kamambare_ocp.analysis import singularity_measures
from kamambare_ocp.plots import (
    gripper_path_figure,
    joint_space_figure,
    name_stage,
    platform_figure,
    platform_tilt,
    render_parts,
)
from kamambare_ocp.plots_save import save_png
from kamambare_ocp.plots_singularity import stage_singularity_figure, structural_measures
from kamambare_ocp.results import StageResult
from kamambare_ocp.scene import load_scene

RESULTS = Path(__file__).resolve().parents[1] / "results"


def test_structural_measures_are_found_and_left_out() -> None:
    res = StageResult.load(RESULTS / "pushing_stage")
    meas = singularity_measures(res.summary, res.columns)
    st = structural_measures(meas)
    # identically zero by the mobility analysis, or constant
    for k in ("det_Jx2_surface", "det_Jx_paper_surface", "det_Jx_paper_rotated"):
        assert st[k] == 0.0
    assert st["det_Jx2_rotated"] == -1.0 and abs(st["combined_rotated"] - 1.0) < 1e-12
    assert "det_Jq_leg1" not in st and "Jq_cond" not in st  # these move
    summary = dict(res.summary, problem=dict(res.summary["problem"], singularity_margin=0.05))
    fig = stage_singularity_figure(summary, res.columns, meas)
    assert "pushing_stage (pushing stage)" in fig.get_suptitle()
    plotted = [ln.get_label() for ax in fig.axes for ln in ax.get_lines()]
    assert "singularity_margin 0.05" in plotted
    titles = " ".join(ax.get_title() for ax in fig.axes)
    assert "det_Jx2" not in titles and "1 / cond" in titles
    for ax in fig.axes:
        if ax.get_visible() and ax.get_lines():
            assert ax.get_ylabel() == "dimensionless" and ax.get_xlabel() == "time (s)"
            for ln in ax.get_lines():
                y = np.asarray(ln.get_ydata(), float)
                assert np.all(np.isfinite(y)) and y.min() >= 0.0  # normalised, 0 = singular
    text = " ".join(t.get_text() for ax in fig.axes for t in ax.texts)
    assert "det_Jx2_surface = 0" in text  # listed as structural


def test_leg_on_air_singularity_figure_is_normalised() -> None:
    res = StageResult.load(RESULTS / "leg_on_air")
    meas = singularity_measures(res.summary, res.columns)
    fig = stage_singularity_figure(res.summary, res.columns, meas)
    det_ax = fig.axes[0]
    w = {ln.get_label(): np.asarray(ln.get_ydata()) for ln in det_ax.get_lines()}
    assert set(w) == {"leg2", "leg4"}
    for leg, v in w.items():
        assert 0.0 < v.min() and v.max() <= 1.0
        # the normalised determinant is the OCP's margin measure (before its smoothing)
        m = meas[f"{leg}_margin"]
        assert np.abs(np.sqrt(v**2 + 1e-8) - 1e-4 - m).max() < 1e-9
    assert "no measure vanishes" in fig.get_suptitle()


def test_platform_figure_shows_yaw_and_tilt() -> None:
    res = StageResult.load(RESULTS / "pushing_stage")
    tilt = platform_tilt(res.columns)
    T = load_scene(RESULTS / "pushing_stage").phases[0].T_O_P  # forward kinematics
    z_P = T[:, :3, 2]
    ref = np.arctan2(np.hypot(z_P[:, 0], z_P[:, 1]), z_P[:, 2])
    assert np.abs(tilt - ref).max() < 1e-9 and tilt.max() < 1e-9
    fig = name_stage(platform_figure(res.columns), res.summary)
    labels = [ln.get_label() for ax in fig.axes for ln in ax.get_lines()]
    assert "yaw about the surface normal" in labels
    assert any(lb.startswith("tilt from the surface") for lb in labels)
    assert not any(lb in ("phi", "theta", "psi") for lb in labels)
    yaw = next(ln for ax in fig.axes for ln in ax.get_lines() if ln.get_label().startswith("yaw"))
    assert np.allclose(yaw.get_ydata(), np.degrees(res.columns["platform_yaw"]))
    assert fig.axes[1].get_ylabel() == "angle (deg)"
    assert fig.get_suptitle() == "pushing_stage (pushing stage)"


def test_save_png_writes_what_savefig_writes(tmp_path: Path) -> None:
    """The layout done once (save_png) gives the file savefig gives, byte for byte: a 2D
    figure, the 3D gripper path and the singularity figure (log axes)."""
    res = StageResult.load(RESULTS / "leg_on_air")
    meas = singularity_measures(res.summary, res.columns)
    makers = {
        "joints": lambda: joint_space_figure(res.columns),
        "path": lambda: gripper_path_figure(res.columns),
        "singularities": lambda: stage_singularity_figure(res.summary, res.columns, meas),
    }
    for name, make in makers.items():
        make().savefig(tmp_path / f"{name}_a.png", dpi=110)
        save_png(make(), tmp_path / f"{name}_b.png", dpi=110)
        a, b = (tmp_path / f"{name}_{k}.png" for k in "ab")
        assert a.read_bytes() == b.read_bytes(), name


def test_render_parts_split_the_figures_once_each() -> None:
    names = ["joint_space.png", "energy.png", "singularities", "gripper_wrenches.png", "a", "b"]
    for parts in (1, 2, 3, 7):
        groups = render_parts(names, parts)
        assert len(groups) == parts and sorted(sum(groups, [])) == sorted(names)
        assert groups == render_parts(names, parts)  # the same groups every time
    assert render_parts(names, 3)[0] == ["singularities"]  # the heaviest alone

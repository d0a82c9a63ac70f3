"""Figures of the workspaces and of singularity measures (matplotlib, Agg canvas).

Every function takes result objects of :mod:`kamambare_ocp.workspace` or the measure dictionaries
of :mod:`kamambare_ocp.singularity` and an output path, writes one figure and returns the path.
Figures are drawn on :class:`matplotlib.backends.backend_agg.FigureCanvasAgg` directly, so the
global pyplot backend is never touched.  The solver modules never import this one.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .workspace import LegWorkspace, PlatformWorkspace

_COLORS = ("C0", "C1", "C2", "C3", "C4", "C5", "C6", "C7", "C8", "C9")


def _new_figure(w: float, h: float) -> Figure:
    fig = Figure(figsize=(w, h), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: str | Path, dpi: int = 120) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=dpi)
    return p


def _legend_once(ax, curves, label_of) -> None:  # noqa: ANN001
    """Draw 2-D boundary curves, one colour and one legend entry per label."""
    colors: dict[str, str] = {}
    for c in curves:
        lab = label_of(c)
        first = lab not in colors
        color = colors.setdefault(lab, _COLORS[len(colors) % len(_COLORS)])
        ax.plot(c.points[:, 0], c.points[:, 1], color=color, lw=1.6, label=lab if first else None)
    if colors:
        ax.legend(fontsize=7, loc="best")


def plot_leg_workspace_section(ws: LegWorkspace, path: str | Path) -> Path:
    """Sections of the leg workspace: the leg plane ``(rho, zeta)`` and the folded ``(r, zeta)``.

    Parameters
    ----------
    ws
        Result of :func:`kamambare_ocp.workspace.compute_leg_workspace`.
    path
        Output image path (format from the suffix).
    """
    fig = _new_figure(11, 5.5)
    ax1, ax2 = fig.subplots(1, 2)
    L = ws.robot.L
    _legend_once(ax1, ws.section_curves, lambda c: c.kind)
    ax1.plot([0], [0], "k+", ms=10)
    ax1.annotate("hip E", (0, 0), textcoords="offset points", xytext=(4, 4), fontsize=8)
    ax1.plot([L["L2"]], [0], "kx")
    ax1.annotate(
        "joint 2 (D)", (L["L2"], 0), textcoords="offset points", xytext=(4, -10), fontsize=8
    )
    ax1.axvline(0.0, color="0.6", lw=0.8, ls="--")
    ax1.set_xlabel("rho: signed distance from the hip axis [m]")
    ax1.set_ylabel("zeta = z_AE: height along z_E [m]")
    ax1.set_title(f"leg {ws.leg}: leg-plane section S (theta1 fixed)")
    ax1.set_aspect("equal")
    ax1.grid(alpha=0.3)
    _legend_once(ax2, ws.folded_curves, lambda c: c.kind.replace(" [mirrored]", " (other side)"))
    ax2.axvline(0.0, color="0.6", lw=0.8, ls="--")
    ax2.set_xlabel("r = distance from the hip axis [m]")
    ax2.set_ylabel("zeta [m]")
    ax2.set_title("section of the solid of revolution (both sides of the axis)")
    ax2.set_aspect("equal")
    ax2.grid(alpha=0.3)
    limits = "joint limits" if ws.use_joint_limits else "no joint limits"
    fig.suptitle(f"Workspace of the gripper (Fig. 5, eq. 28 corrected), {limits}")
    return _save(fig, path)


def plot_leg_workspace_3d(ws: LegWorkspace, path: str | Path, n_theta1: int = 41) -> Path:
    """3-D view in {P} of the leg workspace: the section boundary revolved over theta1.

    Parameters
    ----------
    ws
        Result of :func:`kamambare_ocp.workspace.compute_leg_workspace`.
    path
        Output image path.
    n_theta1
        Number of hip angles drawn.
    """
    fig = _new_figure(8, 7)
    ax = fig.add_subplot(projection="3d")
    th = np.linspace(ws.theta1_range[0], ws.theta1_range[1], n_theta1)
    for i, c in enumerate(ws.section_curves):
        # a surface mesh needs far fewer points than the boundary resolution
        idx = np.unique(
            np.r_[np.arange(0, len(c.points), max(1, len(c.points) // 30)), -1 % len(c.points)]
        )
        pc = c.points[idx]
        pts = ws.from_section(pc[:, None, 0], pc[:, None, 1], th[None, :])
        ax.plot_surface(
            pts[..., 0],
            pts[..., 1],
            pts[..., 2],
            color=_COLORS[i % len(_COLORS)],
            alpha=0.35,
            linewidth=0,
            shade=True,
        )
    for t1 in ws.theta1_range:
        for c in ws.section_curves:
            p = ws.from_section(c.points[:, 0], c.points[:, 1], t1)
            ax.plot(p[:, 0], p[:, 1], p[:, 2], color="k", lw=0.8)
    L1 = ws.robot.L["L1"]
    corners = [np.deg2rad(a) for a in sorted(ws.robot.platform.corner_angle_deg.values())]
    sq = np.array([[L1 * np.cos(a), L1 * np.sin(a), 0.0] for a in [*corners, corners[0]]])
    ax.plot(sq[:, 0], sq[:, 1], sq[:, 2], "k-", lw=2, label="platform (hips)")
    ax.scatter(*ws.hip, color="r", s=30, label=f"hip of leg {ws.leg}")
    ax.set_xlabel("x_P [m]")
    ax.set_ylabel("y_P [m]")
    ax.set_zlabel("z_P [m]")
    ax.set_title(f"Leg {ws.leg} workspace in {{P}} (theta1 in [{th[0]:.2f}, {th[-1]:.2f}] rad)")
    ax.legend(fontsize=8)
    ax.set_box_aspect((1, 1, 1))
    return _save(fig, path)


def plot_platform_workspace(ws: PlatformWorkspace, path: str | Path) -> Path:
    """The platform workspace: per-leg sections, the eq.-35 intersection and the closed chain.

    Left: each clinging leg's section ``(h, z_rel)`` (corrected eqs. 16-17).  Right: 3-D view of
    the slices of the intersection (lines) and of the rigid two-leg set (points), with the
    footholds.
    """
    fig = _new_figure(13, 6)
    ax1 = fig.add_subplot(1, 2, 1)
    for leg, sec in ws.leg_sections.items():
        for i, c in enumerate(sec.curves):
            ax1.plot(
                c.points[:, 0],
                c.points[:, 1],
                color=_COLORS[i % len(_COLORS)],
                label=f"leg {leg}: {c.kind}",
            )
        break  # the sections of all legs are identical (same robot, same surface plane)
    ax1.set_xlabel("h: horizontal distance of P from the foothold normal [m]")
    ax1.set_ylabel("z_rel: height of P above the foothold [m]")
    ax1.set_title("one clinging leg, platform parallel, free yaw")
    ax1.legend(fontsize=7)
    ax1.set_aspect("equal")
    ax1.grid(alpha=0.3)
    ax2 = fig.add_subplot(1, 2, 2, projection="3d")
    for sl in ws.slices:
        for c in sl.curves:
            ax2.plot(
                c.points[:, 0], c.points[:, 1], np.full(len(c.points), sl.z), color="C0", lw=0.7
            )
    P = ws.closed_chain_points()
    if len(P):
        ax2.scatter(P[:, 0], P[:, 1], P[:, 2], s=1, color="C3", label="rigid two-leg chain")
    for leg, A in ws.footholds.items():
        ax2.scatter(*A, color="k", s=25)
        ax2.text(A[0], A[1], A[2], f" A{leg}", fontsize=8)
    ax2.set_xlabel("x_O [m]")
    ax2.set_ylabel("y_O [m]")
    ax2.set_zlabel("z_O [m]")
    ax2.set_title("eq. 35: intersection over the clinging legs (slices)")
    if len(P):
        ax2.legend(fontsize=8)
    return _save(fig, path)


def plot_platform_slices(ws: PlatformWorkspace, path: str | Path, n_slices: int = 6) -> Path:
    """Top views of ``n_slices`` evenly spread slices of the intersection, with the closed-chain
    coupler curves at those heights."""
    if not ws.slices:
        fig = _new_figure(5, 4)
        fig.text(0.5, 0.5, "empty platform workspace", ha="center")
        return _save(fig, path)
    idx = np.unique(np.linspace(0, len(ws.slices) - 1, n_slices).round().astype(int))
    cols = min(3, len(idx))
    rows = int(np.ceil(len(idx) / cols))
    fig = _new_figure(4.5 * cols, 4.2 * rows)
    axes = np.atleast_1d(fig.subplots(rows, cols)).ravel()
    for ax, i in zip(axes, idx, strict=False):
        sl = ws.slices[i]
        for c in sl.curves:
            leg = c.kind.split(":")[0]
            ax.plot(c.points[:, 0], c.points[:, 1], color=_COLORS[int(leg.split()[1]) % 10], lw=1.2)
        for cc in ws.closed_chain:
            if abs(cc.z - sl.z) < 1e-12:
                ax.plot(cc.points[:, 0], cc.points[:, 1], "k.", ms=1.5)
        ax.set_title(f"P_z = {sl.z:.3f} m", fontsize=9)
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
    for ax in axes[len(idx) :]:
        ax.set_visible(False)
    fig.suptitle("Slices of W_P (coloured by the leg whose bound is active; black: rigid chain)")
    return _save(fig, path)


def plot_singularity_measures(
    measures: Mapping[str, np.ndarray],
    path: str | Path,
    keys: Sequence[str] | None = None,
    t: np.ndarray | None = None,
    title: str = "Singularity measures",
) -> Path:
    """One panel per measure along a trajectory.

    Parameters
    ----------
    measures
        Output of :func:`kamambare_ocp.singularity.leg_singularity_measures` or
        :func:`kamambare_ocp.singularity.closed_chain_singularity_measures`.
    path
        Output image path.
    keys
        Which measures to draw (default: every finite one).
    t
        (N,) abscissa, s; the sample index when omitted.
    title
        Figure title.
    """
    if keys is None:
        keys = [k for k, v in measures.items() if np.all(np.isfinite(np.asarray(v, dtype=float)))]
    keys = list(keys)
    n = max(1, len(keys))
    cols = 3 if n > 4 else min(n, 2)
    rows = int(np.ceil(n / cols))
    fig = _new_figure(4.2 * cols, 2.6 * rows)
    axes = np.atleast_1d(fig.subplots(rows, cols, sharex=True)).ravel()
    for ax, k in zip(axes, keys, strict=False):
        v = np.asarray(measures[k], dtype=float)
        x = np.arange(len(v)) if t is None else np.asarray(t)
        ax.plot(x, v, lw=1.3)
        ax.axhline(0.0, color="0.5", lw=0.7)
        ax.set_title(k, fontsize=9)
        ax.grid(alpha=0.3)
    for ax in axes[len(keys) :]:
        ax.set_visible(False)
    for ax in axes[-cols:]:
        ax.set_xlabel("t [s]" if t is not None else "sample")
    fig.suptitle(title)
    return _save(fig, path)


#: The default panels of :func:`plot_leg_singularity_measures`.
LEG_KEYS = ("det_J_pos", "rho", "cos_theta3", "zeta", "reach_margin", "margin", "J_pos_cond")

#: The default panels of :func:`plot_closed_chain_singularity_measures`.
CHAIN_KEYS = (
    "det_Jq",
    "Jq_cond",
    "det_Jx2_surface",
    "det_Jx2_rotated",
    "det_Jx_corrected_rotated",
    "det_Jx_paper_rotated",
    "combined_rotated",
    "closure_position",
)


def plot_leg_singularity_measures(
    measures: Mapping[str, np.ndarray], path: str | Path, t: np.ndarray | None = None
) -> Path:
    """Leg-in-the-air measures along a trajectory (:data:`LEG_KEYS` plus the per-leg ones)."""
    keys = [k for k in LEG_KEYS if k in measures]
    return plot_singularity_measures(
        measures, path, keys, t, "Leg in the air: singularity measures"
    )


def plot_closed_chain_singularity_measures(
    measures: Mapping[str, np.ndarray], path: str | Path, t: np.ndarray | None = None
) -> Path:
    """Pushing-stage measures along a trajectory (:data:`CHAIN_KEYS` and each leg's det J_q)."""
    keys = [k for k in measures if k.startswith("det_Jq_leg") and not k.endswith("closed_form")]
    keys += [k for k in CHAIN_KEYS if k in measures]
    return plot_singularity_measures(measures, path, keys, t, "Pushing stage: singularity measures")


__all__ = [
    "CHAIN_KEYS",
    "LEG_KEYS",
    "plot_closed_chain_singularity_measures",
    "plot_leg_singularity_measures",
    "plot_leg_workspace_3d",
    "plot_leg_workspace_section",
    "plot_platform_slices",
    "plot_platform_workspace",
    "plot_singularity_measures",
]

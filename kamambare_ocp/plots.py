"""Figures of a saved result, in the style of the paper's Figs. 14-19, plus motor limits.

Only this module (and plots_workspace) imports matplotlib; it draws on Agg canvases and never
changes the global backend.  Functions take a :class:`~kamambare_ocp.results.StageResult`.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .plots_save import save_png

JOINT_RE = re.compile(r"^(leg\d)_(theta\d)$")


def new_figure(
    rows: int = 1, cols: int = 1, size: tuple[float, float] = (9, 6)
) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=size, constrained_layout=True)
    FigureCanvasAgg(fig)
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    return fig, axes


def _joints(columns: dict[str, np.ndarray]) -> dict[str, list[str]]:
    legs: dict[str, list[str]] = {}
    for k in columns:
        m = JOINT_RE.match(k)
        if m:
            legs.setdefault(m.group(1), []).append(k)
    return legs


def _per_leg(
    columns: dict[str, np.ndarray], suffix: str, ylabel: str, title: str, limit: float | None = None
) -> Figure:
    legs = _joints(columns)
    t = columns["time"]
    fig, axes = new_figure(len(legs), 1, (9, 3.2 * len(legs)))
    for ax, (leg, joints) in zip(axes, legs.items(), strict=False):
        for j in joints:
            key = f"{j}{suffix}"
            if key in columns:
                ax.plot(t, columns[key], label=j.split("_")[1].replace("theta", "θ"))
        if limit is not None:
            for s in (-1, 1):
                ax.axhline(s * limit, color="k", ls="--", lw=0.8)
        ax.set_ylabel(ylabel)
        ax.set_title(f"{title}, {leg}")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[len(legs) - 1].set_xlabel("time (s)")
    return fig


def joint_space_figure(columns: dict[str, np.ndarray]) -> Figure:
    """Joint angles against time (Figs. 14, 17)."""
    return _per_leg(columns, "", "angle (rad)", "Joint space")


def joint_torque_figure(columns: dict[str, np.ndarray]) -> Figure:
    """Joint torques on the links against time (Figs. 15, 18)."""
    return _per_leg(columns, "_torque", "torque (N m)", "Joint torques")


def current_figure(columns: dict[str, np.ndarray], limit: float) -> Figure:
    """Motor currents against +-I_max."""
    return _per_leg(columns, "_current", "current (A)", "Motor currents", limit)


def voltage_figure(columns: dict[str, np.ndarray], limit: float) -> Figure:
    """Motor voltages against +-V_max."""
    return _per_leg(columns, "_voltage", "voltage (V)", "Motor voltages", limit)


def gripper_path_figure(columns: dict[str, np.ndarray]) -> Figure:
    """Gripper tips in Cartesian space (Fig. 19)."""
    fig = Figure(figsize=(8, 6), constrained_layout=True)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    for k in columns:
        m = re.match(r"^(leg\d)_tip_x$", k)
        if m:
            leg = m.group(1)
            x, y, z = (columns[f"{leg}_tip_{a}"] for a in "xyz")
            ax.plot(x, y, z, label=f"{leg} gripper")
            ax.scatter([x[0], x[-1]], [y[0], y[-1]], [z[0], z[-1]], s=20)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z, off the surface (m)")
    ax.set_title("Gripper path in the surface frame {O}")
    ax.legend()
    return fig


def platform_tilt(columns: dict[str, np.ndarray]) -> np.ndarray | None:
    """Angle between the platform's normal z_P and the surface normal z_O (rad), or None.

    From the saved Z-Y-Z angles in the rotated frame of Fig. 8(b) (``platform_phi/theta/psi``,
    ``^O R_P = R_ref Rz(phi) Ry(theta) Rz(psi)``): ``tilt = angle(z_P, z_O)``.
    """
    from .singularity import ROTATED_EULER_FRAME

    if not all(f"platform_{a}" in columns for a in ("phi", "theta", "psi")):
        return None
    phi, th, psi = (np.asarray(columns[f"platform_{a}"], float) for a in ("phi", "theta", "psi"))
    # z_P in {O}: R_ref Rz(phi) Ry(theta) e_z (psi turns about z_P itself)
    z_P = ROTATED_EULER_FRAME @ np.stack(
        [np.cos(phi) * np.sin(th), np.sin(phi) * np.sin(th), np.cos(th)]
    )
    return np.arctan2(np.hypot(z_P[0], z_P[1]), z_P[2])


def platform_figure(columns: dict[str, np.ndarray]) -> Figure:
    """Platform centre and orientation against time (Fig. 16).

    The orientation is the yaw about the surface normal and the tilt of the platform from the
    surface (which the mobility of two clinging legs keeps at 0), in degrees; not Euler angles,
    which are at their singularity for a platform parallel to the surface.
    """
    t = columns["time"]
    fig, axes = new_figure(2, 1, (9, 6))
    names = {"x": "x (across)", "y": "y (climbing direction)", "z": "z (off the surface)"}
    for a in "xyz":
        k = f"platform_{a}"
        if k in columns:
            axes[0].plot(t, columns[k], label=names[a])
    axes[0].set_ylabel("position (m)")
    axes[0].set_title("Platform centre P in the surface frame {O}")
    axes[0].legend(fontsize=8)
    if "platform_yaw" in columns:
        axes[1].plot(t, np.degrees(columns["platform_yaw"]), label="yaw about the surface normal")
    tilt = platform_tilt(columns)
    if tilt is not None:
        axes[1].plot(
            t,
            np.degrees(tilt),
            label=f"tilt from the surface (max {np.degrees(tilt).max():.2g} deg)",
        )
    axes[1].set_ylabel("angle (deg)")
    axes[1].set_xlabel("time (s)")
    axes[1].set_title("Platform orientation")
    axes[1].legend(fontsize=8)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return fig


def name_stage(fig: Figure, summary: dict) -> Figure:
    """Put the result's name and stage above a figure (every saved figure names its stage)."""
    from .plots_singularity import stage_label

    label = stage_label(summary)
    old = fig.get_suptitle()
    if label not in old:
        fig.suptitle(f"{label}: {old}" if old else label, fontsize=11)
    return fig


def column_is_angle(name: str) -> bool:
    """Whether a platform column is an orientation angle."""
    return name.endswith(("_yaw", "_roll", "_pitch", "_phi", "_theta", "_psi"))


def wrench_figure(columns: dict[str, np.ndarray]) -> Figure:
    """Reaction wrench at each clinging gripper."""
    t = columns["time"]
    legs = sorted({k.split("_wrench_")[0] for k in columns if "_wrench_" in k})
    fig, axes = new_figure(len(legs), 2, (11, 3.2 * len(legs)))
    axes = axes.reshape(len(legs), 2)
    for r, leg in enumerate(legs):
        for a in ("fx", "fy", "fz"):
            axes[r, 0].plot(t, columns[f"{leg}_wrench_{a}"], label=a)
        for a in ("mx", "my", "mz"):
            axes[r, 1].plot(t, columns[f"{leg}_wrench_{a}"], label=a)
        axes[r, 0].set_ylabel("force (N)")
        axes[r, 1].set_ylabel("moment (N m)")
        axes[r, 0].set_title(f"{leg}: reaction force at the gripper")
        axes[r, 1].set_title(f"{leg}: reaction moment at the gripper")
        for c in (0, 1):
            axes[r, c].legend(fontsize=8)
            axes[r, c].grid(True, alpha=0.3)
    return fig


def energy_figure(summary: dict) -> Figure:
    """Bar chart of the energy terms (J)."""
    e = summary["energies_J"]
    keys = [
        k
        for k in (
            "copper",
            "gear_loss",
            "friction",
            "link",
            "rotor_kinetic",
            "electrical",
            "regenerated",
        )
        if k in e
    ]
    fig, axes = new_figure(1, 1, (8, 4))
    ax = axes[0]
    ax.bar(keys, [e[k] for k in keys])
    ax.set_ylabel("energy (J)")
    ax.set_title(f"Energy over the stage ({summary['name']})")
    ax.tick_params(axis="x", rotation=30)
    return fig


def _figure_makers(result) -> dict:  # noqa: ANN001 - StageResult
    """The figures of a result, by file name: functions that draw each."""
    cols = result.columns
    lim = result.summary["problem"]["limits"]
    makers = {
        "joint_space.png": lambda: joint_space_figure(cols),
        "joint_torques.png": lambda: joint_torque_figure(cols),
        "currents.png": lambda: current_figure(cols, lim["current_max"]),
        "voltages.png": lambda: voltage_figure(cols, lim["voltage_max"]),
        "energy.png": lambda: energy_figure(result.summary),
    }
    if any("_tip_" in k for k in cols):
        makers["gripper_path.png"] = lambda: gripper_path_figure(cols)
    if any(k.startswith("platform_") for k in cols):
        makers["platform.png"] = lambda: platform_figure(cols)
    if any("_wrench_" in k for k in cols):
        makers["gripper_wrenches.png"] = lambda: wrench_figure(cols)
    if any(k.endswith("_grip_use") for k in cols):
        from .plots_grip import grip_figure

        makers["grip.png"] = lambda: grip_figure(cols, result.summary)
    return makers


def plot_result(result, directory: str | Path, names=None) -> list[Path]:  # noqa: ANN001
    """Write every figure of a result (a :class:`~kamambare_ocp.results.StageResult`) into
    ``directory`` as PNG, or those of them named in ``names``; returns the paths."""
    d = Path(directory)
    out = []
    for name, make in _figure_makers(result).items():
        if names is None or name in names:
            out.append(save_png(name_stage(make(), result.summary), d / name))
    return out


#: the drawing time of each figure against the others' (measured on the paper cases), for
#: :func:`render_parts`; a figure not listed counts 1
FIGURE_WEIGHTS = {"singularities": 3.0, "gripper_wrenches.png": 2.0, "energy.png": 0.5}


def render_parts(names: list[str], parts: int) -> list[list[str]]:
    """``names`` in ``parts`` groups of about equal drawing time (:data:`FIGURE_WEIGHTS`;
    the heaviest first, each to the lightest group so far; the same groups every time)."""
    groups: list[list[str]] = [[] for _ in range(parts)]
    load = [0.0] * parts
    for n in sorted(names, key=lambda n: -FIGURE_WEIGHTS.get(n, 1.0)):
        k = load.index(min(load))
        groups[k].append(n)
        load[k] += FIGURE_WEIGHTS.get(n, 1.0)
    return groups


__all__ = [
    "current_figure",
    "energy_figure",
    "gripper_path_figure",
    "joint_space_figure",
    "joint_torque_figure",
    "name_stage",
    "platform_tilt",
    "platform_figure",
    "plot_result",
    "render_parts",
    "render_result",
    "voltage_figure",
    "wrench_figure",
]


def render_result(
    result,  # noqa: ANN001 - StageResult
    directory: str | Path,
    part: int | None = None,
    parts: int = 1,
) -> list[Path]:
    """Every figure of a saved stage result into ``directory``: :func:`plot_result` and the
    singularity measures (:func:`kamambare_ocp.analysis.singularity_report`); with ``part``,
    only group ``part`` of ``parts`` (:func:`render_parts`), so that ``parts`` workers can
    draw them at once (:class:`~kamambare_ocp.workers.ByName` ``parts``)."""
    from .analysis import singularity_report

    names = None
    if part is not None:
        names = render_parts([*_figure_makers(result), "singularities"], parts)[part]
    out = plot_result(result, directory, names)
    if names is None or "singularities" in names:
        out += singularity_report(Path(directory), Path(directory))
    return out

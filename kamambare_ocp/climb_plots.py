"""Whole-climb figures: the platform path and the footholds on the surface, the currents and
voltages against their limits over the whole climb, and the energy of every phase (the
sequential solve next to the joint optimum).  Agg canvases only (no pyplot)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

LEG_COLOURS = {1: "tab:blue", 2: "tab:orange", 3: "tab:green", 4: "tab:red"}


def _figure(size: tuple[float, float], rows: int = 1) -> tuple[Figure, Any]:
    fig = Figure(figsize=size, constrained_layout=True)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(rows, 1, squeeze=False)[:, 0]


def _motor_peaks(cols: dict[str, np.ndarray], what: str) -> np.ndarray:
    rows = [np.abs(v) for k, v in cols.items() if k.endswith(f"_{what}")]
    return np.max(rows, axis=0)


def plot_path(summary: dict, results: list) -> Figure:  # noqa: ANN001 - StageResult
    """Platform centre over the climb and every foothold (numbered by cycle), on {O}'s plane."""
    fig, (ax,) = _figure((6.0, 7.0))
    for r in results:
        c = r.columns
        if "platform_x" in c:
            ax.plot(c["platform_x"], c["platform_y"], "k-", lw=2)
        for leg in (1, 2, 3, 4):
            if f"leg{leg}_tip_x" in c:
                ax.plot(c[f"leg{leg}_tip_x"], c[f"leg{leg}_tip_y"], "-", lw=0.8,
                        color=LEG_COLOURS[leg])  # fmt: skip
    for f in summary["footholds"]:
        ax.plot(f["x"], f["y"], "o", color=LEG_COLOURS[f["leg"]], ms=7)
        ax.annotate(f"{f['leg']}.{f['cycle']}", (f["x"], f["y"]), textcoords="offset points",
                    xytext=(5, 4), fontsize=7)  # fmt: skip
    for leg, col in LEG_COLOURS.items():
        ax.plot([], [], "o-", color=col, label=f"leg {leg} (footholds leg.cycle, swing tip)")
    ax.plot([], [], "k-", lw=2, label="platform centre")
    ax.set_aspect("equal")
    ax.set_xlabel("x in {O}, m")
    ax.set_ylabel("y in {O} (climbing direction), m")
    ax.set_title(f"{summary['name']}: {summary['height_m']:.3g} m in {summary['cycles']} cycles")
    ax.legend(fontsize=7, loc="lower right")
    return fig


def plot_motors(summary: dict, results: list) -> Figure:  # noqa: ANN001
    """Largest |current| and |voltage| over the motors against the limits, whole climb."""
    fig, axes = _figure((9.0, 5.5), rows=2)
    t0 = 0.0
    for r, e in zip(results, summary["stages"], strict=True):
        t = r.columns["time"] - r.columns["time"][0] + t0
        T = t[-1]
        for ax, what, lim in ((axes[0], "current", "current_limit_A"),
                              (axes[1], "voltage", "voltage_limit_V")):  # fmt: skip
            ax.plot(t, _motor_peaks(r.columns, what), "b-", lw=1)
            ax.plot([t0, T], [e[lim]] * 2, "r--", lw=1)
        for ax in axes:
            ax.axvline(T, color="0.8", lw=0.5)
        axes[0].text(0.5 * (t0 + T), 0.05, e["name"], ha="center", fontsize=6, rotation=90)
        t0 = T
    axes[0].set_ylabel("max |i| over motors, A")
    axes[1].set_ylabel("max |V| over motors, V")
    axes[1].set_xlabel("time, s")
    axes[0].set_title(f"{summary['name']} ({summary['mode']}): motors against the limits (red)")
    return fig


def plot_energy(summary: dict) -> Figure:
    """Energy (objective, J) of every phase: sequential solve and the result."""
    fig, (ax,) = _figure((8.0, 4.0))
    names = [e["name"] for e in summary["stages"]]
    x = np.arange(len(names))
    seq = [e["objective_J"] for e in summary["sequential"]["phases"]]
    res = [e["objective_J"] for e in summary["stages"]]
    s_tot, r_tot = summary["sequential"]["objective_J_per_m"], summary["objective_J_per_m"]
    ax.bar(x - 0.2, seq, 0.4, label=f"sequential, fixed durations ({s_tot:.4g} J/m)")
    ax.bar(x + 0.2, res, 0.4, label=f"{summary['mode']} ({r_tot:.4g} J/m)")
    ax.set_xticks(x, names, rotation=30, fontsize=8)
    ax.set_ylabel("copper loss, J")
    ax.legend(fontsize=8)
    ax.set_title(f"{summary['name']}: energy per phase")
    return fig


def render_climb(root: Path, summary: dict, results: list) -> list[Path]:  # noqa: ANN001
    """Write the three whole-climb figures into ``root``; returns their paths."""
    out = []
    for name, fig in (
        ("climb_path.png", plot_path(summary, results)),
        ("climb_motors.png", plot_motors(summary, results)),
        ("climb_energy.png", plot_energy(summary)),
    ):
        p = Path(root) / name
        fig.savefig(p, dpi=100)
        out.append(p)
    return out


__all__ = ["plot_energy", "plot_motors", "plot_path", "render_climb"]

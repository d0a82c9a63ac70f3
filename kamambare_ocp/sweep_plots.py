"""Figures of a sweep table: energy terms against the varied fields, the energy-duration Pareto
front, and the motor-use map (peak current and voltage against the limits).

Functions take a :class:`~kamambare_ocp.sweep_table.SweepTable` (as run, or read back from
``sweep.csv``) and return :class:`matplotlib.figure.Figure` objects on Agg canvases.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from .plots import new_figure
from .sweep_table import SweepTable

DURATION = "horizon.duration"
#: Energy terms drawn, with their names on the figures (others are drawn by their key).
TERM_NAMES = {
    "copper": "copper loss",
    "friction": "friction",
    "gear_loss": "gear loss",
    "link": "mechanical (links)",
    "rotor_kinetic": "rotor kinetic",
    "magnetic_change": "magnetic change",
}


def numeric_fields(table: SweepTable) -> list[str]:
    """Varied fields whose values are numbers at every point."""
    out = []
    for f in table.fields:
        vals = table.values(f)
        if vals and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
            out.append(f)
    return out


def energy_terms(table: SweepTable) -> list[str]:
    """The ``energy_<term>_J`` columns that are not zero everywhere."""
    cols = [c for c in table.columns if c.startswith("energy_") and c.endswith("_J")]
    return [c for c in cols if np.nanmax(np.abs(table.column(c)), initial=0.0) > 0]


def _mark_failed(ax, x: np.ndarray, ok: np.ndarray) -> None:  # noqa: ANN001 - Axes
    for xi in x[~ok]:
        ax.axvline(xi, color="r", ls=":", lw=1.0)
    if (~ok).any():
        ax.plot([], [], color="r", ls=":", label="failed point")


def _by_x(table: SweepTable, f: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x = table.column(f)
    order = np.argsort(x, kind="stable")
    ok = np.array([bool(r.get("success")) for r in table.rows])
    return x, order, ok


def energy_terms_figure(table: SweepTable) -> Figure:
    """Objective and every non-zero energy term (J) against each numeric varied field."""
    fields = numeric_fields(table) or ["index"]
    terms = energy_terms(table)
    fig, axes = new_figure(len(fields), 1, (8, 4.2 * len(fields)))
    for ax, f in zip(axes, fields, strict=False):
        x, order, ok = _by_x(table, f)
        one = len(fields) == 1
        style = "-o" if one else "o"
        sel = order[ok[order]]
        ax.plot(x[sel], table.column("objective_J")[sel], style, color="k", lw=2, label="objective")
        for c in terms:
            name = TERM_NAMES.get(c[len("energy_") : -2], c[len("energy_") : -2])
            ax.plot(x[sel], table.column(c)[sel], style, ms=4, label=name)
        _mark_failed(ax, x, ok)
        ax.set_xlabel(f)
        ax.set_ylabel("energy (J)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    axes[0].set_title("Energy terms over the sweep")
    return fig


def pareto_front(duration: np.ndarray, energy: np.ndarray) -> np.ndarray:
    """Indices of the points no other point beats in both duration and energy, by duration."""
    idx = [i for i in np.argsort(duration, kind="stable") if np.isfinite(energy[i])]
    front, best = [], np.inf
    for i in idx:
        if energy[i] < best:
            front.append(i)
            best = energy[i]
    return np.array(front, dtype=int)


def pareto_figure(table: SweepTable) -> Figure:
    """Energy (objective, J) against the stage duration (s), the Pareto front highlighted."""
    t, order, ok = _by_x(table, DURATION)
    e = table.column("objective_J")
    e = np.where(ok, e, np.nan)
    front = pareto_front(t, e)
    fig, axes = new_figure(1, 1, (8, 5))
    ax = axes[0]
    sel = order[ok[order]]
    ax.plot(t[sel], e[sel], "o-", color="0.6", label="optimum at each duration")
    ax.plot(t[front], e[front], "s-", color="C3", lw=2, label="Pareto front (faster and cheaper)")
    _mark_failed(ax, t, ok)
    ax.set_xlabel("stage duration t_f (s)")
    ax.set_ylabel("energy (objective, J)")
    ax.set_title("Energy against duration")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def motor_use_figure(table: SweepTable) -> Figure:
    """Peak |i| and |V| against the first numeric field with the limits, and the map of the
    peaks as fractions of the limits (inside the unit square: within both limits)."""
    fields = numeric_fields(table) or ["index"]
    f = fields[0]
    x, order, ok = _by_x(table, f)
    sel = order[ok[order]]
    fig, axes = new_figure(1, 3, (15, 4.5))
    for ax, col, lim, unit in (
        (axes[0], "peak_current_A", "current_limit_A", "A"),
        (axes[1], "peak_voltage_V", "voltage_limit_V", "V"),
    ):
        ax.plot(x[sel], table.column(col)[sel], "o-", label="peak over every motor")
        ax.plot(x[sel], table.column(lim)[sel], "k--", lw=1, label="limit")
        _mark_failed(ax, x, ok)
        ax.set_xlabel(f)
        ax.set_ylabel(f"{col.split('_')[1]} ({unit})")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_title("Peak motor current")
    axes[1].set_title("Peak motor voltage")
    ax = axes[2]
    fi = table.column("peak_current_A") / table.column("current_limit_A")
    fv = table.column("peak_voltage_V") / table.column("voltage_limit_V")
    sc = ax.scatter(fi[ok], fv[ok], c=x[ok], cmap="viridis", zorder=3)
    fig.colorbar(sc, ax=ax, label=f)
    ax.plot([0, 1, 1], [1, 1, 0], "k--", lw=1)
    ax.set_xlim(0, max(1.1, float(np.nanmax(fi[ok], initial=1.0)) * 1.05))
    ax.set_ylim(0, max(1.1, float(np.nanmax(fv[ok], initial=1.0)) * 1.05))
    ax.set_xlabel("peak |i| / current limit")
    ax.set_ylabel("peak |V| / voltage limit")
    ax.set_title("Motor use")
    ax.grid(True, alpha=0.3)
    return fig


def sweep_figures(table: SweepTable) -> dict[str, Figure]:
    """The figures of a sweep by file stem: ``energy_terms``, ``motor_use`` (when a point
    converged) and ``pareto_energy_duration`` (when ``horizon.duration`` varies)."""
    figs = {"energy_terms": energy_terms_figure(table)}
    if any(r.get("success") for r in table.rows) and "peak_current_A" in table.columns:
        figs["motor_use"] = motor_use_figure(table)
    if DURATION in numeric_fields(table):
        figs["pareto_energy_duration"] = pareto_figure(table)
    return figs


def plot_sweep(table: SweepTable, directory: str | Path) -> list[Path]:
    """Write the sweep's figures into ``directory`` as ``<stem>.png``; returns their paths."""
    d = Path(directory)
    out = []
    for name, fig in sweep_figures(table).items():
        fig.savefig(d / f"{name}.png", dpi=110)
        out.append(d / f"{name}.png")
    return out


__all__ = [
    "energy_terms",
    "energy_terms_figure",
    "motor_use_figure",
    "numeric_fields",
    "pareto_figure",
    "pareto_front",
    "plot_sweep",
    "sweep_figures",
]

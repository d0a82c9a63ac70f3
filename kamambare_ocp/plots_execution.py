"""Figures of a closed-loop execution (:mod:`kamambare_ocp.execution`).

``execution_tracking.png``: reference and executed angle of every driven joint (and the
tracking error on a second axis); ``execution_voltage.png``: per joint the executed voltage,
its feed-forward (the optimised voltage) and the feedback share ``V - V_ff``, against V_max.
Each file is written atomically (a temporary file in the directory, then a rename).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


def _grid(n: int) -> tuple[Figure, np.ndarray]:
    cols = 2 if n > 1 else 1
    rows = (n + cols - 1) // cols
    fig = Figure(figsize=(5.5 * cols, 2.4 * rows), constrained_layout=True)
    FigureCanvasAgg(fig)
    return fig, np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()


def tracking_figure(execution: Any) -> Figure:
    """Reference vs executed joint angle, per driven joint."""
    s = execution.series
    motors, t, x = s["motors"], s["t"], s["x"]
    q_idx = s["q_slots"]
    fig, axes = _grid(len(motors))
    for r, (ax, name) in enumerate(zip(axes, motors, strict=False)):
        q = x[q_idx[r]]
        ax.plot(t, s["q_ref"][r], "k--", lw=1.0, label="reference")
        ax.plot(t, q, lw=1.0, label="executed")
        ax.set_title(name, fontsize=9)
        ax.set_ylabel("rad")
        ax.grid(True, alpha=0.3)
        err = ax.twinx()
        err.plot(t, 1e3 * (q - s["q_ref"][r]), color="tab:red", lw=0.7, alpha=0.7)
        err.set_ylabel("error, mrad", color="tab:red", fontsize=8)
        if r == 0:
            ax.legend(loc="best", fontsize=7)
    for ax in axes[len(motors) :]:
        ax.set_visible(False)
    for ax in axes[-2:]:
        ax.set_xlabel("time (s)")
    return fig


def voltage_figure(execution: Any) -> Figure:
    """Executed voltage, its feed-forward and the feedback part, per driven joint."""
    s = execution.series
    motors, t = s["motors"], s["t"]
    v_max = execution.report["voltage_limit_V"]
    fig, axes = _grid(len(motors))
    for r, (ax, name) in enumerate(zip(axes, motors, strict=False)):
        ax.plot(t, s["V_ff"][r], "k--", lw=1.0, label="feed-forward (optimum)")
        ax.plot(t, s["V"][r], lw=1.0, label="executed")
        ax.plot(t, s["V"][r] - s["V_ff"][r], lw=0.8, label="feedback")
        for sgn in (-1, 1):
            ax.axhline(sgn * v_max, color="grey", ls=":", lw=0.8)
        share = execution.report["joints"][name]["feedback_share"]
        ax.set_title(f"{name}: feedback {100 * share:.0f} % (rms)", fontsize=9)
        ax.set_ylabel("V")
        ax.grid(True, alpha=0.3)
        if r == 0:
            ax.legend(loc="best", fontsize=7)
    for ax in axes[len(motors) :]:
        ax.set_visible(False)
    return fig


def _save(fig: Figure, path: Path) -> Path:
    from .execution import replace_atomic

    return replace_atomic(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"), ".png")


def plot_execution(execution: Any, directory: str | Path) -> list[Path]:
    """Write both figures into ``directory``; returns their paths."""
    d = Path(directory)
    return [
        _save(tracking_figure(execution), d / "execution_tracking.png"),
        _save(voltage_figure(execution), d / "execution_voltage.png"),
    ]

"""The grip figure: each clinging gripper's share of its holding envelope against time."""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

COMPONENTS = ("pull", "shear", "peel", "twist")


def grip_figure(columns: dict[str, np.ndarray], summary: dict) -> Figure:
    """Per clinging gripper the share of the capacity used by each component of its wrench
    (``leg<l>_grip_<component>``), with the allowed share ``1 / safety_factor`` and the
    capacity (1)."""
    t = columns["time"]
    legs = sorted({k.split("_grip_")[0] for k in columns if k.endswith("_grip_use")})
    grip = summary.get("grip") or {}
    allowed = grip.get("allowed_use")
    fig = Figure(figsize=(9, 2.8 * len(legs)), constrained_layout=True)
    FigureCanvasAgg(fig)
    axes = np.atleast_1d(fig.subplots(len(legs), 1, squeeze=False)).ravel()
    for ax, leg in zip(axes, legs, strict=True):
        for c in COMPONENTS:
            ax.plot(t, columns[f"{leg}_grip_{c}"], label=c)
        if allowed is not None:
            word = "enforced" if grip.get("enforced", True) else "not enforced"
            ax.axhline(allowed, color="r", ls="--", lw=1.0, label=f"allowed {allowed:.2f} ({word})")
        ax.axhline(1.0, color="k", ls=":", lw=1.0, label="capacity")
        ax.set_ylabel("share of the envelope")
        ax.set_title(f"{leg}: gripper envelope used (robot.grip)")
        ax.set_ylim(bottom=0.0)
        ax.legend(fontsize=8, ncol=3)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    return fig


__all__ = ["grip_figure"]

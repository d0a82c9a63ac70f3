"""The singularity figure of a saved stage: normalised measures a reader can judge.

Every curve is dimensionless with 0 = singular:

* the determinants, divided by their upper bound (``|det J_q,l| / (L2 L3 (L2 + L3))`` for a
  clinging leg, ``|det J_pos| / (L3 Lb4 (L2 + L3 + Lb4))`` for a leg in the air), with the
  problem's ``singularity_margin`` drawn when one is configured (the OCP keeps the smoothed
  measure ``sqrt(w^2 + eps^2) - eps`` above it);
* smallest singular values relative to their value at the start of the stage (log scale);
* the inverse condition number ``1 / cond`` (log scale) instead of the condition number;
* for a leg in the air, the two factors of ``det J_pos = -L3 Lb4 cos(theta3) rho``: ``|cos
  theta3|`` and ``rho / (L2 + L3 + Lb4)``.

Measures that vanish or stay constant by the mobility analysis (e.g. ``det J_x2`` in the surface
frame, ``det(J_xp1 J_x2)``, which are 1e-32 rounding noise, or ``det J_x2 = -1`` in the rotated
frame) are not plotted: they are listed, with their value, in the figure's last panel.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

STAGE_TITLES = {"pushing_stage": "pushing stage", "leg_on_air": "leg on the air"}
#: Not singularity measures (angles, distances, residuals) or duplicates (closed forms).
NOT_MEASURES = ("theta_P_", "closure_", "hip_distance", "_closed_form", "zeta", "reach_DA")
#: A measure whose largest magnitude is below this vanishes identically (round-off).
VANISH = 1e-12
#: A measure whose range is below this fraction of its magnitude is constant.
CONSTANT = 1e-9


def stage_label(summary: Mapping[str, Any]) -> str:
    """``"<name> (<stage>)"`` for figure titles."""
    stage = summary.get("stage", "")
    return f"{summary.get('name', '?')} ({STAGE_TITLES.get(stage, stage)})"


def structural_measures(measures: Mapping[str, np.ndarray]) -> dict[str, float]:
    """Measures that vanish or stay constant along the motion: ``{name: value}``."""
    out = {}
    for k, v in measures.items():
        a = np.asarray(v, float)
        if a.ndim != 1 or not a.size or not np.all(np.isfinite(a)):
            continue
        if any(s in k for s in NOT_MEASURES):
            continue
        big = float(np.abs(a).max())
        if big < VANISH:
            out[k] = 0.0
        elif float(np.ptp(a)) < CONSTANT * big:
            out[k] = float(np.mean(a))
    return out


def _relative(v: np.ndarray) -> np.ndarray:
    v = np.abs(np.asarray(v, float))
    return v / v[0] if v[0] > 0 else v / max(float(v.max()), 1e-300)


def _pushing_panels(
    meas: Mapping[str, np.ndarray], robot: Any, skip: set[str]
) -> list[tuple[str, dict[str, np.ndarray], bool]]:
    from .singularity import jq_det_scale

    legs = sorted(
        int(k[len("det_Jq_leg") :]) for k in meas if k[:10] == "det_Jq_leg" and k[10:].isdigit()
    )
    scale = jq_det_scale(robot)
    det = {f"leg {l}": np.abs(meas[f"det_Jq_leg{l}"]) / scale for l in legs}
    sv = {}
    for k, label in (
        ("Jq_sigma_min", "J_q (both legs)"),
        *((f"sigma_min_leg{l}_full", f"leg {l}: platform twist") for l in legs),
        ("sigma_min_locked_actuators", "actuators locked"),
        ("Jx_corrected_sigma_min_rotated", "direct kinematics (corrected eq. 54)"),
    ):
        if k in meas and k not in skip:
            sv[label] = _relative(meas[k])
    cond = {"J_q": 1.0 / np.asarray(meas["Jq_cond"], float)} if "Jq_cond" in meas else {}
    return [
        ("inverse kinematics: |det J_q,l| / (L2 L3 (L2 + L3))", det, False),
        ("smallest singular values / their value at t = 0", sv, True),
        ("inverse condition number 1 / cond", cond, True),
    ]


def _air_panels(
    meas: Mapping[str, np.ndarray], robot: Any, skip: set[str]
) -> list[tuple[str, dict[str, np.ndarray], bool]]:
    from .singularity import leg_det_scale, leg_reach_scale

    legs = sorted({k.split("_")[0] for k in meas if k.endswith("_det_J_pos")})
    det = {lg: np.abs(meas[f"{lg}_det_J_pos"]) / leg_det_scale(robot) for lg in legs}
    sv = {lg: _relative(meas[f"{lg}_J_pos_sigma_min"]) for lg in legs}
    cond = {lg: 1.0 / np.asarray(meas[f"{lg}_J_pos_cond"], float) for lg in legs}
    factors = {}
    for lg in legs:
        factors[f"{lg} |cos θ3|"] = np.abs(meas[f"{lg}_cos_theta3"])
        factors[f"{lg} ρ / (L2+L3+Lb4)"] = np.asarray(meas[f"{lg}_rho"]) / leg_reach_scale(robot)
    return [
        ("|det J_pos| / (L3 Lb4 (L2 + L3 + Lb4))", det, False),
        ("smallest singular value of J_pos / its value at t = 0", sv, True),
        ("inverse condition number 1 / cond(J_pos)", cond, True),
        ("factors of det J_pos = -L3 Lb4 cos θ3 ρ", factors, False),
    ]


def stage_singularity_figure(
    summary: Mapping[str, Any],
    columns: Mapping[str, np.ndarray],
    measures: Mapping[str, np.ndarray],
) -> Figure:
    """The normalised singularity measures of a stage against time (see the module docstring)."""
    from .robot import robot_from_dict

    robot = robot_from_dict(summary["robot"])
    t = np.asarray(columns["time"], float)
    structural = structural_measures(measures)
    skip = set(structural)
    if summary.get("stage") == "pushing_stage":
        panels = _pushing_panels(measures, robot, skip)
    else:
        panels = _air_panels(measures, robot, skip)
    margin = (summary.get("problem") or {}).get("singularity_margin")
    n = len(panels) + (1 if structural else 0)
    fig = Figure(figsize=(11, 2.9 * int(np.ceil(n / 2))), layout="constrained")
    FigureCanvasAgg(fig)
    axes = np.atleast_1d(fig.subplots(int(np.ceil(n / 2)), 2)).ravel()
    for i, (ax, (title, curves, log)) in enumerate(zip(axes, panels, strict=False)):
        for j, (label, v) in enumerate(curves.items()):
            ax.plot(t, v, lw=1.3, ls=("-", "--", "-.", ":")[j % 4], label=label)
        if i == 0:
            if margin is not None:
                ax.axhline(
                    margin, color="r", ls="--", lw=1.0, label=f"singularity_margin {margin:g}"
                )
            else:
                ax.text(
                    0.99,
                    0.95,
                    "no singularity_margin configured",
                    transform=ax.transAxes,
                    ha="right",
                    va="top",
                    fontsize=7,
                    color="0.4",
                )
        if log:
            ax.set_yscale("log")
        else:
            ax.set_ylim(bottom=0.0)
        ax.set_title(title, fontsize=9)
        ax.set_ylabel("dimensionless")
        ax.set_xlabel("time (s)")
        ax.grid(True, alpha=0.3)
        if curves:
            ax.legend(fontsize=7, loc="best")
    if structural:
        ax = axes[len(panels)]
        ax.axis("off")
        lines = [f"{k} = {v:.3g}" for k, v in structural.items()]
        ax.text(
            0.0,
            1.0,
            "Structural (vanish or constant by the mobility analysis; not plotted):\n"
            + "\n".join(lines),
            va="top",
            fontsize=7,
            family="monospace",
            transform=ax.transAxes,
        )
    for extra in axes[n:]:
        extra.set_visible(False)
    none = "" if structural else "; no measure vanishes by construction"
    fig.suptitle(f"Singularity measures along {stage_label(summary)}; 0 = singular{none}")
    return fig


__all__ = ["STAGE_TITLES", "stage_label", "stage_singularity_figure", "structural_measures"]

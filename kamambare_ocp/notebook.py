"""Helpers behind ``results/results.ipynb``: load saved results, tabulate, draw and compare.

The notebook only calls these functions, so its logic is tested (``tests/test_notebook.py``).
Everything works on saved result directories through :meth:`StageResult.load`; nothing here
solves a problem.  Figures are :class:`matplotlib.figure.Figure` objects on Agg canvases (from
:mod:`kamambare_ocp.plots` where a figure exists there); no global pyplot state is used.

Environment variables (read by the notebook through :func:`results_root`, :func:`figures_dir`,
:func:`env_list` and :func:`env_pair`):

``KAMAMBARE_RESULTS_DIR``
    root the result directories are relative to (default: the notebook's folder ``results/``);
``KAMAMBARE_FIGURES_DIR``
    where the PNG figures are written (default: ``results/figures``);
``KAMAMBARE_RESULTS``
    comma-separated result directories, replacing the notebook's ``RESULTS``;
``KAMAMBARE_COMPARE``
    two comma-separated result directories, replacing the notebook's ``COMPARE``;
``KAMAMBARE_ANIMATE``
    the result directory whose animation is shown, replacing the notebook's ``ANIMATE``;
``KAMAMBARE_SWEEPS``
    comma-separated sweep directories (each with a ``sweep.csv``), replacing ``SWEEPS``;
``KAMAMBARE_CLIMB``
    the climb directory (``kamambare-ocp climb``) shown, replacing the notebook's ``CLIMB``.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from .errors import InputError
from .plots import (
    current_figure,
    energy_figure,
    gripper_path_figure,
    joint_space_figure,
    joint_torque_figure,
    name_stage,
    new_figure,
    platform_figure,
    voltage_figure,
    wrench_figure,
)
from .results import StageResult
from .sweep_table import SweepTable

RESULTS_DIR_ENV = "KAMAMBARE_RESULTS_DIR"
FIGURES_DIR_ENV = "KAMAMBARE_FIGURES_DIR"
RESULTS_ENV = "KAMAMBARE_RESULTS"
COMPARE_ENV = "KAMAMBARE_COMPARE"
ANIMATE_ENV = "KAMAMBARE_ANIMATE"
SWEEPS_ENV = "KAMAMBARE_SWEEPS"
CLIMB_ENV = "KAMAMBARE_CLIMB"

#: The paper's cases, in the order of the paper's figures.
DEFAULT_RESULTS = ("leg_on_air", "pushing_stage")

#: The shipped sweeps (``kamambare-ocp sweep problems/sweep_*.yaml``).
DEFAULT_SWEEPS = ("sweep_gear_ratio", "sweep_duration")

#: Energy terms of the tables, in order, with their printed names.
ENERGY_TERMS = (
    ("copper", "copper loss"),
    ("friction", "friction"),
    ("gear_loss", "gear loss"),
    ("link", "mechanical (links)"),
    ("rotor_kinetic", "rotor kinetic"),
    ("magnetic_change", "magnetic change"),
    ("electrical", "electrical (net)"),
    ("electrical_positive", "electrical drawn"),
    ("regenerated", "regenerated"),
    ("copper_friction", "copper + friction"),
)

Log = Callable[[str], None]

_JOINT = re.compile(r"^(leg\d)_(theta\d)$")


# ---------------------------------------------------------------------- locations
def notebook_dir(start: str | Path | None = None) -> Path:
    """The folder of ``results.ipynb``: ``start`` (default: the working directory) or its
    ``results/`` subfolder when the notebook is run from the repository root."""
    here = Path(start) if start is not None else Path.cwd()
    if not (here / "results.ipynb").exists() and (here / "results" / "results.ipynb").exists():
        return here / "results"
    return here


def results_root(default: str | Path | None = None) -> Path:
    """Root of the result directories: ``$KAMAMBARE_RESULTS_DIR`` or ``default``
    (the notebook's folder when ``None``)."""
    env = os.environ.get(RESULTS_DIR_ENV)
    if env:
        return Path(env).expanduser()
    return Path(default) if default is not None else notebook_dir()


def figures_dir(default: str | Path | None = None) -> Path:
    """Output folder of the figures: ``$KAMAMBARE_FIGURES_DIR`` or ``default``
    (``figures/`` in the notebook's folder when ``None``)."""
    env = os.environ.get(FIGURES_DIR_ENV)
    if env:
        return Path(env).expanduser()
    return Path(default) if default is not None else notebook_dir() / "figures"


def env_list(default: Sequence[str], name: str = RESULTS_ENV) -> list[str]:
    """Comma-separated names from the environment variable ``name``, else ``default``."""
    env = os.environ.get(name)
    if env and env.strip():
        return [s.strip() for s in env.split(",") if s.strip()]
    return list(default)


def env_pair(default: Sequence[str] | None, name: str = COMPARE_ENV) -> tuple[str, str] | None:
    """Two comma-separated names from ``name``, else ``default`` (``None``: no comparison)."""
    env = os.environ.get(name)
    if env and env.strip():
        items = [s.strip() for s in env.split(",") if s.strip()]
        if len(items) != 2:
            raise InputError(name, f"needs two comma-separated result directories, got {env!r}")
        return items[0], items[1]
    if default is None:
        return None
    items = list(default)
    if len(items) != 2:
        raise InputError("COMPARE", f"needs a pair of result directories, got {default!r}")
    return str(items[0]), str(items[1])


def _resolve(name: str | Path, root: str | Path) -> Path:
    p = Path(name).expanduser()
    return p if p.is_absolute() else Path(root) / p


# ---------------------------------------------------------------------- loading
def load_result(name: str | Path, root: str | Path, log: Log | None = print) -> StageResult | None:
    """One result directory (``root/name``, or ``name`` if absolute), or ``None`` with a
    printed reason when it does not exist or is not a result directory."""
    say = log or (lambda _m: None)
    d = _resolve(name, root)
    if not d.is_dir():
        failed = d.with_name(d.name + ".failed")
        extra = f" (only a failed solve at {failed})" if failed.is_dir() else ""
        say(f"skipped {name}: no result directory {d}{extra}")
        return None
    try:
        return StageResult.load(d)
    except InputError as exc:
        say(f"skipped {name}: {exc}")
        return None


def load_results(
    names: Iterable[str | Path], root: str | Path, log: Log | None = print
) -> dict[str, StageResult]:
    """The listed result directories that exist, by name (missing ones skipped with a message)."""
    out: dict[str, StageResult] = {}
    for name in names:
        res = load_result(name, root, log)
        if res is not None:
            out[str(name)] = res
    return out


def load_pair(
    pair: Sequence[str] | None, root: str | Path, log: Log | None = print
) -> tuple[tuple[str, str], StageResult, StageResult] | None:
    """``((label_a, label_b), a, b)`` for a comparison, or ``None`` (with a message) when no
    pair is given or one of the two directories is missing."""
    say = log or (lambda _m: None)
    if pair is None:
        say("no comparison requested (COMPARE = None)")
        return None
    name_a, name_b = (str(x) for x in pair)
    a = load_result(name_a, root, log)
    b = load_result(name_b, root, log)
    if a is None or b is None:
        say(f"comparison {name_a} vs {name_b} skipped")
        return None
    la, lb = Path(name_a).name, Path(name_b).name
    if la == lb:
        la, lb = f"{la} (A)", f"{lb} (B)"
    return (la, lb), a, b


# ---------------------------------------------------------------------- tables
def _fmt(v: object, spec: str = ".4g") -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return format(float(v), spec)
    return str(v)


def format_table(headers: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """A plain fixed-width text table (first column left-aligned, the others right-aligned)."""
    cells = [[str(h) for h in headers]] + [[_fmt(c) for c in r] for r in rows]
    widths = [max(len(r[j]) for r in cells) for j in range(len(headers))]

    def line(r: Sequence[str]) -> str:
        return "  ".join(
            c.ljust(w) if j == 0 else c.rjust(w)
            for j, (c, w) in enumerate(zip(r, widths, strict=True))
        ).rstrip()

    sep = "  ".join("-" * w for w in widths)
    return "\n".join([line(cells[0]), sep] + [line(r) for r in cells[1:]])


def _transcription(summary: Mapping) -> str:
    t = summary.get("transcription") or {}
    if not t:
        return "-"
    return f"{t.get('method', '?')} N={t.get('intervals', '?')}"


def summary_rows(results: Mapping[str, StageResult]) -> list[dict[str, object]]:
    """One dict per result: what :func:`summary_table` prints."""
    rows = []
    for name, res in results.items():
        s = res.summary
        ver = s.get("verification") or {}
        saving = s.get("saving_vs_baseline") or {}
        rows.append(
            {
                "result": name,
                "stage": s.get("stage"),
                "transcription": _transcription(s),
                "status": s.get("status"),
                "iterations": s.get("iterations"),
                "objective_J": s.get("objective"),
                "baseline_J": saving.get("baseline_J"),
                "saving_percent": saving.get("saving_percent"),
                "max_joint_drift_rad": ver.get("max_joint_drift"),
                "max_tip_drift_m": ver.get("max_tip_drift"),
            }
        )
    return rows


def summary_table(results: Mapping[str, StageResult]) -> str:
    """Status, iterations, objective, saving against the baseline and verification drift."""
    if not results:
        return "(no results loaded)"
    headers = (
        "result",
        "stage",
        "transcription",
        "status",
        "iter",
        "objective J",
        "baseline J",
        "saving %",
        "joint drift rad",
        "tip drift m",
    )
    rows = [list(r.values()) for r in summary_rows(results)]
    return format_table(headers, rows)


def limits_table(result: StageResult) -> str:
    """Per motor: largest |current| and |voltage| against I_max and V_max."""
    rows = []
    for m, d in (result.summary.get("motors") or {}).items():
        i, il = d.get("max_abs_current"), d.get("current_limit")
        v, vl = d.get("max_abs_voltage"), d.get("voltage_limit")
        rows.append(
            [
                m,
                i,
                il,
                100.0 * i / il if i is not None and il else None,
                v,
                vl,
                100.0 * v / vl if v is not None and vl else None,
            ]
        )
    return format_table(
        ("motor", "max|i| A", "I_max A", "% I_max", "max|V| V", "V_max V", "% V_max"), rows
    )


def energy_rows(
    a: StageResult, b: StageResult
) -> list[tuple[str, float, float, float, float | None]]:
    """``(term, E_a, E_b, E_b - E_a, 100 (E_b - E_a) / E_a)`` for every energy term both have,
    then the objective."""
    ea, eb = a.summary.get("energies_J") or {}, b.summary.get("energies_J") or {}
    rows: list[tuple[str, float, float, float, float | None]] = []
    known = [k for k, _ in ENERGY_TERMS]
    names = dict(ENERGY_TERMS)
    keys = [k for k in known if k in ea and k in eb]
    keys += [k for k in ea if k in eb and k not in known]
    pairs = [(names.get(k, k), ea[k], eb[k]) for k in keys]
    pairs.append((f"objective ({a.summary.get('objective_name', '?')})", a.objective, b.objective))
    for label, va, vb in pairs:
        va, vb = float(va), float(vb)
        rel = 100.0 * (vb - va) / abs(va) if va != 0 else None
        rows.append((label, va, vb, vb - va, rel))
    return rows


def energy_table(a: StageResult, b: StageResult, labels: Sequence[str] = ("A", "B")) -> str:
    """Energy terms (J) of two results and their differences (B - A)."""
    la, lb = labels
    table = format_table(("energy term (J)", "A", "B", "B - A", "(B - A)/|A| %"), energy_rows(a, b))
    return f"A = {la}, B = {lb}\n{table}"


# ---------------------------------------------------------------------- figures
def _limits(result: StageResult) -> dict:
    return result.summary["problem"]["limits"]


def singularity_figure(result: StageResult, log: Log | None = print) -> Figure | None:
    """The stage's normalised singularity measures along the motion
    (:func:`kamambare_ocp.plots_singularity.stage_singularity_figure`), or ``None`` with a
    printed reason when they cannot be computed."""
    from .analysis import singularity_measures
    from .plots_singularity import stage_singularity_figure

    say = log or (lambda _m: None)
    try:
        meas = singularity_measures(result.summary, result.columns)
        return stage_singularity_figure(result.summary, result.columns, meas)
    except Exception as exc:  # noqa: BLE001 - a report; the other figures still matter
        say(
            f"singularity measures of {result.summary.get('name')} unavailable: "
            f"{exc.__class__.__name__}: {exc}"
        )
        return None


def stage_figures(result: StageResult, log: Log | None = print) -> dict[str, Figure]:
    """The paper's figures of a result's stage, by file stem.

    Joint space and torques (Figs. 14-15 / 17-18), the Cartesian motion (Fig. 16: platform
    position and orientation; Fig. 19: gripper path), gripper wrenches (pushing stage), motor
    currents and voltages against I_max and V_max, the energy breakdown and the singularity
    measures.
    """
    cols = result.columns
    lim = _limits(result)
    figs: dict[str, Figure] = {
        "joint_space": joint_space_figure(cols),
        "joint_torques": joint_torque_figure(cols),
    }
    if any(k.startswith("platform_") for k in cols):
        figs["platform"] = platform_figure(cols)
    if any(re.match(r"^leg\d_tip_x$", k) for k in cols):
        figs["gripper_path"] = gripper_path_figure(cols)
    if any("_wrench_" in k for k in cols):
        figs["gripper_wrenches"] = wrench_figure(cols)
    figs["currents"] = current_figure(cols, lim["current_max"])
    figs["voltages"] = voltage_figure(cols, lim["voltage_max"])
    figs["energy"] = energy_figure(result.summary)
    sing = singularity_figure(result, log)
    if sing is not None:
        figs["singularities"] = sing
    for fig in figs.values():
        name_stage(fig, result.summary)
    return figs


def _legs(columns: Mapping[str, np.ndarray]) -> dict[str, list[str]]:
    legs: dict[str, list[str]] = {}
    for k in columns:
        m = _JOINT.match(k)
        if m:
            legs.setdefault(m.group(1), []).append(m.group(2))
    return legs


def _overlay(
    a: StageResult,
    b: StageResult,
    labels: Sequence[str],
    suffix: str,
    ylabel: str,
    title: str,
    limit_key: str | None = None,
) -> Figure:
    """Per leg: A solid, B dashed, same colour per joint; +-limit of each result dashed black."""
    la, lb = _legs(a.columns), _legs(b.columns)
    legs = sorted(set(la) | set(lb))
    fig, axes = new_figure(len(legs), 1, (9, 3.2 * len(legs)))
    for ax, leg in zip(axes, legs, strict=False):
        joints = sorted(set(la.get(leg, [])) | set(lb.get(leg, [])))
        for c, j in enumerate(joints):
            colour = f"C{c % 10}"
            key = f"{leg}_{j}{suffix}"
            label = j.replace("theta", "θ")
            for res, ls in ((a, "-"), (b, "--")):
                if key in res.columns:
                    ax.plot(res.columns["time"], res.columns[key], ls=ls, color=colour, label=label)
                    label = None
        for lab, ls in zip(labels, ("-", "--"), strict=True):
            ax.plot([], [], ls=ls, color="0.3", label=lab)
        if limit_key is not None:
            for lim in sorted({_limits(a)[limit_key], _limits(b)[limit_key]}):
                for s in (-1, 1):
                    ax.axhline(s * lim, color="k", ls="--", lw=0.8)
        ax.set_ylabel(ylabel)
        ax.set_title(f"{title}, {leg}: {labels[0]} (solid) vs {labels[1]} (dashed)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=7, ncol=2)
    axes[len(legs) - 1].set_xlabel("time (s)")
    return fig


def energy_comparison_figure(
    a: StageResult, b: StageResult, labels: Sequence[str] = ("A", "B")
) -> Figure:
    """Grouped bars of the energy terms of two results."""
    rows = energy_rows(a, b)[:-1]  # the objective repeats one of the terms
    fig, axes = new_figure(1, 1, (10, 4.5))
    ax = axes[0]
    x = np.arange(len(rows))
    w = 0.4
    ax.bar(x - w / 2, [r[1] for r in rows], w, label=labels[0])
    ax.bar(x + w / 2, [r[2] for r in rows], w, label=labels[1])
    ax.set_xticks(x, [r[0] for r in rows], rotation=30, ha="right")
    ax.set_ylabel("energy (J)")
    ax.set_title(f"Energy over the stage: {labels[0]} vs {labels[1]}")
    ax.legend()
    ax.grid(True, axis="y", alpha=0.3)
    return fig


def compare_figures(
    a: StageResult, b: StageResult, labels: Sequence[str] = ("A", "B")
) -> dict[str, Figure]:
    """Overlays of two results (joint angles, currents, voltages) and their energies."""
    return {
        "compare_joint_space": _overlay(a, b, labels, "", "angle (rad)", "Joint space"),
        "compare_currents": _overlay(
            a, b, labels, "_current", "current (A)", "Motor currents", "current_max"
        ),
        "compare_voltages": _overlay(
            a, b, labels, "_voltage", "voltage (V)", "Motor voltages", "voltage_max"
        ),
        "compare_energy": energy_comparison_figure(a, b, labels),
    }


def save_figures(figs: Mapping[str, Figure], directory: str | Path, dpi: int = 110) -> list[Path]:
    """Write each figure as ``directory/<key>.png`` (directory created); returns the paths."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    out = []
    for name, fig in figs.items():
        path = d / f"{name}.png"
        fig.savefig(path, dpi=dpi)
        out.append(path)
    return out


def animation_files(
    name: str | Path, root: str | Path, figures: str | Path, log: Log | None = print
) -> tuple[Path, Path] | None:
    """The GIF and the interactive HTML viewer of a result, or ``None`` with a printed reason.

    A result saved with its animation (``animation.gif``, ``animation.html``, e.g. from
    ``solve --animate``) is shown as it is; otherwise both are rendered into
    ``figures/<name>/`` (the result directory is never written).
    """
    from .animate import animate
    from .viewer import write_viewer

    say = log or (lambda _m: None)
    d = _resolve(name, root)
    gif, html = d / "animation.gif", d / "animation.html"
    if gif.is_file() and html.is_file():
        return gif, html
    out = Path(figures) / Path(str(name)).name
    try:
        return animate(d, out / "animation.gif"), write_viewer(d, out / "animation.html")
    except InputError as exc:
        say(f"no animation of {name}: {exc}")
        return None


def env_animate(default: str | None, name: str = ANIMATE_ENV) -> str | None:
    """The result to animate: ``$KAMAMBARE_ANIMATE`` if set, else ``default``."""
    return os.environ.get(name, "").strip() or default


# ---------------------------------------------------------------------- sweeps
def load_sweeps(
    names: Iterable[str | Path], root: str | Path, log: Log | None = print
) -> dict[str, SweepTable]:
    """The ``sweep.csv`` tables of the listed sweep directories that have one, by name."""
    out: dict[str, SweepTable] = {}
    for name in names:
        path = _resolve(name, root) / "sweep.csv"
        if not path.is_file():
            if log is not None:
                log(f"skipped sweep {name}: no {path}")
            continue
        out[str(name)] = SweepTable.read_csv(path)
    return out


def sweep_text(table: SweepTable) -> str:
    """One line per point: the varied values, status, iterations, objective, peaks, drift."""
    headers = [*table.fields, "status", "iter", "objective J", "peak |i| A", "peak |V| V"]
    headers.append("joint drift rad")
    rows = [
        [
            *(r.get(f) for f in table.fields),
            r.get("status"),
            r.get("iterations"),
            r.get("objective_J"),
            r.get("peak_current_A"),
            r.get("peak_voltage_V"),
            r.get("verify_max_joint_drift"),
        ]
        for r in table.rows
    ]
    return format_table(headers, rows)


def sweep_figures(table: SweepTable) -> dict[str, Figure]:
    """The figures of a sweep (as ``kamambare-ocp sweep`` draws them), by file stem."""
    from .sweep_plots import sweep_figures as figures

    return figures(table)


# ---------------------------------------------------------------------- climbs
def load_climb(
    name: str | Path | None, root: str | Path, log: Log | None = print
) -> tuple[dict, list[StageResult]] | None:
    """A saved climb (``climb_summary.json`` and its phase results in order), or ``None``
    with a printed reason."""
    import json

    if name is None:
        return None
    say = log or (lambda _m: None)
    d = _resolve(os.environ.get(CLIMB_ENV, "").strip() or name, root)
    f = d / "climb_summary.json"
    if not f.is_file():
        say(f"skipped climb {name}: no climb_summary.json in {d}")
        return None
    summary = json.loads(f.read_text())
    phases = [StageResult.load(d / st["directory"]) for st in summary["stages"]]
    return summary, phases


def climb_table(summary: Mapping) -> str:
    """One row per phase (kind, duration, status, energy, peaks), then the sequential solve
    and the result per metre climbed."""
    rows = [
        [e["name"], e["kind"], _fmt(e["duration_s"]), e["status"], _fmt(e["objective_J"]),
         _fmt(e["peak_current_A"], ".3g"), _fmt(e["peak_voltage_V"], ".3g")]
        for e in summary["stages"]
    ]  # fmt: skip
    table = format_table(
        ["phase", "kind", "duration s", "status", "copper J", "peak A", "peak V"], rows
    )
    sq = summary["sequential"]
    return (
        f"{table}\n{summary['name']}: {summary['height_m']:.3g} m in "
        f"{summary['total_time_s']:.4g} s; sequential (fixed durations) "
        f"{sq['objective_J_per_m']:.5g} J/m, {summary['mode']} {summary['objective_J_per_m']:.5g}"
        f" J/m; joins {summary['joins']['max_jump']:.1e}"
    )


def climb_figures(summary: Mapping, phases: Sequence[StageResult]) -> dict[str, Figure]:
    """The whole-climb figures (:mod:`kamambare_ocp.climb_plots`) by name."""
    from .climb_plots import plot_energy, plot_motors, plot_path

    return {
        "climb_path": plot_path(dict(summary), list(phases)),
        "climb_motors": plot_motors(dict(summary), list(phases)),
        "climb_energy": plot_energy(dict(summary)),
    }


__all__ = [
    "ANIMATE_ENV",
    "CLIMB_ENV",
    "COMPARE_ENV",
    "DEFAULT_SWEEPS",
    "DEFAULT_RESULTS",
    "FIGURES_DIR_ENV",
    "RESULTS_DIR_ENV",
    "RESULTS_ENV",
    "animation_files",
    "SWEEPS_ENV",
    "climb_figures",
    "climb_table",
    "compare_figures",
    "energy_comparison_figure",
    "energy_rows",
    "energy_table",
    "env_animate",
    "env_list",
    "env_pair",
    "figures_dir",
    "format_table",
    "limits_table",
    "load_climb",
    "load_pair",
    "load_result",
    "load_results",
    "load_sweeps",
    "notebook_dir",
    "results_root",
    "save_figures",
    "singularity_figure",
    "stage_figures",
    "summary_rows",
    "summary_table",
    "sweep_figures",
    "sweep_text",
]

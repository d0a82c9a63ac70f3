"""results/results.ipynb and its helpers (kamambare_ocp/notebook.py) on fresh small results.

Two N = 8 solves of the leg-on-the-air problem (radau and trapezoidal) are shared by the module;
the notebook is then run headless with nbclient against them, through its environment variables.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import nbformat
import numpy as np
import pytest
from matplotlib.figure import Figure
from nbclient import NotebookClient

from kamambare_ocp import notebook as nb
from kamambare_ocp.results import StageResult, save_result, solve_problem
from kamambare_ocp.spec import load_problem

REPO = Path(__file__).resolve().parents[1]
NOTEBOOK = REPO / "results" / "results.ipynb"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

RADAU = "leg_on_air"
TRAPEZOIDAL = "leg_on_air_trapezoidal"

#: Figures of a leg-on-the-air result and of a comparison of two, in the order they are drawn.
STAGE_FIGURES = (
    "joint_space",
    "joint_torques",
    "gripper_path",
    "gripper_wrenches",  # the holding legs' grippers
    "currents",
    "voltages",
    "energy",
    "singularities",
)
COMPARE_FIGURES = ("compare_joint_space", "compare_currents", "compare_voltages", "compare_energy")


@pytest.fixture(scope="module")
def root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A results root with two small solves of the same problem, two transcriptions."""
    out = tmp_path_factory.mktemp("results")
    base = load_problem(REPO / "problems" / "leg_on_air.yaml").with_overrides(
        horizon={"nodes": 8}, solver={"print_level": 0}
    )
    for name, method in ((RADAU, "radau"), (TRAPEZOIDAL, "trapezoidal")):
        res = solve_problem(base.with_overrides(name=name, transcription={"method": method}))
        assert res.success, res.summary["status"]
        save_result(res, out, force=True)
    return out


@pytest.fixture(scope="module")
def radau(root: Path) -> StageResult:
    return StageResult.load(root / RADAU)


@pytest.fixture(scope="module")
def trapezoidal(root: Path) -> StageResult:
    return StageResult.load(root / TRAPEZOIDAL)


# ---------------------------------------------------------------------- loading
def test_load_results_skips_missing_and_non_results(root: Path, tmp_path: Path) -> None:
    (tmp_path / "not_a_result").mkdir()
    messages: list[str] = []
    names = [RADAU, "pushing_stage", str(tmp_path / "not_a_result"), str(root / TRAPEZOIDAL)]
    got = nb.load_results(names, root, log=messages.append)
    assert list(got) == [RADAU, str(root / TRAPEZOIDAL)]  # absolute paths are used as given
    assert all(isinstance(r, StageResult) for r in got.values())
    assert len(messages) == 2
    assert messages[0].startswith("skipped pushing_stage") and "no result directory" in messages[0]
    assert "not a results directory" in messages[1]


def test_load_pair(root: Path) -> None:
    messages: list[str] = []
    assert nb.load_pair(None, root, log=messages.append) is None
    assert nb.load_pair((RADAU, "missing"), root, log=messages.append) is None
    assert any("comparison" in m and "skipped" in m for m in messages)
    labels, a, b = nb.load_pair((RADAU, TRAPEZOIDAL), root, log=messages.append)
    assert labels == (RADAU, TRAPEZOIDAL)
    assert a.summary["transcription"]["method"] == "radau"
    assert b.summary["transcription"]["method"] == "trapezoidal"
    labels, _, _ = nb.load_pair((RADAU, str(root / RADAU)), root, log=None)
    assert labels[0] != labels[1]


def test_environment_overrides(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    for var in (nb.RESULTS_DIR_ENV, nb.FIGURES_DIR_ENV, nb.RESULTS_ENV, nb.COMPARE_ENV):
        monkeypatch.delenv(var, raising=False)
    assert nb.results_root(tmp_path) == tmp_path
    assert nb.figures_dir(tmp_path / "f") == tmp_path / "f"
    assert nb.env_list(["a", "b"]) == ["a", "b"]
    assert nb.env_pair(None) is None
    assert nb.env_pair(["a", "b"]) == ("a", "b")
    assert nb.notebook_dir(REPO) == REPO / "results"
    monkeypatch.setenv(nb.RESULTS_DIR_ENV, str(tmp_path / "r"))
    monkeypatch.setenv(nb.FIGURES_DIR_ENV, str(tmp_path / "g"))
    monkeypatch.setenv(nb.RESULTS_ENV, " x , y ,")
    monkeypatch.setenv(nb.COMPARE_ENV, "p,q")
    assert nb.results_root(tmp_path) == tmp_path / "r"
    assert nb.figures_dir() == tmp_path / "g"
    assert nb.env_list(["a"]) == ["x", "y"]
    assert nb.env_pair(None) == ("p", "q")
    monkeypatch.setenv(nb.COMPARE_ENV, "only_one")
    with pytest.raises(Exception, match="two comma-separated"):
        nb.env_pair(None)


# ---------------------------------------------------------------------- tables
def test_summary_table(radau: StageResult, trapezoidal: StageResult) -> None:
    results = {RADAU: radau, TRAPEZOIDAL: trapezoidal}
    rows = nb.summary_rows(results)
    assert [r["result"] for r in rows] == [RADAU, TRAPEZOIDAL]
    for r, res in zip(rows, results.values(), strict=True):
        s = res.summary
        assert r["status"] == s["status"] and r["iterations"] == s["iterations"]
        assert r["objective_J"] == s["objective"]
        assert r["saving_percent"] == s["saving_vs_baseline"]["saving_percent"]
        assert r["max_joint_drift_rad"] == s["verification"]["max_joint_drift"]
    text = nb.summary_table(results)
    lines = text.splitlines()
    assert len(lines) == 4 and "saving %" in lines[0] and "joint drift rad" in lines[0]
    assert "radau N=8" in lines[2] and "trapezoidal N=8" in lines[3]
    assert f"{radau.objective:.4g}" in lines[2] and radau.summary["status"] in lines[2]
    assert nb.summary_table({}) == "(no results loaded)"
    limits = nb.limits_table(radau)
    assert len(limits.splitlines()) == 2 + len(radau.summary["motors"])


def test_energy_table_of_two_transcriptions(radau: StageResult, trapezoidal: StageResult) -> None:
    rows = nb.energy_rows(radau, trapezoidal)
    by_label = {r[0]: r for r in rows}
    ea, eb = radau.summary["energies_J"], trapezoidal.summary["energies_J"]
    for key, label in nb.ENERGY_TERMS:
        if key in ea:
            _, va, vb, diff, rel = by_label[label]
            assert (va, vb) == (ea[key], eb[key])
            assert diff == pytest.approx(eb[key] - ea[key], abs=1e-15)
            assert rel == pytest.approx(100 * (eb[key] - ea[key]) / abs(ea[key]))
    obj = rows[-1]
    assert obj[0] == "objective (copper)"
    assert obj[1:3] == (radau.objective, trapezoidal.objective)
    # the objective is the copper loss: both are listed and agree
    assert by_label["copper loss"][1] == pytest.approx(radau.objective)
    text = nb.energy_table(radau, trapezoidal, (RADAU, TRAPEZOIDAL))
    assert text.splitlines()[0] == f"A = {RADAU}, B = {TRAPEZOIDAL}"
    assert "regenerated" in text and "mechanical (links)" in text
    assert len(text.splitlines()) == 3 + len(rows)


# ---------------------------------------------------------------------- figures
def _hlines(ax) -> set[float]:  # noqa: ANN001
    out = set()
    for line in ax.get_lines():
        y = np.asarray(line.get_ydata(), float)
        if y.size == 2 and y[0] == y[1] and np.array_equal(line.get_xdata(), [0, 1]):
            out.add(float(y[0]))
    return out


def test_stage_figures_leg_on_air(radau: StageResult) -> None:
    figs = nb.stage_figures(radau, log=None)
    assert list(figs) == list(STAGE_FIGURES)
    assert all(isinstance(f, Figure) for f in figs.values())
    lim = radau.summary["problem"]["limits"]
    for name, key in (("currents", "current_max"), ("voltages", "voltage_max")):
        axes = figs[name].axes
        assert len(axes) == 2  # legs 2 and 4 swing
        for ax in axes:
            assert _hlines(ax) >= {-lim[key], lim[key]}
    # each leg's panel of the joint space holds its four joint angles
    for ax, leg in zip(figs["joint_space"].axes, ("leg2", "leg4"), strict=True):
        ys = [np.asarray(line.get_ydata()) for line in ax.get_lines()]
        assert len(ys) == 4
        np.testing.assert_array_equal(ys[0], radau.columns[f"{leg}_theta1"])
    sing = [ax for ax in figs["singularities"].axes if ax.get_visible()]
    titles = " ".join(ax.get_title() for ax in sing)
    for measure in ("|det J_pos|", "1 / cond(J_pos)", "cos θ3 ρ"):  # normalised measures
        assert measure in titles
    assert {line.get_label() for line in sing[0].get_lines()} >= {"leg2", "leg4"}


def test_stage_figures_follow_the_columns(radau: StageResult) -> None:
    """Pushing-stage columns give the platform and wrench figures; a failing singularity
    computation costs only its own figure, with a message."""
    cols = dict(radau.columns)
    t = cols["time"]
    cols.update(
        {f"platform_{a}": np.full_like(t, v) for a, v in zip("xyz", (0.4, 0.4, 0.23), strict=True)}
    )
    cols["platform_yaw"] = np.linspace(0.0, 0.6, t.size)
    for a in ("fx", "fy", "fz", "mx", "my", "mz"):
        cols[f"leg1_wrench_{a}"] = np.sin(t)
    summary = json.loads(json.dumps(radau.summary))
    summary["robot"] = {"broken": True}
    messages: list[str] = []
    figs = nb.stage_figures(StageResult(summary, cols), log=messages.append)
    assert {"platform", "gripper_wrenches", "gripper_path"} <= set(figs)
    assert "singularities" not in figs
    assert len(messages) == 1 and "singularity measures" in messages[0]


def test_compare_two_transcriptions(radau: StageResult, trapezoidal: StageResult) -> None:
    labels = (RADAU, TRAPEZOIDAL)
    figs = nb.compare_figures(radau, trapezoidal, labels)
    assert list(figs) == list(COMPARE_FIGURES)
    for name in ("compare_joint_space", "compare_currents"):
        for ax, leg in zip(figs[name].axes, ("leg2", "leg4"), strict=True):
            suffix = "_current" if name == "compare_currents" else ""
            data = [
                (np.asarray(line.get_xdata()), np.asarray(line.get_ydata()))
                for line in ax.get_lines()
                if np.asarray(line.get_xdata()).size > 2
            ]
            assert len(data) == 8  # four joints, each from both results
            for res in (radau, trapezoidal):
                key = f"{leg}_theta2{suffix}"
                assert any(
                    x.size == res.columns["time"].size and np.array_equal(y, res.columns[key])
                    for x, y in data
                )
            styles = {line.get_linestyle() for line in ax.get_lines()}
            assert {"-", "--"} <= styles
    lim = radau.summary["problem"]["limits"]["current_max"]
    assert _hlines(figs["compare_currents"].axes[0]) >= {-lim, lim}
    bars = figs["compare_energy"].axes[0].patches
    assert len(bars) == 2 * (len(nb.energy_rows(radau, trapezoidal)) - 1)


def test_save_figures(radau: StageResult, tmp_path: Path) -> None:
    figs = nb.stage_figures(radau, log=None)
    paths = nb.save_figures(figs, tmp_path / "new" / "dir")
    assert [p.name for p in paths] == [f"{k}.png" for k in figs]
    for p in paths:
        assert p.stat().st_size > 1000
        assert p.read_bytes()[:8] == PNG_MAGIC


# ---------------------------------------------------------------------- the notebook
@pytest.fixture
def kernel_name(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    """A kernel spec for this interpreter (works in a fresh venv with ipykernel installed)."""
    from ipykernel.kernelspec import write_kernel_spec

    name = "kamambare-nbtest"
    write_kernel_spec(tmp_path / "jupyter" / "kernels" / name)
    spec = json.loads((tmp_path / "jupyter" / "kernels" / name / "kernel.json").read_text())
    assert spec["argv"][0] == sys.executable
    monkeypatch.setenv("JUPYTER_PATH", str(tmp_path / "jupyter"))
    return name


def test_notebook_runs_headless(
    root: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, kernel_name: str
) -> None:
    source = nbformat.read(NOTEBOOK, as_version=4)
    first = source.cells[[c.cell_type for c in source.cells].index("code")].source
    assert 'RESULTS = ["leg_on_air", "pushing_stage"]' in first and "COMPARE = None" in first
    code = "\n".join(c.source for c in source.cells if c.cell_type == "code")
    assert not re.search(r"\bsolve|make_ocp|make_stage", code)  # loads results only, never solves

    figures = tmp_path / "figures"
    monkeypatch.setenv(nb.RESULTS_DIR_ENV, str(root))
    monkeypatch.setenv(nb.FIGURES_DIR_ENV, str(figures))
    monkeypatch.setenv(nb.COMPARE_ENV, f"{RADAU},{TRAPEZOIDAL}")
    monkeypatch.delenv(nb.RESULTS_ENV, raising=False)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    before = sorted((p.relative_to(root), p.stat().st_mtime_ns) for p in root.rglob("*"))

    client = NotebookClient(
        source,
        kernel_name=kernel_name,
        timeout=120,
        resources={"metadata": {"path": str(NOTEBOOK.parent)}},
    )
    executed = client.execute()  # raises CellExecutionError if a cell raises

    outputs = [o for c in executed.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert "skipped pushing_stage" in text  # the paper's second case is not in this root
    assert "Solve_Succeeded" in text and f"A = {RADAU}, B = {TRAPEZOIDAL}" in text
    images = [o for o in outputs if o.output_type == "display_data" and "image/png" in o.data]

    stage = sorted(p.name for p in (figures / RADAU).glob("*.png"))
    assert stage == sorted(f"{k}.png" for k in STAGE_FIGURES)
    compare = figures / f"compare_{RADAU}_vs_{TRAPEZOIDAL}"
    assert sorted(p.stem for p in compare.glob("*.png")) == sorted(COMPARE_FIGURES)
    written = list(figures.rglob("*.png"))
    assert len(images) == len(written) == 12  # every written figure is also shown inline
    for p in written:
        assert p.stat().st_size > 1000 and p.read_bytes()[:8] == PNG_MAGIC
    assert not (figures / "pushing_stage").exists()
    # the animation of the selected result (the first of RESULTS) inline: GIF and viewer
    gifs = [o for o in outputs if o.output_type == "display_data" and "image/gif" in o.data]
    assert len(gifs) == 1
    assert (figures / RADAU / "animation.gif").read_bytes()[:6] == b"GIF89a"
    assert "plotly" in (figures / RADAU / "animation.html").read_text()
    assert any("animation.html" in str(o.data.get("text/html", "")) for o in outputs if "data" in o)
    after = sorted((p.relative_to(root), p.stat().st_mtime_ns) for p in root.rglob("*"))
    assert after == before  # nothing re-solved or rewritten


def test_animation_files_prefer_the_saved_ones(root: Path, tmp_path: Path) -> None:
    saved = tmp_path / "res"
    import shutil

    shutil.copytree(root / RADAU, saved / RADAU)
    (saved / RADAU / "animation.gif").write_bytes(b"GIF89a")
    (saved / RADAU / "animation.html").write_text("<html></html>")
    gif, html = nb.animation_files(RADAU, saved, tmp_path / "figs")
    assert gif == saved / RADAU / "animation.gif" and not (tmp_path / "figs").exists()
    messages: list[str] = []
    assert nb.animation_files("missing", saved, tmp_path / "figs", messages.append) is None
    assert messages and "not a results directory" in messages[0]

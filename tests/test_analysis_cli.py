"""`workspace` and `singularities` commands, and the singularity margin in a solve."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kamambare_ocp.analysis import singularity_measures
from kamambare_ocp.cli import main
from kamambare_ocp.errors import EXIT_BAD_INPUT, EXIT_OK
from kamambare_ocp.results import solve_problem
from kamambare_ocp.spec import load_problem

ROOT = Path(__file__).resolve().parents[1]


def test_workspace_command(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    code = main(
        [
            "workspace",
            str(ROOT / "problems" / "pushing_stage.yaml"),
            "--out",
            str(tmp_path),
            "--resolution",
            "0.03",
        ]
    )
    assert code == EXIT_OK
    d = tmp_path / "workspace_pushing_stage"
    for name in (
        "leg_workspace_section.png",
        "leg_workspace_3d.png",
        "platform_workspace.png",
        "leg1_workspace.npz",
        "platform_workspace.npz",
    ):
        assert (d / name).stat().st_size > 500
    assert main(["workspace", str(tmp_path / "missing.yaml")]) == EXIT_BAD_INPUT
    assert "cannot read file" in capsys.readouterr().err


def test_singularities_of_configurations(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    cfg = tmp_path / "cfg.yaml"
    # theta3 = pi/2 - ... : a regular pose, and the fully folded knee (cos theta3 = 0) is singular
    cfg.write_text("leg: 2\nq: [[0.1, 0.5, -0.5, 0.0], [0.1, 0.4, -1.5707963267948966, 0.0]]\n")
    assert main(["singularities", str(cfg), "--out", str(tmp_path / "s")]) == EXIT_OK
    data = np.genfromtxt(tmp_path / "s" / "singularities.csv", delimiter=",", names=True)
    assert abs(data["det_J_pos"][0]) > 1e-3 and abs(data["det_J_pos"][1]) < 1e-12
    bad = tmp_path / "bad.yaml"
    bad.write_text("leg: 9\nq: [0, 0, 0, 0]\n")
    assert main(["singularities", str(bad)]) == EXIT_BAD_INPUT
    assert "leg 9 does not exist" in capsys.readouterr().err
    bad.write_text("leg: 2\nq: [0, 0, 0]\n")
    assert main(["singularities", str(bad)]) == EXIT_BAD_INPUT
    assert "4 joint angles" in capsys.readouterr().err


def test_singularity_margin_holds_along_the_solve() -> None:
    base = load_problem(ROOT / "problems" / "leg_on_air.yaml")
    margin = 0.12  # above the smallest margin of the unconstrained optimum (about 0.07)
    p = base.with_overrides(
        horizon={"nodes": 8},
        solver={"print_level": 0},
        electrical_model="quasi_static",
        singularity_margin=margin,
    )
    res = solve_problem(p, verify=False)
    assert res.success, res.summary["status"]
    meas = singularity_measures(res.summary, res.columns)
    for leg in (2, 4):
        assert meas[f"leg{leg}_margin"].min() >= margin - 1e-6
    assert res.summary["singularity"]["min_leg2_margin"] >= margin - 1e-6

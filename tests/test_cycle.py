"""The trot cycle file: stages must join up before anything is solved."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from kamambare_ocp.cli import main
from kamambare_ocp.cycle import check_join, load_cycle
from kamambare_ocp.errors import EXIT_BAD_INPUT, InputError
from kamambare_ocp.spec import load_problem

ROOT = Path(__file__).resolve().parents[1] / "problems"


def test_shipped_cycle_joins_up() -> None:
    spec, problems = load_cycle(ROOT / "trot_cycle.yaml")
    assert [p.stage for p in problems] == ["pushing_stage", "leg_on_air"]


@pytest.mark.parametrize(
    ("change", "reason"),
    [
        ({"leg_on_air": {"platform": {"position": [0.4, 0.39, 0.231]}}}, "holds the platform"),
        ({"leg_on_air": {"platform": {"yaw_deg": 30.0}}}, "yaw"),
        ({"leg_on_air": {"clinging": {3: [0.7, 0.5]}}}, "leg 3 clings"),
    ],
)
def test_join_mismatch_is_refused(change: dict, reason: str) -> None:
    push = load_problem(ROOT / "pushing_stage.yaml")
    leg = load_problem(ROOT / "leg_on_air.yaml").with_overrides(**change)
    with pytest.raises(InputError, match=reason) as exc:
        check_join(push, leg, "stages.1")
    assert exc.value.field == "stages.1"


def test_cycle_file_errors(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    p = tmp_path / "c.yaml"
    p.write_text(yaml.safe_dump({"name": "c", "stages": ["nope.yaml"], "speed": 2}))
    assert main(["cycle", str(p), "--quiet"]) == EXIT_BAD_INPUT
    assert "speed: unknown key" in capsys.readouterr().err
    p.write_text(yaml.safe_dump({"name": "c", "stages": ["nope.yaml"]}))
    assert main(["cycle", str(p), "--quiet"]) == EXIT_BAD_INPUT
    assert "cannot read file" in capsys.readouterr().err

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


def test_riding_legs_start_their_swing_from_the_locked_pose() -> None:
    """The cycle is continuous in every joint angle: the legs that rode locked through the push
    start the swing from exactly that pose (the pushing stage's derived ``locked`` angles)."""
    from kamambare_ocp.stages.pushing_setup import setup_pushing

    _, (push, swing) = load_cycle(ROOT / "trot_cycle.yaml")
    locked = setup_pushing(push).locked
    assert push.pushing_stage is not None and swing.leg_on_air is not None
    for sw in swing.leg_on_air.swing:
        assert sw.start_angles == tuple(locked[sw.leg])
    # the stand-alone swing file is unchanged: it starts on its footholds
    alone = load_problem(ROOT / "leg_on_air.yaml")
    assert alone.leg_on_air is not None
    assert all(sw.start_angles is None for sw in alone.leg_on_air.swing)


def test_a_swing_that_starts_elsewhere_than_the_locked_pose_is_refused() -> None:
    from kamambare_ocp.cycle import join_riding_legs

    push = load_problem(ROOT / "pushing_stage.yaml")
    leg = load_problem(ROOT / "leg_on_air.yaml")
    assert leg.leg_on_air is not None
    swing = [sw.model_dump(mode="python") for sw in leg.leg_on_air.swing]
    swing[1]["start_angles"] = (0.4, 0.6, -0.6, 0.0)
    bad = leg.with_overrides(leg_on_air={"swing": swing})
    with pytest.raises(InputError, match="leg 4 rides locked") as exc:
        join_riding_legs(push, bad, "stages.2")
    assert exc.value.field == "stages.2: leg_on_air.swing.2.start_angles"
    tilted = leg.with_overrides(leg_on_air={"gripper_angle_deg": 10.0})
    with pytest.raises(InputError, match="theta4 is held"):
        join_riding_legs(push, tilted, "stages.2")

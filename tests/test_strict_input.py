"""Malformed problems generated from the shipped files (issue 16, defects 2, 3, 6, 9, 10).

Every case must give exit 2, exactly one line on stderr that names the field in words (no
pydantic internals), no traceback, and no output directory.  The cases: every numeric value of
both shipped problems replaced by inf, NaN, a boolean, a quoted number or a list; an unknown key
in every section; duplicate keys; YAML 1.1 surprises; out-of-range values; bad names; robot
overrides; linear solvers this build lacks.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml

from kamambare_ocp.cli import main
from kamambare_ocp.errors import EXIT_BAD_INPUT, InputError
from kamambare_ocp.linear_solvers import IPOPT_LINEAR_SOLVERS, linear_solver_works
from kamambare_ocp.spec import problem_from_dict
from kamambare_ocp.strict import load_yaml

ROOT = Path(__file__).resolve().parents[1] / "problems"
SHIPPED = {"leg_on_air": ROOT / "leg_on_air.yaml", "pushing_stage": ROOT / "pushing_stage.yaml"}
INTERNALS = ("Input should", "[key]", "instance of", "pattern", "^[", "Value error", "type=")


def _leaves(d: Any, path: tuple = ()) -> Iterator[tuple[tuple, Any]]:
    if isinstance(d, dict):
        for k, v in d.items():
            yield from _leaves(v, (*path, k))
    elif isinstance(d, list):
        for k, v in enumerate(d):
            yield from _leaves(v, (*path, k))
    else:
        yield path, d


def _sections(d: Any, path: tuple = ()) -> Iterator[tuple]:
    if isinstance(d, dict) and all(isinstance(k, str) for k in d):
        yield path
        for k, v in d.items():
            yield from _sections(v, (*path, k))
    elif isinstance(d, list):
        for k, v in enumerate(d):
            yield from _sections(v, (*path, k))


def _set(d: dict, path: tuple, value: Any) -> dict:
    out = copy.deepcopy(d)
    node = out
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return out


def _field(path: tuple) -> str:
    return ".".join(str(p) for p in path)


def _generated() -> list[tuple[str, str, dict | str, str]]:
    """(id, stage, data or YAML text, field the message must name)."""
    cases: list[tuple[str, str, dict | str, str]] = []
    for stage, f in SHIPPED.items():
        base = yaml.safe_load(f.read_text())
        for path, v in _leaves(base):
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                continue
            for label, bad in (
                ("inf", math.inf),
                ("-inf", -math.inf),
                ("nan", math.nan),
                ("bool", True),
                ("text", str(v)),
                ("list", [v]),
            ):
                cases.append(
                    (f"{stage}:{_field(path)}={label}", stage, _set(base, path, bad), _field(path))
                )
        for path in _sections(base):
            d = copy.deepcopy(base)
            node = d
            for k in path:
                node = node[k]
            node["bogus"] = 1
            cases.append((f"{stage}:{_field(path)}.bogus", stage, d, _field((*path, "bogus"))))
    return cases


def _leg() -> dict:
    return yaml.safe_load(SHIPPED["leg_on_air"].read_text())


def _with(**changes: Any) -> dict:
    d = _leg()
    for dotted, v in changes.items():
        d = _set(d, tuple(int(p) if p.isdigit() else p for p in dotted.split("__")), v)
    return d


LEG_TEXT = SHIPPED["leg_on_air"].read_text()
TEXT_CASES = [
    # YAML 1.1: 010 was 8, 1:00 was 60, yes was true, 2_8 was 28
    ("octal", LEG_TEXT.replace("nodes: 100", "nodes: 010"), "horizon.nodes"),
    ("sexagesimal", LEG_TEXT.replace("duration: 60.0", "duration: 1:00"), "horizon.duration"),
    ("underscore", LEG_TEXT.replace("current_max: 2.8", "current_max: 2_8"), "limits.current_max"),
    ("yes", LEG_TEXT.replace("{leg: 2,", "{leg: yes,"), "leg_on_air.swing.0.leg"),
    ("0o", LEG_TEXT.replace("degree: 3", "degree: 0o3"), "transcription.degree"),
    ("duplicate", LEG_TEXT.replace("  nodes: 100", "  nodes: 100\n  nodes: 50"), "duplicate key"),
    ("duplicate top", LEG_TEXT + "name: other\n", "duplicate key 'name'"),
    ("python tag", LEG_TEXT.replace("method: radau", "method: !!python/name:os.system"), "YAML"),
    ("deep", "a: " + "[" * 5000 + "]" * 5000 + "\n", ""),
    ("list", "- just\n- a list\n", "mapping"),
]
NAMES = ["..", ".", ".x", "-x", "X.failed", "leg_on_air.unverified", "x" * 65, "a/b", "", " x"]
RANGE_CASES = [
    ("horizon__duration", -60.0),
    ("horizon__duration", 0.0),
    ("horizon__nodes", 1),
    ("horizon__nodes", 5000),
    ("horizon__nodes", 10.0),
    ("transcription__degree", 0),
    ("transcription__degree", 10),
    ("limits__current_max", 0.0),
    ("limits__voltage_max", -12.0),
    ("leg_on_air__swing__0__leg", 7),
    ("leg_on_air__swing__0__leg", 0),
    ("leg_on_air__platform__position__2", -0.1),
    ("leg_on_air__clearance__surface", -0.01),
    ("leg_on_air__clinging", {"one": [0.0, 0.0]}),
    ("leg_on_air__clinging", {True: [0.0, 0.0]}),
    ("limits", 5),
    ("horizon", [60.0, 100]),
    ("solver", {"tol": 0.0}),
    ("solver", {"max_iter": 0}),
    ("multistart", {"runs": 200}),
    ("multistart", {"runs": -1}),
    ("singularity_margin", -1.0),
    ("objective", "cheapest"),
    ("robot", {"motor": {"resistance": math.inf}}),
    ("robot", {"motor": {"resistance": True}}),
    ("robot", {"motor": {"gear_ratio": "300"}}),
    ("robot", {"surface": {"gravity": math.nan}}),
    ("robot", {"links": {"L3": {"length": -0.1}}}),
    ("robot", {"platform": {"corner_angle_deg": {1: math.nan}}}),
]


def _check(tmp_path: Path, capsys, src: dict | str, expect: str, argv: list[str] = ()) -> str:  # noqa: ANN001
    p = tmp_path / "p.yaml"
    p.write_text(src if isinstance(src, str) else yaml.safe_dump(src))
    out = tmp_path / "out"
    code = main(["solve", str(p), "--out", str(out), "--quiet", *argv])
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == EXIT_BAD_INPUT, err
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert not any(s in err for s in INTERNALS), err
    assert expect in lines[0], (expect, err)
    assert not out.exists()
    return lines[0]


def test_generated_malformed_problems(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    """Every value of both shipped problems, broken in six ways, and an unknown key in every
    section: exit 2, one line naming the field (before: inf/NaN passed, true became 1.0 A or
    leg 1, NaN platform values were blamed on swing.0.start)."""
    cases = _generated()
    assert len(cases) > 300
    for label, _stage, data, field in cases:
        line = _check(tmp_path, capsys, data, f"{field}:")
        assert line.startswith(f"kamambare-ocp: error: {field}:"), (label, line)


@pytest.mark.parametrize(("label", "text", "expect"), TEXT_CASES, ids=[c[0] for c in TEXT_CASES])
def test_yaml_surprises_are_refused(tmp_path: Path, capsys, label, text, expect) -> None:  # noqa: ANN001
    _check(tmp_path, capsys, text, expect)


def test_out_of_range_and_wrong_shapes(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    for dotted, bad in RANGE_CASES:
        field = dotted.split("__")[0]
        _check(tmp_path, capsys, _with(**{dotted: bad}), field)
    # start equal to target (before: a divide-by-zero warning and exit 3)
    d = _leg()
    d["leg_on_air"]["swing"][0]["target"] = d["leg_on_air"]["swing"][0]["start"]
    _check(tmp_path, capsys, d, "target equals start")
    # the NLP size bound: 1000 intervals of 9 Radau points
    _check(tmp_path, capsys, _with(horizon__nodes=1000, transcription__degree=9), "limit is")


@pytest.mark.parametrize("name", NAMES)
def test_bad_names(tmp_path: Path, capsys, name: str) -> None:  # noqa: ANN001
    """Defect 3: names that could escape ``--out`` or collide with ``X.failed`` are refused."""
    _check(tmp_path, capsys, _with(name=name), "name:")


def test_linear_solver_is_what_this_build_provides(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    """Defect 2: an unknown linear solver, or one this build lacks (ma97 without HSL crashed
    the process with a segmentation fault), is exit 2 and one line listing the available."""
    assert linear_solver_works("mumps")
    line = _check(tmp_path, capsys, _with(solver={"linear_solver": "bogus"}), "solver.linear")
    assert "mumps" in line
    missing = [n for n in IPOPT_LINEAR_SOLVERS if not linear_solver_works(n)]
    for n in missing[:2]:
        line = _check(tmp_path, capsys, _with(solver={"linear_solver": n}), "not available")
        assert "mumps" in line


def test_strict_loader_reads_the_shipped_files_as_before() -> None:
    """The YAML 1.2 loader changes nothing in the shipped files (a regression guard)."""
    for f in [*SHIPPED.values(), ROOT / "trot_cycle.yaml"]:
        assert load_yaml(f.read_text()) == yaml.safe_load(f.read_text())
    # and a result's JSON round trip (string keys) still validates
    import json

    p = problem_from_dict(load_yaml(SHIPPED["pushing_stage"].read_text()))
    again = problem_from_dict(json.loads(json.dumps(p.model_dump(mode="json"))))
    assert again == p
    with pytest.raises(InputError):
        problem_from_dict(_with(horizon__nodes=True))


def test_singularity_configurations_are_strict(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    """Defect 5: malformed configuration files of ``singularities`` are one line, exit 2."""
    for text in (
        "leg: 2\nq: [0, 0, a, 0]\n",
        "leg: true\nq: [0, 0, 0, 0]\n",
        "leg: 2\nq: [.nan, 0, 0, 0]\n",
        "leg: 2\nq: [[0, 0, 0, 0], [0, 0]]\n",
        "leg: 2\nq: 5\n",
        "leg: 2\nq: [0, 0, 0, 0]\nrobot: {motor: {resistance: .inf}}\n",
        "leg: 2\nleg: 3\nq: [0, 0, 0, 0]\n",
    ):
        cfg = tmp_path / "cfg.yaml"
        cfg.write_text(text)
        code = main(["singularities", str(cfg), "--out", str(tmp_path / "s")])
        err = capsys.readouterr().err
        assert code == EXIT_BAD_INPUT, (text, err)
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, (text, err)
        assert not any(s in err for s in INTERNALS), err
        assert not (tmp_path / "s").exists()


def test_unreadable_files(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    """Defect 5: binary, non-UTF-8 and directory inputs are one line, exit 2."""
    for content in (b"\xff\xfe\x00\x00garbage", b"name: caf\xe9\n", b"\x00\x01\x02"):
        p = tmp_path / "b.yaml"
        p.write_bytes(content)
        code = main(["solve", str(p), "--quiet", "--out", str(tmp_path / "o")])
        err = capsys.readouterr().err
        assert code == EXIT_BAD_INPUT and len(err.strip().splitlines()) == 1, err
    code = main(["solve", str(tmp_path), "--quiet", "--out", str(tmp_path / "o")])
    assert code == EXIT_BAD_INPUT and "directory" in capsys.readouterr().err


KIND_CASES = [
    ("solve", "climb_wall.yaml", "a climb file, not a problem file", "climb"),
    ("solve", "trot_cycle.yaml", "a cycle file, not a problem file", "cycle"),
    ("solve", "sweep_duration.yaml", "a sweep file, not a problem file", "sweep"),
    ("cycle", "leg_on_air.yaml", "a problem file, not a cycle file", "solve"),
    ("sweep", "climb_wall.yaml", "a climb file, not a sweep file", "climb"),
    ("sweep", "leg_on_air.yaml", "a problem file, not a sweep file", "solve"),
    ("climb", "trot_cycle.yaml", "a cycle file, not a climb file", "cycle"),
    ("climb", "sweep_gear_ratio.yaml", "a sweep file, not a climb file", "sweep"),
]


@pytest.mark.parametrize(("command", "name", "says", "use"), KIND_CASES)
def test_a_file_of_another_kind_is_named_with_its_command(
    tmp_path: Path, capsys, command: str, name: str, says: str, use: str
) -> None:  # noqa: ANN001
    """A shipped file given to the wrong command: exit 2 and one line naming the file, its kind
    and the command that runs it, nothing written."""
    path = ROOT / name
    assert main([command, str(path), "--out", str(tmp_path)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(path) in err and says in err
    assert err.endswith(f"(run it with kamambare-ocp {use})")
    assert not any(tmp_path.iterdir())

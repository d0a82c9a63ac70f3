"""Nothing lost, nothing silently wrong (issue 16): interrupts, atomic results, damaged results.

The signal and concurrency tests run ``kamambare-ocp solve`` as a subprocess (the process
behaviour is what they test); the rest call :func:`kamambare_ocp.cli.main` in-process.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from acceptance import LOOSE

from kamambare_ocp import atomic
from kamambare_ocp.cli import main
from kamambare_ocp.errors import (
    EXIT_BAD_INPUT,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_VERIFY_FAILED,
)
from kamambare_ocp.results import StageResult, acceptance_failures, save_result, verify_result
from kamambare_ocp.verification import Tolerances

ROOT = Path(__file__).resolve().parents[1]
LEG = ROOT / "problems" / "leg_on_air.yaml"
NAME = "leg_on_air"
#: an Ipopt iteration line: "  12  4.0688e+00 1.23e-03 ..."
ITER = re.compile(r"^\s*\d+r?\s+[-+]?\d\.\d+e[-+]\d+\s")


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    return env


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "kamambare_ocp.cli", *args]


def _digest(d: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(d.iterdir())}


def _leftovers(out: Path) -> list[str]:
    return sorted(p.name for p in out.iterdir() if p.name.startswith((".tmp-", ".old-")))


def _run(argv: list[str], capsys) -> tuple[int, str, str]:  # noqa: ANN001
    code = main(argv)
    cap = capsys.readouterr()
    return code, cap.out, cap.err


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:  # noqa: ANN001
    """A complete, accepted result at N = 40 (results root ``good/``)."""
    out = tmp_path_factory.mktemp("robust") / "good"
    argv = ["solve", str(LEG), "--nodes", "40", "--out", str(out), "--quiet", "--no-plots"]
    assert main([*argv, *LOOSE]) == EXIT_OK
    return out


def _copy(good: Path, tmp_path: Path) -> Path:
    out = tmp_path / "out"
    shutil.copytree(good, out)
    return out


# ------------------------------------------------------------------------ interrupts
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_during_ipopt_stops_everything(good: Path, tmp_path: Path, sig) -> None:  # noqa: ANN001
    """Defect 1: a signal while Ipopt iterates ends the run with 130, the previous result
    byte-identical and no temporary directory left (before: the swing's friction-mode loop
    took the interrupted round for an infeasible pattern, solved again and saved, exit 0)."""
    out = _copy(good, tmp_path)
    before = _digest(out / NAME)
    argv = ["solve", str(LEG), "--nodes", "40", "--out", str(out), "--force", "--no-plots"]
    proc = subprocess.Popen(
        _cli(*argv, *LOOSE),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(),
    )
    timer = threading.Timer(60, proc.kill)  # a hung child fails the test, never the suite
    timer.start()
    seen = 0
    assert proc.stdout is not None
    for line in proc.stdout:
        if ITER.match(line):
            seen += 1
            if seen == 5:  # Ipopt is iterating
                proc.send_signal(sig)
                break
    stdout, stderr = proc.communicate()
    timer.cancel()
    assert seen == 5, "Ipopt never printed its iterations"
    assert proc.returncode == EXIT_INTERRUPTED, stderr
    assert "Traceback" not in stderr
    assert stderr.strip().splitlines()[-1].startswith("kamambare-ocp: error: interrupted")
    assert "written" not in stdout
    assert _digest(out / NAME) == before
    assert _leftovers(out) == []
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == [NAME]


def test_swallowed_interrupt_never_saves(good: Path, tmp_path: Path, monkeypatch, capsys) -> None:  # noqa: ANN001
    """A signal that a solver swallows (CasADi turns the KeyboardInterrupt into a status) still
    stops the run before anything is moved into place: exit 130, the old result untouched."""
    import kamambare_ocp.results as results

    out = _copy(good, tmp_path)
    before = _digest(out / NAME)
    real = results.verify_result

    def swallowing(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.2)
        except KeyboardInterrupt:
            pass  # what CVODES / Ipopt inside CasADi do with it
        return real(*args, **kwargs)

    monkeypatch.setattr(results, "verify_result", swallowing)
    argv = ["solve", str(LEG), "--nodes", "10", "--out", str(out), "--force", "--no-plots"]
    code, _, err = _run([*argv, "--quiet", *LOOSE], capsys)
    assert code == EXIT_INTERRUPTED and "interrupted" in err
    assert _digest(out / NAME) == before and _leftovers(out) == []
    # the same during `verify` (before: exit 1 with a traceback)
    code, _, err = _run(["verify", str(out / NAME)], capsys)
    assert code == EXIT_INTERRUPTED and len(err.strip().splitlines()) == 1


# ----------------------------------------------------------------------- concurrency
def test_two_force_solves_of_one_name(good: Path, tmp_path: Path) -> None:
    """Defect 4: two ``--force`` solves of one name at once never mix (before: "Directory not
    empty" or the last writer silently won).  One holds the name's lock; the other is refused
    with one line (exit 2) or, if it came later, replaces the result in one step."""
    out = _copy(good, tmp_path)
    argv = ["solve", str(LEG), "--nodes", "20", "--out", str(out), "--force", "--quiet"]
    procs = [
        subprocess.Popen(
            _cli(*argv, "--no-plots", *LOOSE),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=_env(),
        )
        for _ in range(2)
    ]
    res = [p.communicate(timeout=120) for p in procs]
    codes = sorted(p.returncode for p in procs)
    assert codes in ([EXIT_OK, EXIT_OK], [EXIT_OK, EXIT_BAD_INPUT]), res
    for p, (_, err) in zip(procs, res, strict=True):
        assert "Traceback" not in err
        if p.returncode == EXIT_BAD_INPUT:
            assert "another kamambare-ocp process" in err and len(err.strip().splitlines()) == 1
    loaded = StageResult.load(out / NAME)
    assert loaded.summary["transcription"]["intervals"] == 20
    loose = Tolerances(position_m=10.0, joint_rad=10.0, surface_m=10.0)
    assert acceptance_failures(verify_result(out / NAME, loose), loose) == []
    assert _leftovers(out) == []


def test_replacement_is_one_step_and_recovers(good: Path, tmp_path: Path, monkeypatch) -> None:  # noqa: ANN001
    """Defect 4: the swap is ``renameat2(RENAME_EXCHANGE)``; without it (two renames), a crash
    between them is repaired on the next run (the parked old result is put back)."""
    out = _copy(good, tmp_path)
    a, b = out / "a", out / "b"
    a.mkdir()
    b.mkdir()
    (a / "f").write_text("a")
    (b / "f").write_text("b")
    assert atomic.exchange(a, b)  # Linux >= 3.15 and a file system that supports it
    assert (a / "f").read_text() == "b" and (b / "f").read_text() == "a"
    # the fallback, and a crash between its two renames
    monkeypatch.setattr(atomic, "_RENAMEAT2", None)
    res = StageResult.load(out / NAME)
    before = _digest(out / NAME)
    os.rename(out / NAME, out / f".old-{NAME}~12345")  # what a crash there leaves
    (out / f".tmp-{NAME}~dead").mkdir()
    said: list[str] = []
    with atomic.name_lock(out, NAME):
        atomic.clean_stale(out, NAME, said.append)
    assert _digest(out / NAME) == before and _leftovers(out) == []
    assert any("restored" in m for m in said) and any(".tmp-" in m for m in said)
    save_result(res, out, force=True)  # the two-rename path
    assert _digest(out / NAME)["summary.json"] == before["summary.json"]
    assert _leftovers(out) == []


def test_result_permissions_follow_the_umask(good: Path, tmp_path: Path) -> None:
    """Defect 4: a result directory gets the user's umask (``mkdtemp`` alone makes 0700)."""
    res = StageResult.load(good / NAME)
    old = os.umask(0o027)
    try:
        d = save_result(res, tmp_path / "u")
    finally:
        os.umask(old)
    assert d.stat().st_mode & 0o777 == 0o750
    assert (d / "summary.json").stat().st_mode & 0o777 == 0o640


def test_good_result_removes_a_stale_failed_one(good: Path, tmp_path: Path) -> None:
    """Defect 10: a stale ``X.failed`` next to a newer good ``X`` is cleaned (and said)."""
    out = _copy(good, tmp_path)
    (out / f"{NAME}.failed").mkdir()
    said: list[str] = []
    save_result(StageResult.load(out / NAME), out, force=True, log=said.append)
    assert not (out / f"{NAME}.failed").exists() and any(".failed" in m for m in said)


# ------------------------------------------------------------------ unverified solves
def test_solve_applies_the_verification(good: Path, tmp_path: Path, capsys) -> None:  # noqa: ANN001
    """Defect 7: a solve that ``verify`` would fail exits 4 (before: 0) and is kept as
    ``<name>.unverified``, never over the good result; ``--no-verify`` skips.  The acceptance
    is verify's own, at its defaults (1 mm, 10 mrad, 10 µm into the surface)."""
    out = _copy(good, tmp_path)
    before = _digest(out / NAME)
    argv = ["solve", str(LEG), "--nodes", "6", "--out", str(out), "--quiet", "--no-plots"]
    code, stdout, err = _run([*argv, "--force"], capsys)
    assert code == EXIT_VERIFY_FAILED
    assert "verification failed: landing error" in err and len(err.strip().splitlines()) == 1
    assert "FAILED (tolerance 1 mm, 0.01 rad)" in stdout
    assert _digest(out / NAME) == before
    s = json.loads((out / f"{NAME}.unverified" / "summary.json").read_text())
    acc = s["acceptance"]
    assert acc["accepted"] is False and acc["tolerances"]["position_m"] == 1e-3
    assert acc["tolerances"]["joint_rad"] == 1e-2 and acc["tolerances"]["surface_m"] == 1e-5
    # `verify` agrees with `solve`, reason by reason
    code, _, err = _run(["verify", str(out / f"{NAME}.unverified")], capsys)
    assert code == EXIT_VERIFY_FAILED
    assert err.strip() == "kamambare-ocp: error: verification failed: " + "; ".join(acc["reasons"])
    code, stdout, _ = _run([*argv, "--force", "--no-verify"], capsys)
    assert code == EXIT_OK and "skipped (--no-verify)" in stdout
    assert json.loads((out / NAME / "summary.json").read_text())["verification"] is None
    assert not (out / f"{NAME}.unverified").exists()  # the newer good result supersedes it


# -------------------------------------------------------------------- damaged results
def _damage_csv(d: Path, how: str) -> None:
    p = d / "trajectory.csv"
    lines = p.read_text().splitlines()
    if how == "cut":
        p.write_text("\n".join(lines)[: len(p.read_text()) // 2])
    elif how == "ragged":
        lines[5] = lines[5] + ",1.0"
        p.write_text("\n".join(lines) + "\n")
    elif how == "empty":
        p.write_text("")
    elif how == "dropped column":
        p.write_text("\n".join(",".join(r.split(",")[:-1]) for r in lines) + "\n")
    elif how == "rows":
        p.write_text("\n".join(lines[:-3]) + "\n")
    elif how in ("nan voltage", "inf voltage"):
        head = lines[0].split(",")
        j = next(k for k, c in enumerate(head) if c.endswith("_voltage"))
        row = lines[7].split(",")
        row[j] = "nan" if how == "nan voltage" else "inf"
        lines[7] = ",".join(row)
        p.write_text("\n".join(lines) + "\n")
    elif how == "text":
        lines[3] = lines[3].replace(lines[3].split(",")[1], "abc", 1)
        p.write_text("\n".join(lines) + "\n")
    elif how == "list summary":
        (d / "summary.json").write_text("[1, 2]\n")
    elif how == "cut summary":
        (d / "summary.json").write_text((d / "summary.json").read_text()[:300])
    elif how == "bad problem":
        s = json.loads((d / "summary.json").read_text())
        s["problem"]["horizon"]["nodes"] = "many"
        (d / "summary.json").write_text(json.dumps(s))
    else:  # binary
        p.write_bytes(b"\xff\xfe\x00\x01" * 100)


DAMAGE = [
    "cut",
    "ragged",
    "empty",
    "dropped column",
    "rows",
    "nan voltage",
    "inf voltage",
    "text",
    "list summary",
    "cut summary",
    "bad problem",
    "binary",
]


@pytest.mark.parametrize("how", DAMAGE)
def test_verify_on_a_damaged_result(good: Path, tmp_path: Path, capsys, how: str) -> None:  # noqa: ANN001
    """Defect 5: ``verify`` on a damaged result is exit 4 and one line (before: tracebacks,
    a CVODES error for non-finite voltages)."""
    d = tmp_path / "r"
    shutil.copytree(good / NAME, d)
    _damage_csv(d, how)
    code, _, err = _run(["verify", str(d)], capsys)
    assert code == EXIT_VERIFY_FAILED, err
    assert len(err.strip().splitlines()) == 1 and "damaged result" in err
    assert "Traceback" not in err


# ---------------------------------------------------------------- the command line
def test_unforeseen_error_is_one_line_with_a_log(monkeypatch, capsys) -> None:  # noqa: ANN001
    """Defect 5: an unforeseen exception prints one line, "please report" and a log path."""
    import kamambare_ocp.results as results

    def broken(*_args, **_kwargs):  # noqa: ANN002, ANN003, ANN202
        raise RuntimeError("something nobody expected")

    monkeypatch.setattr(results, "verify_result", broken)
    code, _, err = _run(["verify", "somewhere"], capsys)
    assert code == EXIT_INTERNAL
    assert len(err.strip().splitlines()) == 1 and "please report" in err
    log = Path(re.search(r"the traceback is in (\S+)\)", err).group(1))
    assert "Traceback" in log.read_text() and "something nobody expected" in log.read_text()
    log.unlink()


def test_usage_errors_are_one_line(capsys) -> None:  # noqa: ANN001
    """Defect 9: argparse errors in one line (exit 2); ``--version``."""
    for argv in (
        ["solve"],
        ["solve", str(LEG), "--bogus"],
        ["frobnicate"],
        ["solve", str(LEG), "--nodes", "0"],
        ["solve", str(LEG), "--nodes", "5000"],
        ["solve", str(LEG), "--multistart", "200"],
        ["verify", "x", "--tolerance", "nan"],
        ["verify", "x", "--tolerance", "-1"],
        ["solve", str(LEG), "--tolerance", "inf"],
        ["workspace", str(LEG), "--resolution", "nan"],
        ["workspace", str(LEG), "--resolution", "1e-6"],
        ["workspace", str(LEG), "--resolution", "-0.01"],
    ):
        code, _, err = _run(argv, capsys)
        assert code == EXIT_BAD_INPUT, argv
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, (argv, err)
    code, out, _ = _run(["--version"], capsys)
    from kamambare_ocp import __version__

    assert code == EXIT_OK and out.strip() == f"kamambare-ocp {__version__}"


def test_bad_out_is_refused_before_solving(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    """Defect 5: an unusable ``--out`` is refused at once (before: after the whole solve)."""
    f = tmp_path / "file"
    f.write_text("")
    t0 = time.perf_counter()
    code, _, err = _run(["solve", str(LEG), "--out", str(f / "sub"), "--quiet"], capsys)
    assert code == EXIT_BAD_INPUT and "--out" in err and "not a directory" in err
    assert time.perf_counter() - t0 < 5.0  # refused before building or solving anything


def test_workspace_needs_force(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    """Defect 10: ``workspace`` does not overwrite an existing one without ``--force``."""
    d = tmp_path / "workspace_leg_on_air"
    d.mkdir()
    (d / "mine.txt").write_text("keep")
    code, _, err = _run(["workspace", str(LEG), "--out", str(tmp_path)], capsys)
    assert code == EXIT_BAD_INPUT and "--force" in err
    assert (d / "mine.txt").read_text() == "keep"


def test_cycle_is_validated_whole_before_solving(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    """Defect 10: a bad later stage is refused before the first is solved or written; an
    existing ``cycle_summary.json`` needs ``--force``; a cycle named '..' is refused."""
    import yaml

    probs = tmp_path / "p"
    probs.mkdir()
    shutil.copy(ROOT / "problems" / "pushing_stage.yaml", probs)
    leg = yaml.safe_load(LEG.read_text())
    leg["limits"]["current_max"] = 0.05  # cannot hold the robot still: refused when built
    (probs / "leg_on_air.yaml").write_text(yaml.safe_dump(leg))
    cyc = probs / "c.yaml"
    cyc.write_text(
        yaml.safe_dump({"name": "c", "stages": ["pushing_stage.yaml", "leg_on_air.yaml"]})
    )
    out = tmp_path / "out"
    code, _, err = _run(["cycle", str(cyc), "--out", str(out), "--quiet"], capsys)
    assert code == EXIT_BAD_INPUT and "limits.current_max" in err
    assert not (out / "c").exists()
    (out / "c").mkdir(parents=True)
    (out / "c" / "cycle_summary.json").write_text("{}")
    code, _, err = _run(["cycle", str(cyc), "--out", str(out), "--quiet"], capsys)
    assert code == EXIT_BAD_INPUT and "cycle_summary.json" in err and "--force" in err
    cyc.write_text(yaml.safe_dump({"name": "..", "stages": ["pushing_stage.yaml"]}))
    code, _, err = _run(["cycle", str(cyc), "--out", str(out / "c"), "--quiet"], capsys)
    assert code == EXIT_BAD_INPUT and err.startswith("kamambare-ocp: error: name:")

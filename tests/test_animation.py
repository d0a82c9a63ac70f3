"""Animation of saved results: the drawn geometry is the package's forward kinematics, GIF/MP4
output, multi-phase (cycle) directories, the ``animate`` command and its bad input."""

from __future__ import annotations

import json
import math
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image

from kamambare_ocp.animate import Renderer, animate, render_frames
from kamambare_ocp.cli import main
from kamambare_ocp.errors import EXIT_BAD_INPUT, EXIT_OK
from kamambare_ocp.kinematics import LegKinematics
from kamambare_ocp.results import StageResult
from kamambare_ocp.scene import (
    CLINGING,
    LOCKED,
    SWINGING,
    FrameRef,
    caption,
    default_timing,
    frame_schedule,
    load_scene,
)
from kamambare_ocp.stance import PlanarPose

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results"
TOL = 1e-9


def _drawn(r: Renderer, leg: int) -> np.ndarray:
    """The joint points of a leg as drawn in the figure, mapped back to {O}: (5, 3)."""
    x, y, z = r.leg_lines[leg].get_data_3d()
    return np.column_stack([x, y, z]) @ r.scene.world_rotation()


def _fk_points(robot, leg: int, q: np.ndarray, T_O_P: np.ndarray) -> np.ndarray:  # noqa: ANN001
    out = LegKinematics(robot, leg).numeric("fk_air", q)
    tip, grip, knee, j2, hip = (p.ravel() for p in out[1:])
    pts = np.array([hip, j2, knee, grip, tip])
    return pts @ T_O_P[:3, :3].T + T_O_P[:3, 3]


def test_drawn_pushing_frame_is_the_forward_kinematics(record_error) -> None:  # noqa: ANN001
    scene = load_scene(RESULTS / "pushing_stage")
    res = StageResult.load(RESULTS / "pushing_stage")
    spec = res.summary["problem"]["pushing_stage"]
    ph = scene.phases[0]
    assert ph.roles == {1: CLINGING, 2: LOCKED, 3: CLINGING, 4: LOCKED}
    r = Renderer(scene)
    try:
        for k in (0, len(ph.time) // 3, len(ph.time) - 1):
            r.draw(FrameRef(0, k, 1.0, False))
            q = {leg: ph.q[leg][k] for leg in (1, 2, 3, 4)}
            for leg in (1, 3):
                assert np.array_equal(
                    q[leg], [res.columns[f"leg{leg}_theta{j}"][k] for j in range(1, 5)]
                )
            for leg in (2, 4):
                assert np.array_equal(q[leg], spec["locked"][str(leg)])
            # platform from leg 1's clinging chain at its foothold (eqs. 1-7)
            pA = np.array([*spec["clinging"]["1"], 0.0])
            T = LegKinematics(scene.robot, 1).numeric("fk_clinging", q[1], pA, 0.0)[0]
            saved = [res.columns[f"platform_{a}"][k] for a in "xyz"]
            assert np.abs(T[:3, 3] - saved).max() < TOL
            for leg in (1, 2, 3, 4):
                err = np.abs(_drawn(r, leg) - _fk_points(scene.robot, leg, q[leg], T)).max()
                assert record_error("animation drawn joint points vs FK", err) < TOL
            tip3 = _drawn(r, 3)[4]
            assert np.abs(tip3 - [*spec["clinging"]["3"], 0.0]).max() < 1e-7  # loop closure
    finally:
        r.close()


def test_drawn_swing_frame_is_the_forward_kinematics(record_error) -> None:  # noqa: ANN001
    scene = load_scene(RESULTS / "leg_on_air")
    res = StageResult.load(RESULTS / "leg_on_air")
    spec = res.summary["problem"]["leg_on_air"]
    ph = scene.phases[0]
    assert ph.roles == {1: CLINGING, 2: SWINGING, 3: CLINGING, 4: SWINGING}
    T = PlanarPose(
        np.array(spec["platform"]["position"]), math.radians(spec["platform"]["yaw_deg"])
    ).matrix()
    r = Renderer(scene, view="front")
    try:
        k = int(np.argmax(res.columns["leg2_tip_z"]))  # the swing's highest point
        r.draw(FrameRef(0, k, 1.0, False))
        for leg in (2, 4):
            q = [res.columns[f"leg{leg}_theta{j}"][k] for j in range(1, 5)]
            err = np.abs(_drawn(r, leg) - _fk_points(scene.robot, leg, np.array(q), T)).max()
            assert record_error("animation drawn joint points vs FK", err) < TOL
            tip = [res.columns[f"leg{leg}_tip_{a}"][k] for a in "xyz"]
            assert np.abs(_drawn(r, leg)[4] - tip).max() < TOL
        for leg in (1, 3):
            drawn = _drawn(r, leg)
            err = np.abs(drawn - _fk_points(scene.robot, leg, ph.q[leg][k], T)).max()
            assert record_error("animation drawn joint points vs FK", err) < TOL
            assert np.abs(drawn[4] - [*spec["clinging"][str(leg)], 0.0]).max() < TOL
            assert abs(drawn[3][2] - drawn[4][2] - scene.robot.L["L5"]) < TOL  # gripper normal
    finally:
        r.close()


def test_schedule_skips_holds_and_keeps_the_motion() -> None:
    scene = load_scene(RESULTS / "leg_on_air")
    ph = scene.phases[0]
    timing = default_timing(scene, fps=10.0)
    frames = frame_schedule(scene, timing)
    assert timing.hold_speed >= 10 * timing.speed
    assert frames[0].k == 0 and frames[-1].k == len(ph.time) - 1
    moving = [f for f in frames if not f.hold]
    held = [f for f in frames if f.hold]
    # the robot moves only ~2 s of the 60 s: every moving sample is drawn or within one frame
    # step of a drawn one (the refined mesh is denser than the frames in the bursts), every
    # moving second gets fps/speed frames, the 58 s hold far fewer
    drawn = np.array(sorted({float(ph.time[f.k]) for f in moving}))
    t_moving = ph.time[ph.moving]
    gap = np.abs(t_moving[:, None] - drawn[None, :]).min(axis=1)
    assert gap.max() <= timing.speed / timing.fps
    t_move = float(np.diff(ph.time)[ph.moving[1:] | ph.moving[:-1]].sum())
    assert len(moving) >= 0.6 * t_move * timing.fps / timing.speed
    assert len(held) < 0.2 * 58.0 * timing.fps
    assert all(ph.moving[f.k] for f in moving)
    # energy: the trapezoid of sum V i agrees with the summary's quadrature
    e = StageResult.load(RESULTS / "leg_on_air").summary["energies_J"]["electrical"]
    assert abs(ph.energy[-1] - e) < 0.05 * e


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small leg-on-air solve written with ``solve --animate``."""
    tmp = tmp_path_factory.mktemp("anim")
    d = yaml.safe_load((ROOT / "problems" / "leg_on_air.yaml").read_text())
    d["horizon"]["nodes"] = 6
    d["solver"] = {"print_level": 0}
    (tmp / "small.yaml").write_text(yaml.safe_dump(d))
    argv = ["solve", str(tmp / "small.yaml"), "--out", str(tmp), "--quiet", "--no-plots"]
    assert main([*argv, "--animate", "--no-verify"]) == EXIT_OK
    return tmp / d["name"]


def test_solve_animate_writes_gif_and_viewer(small: Path) -> None:
    gif = small / "animation.gif"
    with Image.open(gif) as im:
        assert im.size[0] == 480 and im.size[1] % 16 == 0 and im.n_frames > 5
    html = (small / "animation.html").read_text()
    assert "plotly" in html and "data-robot-rendered" in html


def test_solve_animate_is_part_of_the_atomic_write(
    small: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``--animate`` draws in the temporary directory before the swap: an interrupt while it
    draws leaves the previous result as it was (byte for byte) and no partial directory."""

    from kamambare_ocp import animate as animate_module
    from kamambare_ocp.errors import EXIT_INTERRUPTED

    out = tmp_path / "out"
    shutil.copytree(small, out / small.name)
    before = {p.name: p.read_bytes() for p in (out / small.name).iterdir() if p.is_file()}

    def interrupted(*_a: object, **_k: object) -> Path:
        raise KeyboardInterrupt

    monkeypatch.setattr(animate_module, "animate", interrupted)
    d = yaml.safe_load((ROOT / "problems" / "leg_on_air.yaml").read_text())
    d["horizon"]["nodes"] = 6
    d["solver"] = {"print_level": 0}
    (tmp_path / "small.yaml").write_text(yaml.safe_dump(d))
    argv = ["solve", str(tmp_path / "small.yaml"), "--out", str(out), "--quiet", "--no-plots"]
    assert main([*argv, "--animate", "--no-verify", "--force"]) == EXIT_INTERRUPTED
    after = {p.name: p.read_bytes() for p in (out / small.name).iterdir() if p.is_file()}
    assert after == before
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".tmp")) == []


def test_short_gif_renders_in_seconds(small: Path, tmp_path: Path) -> None:
    t0 = time.perf_counter()
    out = animate(small, tmp_path / "a.gif", fps=2.0, width=320)
    elapsed = time.perf_counter() - t0
    with Image.open(out) as im:
        assert im.size == (320, 240) and im.n_frames > 3
        assert im.info["duration"] == 500
    print(f"short GIF: {elapsed:.2f} s")  # not asserted: timing belongs in benchmarks


def test_mp4_by_suffix(small: Path, tmp_path: Path) -> None:
    import imageio_ffmpeg

    out = animate(small, tmp_path / "a.mp4", fps=2.0, width=320)
    assert b"ftyp" in out.read_bytes()[:64]
    reader = imageio_ffmpeg.read_frames(str(out))
    meta = reader.__next__()
    assert tuple(meta["size"]) == (320, 240) and meta["fps"] == 2.0
    scene = load_scene(small)
    frames = frame_schedule(scene, default_timing(scene, fps=2.0))
    assert sum(1 for _ in reader) == len(frames)  # every frame, decoded back


def test_cycle_directory_plays_its_phases_in_order(tmp_path: Path) -> None:
    cyc = tmp_path / "trot_cycle"
    for name in ("pushing_stage", "leg_on_air"):
        shutil.copytree(RESULTS / name, cyc / name)
    stages = [{"name": "pushing_stage"}, {"name": "leg_on_air"}]
    (cyc / "cycle_summary.json").write_text(json.dumps({"name": "trot_cycle", "stages": stages}))
    scene = load_scene(cyc)
    assert [p.name for p in scene.phases] == ["pushing_stage", "leg_on_air"]
    assert scene.phases[1].t0 == pytest.approx(40.0) and scene.duration == pytest.approx(100.0)
    push, swing = scene.phases
    # the phases join: the push ends where the swing holds the platform, the legs that rode
    # locked are the ones that swing (the riding legs are lifted by pushing_stage.locked_lift,
    # the swing starts from the foothold: the animation shows that step as it is)
    assert np.abs(push.T_O_P[-1] - swing.T_O_P[0]).max() < 1e-6
    end = scene.leg_points(push, len(push.time) - 1)
    start = scene.leg_points(swing, 0)
    for leg in (1, 3):  # the same clinging pose (theta4, the roll about the normal, may differ)
        assert np.abs(end[leg] - start[leg]).max() < 1e-6
    for leg in (2, 4):
        assert push.roles[leg] == LOCKED and swing.roles[leg] == SWINGING
    frames = frame_schedule(scene, default_timing(scene))
    assert {f.phase for f in frames} == {0, 1}
    pictures = []
    last = next(i for i, f in enumerate(frames) if f.phase == 1) - 1
    render_frames(scene, [frames[last], frames[last + 1]], width=240, sink=pictures.append)
    assert len(pictures) == 2 and np.abs(pictures[0].astype(int) - pictures[1]).max() > 0
    assert "phase 2/2: leg_on_air" in caption(scene, frames[last + 1])
    # without the cycle summary, the sub-directories in name order
    (cyc / "cycle_summary.json").unlink()
    assert [p.name for p in load_scene(cyc).phases] == ["leg_on_air", "pushing_stage"]


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["animate", "{tmp}"], "not a results directory"),
        (["animate", "{tmp}/missing"], "not a results directory"),
        (["animate", str(RESULTS / "leg_on_air"), "--view", "sideways"], "--view: unknown view"),
        (["animate", str(RESULTS / "leg_on_air"), "--out", "{tmp}/a.avi"], "--out"),
        (["animate", str(RESULTS / "leg_on_air"), "--fps", "0"], "--fps"),
        (["animate", str(RESULTS / "leg_on_air"), "--html", "{tmp}/v.txt"], "--html"),
        (["animate", str(RESULTS / "leg_on_air"), "--still", "{tmp}/s.jpg"], "--still"),
        (
            ["animate", str(RESULTS / "leg_on_air"), "--still", "{tmp}/s.png", "--at", "nan"],
            "--at",
        ),
        (
            ["animate", str(RESULTS / "leg_on_air"), "--still", "{tmp}/s.png", "--at", "1e6"],
            "--at",
        ),
    ],
)
def test_bad_input_exits_2_with_one_line(tmp_path: Path, capsys, args, needle) -> None:  # noqa: ANN001
    argv = [a.format(tmp=tmp_path) for a in args]
    code = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == EXIT_BAD_INPUT
    assert len(err) == 1 and needle in err[0], err
    assert not list(tmp_path.glob("*.gif")) and not list(tmp_path.glob(".tmp*"))


@pytest.mark.parametrize("name", ["leg_on_air", "pushing_stage"])
def test_shipped_results_carry_their_animation(name: str) -> None:
    d = RESULTS / name
    gif = d / "animation.gif"
    assert gif.stat().st_size < 3_000_000
    with Image.open(gif) as im:
        assert im.size[0] == 480 and im.n_frames > 20
    html = (d / "animation.html").read_text()
    assert "data-robot-rendered" in html and f"{name}: Kamambare I" in html
    # made from the saved result as it is now (re-animate after a re-solve): the last caption
    scene = load_scene(d)
    last = frame_schedule(scene, default_timing(scene))[-1]
    assert json.dumps(caption(scene, last))[1:-1].replace("/", "\\/") in html
    assert (d / "animation_frame.png").read_bytes()[:4] == b"\x89PNG"


def test_animate_command_with_viewer(small: Path, tmp_path: Path, capsys) -> None:  # noqa: ANN001
    argv = ["animate", str(small), "--out", str(tmp_path / "a.gif"), "--fps", "2", "--quiet"]
    extra = ["--html", str(tmp_path / "v.html"), "--still", str(tmp_path / "s.png"), "--at", "30"]
    assert main([*argv, "--view", "top", *extra]) == EXIT_OK
    out = capsys.readouterr().out.split()
    assert out == [str(tmp_path / n) for n in ("a.gif", "v.html", "s.png")]
    assert "plotly" in (tmp_path / "v.html").read_text()
    with Image.open(tmp_path / "s.png") as im:
        assert im.size[0] == 480


def test_cycle_animate_writes_the_cycle_animation(tmp_path: Path, monkeypatch, capsys) -> None:  # noqa: ANN001
    """``cycle --animate`` animates ``<out>/<cycle>/`` once the stages are solved (the solves
    are replaced by the shipped results here)."""
    import kamambare_ocp.cycle as cycle_mod

    def fake_run_cycle(path, out_dir, **_kw):  # noqa: ANN001, ANN202
        root = Path(out_dir) / "trot_cycle"
        stages = []
        for name in ("pushing_stage", "leg_on_air"):
            shutil.copytree(RESULTS / name, root / name)
            (root / name / "animation.gif").unlink()
            stages.append(
                {
                    "name": name,
                    "status": "Solve_Succeeded",
                    "objective_J": 1.0,
                    "directory": str(root / name),
                }
            )
        summary = {
            "name": "trot_cycle",
            "success": True,
            "stages": stages,
            "total_duration_s": 100.0,
            "energies_J": {"copper": 1.0},
        }
        (root / "cycle_summary.json").write_text(json.dumps(summary))
        return summary

    import kamambare_ocp.animate as animate_mod
    import kamambare_ocp.viewer as viewer_mod

    calls = []
    monkeypatch.setattr(cycle_mod, "run_cycle", fake_run_cycle)
    # the drawing of a cycle is tested above; here the wiring, without rendering 150 frames
    monkeypatch.setattr(animate_mod, "animate", lambda d, **kw: calls.append(("gif", d)) or d)
    monkeypatch.setattr(viewer_mod, "write_viewer", lambda d: calls.append(("html", d)) or d)
    cyc = str(ROOT / "problems" / "trot_cycle.yaml")
    assert main(["cycle", cyc, "--out", str(tmp_path), "--quiet", "--animate"]) == EXIT_OK
    root = tmp_path / "trot_cycle"
    assert calls == [("gif", root), ("html", root)]
    assert len(load_scene(root).phases) == 2

"""Climbs: the gait planner against the paper's hand-derived cycle, bad climb files, and a
small joint multi-phase solve (status, joins, limits, no worse than its sequential guess)."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from kamambare_ocp.cli import main
from kamambare_ocp.climb import measure_joins, run_climb
from kamambare_ocp.climb_spec import load_climb
from kamambare_ocp.gait import check_joins, plan_climb
from kamambare_ocp.paper_example import pushing_geometry, swing_footholds
from kamambare_ocp.spec import load_problem
from kamambare_ocp.stages.pushing_setup import derive_locked
from kamambare_ocp.stance import PlanarPose

ROOT = Path(__file__).resolve().parents[1]
CLIMB = ROOT / "problems" / "climb_wall.yaml"


@pytest.fixture(scope="module")
def plan2():
    return plan_climb(load_climb(CLIMB).with_cycles(2))


def test_planner_reproduces_the_paper_cycle(plan2) -> None:
    push, swing = plan2.phases[0].problem, plan2.phases[1].problem
    ref = load_problem(ROOT / "problems" / "pushing_stage.yaml").pushing_stage
    ps = push.pushing_stage
    for leg in (1, 3):
        assert ps.clinging[leg] == pytest.approx(ref.clinging[leg], abs=1e-9)
        assert ps.foothold_yaw_deg[leg] == pytest.approx(ref.foothold_yaw_deg[leg], abs=1e-9)
    for leg in (2, 4):
        assert ps.locked[leg] == pytest.approx(ref.locked[leg], abs=1e-12)
    assert ps.start == pytest.approx(ref.start) and ps.target == pytest.approx(ref.target)
    assert ps.start_yaw_deg == pytest.approx(ref.start_yaw_deg, abs=1e-9)
    assert ps.target_yaw_deg == pytest.approx(ref.target_yaw_deg, abs=1e-9)
    # the swing footholds of problems/leg_on_air.yaml, the platform where the push ends
    lg = swing.leg_on_air
    ref_sw = {
        s.leg: s for s in load_problem(ROOT / "problems" / "leg_on_air.yaml").leg_on_air.swing
    }
    for s in lg.swing:
        assert s.start == pytest.approx(ref_sw[s.leg].start, abs=1e-9)
        assert s.target == pytest.approx(ref_sw[s.leg].target, abs=1e-9)
        # the swing starts from exactly the pose the leg was locked in (lifted), not on the surface
        assert s.start_angles == ps.locked[s.leg]
    assert lg.platform.position == pytest.approx(ps.target)
    assert lg.platform.yaw_deg == ps.target_yaw_deg
    # every phase stays on the joint NLP's grid: no stage's own mesh refinement (the polish's)
    assert {ph.problem.transcription.mesh_tolerance for ph in plan2.phases} == {"off"}


def test_planner_against_hand_derivation(plan2) -> None:
    """Cycle 1 by hand: pushing_geometry, the chord rule and derive_locked; cycle 2 pushes on
    2-4 from where the swing landed."""
    rb = plan2.robot
    g = pushing_geometry(rb)
    pose1 = PlanarPose(np.array([0.392, 0.39, 0.231]), g.yaw_target)
    locked = derive_locked(rb, [1, 3], pose1.position, g.yaw_target, 0.05)
    push1, swing1, lift1, push2 = plan2.phases[:4]
    assert [p.kind for p in plan2.phases] == ["push", "swing", "lift", "push", "push", "swing"]
    # push 2 is split where its chart changes (a hip crosses its dead point): two halves
    assert [p.name for p in plan2.phases[3:5]] == ["c2_push_a", "c2_push_b"]
    for leg in (2, 4):
        a, b = swing_footholds(rb, leg, pose1)
        assert push1.end_angles[leg] == pytest.approx(locked[leg], abs=1e-12)
        assert push2.problem.pushing_stage.clinging[leg] == pytest.approx(b, abs=1e-12)
        # the tip of the locked leg is lift above the swing's start foothold
        sw = {s.leg: s for s in swing1.problem.leg_on_air.swing}[leg]
        assert sw.start == pytest.approx(a, abs=1e-12)
    assert sorted(push2.problem.pushing_stage.clinging) == [2, 4]
    assert sorted(push2.problem.pushing_stage.locked) == [1, 3]
    # the lift ends in the pose legs 1 and 3 ride in during push 2; theta4 is held in the air
    for leg in (1, 3):
        assert lift1.end_angles[leg] == pytest.approx(push2.start_angles[leg], abs=0)
        assert lift1.end_angles[leg][3] == lift1.start_angles[leg][3]
    assert check_joins(plan2.phases, 1e-9) < 1e-9
    assert plan2.height == pytest.approx(0.78)


def test_push_split_where_no_chart_covers(plan2) -> None:
    """Push 2 (legs 2-4) crosses both hips' dead points: no chart of the minimal coordinates
    reaches its target from its start (the stage refuses it, naming the field), so the
    planner splits it at rest where one hip has crossed and the other not yet; each half has
    a chart that reaches both its ends exactly."""
    from kamambare_ocp.coupler import CouplerCoordinates, choose_crank_leg, covers
    from kamambare_ocp.errors import InputError
    from kamambare_ocp.stages import make_stage
    from kamambare_ocp.stages.pushing_setup import setup_pushing

    a, b = plan2.phases[3].problem, plan2.phases[4].problem
    sb = b.pushing_stage
    whole = a.with_overrides(
        pushing_stage={"target": sb.target, "target_yaw_deg": sb.target_yaw_deg}
    )
    st = setup_pushing(whole)
    assert choose_crank_leg(st.chain, [st.q_start, st.q_target]) is None
    for leg in st.chain.legs:  # either chart lands on another assembly branch
        assert not covers(CouplerCoordinates(st.chain, st.q_start, leg), st.q_target)
    with pytest.raises(InputError) as err:
        make_stage(whole)
    assert err.value.field == "pushing_stage.target"
    assert a.pushing_stage.target == b.pushing_stage.start  # the halves meet at rest
    for half in (a, b):
        sh = setup_pushing(half)
        leg = choose_crank_leg(sh.chain, [sh.q_start, sh.q_target])
        assert leg is not None
        chart = CouplerCoordinates(sh.chain, sh.q_start, leg)
        assert covers(chart, sh.q_start) and covers(chart, sh.q_target)
    assert plan2.phases[3].duration + plan2.phases[4].duration == pytest.approx(40.0)


def test_lift_lands_on_its_planned_pose(plan2) -> None:
    """A lift ends in the pose it rides in next (its target_angles, 5 cm above the next
    foothold), so the replay's landing error is measured there: zero for a motion that ends in
    that pose (the planned joint angles), the lift height against the foothold itself."""
    from kamambare_ocp.replay.swing import swing_tips, tip_report

    lift = plan2.phases[2]
    assert lift.kind == "lift"
    pr = lift.problem
    rb = pr.resolved_robot()
    legs = [sw.leg for sw in pr.leg_on_air.swing]
    q = np.column_stack(
        [
            np.concatenate([getattr(lift, w)[k] for k in legs])
            for w in ("start_angles", "end_angles")
        ]
    )
    rep = tip_report(rb, pr, np.array([0.0, 1.0]), q, q)
    assert rep["landing_error"] < 1e-12
    tips = swing_tips(rb, pr, q[:, -1:])
    heights = [float(tips[k][2, 0]) for k in legs]
    assert heights == pytest.approx([0.05] * 2, abs=1e-9)  # the stride's lift above the surface
    for sw in pr.leg_on_air.swing:  # against the foothold: the lift height
        off = np.linalg.norm(tips[sw.leg][:, 0] - np.r_[sw.target, 0.0])
        assert off == pytest.approx(0.05, abs=1e-9)


def _write(tmp_path: Path, **changes) -> Path:
    data = yaml.safe_load(CLIMB.read_text())
    data.update(cycles=1)
    for k, v in changes.items():
        if isinstance(v, dict) and isinstance(data.get(k), dict):
            data[k] = {**data[k], **v}
        else:
            data[k] = v
    p = tmp_path / "climb.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


@pytest.mark.parametrize(
    ("changes", "expect"),
    [
        ({"cycles": None, "height": -1.0}, "height"),
        ({"stride": {"length": 0.9}}, "cycle 1"),
        ({"timing": {"average_speed": 0.5}}, "timing.average_speed"),
        ({"speed": 0.01}, "speed"),
        ({"joint": {"sign_widths": [0.01, -1.0]}}, "joint.sign_widths"),
        ({"timing": {"push": {"duration": 0.5, "min": 0.1, "max": 90.0}}}, "cycle 1"),
    ],
)
def test_bad_climb_files_exit_2(tmp_path: Path, capsys, changes, expect) -> None:
    code = main(["climb", str(_write(tmp_path, **changes)), "--out", str(tmp_path), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and expect in err and "Traceback" not in err
    assert not (tmp_path / "climb_wall").exists()


def test_joint_one_cycle_small(tmp_path: Path, capsys) -> None:
    """One cycle at N = 5: every phase converges, the joins hold, the limits hold, every phase
    is re-simulated, and the joint optimum is no worse than its sequential initial guess."""
    said: list[str] = []
    stale = tmp_path / "climb_wall.unverified"  # an earlier climb's phase and animation
    (stale / "c9_swing").mkdir(parents=True)
    (stale / "climb.gif").write_bytes(b"GIF89a")
    s = run_climb(_write(tmp_path, polish=None), tmp_path, cycles=1, nodes=5, log=said.append)
    assert not (stale / "c9_swing").exists() and not (stale / "climb.gif").exists()
    # the sequential swing solves first with the friction sign widened (then the robot's)
    assert any(m.startswith("  c1_swing: width 0.01 rad/s: Solve_Succeeded") for m in said)
    assert s["success"] and s["mode"] == "joint"
    assert all(e["status"] == "Solve_Succeeded" for e in s["stages"])
    assert all(e["status"] == "Solve_Succeeded" for e in s["sequential"]["phases"])
    assert s["joint"]["status"] == "Solve_Succeeded"
    # the continuation in the friction sign's width: the file's widths, then the robot's own
    widths = [r["sign_width"] for r in s["joint"]["rounds"]]
    assert widths == [0.01, 0.001] and all(r["success"] for r in s["joint"]["rounds"])
    assert s["joint"]["iterations"] == sum(r["iterations"] for r in s["joint"]["rounds"])
    assert s["objective_J"] <= s["sequential"]["objective_J"]
    # the joint NLP's objective (phases on the normalised time, integrands times T_k) equals
    # the phases' energies by their own stages' quadrature on their optimal durations
    assert s["joint"]["objective_J"] == pytest.approx(s["objective_J"], rel=1e-9)
    assert s["joins"]["max_jump"] < 1e-8 and s["joins"]["max_rate_at_grip_change"] < 1e-8
    assert s["limits_held"] and s["every_phase_resimulated"]
    assert sum(s["durations_s"]) == pytest.approx(s["total_time_s"], rel=1e-9)
    for e, b in zip(s["durations_s"], (p["duration_bounds_s"] for p in s["stages"]), strict=True):
        assert b[0] - 1e-6 <= e <= b[1] + 1e-6
    # N = 5: the open-loop replays drift beyond verify's tolerances, so the climb is written as
    # unverified (never as climb_wall), with the reasons per phase, and verify agrees
    assert not s["every_phase_verified"]
    assert all(any("drift" in f for f in e["verify_failures"]) for e in s["stages"])
    assert not (tmp_path / "climb_wall").exists()
    root = tmp_path / "climb_wall.unverified"
    assert s["directory"] == str(root)
    # the saved phases are ordinary stage results: verify works on the climb (every phase)
    saved = json.loads((root / "climb_summary.json").read_text())
    assert [st["name"] for st in saved["stages"]] == ["c1_push", "c1_swing"]
    capsys.readouterr()
    assert main(["verify", str(root)]) == 4
    report = json.loads(capsys.readouterr().out)
    assert set(report) == {"c1_push", "c1_swing"}

    def kinds(fails: list[str]) -> set[str]:
        return {re.sub(r"-?[0-9][0-9.e+-]*", "#", f) for f in fails}

    for e in s["stages"]:  # the summary's replay failures are among verify's own
        assert kinds(e["verify_failures"]) <= kinds(report[e["name"]]["failures"])
    swing = report["c1_swing"]["poses"]  # the lifted start is the start the problem asks for
    assert swing["start_tip_error_m"] < 1e-9 and swing["gripper_angle_error_rad"] < 1e-12
    # each saved phase joins the next one as the summary says (independent of the solver)
    from kamambare_ocp.results import StageResult

    res = [StageResult.load(root / n) for n in ("c1_push", "c1_swing")]
    assert measure_joins(res)["max_jump"] < 1e-8
    assert math.isclose(res[0].summary["problem"]["horizon"]["duration"], s["durations_s"][0])


def test_joint_keeps_the_holding_grippers_in_their_envelope() -> None:
    """One cycle at N = 4: the joint optimum of the file's robot, checked against the swing
    with its peel moment limited to 1 % above what its holding grippers need with the legs at
    rest at either end, leaves that envelope on the way (the check of swing_grip_pass), so the
    joint NLP is solved again with the swing's envelope rows; its optimum then keeps every
    holding gripper within the limit at every point, as the stand-alone swing does."""
    from kamambare_ocp.climb import (
        _grip_pass,
        _width_continuation,
        grip_overuse,
        phase_solution,
        solve_sequential,
    )
    from kamambare_ocp.climb_spec import JointSolve
    from kamambare_ocp.gait import sequential_phases
    from kamambare_ocp.grip import envelope_use
    from kamambare_ocp.robot import Grip
    from kamambare_ocp.stages import make_stage
    from kamambare_ocp.stages.swing_grip import swing_base_wrench_values

    spec = load_climb(CLIMB).with_cycles(1)
    spec = spec.model_copy(update={"nodes": 4, "joint": JointSolve(sign_widths=())})
    plan = plan_climb(spec)
    problems = sequential_phases(plan)
    seq, _ = solve_sequential(problems, lambda _m: None)
    sol, nlp, rounds = _width_continuation(plan, problems, seq, lambda _m: None)
    assert sol.success and rounds[0]["grip_rows"] == []  # no swing needed them
    k = [pr.stage for pr in problems].index("leg_on_air")
    st = make_stage(problems[k])
    hr, need = st.holding, 0.0
    for attr in ("q_start", "q_target"):
        q = np.concatenate([getattr(lm, attr) for lm in st.setup.legs])[:, None]
        z = np.zeros_like(q)
        for w in hr.wrenches(swing_base_wrench_values(hr, st.model, q, z, z)).values():
            need = max(need, float(envelope_use(Grip(), w)["peel"][0]))
    tight = list(problems)
    grip = {"peel_moment": 1.01 * 50.0 * need, "safety_factor": 1.0}
    tight[k] = problems[k].with_overrides(robot={"grip": grip})
    assert grip_overuse(nlp, sol, tight) == [k]
    sol, nlp = _grip_pass(plan, tight, nlp, sol, rounds, lambda _m: None)
    assert sol.success and rounds[-1]["grip_rows"] == [k] and nlp.grip == {k}
    assert grip_overuse(nlp, sol, tight) == []
    T = nlp.durations(sol)[k]
    swing = make_stage(tight[k].with_overrides(horizon={"duration": T}))
    cols = swing.columns(phase_solution(nlp, sol, k, swing))
    for leg in hr.legs:
        assert cols[f"leg{leg}_grip_peel"].max() <= 1 + 1e-6


def test_polish_solves_each_phase_alone_on_its_own_mesh() -> None:
    """One cycle's phases on other durations than planned, polished at 8 intervals (the
    suite sets KAMAMBARE_OCP_REFINE=0: no refinement): the push on a mesh graded from 0.5 s at
    both ends, the swing with the stand-alone swing's Coulomb friction modes; both converge on
    their durations and are re-simulated, and the joins stay exact (the planned end poses are
    the phases' boundary conditions)."""
    from kamambare_ocp.climb_nlp import problems_with_durations
    from kamambare_ocp.climb_polish import graded_mesh, polish_phases
    from kamambare_ocp.climb_spec import Polish
    from kamambare_ocp.gait import sequential_phases

    spec = load_climb(CLIMB).with_cycles(1).model_copy(update={"nodes": 5})
    problems = problems_with_durations(sequential_phases(plan_climb(spec)), [30.0, 70.0])
    h = np.diff(graded_mesh(8, 30.0, 0.5, 3.0)) * 30.0
    assert h == pytest.approx([0.5, 1.5, 4.5, 8.5, 8.5, 4.5, 1.5, 0.5])
    res, info = polish_phases(problems, Polish(nodes=8, h0=0.5, ratio=3.0), lambda _m: None)
    assert all(r.success for r in res) and [p["intervals"] for p in info] == [8, 8]
    assert res[0].solution.grid.lengths == pytest.approx(h)
    assert res[1].solution.stats["friction"] == "coulomb"
    assert [r.problem.horizon.duration for r in res] == [30.0, 70.0]
    assert all(e["failed_at"] is None for e in (r.summary["verification"] for r in res))
    assert measure_joins(res)["max_jump"] < 1e-8


def test_shipped_climb() -> None:
    """results/climb_wall (one run of ``kamambare-ocp climb problems/climb_wall.yaml``): at
    least 3 cycles, every phase Solve_Succeeded within its limits and re-simulated, the joins
    continuous, the joint optimum no worse than the sequential solve; the animation's scene
    plays its phases in the summary's order."""
    from kamambare_ocp.results import StageResult
    from kamambare_ocp.scene import load_scene

    root = ROOT / "results" / "climb_wall"
    s = json.loads((root / "climb_summary.json").read_text())
    assert s["success"] and s["mode"] == "joint" and s["cycles"] >= 3
    assert s["height_m"] == pytest.approx(1.17)
    assert all(e["status"] == "Solve_Succeeded" for e in s["stages"])
    assert s["joint"]["status"] == "Solve_Succeeded"
    assert s["joins_continuous"] and s["joins"]["max_jump"] <= 1e-8
    assert s["limits_held"] and s["every_phase_resimulated"]
    assert s["objective_J"] <= s["sequential"]["objective_J"]
    names = [e["name"] for e in s["stages"]]
    res = [StageResult.load(root / n) for n in names]
    assert measure_joins(res)["max_jump"] <= 1e-8  # from the saved trajectories themselves
    assert sum(r.summary["objective"] for r in res) == pytest.approx(s["objective_J"], rel=1e-9)
    assert [p.name for p in load_scene(root).phases] == names
    # polished; every phase passes verify's open-loop replay but the unstable half of push 2,
    # which passes in closed loop (labelled so)
    from kamambare_ocp.closed_loop_verification import CLOSED_LOOP, OPEN_LOOP

    assert s["polish"]["used"] and s["every_phase_verified"]
    assert s["phases_verified_in_closed_loop"] == ["c2_push_b"]
    by = {e["name"]: e["verified_by"] for e in s["stages"]}
    assert by.pop("c2_push_b") == CLOSED_LOOP and set(by.values()) == {OPEN_LOOP}


def test_shipped_climb_unstable_push_verified_in_closed_loop() -> None:
    """verify's own check of the shipped c2_push_b: its open-loop replay fails (unstable: the
    flow amplifies more than 10 times, the one-step defects within tolerance), its closed-loop
    execution tracks within 10 mrad and lands within 1 mm."""
    from kamambare_ocp.closed_loop_verification import CLOSED_LOOP, phase_verification
    from kamambare_ocp.results import StageResult, verify_result
    from kamambare_ocp.verification import Tolerances

    d = ROOT / "results" / "climb_wall" / "c2_push_b"
    rep = verify_result(d)  # verify's report: the closed-loop verdict included
    assert rep["verified_by"] == CLOSED_LOOP and rep["failures"] == [] and rep["passed"]
    assert rep["open_loop_failures"] and rep["resimulation"]["max_amplification"] > 10
    assert rep["open_loop_amplification"] == rep["resimulation"]["max_amplification"]
    res = StageResult.load(d)
    v = phase_verification(rep, res.summary, res.columns, Tolerances())
    assert v["verified_by"] == CLOSED_LOOP and v["failures"] == []
    assert v["open_loop_failures"] == rep["open_loop_failures"]
    cl = v["closed_loop"]
    assert cl["failed_at"] is None and cl["within_current_limit"]
    assert cl["max_tracking_error_rad"] <= 1e-2 and cl["landing_error_m"] <= 1e-3
    assert cl == rep["closed_loop"]


def test_closed_loop_verification_only_for_open_loop_unstable_pushes(monkeypatch) -> None:
    """A push whose open-loop replay fails is verified in closed loop only when its one-step
    defects are within verify's tolerances and its flow amplifies at least 10 times; every
    other failure (a stable drift, large defects, a swing, a failed pose or checksum, a failed
    closed loop) stays a failure, and the open-loop failures are always reported."""
    from kamambare_ocp import closed_loop_verification as ccl
    from kamambare_ocp.verification import Tolerances

    calls: list[int] = []
    cl_fails: list[str] = []

    def fake(summary, columns, tol):  # noqa: ANN001, ANN202
        calls.append(1)
        return {"max_tracking_error_rad": 4e-4, "landing_error_m": 2e-7, "failures": cl_fails}

    monkeypatch.setattr(ccl, "closed_loop_report", fake)
    tol, push = Tolerances(), {"stage": "pushing_stage"}
    sim = {"failed_at": None, "max_joint_drift": 2.1, "landing_error": 0.44}
    sim.update(max_defect_joint=2e-3, max_defect_platform=3e-4, max_amplification=167.0)
    ok = {"checksum": {"match": True}}

    def check(s: dict, summary: dict = push, report: dict = ok) -> dict:
        return ccl.phase_verification({**report, "resimulation": s}, summary, {}, tol)

    v = check(sim)
    assert v["verified_by"] == ccl.CLOSED_LOOP and v["failures"] == [] and len(calls) == 1
    assert any("joint drift" in f for f in v["open_loop_failures"])
    for bad in ({"max_amplification": 1.5}, {"max_defect_joint": 0.02},
                {"max_defect_platform": 2e-3}, {"failed_at": 3.0}):  # fmt: skip
        assert check({**sim, **bad})["verified_by"] is None and len(calls) == 1
    assert check(sim, {"stage": "leg_on_air"})["failures"] and len(calls) == 1
    assert check(sim, report={"checksum": {"match": False, "reason": "x"}})["failures"]
    assert len(calls) == 1
    cl_fails.append("closed-loop landing error 2 mm exceeds 1 mm")
    v = check(sim)
    assert (
        v["verified_by"] is None and "closed-loop landing error 2 mm exceeds 1 mm" in v["failures"]
    )
    assert any("joint drift" in f for f in v["failures"])
    clean = {**sim, "max_joint_drift": 1e-3, "landing_error": 1e-4}
    assert check(clean)["verified_by"] == ccl.OPEN_LOOP and len(calls) == 2


def test_climb_written_in_one_step(tmp_path: Path) -> None:
    """A climb replaces the earlier one whole (nothing of it stays) and removes a stale
    ``.unverified`` one; an interrupt while it is written leaves the earlier climb as it was."""
    import kamambare_ocp.climb as climb
    from kamambare_ocp.results import StageResult

    shipped = ROOT / "results" / "climb_wall"
    phase = StageResult.load(shipped / "c1_push")
    root = tmp_path / "climb_wall"
    (root / "c9_swing").mkdir(parents=True)
    (root / "climb_summary.json").write_text('{"old": true}')
    (tmp_path / "climb_wall.unverified").mkdir()

    def interrupted(*_a):
        raise KeyboardInterrupt

    summary = {"name": "climb_wall", "success": True}
    with pytest.raises(KeyboardInterrupt):
        climb._write(root, summary, [phase], [], None, interrupted, lambda _m: None)
    assert json.loads((root / "climb_summary.json").read_text()) == {"old": True}
    assert (root / "c9_swing").is_dir() and not (root / "c1_push").exists()
    assert not list(tmp_path.glob(".tmp-*"))
    climb._write(root, summary, [phase], [], None, None, lambda _m: None)
    assert sorted(p.name for p in root.iterdir() if not p.name.startswith(".")) == [
        "c1_push",
        "climb_summary.json",
    ]
    assert json.loads((root / "climb_summary.json").read_text()) == summary
    assert (
        StageResult.load(root / "c1_push").summary["trajectory_sha256"]
        == (phase.summary["trajectory_sha256"])
    )
    assert not (tmp_path / "climb_wall.unverified").exists()


def test_limits_held_include_the_holding_grippers_envelope() -> None:
    """A phase whose holding grippers leave their envelope does not hold its limits (a joint
    climb's pushes have no envelope rows, so the climb's check is what catches them)."""
    import kamambare_ocp.climb as climb
    from kamambare_ocp.results import StageResult

    res = StageResult.load(ROOT / "results" / "climb_wall" / "c2_push_b")
    entry = climb.phase_entry(res, "push", 2, (10.0, 60.0))
    assert entry["grip_holds"] is True and entry["grip_max_use"] <= entry["grip_allowed_use"]
    assert climb._limits_held([entry])
    assert not climb._limits_held([{**entry, "grip_holds": False}])
    assert climb._limits_held([{**entry, "grip_holds": None}])  # no holding grippers


def test_closed_loop_verification_of_a_swing(monkeypatch) -> None:
    """A swing whose open-loop replay fails qualifies for the closed-loop check when its
    one-step defects are within tolerance and its drift is at least 10 times their sum
    (``drift_amplification``); the one-step figures are computed only then."""
    import kamambare_ocp.replay.swing as rs
    from kamambare_ocp import closed_loop_verification as ccl
    from kamambare_ocp.results import StageResult
    from kamambare_ocp.verification import Tolerances

    res = StageResult.load(ROOT / "results" / "leg_on_air")
    one_step = {"max_defect_joint": 1.8e-4, "max_defect_tip": 5.8e-5, "drift_amplification": 27.0}
    calls: list[float] = []

    def fake_one_step(problem, robot, columns, drift):  # noqa: ANN001, ANN202
        calls.append(drift)
        return dict(one_step)

    monkeypatch.setattr(rs, "swing_one_step", fake_one_step)
    monkeypatch.setattr(
        ccl, "closed_loop_report", lambda s, c, t: {"max_tracking_error_rad": 4e-4,
                                                    "landing_error_m": 3e-6, "failures": []}
    )  # fmt: skip
    sim = {"failed_at": None, "max_tip_drift": 6.4e-3, "landing_error": 6.4e-3}
    report = {"resimulation": sim, "checksum": {"match": True}}

    def check() -> dict:
        return ccl.phase_verification(report, res.summary, res.columns, Tolerances())

    v = check()
    assert v["verified_by"] == ccl.CLOSED_LOOP and v["failures"] == [] and calls == [6.4e-3]
    assert v["open_loop_amplification"] == 27.0
    assert v["one_step_defects"] == {"max_defect_joint": 1.8e-4, "max_defect_tip": 5.8e-5}
    for bad in ({"drift_amplification": 3.0}, {"max_defect_tip": 2e-3},
                {"max_defect_joint": 0.02}):  # fmt: skip
        one_step.update(bad)
        assert check()["verified_by"] is None and check()["failures"]
        one_step.update(max_defect_joint=1.8e-4, max_defect_tip=5.8e-5, drift_amplification=27.0)
    report["resimulation"] = {"failed_at": None, "max_tip_drift": 2e-4, "landing_error": 2e-4}
    calls.clear()
    assert check()["verified_by"] == ccl.OPEN_LOOP and calls == []  # passes open loop

"""The basic trot cycle of Fig. 13: the pushing stage, then the swing of the other diagonal pair.

A cycle file lists stage problem files (paths relative to the cycle file).  Before anything is
solved, consecutive stages are checked to join up: the platform pose at the end of a pushing
stage is where the next swing holds it, the clinging footholds are the same, and the legs that
rode locked are the ones that swing (each starts its swing from exactly the pose it was locked
in: :func:`join_riding_legs`), and every stage's NLP is built and its limits checked, so
that a bad later stage is refused (exit 2) before the first one is solved.  Each stage is then
solved, verified and saved under ``<out>/<cycle name>/<stage name>/`` (as ``solve`` does) and
``cycle_summary.json`` adds the stages up (written atomically; replaced only with ``force``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from contextlib import ExitStack, nullcontext
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from . import atomic
from .errors import InputError
from .robot import format_validation_error
from .solve_ahead import collected, inherited, stop_ahead, submit_ahead
from .spec import Problem, check_file_kind, load_problem, read_yaml
from .strict import Name
from .verification import Tolerances

if TYPE_CHECKING:
    from .results import PendingSave

JOIN_TOL = 1e-6  # m, rad
SUMMARY_NAME = "cycle_summary.json"


class CycleSpec(BaseModel):
    """A cycle file."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    name: Name
    description: str = ""
    stages: tuple[str, ...] = Field(min_length=1)


def load_cycle(path: str | Path) -> tuple[CycleSpec, list[Problem]]:
    """Read a cycle file and its stage problems; check that the stages join up."""
    p = Path(path)
    data = read_yaml(p)
    check_file_kind(data, p, "cycle")
    try:
        spec = CycleSpec.model_validate(data)
    except ValidationError as exc:
        raise format_validation_error(exc) from None
    problems = [load_problem(p.parent / s) for s in spec.stages]
    names = [pr.name for pr in problems]
    for k, n in enumerate(names):
        if n in names[:k] or n == SUMMARY_NAME:
            raise InputError(f"stages.{k + 1}", f"stage name {n!r} is used twice in the cycle")
    for k in range(len(problems) - 1):
        check_join(problems[k], problems[k + 1], f"stages.{k + 1}")
        problems[k + 1] = join_riding_legs(problems[k], problems[k + 1], f"stages.{k + 2}")
    return spec, problems


def join_riding_legs(a: Problem, b: Problem, field: str) -> Problem:
    """Stage ``b`` with every leg that rode locked through the push ``a`` starting its swing
    from that locked pose (theta1..theta4, rad): the cycle is continuous in every joint angle,
    and the swing lifts the leg from the surface only where the push set it down.

    A swing leg that gives its own ``start_angles`` must give the locked pose (to
    :data:`JOIN_TOL`); otherwise :class:`InputError` names ``field``.  Other stage pairs are
    returned unchanged.
    """
    if not (a.stage == "pushing_stage" and b.stage == "leg_on_air"):
        return b
    from .stages.pushing_setup import setup_pushing

    locked = setup_pushing(a).locked
    lg = b.leg_on_air
    assert lg is not None
    legs, phi = [], math.radians(lg.gripper_angle_deg)
    for k, sw in enumerate(lg.swing):
        q = np.asarray(locked[sw.leg], float)
        if abs(q[3] - phi) > JOIN_TOL:
            raise InputError(
                f"{field}: leg_on_air.gripper_angle_deg",
                f"leg {sw.leg} rides with theta4 = {q[3]:.6g} rad, the swing holds "
                f"{lg.gripper_angle_deg} deg (theta4 is held in the air)",
            )
        if sw.start_angles is not None and not np.allclose(sw.start_angles, q, atol=JOIN_TOL):
            raise InputError(
                f"{field}: leg_on_air.swing.{k + 1}.start_angles",
                f"leg {sw.leg} rides locked at {np.round(q, 6).tolist()} rad but starts its "
                f"swing at {list(sw.start_angles)}",
            )
        legs.append({**sw.model_dump(mode="python"), "start_angles": tuple(map(float, q))})
    return b.with_overrides(leg_on_air={"swing": legs})


def check_join(a: Problem, b: Problem, field: str) -> None:
    """Raise :class:`InputError` if stage ``b`` does not start where stage ``a`` ends."""
    if a.stage == "pushing_stage" and b.stage == "leg_on_air":
        ps, lg = a.pushing_stage, b.leg_on_air
        assert ps is not None and lg is not None
        if not np.allclose(ps.target, lg.platform.position, atol=JOIN_TOL):
            raise InputError(
                field,
                f"the swing holds the platform at {lg.platform.position}, "
                f"the push ends at {ps.target}",
            )
        yaw = getattr(ps, "target_yaw_deg", None)
        if yaw is not None and abs(yaw - lg.platform.yaw_deg) > math.degrees(JOIN_TOL):
            raise InputError(
                field,
                f"platform yaw {lg.platform.yaw_deg} deg in the swing, "
                f"{yaw} deg at the end of the push",
            )
        for leg, foot in ps.clinging.items():
            if leg not in lg.clinging or not np.allclose(foot, lg.clinging[leg], atol=JOIN_TOL):
                raise InputError(
                    field, f"leg {leg} clings at {foot} in the push but not in the swing"
                )
        swinging = {s.leg for s in lg.swing}
        riding = {1, 2, 3, 4} - set(ps.clinging)
        if swinging != riding:
            raise InputError(
                field, f"legs {sorted(riding)} ride during the push, legs {sorted(swinging)} swing"
            )
    elif a.stage == b.stage:
        raise InputError(field, f"two {a.stage} stages in a row")


def run_cycle(
    path: str | Path,
    out_dir: str | Path,
    *,
    overrides: dict[str, Any] | None = None,
    force: bool = False,
    tolerance: Tolerances | None = None,
    log: Callable[[str], None] | None = None,
    render: Callable[..., Any] | None = None,
    parallel: bool = True,
) -> dict[str, Any]:
    """Solve every stage of a cycle and write the cycle summary; returns it.

    Everything is checked before the first solve: the files, the joins, every stage's NLP and
    limits, the output root, and that no result (nor ``cycle_summary.json``) would be replaced
    without ``force``.  ``tolerance``: the acceptance of ``solve`` for every stage, ``verify``'s
    checks at those tolerances (None: not verified).  ``render`` adds each stage's figures
    (:func:`kamambare_ocp.results.save_result`).  The cycle stops at the first stage that fails
    or fails the verification: the stages after it are neither saved nor counted.
    ``parallel``: the stages after the first are solved on worker processes while this one
    solves the first (they are independent problems: the joins are checked above); their
    results, what they printed and logged, come back in order.  False: one after the other.
    """
    from .results import begin_save, build_checked, keep_pending, solve_problem

    spec, problems = load_cycle(path)
    if overrides:
        problems = [pr.with_overrides(**overrides) for pr in problems]
    root = atomic.inside(atomic.check_out(Path(out_dir)), spec.name, "name")
    for name in [pr.name for pr in problems] + [SUMMARY_NAME]:
        if atomic.inside(root, name).exists() and not force:
            raise InputError(str(root / name), "a result already exists; use --force to replace it")
    built = [build_checked(pr) for pr in problems]
    atomic.prepare_out(root)
    save = {"force": force, "render": render, "tolerance": tolerance, "log": log}
    ahead = parallel and len(problems) > 1
    with (
        atomic.name_lock(root, SUMMARY_NAME),
        inherited(built) as keys,
        _workers(render, tolerance, ahead) as workers,
    ):
        pending, locks, later = [], ExitStack(), []
        try:
            for pr in problems:
                locks.enter_context(atomic.name_lock(root, pr.name))
            if ahead:
                later = submit_ahead(workers, problems[1:], keys[1:])
            for k, (pr, b) in enumerate(zip(problems, built, strict=True)):
                if k == 0 or not later:
                    res = solve_problem(pr, verify=False, log=log, built=b)
                else:
                    if log is not None:
                        log(f"waiting for {pr.name}, solving on a worker meanwhile")
                    res = collected(later[k - 1], log)
                pending.append(begin_save(res, root, workers=workers, **save))
                if not res.success:
                    break
            stages, energies, ok = _finish_stages(problems, pending)
        except BaseException:  # the stages solved before the stop are kept, as they were
            stop_ahead(later, workers)
            keep_pending(pending, log or (lambda _m: None), chained=True)
            raise
        finally:
            stop_ahead(later, workers)
            for p in pending:
                p.discard()
            locks.close()
        summary = _cycle_summary(spec, problems, stages, energies, ok)
        atomic.write_text(root / SUMMARY_NAME, json.dumps(summary, indent=2) + "\n")
    return summary


def _workers(render: Callable[..., Any] | None, tolerance: Tolerances | None, ahead: bool) -> Any:
    """Two workers, forked from this process (after the stages were built, before the first
    solve), that solve the later stages (``ahead``) and verify and draw each stage while the
    next one solves (none when there is nothing to do on them)."""
    from .results import save_workers

    if render is None and tolerance is None and not ahead:
        return nullcontext(None)
    return save_workers(fork=True)


def _finish_stages(
    problems: list[Problem], pending: list[PendingSave]
) -> tuple[list[dict[str, Any]], dict[str, float], bool]:
    """Swap the stages' directories into place in order, up to the first that failed or
    failed the verification (the stages after it are dropped, as if never solved)."""
    stages: list[dict[str, Any]] = []
    energies: dict[str, float] = {}
    for pr, p in zip(problems, pending, strict=False):
        where = p.finish()
        stages.append(_stage_entry(pr, p.result.summary, where))
        for k, v in p.result.summary["energies_J"].items():
            energies[k] = energies.get(k, 0.0) + float(v)
        if where.name != pr.name:
            return stages, energies, False
    return stages, energies, len(pending) == len(problems)


def _stage_entry(pr: Problem, s: dict[str, Any], where: Path) -> dict[str, Any]:
    acc = s.get("acceptance") or {}
    return {
        "name": pr.name,
        "stage": pr.stage,
        "success": s["success"],
        "verified": acc.get("accepted"),
        "status": s["status"],
        "duration_s": pr.horizon.duration,
        "objective_J": s["objective"],
        "directory": str(where),
    }


def _cycle_summary(
    spec: CycleSpec,
    problems: list[Problem],
    stages: list[dict[str, Any]],
    energies: dict[str, float],
    ok: bool,
) -> dict[str, Any]:
    disp = None
    push = next((pr for pr in problems if pr.stage == "pushing_stage"), None)
    if push is not None and push.pushing_stage is not None:
        disp = float(
            np.linalg.norm(np.subtract(push.pushing_stage.target, push.pushing_stage.start))
        )
    total_t = sum(st["duration_s"] for st in stages)
    return {
        "name": spec.name,
        "success": ok,
        "stages": stages,
        "total_duration_s": total_t,
        "platform_displacement_m": disp,
        "average_speed_over_cycle_m_s": disp / total_t if disp and total_t else None,
        "energies_J": energies,
    }


__all__ = ["CycleSpec", "check_join", "load_cycle", "run_cycle"]

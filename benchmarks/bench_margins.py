"""What the gripper envelope and the OCP margins cost, in joules, on the paper's two cases.

Each case is solved (``results.solve_problem``, no verification) as the problem file says and
with one margin; one row per case: copper loss (J), its increase over the nominal case of the
same stage (J and %), the largest share of a gripper's envelope used, Ipopt's status,
iterations and the solve time.  Every solve is capped by ``--max-wall`` (s, per round).

Cases (``--cases``):

* ``swing``, ``swing_friction_use``: problems/leg_on_air.yaml, nominal and
  ``margins.friction_use: 0.5`` (Coulomb friction modes, the swing's default);
* ``swing_clearance``: ``margins.gripper_clearance: 0.02`` m;
* ``push``, ``push_friction_use``: problems/pushing_stage.yaml (the exact Coulomb law's chain
  modes, the default), nominal and ``margins.friction_use: 0.5``;
* ``push_tight_grip``: problems/pushing_stage.yaml with the envelope
  ``robot.grip: {peel_moment: 10, safety_factor: 1}`` (the nominal optimum needs about 25 N m,
  the chain at rest 7.97 N m);
* ``push_coulomb``, ``push_coulomb_friction_use``: the pushing stage with set-valued Coulomb
  friction (``strategy.friction: coulomb``, full coordinates), nominal and
  ``margins.friction_use: 0.5`` (smooth friction has no stiction to limit).

Usage::

    python benchmarks/bench_margins.py                       # paper size, N = 100 (minutes)
    python benchmarks/bench_margins.py --nodes 10 --cases push push_tight_grip
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from kamambare_ocp.results import solve_problem
from kamambare_ocp.spec import load_problem

ROOT = Path(__file__).resolve().parents[1]
COULOMB = {"strategy": {"friction": "coulomb"}, "pushing_stage": {"coordinates": "full"}}
CASES: dict[str, tuple[str, str | None, dict]] = {
    "swing": ("leg_on_air.yaml", None, {}),
    "swing_friction_use": ("leg_on_air.yaml", "swing", {"margins": {"friction_use": 0.5}}),
    "swing_clearance": ("leg_on_air.yaml", "swing", {"margins": {"gripper_clearance": 0.02}}),
    "push": ("pushing_stage.yaml", None, {}),
    "push_friction_use": ("pushing_stage.yaml", "push", {"margins": {"friction_use": 0.5}}),
    "push_tight_grip": (
        "pushing_stage.yaml",
        "push",
        {"robot": {"grip": {"peel_moment": 10.0, "safety_factor": 1.0}}},
    ),
    "push_coulomb": ("pushing_stage.yaml", None, COULOMB),
    "push_coulomb_friction_use": (
        "pushing_stage.yaml",
        "push_coulomb",
        {**COULOMB, "margins": {"friction_use": 0.5}},
    ),
}


def run_case(name: str, nodes: int, max_wall: float) -> dict:
    """Solve one case; its row of the table."""
    file, _, extra = CASES[name]
    p = load_problem(ROOT / "problems" / file)
    p = p.with_overrides(
        horizon={"nodes": nodes}, solver={"print_level": 0, "max_wall_time": max_wall}, **extra
    )
    t0 = time.perf_counter()
    res = solve_problem(p, verify=False)
    s = res.summary
    grip = s.get("grip") or {}
    return {
        "case": name,
        "copper_J": s["energies_J"]["copper"],
        "grip_use": grip.get("max_use", float("nan")),
        "status": s["status"],
        "iterations": s["iterations"],
        "time_s": time.perf_counter() - t0,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=100)
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--max-wall", type=float, default=1800.0)
    a = ap.parse_args()
    rows: dict[str, dict] = {}
    print(f"N = {a.nodes}")
    print(f"{'case':<28}{'copper J':>11}{'+J':>9}{'+%':>7}{'grip use':>10}  status")
    for name in a.cases:
        r = rows[name] = run_case(name, a.nodes, a.max_wall)
        ref = rows.get(CASES[name][1] or "")
        dj = r["copper_J"] - ref["copper_J"] if ref else 0.0
        pc = 100 * dj / ref["copper_J"] if ref else 0.0
        print(
            f"{name:<28}{r['copper_J']:>11.4f}{dj:>9.3f}{pc:>7.1f}{r['grip_use']:>10.3f}  "
            f"{r['status']} ({r['iterations']} it, {r['time_s']:.0f} s)",
            flush=True,
        )


if __name__ == "__main__":
    main()

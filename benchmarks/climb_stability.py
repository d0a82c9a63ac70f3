"""Why a push of a climb is open-loop stable or not: one row per push of a saved climb.

Reads ``results/climb_wall`` (or the directory given) and prints, per push, from the saved
trajectory and its saved re-simulation (no solve):

* ``sides``: the clinging footholds at the start on the ``same`` or ``opposite`` sides of the
  line through the two clinging hips (the platform diagonal).  With both on the same side the
  platform cannot pass between them (cross the segment joining them, as every push of a stride
  does) unless a hip's foothold crosses that line, i.e. the hip angle theta1 passes 0 or 180 deg
  (its dead point); ``crossings``: how often the saved theta1 of each clinging leg does;
* ``hold``: the platform during the longest stretch with every joint rate below 0.01 rad/s
  (the energy optimum's wait) against the two footholds along the climbing direction y:
  ``above`` both (the four-bar stands on its legs), ``between``, ``below`` (it hangs);
* ``grow``, ``unstable s``, ``amp``: the open-loop chain's largest growth rate (1/s), the time
  with a positive one, and the amplification of the linearised flow (``replay.pushing``);
* ``verify``: how the climb verified the phase (``verified_by``, ``climb_summary.json``).

Usage::

    python benchmarks/climb_stability.py [results/climb_wall]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from kamambare_ocp.results import StageResult

ROOT = Path(__file__).resolve().parents[1]


def _longest_hold(cols: dict[str, np.ndarray], legs: list[int]) -> slice:
    rates = np.array([np.abs(cols[f"leg{k}_theta{j}_rate"]) for k in legs for j in (1, 2, 3, 4)])
    still = rates.max(axis=0) < 1e-2
    best, start = (0, 0), None
    for i, s in enumerate(np.r_[still, False]):
        if s and start is None:
            start = i
        elif not s and start is not None:
            best = max(best, (i - start, start))
            start = None
    return slice(best[1], best[1] + best[0])


def row(root: Path, entry: dict, feet: dict[int, np.ndarray]) -> str:
    res = StageResult.load(root / entry["directory"])
    c, v = res.columns, res.summary["verification"]
    legs = sorted(res.problem.pushing_stage.clinging)
    th = {k: c[f"leg{k}_theta1"] for k in legs}
    s0 = np.sin(th[legs[0]][0]) * np.sin(th[legs[1]][0])
    sides = "same" if s0 < 0 else "opposite"
    cross = [int(np.sum(np.diff(np.sign(np.sin(th[k]))) != 0)) for k in legs]
    h = _longest_hold(c, legs)
    ys = sorted(float(feet[k][1]) for k in legs)
    if h.stop > h.start:
        y = float(np.mean(c["platform_y"][h]))
        where = "above" if y > ys[1] else ("below" if y < ys[0] else "between")
        hold = f"{c['time'][h.stop - 1] - c['time'][h.start]:.1f} s at y {y:.3f} m: {where}"
    else:
        hold = "none"
    return (
        f"| {entry['name']} | {legs[0]}-{legs[1]} | {ys[0]:.3f}, {ys[1]:.3f} | {sides} "
        f"| {cross[0]}, {cross[1]} | {hold} | {v['max_growth_rate']:.3g} "
        f"| {v['unstable_duration']:.3g} | {v['max_amplification']:.3g} "
        f"| {entry.get('verified_by') or '; '.join(entry.get('verify_failures', ['-']))} |"
    )


def main() -> None:
    root = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "results" / "climb_wall"
    s = json.loads((root / "climb_summary.json").read_text())
    print(
        "| push | legs | footholds y m | sides | crossings | hold | grow 1/s | unstable s "
        "| amp | verify |"
    )
    print("|" + "---|" * 10)
    feet: dict[int, np.ndarray] = {}
    fh = sorted(s["footholds"], key=lambda f: f["cycle"])
    for e in s["stages"]:
        for f in fh:  # the footholds placed up to this phase's cycle
            if f["cycle"] < e["cycle"]:
                feet[f["leg"]] = np.array([f["x"], f["y"]])
        if e["kind"] == "push":
            print(row(root, e, feet))


if __name__ == "__main__":
    main()

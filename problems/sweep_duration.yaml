# Duration sweep of the paper's swing (problems/leg_on_air.yaml): t_f = 5 ... 60 s for the same
# 0.39 m step, and 2 ... 4 s where the voltage limit starts to bite.  The energy against the
# duration and its Pareto front (a point is on the front when no shorter swing costs less) are in
# results/sweep_duration/pareto_energy_duration.png.
#   kamambare-ocp sweep problems/sweep_duration.yaml
name: sweep_duration
description: Energy-optimal swing of legs 2 and 4 against the stage duration.
problem: leg_on_air.yaml          # relative to this file
vary:
  horizon.duration: [2, 3, 4, 5, 10, 15, 20, 25, 30, 35, 40, 45, 50, 55, 60]   # s
sample: grid
# Cold starts: every point from the stage's own initial guess, exactly as `kamambare-ocp solve`
# would solve it.  `warm_start: true` (or --warm) seeds each duration from the nearest solved one:
# fewer iterations, but the swing has several local optima and a seeded point can land in
# another one (docs/sweeps.md, benchmarks/bench_sweep.py).
warm_start: false

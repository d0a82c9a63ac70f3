# Gear-ratio sweep of the paper's swing (problems/leg_on_air.yaml): the same motor (maxon RE 25,
# 12 V winding) behind gearheads of ratio 100 ... 500.  A low ratio needs more current to hold
# the leg against gravity, a high one more voltage (back-EMF) to move it: the motor-use map
# (results/sweep_gear_ratio/motor_use.png) shows which ratios stay inside both limits.
#   kamambare-ocp sweep problems/sweep_gear_ratio.yaml
name: sweep_gear_ratio
description: Energy-optimal swing of legs 2 and 4 against the gear ratio of every joint.
problem: leg_on_air.yaml          # relative to this file
vary:
  robot.motor.gear_ratio: {start: 100, stop: 500, num: 9}   # 100, 150, ..., 500
sample: grid
# Cold starts: every point from the stage's own initial guess, exactly as `kamambare-ocp solve`
# would solve it.  `warm_start: true` (or --warm) seeds each ratio from the nearest solved one:
# fewer iterations, but the swing has several local optima and a seeded point can land in
# another one (docs/sweeps.md, benchmarks/bench_sweep.py).
warm_start: false

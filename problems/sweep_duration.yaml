# Duration sweep of the paper's swing (problems/leg_on_air.yaml): t_f = 5 ... 60 s for the same
# 0.39 m step.  The energy against the duration and its Pareto front (a point is on the front
# when no shorter swing costs less) are in results/sweep_duration/pareto_energy_duration.png.
#   kamambare-ocp sweep problems/sweep_duration.yaml
name: sweep_duration
description: Energy-optimal swing of legs 2 and 4 against the stage duration.
problem: leg_on_air.yaml          # relative to this file
vary:
  horizon.duration: {start: 5, stop: 60, step: 5}            # s: 5, 10, ..., 60
sample: grid
warm_start: true                  # seed each duration from the nearest solved one

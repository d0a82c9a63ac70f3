# Climb a vertical wall in three trot cycles (Fig. 2 / Fig. 13): 3 x 0.39 m = 1.17 m from the
# paper's start P(0) = [0.392, 0, 0.231] m with legs 1 and 3 clinging at A_1 (the origin of
# {O}) and A_3 (derived, problems/pushing_stage.yaml).  Each cycle pushes on one diagonal pair
# while the other rides locked, then swings the riding pair 0.39 m up; between cycles the pair
# that pushed lifts into the pose it rides in next.  kamambare_ocp/gait.py derives every
# foothold, yaw and locked pose (cycle 1 is the paper's case: problems/pushing_stage.yaml and
# the footholds of problems/leg_on_air.yaml).
#   kamambare-ocp climb problems/climb_wall.yaml
name: climb_wall
description: Three trot cycles, 1.17 m up a vertical wall from the paper's start.
cycles: 3                 # or height: m (rounded up to whole strides)
stride:
  length: 0.39            # m per cycle (section 5)
  lift: 0.05              # m, tip height of a locked leg above its next foothold
timing:                   # sequential solve: the paper's 40 s push and 60 s swing (Table 3)
  push: {duration: 40.0, min: 10.0, max: 90.0}
  swing: {duration: 60.0, min: 8.0, max: 90.0}
  lift: {duration: 10.0, min: 3.0, max: 30.0}
  average_speed: null     # m/s; null: the total time of the sequential solve (320 s)
limits:                   # Table 3
  push: {current_max: 3.5, voltage_max: 12.0}
  swing: {current_max: 2.8, voltage_max: 12.0}
nodes: 10                 # intervals of every phase (the joint NLP puts all phases on one grid)
transcription: {method: radau, degree: 3}
solver: {print_level: 0, max_iter: 3000}  # the joint solve's second step took 1000+ iterations
polish: {nodes: 100}      # every phase of the result again on its own finer mesh, for verify's
                          # open-loop replay (kamambare_ocp/climb_polish.py)
threads: 2

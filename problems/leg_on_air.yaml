# "Leg on the air" -- the paper's case (Potts & da Cruz 2011, section 5, Table 3, column
# "Movement of the Legs"): N = 100, t_f = 60 s, I_max = 2.8 A, V_max = 12 V.
#
# After the pushing stage the platform rests at P(1) = [0.392, 0.39, 0.231] m, held by legs 1 and
# 3; the diagonal pair 2 and 4 swings to its next footholds.  The paper gives no footholds for
# this stage; they are derived in kamambare_ocp/paper_example.py (tests/test_paper_example.py
# checks that the numbers below equal that derivation):
# - platform yaw 33.946990542 deg at P(1): the end pose of problems/pushing_stage.yaml;
# - each swinging leg steps 0.39 m along +y (the platform's advance, 0.39 m in 40 s), on the
#   chord of its foothold circle (radius 0.348 m about the hip at h = 0.231 m);
# - gripper angle phi = theta4 = 0 at both ends ("the orientation of the gripper is the same all
#   the time and it is phi = 0", section 5);
# - gravity along -y, the climbing direction, on a vertical wall (robot default).
name: leg_on_air
stage: leg_on_air
description: Energy-optimal swing of the diagonal pair 2-4 by 0.39 m along the climbing direction.
horizon:
  duration: 60.0   # s, Table 3
  nodes: 100       # N, Table 3
transcription:
  method: radau    # L-stable: the motor current and rotor inertia make the dynamics stiff
  degree: 3
electrical_model: full
objective: copper  # copper loss, integral of R i^2 over every motor (energy lost in the actuators)
limits:
  current_max: 2.8   # A, Table 3
  voltage_max: 12.0  # V, Table 3
leg_on_air:
  platform:
    position: [0.392, 0.39, 0.231]
    yaw_deg: 33.946990542015556
  clinging:
    1: [0.0, 0.0]
    3: [0.761646828968, 0.530855816163]
  swing:
    - {leg: 2, start: [-0.190511071465, 0.252515131446], target: [-0.190511071465, 0.642515131446]}
    - {leg: 4, start: [0.974511071465, 0.137484868554], target: [0.974511071465, 0.527484868554]}
  gripper_angle_deg: 0.0
  clearance:
    tip_height: 0.03   # m, gripper lift at mid-swing (a parabola in time)
    surface: 0.02      # m, knee and gripper joint above the surface
    neighbour: 0.06    # m, between points of neighbouring legs

# "Pushing stage" -- the paper's case (Potts & da Cruz 2011, section 5, Table 3, column
# "Movement of the Platform"): N = 100 (here 30 intervals, below), t_f = 40 s, I_max = 3.5 A,
# V_max = 12 V; legs 1 and 3 cling, legs 2 and 4 are in the air and locked (condition 2), the
# hip joints theta1 of the clinging legs are passive (condition 3).  Frame {O} sits at leg 1's foothold A_1.
#
# The paper gives P(0) and P(1) but neither leg 3's foothold nor the platform's orientation; they
# are derived in kamambare_ocp/paper_example.py (pushing_geometry) and the rest in
# kamambare_ocp/stages/pushing.py; tests/test_pushing.py checks that every number below equals
# its derivation (docs/closed_chain.md explains each one):
# - A_3: the point at distance rho(h) = 0.348 m from leg 3's hip both at P(0) and at P(1)
#   (two clinging legs keep the platform parallel to the surface, so each foothold lies on a
#   circle of radius rho(h) about its hip, h = 0.231 m); pushing_geometry;
# - platform yaw 13.5687 deg at P(0) and 33.9470 deg at P(1): leg 1's hip is L1 from P and
#   rho(h) from A_1 (pushing_geometry, the candidate with the smallest turn within the joint
#   ranges);
# - gripper frame yaw of leg 3: -166.9986 deg (derive_foothold_yaw).  With the paper's
#   ^O R_A = I (eqs. 2-4) leg 3's tibia roll theta4 would go from -127.8 to -206.2 deg, through
#   the +-180 deg joint stop; the gripper grasps at a yaw that puts theta4 at +-39.2 deg instead.
#   Leg 1 keeps ^O R_A = I;
# - legs 2 and 4 locked (derive_locked): at P(1) their tips are locked_lift = 0.05 m above the
#   footholds the swing stage starts from (problems/leg_on_air.yaml), tibia normal, theta4 = 0.
#
# Mobility 2 (8 joints, 6 loop-closure equations): the platform moves on the coupler surface of
# a four-bar (its height and one crank angle), so the straight line P(0) -> P(1) of the paper's
# Fig. 16 is not a possible path at constant height; the optimiser chooses the path between
# the two end configurations.  The OCP is written in those two coordinates (coordinates:
# minimal, kamambare_ocp/coupler.py; docs/closed_chain.md section 4), the loop closed exactly by
# construction; "full" is the 8-joint-angle form with the closure as constraints.
name: pushing_stage
stage: pushing_stage
description: Energy-optimal push of the platform 0.39 m along the climbing direction on legs 1 and 3.
horizon:
  duration: 40.0   # s, Table 3 (average speed 0.39 m / 40 s = 0.00975 m/s, section 5)
  nodes: 30        # Table 3: N = 100 (0.4 s); here 0.4 s only where the platform moves (mesh)
transcription:
  method: radau    # L-stable and stiffly accurate: index-2 closure (GGL form) and stiff motors
  degree: 3
  # The optimum on Table 3's uniform N = 100 grid moves in 0-2.8 s and 35.6-40 s and holds the
  # chain still between (every joint rate below 1e-4 rad/s).  The mesh keeps the paper's 0.4 s
  # intervals over those windows and widens by 2 up to at most 4 s over the hold: 30 intervals
  # (kamambare_ocp/paper_example.py, hold_mesh; docs/performance.md, "The pushing stage's mesh":
  # the same copper loss to 0.05 % of a uniform N = 200 solve, the replay lands 0.75 mm from P(1)).
  # --nodes N: N equal intervals instead.
  mesh: [0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07, 0.09, 0.13, 0.21, 0.3, 0.39, 0.48, 0.57,
         0.66, 0.75, 0.83, 0.87, 0.89, 0.9, 0.91, 0.92, 0.93, 0.94, 0.95, 0.96, 0.97, 0.98, 0.99,
         1.0]
electrical_model: full
objective: copper  # copper loss, integral of R i^2 over the six driven motors
limits:
  current_max: 3.5   # A, Table 3
  voltage_max: 12.0  # V, Table 3
pushing_stage:
  clinging:
    1: [0.0, 0.0]                              # A_1 = origin of {O} (section 5)
    3: [0.761646828968, 0.530855816163]        # A_3, pushing_geometry
  start: [0.392, 0.0, 0.231]                   # P(0), section 5
  target: [0.392, 0.39, 0.231]                 # P(1), section 5
  start_yaw_deg: 13.568671636393606            # pushing_geometry.yaw_start
  target_yaw_deg: 33.946990542015556           # pushing_geometry.yaw_target
  foothold_yaw_deg:
    1: 0.0                                     # ^O R_A1 = I (eqs. 2-4)
    3: -166.9985984380474                      # derive_foothold_yaw
  locked:                                      # theta1..theta4, rad; derive_locked
    2: [-0.7879684280231561, 0.8183219506315601, -0.8183219506315601, 0.0]
    4: [0.40214561343134975, 0.8183219506315601, -0.8183219506315601, 0.0]
  locked_lift: 0.05                            # m
  passive_joints: [1]                          # theta1 of both clinging legs (condition 3)
  torque_split: optimal                        # pseudo_inverse: the paper's minimum-norm split
  coordinates: minimal                         # full: 8 joint angles + 6 closure equations
  clearance:
    surface: 0.02    # m, knees, joints, hips, platform and locked legs above the surface
strategy:
  friction: coulomb   # exact set-valued Coulomb law and |i| by friction modes (docs/closed_chain.md, 9)
  threads: 2          # threads of the interpreted per-point evaluations (unused when compiled)

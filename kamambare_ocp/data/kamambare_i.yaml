# Kamambare I -- robot description (SI units everywhere).
#
# Source of truth for the kinematics: Table 1 of Potts & da Cruz (2011), "A Kinematical and
# Dynamical Analysis of a Quadruped Robot" (modified DH, Craig's convention, from the surface to
# the platform in the pushing stage).  Every value the paper does not give is marked ASSUMPTION
# with the reason; docs/assumptions.md lists them all together with the corrections of the paper.
name: kamambare_i

# Table 1, rows in the order of the table (surface -> platform).  Each row gives
# ^{i-1}T_i = RotX(alpha_prev) TransX(a_prev) RotZ(theta_i) TransZ(d).  Symbolic lengths
# are written as the link names of Table 2 (L1..L5) and resolved below.
dh_table:
  - {joint: 4, alpha_prev: 0.0, a_prev: "0", d: L4}
  - {joint: 3, alpha_prev: 1.5707963267948966, a_prev: "0", d: "0"}
  - {joint: 2, alpha_prev: 0.0, a_prev: L3, d: "0"}
  - {joint: 1, alpha_prev: -1.5707963267948966, a_prev: L2, d: "0"}
  # last row of Table 1 (no joint): hip E_l -> platform centre P, a = L1 along x_E.
platform_row: {alpha_prev: 0.0, a_prev: L1, d: "0"}

# Table 2 ("Dimensions of the limbs").  The paper gives one moment of inertia per link with no
# axis (and the unit N m^2, a typo for kg m^2).  ASSUMPTION: it is used as every principal moment
# of the link about its centre of mass (isotropic inertia); the paper itself lumps the masses at
# the centres of mass (section 4), so the rotational inertia is a small correction.
# ASSUMPTION: each link's centre of mass is at the middle of its segment (the paper gives none).
links:
  L5: {name: gripper, length: 0.2, mass: 0.25, inertia: 1.25e-5}
  L4: {name: tibia, length: 0.2, mass: 0.20, inertia: 17.6e-5}
  L3: {name: femur, length: 0.3, mass: 0.25, inertia: 130.83e-5}
  L2: {name: coxa, length: 0.1, mass: 0.06, inertia: 1.625e-5}
  # L1 is the distance from the platform centre P to each hip E_l (last row of Table 1).
  L1: {name: platform, length: 0.3, mass: 5.25, inertia: 2932.45e-5}

# ASSUMPTION (platform geometry; the paper gives only L1): the four hips sit at the corners of a
# square, at distance L1 from the centre, at angles corner_angle_deg measured in the platform frame
# {P} (x_P to the right, y_P forward = climbing direction, z_P away from the surface).  Legs are
# numbered counter-clockwise from the rear-left corner so that the trot diagonals of Fig. 2 are
# 1-3 and 2-4.  The leg frame {P_l} of the last DH row is {P} turned about z_P so that x_{P_l}
# points from hip E_l to P (the DH row puts P at +L1 along x_E).
platform:
  corner_angle_deg: {1: 225.0, 2: 135.0, 3: 45.0, 4: 315.0}
  diagonal_pairs: [[1, 3], [2, 4]]

# ASSUMPTION: joint ranges of the real mechanism (no mechanical data in the paper).
# theta1: the paper's own example forces |theta1| = 106 deg on leg 1 at P(0) (docs/assumptions.md),
#   so the hip yaw range is +-120 deg; below 135 deg the coxa never points into the square platform.
# theta2: |theta2| <= 90 deg keeps the femur on the outer side of the hip (no folding over the body).
# theta3: the knee bends the tibia towards the surface; clinging needs theta3 = -theta2.
# theta4: tibia roll (gripper yaw), a full turn.
joint_limits:
  theta1: [-2.0943951023931953, 2.0943951023931953]   # +-120 deg
  theta2: [-1.0471975511965976, 1.5707963267948966]   # -60 .. +90 deg
  theta3: [-2.356194490192345, 0.7853981633974483]    # -135 .. +45 deg
  theta4: [-3.141592653589793, 3.141592653589793]     # +-180 deg

# Surface and gravity.  {O} has z normal to the surface pointing away from it and y along the
# climbing direction.  ASSUMPTION: inclination 90 deg = vertical wall (the robot climbs trees and
# poles); gravity g = -|g| (0, sin(incl), cos(incl)) in {O}, i.e. along -y on a wall, along -z on a
# floor.  The paper does not give the gravity direction.
surface:
  inclination_deg: 90.0
  gravity: 9.81

# DC motor + gearbox, the same at every joint.  Motor: maxon RE 25, 12 V winding (118743) from the
# figures gathered in shared/notes/motors-and-references.md ("an indexed parameter file; confirm
# against the maxon catalogue"): R = 2.18 ohm, L = 0.24 mH, k_t = 23.4 mN m/A, rotor inertia
# 10.3 g cm^2.  SI units make k_e = k_t (23.4 mV s/rad).  ASSUMPTION: planetary gearhead of ratio
# 300 and efficiency 0.75 (the efficiency of a 3-stage planetary, same notes); the ratio is chosen
# so the paper's example holds with a margin against I_max (docs/assumptions.md states it).
motor:
  resistance: 2.18          # ohm, terminal resistance
  inductance: 2.4e-4        # H
  torque_constant: 0.0234   # N m / A
  emf_constant: 0.0234      # V s / rad (= torque constant in SI)
  rotor_inertia: 1.03e-6    # kg m^2
  gear_ratio: 300.0
  gear_efficiency: 0.75     # forward efficiency; modelled as a load-dependent Coulomb loss

# Joint friction, eq. 60: tau_f = c sgn(qdot) + b qdot at the joint (output) side.
# ASSUMPTION: c = 0.1 N m and b = 0.5 N m s/rad, i.e. a few percent up to the paper's "up to 25 % of
# the torque" (Craig 1989) at the speeds of the gait.  sgn is smoothed as tanh(qdot / width).
friction:
  coulomb: 0.1              # N m
  viscous: 0.5              # N m s / rad
  sign_width: 1.0e-3        # rad/s, smoothing width of sgn(qdot)

# Gripper holding envelope, in the gripper's own frame (z normal to the surface), per clinging
# gripper.  ASSUMPTION: the paper gives none; orders of magnitude and sources in
# docs/assumptions.md ("Gripper envelope").  A constraint at every collocation point of every
# stage with clinging legs (enforce: false only reports the use); every limit is divided by the
# safety factor.
grip:
  pull_off: 100.0        # N, largest force pulling the gripper off the surface
  friction: 0.5          # shear limit = friction * normal force + shear_adhesion
  shear_adhesion: 120.0  # N, shear held at zero normal force (claws / spines / adhesion)
  peel_moment: 50.0      # N m, in-plane moment |(m_x, m_y)| (peels the gripper off)
  twist_moment: 25.0     # N m, |m_z| about the surface normal
  safety_factor: 1.5     # every limit divided by it
  enforce: true

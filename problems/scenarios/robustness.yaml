# Robustness scenarios for `kamambare-ocp execute results/<name> --scenarios FILE` (issue 13).
# Each scenario perturbs the executed plant; the controllers keep the nominal gains and the
# optimised feed-forward (kamambare_ocp/robustness.py).  Factors multiply the robot file's value.
scenarios:
  - {name: nominal}
  - {name: friction -50 %, coulomb_scale: 0.5, viscous_scale: 0.5}
  - {name: friction +50 %, coulomb_scale: 1.5, viscous_scale: 1.5}
  - {name: masses -10 %, mass_scale: 0.9}
  - {name: masses +10 %, mass_scale: 1.1}
  - {name: payload 0.5 kg, payload_kg: 0.5}          # on the platform (no effect on a swing)
  - {name: resistance -10 %, resistance_scale: 0.9}  # cold winding
  - {name: resistance +10 %, resistance_scale: 1.1}  # hot winding
  - {name: disturbance -0.01 N m, disturbance_torque: -0.01}  # on every driven joint
  - {name: disturbance +0.01 N m, disturbance_torque: 0.01}
# a seeded random sample within the same ranges can be added:
# random: {samples: 20, seed: 1, friction_spread: 0.5, mass_spread: 0.1, resistance_spread: 0.1,
#          payload_max_kg: 0.5, disturbance_max: 0.01}

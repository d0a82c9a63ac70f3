# Regression values of small solves (objective in J, Ipopt status), checked last by
# tests/test_regression.py with a relative tolerance.  They guard against unintended changes of
# the optimum; the physics is checked by the other tests (references, constraints, simulation).
# A change of a value needs a reason in the commit that makes it.
#
# Recorded 2026-12-13 with kamambare_ocp 0.1.0 (casadi 3.8.2, its Ipopt with MUMPS):
swing_n8_full:                      # problems/leg_on_air.yaml, horizon.nodes 8, full electrical
  objective_J: 5.053572
  rel_tol: 1.0e-4
  status: Solve_Succeeded
pushing_n10:                        # problems/pushing_stage.yaml, nodes 10 (minimal, exact friction)
  # 51.27288 until the frictionless seed's standing threshold went from 1e-3 to 1e-2 rad/s
  # (chain_modes.SEED_RATE_TOL): its first pattern leads to a lower optimum (-0.09 %)
  objective_J: 51.22720
  rel_tol: 1.0e-4
  status: Solve_Succeeded
pushing_n10_frictionless:           # nodes 10, gear efficiency 1, no Coulomb friction
  objective_J: 30.54898
  rel_tol: 1.0e-4
  status: Solve_Succeeded

# The basic trot cycle of the paper's Fig. 13 (section 5): legs 1 and 3 cling and push the
# platform from P(0) to P(1) (problems/pushing_stage.yaml) while legs 2 and 4 ride locked; then
# legs 2 and 4 swing to their next footholds (problems/leg_on_air.yaml).  When the four legs cling
# again the cycle is over.  The stages are checked to join up (kamambare_ocp/cycle.py) before
# anything is solved.
name: trot_cycle
description: Push on legs 1-3, then swing legs 2-4 (Fig. 13).
stages:
  - pushing_stage.yaml
  - leg_on_air.yaml

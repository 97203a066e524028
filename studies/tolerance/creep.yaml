# How much error in the film's creep each law tolerates (docs/robustness.md):
# the three laws with their default gains on the upper half of the paper staircase
# (4.3 -> 3.4 N, where the PID holds too), one case per grid value.
#
# Run:   ros2 run deap_bench sweep studies/tolerance/creep.yaml -o results/tolerance/creep
# Table: python -m deap_study.tolerance results/tolerance/*
study: tolerance-creep
seed: 2026
laws:
  - controller_type: pid
  - controller_type: nonlinear
  - controller_type: feedforward
profile: {levels_n: [4.3, 4.0, 3.7, 3.4], dwell_s: 2.5, lead_in_s: 2.0}
grid:
  # the fast Prony weight g1 of the relaxation function G(t) (tau1 1.5 s): nominal 0.30
  plant.prony_g1: {values: [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]}

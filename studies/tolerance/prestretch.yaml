# How much error in the pre-stretch each law tolerates (docs/robustness.md):
# the three laws with their default gains on the upper half of the paper staircase
# (4.3 -> 3.4 N, where the PID holds too), one case per grid value.
#
# Run:   ros2 run deap_bench sweep studies/tolerance/prestretch.yaml -o results/tolerance/prestretch
# Table: python -m deap_study.tolerance results/tolerance/*
study: tolerance-prestretch
seed: 2026
laws:
  - controller_type: pid
  - controller_type: nonlinear
  - controller_type: feedforward
profile: {levels_n: [4.3, 4.0, 3.7, 3.4], dwell_s: 2.5, lead_in_s: 2.0}
grid:
  # lambda_x along the clamps: factors of the nominal 5.0
  plant.prestretch_x: {scale: [0.9, 0.95, 0.98, 1.0, 1.02, 1.05, 1.1]}

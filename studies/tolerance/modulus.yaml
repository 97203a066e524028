# How much error in the film's modulus each law tolerates (docs/robustness.md):
# the three laws with their default gains on the upper half of the paper staircase
# (4.3 -> 3.4 N, where the PID holds too), one case per grid value.
#
# Run:   ros2 run deap_bench sweep studies/tolerance/modulus.yaml -o results/tolerance/modulus
# Table: python -m deap_study.tolerance results/tolerance/*
study: tolerance-modulus
seed: 2026
laws:
  - controller_type: pid
  - controller_type: nonlinear
  - controller_type: feedforward
profile: {levels_n: [4.3, 4.0, 3.7, 3.4], dwell_s: 2.5, lead_in_s: 2.0}
grid:
  # the relaxed Ogden mu1 of Eq. 20: factors of the nominal 39.4 kPa
  plant.ogden_mu1_pa: {scale: [0.8, 0.85, 0.9, 0.95, 1.0, 1.05, 1.1, 1.15, 1.2, 1.3, 1.4]}

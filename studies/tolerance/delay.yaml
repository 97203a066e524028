# How much transport delay each law tolerates (docs/robustness.md):
# the three laws with their default gains on the upper half of the paper staircase
# (4.3 -> 3.4 N, where the PID holds too), one case per grid value.
#
# Run:   ros2 run deap_bench sweep studies/tolerance/delay.yaml -o results/tolerance/delay
# Table: python -m deap_study.tolerance results/tolerance/*
study: tolerance-delay
seed: 2026
laws:
  - controller_type: pid
  - controller_type: nonlinear
  - controller_type: feedforward
profile: {levels_n: [4.3, 4.0, 3.7, 3.4], dwell_s: 2.5, lead_in_s: 2.0}
grid:
  # whole 1 ms sample periods between a load-cell sample and its command at the amplifier
  loop.delay_samples: [1, 2, 3, 4, 6, 8, 12, 16, 24, 32]

# How much error in the amplifier's offset each law tolerates (docs/robustness.md):
# the three laws with their default gains on the upper half of the paper staircase
# (4.3 -> 3.4 N, where the PID holds too), one case per grid value.
#
# Run:   ros2 run deap_bench sweep studies/tolerance/offset.yaml -o results/tolerance/offset
# Table: python -m deap_study.tolerance results/tolerance/*
study: tolerance-offset
seed: 2026
laws:
  - controller_type: pid
  - controller_type: nonlinear
  - controller_type: feedforward
profile: {levels_n: [4.3, 4.0, 3.7, 3.4], dwell_s: 2.5, lead_in_s: 2.0}
grid:
  # C11 of Eq. 12 of the simulated amplifier [V]; the laws assume the paper's 210 V
  plant.amplifier_offset_c11_v: {values: [60.0, 110.0, 160.0, 185.0, 210.0, 235.0, 260.0, 310.0, 360.0, 410.0]}

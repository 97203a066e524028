# How much load-cell noise each law tolerates (docs/robustness.md):
# the three laws with their default gains on the upper half of the paper staircase
# (4.3 -> 3.4 N, where the PID holds too), one case per grid value.
#
# Run:   ros2 run deap_bench sweep studies/tolerance/noise.yaml -o results/tolerance/noise
# Table: python -m deap_study.tolerance results/tolerance/*
study: tolerance-noise
seed: 2026
laws:
  - controller_type: pid
  - controller_type: nonlinear
  - controller_type: feedforward
profile: {levels_n: [4.3, 4.0, 3.7, 3.4], dwell_s: 2.5, lead_in_s: 2.0}
grid:
  # rms noise of the bridge signal: factors of the nominal 0.9 uV (6.7 mN)
  plant.load_cell_noise_rms_v: {scale: [0.0, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0]}

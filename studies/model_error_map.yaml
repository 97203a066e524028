# The maps of docs/robustness.md: the three laws with their default gains on the upper
# half of the paper staircase (4.3 -> 3.4 N, where the PID holds too) against a film
# softer or stiffer and thinner or thicker than the laws' film model assumes, with four
# Monte-Carlo draws of the amplifier's offset C11 (Eq. 12; the laws keep assuming 210 V)
# at each grid point: 3 laws x 25 grid points x 4 draws = 300 cases.
#
# Run it:     ros2 run deap_bench sweep studies/model_error_map.yaml -o results/model_error_map
study: model-error-map
seed: 2026
laws:
  - controller_type: pid
  - controller_type: nonlinear
  - controller_type: feedforward
profile: {levels_n: [4.3, 4.0, 3.7, 3.4], dwell_s: 2.5, lead_in_s: 2.0}
grid:
  # the relaxed Ogden mu1 of Eq. 20: factors of the nominal 39.4 kPa
  plant.ogden_mu1_pa: {scale: [0.8, 0.9, 1.0, 1.1, 1.2]}
  # thickness z0 of one unstretched layer: factors of the nominal 0.5 mm
  plant.film_thickness_m: {scale: [0.8, 0.9, 1.0, 1.1, 1.2]}
monte_carlo:
  draws: 4
  vary:
    plant.amplifier_offset_c11_v: {normal: [210.0, 20.0]}

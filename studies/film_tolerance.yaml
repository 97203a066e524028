# How far can the film be from the model before each law fails? (docs/studies.md)
#
# pid and nonlinear on the paper staircase (4.3 -> 2.5 N in 0.3 N steps, 2.5 s per level),
# each with its default gains (config/force_controller.yaml), against a simulated film
# thinner or thicker and softer or stiffer than the one the laws' film model assumes, with
# one to four samples of transport delay: a 3 x 3 x 3 grid; at every grid point ten
# Monte-Carlo draws of the amplifier's offset C11 (Eq. 12; the laws keep assuming 210 V).
# 2 laws x 27 grid points x 10 draws = 540 cases.
#
# Run it:     ros2 run deap_bench sweep studies/film_tolerance.yaml -o results/film_tolerance
# Pictures:   RESULTS/pictures/ (sweep draws them; again: python -m deap_study.pictures results/film_tolerance)
study: film-tolerance
seed: 2026
laws:
  - controller_type: pid
  - controller_type: nonlinear
profile: {levels_n: [4.3, 4.0, 3.7, 3.4, 3.1, 2.8, 2.5], dwell_s: 2.5, lead_in_s: 2.0}
grid:
  # thickness z0 of one unstretched layer: factors of the nominal 0.5 mm (VHB 4905)
  plant.film_thickness_m: {scale: [0.9, 1.0, 1.1]}
  # the relaxed Ogden mu1 of Eq. 20, the film's main shear modulus: factors of the nominal 39.4 kPa
  plant.ogden_mu1_pa: {scale: [0.8, 1.0, 1.2]}
  # whole sample periods (1 ms) between a load-cell sample and its command at the amplifier
  loop.delay_samples: [1, 2, 4]
monte_carlo:
  draws: 10
  vary:
    # C11 of Eq. 12 of the simulated amplifier [V]: the paper fits 210 V
    plant.amplifier_offset_c11_v: {normal: [210.0, 20.0]}

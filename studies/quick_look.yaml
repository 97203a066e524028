# A first study in well under a minute on two cores (docs/studies.md): the tools end to end.
#
# pid and nonlinear on a short staircase (4.3 -> 4.0 -> 3.7 -> 3.4 N, 1 s per level) against
# a film 10 % thinner or thicker than the laws' model, with one to four samples of transport
# delay (a 3 x 3 grid), and at each grid point eight Monte-Carlo draws of the amplifier's
# offset C11 and of the film's pre-stretch along the clamps.
# 2 laws x 9 grid points x 8 draws = 144 cases of 4 s of simulated time.
#
# Run it:     ros2 run deap_bench sweep studies/quick_look.yaml -o results/quick_look
# Pictures:   RESULTS/pictures/ (sweep draws them; again: python -m deap_study.pictures results/quick_look)
study: quick-look
seed: 1
laws:
  - controller_type: pid
  - controller_type: nonlinear
profile: {levels_n: [4.3, 4.0, 3.7, 3.4], dwell_s: 1.0, lead_in_s: 1.0}
grid:
  plant.film_thickness_m: {scale: [0.9, 1.0, 1.1]}
  loop.delay_samples: [1, 2, 4]
monte_carlo:
  draws: 8
  vary:
    plant.amplifier_offset_c11_v: {normal: [210.0, 20.0]}
    plant.prestretch_x: {uniform: [0.98, 1.02], relative: true}

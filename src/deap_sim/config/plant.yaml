# Default parameters of the simulated DEAP bench (deap_model.Parameters).
#
# The paper's double-layer VHB 4905 actuator, pre-stretched 400 % x 360 %, its
# HV amplifier (Eq. 12) and load cell (Eq. 14). SI units; each value's source is
# in the comment ("chosen" where the paper is silent; see
# deap_model/parameters.py). src/deap_model/test/test_model_parameters.py checks that these
# values equal the Parameters defaults.
#
# Load with: ros2 run deap_sim plant --ros-args --params-file <this file>
plant:
  ros__parameters:
    # --- node (deap_sim/plant_node.py)
    # Rate at which the physics is stepped and the bridge published [Hz]. Start-up only.
    rate_hz: 1000.0
    # Publish /sim/actuator_state every N steps (100 Hz at 1 kHz).
    state_decimation: 10
    # Publish the amplifier monitor wires every N steps.
    monitor_decimation: 10
    # Seed of the load-cell noise (reset re-uses it). Start-up only.
    seed: 0
    # Late or skipped timer ticks are caught up (the physics keeps wall-clock time) up to
    # this much at once; a longer stall leaves the simulated time behind; 0 = one step per
    # tick [s]. Start-up only.
    catch_up_max_s: 0.5
    # SCHED_FIFO priority (1-99) of the process (executor and DDS threads), as ros2_control's
    # thread_priority; 0 = the normal scheduler. Needs rtprio rights (ulimit -r); without
    # them the node warns and runs at the normal priority. Off here (0); 50 on a lab PC
    # that runs one bench (docs/bench-by-hand.md, Real-time scheduling). Start-up only.
    thread_priority: 0
    # --- physics (deap_model.Parameters); all start-up only
    # number of film layers in parallel (each sees the full voltage) [-]; paper Sec. 5.2 (double-layer actuator)
    layers: 2
    # thickness z0 of one unstretched layer [m]; 3M VHB 4905 datasheet (0.5 mm)
    film_thickness_m: 0.0005
    # pre-stretch lambda_x along the clamps (1 = none) [-]; paper Sec. 5.2 (400 % engineering pre-strain)
    prestretch_x: 5.0
    # pre-stretch lambda_y along the load cell axis (1 = none) [-]; paper Sec. 5.2 (360 % engineering pre-strain)
    prestretch_y: 4.6
    # width of the pre-stretched film along x (carries the pre-tension) [m]; chosen (the paper gives none): 20 mm unstretched x 5
    film_width_m: 0.1
    # width x0 of the electrodes along x in the stretched film (Eq. 13) [m]; chosen (the paper gives none) for ~2.7 N at 7 kV
    electrode_width_m: 0.01
    # relative permittivity epsilon_r of VHB (Eqs. 1, 13) [-]; Kofod et al. 2003, J. Intell. Mater. Syst. Struct. 14:787 (4.7)
    relative_permittivity: 4.7
    # Ogden mu1 of Eq. 20 (relaxed, long-term response) [Pa]; chosen: G0 = 40 kPa, 4.6 N pre-tension; VHB range of e.g. Wissler & Mazza 2007
    ogden_mu1_pa: 39400.0
    # Ogden alpha1 of Eq. 20 [-]; chosen (neo-Hookean-like term)
    ogden_alpha1: 2.0
    # Ogden mu2 of Eq. 20 (relaxed, long-term response) [Pa]; chosen (strain stiffening toward rupture, Fig. 6)
    ogden_mu2_pa: 500.0
    # Ogden alpha2 of Eq. 20 [-]; chosen (strain stiffening, Fig. 6)
    ogden_alpha2: 4.0
    # bulk modulus K over the small-strain shear modulus G0 [-]; docs/architecture.md physics notes (VHB: K ~ 1e5 G)
    bulk_to_shear_ratio: 100000.0
    # in-plane stiffness M_s against which the electroded strip spreads into the passive film: the Maxwell pressure thins it by a further P/M_s beyond Eq. 9 (0 = fully confined, Eq. 9 alone) [Pa]; chosen: off (the paper models the strip as fully confined, Eq. 9); see film.py
    electrode_spread_modulus_pa: 0.0
    # uniaxial stretch at rupture in the Sec. 5.1 test [-]; paper Fig. 5 (engineering strains up to 1000 %)
    rupture_stretch: 11.0
    # Prony weight g1 of the relaxation function G(t) [-]; chosen; VHB relaxes to ~40 % within minutes (Wissler & Mazza 2007, Hossain et al. 2012)
    prony_g1: 0.3
    # Prony time constant tau1 [s]; chosen (Fig. 5: fast part of the decay)
    prony_tau1_s: 1.5
    # Prony weight g2 [-]; chosen
    prony_g2: 0.2
    # Prony time constant tau2 [s]; chosen
    prony_tau2_s: 15.0
    # Prony weight g3 [-]; chosen
    prony_g3: 0.1
    # Prony time constant tau3 [s]; chosen (Fig. 5: 3 min dwell nearly relaxed)
    prony_tau3_s: 90.0
    # long-term growth kappa of the force drop at constant voltage (F_es -> (1+kappa) F_es) [-]; chosen (Figs. 10-11: slow drift of the controller output)
    electrostatic_creep_fraction: 0.04
    # time constant of the film force following the Maxwell stress (electromechanical drive lag; 0 = instantaneous) [s]; chosen: the electroded strip spreads against the passive film through VHB's fast viscous branch (tens of ms); see plant.py
    film_drive_tau_s: 0.0
    # breakdown field E_B0 of the unstretched film [V/m]; Kofod 2001, as quoted in the paper Sec. 2
    breakdown_field_unstretched_v_per_m: 18000000.0
    # exponent k of E_B = E_B0 (lambda_x lambda_y)^k [-]; chosen: breakdown at ~7.5 kV (paper Sec. 5.2); power-law form after Huang et al. 2012
    breakdown_stretch_exponent: 0.942
    # fraction of the mechanical pre-tension left after breakdown (the film tears) [-]; chosen
    breakdown_residual_force_fraction: 0.25
    # C10 of Eq. 12 [V/V]; paper Sec. 4 (C10 ~ 1071)
    amplifier_gain_c10: 1071.0
    # C11 of Eq. 12 [V]; paper Sec. 4 (C11 ~ 210 V)
    amplifier_offset_c11_v: 210.0
    # saturation of the amplifier output [V]; paper (10 kV source)
    amplifier_max_output_v: 10000.0
    # first-order time constant of the amplifier output [s]; chosen (typical compact 10 kV DC-DC module)
    amplifier_tau_s: 0.01
    # slew-rate limit of the amplifier output [V/s]; chosen (current-limited module charging the film)
    amplifier_slew_v_per_s: 20000.0
    # C2 of Eq. 14 (bridge output per newton) [V/N]; paper Sec. 4 (3 mV / 22.24 N)
    load_cell_sensitivity_v_per_n: 0.00013489208633093528
    # rated capacity (full scale) of the load cell [N]; paper Sec. 4 (22.24 N = 5 lbf)
    load_cell_capacity_n: 22.24
    # rms noise of the bridge signal [V]; paper Sec. 4 (0.03 % of the 3 mV full scale)
    load_cell_noise_rms_v: 9.0e-07
    # bridge output at zero force [V]; chosen (ideal, tared cell)
    load_cell_offset_v: 0.0
    # resolution of the bridge ADC [bit]; assumed: 24-bit bridge ADC (HX711 class)
    adc_bits: 24
    # ADC input range +/- adc_range_v [V]; assumed: gain 128 with a 5 V reference (+/-19.53 mV)
    adc_range_v: 0.01953125
    # natural frequency of the moving clamp on the load cell and its mount (0 = rigid) [Hz]; chosen (the paper describes no structure): ~50 g clamp, rod and load-cell end on a 3.2 kN/m compliant mount; see clamp_mode.py
    clamp_mode_frequency_hz: 40.0
    # damping ratio zeta of the clamp mode [-]; chosen: bolted/printed structure (0.01-0.05) with the VHB film share (~0.01); see clamp_mode.py
    clamp_mode_damping_ratio: 0.02

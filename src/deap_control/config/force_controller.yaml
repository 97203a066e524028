# Default parameters of the force_controller node (deap_control): the paper's
# standard PID (Eqs. 10-11) and its nonlinear controller (Eqs. 16-19).
# Load with: ros2 run deap_control force_controller --ros-args --params-file <this file>
#
# Error convention: error_n = measured_force_n - setpoint_n (reverse acting: on
# this bench more voltage means less force), so every gain is positive.
#
# How the gains were found (the paper's Sec. 5.3; reproduce with
# deap_sim.closed_loop). Offline closed loop at 1 kHz: deap_sim.plant.Plant
# with its default parameters (including the 40 Hz, zeta 0.02 mode of the clamp
# on the load cell; noise-free load cell while tuning), this node's measurement
# low-pass at 3 Hz (measurement_lowpass_hz: 3.0; the gains assume it), one
# sample of transport delay, the HV driver's 20 V/s slew on V_sig
# (hv_amplifier slew_rate_v_per_s: 20.0), command limits 0-10 V and no rate
# limit in the law. Each law was tuned on its own at the high-force set point
# 4.0 N with deap_sim.closed_loop.tune_gains (defaults): Nelder-Mead from
# the 4 best points of a 4x4x4 grid of (kp, ti_s, td_s), minimising the mean
# 1 % settling time (film force, band 1 % of the step) of the steps
# 4.3 -> 4.0 -> 4.3 N with the overshoot held under 0.5 %; derivative filter
# td_s/10. Optima found:
#   pid       kp 2.237 V/N, ti_s 0.05690 s, td_s 0.004740 s   (score 0.1375 s)
#   nonlinear kp 0.6252 V/N, ti_s 0.008893 s, td_s 0.01175 s  (score 0.159 s)
# then rounded, each off its overshoot constraint: pid kp down 2 % (kp 2.24
# gives 0.5 % at 4.0 N, +5 % gives 4 %), nonlinear kp down 4 %; then the
# nonlinear ti_s raised from 0.009 to 0.012 s for margin against loop delay:
# with 0.009 s the first step (4.3 -> 4.0 N, where the gain factor is largest)
# overshoots 5.6 % with 6 ms of transport delay and 15 % with 10 ms, and the
# node graph on a busy 2-core machine stalls for 10-25 ms now and then (the
# demo report's "max loop gap"); with 0.012 s it stays under 0.3 % (under 1 %
# with the noise) up to 20 ms, for 0.2 s more settling. force_filter_s stays 0:
# with the 3 Hz measurement low-pass the 40 Hz mode does not disturb the gain
# factor (and filtering the F_es estimate costs margin: 0.02 s gives 15 %).
#
# Result on deap_sim.closed_loop.PAPER_STAIRCASE (4.3 -> 4.0 -> 3.7 -> 3.4
# -> 3.1 -> 2.8 -> 2.5 N, 2.5 s per level), film force, band 1 % of the step
# (3 mN); oscillation = half peak-to-peak over the second half of the dwell,
# growth = that over the last quarter / over the second quarter:
#   noise-free            4.0    3.7    3.4    3.1    2.8    2.5
#   pid overshoot [%]     0.18   13.2   24.5   33.4   42.3   film breaks down
#   pid settling [s]      0.112  0.249  0.257  never  never  (45 ms into the step)
#   pid oscillation [mN]  0.08   0.11   0.45   3.4    20.4
#   pid growth [-]        0.27   0.43   0.97   2.2    2.8
#   nonlinear os. [%]     0.09   0.08   0.11   0.12   0.13   0.13
#   nonlinear sett. [s]   0.446  0.442  0.446  0.446  0.445  0.445
#   default noise (6.7 mN rms, seed 0)
#   pid overshoot [%]     0.62   12.9   24.5   33.3   42.7   film breaks down
#   pid settling [s]      0.109  0.241  0.238  2.478  never
#   pid oscillation [mN]  1.6    1.3    1.7    3.8    19.4
#   nonlinear os. [%]     0.67   0.52   0.46   0.71   0.55   0.60
#   nonlinear sett. [s]   0.449  0.425  0.440  0.422  0.448  0.397
# The pid's residual oscillation is the clamp mode at 39-40 Hz: stable at 4.0
# and 3.7 N, about undamped at 3.4 N, growing from 3.1 N down into a limit
# cycle of about 20 mN; with a rigid mount (clamp_mode_frequency_hz: 0) every
# step settles in 0.22-0.25 s. Its overshoot grows with dF/dV_sig (0.32 N/V at
# 4.0 N, 0.61 N/V at 2.5 N) and the step to 2.5 N undershoots into breakdown
# (7.50 kV, 2.44 N static; 2.5 N needs 7.40 kV), the paper's reason for not
# going below 3.1 N with the standard PID.
force_controller:
  ros__parameters:
    # Which law runs, by its name in the entry-point group deap_control.laws: "pid" (Eqs. 10-11),
    # "nonlinear" (Eqs. 16-19), "feedforward", "creep_compensated", or a lab's own law;
    # switching live is bumpless.
    controller_type: pid
    pid:
      # Proportional gain K_p [V/N], integral time K_i [s], derivative time K_d [s] (Eq. 11).
      kp: 2.2
      ti_s: 0.057
      td_s: 0.0047
      # First-order filter on the derivative (of the measurement) [s].
      derivative_filter_s: 0.00047
      # Anti-windup back-calculation tracking time [s]; 0 = sqrt(ti_s * td_s).
      tracking_time_s: 0.0
    nonlinear:
      kp: 0.6
      ti_s: 0.012
      td_s: 0.0117
      derivative_filter_s: 0.00117
      tracking_time_s: 0.0
      # Measured force at which the gain factor sqrt(z/F_es) is normalised to 1 [N].
      calibration_force_n: 4.0
      # Force at 0 V (pre-tension) F_mech, F_es = F_mech - measured force [N];
      # 0 = from the film model (4.598 N for the default plant parameters).
      mechanical_force_n: 0.0
      # Floor of the F_es estimate, bounds the factor near 0 V [N].
      min_electrostatic_force_n: 0.05
      # Low-pass on the F_es estimate feeding the factor; 0 = off [s].
      force_filter_s: 0.0
    # Model-inverse feedforward (Eqs. 1, 9, 12, 13 and the film's creep) plus the nonlinear
    # law's PID on the error against the shaped set point (deap_control.laws.feedforward).
    # How the values were found: transition_time_s and reference_lag_s by a sweep on
    # deap_sim.closed_loop.PAPER_STAIRCASE (noise-free, the loop above) with the
    # nonlinear law's gains: transition 0.06/0.08/0.1 s x lag 0.010-0.025 s; with 0.08 s and
    # 0.013 s every level settles in 0.129-0.142 s at <= 0.49 % overshoot (lag 0.010 s:
    # 1.8 %, the PID chases the lagging measurement; 0.025 s: 1.0 % and 0.4 s). Then
    # deap_sim.closed_loop.tune_gains('feedforward', restarts=2, max_iterations=120)
    # (the procedure above): kp 0.0975 V/N, ti_s 0.0191 s, td_s 0.00130 s (score 0.0995 s;
    # on the staircase 0.101 s mean settling, 0.42 % overshoot). Not taken: on a plant the
    # model gets wrong (eps_r +5 %, creep fraction 0.06, C11 230 V; bench/four_laws.py) those
    # gains settle in 1.38 s with 5.7 % overshoot; with the nonlinear law's, 0.234 s and 2.2 %.
    # The PID keeps the nonlinear law's gains, to take out what the model misses. Last,
    # integral_hold_s 0.15 s against loop delay (offline, 15 ms of extra delay: 13 %
    # overshoot without, 1.6 % with); with it every level settles in 0.104 s at 0.03 %
    # (noise-free), 0.103-0.107 s at <= 0.65 % with the load cell's noise.
    feedforward:
      kp: 0.6
      ti_s: 0.012
      td_s: 0.0117
      derivative_filter_s: 0.00117
      tracking_time_s: 0.0
      calibration_force_n: 4.0
      mechanical_force_n: 0.0
      min_electrostatic_force_n: 0.05
      force_filter_s: 0.0
      # Fraction of the film model's creep (Prony series, Figs. 10-11) fed forward; 0 = none [-].
      creep_compensation_gain: 1.0
      # A new set point is reached along a half-cosine in force of this length; 0 = at once [s].
      transition_time_s: 0.08
      # The PID's reference: the shaped set point through a lag for the actuator path [s] and
      # the node's measurement low-pass [Hz] (keep it equal to measurement_lowpass_hz).
      reference_lag_s: 0.013
      reference_lowpass_hz: 3.0
      # The integral holds still this long after a set-point change (the feedforward moves the
      # force, the integral takes out the model error after): against loop delay [s].
      integral_hold_s: 0.15
    # The nonlinear law plus a Prony-model feed-forward of the film's creep, so that the
    # integral term does not have to follow it (deap_control.laws.creep). The nonlinear
    # law's gains: the compensation changes nothing within a step (the creep's fastest time
    # constant is 1.5 s), and with them every level settles in 0.448-0.466 s (noise-free).
    creep_compensated:
      kp: 0.6
      ti_s: 0.012
      td_s: 0.0117
      derivative_filter_s: 0.00117
      tracking_time_s: 0.0
      calibration_force_n: 4.0
      mechanical_force_n: 0.0
      min_electrostatic_force_n: 0.05
      force_filter_s: 0.0
      creep_compensation_gain: 1.0
    # Amplifier model of Eq. 12, used by the Eq. 18 compensation [V/V], [V].
    amplifier_gain_c10: 1071.0
    amplifier_offset_c11_v: 210.0
    # Command limits at the amplifier input V_sig [V].
    command_min_v: 0.0
    command_max_v: 10.0
    # Rate limit of the command [V/s]; 0 = off (the amplifier driver enforces its slew).
    command_rate_limit_v_per_s: 0.0
    # A gap between load-cell stamps longer than this re-synchronises the law
    # (nothing integrated or differentiated across it, the output continues) [s].
    max_dt_s: 0.1
    # Set points outside this range are refused (the last accepted one stays) [N].
    setpoint_min_n: 2.0
    setpoint_max_n: 5.0
    # A set point is refused when the film model says it needs a voltage within this
    # fraction of the breakdown voltage [-].
    breakdown_margin: 0.01
    # Cut-off of the first-order low-pass on the measured force before the law sees it;
    # the load cell publishes the raw force; 0 = off [Hz]. The gains assume 3 Hz.
    measurement_lowpass_hz: 3.0
    # No load-cell sample for this long: command 0 and report a fault until data returns
    # and a new set point arrives; below the HV driver's 0.2 s, so that the controller
    # goes to 0 first [s].
    sensor_timeout_s: 0.15
    # Plant parameter file whose film model the nonlinear law and the set-point check use;
    # empty = the deap_sim defaults. Start-up only.
    film_params_file: ''
    # SCHED_FIFO priority (1-99) of the process (executor and DDS threads), as ros2_control's
    # thread_priority; 0 = the normal scheduler. Needs rtprio rights (ulimit -r); without
    # them the node warns and runs at the normal priority. Off here (0); 50 on a lab PC
    # that runs one bench (docs/bench-by-hand.md, Real-time scheduling). Start-up only.
    thread_priority: 0

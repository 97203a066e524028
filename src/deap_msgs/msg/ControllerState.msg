# State of the force controller after one control step (the paper's Eqs. 10-11
# for the standard PID, Eqs. 16-19 for the nonlinear controller).
# Published by deap_control/force_controller on /controller/state.

# Stamp of the load-cell sample this step was computed from.
std_msgs/Header header

string CONTROLLER_PID = "pid"
string CONTROLLER_NONLINEAR = "nonlinear"
# Which law produced this step: "pid" or "nonlinear".
string controller_type

# Force set point after clamping to the safe range [N].
float64 setpoint_n
# Measured force as the law sees it: force.y of /load_cell/wrench after the
# controller's measurement low-pass (measurement_lowpass_hz) [N].
float64 measured_force_n
# Control error as the law uses it (sign convention in the README) [N].
float64 error_n

# Proportional, integral and derivative terms of Eq. 11, in amplifier-input
# volts, before the nonlinear scaling [V].
float64 p_term_v
float64 i_term_v
float64 d_term_v

# Gain factor applied to the PID output: sqrt(z/F_es) of Eqs. 16-17 divided by
# its value at the calibration force (1 there) [-]; 1.0 for "pid".
float64 gain_factor
# sqrt(z/F_es) of Eqs. 16-17 before that normalisation [sqrt(m/N)]; NaN for "pid".
float64 raw_gain_factor
# Film thickness estimate z from the model (NaN when not estimated) [m].
float64 thickness_estimate_m
# Electrostatic force of Eq. 13 estimated as F_mech - F_measured (NaN for "pid") [N].
float64 electrostatic_force_estimate_n

# Command sent on /hv_amplifier/command, V_sig at the amplifier input [V].
float64 command_v
# True when the command was clamped by an output or rate limit.
bool saturated
# True while the controller holds its output at zero because of a fault
# (stale load cell, refused set point, NaN input).
bool fault
# Human-readable reason for the fault, empty when none.
string fault_reason

# True while the HV amplifier is live: the driver's last /hv_amplifier/status says
# ACTIVE, armed, no fault, and is at most 1 s old (deap_control.settings.
# AMPLIFIER_STATUS_TIMEOUT_S; it comes at 50 Hz while live). While false
# the controller commands 0 and its law does not integrate (it restarts, bumplessly,
# from the driver's applied output once live).
bool actuator_live
# Why the actuator is not live ("" while live), e.g. "hv_amplifier is inactive".
string actuator_reason
# V_sig the HV driver last reported applying (/hv_amplifier/status), NaN before its
# first status [V].
float64 applied_v_sig_v

# State of the HV amplifier driver (deap_driver/hv_amplifier on /hv_amplifier/status):
# whether the high voltage follows /hv_amplifier/command, and the limits it applies to
# every command. Published on every change and, while live, at a fixed rate; reliable,
# transient local, depth 1, so that a subscriber that starts late gets the last one.

std_msgs/Header header

# True when commands reach the amplifier: lifecycle ACTIVE, armed and no fault latched.
bool live
# The safety core's arm flag (set by activate, cleared by deactivate and shutdown).
bool armed

# Lifecycle state label: "unconfigured", "inactive", "active", "finalized", or a
# transition ("configuring", "activating", ...).
string lifecycle_state
# The safety core's state: "disarmed", "armed" or "fault".
string safety_state

# Latched fault: code (deap_driver.hv_safety.FaultCode, 0 = none), its name and reason.
uint8 fault_code
string fault_name
string fault_reason

# V_sig the driver writes to the amplifier input now, after its clamp and slew [V].
float64 output_v_sig_v
# The clamped command V_sig the output slews towards (0 unless live) [V].
float64 target_v_sig_v
# The V_sig limit the driver clamps every command to (from v_sig_max_v, v_kv_max_v
# and Eq. 12) [V].
float64 v_sig_limit_v
# The largest rate of change of V_sig the driver allows [V/s].
float64 slew_rate_v_per_s

# Commands received while not live (unconfigured, inactive or faulted), since start.
uint64 dropped_commands

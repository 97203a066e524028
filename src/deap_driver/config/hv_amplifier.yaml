# Default parameters of the hv_amplifier node (deap_driver), safety limits and Eq. 12.
# Load with: ros2 run deap_driver hv_amplifier --ros-args --params-file <this file>
# Mirrors the settings dataclasses (names, defaults; comments = descriptions);
# src/deap_driver/test/test_driver_params.py checks that they agree. Node-level keys (backend, rates)
# are declared by the node itself and may be added here.
hv_amplifier:
  ros__parameters:
    # --- node (deap_driver/hv_amplifier_node.py)
    # I/O backend: sim (plant wire topics) or serial (acquisition board). Start-up only.
    backend: 'sim'
    # Configure and activate at start once the load cell streams (sim backend only;
    # refused with serial: real HV needs `ros2 lifecycle set /hv_amplifier activate`).
    auto_activate: false
    # auto_activate waits for the load cell to stream this long without a gap [s].
    # Start-up only.
    auto_activate_settle_s: 1.0
    # Rate of the safety update, slew limiting and output [Hz]. Start-up only.
    update_rate_hz: 200.0
    # Period of /diagnostics reports [s].
    diagnostics_period_s: 1.0
    # SCHED_FIFO priority (1-99) of the process (executor and DDS threads), as ros2_control's
    # thread_priority; 0 = the normal scheduler. Needs rtprio rights (ulimit -r); without
    # them the node warns and runs at the normal priority. Off here (0); 50 on a lab PC
    # that runs one bench (docs/bench-by-hand.md, Real-time scheduling). Start-up only.
    thread_priority: 0
    # --- safety core (deap_driver.hv_safety.HvSafetySettings)
    # Absolute limit of the command at the amplifier input V_sig (the amplifier's input
    # range is 0-10 V) [V]. Range 0 to 10.
    v_sig_max_v: 10.0
    # Absolute limit of the high voltage V_kv; converted to a V_sig limit through Eq. 12
    # (the default film breaks down at 7.5 kV, paper Sec. 5.2; set this below the breakdown
    # voltage of the film on the bench; at most the amplifier's 10 kV full scale) [V]. Range
    # 0 to 10000.
    v_kv_max_v: 7450.0
    # Gain C10 of the amplifier model Eq. 12, V_kv = C10*V_sig + C11 (the paper fits 1071; a
    # 10 kV amplifier with a 10 V input has about 1000) [V/V]. Range 500 to 2000.
    c10_v_per_v: 1071.0
    # Offset C11 of the amplifier model Eq. 12 (the paper fits 210 V) [V]. Range -1000 to
    # 1000.
    c11_v: 210.0
    # Largest rate of change of V_sig, up or down, whatever is commanded (20 V/s = 21 kV/s,
    # about the amplifier's own slew; at most 100 V/s, five times it) [V/s]. Range 0.01 to
    # 100.
    slew_rate_v_per_s: 20.0
    # While armed, longer than this without a command latches a fault (at most 1 s: the
    # board's own watchdog is 0.5 s, and a silent controller must not leave a live film
    # unsupervised longer) [s]. Range 0.02 to 1.
    command_timeout_s: 0.5
    # While armed, longer than this without a load-cell force sample latches a fault; arming
    # needs a sample at most this old (at most 1 s, as the command timeout; at least four
    # updates of the driver at its default 200 Hz) [s]. Range 0.02 to 1.
    sensor_timeout_s: 0.2
    # Breakdown signature: a persistent step of the force, the mean over breakdown_window_s
    # against the mean over the breakdown_reference_s before it, above this latches
    # BREAKDOWN (at most 1 N: a breakdown of the default film drops the force by more than
    # 1.3 N) [N]. Range 0.05 to 1.
    breakdown_force_jump_n: 0.5
    # Length of the mean after a force step of the breakdown detector (at most 10 ms: a
    # breakdown must latch within 10 ms) [s]. Range 0.001 to 0.01.
    breakdown_window_s: 0.005
    # Length of the mean before a force step of the breakdown detector: one period of the
    # clamp and load-cell mode (40 Hz with the default film), so that a ring averages out
    # and is no step [s]. Range 0.005 to 0.1.
    breakdown_reference_s: 0.025
    # A sustained oscillation: the RMS of the force high-passed at 5 Hz above this for
    # oscillation_persist_s latches OSCILLATION and ramps the output down (0.1 N RMS is a
    # ring of 0.28 N peak to peak; the load cell's noise is about 0.015 N RMS) [N]. Range
    # 0.02 to 0.5.
    oscillation_rms_n: 0.1
    # Averaging time of the oscillation detector's mean square [s]. Range 0.05 to 2.
    oscillation_window_s: 0.5
    # How long the oscillation must last above oscillation_rms_n before it latches (longer
    # than the step response of a set-point change) [s]. Range 0.1 to 5.
    oscillation_persist_s: 1.0
    # Breakdown signature: the monitored high voltage falling by more than this fraction
    # between two monitor readings while the output is held (a short across the film)
    # latches BREAKDOWN [-]. Range 0.1 to 0.9.
    hv_collapse_fraction: 0.5
    # The HV collapse is watched only from a monitored high voltage of at least this [V].
    # Range 100 to 10000.
    hv_collapse_min_v: 1000.0
    # Rated output current of the amplifier: over_current_limit_a may not be set above it
    # [A]. Range 1e-06 to 0.01.
    amplifier_rated_current_a: 0.0005
    # A monitored amplifier output current above this latches a fault (at most
    # amplifier_rated_current_a) [A]. Range 1e-07 to 0.01.
    over_current_limit_a: 0.0002
    # --- serial backend (used when the backend is serial); protocol in deap_driver/protocol.py
    serial:
      # Serial port of the amplifier link: a device path or a pyserial URL. Start-up only.
      port: '/dev/ttyACM1'
      # Baud rate (8N1, no flow control) [baud]. Range 1200 to 1.2e+07. Start-up only.
      baudrate: 1000000
      # Append *HH checksums to commands and require them on board lines. Start-up only.
      use_checksum: false
      # Period of the attempts to reopen a lost port [s]. Range 0.01 to 60. Start-up only.
      reconnect_interval_s: 0.5

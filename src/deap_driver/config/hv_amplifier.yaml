# Default parameters of the hv_amplifier node (deap_driver), safety limits and Eq. 12.
# Load with: ros2 run deap_driver hv_amplifier --ros-args --params-file <this file>
# Mirrors the settings dataclasses (names, defaults; comments = descriptions);
# tests/test_driver_params.py checks that they agree. Node-level keys (backend, rates)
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
    # Absolute limit of the command at the amplifier input V_sig [V]. Range 0 to 10.
    v_sig_max_v: 10.0
    # Absolute limit of the high voltage V_kv; converted to a V_sig limit through Eq. 12
    # (the default film breaks down at 7.5 kV, paper Sec. 5.2; set this below the
    # breakdown voltage of the film on the bench) [V]. Range 0 to 10000.
    v_kv_max_v: 7450.0
    # Gain C10 of the amplifier model Eq. 12, V_kv = C10*V_sig + C11 [V/V]. Range 1 to
    # 10000.
    c10_v_per_v: 1071.0
    # Offset C11 of the amplifier model Eq. 12 [V]. Range -1000 to 1000.
    c11_v: 210.0
    # Largest rate of change of V_sig, up or down, whatever is commanded [V/s]. Range 0.01
    # to 1000.
    slew_rate_v_per_s: 20.0
    # While armed, longer than this without a command latches a fault [s]. Range 0.001 to
    # 60.
    command_timeout_s: 0.5
    # While armed, longer than this without a load-cell force sample latches a fault;
    # arming needs a sample at most this old [s]. Range 0.001 to 60.
    sensor_timeout_s: 0.2
    # Breakdown signature: a spread of the force above this within breakdown_window_s
    # latches a fault [N]. Range 0.001 to 100.
    breakdown_force_jump_n: 0.5
    # Time window of the breakdown force-jump detector [s]. Range 0.0001 to 10.
    breakdown_window_s: 0.01
    # A monitored amplifier output current above this latches a fault [A]. Range 1e-07 to
    # 1.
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

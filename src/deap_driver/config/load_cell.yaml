# Default parameters of the load_cell node (deap_driver), Eq. 14 calibration.
# Load with: ros2 run deap_driver load_cell --ros-args --params-file <this file>
# Mirrors the settings dataclasses (names, defaults; comments = descriptions);
# src/deap_driver/test/test_driver_params.py checks that they agree. Node-level keys (backend, rates)
# are declared by the node itself and may be added here.
load_cell:
  ros__parameters:
    # --- node (deap_driver/load_cell_node.py)
    # I/O backend: sim (plant wire topics) or serial (acquisition board). Start-up only.
    backend: 'sim'
    # frame_id of the published wrench. Start-up only.
    frame_id: 'load_cell'
    # Period of /diagnostics reports [s].
    diagnostics_period_s: 1.0
    # SCHED_FIFO priority (1-99) of the process (executor and DDS threads), as ros2_control's
    # thread_priority; 0 = the normal scheduler. Needs rtprio rights (ulimit -r); without
    # them the node warns and runs at the normal priority. Off here (0); 50 on a lab PC
    # that runs one bench (docs/bench-by-hand.md, Real-time scheduling). Start-up only.
    thread_priority: 0
    # --- calibration and checks (deap_driver.load_cell_logic.LoadCellSettings)
    # Sensitivity C2 of Eq. 14, V_f = C2*F (3 mV / 22.24 N); negative to flip the sign of
    # force.y [V/N]. Range -1 to 1.
    c2_v_per_n: 0.00013489208633093528
    # Zero offset of the bridge signal, subtracted before Eq. 14; set by tare [V]. Range
    # -1 to 1.
    offset_v: 0.0
    # Cut-off of the first-order low-pass on the signal; 0 = off [Hz]. Range 0 to 10000.
    lowpass_cutoff_hz: 0.0
    # Number of most recent samples averaged by tare [samples]. Range 1 to 100000.
    tare_samples: 100
    # The force is stale when no sample was accepted for longer than this [s]. Range 0.001
    # to 60.
    stale_timeout_s: 0.1
    # Rated capacity of the load cell; |F| above it is out of range [N]. Range 0.001 to
    # 100000.
    rated_capacity_n: 22.24
    # Lowest force considered in range [N]. Range -100000 to 100000.
    force_min_n: -22.24
    # Highest force considered in range [N]. Range -100000 to 100000.
    force_max_n: 22.24
    # --- serial backend (used when the backend is serial); protocol in deap_driver/protocol.py
    serial:
      # Serial port of the load-cell link: a device path or a pyserial URL. Start-up only.
      port: '/dev/ttyACM0'
      # Baud rate (8N1, no flow control) [baud]. Range 1200 to 1.2e+07. Start-up only.
      baudrate: 1000000
      # ADC least-significant bit at the ADC input (Vref / 2^(bits-1)) [V]. Range 1e-15 to
      # 1.
      volts_per_count: 2.980232238769531e-07
      # Gain between the bridge and the ADC input; signal_v =
      # counts*volts_per_count/adc_gain [V/V]. Range 0.001 to 1e+06.
      adc_gain: 128.0
      # ADC resolution; counts outside +-2^(bits-1) are rejected [bit]. Range 2 to 32.
      # Start-up only.
      adc_bits: 24
      # Reject lines without a valid *HH checksum. Start-up only.
      require_checksum: false
      # A stamp more than this after the previous one is rejected as a time jump [s].
      # Range 0.0001 to 3600. Start-up only.
      max_gap_s: 1.0
      # Consecutive consistent rejected lines after which the time base is re-taken
      # [lines]. Range 1 to 10000. Start-up only.
      resync_lines: 5
      # Period of the attempts to reopen a lost port [s]. Range 0.01 to 60. Start-up only.
      reconnect_interval_s: 0.5
      # After each received chunk the reader waits this long before reading again (bounds
      # wake-ups to 1/this; adds at most this latency); 0 = read every chunk at once [s].
      # Range 0 to 0.1. Start-up only.
      read_coalesce_s: 0.0
      # Samples held for the node between two polls; older ones are dropped [samples].
      # Range 1 to 1e+07. Start-up only.
      queue_size: 10000
      # Largest drift of the board clock against the host clock assumed by the stamp
      # mapping [ppm]. Range 0 to 100000. Start-up only.
      clock_drift_ppm: 100.0
      # A sample the stamp mapping puts more than this after its receive time (a
      # corrupted t_us) is dropped and counted in stamp_outliers [s]. Range 1e-05 to 3600.
      # Start-up only.
      stamp_tolerance_s: 0.002
      # Consecutive samples agreeing among themselves but not with the stamp mapping (the
      # board clock jumped) after which the mapping is taken from them [samples]. Range 1
      # to 100000. Start-up only.
      clock_relock_samples: 5

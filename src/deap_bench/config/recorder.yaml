# Default parameters of the recorder node (deap_bench/recorder_node.py).
# Load with: ros2 run deap_bench recorder --ros-args --params-file <this file> -p bag:=runs/NAME
# Every parameter is read at start-up only. src/deap_bench/test/test_recorder_logic.py checks that
# these values are the node's defaults.
recorder:
  ros__parameters:
    # Bag folder to create (must not exist yet); empty = runs/run_<UTC date and time>
    # in the working directory.
    bag: ''
    # Topics to record; a relative name is in the recorder's namespace, as the bench's
    # nodes' are, so that __ns moves the recorder with its bench. Default: every topic of
    # docs/architecture.md, the parameter events (global), the diagnostics and the
    # experiment's latched set-point profile.
    topics:
      - force_setpoint
      - load_cell/wrench
      - hv_amplifier/command
      - hv_amplifier/voltage
      - controller/state
      - sim/actuator_state
      - /parameter_events
      - diagnostics
      - experiment/profile
    # Nodes whose parameters are stored as the run configuration (relative: in the
    # recorder's namespace).
    nodes:
      - plant
      - load_cell
      - hv_amplifier
      - force_controller
    # Close and flush the open chunk once it spans this long: the most a SIGKILL
    # can lose [s]. Range 0.001 to 10.
    flush_interval_s: 0.05
    # Period of the timer that flushes the open chunk when messages stop [s].
    # Range 0.001 to 1.
    poll_period_s: 0.01
    # Period of the graph poll for new publishers and bench nodes [s]. Range 0.01 to 10.
    discovery_period_s: 0.25
    # Wait at most this long after start for the bench nodes' parameters and the
    # profile before writing the configuration record; later ones are stored as
    # configuration updates [s]. Range 0 to 60.
    config_timeout_s: 5.0
    # Also fsync every flushed chunk (in a background thread): a power cut then loses
    # no more than a SIGKILL.
    fsync: true
    # Chunk compression: none (rosbag2's default), zstd or lz4.
    compression: 'none'
    # Split to a new .mcap file once the file holds this many bytes (as ros2 bag record
    # --max-bag-size); 0 = no split, else at least 88064 [B].
    max_bag_size: 0
    # Split to a new .mcap file once its messages span this long (as ros2 bag record
    # --max-bag-duration); 0 = no split [s]. Range 0 to 1e9.
    max_bag_duration: 0.0
    # Start with writing paused until ~/resume is called (as ros2 bag record
    # --start-paused).
    start_paused: false
    # Recorded topic whose std_msgs/String YAML is stored as the set-point profile
    # (relative: in the recorder's namespace).
    profile_topic: 'experiment/profile'
    # SCHED_FIFO priority of the recorder's process (1-99; 0 = the normal scheduler); 40 on
    # a lab PC whose loop runs at 50: the recorder keeps up with a busy machine, the loop
    # still comes first. Needs rtprio rights (ulimit -r); without them it warns and runs
    # at the normal priority. Start-up only.
    thread_priority: 0

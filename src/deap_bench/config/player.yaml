# Default parameters of the player node (deap_bench/player_node.py).
# Load with: ros2 run deap_bench player --ros-args --params-file <this file> -p bag:=runs/NAME
# src/deap_bench/test/test_player_logic.py checks that these values are the node's defaults.
player:
  ros__parameters:
    # Bag folder (or .mcap file) to play; required. Start-up only.
    bag: ''
    # SCHED_FIFO priority (1-99) of the process; 0 = the normal scheduler; 40 on a lab
    # PC whose loop runs at 50, like the recorder. Start-up only.
    thread_priority: 0
    # Topics to play; not set or [] = all of the bag's. Start-up only.
    # topics: [/load_cell/wrench, /hv_amplifier/voltage]
    # Speed factor of the replay (2 = twice as fast); may be changed while playing.
    # Range 0.01 to 100.
    rate: 1.0
    # Bag time skipped from the first message [s]. Start-up only.
    start_offset_s: 0.0
    # Bag time played from the offset; 0 = to the end [s]. Start-up only.
    duration_s: 0.0
    # Play the window again after its end, until stopped; may be changed while playing.
    loop: false
    # Before playing, wait up to this long for every played topic to have a matched
    # subscriber (DDS drops what is published before the match) [s]. Start-up only.
    wait_for_subscribers_s: 0.0
    # Then wait this long more before the first message, so that every subscriber has
    # matched the player's publisher too: DDS matches each side on its own, and a
    # best-effort message sent before the subscriber knows the publisher is dropped
    # [s]. With wait_for_subscribers_s > 0 only. Range 0 to 60. Start-up only.
    match_settle_s: 0.25
    # Publish the bag time on /clock at this rate, for nodes started with use_sim_time;
    # 0 = no /clock (ros2 bag play --clock uses 40 Hz) [Hz]. Range 0 to 1000. Start-up only.
    clock_rate_hz: 0.0
    # Period of the timer that publishes the messages due [s]. Range 0.0001 to 0.1.
    # Start-up only.
    tick_s: 0.001
    # After the last message, wait up to this long for reliable subscribers to
    # acknowledge everything (Fast DDS acknowledges on its 3 s heartbeat) [s].
    # Range 0 to 60. Start-up only.
    drain_timeout_s: 3.0

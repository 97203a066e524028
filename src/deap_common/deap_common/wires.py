"""Names and scales of the simulated bench's "wire" topics (volts).

The wires stand for the electrical signals between the acquisition board and
the world: the DAC output into the HV amplifier, its enable line, its monitor
outputs, and the load-cell bridge. Only the ``sim`` backends of the drivers
and the plant node use them; everything else sees the drivers' topics. In the
composed bench the plant and the backends hand each other the wires' values by
direct calls (:mod:`deap_common.wire_bus`), and the topics carry what is watched.

Each wire is a std_msgs/Float64 except the load-cell bridge, a
deap_msgs/WireSample: its value and when the plant sampled it (the end of the
physics step it is the output of, on the plant's ROS clock), as the serial
board stamps its samples with its own clock. A process that stalls delivers
a backlog of samples at once; their stamps still say when each was taken, so
a load cell stamping its forces from them does not compress a stall into a
force jump (the plant puts its monotonic step time on its ROS clock, the
``sim`` load cell takes it back: :mod:`deap_common.clocks`).

The names are relative: resolved in the namespace of the node that uses them,
so a bench started in a namespace keeps its wires there (``/sim/...`` in the
root namespace).
"""

#: DAC output into the amplifier input, V_sig of Eq. 12 [V], 0-10 V.
AMPLIFIER_INPUT = 'sim/amplifier_input_v'
#: Amplifier enable line, a logic level [V]: above ENABLE_THRESHOLD_V is on. A level, not an
#: event: written when it changes only, so it goes latched (``rosutil.LATCHED_QOS``) and a
#: subscriber that joins later reads the line as it stands.
AMPLIFIER_ENABLE = 'sim/amplifier_enable_v'
#: Amplifier voltage monitor output [V]: HV_MONITOR_V_PER_V volts per volt of HV.
HV_MONITOR = 'sim/hv_monitor_v'
#: Amplifier current monitor output [V]: CURRENT_MONITOR_V_PER_A volts per ampere.
CURRENT_MONITOR = 'sim/hv_current_monitor_v'
#: The amplifier watchdog's trip output, a logic level [V] (deap_sim.watchdog): written
#: ENABLE_ON_V when the watchdog tripped (no input write for 0.5 s while enabled), 0 when
#: the enable line is written on again; the ``sim`` backend reports it as the board's
#: ``WD`` fault.
AMPLIFIER_WATCHDOG = 'sim/amplifier_watchdog_v'
#: Load-cell bridge output, V_f of Eq. 14 [V] (noise and ADC quantisation included), a
#: deap_msgs/WireSample stamped with when the plant sampled it.
LOAD_CELL_BRIDGE = 'sim/load_cell_bridge_v'

ENABLE_ON_V = 5.0
ENABLE_THRESHOLD_V = 2.5
#: 10 V of monitor signal at 10 kV, as common HV modules' monitor outputs.
HV_MONITOR_V_PER_V = 1.0e-3
#: 10 V of monitor signal at 1 mA.
CURRENT_MONITOR_V_PER_A = 1.0e4
#: Current the simulated amplifier reports when the film shorts at breakdown [A].
BREAKDOWN_CURRENT_A = 1.0e-3

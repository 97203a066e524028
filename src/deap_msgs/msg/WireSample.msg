# One sample of a simulated electrical signal, a "wire" of deap_sim.wires,
# stamped with when it was taken. Published by deap_sim/plant on
# /sim/load_cell_bridge_v (the load-cell bridge, V_f of Eq. 14).

# When the signal had this value: the end of the physics step whose output it
# is, on the plant's ROS clock -- when the plant sampled it, not when it was
# published or received (a stalled process delivers a backlog at once).
builtin_interfaces/Time stamp
# The signal [V].
float64 value_v

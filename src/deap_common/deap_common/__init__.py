"""Node plumbing every deap-bench node shares, and nothing of the simulator.

* :mod:`.params` -- :class:`~.params.ParamSpec`, a parameter's name, default, unit,
  range and description, pure; the tables the nodes declare and the YAML files hold.
* :mod:`.checks` -- argument checks of the pure modules (physics, laws, safety core).
* :mod:`.rosutil` -- parameters, QoS profiles and spinning of an rclpy node.
* :mod:`.cdr` -- the few numbers a 1 kHz loop reads, straight from CDR bytes.
* :mod:`.clocks` -- monotonic stamps on a ROS clock and back.
* :mod:`.scheduling` -- ``SCHED_FIFO`` for a loop node's process.
* :mod:`.wires` -- the simulated bench's wire topics between the plant and the drivers' ``sim`` backends.

The drivers (``deap_driver``) need only this, so a real bench installs them without the
simulator (``colcon build --packages-up-to deap_driver``).
"""

"""What the tests of the DEAP bench share.

* :mod:`.repo` — where the repository's files are (configuration, firmware, docs).
* :mod:`.shipped_laws` — the PID and nonlinear laws built from the shipped
  ``force_controller.yaml``, as the node builds them.

The graph fixtures (a ROS graph on a domain of its own, the simulated bench)
are in the modules the graph tests import from ``tests/``.
"""

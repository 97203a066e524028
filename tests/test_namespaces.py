"""Two simulated benches on one domain, each in its own namespace (``ros2 run deap_bench bench
--controller --ros-args -r __ns:=/bench1``): each holds its own set point, nothing crosses.

The nodes' topics are relative, so ``__ns`` moves the plant, both drivers and the controller
with their wires: ``/bench1/load_cell/wrench``, ``/bench1/force_setpoint``, ...; services are
the nodes' own (``/bench1/hv_amplifier/reset``).
"""

from __future__ import annotations

import time

from geometry_msgs.msg import WrenchStamped
from lifecycle_msgs.srv import GetState
from std_msgs.msg import Float64

from deap_common import rosutil

TARGETS_N = {'/bench1': 3.6, '/bench2': 4.2}


def test_two_benches_in_two_namespaces_hold_their_own_set_points(ros_graph, tmp_path):
    probe = ros_graph.probe
    forces, setpoints = {}, {}
    for ns in TARGETS_N:
        # a namespaced node's own parameters: a parameter file under its full name (``-p NODE:NAME``
        # names a node of the root namespace, and rcl takes no namespace there)
        params_file = tmp_path / f'bench{ns[1:]}.yaml'
        params_file.write_text(f'{ns}/hv_amplifier:\n  ros__parameters:\n    auto_activate: true\n')
        ros_graph.run('deap_bench', 'bench', '--controller', params_file=params_file, remap={'__ns': ns},
                      name=f'bench{ns[1:]}')
        forces[ns] = probe.subscribe_decoded(WrenchStamped, f'{ns}/load_cell/wrench', rosutil.SENSOR_PUB_QOS)
        setpoints[ns] = probe.publisher(Float64, f'{ns}/force_setpoint', rosutil.RELIABLE_QOS)
    for ns in TARGETS_N:
        probe.wait_for_subscribers(setpoints[ns], 1, timeout=60.0)   # the controller of each bench

    def held() -> bool:
        for ns, target in TARGETS_N.items():
            setpoints[ns].publish(Float64(data=target))
        for ns, target in TARGETS_N.items():
            values = forces[ns].snapshot()[0][-500:]
            if len(values) < 500 or abs(sum(w.force_y_n for w in values) / len(values) - target) > 0.03:
                return False
        return True

    deadline = time.monotonic() + 90.0
    while not held():
        assert time.monotonic() < deadline, {ns: forces[ns].last() for ns in TARGETS_N}
        time.sleep(0.1)
    # each bench's nodes answer under its namespace; nothing is left in the root one
    for ns in TARGETS_N:
        state = probe.call(GetState, f'{ns}/hv_amplifier/get_state', GetState.Request())
        assert state.current_state.label == 'active'
    node = probe.node
    for topic in ('/load_cell/wrench', '/hv_amplifier/command', '/sim/amplifier_input_v', '/diagnostics'):
        assert node.count_publishers(topic) == 0, topic
    assert node.count_subscribers('/force_setpoint') == 0
    names = {(n, ns) for n, ns in node.get_node_names_and_namespaces()}
    for ns in TARGETS_N:
        assert {('plant', ns), ('load_cell', ns), ('hv_amplifier', ns), ('force_controller', ns)} <= names

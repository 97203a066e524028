"""Fault injection on parameters: every parameter of every bench node, set to NaN,
infinity, a wrong type and out of range from another process (as ``ros2 param
set`` does), is refused with a reason; the node keeps running with the old value.
"""

import math

from deap_control import controller_node
from deap_control.settings import CONTROLLER_PARAMS
from deap_driver import hv_amplifier_node, load_cell_node
from deap_driver.hv_safety import HV_SAFETY_PARAMS
from deap_driver.load_cell_logic import LOAD_CELL_PARAMS
from deap_sim import plant_node
from deap_testing.benchgraph import start_sim_bench

NODES = {
    '/plant': plant_node.NODE_PARAMS + plant_node.model_param_specs(),
    '/load_cell': load_cell_node.NODE_PARAMS + LOAD_CELL_PARAMS + load_cell_node._serial_specs(),
    '/hv_amplifier': hv_amplifier_node.NODE_PARAMS + HV_SAFETY_PARAMS
    + hv_amplifier_node._serial_specs(),
    '/force_controller': controller_node.NODE_PARAMS + CONTROLLER_PARAMS,
}


def bad_values(spec) -> list:
    """The values a fault-injection run tries on ``spec``: each must be refused."""
    kind = spec.value_type
    if kind is bool:
        return [1.5, 'yes', 2]
    if kind is str:
        values = [1.0, True]
        if spec.choices:
            values.append('not_a_' + spec.choices[0])
        return values
    values = [True, 'nan']        # a bool, and the *string* 'nan' (what `ros2 param set x nan` sends)
    if kind is float:
        values += [math.nan, math.inf, -math.inf]
    else:
        values += [1.5]
    if spec.max is not None:
        values.append(kind(spec.max * 2 + 1) if kind is int else spec.max * 2 + 1.0)
    if spec.min is not None:
        values.append(kind(spec.min - abs(spec.min) - 1) if kind is int else
                      spec.min - abs(spec.min) - 1.0)
    return values


def test_every_parameter_refuses_every_bad_value(ros_graph):
    bench = start_sim_bench(ros_graph, wait_armed=False)
    ros_graph.launch('deap_control', 'force_controller')
    probe = bench.probe
    refused = 0
    for node, specs in NODES.items():
        names = [spec.name for spec in specs]
        before = probe.get_parameters(node, names, timeout=20.0)
        # SetParameters (what `ros2 param set` calls) handles each parameter
        # of a request on its own, so one request per round of bad values
        rounds = max(len(bad_values(spec)) for spec in specs)
        for k in range(rounds):
            batch = [(spec.name, bad_values(spec)[k]) for spec in specs
                     if k < len(bad_values(spec))]
            results = probe.set_parameters_each(node, batch)
            for (name, value), result in zip(batch, results):
                assert not result.successful, (node, name, value)
                assert result.reason, (node, name, value)
                refused += 1
        after = probe.get_parameters(node, names)
        assert after == before, node
    print(f'{refused} bad values refused across {len(NODES)} nodes')
    # all four nodes are still alive and the bench still streams
    count = len(bench.wrench)
    bench.wrench.wait_count(count + 200, timeout=10.0)
    assert all(process.alive() for process in ros_graph.processes)

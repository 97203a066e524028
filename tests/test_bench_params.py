"""Parameters of the bench nodes, set from another process exactly as ``ros2 param set``.

Each refused value comes back with a reason (what ``ros2 param set`` prints)
and leaves the running value untouched; accepted values take effect.
"""

import pytest
from rcl_interfaces.msg import ParameterType

from deap_common import rosutil  # noqa: F401  (the environment is importable)
from deap_testing.benchgraph import start_sim_bench
from deap_testing.rosgraph import parameter_value


def test_cli_text_is_typed_as_ros2_param_set_types_it():
    assert parameter_value('2').type == ParameterType.PARAMETER_INTEGER
    assert parameter_value('2.5').type == ParameterType.PARAMETER_DOUBLE
    nan = parameter_value('.nan')
    assert nan.type == ParameterType.PARAMETER_DOUBLE and nan.double_value != nan.double_value
    assert parameter_value('nan').type == ParameterType.PARAMETER_STRING
    assert parameter_value('true').type == ParameterType.PARAMETER_BOOL
    assert parameter_value('pid').type == ParameterType.PARAMETER_STRING


REFUSED = [
    # node, parameter, text as typed after `ros2 param set NODE NAME`, reason fragment
    ('/hv_amplifier', 'slew_rate_v_per_s', '.nan', 'out of range'),
    ('/hv_amplifier', 'slew_rate_v_per_s', '.inf', 'out of range'),
    ('/hv_amplifier', 'slew_rate_v_per_s', '-3.0', 'out of range'),
    ('/hv_amplifier', 'v_kv_max_v', '20000.0', 'out of range'),
    ('/hv_amplifier', 'v_kv_max_v', '100.0', 'must exceed'),     # below C11: no V_sig allowed
    ('/hv_amplifier', 'command_timeout_s', 'fast', 'type'),
    ('/hv_amplifier', 'backend', 'serial', 'read-only'),
    ('/load_cell', 'lowpass_cutoff_hz', '-1.0', 'out of range'),
    ('/load_cell', 'c2_v_per_n', '0.0', 'must not be 0'),
    ('/load_cell', 'force_min_n', '30.0', 'must be below'),
    ('/load_cell', 'tare_samples', '2.5', 'type'),
    ('/plant', 'film_width_m', '0.2', 'read-only'),
    ('/plant', 'state_decimation', '0', 'out of range'),
]


@pytest.fixture
def bench(ros_graph):
    return start_sim_bench(ros_graph, wait_armed=False)


def test_bad_values_are_refused_with_a_reason(bench):
    probe = bench.probe
    for node, name, text, fragment in REFUSED:
        before = probe.get_parameters(node, [name])[name]
        result, = probe.set_parameters(node, {name: text})
        assert not result.successful, (node, name, text)
        assert fragment in result.reason.lower() or fragment in result.reason, (
            node, name, text, result.reason)
        assert probe.get_parameters(node, [name])[name] == before
    # the nodes kept running
    count = len(bench.wrench)
    bench.wrench.wait_count(count + 100, timeout=5.0)
    for process in (bench.plant, bench.load_cell, bench.hv):
        assert process.alive()


def test_good_values_take_effect_live(bench):
    probe = bench.probe
    result, = probe.set_parameters('/hv_amplifier', {'slew_rate_v_per_s': '5.0'})
    assert result.successful, result.reason
    assert probe.get_parameters('/hv_amplifier', ['slew_rate_v_per_s']) == {'slew_rate_v_per_s': 5.0}
    # an offset on the load cell shifts the published force by offset / C2
    messages = bench.wrench.wait_count(len(bench.wrench) + 200, timeout=5.0)
    before = sum(m.wrench.force.y for m in messages[-200:]) / 200
    c2 = 3e-3 / 22.24
    result, = probe.set_parameters('/load_cell', {'offset_v': c2 * 1.0})  # 1 N worth
    assert result.successful, result.reason
    start = len(bench.wrench)
    messages = bench.wrench.wait_count(start + 400, timeout=5.0)
    after = sum(m.wrench.force.y for m in messages[-200:]) / 200
    assert after == pytest.approx(before - 1.0, abs=0.02)

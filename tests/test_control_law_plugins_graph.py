"""A lab's own control law, installed beside the project, switched to on the running graph.

A throwaway package (``lab_laws``: a good law, one that returns NaN after 100
samples, one whose import fails) is installed into a temporary prefix, its
``*.dist-info`` on the controller process's ``PYTHONPATH`` only. The running
``force_controller`` offers its laws, declares their parameters, switches to
the good one with a SetParameters call (bumplessly), refuses the broken one
and an unknown name with a reason, and, when the NaN law fails, goes back to
the law before it while the command stays finite and within its limits.
"""

from __future__ import annotations

import math
import os
import time

import pytest
from std_msgs.msg import Float64
from test_control_law_interface import write_lab_package

from deap_common import rosutil
from deap_testing.benchgraph import start_closed_loop

NODE = '/force_controller'


def _stamp(state) -> float:
    return state.header.stamp.sec + state.header.stamp.nanosec * 1e-9


def test_a_third_party_law_is_found_switched_to_and_dropped_when_it_fails(ros_graph, tmp_path):
    prefix = write_lab_package(tmp_path / 'prefix')
    env = {'PYTHONPATH': f'{prefix}{os.pathsep}{os.environ.get("PYTHONPATH", "")}'}
    bench, controller, states, setpoint = start_closed_loop(ros_graph, {'controller_type': 'pid'},
                                                            controller_env=env)
    probe = bench.probe
    commands = probe.subscribe(Float64, '/hv_amplifier/command', rosutil.RELIABLE_QOS)
    setpoint.publish(Float64(data=4.2))
    states.wait_count(len(states) + 1500, timeout=10.0)

    # the lab's laws are offered and their parameters declared under their names
    assert probe.get_parameters(NODE, ['lab_gain.kp', 'lab_nan.good_steps']) == {
        'lab_gain.kp': 1.5, 'lab_nan.good_steps': 100}

    # switched to live with a parameter set, bumplessly
    result, = probe.set_parameters(NODE, {'controller_type': 'lab_gain'})
    assert result.successful, result.reason
    switched = states.wait_for(lambda m: m[-1].controller_type == 'lab_gain', 5.0, 'the switch')
    first = next(i for i, m in enumerate(switched) if m.controller_type == 'lab_gain')
    assert abs(switched[first].command_v - switched[first - 1].command_v) < 0.05
    running = states.wait_count(len(states) + 300, timeout=5.0)[-200:]
    assert all(m.p_term_v == pytest.approx(1.5 * m.error_n, rel=1e-9) for m in running
               if m.controller_type == 'lab_gain' and abs(m.error_n) > 1e-5)

    # its gains change live like the project's own
    result, = probe.set_parameters(NODE, {'lab_gain.kp': '2.0'})
    assert result.successful, result.reason
    replied = time.time()
    after = states.wait_for(lambda m: _stamp(m[-1]) > replied + 0.1, 5.0, 'states after the change')
    fresh = [m for m in after if _stamp(m) > replied + 0.02 and abs(m.error_n) > 1e-5]
    assert fresh and all(m.p_term_v == pytest.approx(2.0 * m.error_n, rel=1e-9) for m in fresh)

    # refused with a reason: a law whose import fails, an unknown name; nothing changes
    result, = probe.set_parameters(NODE, {'controller_type': 'lab_broken'})
    assert not result.successful and 'could not be loaded' in result.reason, result.reason
    assert 'lab_laws_missing_dependency' in result.reason
    result, = probe.set_parameters(NODE, {'controller_type': 'bang_bang'})
    assert not result.successful and 'bang_bang' in result.reason
    assert probe.get_parameters(NODE, ['controller_type']) == {'controller_type': 'lab_gain'}

    # a law that returns NaN is dropped: the law before it takes over from the last command
    start = len(commands)
    result, = probe.set_parameters(NODE, {'controller_type': 'lab_nan'})
    assert result.successful, result.reason
    states.wait_for(lambda m: any(s.controller_type == 'lab_nan' for s in m[-2000:]), 5.0,
                    'the NaN law running')
    states.wait_for(lambda m: m[-1].controller_type == 'lab_gain', 5.0, 'the law before it back')
    probe.wait_until(lambda: probe.get_parameters(NODE, ['controller_type'])['controller_type']
                     == 'lab_gain', 5.0, 'controller_type set back')
    later = states.wait_count(len(states) + 500, timeout=5.0)
    sent = commands.wait_count(start + 500, timeout=5.0)[start:]
    assert all(math.isfinite(c.data) and 0.0 <= c.data <= 10.0 for c in sent)
    jumps = [abs(b.data - a.data) for a, b in zip(sent, sent[1:])]
    assert max(jumps) < 0.05, max(jumps)
    assert all(not m.fault and math.isfinite(m.command_v) for m in later[-500:])
    assert abs(later[-1].measured_force_n - 4.2) < 0.05            # still in control
    log = controller.output()
    assert "control law 'lab_nan' failed" in log and 'nan' in log.lower() and "back to 'lab_gain'" in log
    assert bench.hv_fault() is None

"""The HV driver's safety limits loosen only while it is disarmed, over ``set_parameters``.

Every change goes through ``/hv_amplifier/set_parameters`` from another process, the
request ``ros2 param set`` sends, on the simulated bench armed and energised (a command
stream holds the output). For each safety parameter: a tighter value is accepted and
applied; the default again -- a loosening -- is refused with the reason and the way out,
the value unchanged; deactivated, the loosening is accepted. Each accepted change is
logged at WARN, old -> new, and the diagnostics carry the limits in force.
"""

from __future__ import annotations

import threading
import time

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from std_msgs.msg import Float64

from deap_driver.hv_safety import HV_SAFETY_PARAMS, LOWER_IS_SAFER, HvSafetySettings
from deap_testing.benchgraph import HV_TEST_DEFAULTS, start_closed_loop, start_sim_bench

HOLD_V = 3.0   # V_sig: about 3.4 kV


def _tighter(spec, start):
    return max(spec.min, start * 0.7)


class Holder:
    """Publishes HOLD_V at 50 Hz from a thread, as a controller would, until stopped."""

    def __init__(self, bench, value: float = HOLD_V) -> None:
        self.pub = bench.command_publisher()
        self.value = value
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.02):
            self.pub.publish(Float64(data=self.value))

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2.0)


def _transition(probe, transition_id: int) -> bool:
    return probe.call(ChangeState, '/hv_amplifier/change_state',
                      ChangeState.Request(transition=Transition(id=transition_id))).success


def _diagnostic_value(bench, key: str) -> str:
    for array in reversed(bench.diagnostics.snapshot()[0]):
        for status in array.status:
            if status.name == 'hv_amplifier':
                return {kv.key: kv.value for kv in status.values}.get(key, '')
    return ''


def test_limits_loosen_only_while_disarmed(ros_graph):
    bench = start_sim_bench(ros_graph, hv_params={'diagnostics_period_s': 0.2})
    probe = bench.probe
    holder = Holder(bench, 5.0)          # 5.6 kV: above the tightened limits
    try:
        bench.wait_output(lambda v: v >= 5.0 - 1e-6, 10.0, 'at the hold value')
        start = {**{spec.name: spec.default for spec in HV_SAFETY_PARAMS}, **HV_TEST_DEFAULTS}
        tight = {}
        for spec in HV_SAFETY_PARAMS:
            if spec.name not in LOWER_IS_SAFER:
                continue
            value = _tighter(spec, start[spec.name])
            result, = probe.set_parameters('/hv_amplifier', {spec.name: value})
            assert result.successful, (spec.name, result.reason)
            tight[spec.name] = value
            result, = probe.set_parameters('/hv_amplifier', {spec.name: start[spec.name]})
            assert not result.successful, spec.name
            assert spec.name in result.reason and 'armed' in result.reason
            assert 'disarm first: ros2 lifecycle set /hv_amplifier deactivate' in result.reason
            assert probe.get_parameters('/hv_amplifier', [spec.name]) == {spec.name: value}
        # the amplifier model: a higher C10 lowers the V_sig limit (accepted), a lower one
        # raises it (refused)
        result, = probe.set_parameters('/hv_amplifier', {'c10_v_per_v': 1200.0})
        assert result.successful, result.reason
        result, = probe.set_parameters('/hv_amplifier', {'c10_v_per_v': 900.0})
        assert not result.successful and 'raises the V_sig limit' in result.reason
        # still armed and energised through all of it, at the tightened limit
        limit_v = HvSafetySettings(**{**start, **tight, 'c10_v_per_v': 1200.0}).v_sig_limit_v
        assert limit_v < holder.value
        bench.wait_output(lambda v: abs(v - limit_v) < 1e-6, 5.0, 'at the tightened limit')
        assert bench.hv_fault() is None
        # every accepted change is on the record
        bench.hv.wait_output('c10_v_per_v 1071 -> 1200 V/V')
        for name in tight:
            assert f'{name} ' in bench.hv.output()
        assert 'safety limits changed while armed' in bench.hv.output()
        bench.diagnostics.wait_for(
            lambda _m: 'V_sig ' + f'{limit_v:.4f}' in _diagnostic_value(bench, 'limits'), 5.0,
            'the limits in force in the diagnostics')
        # disarmed, the loosening is accepted
        assert _transition(probe, Transition.TRANSITION_DEACTIVATE)
        for name in tight:
            result, = probe.set_parameters('/hv_amplifier', {name: start[name]})
            assert result.successful, (name, result.reason)
        result, = probe.set_parameters('/hv_amplifier', {'c10_v_per_v': 1071.0})
        assert result.successful, result.reason
        bench.hv.wait_output('safety limits changed while disarmed')
    finally:
        holder.stop()
    assert bench.hv.alive()


def test_a_lower_hv_limit_applies_at_once(ros_graph):
    bench = start_sim_bench(ros_graph)
    holder = Holder(bench)
    try:
        bench.wait_output(lambda v: v >= HOLD_V - 1e-6, 10.0, 'at the hold value')
        limit_v = (2000.0 - 210.0) / 1071.0
        asked = time.monotonic()
        result, = bench.probe.set_parameters('/hv_amplifier', {'v_kv_max_v': 2000.0})
        assert result.successful, result.reason
        done = bench.wait_output(lambda v: v <= limit_v + 1e-6, 2.0, 'at the 2 kV limit')
        print(f'v_kv_max_v 7450 -> 2000 V: output at the new limit {(done - asked) * 1e3:.0f} ms '
              'after the request was sent')
        # the step down is at once, the update that follows keeps it there
        values = [m.data for m in bench.dac.wait_count(len(bench.dac) + 20, timeout=5.0)[-20:]]
        assert max(values) <= limit_v + 1e-6
    finally:
        holder.stop()


def test_the_controllers_safety_limits_follow_the_same_rule(ros_graph):
    """With the amplifier live, the controller refuses a wider set-point range, a thinner
    breakdown margin or a longer sensor timeout; tighter is accepted; once the amplifier is
    deactivated the loosening is accepted."""
    bench, controller, states, setpoint = start_closed_loop(ros_graph)
    probe = bench.probe
    setpoint.publish(Float64(data=4.0))
    states.wait_for(lambda m: m[-1].actuator_live and m[-1].setpoint_n == 4.0, 20.0,
                    'the loop live at 4.0 N')
    tighter = {'setpoint_max_n': 4.5, 'setpoint_min_n': 2.5, 'breakdown_margin': 0.05,
               'sensor_timeout_s': 0.5}
    defaults = probe.get_parameters('/force_controller', list(tighter))
    for name, value in tighter.items():
        result, = probe.set_parameters('/force_controller', {name: value})
        assert result.successful, (name, result.reason)
        result, = probe.set_parameters('/force_controller', {name: defaults[name]})
        assert not result.successful and name in result.reason, name
        assert 'disarm first: ros2 lifecycle set /hv_amplifier deactivate' in result.reason
        assert probe.get_parameters('/force_controller', [name]) == {name: value}
    controller.wait_output('safety limits changed while the amplifier is live: setpoint_max_n 5 -> 4.5')
    assert _transition(probe, Transition.TRANSITION_DEACTIVATE)
    states.wait_for(lambda m: not m[-1].actuator_live, 10.0, 'the controller sees it not live')
    for name, value in defaults.items():
        result, = probe.set_parameters('/force_controller', {name: value})
        assert result.successful, (name, result.reason)
    assert controller.alive()

"""The controller follows the HV driver's /hv_amplifier/status, on the simulated bench.

Each node its own process or the composed bench (benchgraph), the controller its own
process. A first step from rest (pre-tension, 0 V) with each law at the set point it is
made for (pid 4.0 N, nonlinear 3.0 N): overshoot of the film's force (the plant's
ground truth, /sim/actuator_state) at most 5 % of the step and a peak high voltage at
least 100 V below the driver's clamp (v_kv_max_v). The same step with the set point sent
while the amplifier is unconfigured (3 s, then configure and activate) and while it is
faulted (3 s, then ~/reset): the controller holds command 0 and its integral at 0, says
so in /controller/state, the HV driver counts the dropped commands and warns at most
once a second with the command that makes it live, and the step is no worse.
"""

from __future__ import annotations

import math
import re
import time

import pytest
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from deap_common import rosutil
from deap_driver.hv_safety import HvSafetySettings
from deap_msgs.msg import AmplifierStatus, ControllerState
from deap_testing.benchgraph import CONTROLLER_TEST_DEFAULTS, diagnostic_status, start_sim_bench

CLAMP_KV_V = HvSafetySettings().v_kv_max_v            # 7450 V, the driver's default
CLAMP_V_SIG_V = HvSafetySettings().v_sig_limit_v      # 6.760 V through Eq. 12
STEPS = {'pid': 4.0, 'nonlinear': 3.0}
HOLD_S = 3.0          # the set point waits this long for the amplifier
STEP_S = 3.0          # the step is judged on this long after the amplifier goes live
MAX_OVERSHOOT = 0.05  # of the step
MIN_CLAMP_MARGIN_V = 100.0


def _start(ros_graph, law: str, *, auto_activate: bool):
    """The controller first (its start-up burst off the running bench), then the bench."""
    probe = ros_graph.probe
    states = probe.subscribe(ControllerState, '/controller/state', rosutil.RELIABLE_QOS)
    status = probe.subscribe(AmplifierStatus, '/hv_amplifier/status', rosutil.LATCHED_QOS)
    controller = ros_graph.launch('deap_control', 'force_controller',
                                  params={**CONTROLLER_TEST_DEFAULTS, 'controller_type': law})
    bench = start_sim_bench(ros_graph, auto_activate=auto_activate)
    setpoint = probe.publisher(Float64, '/force_setpoint', rosutil.RELIABLE_QOS)
    probe.wait_for_subscribers(setpoint, 1, timeout=60.0)
    states.wait_count(100, timeout=60.0)
    bench.controller = controller
    return bench, states, status, setpoint


def _rest_force_n(bench) -> float:
    """The film's force at rest: the mean of the last 0.2 s of ground truth."""
    messages = bench.actuator.wait_count(30, timeout=10.0)[-20:]
    # at V_sig 0 the plant's amplifier puts out its offset C11 (210 V), as Eq. 12 says
    assert all(m.voltage_v < 300.0 for m in messages), 'the film is not at rest'
    return math.fsum(m.force_n for m in messages) / len(messages)


def _judge_step(bench, states, target_n: float, rest_n: float, live_at: int, label: str) -> dict:
    """Overshoot and HV peak of the step from the state index ``live_at`` on."""
    start = len(bench.actuator)
    bench.actuator.wait_count(start + int(STEP_S * 100 * 0.9), timeout=STEP_S * 3 + 10)
    truth = bench.actuator.snapshot()[0][start:]
    step_n = rest_n - target_n
    lowest_n = min(m.force_n for m in truth)
    overshoot = max(0.0, target_n - lowest_n) / step_n
    peak_v = max(m.voltage_v for m in truth)
    end_n = math.fsum(m.force_n for m in truth[-20:]) / 20
    ran = [m for m in states.snapshot()[0][live_at:] if m.actuator_live]
    print(f'{label}: step {rest_n:.3f} -> {target_n} N: overshoot {overshoot:.2%} of the step '
          f'(lowest {lowest_n:.4f} N), HV peak {peak_v:.0f} V (clamp {CLAMP_KV_V:.0f} V), '
          f'force after {STEP_S:g} s {end_n:.4f} N, command max {max(m.command_v for m in ran):.3f} V')
    assert not any(m.breakdown for m in truth)
    assert overshoot <= MAX_OVERSHOOT, (label, overshoot)
    assert peak_v <= CLAMP_KV_V - MIN_CLAMP_MARGIN_V, (label, peak_v)
    assert abs(end_n - target_n) < 0.05 * step_n, (label, end_n)   # it got there
    # the law's command range is the driver's: its clamp, not the amplifier's 10 V
    assert all(m.command_v <= CLAMP_V_SIG_V + 1e-9 for m in ran)
    assert bench.hv_fault() is None
    return {'overshoot': overshoot, 'peak_v': peak_v}


def _held(states, status, bench, reason_part: str, state_word: str, hint: str) -> None:
    """While the amplifier is not live: command 0, integral 0, said so; the driver warns.

    The hold is judged from the controller's first state that says so: the states it
    sent before the driver's status reached it may still arrive after the probe has seen
    that status (another topic, another path).
    """
    states.wait_for(lambda m: m and not m[-1].actuator_live and reason_part in m[-1].actuator_reason,
                    10.0, 'the controller saying the amplifier is not live')
    since = len(states)
    time.sleep(HOLD_S)   # the hold itself is what is tested: nothing may move in it
    held = states.snapshot()[0][since:]
    assert len(held) > 100   # states to judge (a busy machine delivers fewer than 1 kHz)
    assert all(not m.actuator_live and reason_part in m.actuator_reason for m in held), \
        {m.actuator_reason for m in held}
    assert all(m.command_v == 0.0 and m.i_term_v == 0.0 for m in held)
    last = status.last()
    assert last is not None and not last.live
    assert last.v_sig_limit_v == pytest.approx(CLAMP_V_SIG_V)
    assert last.slew_rate_v_per_s == pytest.approx(HvSafetySettings().slew_rate_v_per_s)
    # the driver: counted and warned, at most once a second, naming the way out
    bench.diagnostics.wait_for(
        lambda _m: int(diagnostic_status(bench.diagnostics, 'hv_amplifier')[1]
                       .get('dropped_commands', 0)) >= 100, 5.0, 'dropped commands counted')
    assert status.last().dropped_commands > 0 or status.wait_for(
        lambda m: m[-1].dropped_commands > 0, 5.0, 'dropped commands in the status')
    warnings = re.findall(r'command [0-9.]+ V dropped: /hv_amplifier is ' + state_word + r'[^\n]*',
                          bench.hv.output())
    assert warnings and hint in warnings[0], warnings[:2]
    assert len(warnings) <= HOLD_S + 2, len(warnings)
    # the controller's 0 V commands ask for nothing the driver does not hold: said once
    assert len([w for w in warnings if w.startswith('command 0.000 V')]) == 1, warnings
    # the controller: the set point kept, with the reason
    assert re.search(r'set point [0-9.]+ N kept, commanding 0 V: hv_amplifier is ' + state_word,
                     bench.controller.output()), bench.controller.output()[-2000:]
    print(f'held for {HOLD_S:g} s: {held[-1].actuator_reason!r}; the driver: {warnings[0]!r} '
          f'({len(warnings)} warnings, dropped_commands {status.last().dropped_commands})')


def _send_setpoint(setpoint, states, target_n: float, attempts: int = 10) -> None:
    """Publish ``target_n`` until the controller's states carry it, once a second.

    ``_start`` waits until the probe's publisher has matched the controller's subscription,
    not until the controller's reader has matched the publisher; a set point sent in between
    is not delivered (beside a busy process one was lost: the controller never logged it).
    Sending the same value again changes nothing for the controller.
    """
    for _ in range(attempts):
        since = len(states)
        setpoint.publish(Float64(data=target_n))
        try:
            states.wait_for(lambda m, since=since: any(s.setpoint_n == target_n for s in m[since:]), 1.0,
                            f'the set point {target_n} N in the controller\'s state')
            return
        except states.timeout_error:
            continue
    raise AssertionError(f'the controller never took the set point {target_n} N ({attempts} sent)')


def _wait_live(states) -> int:
    states.wait_for(lambda m: m and m[-1].actuator_live, 20.0, 'the controller live')
    messages = states.snapshot()[0]
    return next(i for i in range(len(messages) - 1, -1, -1) if not messages[i].actuator_live) + 1


@pytest.mark.parametrize('law', STEPS)
def test_first_step_from_rest(ros_graph, law):
    target_n = STEPS[law]
    bench, states, status, setpoint = _start(ros_graph, law, auto_activate=True)
    states.wait_for(lambda m: m and m[-1].actuator_live, 30.0, 'the controller seeing the driver live')
    rest_n = _rest_force_n(bench)
    at = len(states)
    _send_setpoint(setpoint, states, target_n)
    _judge_step(bench, states, target_n, rest_n, at, f'{law}, amplifier active')


@pytest.mark.parametrize('law', STEPS)
def test_step_with_the_setpoint_sent_while_unconfigured(ros_graph, law):
    target_n = STEPS[law]
    bench, states, status, setpoint = _start(ros_graph, law, auto_activate=False)
    status.wait_for(lambda m: m and m[-1].lifecycle_state == 'unconfigured', 20.0, 'the status')
    rest_n = _rest_force_n(bench)
    _send_setpoint(setpoint, states, target_n)
    _held(states, status, bench, 'unconfigured', 'unconfigured',
          'ros2 lifecycle set /hv_amplifier configure')
    probe = bench.probe
    for transition in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
        reply = probe.call(ChangeState, '/hv_amplifier/change_state',
                           ChangeState.Request(transition=Transition(id=transition)))
        assert reply.success
    live_at = _wait_live(states)
    first = states.snapshot()[0][live_at]
    assert first.command_v == pytest.approx(0.0, abs=1e-9)   # bumpless: from the applied 0 V
    _judge_step(bench, states, target_n, rest_n, live_at, f'{law}, set point sent while unconfigured')


@pytest.mark.parametrize('law', STEPS)
def test_step_with_the_setpoint_sent_while_faulted(ros_graph, law):
    target_n = STEPS[law]
    bench, states, status, setpoint = _start(ros_graph, law, auto_activate=True)
    states.wait_for(lambda m: m and m[-1].actuator_live, 30.0, 'the controller seeing the driver live')
    bench.command_publisher().publish(Float64(data=-1.0))      # an invalid command latches a fault
    bench.wait_fault('INVALID_COMMAND')
    status.wait_for(lambda m: m and m[-1].fault_name == 'INVALID_COMMAND', 10.0, 'the fault in the status')
    rest_n = _rest_force_n(bench)
    _send_setpoint(setpoint, states, target_n)
    _held(states, status, bench, 'faulted (INVALID_COMMAND', r'faulted',
          'ros2 service call /hv_amplifier/reset std_srvs/srv/Trigger')
    reply = bench.probe.call(Trigger, '/hv_amplifier/reset', Trigger.Request())
    assert reply.success, reply.message
    live_at = _wait_live(states)
    assert states.snapshot()[0][live_at].command_v == pytest.approx(0.0, abs=1e-9)
    _judge_step(bench, states, target_n, rest_n, live_at, f'{law}, set point sent while faulted')

"""No request kills a node: invalid and random service requests while the bench is energised.

In-process first (rosutil.guard_services on a node whose callbacks raise, and on a lifecycle
node asked for transitions its state does not have), then through the real graph: the
amplifier ACTIVE and holding, a lifecycle ``change_state`` for a transition the state does
not have is refused (``success: false``, the reason in the log) and the output holds; and
every service of every node of the closed loop is fuzzed with invalid requests while it
holds a force: every process lives, every request is answered, nothing invalid is accepted,
the HV output never goes above its limit and the loop still holds the force afterwards.
"""

from __future__ import annotations

import math
import random
import threading
import time

import pytest
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetAvailableStates, GetAvailableTransitions, GetState
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import (
    DescribeParameters,
    GetParameters,
    GetParameterTypes,
    ListParameters,
    SetParameters,
    SetParametersAtomically,
)
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from deap_bench.observer import RESEND_AFTER_S
from deap_common import rosutil
from deap_driver.hv_safety import HvSafetySettings
from deap_testing.benchgraph import start_closed_loop, start_sim_bench

#: 3.45 V of amplifier input, ~3.9 kV on the film: the incident's operating point.
HOLD_V = 3.45
FORCE_N = 4.0
SEED = 20261223


# ------------------------------------------------------------------ in-process
@pytest.fixture
def context():
    import rclpy
    from rclpy.context import Context
    ctx = Context()
    rclpy.init(context=ctx, domain_id=0, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    try:
        yield ctx
    finally:
        ctx.try_shutdown()


def _service(node, suffix):
    return next(s for s in node.services if s.srv_name.endswith(suffix))


def test_a_raising_callback_answers_a_failure_with_its_reason(context):
    from rclpy.node import Node
    node = Node('guarded', context=context, start_parameter_services=True)
    try:
        def broken(_request, _response):
            raise RuntimeError('the device is gone')
        node.create_service(Trigger, '~/broken', broken)
        rosutil.guard_services(node)
        rosutil.guard_services(node)  # idempotent: guarded once
        reply = _service(node, 'broken').callback(Trigger.Request(), Trigger.Response())
        assert reply.success is False and reply.message == 'RuntimeError: the device is gone'
        # rclpy raises on a parameter type that does not exist; guarded, that item is refused
        # and the others get their own results
        request = SetParameters.Request(parameters=[
            Parameter(name='use_sim_time', value=ParameterValue(type=200)),
            Parameter(name='use_sim_time', value=ParameterValue(
                type=ParameterType.PARAMETER_BOOL, bool_value=False)),
            Parameter(name='x', value=ParameterValue(type=200))])
        reply = _service(node, '/set_parameters').callback(request, SetParameters.Response())
        assert [r.successful for r in reply.results] == [False, True, False]
        assert '200 is not a valid Parameter.Type' in reply.results[0].reason
        request = SetParametersAtomically.Request(parameters=request.parameters)
        reply = _service(node, '/set_parameters_atomically').callback(
            request, SetParametersAtomically.Response())
        assert not reply.result.successful and reply.result.reason
    finally:
        node.destroy_node()


def test_a_lifecycle_transition_the_state_does_not_have_is_refused(context):
    from rclpy.lifecycle import LifecycleNode
    node = LifecycleNode('lifecycle_guarded', context=context)
    try:
        rosutil.guard_services(node)
        change = _service(node, '/change_state').callback

        def ask(transition_id=0, label=''):
            return change(ChangeState.Request(transition=Transition(id=transition_id, label=label)),
                          ChangeState.Response()).success

        assert ask(Transition.TRANSITION_CONFIGURE)
        assert ask(Transition.TRANSITION_ACTIVATE)
        # ACTIVE: unguarded, rclpy raises "Transition is not registered" out of the executor
        for transition_id in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_CLEANUP,
                              Transition.TRANSITION_ACTIVATE, Transition.TRANSITION_CREATE,
                              Transition.TRANSITION_UNCONFIGURED_SHUTDOWN,
                              Transition.TRANSITION_ON_CONFIGURE_SUCCESS, 99, 255):
            assert not ask(transition_id)
        assert not ask(label='configure') and not ask(label='no such transition')
        state = _service(node, '/get_state').callback(GetState.Request(), GetState.Response())
        assert state.current_state.id == State.PRIMARY_STATE_ACTIVE
        assert ask(label='deactivate')
    finally:
        node.destroy_node()


# ------------------------------------------------------------------ through the graph
def _ramp_up(bench, pub, value_v=HOLD_V):
    bench.ramp_to(pub, value_v)


class Commander:
    """A command stream at 50 Hz from a thread of the test, as a controller sends one."""

    def __init__(self, pub, value_v: float) -> None:
        self._pub, self.value_v = pub, value_v
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='commander', daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.02):
            self._pub.publish(Float64(data=self.value_v))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)


def test_invalid_transitions_while_energised_are_refused_and_the_output_holds(ros_graph):
    """The incident: ACTIVE at 3.45 V, a CONFIGURE request crashed the process (exit 1, no
    ramp, no reply). Now it answers success false with the reason, and nothing changes."""
    bench = start_sim_bench(ros_graph, hv_params={'command_timeout_s': 1.0}, composed=False)
    pub = bench.command_publisher()
    _ramp_up(bench, pub)
    commander = Commander(pub, HOLD_V)
    try:
        _refuse_invalid_transitions(bench)
    finally:
        commander.close()


def _refuse_invalid_transitions(bench) -> None:
    probe = bench.probe
    refused = [Transition(id=Transition.TRANSITION_CONFIGURE),
               Transition(id=Transition.TRANSITION_CLEANUP),
               Transition(id=Transition.TRANSITION_ACTIVATE),
               Transition(id=Transition.TRANSITION_UNCONFIGURED_SHUTDOWN),
               Transition(id=Transition.TRANSITION_INACTIVE_SHUTDOWN),
               Transition(id=Transition.TRANSITION_CREATE),
               Transition(id=Transition.TRANSITION_ON_ACTIVATE_SUCCESS),
               Transition(id=200), Transition(label='configure'), Transition(label='bogus')]
    for transition in refused:
        reply = probe.call(ChangeState, '/hv_amplifier/change_state',
                           ChangeState.Request(transition=transition))
        assert reply.success is False, transition
        assert bench.hv.alive()
    bench.hv.wait_output("change_state refused: transition id 1 is not available in state 'active'")
    state = probe.call(GetState, '/hv_amplifier/get_state', GetState.Request())
    assert state.current_state.id == State.PRIMARY_STATE_ACTIVE
    time.sleep(0.1)  # a window in which a fault or a ramp would show on the wires
    assert bench.output_v() == pytest.approx(HOLD_V)
    assert bench.hv_fault() is None
    assert 'Traceback' not in bench.hv.output()
    # the valid one still works, and ramps down
    reply = probe.call(ChangeState, '/hv_amplifier/change_state',
                       ChangeState.Request(transition=Transition(id=Transition.TRANSITION_DEACTIVATE)))
    assert reply.success and bench.output_v() == 0.0


def _invalid_values(rng: random.Random, declared_type: int, descriptor) -> list[ParameterValue]:
    """Values a parameter of ``declared_type`` must refuse: every other type, NaN and the
    infinities, beyond its range, huge arrays, a type code that does not exist."""
    T = ParameterType
    other_types = [
        ParameterValue(type=T.PARAMETER_BOOL, bool_value=True),
        ParameterValue(type=T.PARAMETER_INTEGER, integer_value=rng.choice([2**63 - 1, -2**63, 7])),
        ParameterValue(type=T.PARAMETER_DOUBLE, double_value=rng.choice([1.0, 1e-320, 1e308])),
        ParameterValue(type=T.PARAMETER_STRING, string_value=rng.choice(['', 'nan', 'x' * 5000, 'é\u2603'])),
        ParameterValue(type=T.PARAMETER_BYTE_ARRAY, byte_array_value=[bytes([rng.randrange(256)])] * 2000),
        ParameterValue(type=T.PARAMETER_BOOL_ARRAY, bool_array_value=[True] * 1000),
        ParameterValue(type=T.PARAMETER_INTEGER_ARRAY, integer_array_value=[rng.randrange(-9, 9)] * 5000),
        ParameterValue(type=T.PARAMETER_DOUBLE_ARRAY, double_array_value=[math.nan] * 5000),
        ParameterValue(type=T.PARAMETER_STRING_ARRAY, string_array_value=['a'] * 500),
    ]
    values = [v for v in other_types if v.type != declared_type]
    values += [ParameterValue(type=T.PARAMETER_NOT_SET),            # undeclaring it
               ParameterValue(type=rng.choice([10, 42, 255]))]     # a type that does not exist
    if declared_type == T.PARAMETER_DOUBLE:
        values += [ParameterValue(type=T.PARAMETER_DOUBLE, double_value=x)
                   for x in (math.nan, math.inf, -math.inf)]
    if descriptor.floating_point_range:
        r = descriptor.floating_point_range[0]
        if math.isfinite(r.to_value):
            values.append(ParameterValue(type=T.PARAMETER_DOUBLE,
                                         double_value=r.to_value * 2.0 + 1.0))
        if math.isfinite(r.from_value):
            values.append(ParameterValue(type=T.PARAMETER_DOUBLE,
                                         double_value=r.from_value - abs(r.from_value) - 1.0))
    if descriptor.integer_range:
        r = descriptor.integer_range[0]
        if r.to_value < 2**63 - 1:
            values.append(ParameterValue(type=T.PARAMETER_INTEGER, integer_value=r.to_value + 1))
        if r.from_value > -2**63:
            values.append(ParameterValue(type=T.PARAMETER_INTEGER, integer_value=r.from_value - 1))
    return values


def _fuzz_node(probe, node: str, rng: random.Random, answered: list) -> None:
    """Every parameter and lifecycle service of ``node`` asked invalid and random things."""
    def call(srv, suffix, request):
        # Every request here is refused or only reads, so sending it again is harmless: a
        # new client's first reply is lost when the server answered before the client's
        # reply reader had matched the server's reply writer (discovery, slow when busy).
        reply = probe.call(srv, f'{node}/{suffix}', request, timeout=15.0,
                           resend_after_s=RESEND_AFTER_S)
        answered.append((node, suffix))
        return reply

    names = list(call(ListParameters, 'list_parameters', ListParameters.Request()).result.names)
    assert names, node
    descriptors = call(DescribeParameters, 'describe_parameters',
                       DescribeParameters.Request(names=names)).descriptors
    before = call(GetParameters, 'get_parameters', GetParameters.Request(names=names)).values
    unknown = ['no_such_parameter', '', '.', '..', '/absolute', 'a' * 300, 'serial.', '~x',
               'x' * 5 + '\u00e9']
    for suffix, srv in (('get_parameters', GetParameters), ('describe_parameters', DescribeParameters),
                        ('get_parameter_types', GetParameterTypes)):
        call(srv, suffix, srv.Request(names=unknown + rng.sample(names, min(3, len(names)))))
        call(srv, suffix, srv.Request(names=['p'] * 5000))
    for prefixes, depth in (([], 2**64 - 1), (['', '.', 'serial'], 0), (['a' * 1000], 7)):
        call(ListParameters, 'list_parameters', ListParameters.Request(prefixes=prefixes, depth=depth))

    set_items = []
    for descriptor in descriptors:
        for value in _invalid_values(rng, descriptor.type, descriptor):
            set_items.append(Parameter(name=descriptor.name, value=value))
        if descriptor.read_only:  # its own value again: refused, it is read-only
            set_items.append(Parameter(name=descriptor.name, value=before[names.index(descriptor.name)]))
    for name in unknown:
        set_items.append(Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                                    double_value=1.0)))
    rng.shuffle(set_items)
    for start in range(0, len(set_items), 25):
        batch = set_items[start:start + 25]
        results = call(SetParameters, 'set_parameters', SetParameters.Request(parameters=batch)).results
        assert len(results) == len(batch)
        for item, result in zip(batch, results):
            assert not result.successful, (node, item.name, item.value)
            assert result.reason, (node, item.name)
        atomic = call(SetParametersAtomically, 'set_parameters_atomically',
                      SetParametersAtomically.Request(parameters=batch[:5])).result
        assert not atomic.successful and atomic.reason
    after = call(GetParameters, 'get_parameters', GetParameters.Request(names=names)).values
    assert after == before, f'{node}: an invalid request changed a parameter'

    services = dict(probe.node.get_service_names_and_types())
    if f'{node}/change_state' in services:
        state = call(GetState, 'get_state', GetState.Request()).current_state
        available = {t.transition.id for t in call(GetAvailableTransitions, 'get_available_transitions',
                                                   GetAvailableTransitions.Request()).available_transitions}
        call(GetAvailableTransitions, 'get_transition_graph', GetAvailableTransitions.Request())
        call(GetAvailableStates, 'get_available_states', GetAvailableStates.Request())
        invalid = [i for i in range(256) if i not in available]
        for transition_id in rng.sample(invalid, 12):
            reply = call(ChangeState, 'change_state',
                         ChangeState.Request(transition=Transition(id=transition_id)))
            assert not reply.success, (node, transition_id)
        for label in ('bogus', '', 'x' * 2000, 'configure', 'activate'):
            transition = Transition(id=rng.choice(invalid), label=label)
            if label and any(t.transition.label == label for t in call(
                    GetAvailableTransitions, 'get_available_transitions',
                    GetAvailableTransitions.Request()).available_transitions):
                continue
            assert not call(ChangeState, 'change_state',
                            ChangeState.Request(transition=transition)).success
        assert call(GetState, 'get_state', GetState.Request()).current_state.id == state.id


def test_fuzzing_every_service_while_holding_a_force_kills_nothing(ros_graph):
    rng = random.Random(SEED)
    bench, controller, states, setpoint = start_closed_loop(ros_graph, composed=False)
    probe = bench.probe
    setpoint.publish(Float64(data=FORCE_N))
    states.wait_for(lambda m: len(m) > 500 and abs(
        sum(s.measured_force_n for s in m[-200:]) / 200 - FORCE_N) < 0.05, 30.0,
        f'the loop holding {FORCE_N} N')
    energised_v = bench.output_v()
    assert energised_v > 1.0
    start = time.monotonic()
    dac_start = len(bench.dac)
    answered: list = []
    nodes = ['/hv_amplifier', '/force_controller', '/load_cell', '/plant']
    for node in nodes:
        _fuzz_node(probe, node, rng, answered)
    # the one service request without arguments that is harmless while holding: no fault
    # latched, so the reset changes nothing (tare and the plant's reset are real actions)
    reply = probe.call(Trigger, '/hv_amplifier/reset', Trigger.Request())
    assert reply.message == 'no fault latched'
    elapsed = time.monotonic() - start
    print(f'fuzz: {len(answered)} requests to {len(nodes)} nodes answered in {elapsed:.1f} s, '
          f'output held at {bench.output_v():.3f} V')
    for process in (bench.hv, bench.plant, bench.load_cell, controller):
        assert process.alive()
        assert 'Traceback' not in process.output()
    limit_v = HvSafetySettings().v_sig_limit_v
    assert max(m.data for m in bench.dac.snapshot()[0][dac_start:]) <= limit_v + 1e-9
    assert bench.hv_fault() is None
    state = probe.call(GetState, '/hv_amplifier/get_state', GetState.Request())
    assert state.current_state.id == State.PRIMARY_STATE_ACTIVE
    recent = states.wait_count(len(states) + 300, 10.0)[-300:]
    assert abs(sum(s.measured_force_n for s in recent) / len(recent) - FORCE_N) < 0.1
    assert bench.output_v() > 1.0

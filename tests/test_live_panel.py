"""``ros2 run deap_bench live --ros-args -p operator:=true``: the live view as an operator panel.

Against the composed bench with its controller, seen from a Foxglove client
(:class:`deap_bench.live_client.FoxgloveClient`) as the Foxglove app drives it:

* parameters are read and set through the nodes' own services; a value a
  node refuses comes back as an error status with the node's reason, and the
  panel then shows the value the node still holds;
* the set point is the one topic the panel publishes, in JSON or CDR, within
  the controller's bounds; the HV command topic is refused when advertised,
  and nothing the client sends on it reaches the graph;
* the bench's Trigger services are advertised and answer; the connection
  graph names who publishes the load cell's stream.
"""

from __future__ import annotations

import contextlib
import json
import struct
import time

from std_msgs.msg import Float64
from test_live_graph import free_port, start_live

from deap_bench.live_client import FoxgloveClient, ServiceResponse
from deap_common import rosutil
from deap_testing.benchgraph import CONTROLLER_TEST_DEFAULTS, start_sim_bench

OPERATOR_CAPABILITIES = {'parameters', 'clientPublish', 'services', 'connectionGraph'}


def _panel(ros_graph):
    bench = start_sim_bench(ros_graph, composed=True, controller_params=dict(CONTROLLER_TEST_DEFAULTS),
                            wrench_decoded=True, watch_dac=False)
    port = free_port()
    start_live(ros_graph, port, operator=True)
    return bench, port


def _wait(client: FoxgloveClient, accept, timeout_s: float, what: str):
    """The first item the server sends that ``accept`` takes; the others are skipped."""
    return _wait_all(client, {what: accept}, timeout_s)[what]


def _wait_all(client: FoxgloveClient, accepts: dict, timeout_s: float) -> dict:
    """The first item each of ``accepts`` takes, in whatever order they come."""
    got: dict = {}
    deadline = time.monotonic() + timeout_s
    while len(got) < len(accepts):
        if time.monotonic() > deadline:
            raise AssertionError(f'timed out after {timeout_s:g} s; still waiting for {set(accepts) - set(got)}')
        try:
            item = client.receive(deadline=deadline)
        except TimeoutError:
            continue
        got.update({key: item for key, accept in accepts.items() if key not in got and accept(item)})
    return got


def _op(name: str, **fields):
    return lambda item: isinstance(item, dict) and item.get('op') == name and all(
        item.get(k) == v for k, v in fields.items())


def _error_status(text: str):
    return lambda item: (isinstance(item, dict) and item.get('op') == 'status' and item.get('level') == 2
                         and text in item.get('message', ''))


def test_the_panel_sets_parameters_through_the_nodes_and_shows_their_refusals(ros_graph):
    _bench, port = _panel(ros_graph)
    with FoxgloveClient('127.0.0.1', port, timeout_s=30.0) as client:
        assert OPERATOR_CAPABILITIES <= set(client.server_info['capabilities']), client.server_info
        name = '/force_controller.measurement_lowpass_hz'
        client.send_json({'op': 'getParameters', 'parameterNames': [name], 'id': 'get'})
        got = _wait(client, _op('parameterValues', id='get'), 30.0, 'the parameter values')
        assert [(p['name'], p['value']) for p in got['parameters']] == [(name, 3.0)]

        client.send_json({'op': 'setParameters', 'id': 'set',
                          'parameters': [{'name': name, 'value': 4.5, 'type': 'float64'}]})
        got = _wait(client, _op('parameterValues', id='set'), 30.0, 'the values after the set')
        assert [(p['name'], p['value']) for p in got['parameters']] == [(name, 4.5)]
        held = ros_graph.probe.get_parameters('/force_controller', ['measurement_lowpass_hz'])
        assert held == {'measurement_lowpass_hz': 4.5}

        # beyond the node's range: its refusal on the panel, and the value it still holds
        client.send_json({'op': 'setParameters', 'id': 'refused',
                          'parameters': [{'name': name, 'value': 900.0, 'type': 'float64'}]})
        got = _wait_all(client, {'status': _error_status('refused'),
                                 'values': _op('parameterValues', id='refused')}, 30.0)
        assert name in got['status']['message'] and '900' in got['status']['message'], got['status']
        assert [(p['name'], p['value']) for p in got['values']['parameters']] == [(name, 4.5)]

        # every node's parameters when none are named, as the Parameters panel asks
        client.send_json({'op': 'getParameters', 'parameterNames': [], 'id': 'all'})
        names = {p['name'] for p in _wait(client, _op('parameterValues', id='all'), 30.0, 'all values')['parameters']}
        assert {'/hv_amplifier.slew_rate_v_per_s', '/load_cell.stale_timeout_s', name} <= names


def test_the_panel_publishes_only_the_set_point_within_the_controllers_bounds(ros_graph):
    _bench, port = _panel(ros_graph)
    probe = ros_graph.probe
    setpoints = probe.subscribe(Float64, '/force_setpoint', rosutil.RELIABLE_QOS)
    with FoxgloveClient('127.0.0.1', port, timeout_s=30.0) as client:
        command = client.advertise('/hv_amplifier/command', 'json', 'std_msgs/msg/Float64')
        _wait(client, _error_status('/force_setpoint only'), 30.0, 'the refusal of the HV command topic')
        client.publish(command, json.dumps({'data': 9.0}).encode())

        channel = client.advertise('/force_setpoint', 'json', 'std_msgs/msg/Float64')
        probe.wait_until(lambda: any(i.node_name == 'live' for i in
                                     probe.node.get_publishers_info_by_topic('/force_setpoint')),
                         30.0, 'the live view publishing the set point')
        # sent again until the probe has it, as an operator clicks again: the live view's writer may
        # not have matched the probe's reader yet when the probe first sees it
        deadline = time.monotonic() + 30.0
        while not any(m.data == 3.5 for m in setpoints.snapshot()[0]):
            assert time.monotonic() < deadline, 'the set point 3.5 N never reached the probe'
            client.publish(channel, json.dumps({'data': 3.5}).encode())
            with contextlib.suppress(AssertionError):
                setpoints.wait_for(lambda msgs: any(m.data == 3.5 for m in msgs), 1.0, 'the set point 3.5 N')

        client.publish(channel, json.dumps({'data': 9.0}).encode())       # above setpoint_max_n
        status = _wait(client, _error_status('not sent'), 30.0, 'the refusal of 9 N')
        assert '9 N' in status['message'] and '2-5 N' in status['message'], status
        cdr = client.advertise('/force_setpoint', 'cdr', 'std_msgs/msg/Float64')
        client.publish(cdr, b'\x00\x01\x00\x00' + struct.pack('<d', 3.75))
        setpoints.wait_for(lambda msgs: any(m.data == 3.75 for m in msgs), 30.0, 'the set point 3.75 N (CDR)')

    # what reached the graph: the two set points, in order; never 9 N, nothing from the panel on the command
    assert [m.data for m in setpoints.snapshot()[0] if m.data in (3.5, 3.75, 9.0)][-2:] == [3.5, 3.75]
    assert 9.0 not in [m.data for m in setpoints.snapshot()[0]]
    assert not any(i.node_name == 'live' for i in probe.node.get_publishers_info_by_topic('/hv_amplifier/command'))


def test_the_panel_calls_the_bench_services_and_shows_the_graph(ros_graph):
    _bench, port = _panel(ros_graph)
    with FoxgloveClient('127.0.0.1', port, timeout_s=30.0) as client:
        services = client.wait_services(['/load_cell/tare', '/hv_amplifier/reset'], timeout_s=30.0)
        assert services['/load_cell/tare']['type'] == 'std_srvs/srv/Trigger'
        call = client.call_service('/load_cell/tare', b'{}')
        response = _wait(client, lambda i: isinstance(i, ServiceResponse) and i.call_id == call
                         or _op('serviceCallFailure', callId=call)(i), 30.0, 'the tare response')
        assert isinstance(response, ServiceResponse), response
        body = json.loads(response.payload)
        assert response.encoding == 'json' and body['success'] is True and 'offset' in body['message'], body

        client.send_json({'op': 'subscribeConnectionGraph'})

        def names_the_load_cell(item) -> bool:     # the first update may be the graph before the panel's
            return _op('connectionGraphUpdate')(item) and any(
                t['name'] == '/load_cell/wrench' for t in item.get('publishedTopics', []))
        update = _wait(client, names_the_load_cell, 30.0, 'the connection graph')
        published = {t['name']: t['publisherIds'] for t in update['publishedTopics']}
        assert '/load_cell' in published['/load_cell/wrench'], update
        served = {s['name']: s['providerIds'] for s in update.get('advertisedServices', [])}
        assert '/hv_amplifier' in served.get('/hv_amplifier/reset', []), update

"""The operator panel's checks (deap_bench.live_operator), without ROS."""

from __future__ import annotations

import json
import struct

import pytest

from deap_bench.live_operator import (
    advertise_refusal,
    coerce_parameter_value,
    decode_float64,
    parameter_name,
    setpoint_refusal,
    split_parameter_name,
    trigger_response_json,
)


def test_parameter_names_are_the_nodes_full_name_and_the_parameter():
    assert parameter_name('/bench1/hv_amplifier', 'slew_rate_v_per_s') == '/bench1/hv_amplifier.slew_rate_v_per_s'
    assert split_parameter_name('/bench1/hv_amplifier.slew_rate_v_per_s') == (
        '/bench1/hv_amplifier', 'slew_rate_v_per_s')
    assert split_parameter_name('/load_cell.serial.port') == ('/load_cell', 'serial.port')   # dotted parameters
    for bad in ('slew_rate_v_per_s', 'hv_amplifier.slew', '/hv_amplifier', '/hv_amplifier.', '/.x'):
        with pytest.raises(ValueError, match='/node.parameter'):
            split_parameter_name(bad)


def test_only_the_set_point_may_be_advertised():
    setpoint = '/bench1/force_setpoint'
    assert advertise_refusal(setpoint, 'std_msgs/msg/Float64', 'json', setpoint) is None
    assert advertise_refusal(setpoint, 'std_msgs/msg/Float64', 'cdr', setpoint) is None
    assert advertise_refusal(setpoint, '', 'json', setpoint) is None       # a client may leave the schema out
    assert 'HV command' in advertise_refusal('/bench1/hv_amplifier/command', 'std_msgs/msg/Float64', 'json', setpoint)
    assert 'only' in advertise_refusal('/force_setpoint', 'std_msgs/msg/Float64', 'json', setpoint)  # another bench's
    assert 'not std_msgs/msg/String' in advertise_refusal(setpoint, 'std_msgs/msg/String', 'json', setpoint)
    assert 'protobuf' in advertise_refusal(setpoint, 'std_msgs/msg/Float64', 'protobuf', setpoint)


def test_a_set_point_decodes_from_json_and_both_cdr_byte_orders():
    assert decode_float64('json', b'{"data": 3.5}') == 3.5
    assert decode_float64('json', b'{"data": 4}') == 4.0
    assert decode_float64('cdr', b'\x00\x01\x00\x00' + struct.pack('<d', 3.25)) == 3.25
    assert decode_float64('cdr', b'\x00\x00\x00\x00' + struct.pack('>d', 3.25)) == 3.25
    for encoding, data, why in [('json', b'{"data": "3.5"}', 'number'), ('json', b'{"data": true}', 'number'),
                                ('json', b'[3.5]', 'number'), ('json', b'3.5}', 'not JSON'),
                                ('json', b'\xff', 'not JSON'), ('json', b'{"data": NaN}', 'finite'),
                                ('cdr', b'\x00\x01\x00\x00\x00', 'not a CDR'),
                                ('cdr', b'\x01\x01\x00\x00' + bytes(8), 'not a CDR'),
                                ('cdr', b'\x00\x01\x00\x00' + struct.pack('<d', float('inf')), 'finite'),
                                ('ros1', b'', 'not understood')]:
        with pytest.raises(ValueError, match=why):
            decode_float64(encoding, data)


def test_the_set_point_keeps_the_controllers_bounds():
    assert setpoint_refusal(3.5, 2.0, 5.0) is None
    assert setpoint_refusal(2.0, 2.0, 5.0) is None and setpoint_refusal(5.0, 2.0, 5.0) is None
    assert setpoint_refusal(9.0, 2.0, 5.0) == ('set point 9 N not sent: the controller takes 2-5 N '
                                               '(its setpoint_min_n, setpoint_max_n)')
    assert setpoint_refusal(1.99, 2.0, 5.0) is not None


def test_parameter_values_take_the_type_the_node_holds():
    assert coerce_parameter_value(3, 4) == 4.0 and isinstance(coerce_parameter_value(3, 4), float)
    assert coerce_parameter_value(2, 3.0) == 3 and isinstance(coerce_parameter_value(2, 3.0), int)
    assert coerce_parameter_value(1, True) is True
    assert coerce_parameter_value(4, 'sim') == 'sim'
    assert coerce_parameter_value(8, [1, 2.5]) == [1.0, 2.5]
    assert coerce_parameter_value(9, ['a']) == ['a']
    for type_code, value in [(2, 3.5), (1, 1), (3, True), (3, 'x'), (4, 3), (7, 'x'), (8, [1, 'x']), (0, 1)]:
        with pytest.raises(ValueError):
            coerce_parameter_value(type_code, value)


def test_a_trigger_response_is_the_json_the_panel_reads():
    assert json.loads(trigger_response_json(True, 'offset set')) == {'success': True, 'message': 'offset set'}

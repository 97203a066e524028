"""``ros2 param get/set/list/describe/dump/load`` (ros2param's output and exit status)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

import rclpy
import yaml
from rcl_interfaces.msg import Parameter, ParameterType
from rclpy.parameter import get_parameter_value, parameter_dict_from_yaml_file, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

from .graph import WAIT_S, Graph, absolute

#: ``ros2 param get``'s label per type, and the field of ParameterValue it prints.
_GET = {
    ParameterType.PARAMETER_BOOL: ('Boolean value is:', 'bool_value'),
    ParameterType.PARAMETER_INTEGER: ('Integer value is:', 'integer_value'),
    ParameterType.PARAMETER_DOUBLE: ('Double value is:', 'double_value'),
    ParameterType.PARAMETER_STRING: ('String value is:', 'string_value'),
    ParameterType.PARAMETER_BYTE_ARRAY: ('Byte values are:', 'byte_array_value'),
    ParameterType.PARAMETER_BOOL_ARRAY: ('Boolean values are:', 'bool_array_value'),
    ParameterType.PARAMETER_INTEGER_ARRAY: ('Integer values are:', 'integer_array_value'),
    ParameterType.PARAMETER_DOUBLE_ARRAY: ('Double values are:', 'double_array_value'),
    ParameterType.PARAMETER_STRING_ARRAY: ('String values are:', 'string_array_value'),
}
TYPE_NAMES = {
    ParameterType.PARAMETER_BOOL: 'boolean', ParameterType.PARAMETER_INTEGER: 'integer',
    ParameterType.PARAMETER_DOUBLE: 'double', ParameterType.PARAMETER_STRING: 'string',
    ParameterType.PARAMETER_BYTE_ARRAY: 'byte array', ParameterType.PARAMETER_BOOL_ARRAY: 'boolean array',
    ParameterType.PARAMETER_INTEGER_ARRAY: 'integer array', ParameterType.PARAMETER_DOUBLE_ARRAY: 'double array',
    ParameterType.PARAMETER_STRING_ARRAY: 'string array', ParameterType.PARAMETER_NOT_SET: 'not set',
}


def add_arguments(sub: argparse._SubParsersAction) -> None:
    def verb(name: str, help_: str, *positional: str) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_)
        p.add_argument('node_name', nargs='?' if name == 'list' else None, help='Name of the ROS node')
        for arg in positional:
            p.add_argument(arg, nargs='*' if arg == 'parameter_names' else None)
        p.add_argument('--include-hidden-nodes', action='store_true', help='Consider hidden nodes as well')
        p.add_argument('--timeout', type=float, default=WAIT_S,
                       help=f'Wait for the node this long [s] (default: {WAIT_S:g}; there is no daemon)')
        return p
    verb('get', 'Get parameter', 'parameter_name').add_argument('--hide-type', action='store_true')
    verb('set', 'Set parameter', 'parameter_name', 'value')
    p = verb('list', 'Output a list of available parameters')
    p.add_argument('--param-type', action='store_true', help='Print parameter types with parameter names')
    verb('describe', 'Show descriptive information about declared parameters', 'parameter_names')
    verb('dump', 'Show all of the parameters of a node in a YAML file format')
    p = verb('load', 'Load parameter file for a node', 'parameter_file')
    p.add_argument('--no-use-wildcard', action='store_true')


def main(args: argparse.Namespace) -> str | int | None:
    node_name = absolute(args.node_name) if args.node_name else None
    with Graph() as graph:
        if args.verb == 'list' and node_name is None:
            graph.settle()
            return _list_all(graph, args)
        if not graph.has_node(node_name, args.include_hidden_nodes, args.timeout):
            return 'Node not found'
        client = AsyncParameterClient(graph.node, node_name)
        if not client.wait_for_services(timeout_sec=WAIT_S):
            return f'Wait for service timed out waiting for parameter services for node {node_name}'
        return _VERBS[args.verb](graph, client, node_name, args)


def _result(graph: Graph, future: Any) -> Any:
    rclpy.spin_until_future_complete(graph.node, future, timeout_sec=WAIT_S)
    if not future.done() or future.result() is None:
        raise RuntimeError(f'Exception while calling service: {future.exception()}')
    return future.result()


def _get(graph: Graph, client: AsyncParameterClient, node_name: str, args: argparse.Namespace) -> str | None:
    response = _result(graph, client.get_parameters([args.parameter_name]))
    if not response.values:
        return 'Parameter not set'
    pvalue = response.values[0]
    if pvalue.type == ParameterType.PARAMETER_NOT_SET:
        label, value = 'Parameter not set.', None
    elif pvalue.type in _GET:
        label, field = _GET[pvalue.type]
        value = getattr(pvalue, field)
        if hasattr(value, 'tolist') and pvalue.type in (ParameterType.PARAMETER_INTEGER_ARRAY,
                                                        ParameterType.PARAMETER_DOUBLE_ARRAY):
            value = value.tolist()
    else:
        return f"Unknown parameter type '{pvalue.type}'"
    if args.hide_type:
        print(value)
    elif value is not None:
        print(label, value)
    else:
        print(label)
    return None


def _set(graph: Graph, client: AsyncParameterClient, node_name: str, args: argparse.Namespace) -> None:
    parameter = Parameter(name=args.parameter_name, value=get_parameter_value(string_value=args.value))
    result = _result(graph, client.set_parameters([parameter])).results[0]
    if result.successful:
        print('Set parameter successful' + (': ' + result.reason if result.reason else ''))
    else:
        print('Setting parameter failed' + (': ' + result.reason if result.reason else ''), file=sys.stderr)


def _names(graph: Graph, client: AsyncParameterClient) -> list[str]:
    return sorted(_result(graph, client.list_parameters()).result.names)


def _list_one(graph: Graph, client: AsyncParameterClient, node_name: str, args: argparse.Namespace,
              header: bool = False) -> None:
    names = _names(graph, client)
    if header and names:
        print(f'{node_name}:')
    types = {}
    if args.param_type and names:
        types = {d.name: TYPE_NAMES[d.type] for d in _result(graph, client.describe_parameters(names)).descriptors}
    for name in names:
        print(f'  {name} (type: {types[name]})' if args.param_type else f'  {name}')


def _list_all(graph: Graph, args: argparse.Namespace) -> None:
    for node_name in sorted(graph.node_names(args.include_hidden_nodes)):
        client = AsyncParameterClient(graph.node, node_name)
        if not client.wait_for_services(timeout_sec=1.0):
            print(f'Wait for service timed out waiting for parameter services for node {node_name}')
            continue
        _list_one(graph, client, node_name, args, header=True)


def _describe(graph: Graph, client: AsyncParameterClient, node_name: str, args: argparse.Namespace) -> None:
    for d in _result(graph, client.describe_parameters(args.parameter_names or [])).descriptors:
        print('Parameter name:', d.name)
        print('  Type:', TYPE_NAMES[d.type])
        if d.description:
            print('  Description:', d.description)
        print('  Constraints:')
        if d.read_only:
            print('    Read only: true')
        ranges = list(d.floating_point_range) + list(d.integer_range)
        if ranges:
            print('    Min value:', ranges[0].from_value)
            print('    Max value:', ranges[0].to_value)
            if ranges[0].step:
                print('    Step:', ranges[0].step)
        if d.additional_constraints:
            print('    Additional constraints:', d.additional_constraints)


def _dump(graph: Graph, client: AsyncParameterClient, node_name: str, args: argparse.Namespace) -> None:
    names = _names(graph, client)
    values = _result(graph, client.get_parameters(names)).values
    params: dict[str, Any] = {}
    for name, value in zip(names, values):
        *groups, leaf = name.split('.')
        into = params
        for group in groups:
            into = into.setdefault(group, {})
        into[leaf] = parameter_value_to_python(value)
    print(yaml.dump({node_name: {'ros__parameters': params}}, default_flow_style=False))


def _load(graph: Graph, client: AsyncParameterClient, node_name: str, args: argparse.Namespace) -> None:
    wildcard = not args.no_use_wildcard
    parameters = list(parameter_dict_from_yaml_file(args.parameter_file, wildcard).values())
    response = _result(graph, client.load_parameter_file(args.parameter_file, wildcard))
    for parameter, result in zip(parameters, response.results):
        ok = 'successful' if result.successful else 'failed'
        print(f'Set parameter {parameter.name} {ok}' + (': ' + result.reason if result.reason else ''),
              file=sys.stdout if result.successful else sys.stderr)


_VERBS = {'get': _get, 'set': _set, 'list': _list_one, 'describe': _describe, 'dump': _dump, 'load': _load}

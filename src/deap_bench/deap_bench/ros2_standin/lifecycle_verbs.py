"""``ros2 lifecycle nodes/get/set`` (ros2lifecycle's output and exit status)."""

from __future__ import annotations

import argparse
import sys

from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions, GetState

from .graph import Graph, absolute


def add_arguments(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser('nodes', help='Output a list of nodes with lifecycle')
    p.add_argument('-a', '--all', action='store_true', help='Display all nodes even hidden ones')
    p.add_argument('-c', '--count-nodes', action='store_true', help='Only display the number of nodes discovered')
    p = sub.add_parser('get', help='Get lifecycle state for one or more nodes')
    p.add_argument('node_name', nargs='?', help='Name of the ROS node')
    p.add_argument('--include-hidden-nodes', action='store_true', help='Consider hidden nodes as well')
    p = sub.add_parser('set', help='Trigger lifecycle state transition')
    p.add_argument('node_name', help='Name of the ROS node')
    p.add_argument('--include-hidden-nodes', action='store_true', help='Consider hidden nodes as well')
    p.add_argument('transition', help='The lifecycle transition')


def _lifecycle_nodes(graph: Graph, include_hidden: bool) -> list[str]:
    services = dict(graph.services(include_hidden))
    return [n for n in graph.node_names(include_hidden)
            if 'lifecycle_msgs/srv/GetState' in services.get(f'{n}/get_state', ())]


def main(args: argparse.Namespace) -> str | int | None:
    with Graph() as graph:
        if args.verb == 'nodes':
            graph.settle()
            names = sorted(set(_lifecycle_nodes(graph, args.all)))
            if args.count_nodes:
                print(len(names))
            elif names:
                print(*names, sep='\n')
            return None
        include_hidden = args.include_hidden_nodes
        node_name = absolute(args.node_name) if args.node_name else None
        if node_name is None:
            graph.settle()
            return _get_all(graph, _lifecycle_nodes(graph, include_hidden))
        if not graph.wait_for(lambda: node_name in _lifecycle_nodes(graph, include_hidden)):
            return 'Node not found'
        if args.verb == 'get':
            state = graph.call(GetState, f'{node_name}/get_state', GetState.Request())
            if state is None:
                print(f"Exception while calling service of node '{node_name}': no answer", file=sys.stderr)
                return 1
            print(f'{state.current_state.label} [{state.current_state.id}]')
            return None
        return _set(graph, node_name, args.transition)


def _get_all(graph: Graph, names: list[str]) -> None:
    for name in sorted(names):
        state = graph.call(GetState, f'{name}/get_state', GetState.Request())
        if state is None:
            print(f"Exception while calling service of node '{name}': no answer", file=sys.stderr)
        else:
            print(f'{name}: {state.current_state.label} [{state.current_state.id}]')


def _set(graph: Graph, node_name: str, wanted: str) -> str | None:
    available = graph.call(GetAvailableTransitions, f'{node_name}/get_available_transitions',
                           GetAvailableTransitions.Request())
    if available is None:
        return f"Exception while calling service of node '{node_name}': no answer"
    transitions = [t.transition for t in available.available_transitions]
    chosen = next((t for t in transitions if t.label == wanted), None) or \
        next((t for t in transitions if str(t.id) == wanted), None)
    if chosen is None:
        return 'Unknown transition requested, available ones are:' + ''.join(
            f'\n- {t.label} [{t.id}]' for t in transitions)
    result = graph.call(ChangeState, f'{node_name}/change_state', ChangeState.Request(transition=chosen),
                        timeout_s=None)
    if result is None:
        print(f"Exception while calling service of node '{node_name}': no answer", file=sys.stderr)
    elif result.success:
        print('Transitioning successful')
    else:
        print('Transitioning failed', file=sys.stderr)
    return None

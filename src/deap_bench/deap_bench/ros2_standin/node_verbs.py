"""``ros2 node list/info`` (ros2node's output and exit status)."""

from __future__ import annotations

import argparse
import sys

from .graph import Graph, absolute, hidden


def add_arguments(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser('list', help='Output a list of available nodes')
    p.add_argument('-a', '--all', action='store_true', help='Display all nodes even hidden ones')
    p.add_argument('-c', '--count-nodes', action='store_true', help='Only display the number of nodes discovered')
    p = sub.add_parser('info', help='Output information about a node')
    p.add_argument('node_name', help='Node name to request information')
    p.add_argument('--include-hidden', action='store_true', help='Display hidden topics, services, and actions as well')


def main(args: argparse.Namespace) -> str | None:
    with Graph() as graph:
        if args.verb == 'list':
            graph.settle()
            names = sorted(graph.node_names(args.all))
            if args.count_nodes:
                print(len(names))
            elif names:
                if len(set(names)) != len(names):
                    print('WARNING: Be aware that there are nodes in the graph that share an exact '
                          'name, which can have unintended side effects.', file=sys.stderr)
                print(*names, sep='\n')
            return None
        name = absolute(args.node_name)
        if not graph.has_node(name, args.include_hidden):
            return f"Unable to find node '{args.node_name}'"
        graph.settle()
        count = graph.node_names(args.include_hidden).count(name)
        if count > 1:
            print(f'There are {count} nodes in the graph with the exact name "{name}". You are seeing '
                  'information about only one of them.', file=sys.stderr)
        _info(graph, args.node_name, args.include_hidden)
        return None


def _info(graph: Graph, full_name: str, include_hidden: bool) -> None:
    namespace, _, name = absolute(full_name).rpartition('/')
    namespace = namespace or '/'
    node = graph.node
    print(full_name)
    sections = (('Subscribers', node.get_subscriber_names_and_types_by_node),
                ('Publishers', node.get_publisher_names_and_types_by_node),
                ('Service Servers', node.get_service_names_and_types_by_node),
                ('Service Clients', node.get_client_names_and_types_by_node))
    for title, query in sections:
        print(f'  {title}:')
        entries = [(n, t) for n, t in query(name, namespace) if include_hidden or not hidden(n)]
        print(*[f'    {n}: {", ".join(t)}' for n, t in entries], sep='\n')
    for title in ('Action Servers', 'Action Clients'):   # the bench has no actions
        print(f'  {title}:')
        print()

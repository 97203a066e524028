"""``ros2 service list/call`` (ros2service's output and exit status)."""

from __future__ import annotations

import argparse
import time

import rclpy
import yaml

from .graph import Graph
from .messages import message_type, set_fields


def add_arguments(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser('list', help='Output a list of available services')
    p.add_argument('-t', '--show-types', action='store_true', help='Additionally show the service type')
    p.add_argument('-c', '--count-services', action='store_true', help='Only display the number of services discovered')
    p.add_argument('--include-hidden-services', action='store_true', help='Consider hidden services as well')
    p = sub.add_parser('call', help='Call a service')
    p.add_argument('service_name', help="Name of the ROS service to call to (e.g. '/add_two_ints')")
    p.add_argument('service_type', help="Type of the ROS service (e.g. 'std_srvs/srv/Empty')")
    p.add_argument('values', nargs='?', default='{}', help='Values to fill the service request with in YAML format')
    p.add_argument('-r', '--rate', metavar='N', type=float, help='Repeat the call at a specific rate in Hz')


def main(args: argparse.Namespace) -> str | None:
    if args.verb == 'list':
        with Graph() as graph:
            graph.settle()
            services = sorted(graph.services(args.include_hidden_services))
        if args.count_services:
            print(len(services))
        for name, types in services if not args.count_services else ():
            print(f'{name} [{", ".join(types)}]' if args.show_types else name)
        return None
    return _call(args)


def _call(args: argparse.Namespace) -> str | None:
    if args.rate is not None and args.rate <= 0:
        return 'rate must be greater than zero'
    try:
        srv = message_type(args.service_type, 'srv')
        srv.Request, srv.Response   # noqa: B018 (a service has both)
    except (ValueError, AttributeError):
        return 'The passed service type is invalid'
    values = yaml.safe_load(args.values)
    # ros2service's requester is a plain node (no DirectNode spin), hence its "waiting for service"
    with Graph(f'ros2cli_requester_{args.service_type.split("/")[0]}_{srv.__name__}', direct=False) as graph:
        client = graph.node.create_client(srv, args.service_name)
        request = srv.Request()
        try:
            set_fields(request, values if values is not None else {})
        except Exception as exc:
            return f'Failed to populate field: {exc}'
        if not client.service_is_ready():
            print('waiting for service to become available...')
            graph.wait_for(client.service_is_ready, 1e9)
        while True:
            print(f'requester: making request: {request!r}\n')
            last = time.time()
            future = client.call_async(request)
            graph.wait_for(future.done, 1e9)
            if future.result() is None:
                return f'Exception while calling service: {future.exception()!r}'
            print(f'response:\n{future.result()!r}\n')
            if args.rate is None or not rclpy.ok():
                return None
            time.sleep(max(0.0, last + 1.0 / args.rate - time.time()))

"""``ros2 topic list/info/echo/hz/pub`` (ros2topic's output and exit status)."""

from __future__ import annotations

import argparse
import math
import time

import yaml
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSDurabilityPolicy, QoSPresetProfiles, QoSReliabilityPolicy, qos_profile_sensor_data

from .graph import DISCOVERY_S, Graph
from .messages import TRUNCATE_LENGTH, message_type, set_fields, to_yaml

#: ``ros2 topic hz``'s window and ``ros2 topic pub``'s wait between checks for subscribers [s].
HZ_WINDOW = 10000
WAIT_STEP_S = 0.1


def add_arguments(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser('list', help='Output a list of available topics')
    p.add_argument('-t', '--show-types', action='store_true', help='Additionally show the topic type')
    p.add_argument('-c', '--count-topics', action='store_true', help='Only display the number of topics discovered')
    p.add_argument('--include-hidden-topics', action='store_true', help='Consider hidden topics as well')
    p = sub.add_parser('info', help='Print information about a topic')
    p.add_argument('topic_name', help="Name of the ROS topic to get info (e.g. '/chatter')")
    p.add_argument('-v', '--verbose', action='store_true', help='Prints detailed information like the node name, '
                   'node namespace, topic type, topic type hash, GUID, and QoS Profile of the publishers and '
                   'subscribers to this topic')
    p = sub.add_parser('echo', help='Output messages from a topic')
    p.add_argument('topic_name', help="Name of the ROS topic to listen to (e.g. '/chatter')")
    p.add_argument('message_type', nargs='?', help="Type of the ROS message (e.g. 'std_msgs/msg/String')")
    p.add_argument('--once', action='store_true', help='Print the first message received and then exit.')
    p.add_argument('--field', type=str, default=None,
                   help='Echo a selected field of a message. Use "." to select sub-fields. For example, '
                   "to echo the position field of a nav_msgs/msg/Odometry message: 'ros2 topic echo /odom "
                   "--field pose.pose.position'")
    p.add_argument('--truncate-length', '-l', type=int, default=TRUNCATE_LENGTH,
                   help='The length to truncate arrays, bytes, and string to (default: 128)')
    p.add_argument('--full-length', '-f', action='store_true', help='Output all elements for arrays, bytes, and string')
    p = sub.add_parser('hz', help='Print the average publishing rate to screen')
    p.add_argument('topic_name', help="Name of the ROS topic to listen to (e.g. '/chatter')")
    p.add_argument('--window', '-w', type=int, default=HZ_WINDOW, help='window size, in # of messages, '
                   'for calculating rate (default: 10000)')
    p = sub.add_parser('pub', help='Publish a message to a topic')
    p.add_argument('topic_name', help="Name of the ROS topic to publish to (e.g. '/chatter')")
    p.add_argument('message_type', help="Type of the ROS message (e.g. 'std_msgs/String')")
    p.add_argument('values', nargs='?', default='{}', help='Values to fill the message with in YAML format')
    p.add_argument('-r', '--rate', metavar='N', type=float, default=1.0, help='Publishing rate in Hz (default: 1)')
    p.add_argument('-p', '--print', metavar='N', type=int, default=1,
                   help='Only print every N-th published message (default: 1)')
    p.add_argument('-1', '--once', action='store_true', help='Publish one message and exit')
    p.add_argument('-t', '--times', type=int, default=0, help='Publish this number of times and then exit')
    p.add_argument('-w', '--wait-matching-subscriptions', type=int, default=None,
                   help='Wait until finding the specified number of matching subscriptions. '
                   'Defaults to 1 when using "-1"/"--once"/"--times", otherwise defaults to 0.')
    p.add_argument('--keep-alive', metavar='N', type=float, default=0.1,
                   help='Keep publishing node alive for N seconds after the last msg (default: 0.1)')


def main(args: argparse.Namespace) -> str | None:
    with Graph() as graph:
        return {'list': _list, 'info': _info, 'echo': _echo, 'hz': _hz, 'pub': _pub}[args.verb](graph, args)


def _list(graph: Graph, args: argparse.Namespace) -> None:
    graph.settle()
    topics = sorted(graph.topics(args.include_hidden_topics))
    if args.count_topics:
        print(len(topics))
        return
    for name, types in topics:
        print(f'{name} [{", ".join(types)}]' if args.show_types else name)


def _type_of(graph: Graph, topic: str, timeout_s: float = 5.0) -> list[str] | None:
    found: dict[str, list[str]] = {}
    graph.wait_for(lambda: bool(found.update(graph.topics(True)) or topic in found), timeout_s)
    return found.get(topic)


def _info(graph: Graph, args: argparse.Namespace) -> str | None:
    types = _type_of(graph, args.topic_name)
    if types is None:
        return f"Unknown topic '{args.topic_name}'"
    graph.settle()
    end = '\n\n' if args.verbose else '\n'
    print(f'Type: {types[0] if len(types) == 1 else types}', end=end)
    node = graph.node
    print(f'Publisher count: {node.count_publishers(args.topic_name)}', end=end)
    if args.verbose:
        for info in node.get_publishers_info_by_topic(args.topic_name):
            print(info, end=end)
    print(f'Subscription count: {node.count_subscribers(args.topic_name)}', end=end)
    if args.verbose:
        for info in node.get_subscriptions_info_by_topic(args.topic_name):
            print(info, end=end)
    return None


def _echo_qos(graph: Graph, topic: str):
    """ros2topic's choice: reliable / transient local when every publisher offers it."""
    qos = QoSPresetProfiles.get_from_short_key('sensor_data')
    pubs = graph.node.get_publishers_info_by_topic(topic)
    if pubs:
        reliable = sum(i.qos_profile.reliability == QoSReliabilityPolicy.RELIABLE for i in pubs)
        local = sum(i.qos_profile.durability == QoSDurabilityPolicy.TRANSIENT_LOCAL for i in pubs)
        if 0 < reliable < len(pubs):
            print('Some, but not all, publishers are offering QoSReliabilityPolicy.RELIABLE. Falling back to '
                  'QoSReliabilityPolicy.BEST_EFFORT as it will connect to all publishers')
        if 0 < local < len(pubs):
            print('Some, but not all, publishers are offering QoSDurabilityPolicy.TRANSIENT_LOCAL. Falling back '
                  'to QoSDurabilityPolicy.VOLATILE as it will connect to all publishers')
        qos.reliability = (QoSReliabilityPolicy.RELIABLE if reliable == len(pubs)
                           else QoSReliabilityPolicy.BEST_EFFORT)
        qos.durability = (QoSDurabilityPolicy.TRANSIENT_LOCAL if local == len(pubs)
                          else QoSDurabilityPolicy.VOLATILE)
    return qos


def _subscribe(graph: Graph, args: argparse.Namespace, callback, *, blocking: bool = False):
    """Subscribe to the topic with its type (given, or from the graph); an error string if none.

    Without a type, a topic the graph does not show once discovery is done gets ros2topic's
    warning; ``blocking`` (``hz``) then waits for it, else (``echo``) it is an error."""
    if getattr(args, 'message_type', None):
        try:
            msg_type = message_type(args.message_type)
        except ValueError:
            return 'The passed message type is invalid'
    else:
        types = _type_of(graph, args.topic_name, DISCOVERY_S)
        if types is None:
            print(f'WARNING: topic [{args.topic_name}] does not appear to be published yet', flush=True)
            if not blocking:
                return 'Could not determine the type for the passed topic'
            types = _type_of(graph, args.topic_name, math.inf)
        msg_type = message_type(types[0])
    graph.wait_for(lambda: graph.node.count_publishers(args.topic_name) > 0, DISCOVERY_S)
    qos = qos_profile_sensor_data if blocking else _echo_qos(graph, args.topic_name)
    return graph.node.create_subscription(msg_type, args.topic_name, callback, qos)


def _echo(graph: Graph, args: argparse.Namespace) -> str | None:
    truncate = None if args.full_length else args.truncate_length
    done = []

    fields = args.field.split('.') if args.field else []

    def on_message(msg) -> None:
        if done and args.once:
            return
        for name in fields:
            try:
                msg = getattr(msg, name)
            except AttributeError as ex:
                raise RuntimeError(f"Invalid field '{args.field}': {ex}") from None
        done.append(True)
        if hasattr(msg, 'get_fields_and_field_types'):
            print(to_yaml(msg, truncate), end='---\n', flush=True)
        else:   # a plain value, as ros2topic prints it
            print(msg, end='\n---\n', flush=True)

    sub = _subscribe(graph, args, on_message)
    if isinstance(sub, str):
        return sub
    graph.wait_for(lambda: args.once and bool(done), math.inf)
    return None


def _hz(graph: Graph, args: argparse.Namespace) -> str | None:
    """``average rate`` once a second over the last ``--window`` intervals (ros2topic's ROSTopicHz);
    Ctrl-C ends it with status 0, as ros2topic's loops end once rclpy is shut down."""
    try:
        return _rates(graph, args)
    except ExternalShutdownException:
        return None


def _rates(graph: Graph, args: argparse.Namespace) -> str | None:
    times: list[int] = []
    state = {'tn': -1, 'printed': 0}
    clock = graph.node.get_clock()

    def on_message(_msg) -> None:
        now = clock.now().nanoseconds
        if state['tn'] >= 0:
            times.append(now - state['tn'])
            del times[:-args.window]
        state['tn'] = now

    sub = _subscribe(graph, args, on_message, blocking=True)
    if isinstance(sub, str):
        return sub

    def report() -> bool:
        if not times:
            return False
        if state['printed'] == 0:
            state['printed'] = state['tn']
        elif state['tn'] >= state['printed'] + 1e9:
            n = len(times)
            mean = sum(times) / n
            std = math.sqrt(sum((x - mean) ** 2 for x in times) / n)
            rate = 1e9 / mean if mean > 0 else 0
            print(f'average rate: {rate:.3f}\n\tmin: {min(times) * 1e-9:.3f}s max: {max(times) * 1e-9:.3f}s '
                  f'std dev: {std * 1e-9:.5f}s window: {n}', flush=True)
            state['printed'] = state['tn']
        return False

    graph.wait_for(report, math.inf)
    return None


def _pub(graph: Graph, args: argparse.Namespace) -> str | None:
    times = 1 if args.once else args.times
    wait_for = args.wait_matching_subscriptions if args.wait_matching_subscriptions is not None else int(times != 0)
    try:
        msg_type = message_type(args.message_type)
    except ValueError:
        return 'The passed message type is invalid'
    values = yaml.safe_load(args.values)
    if not isinstance(values, dict):
        return 'The passed value needs to be a dictionary in YAML format'
    pub = graph.node.create_publisher(msg_type, args.topic_name, QoSPresetProfiles.get_from_short_key('default'))
    waited = 0
    while pub.get_subscription_count() < wait_for:
        if waited % 10 == 0:
            print(f'Waiting for at least {wait_for} matching subscription(s)...', flush=True)
        waited += 1
        graph.spin_for(WAIT_STEP_S)
    if wait_for:   # the subscriber matched this publisher as well (a best-effort one drops what comes first)
        graph.spin_for(WAIT_STEP_S)
    msg = msg_type()
    try:
        set_fields(msg, values)
    except Exception as exc:
        return f'Failed to populate field: {exc}'
    print('publisher: beginning loop', flush=True)
    count = 0
    start = time.monotonic()
    while times == 0 or count < times:
        if count:
            graph.spin_for(max(0.0, start + count / args.rate - time.monotonic()))
        count += 1
        if args.print and count % args.print == 0:
            print(f'publishing #{count}: {msg!r}\n', flush=True)
        pub.publish(msg)
    time.sleep(args.keep_alive)
    return None

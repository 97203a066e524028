"""The bench recorder: ``ros2 run deap_bench recorder --ros-args -p bag:=runs/NAME``.

Records the bench's topics (docs/architecture.md, "Topics", ``/parameter_events``,
``/diagnostics`` and the latched ``/experiment/profile`` among them; parameter ``topics``) as
serialized CDR, without deserialising, into a rosbag2 MCAP bag written by
:class:`deap_bag.BagWriter` -- from the executor thread only, with a
``poll_period_s`` timer that flushes a chunk when messages stop. A SIGKILL loses at
most the last ``flush_interval_s`` of messages (the writer's bound); SIGINT/SIGTERM
close the bag properly. ``max_bag_size`` and ``max_bag_duration`` split the bag into several
``.mcap`` files, as ``ros2 bag record`` does.

Pausing, as ``ros2 bag record``'s services: ``~/pause`` and ``~/resume`` (``std_srvs/Trigger``;
rosbag2 has its own types, which the PyPI path lacks) stop and restart writing messages, and
``start_paused`` starts that way (``--start-paused``). The subscriptions stay: messages taken
while paused are counted per topic (``paused``), not written, and each pause and resume is a
timed configuration update (``recorder.paused``), so a reader knows the gap is the operator's.
Parameter events and the profile still update the stored configuration while paused.

Subscriptions. The graph is polled every ``discovery_period_s``; a topic is subscribed
as soon as it has a publisher (so a node started after the recorder is picked up), with
the QoS that matches every publisher found (:func:`deap_bench.topic_qos.subscription_policies`:
reliable where all publishers are reliable, transient-local where all are latched) and
KEEP_ALL history. The publishers' offered profiles are stored with the topic.

What counts as a drop. Per topic the recorder counts

* ``received``: messages taken from the subscription and written to the bag;
* ``lost``: the subscription's DDS SAMPLE_LOST total (the ``message_lost`` QoS event,
  polled with the graph by :class:`deap_bench.qos_counts.QosCounts`):
  samples the publisher's DDS writer sent -- it numbers every sample -- that this
  subscription will never receive. On a reliable topic that is a sample the publisher
  dropped from its history (a publisher keeping the last 1000 samples drops the oldest
  one while the recorder has not acknowledged it) and announced as a GAP; on a
  best-effort topic a missing sequence number. Because the subscription keeps *all*
  samples, a slow recorder cannot lose a sample silently inside its own queue (with a
  keep-last queue of depth N it would: the N+1-th unread sample overwrites the first
  and no event says so). ``received`` + ``lost`` is therefore what the publishers sent
  while matched; a gap in header stamps is not used (a publisher may skip a period);
* ``incompatible``: publishers the subscription cannot match (the
  ``incompatible_qos`` event, polled likewise, e.g. a best-effort publisher appearing later on a topic
  subscribed reliably); their messages are not recorded.

The counts are logged at close and stored in the bag as the
``deap_bench.recorder_stats`` metadata record (:func:`deap_bag.run_info.stats_record`).

Configuration. The parameters of every bench node found (parameter ``nodes``) are
fetched with asynchronous ``list_parameters``/``get_parameters`` calls (the executor
never blocks); the ``deap_bench.config`` record (:class:`deap_bag.run_info.RunConfig`)
is written once all of them and the profile (if ``profile_topic`` has a publisher) are
known, or ``config_timeout_s`` after start with what is known then. What arrives later
-- a bench node started later, the profile, every parameter event on
``/parameter_events`` -- is stored with ``BagWriter.record_config_change`` at its
receive time.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor, ParameterEvent
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from std_msgs.msg import String
from std_srvs.srv import Trigger

from deap_bag import BagWriter, QosProfile
from deap_bag.run_config import CONFIG_RECORD, config_record
from deap_bag.run_info import (
    BENCH_NODES,
    CONTROLLER_NODE,
    DEFAULT_TOPICS,
    PROFILE_TOPIC,
    STATS_RECORD,
    RunConfig,
    TopicStats,
    in_namespace,
    parameter_changes,
    software_versions,
    stats_lines,
    stats_record,
)
from deap_bench.qos_counts import QosCounts
from deap_bench.topic_qos import Policies, incompatible, message_class, subscription_policies
from deap_common import rosutil
from deap_common.params import ParamSpec
from deap_common.scheduling import thread_priority_param

NODE_PARAMS = (
    ParamSpec('bag', '', 'Bag folder to create (must not exist yet); empty = '
              'runs/run_<UTC date and time> in the working directory', read_only=True),
    ParamSpec('flush_interval_s', 0.05, 'Close and flush the open chunk once it spans this '
              'long: the most a SIGKILL can lose', 's', min=0.001, max=10.0, read_only=True),
    ParamSpec('poll_period_s', 0.01, 'Period of the timer that flushes the open chunk when '
              'messages stop', 's', min=0.001, max=1.0, read_only=True),
    ParamSpec('discovery_period_s', 0.25, 'Period of the graph poll for new publishers and '
              'bench nodes', 's', min=0.01, max=10.0, read_only=True),
    ParamSpec('config_timeout_s', 5.0, 'Wait at most this long after start for the bench '
              "nodes' parameters and the profile before writing the configuration record",
              's', min=0.0, max=60.0, read_only=True),
    ParamSpec('fsync', True, 'Also fsync every flushed chunk (in a background thread)',
              read_only=True),
    ParamSpec('compression', 'none', 'Chunk compression', read_only=True,
              choices=('none', 'zstd', 'lz4')),
    ParamSpec('max_bag_size', 0, "Split to a new .mcap file once the file holds this many bytes "
              "(as ros2 bag record --max-bag-size); 0 = no split, else at least 88064", 'B', min=0,
              read_only=True),
    ParamSpec('max_bag_duration', 0.0, 'Split to a new .mcap file once its messages span this long '
              '(as ros2 bag record --max-bag-duration); 0 = no split', 's', min=0.0, max=1e9, read_only=True),
    ParamSpec('start_paused', False, 'Start with writing paused until ~/resume is called '
              '(as ros2 bag record --start-paused)', read_only=True),
    ParamSpec('profile_topic', PROFILE_TOPIC.lstrip('/'), 'Recorded topic whose std_msgs/String YAML is '
              "stored as the set-point profile (relative: in the recorder's namespace)", read_only=True),
    thread_priority_param(0, '40 on a lab PC whose loop runs at 50: the recorder keeps up with a '
                          'busy machine, the loop still comes first'),
)

#: After SIGINT/SIGTERM, keep taking messages this long before closing [s] (what the
#: subscriptions already hold is recorded).
DRAIN_S = 0.1
#: The one topic every node publishes on whatever its namespace.
PARAMETER_EVENTS = '/parameter_events'
#: The defaults of ``topics`` and ``nodes``: the bench's, relative, so that ``__ns`` moves the
#: recorder with the bench it records (in the root namespace, the names of docs/architecture.md).
RECORDED_TOPICS = tuple(t if t == PARAMETER_EVENTS else t.lstrip('/') for t in DEFAULT_TOPICS)
RECORDED_NODES = tuple(n.lstrip('/') for n in BENCH_NODES)

_RELIABILITY = {'reliable': ReliabilityPolicy.RELIABLE, 'best_effort': ReliabilityPolicy.BEST_EFFORT}
_DURABILITY = {'volatile': DurabilityPolicy.VOLATILE,
               'transient_local': DurabilityPolicy.TRANSIENT_LOCAL}


def subscription_qos(policies: Policies) -> QoSProfile:
    """The rclpy profile of :func:`subscription_policies` (keep-all history)."""
    return QoSProfile(history=HistoryPolicy.KEEP_ALL,
                      reliability=_RELIABILITY[policies.reliability],
                      durability=_DURABILITY[policies.durability])


def default_bag_path() -> Path:
    """``runs/run_YYYYmmdd_HHMMSS`` (UTC) in the working directory."""
    return Path('runs') / datetime.now(timezone.utc).strftime('run_%Y%m%d_%H%M%S')


def _full_name(name: str, namespace: str) -> str:
    return namespace.rstrip('/') + '/' + name


class _ParameterFetch:
    """Fetch all parameters of one node with asynchronous service calls."""

    def __init__(self, node: Node, target: str, deadline_ns: int,
                 done: Callable[[str, dict[str, Any] | None, str], None]) -> None:
        self.target = target
        self.deadline_ns = deadline_ns
        self.state = 'waiting'  # waiting -> listing -> getting -> done | failed
        self._node = node
        self._done = done
        self._list = node.create_client(ListParameters, f'{target}/list_parameters')
        self._get = node.create_client(GetParameters, f'{target}/get_parameters')

    def advance(self, now_ns: int) -> None:
        """Send the first request once the services are there; give up at the deadline."""
        if self.state in ('done', 'failed'):
            return
        if now_ns >= self.deadline_ns:
            self._finish(None, f'no answer from {self.target} before the timeout')
            return
        if self.state == 'waiting' and self._list.service_is_ready() and self._get.service_is_ready():
            self.state = 'listing'
            self._list.call_async(ListParameters.Request()).add_done_callback(self._on_list)

    def _on_list(self, future: Any) -> None:
        if self.state != 'listing':
            return
        result = future.result()
        if result is None:
            self._finish(None, f'list_parameters of {self.target} failed')
            return
        names = list(result.result.names)
        self.state = 'getting'
        self._get.call_async(GetParameters.Request(names=names)).add_done_callback(
            lambda f: self._on_get(f, names))

    def _on_get(self, future: Any, names: list[str]) -> None:
        if self.state != 'getting':
            return
        result = future.result()
        if result is None or len(result.values) != len(names):
            self._finish(None, f'get_parameters of {self.target} failed')
            return
        values = {n: parameter_value_to_python(v) for n, v in zip(names, result.values)}
        self._finish(values, '')

    def _finish(self, values: dict[str, Any] | None, reason: str) -> None:
        self.state = 'done' if values is not None else 'failed'
        self._node.destroy_client(self._list)
        self._node.destroy_client(self._get)
        self._done(self.target, values, reason)


class RecorderNode(Node):
    """Subscribes to the bench's topics and writes what arrives into one bag."""

    def __init__(self) -> None:
        super().__init__('recorder')
        self.params = rosutil.ParameterBinding(self, NODE_PARAMS)
        namespace = self.get_namespace()
        self._topics = self._names('topics', RECORDED_TOPICS, 'Topics to record (relative names are '
                                   "in the recorder's namespace, as the bench's nodes' are)")
        self._bench_nodes = self._names('nodes', RECORDED_NODES, 'Nodes whose parameters are stored '
                                        "as the run configuration (relative: in the recorder's namespace)")
        self._controller_node = in_namespace(CONTROLLER_NODE, namespace)
        self._profile_topic = self._resolve(self.params['profile_topic'])
        if not self._topics:
            raise ValueError('topics is empty; nothing to record')
        path = Path(self.params['bag']) if self.params['bag'] else default_bag_path()
        if path.exists():
            raise ValueError(f'bag {path} exists already; choose another -p bag:=...')
        path.parent.mkdir(parents=True, exist_ok=True)
        use_sim_time = self.get_parameter('use_sim_time').value
        clock = self.get_clock()
        self._now_ns: Callable[[], int] = (
            (lambda: clock.now().nanoseconds) if use_sim_time else time.time_ns)
        self._writer = BagWriter(path, flush_interval_s=self.params['flush_interval_s'],
                                 fsync=self.params['fsync'],
                                 compression=self.params['compression'],
                                 max_bag_size=self.params['max_bag_size'],
                                 max_bag_duration_s=self.params['max_bag_duration'])
        self._closed = False
        self._start_ns = time.monotonic_ns()
        self._stats: dict[str, TopicStats] = {}
        self._recording_subs: dict[str, Any] = {}
        self._qos_counts: dict[str, QosCounts] = {}
        self._unrecordable: set[str] = set()
        self._own_name = self.get_fully_qualified_name()
        self._config = RunConfig(
            recorder={**self.params.values, 'bag': str(path), 'namespace': namespace,
                      'topics': list(self._topics), 'nodes': list(self._bench_nodes)},
            software=software_versions(), expected_nodes=tuple(self._bench_nodes),
            controller_node=self._controller_node)
        self._config_written = False
        self._config_deadline_ns = self._start_ns + int(self.params['config_timeout_s'] * 1e9)
        self._fetches: dict[str, _ParameterFetch] = {}
        self._paused = bool(self.params['start_paused'])
        self.create_service(Trigger, '~/pause', lambda _req, resp: self._set_paused(True, resp))
        self.create_service(Trigger, '~/resume', lambda _req, resp: self._set_paused(False, resp))
        self.create_timer(self.params['poll_period_s'], self._writer.poll)
        self.create_timer(self.params['discovery_period_s'], self._discover)
        self.get_logger().info(f'recording {len(self._topics)} topics into {path}' + (
            f'; paused: ros2 service call {self._own_name}/resume std_srvs/srv/Trigger'
            if self._paused else ''))

    def _names(self, name: str, default: tuple[str, ...], description: str) -> list[str]:
        """A string-array parameter of topic or node names, each made absolute in this
        node's namespace (``/x/y`` as it is, ``x/y`` under the namespace)."""
        self.declare_parameter(name, list(default), ParameterDescriptor(
            description=description, read_only=True))
        value = self.get_parameter(name).value
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
            raise ValueError(f'{name} must be an array of strings, got {value!r}')
        bad = [n for n in value if not n.strip('/') or n.endswith('/') or ' ' in n or n.startswith('~')]
        if bad:
            raise ValueError(f'{name} must hold names like "x/y" or "/x/y", got {bad!r}')
        return list(dict.fromkeys(self._resolve(n) for n in value))

    def _resolve(self, name: str) -> str:
        return name if name.startswith('/') else in_namespace('/' + name, self.get_namespace())

    @property
    def bag_path(self) -> Path:
        return self._writer.path

    @property
    def stats(self) -> dict[str, TopicStats]:
        return self._stats

    # ------------------------------------------------------------ discovery
    def _discover(self) -> None:
        if self._closed:
            return
        self._poll_qos_counts()
        now = time.monotonic_ns()
        for topic in self._topics:
            if topic in self._unrecordable:
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if topic in self._recording_subs:
                self._check_publishers(topic, infos)
            elif infos:
                self._subscribe(topic, infos)
        present = {_full_name(n, ns) for n, ns in self.get_node_names_and_namespaces()}
        for target in self._bench_nodes:
            if target in present and target not in self._fetches:
                self._fetches[target] = _ParameterFetch(
                    self, target, now + int(self.params['config_timeout_s'] * 1e9) + 1,
                    self._on_node_parameters)
        for fetch in list(self._fetches.values()):
            fetch.advance(now)
        self._maybe_write_config(now)

    def _subscribe(self, topic: str, infos: list) -> None:
        types = sorted({info.topic_type for info in infos})
        msgtype = types[0]
        if len(types) > 1:
            self.get_logger().warning(f'{topic} is published with several types {types}; '
                                      f'recording {msgtype} only')
            infos = [i for i in infos if i.topic_type == msgtype]
        try:
            msg_class = message_class(msgtype)
        except ValueError as exc:
            self.get_logger().error(f'not recording {topic}: type {msgtype} is not installed ({exc})')
            self._unrecordable.add(topic)
            return
        offered = [QosProfile.from_rclpy(info.qos_profile) for info in infos]
        policies = subscription_policies(offered)
        try:
            self._writer.add_topic(topic, msgtype, qos=offered)
        except ValueError as exc:
            self.get_logger().error(f'not recording {topic}: {exc}')
            self._unrecordable.add(topic)
            return
        stats = TopicStats(msgtype, policies.reliability, policies.durability, len(infos))
        self._stats[topic] = stats
        # no event callbacks: the counts are polled (deap_bench.qos_counts says why)
        sub = self.create_subscription(
            msg_class, topic, self._callback(topic, stats), subscription_qos(policies),
            raw=True, event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
        self._recording_subs[topic] = sub
        self._qos_counts[topic] = QosCounts(sub)
        self.get_logger().info(f'recording {topic} [{msgtype}] {policies.reliability}, '
                               f'{policies.durability} ({len(infos)} publisher(s))')

    def _check_publishers(self, topic: str, infos: list) -> None:
        stats = self._stats[topic]
        stats.publishers = max(stats.publishers, len(infos))
        request = Policies(stats.reliability, stats.durability, 0)
        for info in infos:
            if incompatible(request, QosProfile.from_rclpy(info.qos_profile)):
                # the incompatible_qos event counts it; this says who it is
                self.get_logger().warning(
                    f'{topic}: publisher {info.node_namespace.rstrip("/")}/{info.node_name} '
                    f'offers a QoS the recording subscription cannot match; its messages are '
                    'not recorded', throttle_duration_sec=10.0)

    # ------------------------------------------------------------ messages
    def _callback(self, topic: str, stats: TopicStats) -> Callable[[bytes], None]:
        writer_write = self._writer.write
        now_ns = self._now_ns

        def write(data: bytes, t: int) -> None:
            if self._paused:
                stats.paused += 1
            else:
                writer_write(topic, data, t)
                stats.received += 1
        if topic == PARAMETER_EVENTS:
            def on_event(data: bytes) -> None:
                t = now_ns()
                write(data, t)
                self._on_parameter_event(data, t)
            return on_event
        if topic == self._profile_topic:
            def on_profile(data: bytes) -> None:
                t = now_ns()
                write(data, t)
                self._on_profile(data, t)
            return on_profile
        return lambda data: write(data, now_ns())

    def _set_paused(self, paused: bool, response: Trigger.Response) -> Trigger.Response:
        """The ``~/pause`` and ``~/resume`` services: a change is flushed and recorded."""
        word = 'paused' if paused else 'recording'
        if self._closed or paused == self._paused:
            response.success = False
            response.message = 'the bag is closed' if self._closed else f'already {word}'
            return response
        self._paused = paused
        self._writer.flush()            # what came before the pause is on disk now
        self._record_change({'recorder': {'paused': paused}}, self._now_ns())
        response.success = True
        response.message = (f'{word}: {self._writer.message_count} messages in {self._writer.path}')
        self.get_logger().info(response.message)
        return response

    def _poll_qos_counts(self) -> None:
        log = self.get_logger()
        for topic, counts in self._qos_counts.items():
            stats = self._stats[topic]
            totals = counts.poll()
            if totals.lost > stats.lost:
                stats.lost = totals.lost
                log.warning(f'{topic}: {stats.lost} message(s) lost so far',
                            throttle_duration_sec=1.0)
            if totals.incompatible > stats.incompatible:
                stats.incompatible = totals.incompatible
                log.warning(f'{topic}: {stats.incompatible} publisher(s) with an '
                            'incompatible QoS are not recorded', throttle_duration_sec=5.0)

    # ------------------------------------------------------------ configuration
    def _record_change(self, changes: dict[str, Any], log_time_ns: int) -> None:
        if changes and not self._closed:
            self._writer.record_config_change(changes, log_time_ns)

    def _on_parameter_event(self, data: bytes, log_time_ns: int) -> None:
        event = deserialize_message(data, ParameterEvent)
        if event.node == self._own_name or not self._of_this_bench(event.node):
            return

        def values(params: Any) -> dict[str, Any]:
            return {p.name: parameter_value_to_python(p.value) for p in params}

        changes = parameter_changes(event.node, values(event.new_parameters),
                                    values(event.changed_parameters),
                                    [p.name for p in event.deleted_parameters], self._controller_node)
        if not changes:
            return
        known = self._config.nodes.get(event.node)
        if known is not None:
            known.update(changes['nodes'][event.node])
        self._record_change(changes, log_time_ns)

    def _of_this_bench(self, node: str) -> bool:
        """Whether a parameter event of ``node`` is the recorded bench's: in the root namespace
        every node's is (as ``ros2 bag record`` stores them all); in a namespace, those of its
        nodes and of the ``nodes`` named (``/parameter_events`` carries every bench's)."""
        namespace = self.get_namespace()
        return namespace == '/' or node.startswith(namespace + '/') or node in self._bench_nodes

    def _on_profile(self, data: bytes, log_time_ns: int) -> None:
        text = deserialize_message(data, String).data
        self._config.set_profile(text)
        if self._config_written:
            self._record_change({'profile': self._config.profile}, log_time_ns)
        self.get_logger().info('set-point profile received')

    def _on_node_parameters(self, target: str, values: dict[str, Any] | None, reason: str) -> None:
        if values is None:
            self.get_logger().warning(f'parameters of {target} not stored: {reason}')
            return
        self._config.set_node_parameters(target, values)
        self.get_logger().info(f'{len(values)} parameters of {target} stored')
        if self._config_written:
            params = self._config.nodes[target]
            changes: dict[str, Any] = {'nodes': {target: params}}
            if target == self._controller_node and isinstance(params.get('controller_type'), str):
                changes['controller'] = {'type': params['controller_type']}
            self._record_change(changes, self._now_ns())
        else:
            self._maybe_write_config(time.monotonic_ns())

    def _maybe_write_config(self, now_ns: int) -> None:
        if self._config_written or self._closed:
            return
        nodes_known = all(t in self._config.nodes or
                          (t in self._fetches and self._fetches[t].state == 'failed')
                          for t in self._bench_nodes)
        profile_topic = self._profile_topic
        profile_pending = (profile_topic in self._topics and not self._config.has_profile
                           and self.count_publishers(profile_topic) > 0)
        if (nodes_known and not profile_pending) or now_ns >= self._config_deadline_ns:
            self._write_config()

    def _write_config(self) -> None:
        config = self._config.as_dict()
        self._writer.add_metadata(CONFIG_RECORD, config_record(config))
        self._config_written = True
        missing = config['nodes_missing']
        self.get_logger().info('configuration stored' + (
            f'; not found (yet): {", ".join(missing)}' if missing else ''))

    # ------------------------------------------------------------ closing
    def finish(self, spin_for: Callable[[float], None]) -> None:
        """Shutdown hook: take what the subscriptions hold, then close the bag."""
        spin_for(DRAIN_S)
        self.close()

    def close(self) -> None:
        """Write the configuration (if not yet), the counts and the bag's summary."""
        if self._closed:
            return
        self._poll_qos_counts()
        for counts in self._qos_counts.values():
            counts.destroy()
        self._qos_counts.clear()
        for sub in self._recording_subs.values():
            self.destroy_subscription(sub)
        self._recording_subs.clear()
        start, end = self._writer.start_ns, self._writer.end_ns
        duration_s = 0.0 if start is None or end is None else (end - start) * 1e-9
        not_found = [t for t in self._topics if t not in self._stats]
        try:
            if not self._config_written:
                self._write_config()
            self._writer.add_metadata(STATS_RECORD, stats_record(
                self._stats, duration_s=duration_s, not_found=not_found))
        finally:
            self._closed = True
            self._writer.close()
        log = self.get_logger()
        lost = sum(s.lost for s in self._stats.values())
        log.info(f'bag {self._writer.path} closed: {self._writer.message_count} messages, '
                 f'{duration_s:.3f} s, {lost} lost')
        for line in stats_lines(self._stats):
            log.info('  ' + line)
        if not_found:
            log.warning('never published (not recorded): ' + ', '.join(not_found))

    def destroy_node(self) -> None:
        try:
            self.close()
        except Exception as exc:
            self.get_logger().error(f'closing the bag failed: {exc}')
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return rosutil.run(RecorderNode, args, on_shutdown=lambda node, spin_for: node.finish(spin_for))


if __name__ == '__main__':
    raise SystemExit(main())

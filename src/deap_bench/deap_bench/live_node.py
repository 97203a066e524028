"""The live view: ``ros2 run deap_bench live``, the bench's topics served to Foxglove.

A Foxglove WebSocket server (the ``foxglove-sdk`` package) on ``host:port``
(default ``127.0.0.1:8765``, Foxglove's usual port) advertises one channel per
topic of :data:`deap_bench.live.LIVE_TOPICS`, with the topic's ROS 2 type as
schema name, its ``ros2msg`` definition as schema and ``cdr`` as message
encoding: Foxglove decodes them as it decodes a recorded bag, and the layout
``share/deap_bench/config/foxglove_layout.json`` opens both. Started in a
namespace (``--ros-args -r __ns:=/bench2``) it serves that bench: each channel
keeps the root name (``/load_cell/wrench``) and carries the topic of the
node's namespace (``/bench2/load_cell/wrench``), so that one layout opens
every bench.

Cost to the loop. Nothing is subscribed while no client watches: a topic is
subscribed when the first Foxglove client subscribes to its channel and
unsubscribed when the last one leaves (or vanishes), checked every
``sync_period_s`` from the executor thread. Subscriptions are best effort and
keep the last 10 samples: the publishers never wait or retransmit for the live
view. Messages are taken raw and their CDR bytes forwarded as they are (no
Python message objects), at most ``rate_hz`` per second of each 1 kHz stream
(:class:`deap_bench.live.Decimator`; the set point and ``/diagnostics`` pass whole);
the WebSocket traffic runs on the SDK's own threads. ``bench/live_view_cost.py`` measures what is left.

Read-only by default: the server offers no capability. With ``operator:=true``
it is an operator panel, as ``foxglove_bridge`` is (:mod:`deap_bench.live_panel`):
the nodes' parameters, publishing the set point within the controller's bounds
(no other topic), the bench's Trigger services, and the connection graph.

A port that is taken (another live view, a ``foxglove_bridge``) ends the node
with exit code 1 and the reason.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import foxglove
from foxglove import Channel, Context, Schema
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from deap_bench.live import (
    DEFAULT_HOST,
    DEFAULT_PORT,
    DEFAULT_RATE_HZ,
    LIVE_TOPICS,
    Decimator,
    channel_schemas,
    port_in_use_message,
)
from deap_bench.live_panel import CAPABILITIES, SUPPORTED_ENCODINGS, OperatorPanel
from deap_bench.topic_qos import message_class
from deap_common import rosutil
from deap_common.params import ParamSpec

NODE_PARAMS = (
    ParamSpec('host', DEFAULT_HOST, 'Address the Foxglove WebSocket server listens on '
              '(0.0.0.0: every interface; there is no authentication)', read_only=True),
    ParamSpec('port', DEFAULT_PORT, 'TCP port of the Foxglove WebSocket server (0: any free '
              'port, logged)', min=0, max=65535, read_only=True),
    ParamSpec('rate_hz', DEFAULT_RATE_HZ, 'Most messages per second sent of each 1 kHz stream; the '
              'set point and /diagnostics pass whole (0: every message)', 'Hz', min=0.0, max=1000.0),
    ParamSpec('sync_period_s', 0.1, 'Period of the check that subscribes the topics clients '
              'watch and unsubscribes the others', 's', min=0.01, max=5.0, read_only=True),
    ParamSpec('operator', False, 'Serve as an operator panel: the nodes\' parameters, the set point '
              '(within the controller\'s bounds; no other topic), the bench\'s Trigger services and the '
              'connection graph. Off: read-only, no capability', read_only=True),
    ParamSpec('call_timeout_s', 2.0, 'Longest wait for a node to answer a request of the panel', 's',
              min=0.1, max=30.0, read_only=True),
)

#: What the live view subscribes with: never a burden on a publisher.
LIVE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)


class _Watchers:
    """Which channels Foxglove clients subscribe to; fed from the SDK's threads."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._pairs: set[tuple[int, int]] = set()  # (client id, channel id)
        self._topics: dict[int, str] = {}
        self.clients_seen: set[int] = set()

    def on_subscribe(self, client: Any, channel: Any) -> None:
        with self._lock:
            self._pairs.add((client.id, channel.id))
            self._topics[channel.id] = channel.topic
            self.clients_seen.add(client.id)

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        with self._lock:
            self._pairs.discard((client.id, channel.id))

    def watched_topics(self) -> set[str]:
        with self._lock:
            return {self._topics[channel] for _, channel in self._pairs}


class LiveNode(Node):
    """Serves the bench's topics over Foxglove's WebSocket protocol."""

    def __init__(self) -> None:
        super().__init__('live')
        self.params = rosutil.ParameterBinding(self, NODE_PARAMS, on_change=self._on_change)
        schemas = channel_schemas(LIVE_TOPICS)  # ValueError: deap_msgs not found
        self._live_classes = {t.topic: message_class(t.msgtype) for t in LIVE_TOPICS}
        self._now_ns: Callable[[], int] = rosutil.clock_ns(self)
        self._watchers = _Watchers()
        self._fox_context = Context()
        host, port = self.params['host'], self.params['port']
        self.panel = (OperatorPanel(self, self._watchers, self.params['call_timeout_s'])
                      if self.params['operator'] else None)
        operator = {'capabilities': CAPABILITIES, 'supported_encodings': SUPPORTED_ENCODINGS} if self.panel else {}
        try:
            self._server = foxglove.start_server(
                name='deap_bench live', host=host, port=port, context=self._fox_context,
                server_listener=self.panel or self._watchers, **operator)
        except RuntimeError as exc:
            raise OSError(port_in_use_message(host, port, str(exc).removeprefix('FoxgloveError: '))) from None
        if self.panel is not None:
            self.panel.attach(self._server)
        self._live_channels: dict[str, Channel] = {
            topic: Channel(topic, message_encoding=s.message_encoding, context=self._fox_context,
                           schema=Schema(name=s.schema_name, encoding=s.schema_encoding,
                                         data=s.schema_text.encode()))
            for topic, s in schemas.items()}
        decimated = {t.topic for t in LIVE_TOPICS if t.decimated}
        self._decimators = {topic: Decimator(self.params['rate_hz'] if topic in decimated else 0.0)
                            for topic in self._live_channels}
        self._live_subs: dict[str, Any] = {}
        self.create_timer(self.params['sync_period_s'], self._sync)
        self.port = self._server.port
        self.get_logger().info(
            f'serving {len(self._live_channels)} topics to Foxglove on ws://{host}:{self.port} '
            f'(at most {self.params["rate_hz"]:g} Hz per stream); open it in Foxglove with '
            f'"Open connection", Foxglove WebSocket, ws://{host}:{self.port}'
            + (f'; operator panel: parameters, {self.panel.setpoint_topic}, services, graph' if self.panel
               else '; read-only (operator:=true makes it an operator panel)'))

    def _on_change(self, changed: dict[str, Any]) -> None:
        if 'rate_hz' in changed:
            for topic in (t.topic for t in LIVE_TOPICS if t.decimated):
                self._decimators[topic].set_rate(changed['rate_hz'])

    def _sync(self) -> None:
        """Subscribe what clients watch, unsubscribe what nobody does (executor thread)."""
        wanted = self._watchers.watched_topics() & self._live_channels.keys()
        for topic in sorted(wanted - self._live_subs.keys()):
            # relative: the bench's topic in this node's namespace, served under the
            # root name, so that one layout opens every bench (and its bags)
            self._live_subs[topic] = self.create_subscription(
                self._live_classes[topic], topic.lstrip('/'), self._forwarder(topic), LIVE_QOS, raw=True)
            self.get_logger().info(f'{topic}: a client watches, subscribed')
        for topic in sorted(self._live_subs.keys() - wanted):
            self.destroy_subscription(self._live_subs.pop(topic))
            self.get_logger().info(f'{topic}: no client watches any more, unsubscribed')
        if self.panel is not None:
            self.panel.sync()

    def _forwarder(self, topic: str) -> Callable[[bytes], None]:
        decimator, channel, now_ns = self._decimators[topic], self._live_channels[topic], self._now_ns
        monotonic_ns = time.monotonic_ns

        def forward(data: bytes) -> None:
            if decimator.accept(monotonic_ns()):
                channel.log(data, log_time=now_ns())
        return forward

    @property
    def subscribed_topics(self) -> set[str]:
        return set(self._live_subs)

    def destroy_node(self) -> None:
        server = getattr(self, '_server', None)
        if server is not None:
            server.stop()
            sent = {t: d.accepted for t, d in self._decimators.items() if d.accepted}
            self.get_logger().info(f'Foxglove server stopped; {len(self._watchers.clients_seen)} '
                                   f'client(s) served, messages sent per topic: {sent or "none"}')
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return rosutil.run(LiveNode, args)


if __name__ == '__main__':
    raise SystemExit(main())

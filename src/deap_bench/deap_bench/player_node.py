"""The bag player: ``ros2 run deap_bench player --ros-args -p bag:=runs/NAME``.

Republishes a bag's topics with their recorded timing, as ``ros2 bag play`` does: the
serialized CDR bytes as recorded (no deserialisation), each topic with the QoS of its
recorded publishers (:func:`deap_bench.topic_qos.publisher_policies`), at ``rate`` times
the recorded speed (changeable while playing), from ``start_offset_s`` for
``duration_s`` of bag time (0 = to the end), the ``topics`` chosen (empty = all),
``loop``-ing if asked. Bags of ``ros2 bag record -s mcap`` play as well as the
recorder's (:class:`deap_bag.BagReader` reads both); a topic whose type is not
installed is skipped with a warning.

Damaged bags: every chunk is read once at start (:meth:`deap_bag.BagReader.verify`);
each damaged part is logged as one warning (file, byte offset, what is wrong, the
messages and time span skipped) and the rest is played. A bag that cannot be read at all
(not a bag, not MCAP, an unusable ``metadata.yaml`` and no ``.mcap`` file) ends the
process with one ``error:`` line and exit status 1.

Timing: a ``tick_s`` timer publishes every message whose due time
(:class:`deap_bench.playback.PlaybackClock`, monotonic clock) has come, so a message
leaves at most one tick plus the executor's latency late and the executor never
sleeps in a callback. Before the first message the player waits up to
``wait_for_subscribers_s`` for every played topic to have a matched subscriber (DDS
drops what a volatile publisher sends before it has matched), and then
``match_settle_s`` more: DDS matches each endpoint on its own, so a subscriber that a
publisher already counts may not know that publisher yet, and drops a best-effort
message from it (on a busy machine the first message of a best-effort topic was lost
so). After the last message
it waits up to ``drain_timeout_s`` for reliable subscribers to acknowledge everything
(DDS acknowledges in answer to the writer's periodic heartbeat -- every 3 s with Fast
DDS's defaults -- so this takes up to ~3 s after a busy topic's last message), logs what
it played and exits by itself (unless looping).

Simulated time: with ``clock_rate_hz`` above 0 the player publishes the bag time it stands
at on ``/clock`` (``rosgraph_msgs/Clock``, best effort, depth 1, as ``ros2 bag play --clock``
does) at that rate, from its start -- the window's first time while it waits, the last
message's time once it has played them -- so that nodes started with
``-p use_sim_time:=true`` run on the bag's time.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.duration import Duration
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from deap_bag import BagReader
from deap_bench.playback import Playback
from deap_bench.topic_qos import Policies, message_class, publisher_policies
from deap_common import rosutil
from deap_common.params import ParamSpec
from deap_common.scheduling import thread_priority_param

NODE_PARAMS = (
    ParamSpec('bag', '', 'Bag folder (or .mcap file) to play', read_only=True),
    thread_priority_param(0, '40 on a lab PC whose loop runs at 50, like the recorder: the '
                          'replay keeps its timing on a busy machine'),
    ParamSpec('rate', 1.0, 'Speed factor of the replay (2 = twice as fast); may be changed '
              'while playing', '', min=0.01, max=100.0),
    ParamSpec('start_offset_s', 0.0, 'Bag time skipped from the first message', 's',
              min=0.0, max=1e9, read_only=True),
    ParamSpec('duration_s', 0.0, 'Bag time played from the offset; 0 = to the end', 's',
              min=0.0, max=1e9, read_only=True),
    ParamSpec('loop', False, 'Play the window again after its end (until stopped)'),
    ParamSpec('wait_for_subscribers_s', 0.0, 'Before playing, wait up to this long for every '
              'played topic to have a matched subscriber', 's', min=0.0, max=3600.0,
              read_only=True),
    ParamSpec('match_settle_s', 0.25, 'After every played topic has a matched subscriber, '
              'wait this long before the first message, so that each subscriber has matched '
              'the publisher too (with wait_for_subscribers_s > 0 only)', 's', min=0.0, max=60.0,
              read_only=True),
    ParamSpec('clock_rate_hz', 0.0, 'Publish the bag time on /clock at this rate, for nodes '
              'started with use_sim_time (0: no /clock; ros2 bag play --clock uses 40 Hz)', 'Hz',
              min=0.0, max=1000.0, read_only=True),
    ParamSpec('tick_s', 0.001, 'Period of the timer that publishes the messages due', 's',
              min=1e-4, max=0.1, read_only=True),
    ParamSpec('drain_timeout_s', 3.0, 'After the last message, wait up to this long for '
              'reliable subscribers to acknowledge everything (Fast DDS acknowledges on its '
              '3 s heartbeat)', 's', min=0.0, max=60.0, read_only=True),
)

_RELIABILITY = {'reliable': ReliabilityPolicy.RELIABLE, 'best_effort': ReliabilityPolicy.BEST_EFFORT}
_DURABILITY = {'volatile': DurabilityPolicy.VOLATILE,
               'transient_local': DurabilityPolicy.TRANSIENT_LOCAL}


def publisher_qos(policies: Policies) -> QoSProfile:
    """The rclpy profile of :func:`publisher_policies`."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=policies.depth,
                      reliability=_RELIABILITY[policies.reliability],
                      durability=_DURABILITY[policies.durability])


class PlayerNode(Node):
    """Publishes a bag's messages when they are due."""

    def __init__(self) -> None:
        super().__init__('player')
        self.params = rosutil.ParameterBinding(self, NODE_PARAMS, validator=self._validate,
                                               on_change=self._on_change)
        self.declare_parameter('topics', Parameter.Type.STRING_ARRAY, ParameterDescriptor(
            description='Topics to play; empty = all', read_only=True))
        try:
            topics = list(self.get_parameter('topics').value or [])
        except ParameterUninitializedException:
            topics = []
        path = Path(self.params['bag'])
        self._reader = BagReader(path)
        try:
            damage = self._reader.verify()
            for line in self._reader.warnings + damage:
                self.get_logger().warning(line)
            self._playback = Playback(
                self._reader, topics=topics, rate=self.params['rate'],
                start_offset_s=self.params['start_offset_s'],
                duration_s=self.params['duration_s'], loop=self.params['loop'])
            self._topic_pubs = self._create_publishers()
        except Exception:
            self._reader.close()
            raise
        self._playback.topics = list(self._topic_pubs)
        self._counts = dict.fromkeys(self._topic_pubs, 0)
        self._state = 'waiting'
        self._now_ns: Callable[[], int] = time.monotonic_ns
        t0 = self._now_ns()
        self._wait_until_ns = t0 + round(self.params['wait_for_subscribers_s'] * 1e9)
        self._drain_until_ns = 0
        self._settle_until_ns = 0
        self._started_ns = 0
        self._timer = self.create_timer(self.params['tick_s'], self._tick)
        self._clock_pub = None
        if self.params['clock_rate_hz'] > 0:
            self._clock_pub = self.create_publisher(
                Clock, '/clock', QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                                            reliability=ReliabilityPolicy.BEST_EFFORT))
            self._clock_timer = self.create_timer(1.0 / self.params['clock_rate_hz'], self._publish_clock)
            self._publish_clock()
        self.get_logger().info(
            f'playing {len(self._topic_pubs)} topic(s) of {path} at rate {self.params["rate"]:g}')

    @staticmethod
    def _validate(values: dict[str, Any]) -> str | None:
        return None if values['bag'] else 'bag is empty: give the bag to play (-p bag:=runs/NAME)'

    def _on_change(self, changed: dict[str, Any]) -> None:
        if 'rate' in changed:
            self._playback.set_rate(changed['rate'], self._now_ns())
            self.get_logger().info(f'rate {changed["rate"]:g}')
        if 'loop' in changed:
            self._playback.loop = changed['loop']

    def _create_publishers(self) -> dict[str, Any]:
        publishers = {}
        for topic in self._playback.topics:
            info = self._reader.topics[topic]
            try:
                msg_class = message_class(info.msgtype)
            except ValueError as exc:
                self.get_logger().warning(f'not playing {topic}: {exc}')
                continue
            if info.serialization_format != 'cdr':
                self.get_logger().warning(
                    f'not playing {topic}: serialization {info.serialization_format!r} is not cdr')
                continue
            policies = publisher_policies(info.offered_qos_profiles)
            publishers[topic] = self.create_publisher(msg_class, topic, publisher_qos(policies))
            self.get_logger().info(f'{topic} [{info.msgtype}] {policies.reliability}, '
                                   f'{policies.durability}, depth {policies.depth}')
        if not publishers:
            raise ValueError('no topic of the bag can be played (see the warnings above)')
        return publishers

    # ------------------------------------------------------------ the replay
    def _publish_clock(self) -> None:
        if not self.context.ok():
            return
        sec, nanosec = divmod(self._playback.bag_time_ns(self._now_ns()), 1_000_000_000)
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = int(sec), int(nanosec)
        self._clock_pub.publish(msg)

    def _tick(self) -> None:
        now = self._now_ns()
        if self._state == 'waiting':
            ready = all(p.get_subscription_count() > 0 for p in self._topic_pubs.values())
            if ready or now >= self._wait_until_ns:
                if not ready:
                    missing = [t for t, p in self._topic_pubs.items() if p.get_subscription_count() == 0]
                    if self.params['wait_for_subscribers_s'] > 0:
                        self.get_logger().warning('no subscriber on ' + ', '.join(missing))
                self._state = 'settling'
                settle = self.params['match_settle_s'] if ready and self.params['wait_for_subscribers_s'] > 0 else 0.0
                self._settle_until_ns = now + round(settle * 1e9)
            else:
                return
        if self._state == 'settling':
            if now < self._settle_until_ns:
                return
            self._state = 'playing'
            self._started_ns = now
            self._playback.start(now)
        if self._state == 'playing':
            publishers, counts = self._topic_pubs, self._counts
            for msg in self._playback.due(now):
                data = msg.data
                publishers[msg.topic].publish(data if type(data) is bytes else bytes(data))
                counts[msg.topic] += 1
            if self._playback.finished:
                self._state = 'draining'
                self._drain_until_ns = now + round(self.params['drain_timeout_s'] * 1e9)
        if self._state == 'draining':
            zero = Duration(seconds=0)
            waiting = [t for t, p in self._topic_pubs.items() if not p.wait_for_all_acked(zero)]
            if not waiting or now >= self._drain_until_ns:
                if waiting:
                    self.get_logger().warning(
                        f'not acknowledged by every subscriber {self.params["drain_timeout_s"]:g} s '
                        'after the last message: ' + ', '.join(waiting))
                self._finish(now, not waiting)

    def _finish(self, now_ns: int, acked: bool) -> None:
        self._state = 'done'
        self._timer.cancel()
        if self._clock_pub is not None:
            self._publish_clock()   # the last message's time, for the nodes on sim time
            self._clock_timer.cancel()   # no /clock on the context shut down below
        self._log_summary(now_ns, '' if acked else '; not all acknowledged')
        self.context.try_shutdown()  # ends rosutil.spin; the process exits 0

    def _log_summary(self, now_ns: int, note: str) -> None:
        log = self.get_logger()
        played_s = (now_ns - self._started_ns) * 1e-9 if self._started_ns else 0.0
        log.info(f'played {self._playback.published} messages in {played_s:.3f} s '
                 f'({self._playback.passes} pass(es)){note}')
        width = max(len(t) for t in self._counts)
        for topic, count in sorted(self._counts.items()):
            log.info(f'  {topic:<{width}}  {count:>8d}')

    def destroy_node(self) -> None:
        if self._state != 'done':  # stopped by a signal
            self._state = 'done'
            self._log_summary(self._now_ns(), '; stopped before the end')
        self._reader.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return rosutil.run(PlayerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())

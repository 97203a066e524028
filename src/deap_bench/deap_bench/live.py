"""What ``ros2 run deap_bench live`` serves to Foxglove, and how often (no rclpy).

The live view forwards the bench's topics, as the CDR bytes DDS delivered, to
Foxglove's WebSocket protocol (:mod:`deap_bench.live_node`). This module holds
the parts that need no ROS:

* :data:`LIVE_TOPICS`: the served topics and their types (docs/architecture.md, "Topics":
  the bench's, ``/diagnostics`` among them), the same names a recorded bag has, so that one
  Foxglove layout (``config/foxglove_layout.json``) opens both;
* :func:`channel_schema`: the ``ros2msg`` schema Foxglove decodes a channel
  with, the concatenated definition a rosbag2 MCAP bag stores
  (:func:`deap_bag.schemas.message_definition`);
* :class:`Decimator`: at most ``rate_hz`` messages per second of one stream, so
  that a browser can draw 1 kHz streams. Only the streams, each of one publisher, are
  decimated (``LiveTopic.decimated``); the sparse topics pass untouched: the set point,
  and ``/diagnostics``, where every node publishes and arrays of two nodes can arrive
  within one period.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from typing import Any, NamedTuple

from deap_bag.schemas import BENCH_TOPICS, message_definition

#: Foxglove's usual WebSocket port (foxglove_bridge, the SDK, the app's default).
DEFAULT_PORT = 8765
#: Where the server listens by default: this machine only (no authentication).
DEFAULT_HOST = '127.0.0.1'
#: Default decimation: messages per second and topic a browser plot keeps up with.
DEFAULT_RATE_HZ = 100.0
#: Message encoding of every channel: the CDR bytes as DDS delivered them.
MESSAGE_ENCODING = 'cdr'
#: Schema encoding of every channel: the ROS 2 ``.msg`` text (as in a rosbag2 MCAP bag).
SCHEMA_ENCODING = 'ros2msg'


class LiveTopic(NamedTuple):
    """One served topic: its (default) name, its ROS 2 type, and whether it is decimated."""

    topic: str
    msgtype: str
    decimated: bool = True


#: The sparse roles: never decimated.
_SPARSE_ROLES = ('setpoint', 'diagnostics')


#: The topics the live view serves, in the order they are advertised.
LIVE_TOPICS: tuple[LiveTopic, ...] = tuple(
    LiveTopic(BENCH_TOPICS[role].topic, BENCH_TOPICS[role].msgtype, role not in _SPARSE_ROLES)
    for role in ('wrench', 'setpoint', 'command', 'hv_voltage', 'controller_state',
                 'actuator_state', 'diagnostics'))


class ChannelSchema(NamedTuple):
    """What a Foxglove channel advertises for one topic."""

    topic: str
    message_encoding: str  #: ``cdr``
    schema_name: str  #: the ROS 2 type, ``pkg/msg/Type``
    schema_encoding: str  #: ``ros2msg``
    schema_text: str  #: concatenated definition, dependencies after a line of ``=``


def channel_schema(topic: LiveTopic) -> ChannelSchema:
    """The channel of ``topic``: CDR messages with the ``ros2msg`` schema of its type.

    Raises:
        ValueError: the type is unknown to the bench's typestore (e.g. the
            ``deap_msgs`` definitions are not found).
    """
    definition = message_definition(topic.msgtype)
    return ChannelSchema(topic.topic, MESSAGE_ENCODING, topic.msgtype, definition.encoding,
                         definition.text)


def channel_schemas(topics: tuple[LiveTopic, ...] = LIVE_TOPICS) -> Mapping[str, ChannelSchema]:
    """:func:`channel_schema` of every topic, by name."""
    return {t.topic: channel_schema(t) for t in topics}


class Decimator:
    """Let through at most ``rate_hz`` messages per second of one stream.

    A message is accepted when its arrival time reaches the next slot; the slots
    advance by ``1/rate_hz`` from the last one taken, so a 1 kHz stream gives
    ``rate_hz`` messages per second on average even when arrivals jitter, and a
    pause (no message for longer than a period) does not bank slots for a burst.
    ``rate_hz`` 0 lets everything through (no decimation).
    """

    def __init__(self, rate_hz: float) -> None:
        self._period_ns = 0
        self._next_ns: int | None = None
        self.accepted = 0
        self.dropped = 0
        self.set_rate(rate_hz)

    @property
    def rate_hz(self) -> float:
        return 0.0 if self._period_ns == 0 else 1e9 / self._period_ns

    def set_rate(self, rate_hz: float) -> None:
        """Change the rate (takes effect from the next accepted message).

        Raises:
            ValueError: ``rate_hz`` is negative, NaN or infinite.
        """
        if not isinstance(rate_hz, (int, float)) or not math.isfinite(rate_hz) or rate_hz < 0:
            raise ValueError(f'rate_hz must be a finite number >= 0, got {rate_hz!r}')
        self._period_ns = 0 if rate_hz == 0 else round(1e9 / rate_hz)

    def accept(self, now_ns: int) -> bool:
        """True if the message arriving at ``now_ns`` (a monotonic clock) is to be sent."""
        period = self._period_ns
        if period == 0:
            self.accepted += 1
            return True
        slot = self._next_ns
        if slot is not None and now_ns < slot:
            self.dropped += 1
            return False
        # on time: the next slot follows this one; late by more than a period: restart
        self._next_ns = slot + period if slot is not None and now_ns - slot < period else now_ns + period
        self.accepted += 1
        return True


#: A message path's filter (``{name=="hv_amplifier"}``) or slice (``[:]``, ``[0]``).
_PATH_DECORATION = re.compile(r'\{([A-Za-z_][A-Za-z0-9_]*)\s*==\s*[^}]*\}|\[[^\]]*\]')


def message_path_error(path: str, topics: tuple[LiveTopic, ...] = LIVE_TOPICS,
                       typestore: Any = None) -> str | None:
    """Why the Foxglove message path ``path`` (``/topic.field.field``) cannot resolve, or None.

    The topic must be one of ``topics``; every field, and every field a filter
    (``{key=="state"}``) tests, must exist in the type's definition
    (:func:`deap_bag.schemas.bench_typestore`).
    """
    from deap_bag.schemas import bench_typestore
    store = bench_typestore() if typestore is None else typestore
    types = {t.topic: t.msgtype for t in topics}
    topic = next((t for t in sorted(types, key=len, reverse=True)
                  if path == t or path.startswith(t + '.') or path.startswith(t + '{')), None)
    if topic is None:
        return f'{path}: not a served topic ({", ".join(types)})'
    msgtype, rest = types[topic], path[len(topic):]
    for part in filter(None, rest.split('.')):
        name = _PATH_DECORATION.sub('', part)
        filters = [m.group(1) for m in _PATH_DECORATION.finditer(part) if m.group(1)]
        fields = dict(store.fielddefs[msgtype][1]) if msgtype is not None else {}
        if name and name not in fields:
            return f'{path}: {msgtype} has no field {name!r}'
        node = fields[name] if name else None
        msgtype = None
        if node is not None:
            kind, details = node
            if kind.name in ('ARRAY', 'SEQUENCE'):
                kind, details = details[0]
            msgtype = details if kind.name == 'NAME' else None
        for field_name in filters:
            if msgtype is None or field_name not in dict(store.fielddefs[msgtype][1]):
                return f'{path}: filter on {field_name!r}, which {msgtype} does not have'
    return None


def layout_message_paths(layout: Mapping[str, Any]) -> list[str]:
    """Every message path a Foxglove layout's panels read (plots, x axes, state transitions)."""
    paths: list[str] = []
    for config in layout.get('configById', {}).values():
        for series in config.get('paths', []):
            paths.append(series['value'])
        if isinstance(config.get('xAxisPath'), Mapping):
            paths.append(config['xAxisPath']['value'])
        if config.get('topicToRender'):
            paths.append(config['topicToRender'])
    return paths


def port_in_use_message(host: str, port: int, error: str) -> str:
    """The reason ``live`` gives when it cannot listen on ``host:port``."""
    return (f'cannot serve Foxglove on {host}:{port}: {error}. Another live view or a '
            f'foxglove_bridge may be running; stop it or choose another port with '
            f'--ros-args -p port:=<port>')


__all__ = ['ChannelSchema', 'DEFAULT_HOST', 'DEFAULT_PORT', 'DEFAULT_RATE_HZ', 'Decimator',
           'LIVE_TOPICS', 'LiveTopic', 'MESSAGE_ENCODING', 'SCHEMA_ENCODING', 'channel_schema',
           'channel_schemas', 'layout_message_paths', 'message_path_error', 'port_in_use_message']

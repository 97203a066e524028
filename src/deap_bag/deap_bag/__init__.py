"""rosbag2-compatible MCAP bags for the bench: writing, reading, recovering (no rclpy).

* :class:`BagWriter` writes a rosbag2 bag (folder, ``metadata.yaml``, ``NAME_0.mcap``)
  from serialized CDR messages, flushing a chunk at least every 50 ms of bench time.
* :class:`BagReader` reads ours, ``ros2 bag record -s mcap`` ones, unfinished and damaged
  ones (a damaged chunk costs that chunk only; :meth:`BagReader.damage_lines` says what was
  lost, one line per damaged part).
* :func:`recover_bag` rewrites an unfinished or damaged bag as a finished one that records
  what was lost.
"""

from .qos import RELIABLE_QOS, SENSOR_DATA_QOS, QosProfile
from .reader import BagError, BagReader, DecodedMessage, RawMessage, TopicColumns, TopicInfo
from .schemas import BENCH_TOPICS, bench_typestore, message_definition
from .writer import DEFAULT_FLUSH_BYTES, DEFAULT_FLUSH_INTERVAL_S, BagWriter


def __getattr__(name: str):
    if name in ('recover_bag', 'RecoveryReport'):
        from . import recover

        return getattr(recover, name)
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')


__all__ = [
    'BENCH_TOPICS',
    'DEFAULT_FLUSH_BYTES',
    'DEFAULT_FLUSH_INTERVAL_S',
    'RELIABLE_QOS',
    'SENSOR_DATA_QOS',
    'BagError',
    'BagReader',
    'BagWriter',
    'DecodedMessage',
    'QosProfile',
    'RawMessage',
    'RecoveryReport',
    'TopicColumns',
    'TopicInfo',
    'bench_typestore',
    'message_definition',
    'recover_bag',
]

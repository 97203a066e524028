"""Write rosbag2 bags with MCAP storage, crash-safe, from serialized CDR messages.

A bag is a folder ``NAME/`` holding ``metadata.yaml`` and ``NAME_0.mcap`` (``NAME_1.mcap``,
... when it is split), the layout ``ros2 bag record -s mcap`` (Jazzy) produces, so ``ros2 bag
info``, ``ros2 bag play``, Foxglove and PlotJuggler open it. What is matched, record by record:

* MCAP Header profile ``ros2``; one Schema per type (name ``pkg/msg/Type``, encoding
  ``ros2msg``, the concatenated definition of :mod:`.schemas`); one Channel per topic
  (message encoding ``cdr``, metadata ``offered_qos_profiles`` as a YAML string and
  ``topic_type_hash`` RIHS01); Messages with ``log_time`` = receive time, ``publish_time`` =
  send time (the receive time if unknown) and ``sequence`` 0, as rosbag2 writes them;
* a Metadata record ``rosbag2`` whose ``serialized_metadata`` is the bag metadata
  (written at open and again at close, as rosbag2 does), plus the run's configuration
  (:mod:`.run_config`);
* ``metadata.yaml`` version 9 (:mod:`.bag_metadata`), written at open so that an
  unfinished bag is still a bag, rewritten when topics are added, with the counts of what
  is in the file after a flush at most every ``metadata_interval_s`` (5 s), and at close:
  a killed recording's ``metadata.yaml`` says what it holds, but for the last seconds.
  The periodic rewrite replaces the file atomically without an ``fsync`` (the executor's
  thread never waits on the disk for it); after a power cut it may be the one before.

Splitting. With ``max_bag_size`` [bytes] and/or ``max_bag_duration_s`` (rosbag2's
``--max-bag-size`` and ``--max-bag-duration``), the file is finished (summary and footer) at
the first flush after it reaches either bound, and the next one opened: each file is a
complete MCAP file of its own (header, schemas, channels, the ``rosbag2`` and recording
records; the run's configuration is in the first). The file is finished (its summary and
footer written), synced to the disk and closed in a thread of its own, so that the writing
thread -- in the composed bench, the 1 kHz loop's -- is not held up by it (and CPython's switch
interval is short meanwhile, so the loop's callbacks do not wait long for the GIL); ``metadata.yaml``
lists every file with its span and count. A killed recorder loses what the last file held
unflushed; a file it had split from but not yet finished has every chunk and no summary, and
is read by scanning.

Crash safety. The open chunk lives in memory only; everything else is in the file. The
chunk is closed and handed to the operating system (``write`` + ``flush``; then ``fsync``
in a background thread) as soon as it spans ``flush_interval_s`` of bench time (receive
time) or of wall time, or holds ``flush_bytes``. A SIGKILL therefore loses at most the
messages of the last ``flush_interval_s`` (the page cache survives the process); the
``fsync`` extends that to a power cut, lagging by the time one ``fsync`` takes. When no
message arrives the wall-time bound needs a call to :meth:`BagWriter.poll` (a timer in the
recorder node). The killed file has no summary or footer; :mod:`.reader` reads it as it is
and :mod:`.recover` rewrites it as a finished bag.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapWriter
from rosbags.typesys.store import Typestore

from .bag_folder import OPENING_SUFFIX
from .bag_metadata import (
    FileRecordInfo,
    TopicRecordInfo,
    bag_metadata_dict,
    serialized_metadata,
    write_metadata_file,
)
from .file_retire import Fsyncer, retire_file
from .qos import RELIABLE_QOS, QosProfile, qos_profiles_to_yaml
from .run_config import (
    CONFIG_RECORD,
    CONFIG_UPDATE_RECORD,
    RECORDING_RECORD,
    config_record,
    config_update_record,
    flatten_config,
    software_provenance,
)
from .schemas import bench_typestore, message_definition

#: Default flush bound in bench time (and wall time) [s].
DEFAULT_FLUSH_INTERVAL_S = 0.050
#: Default flush bound in bytes of the open chunk (128 KiB).
DEFAULT_FLUSH_BYTES = 128 * 1024
#: At most this often [s], after a flush, ``metadata.yaml`` is rewritten with the counts so far.
DEFAULT_METADATA_INTERVAL_S = 5.0
#: rosbag2 refuses a split size below 86 KiB (``max_bagfile_size`` of the storage options).
MIN_SPLIT_BYTES = 86 * 1024

_COMPRESSION = {'none': CompressionType.NONE, 'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4}
_LIBRARY = 'deap_bag.writer'


@dataclass
class _Topic:
    info: TopicRecordInfo
    channel_id: int


def _check_split(max_bag_size: int, max_bag_duration_s: float) -> None:
    """ValueError if a split bound is not usable (0: that bound is off)."""
    if isinstance(max_bag_size, bool) or not isinstance(max_bag_size, int) or max_bag_size < 0 \
            or 0 < max_bag_size < MIN_SPLIT_BYTES:
        raise ValueError(f'max_bag_size must be 0 (no split) or at least {MIN_SPLIT_BYTES} bytes, '
                         f'got {max_bag_size!r}')
    if not (isinstance(max_bag_duration_s, (int, float)) and 0 <= max_bag_duration_s < float('inf')):
        raise ValueError(f'max_bag_duration_s must be 0 (no split) or a positive number of seconds, '
                         f'got {max_bag_duration_s!r}')


def _check_options(flush_interval_s: float, flush_bytes: int, compression: str,
                   config: Mapping[str, Any] | None) -> None:
    """ValueError if a flush bound, the compression name or the configuration is not usable."""
    if not (isinstance(flush_interval_s, (int, float)) and 0 < flush_interval_s < float('inf')):
        raise ValueError(f'flush_interval_s must be a positive finite number, got {flush_interval_s!r}')
    if isinstance(flush_bytes, bool) or not isinstance(flush_bytes, int) or flush_bytes <= 0:
        raise ValueError(f'flush_bytes must be a positive integer, got {flush_bytes!r}')
    if compression not in _COMPRESSION:
        raise ValueError(f'compression must be one of {sorted(_COMPRESSION)}, got {compression!r}')
    if config is not None and not isinstance(config, Mapping):
        raise ValueError(f'config must be a mapping, got {type(config).__name__}')


class BagWriter:
    """Write a rosbag2 MCAP bag. Opens (creates the folder) on construction.

    Args:
        path: Bag folder to create; must not exist yet.
        config: The run's configuration, stored as the ``deap_bench.config`` MCAP
            metadata record and, flattened, as ``custom_data`` of ``metadata.yaml``.
        flush_interval_s: Close and flush the open chunk once it spans this much bench
            (receive) time or wall time [s]. Bounds the loss on SIGKILL.
        flush_bytes: ... or once it holds this many bytes.
        fsync: Also ``fsync`` after each flush (in a background thread).
        compression: Chunk compression: ``none`` (rosbag2's default), ``zstd`` or ``lz4``.
        typestore: Typestore for schemas and :meth:`write_message`; default Jazzy plus
            ``deap_msgs``.
        ros_distro: ``ros_distro`` of the metadata; default ``$ROS_DISTRO`` or ``jazzy``.
        custom_data: ``custom_data`` of ``metadata.yaml``; default the flattened ``config``.
        clock: Wall clock [s] for the wall-time flush bound (injectable for tests).
        metadata_interval_s: Rewrite ``metadata.yaml`` with the counts of what the file holds
            after a flush (or a :meth:`poll`), at most this often [s]; ``inf``: at close only.
        max_bag_size: Split to a new file once the file holds this many bytes; 0: no split.
        max_bag_duration_s: Split to a new file once its messages span this much receive
            time [s]; 0: no split.

    Raises:
        FileExistsError: ``path`` exists.
        ValueError: A bad flush or split bound, or compression name.
    """

    def __init__(
        self,
        path: Path | str,
        *,
        config: Mapping[str, Any] | None = None,
        flush_interval_s: float = DEFAULT_FLUSH_INTERVAL_S,
        flush_bytes: int = DEFAULT_FLUSH_BYTES,
        fsync: bool = True,
        compression: str = 'none',
        typestore: Typestore | None = None,
        ros_distro: str | None = None,
        custom_data: Mapping[str, str] | None = None,
        clock: Callable[[], float] = time.monotonic,
        metadata_interval_s: float = DEFAULT_METADATA_INTERVAL_S,
        max_bag_size: int = 0,
        max_bag_duration_s: float = 0.0,
    ) -> None:
        _check_options(flush_interval_s, flush_bytes, compression, config)
        _check_split(max_bag_size, max_bag_duration_s)
        if not (isinstance(metadata_interval_s, (int, float)) and metadata_interval_s > 0):
            raise ValueError(f'metadata_interval_s must be a positive number (inf: at close only), '
                             f'got {metadata_interval_s!r}')
        self.path = Path(path)
        if self.path.exists():
            raise FileExistsError(f'bag path {self.path} exists already; not overwriting')
        self.flush_interval_ns = int(round(flush_interval_s * 1e9))
        self.flush_bytes = flush_bytes
        self.compression = compression
        self.ros_distro = ros_distro or os.environ.get('ROS_DISTRO') or 'jazzy'
        self._store = typestore if typestore is not None else bench_typestore()
        if custom_data is not None:
            self._custom_data = {str(k): str(v) for k, v in custom_data.items()}
        else:
            self._custom_data = flatten_config(config) if config else {}

        self._topics: dict[str, _Topic] = {}
        self._schemas: dict[str, int] = {}
        #: Type -> (encoding, text) of its schema, registered again in every file of a split bag.
        self._definitions: dict[str, tuple[str, str]] = {}
        self._counts: dict[str, int] = {}
        self.message_count = 0
        self.start_ns: int | None = None
        self.end_ns: int | None = None
        self.flush_count = 0
        #: Receive time of the last message handed to the OS (None before the first flush).
        self.flushed_until_ns: int | None = None
        self._pending_bytes = 0
        self._pending_msgs = 0
        self._last_flush_stamp: int | None = None
        self._chunk_opened_wall = 0.0
        self._clock = clock
        self.metadata_interval_s = float(metadata_interval_s)
        self._metadata_wall = clock()
        self._metadata_count = 0
        self._closed = False
        self.max_bag_size = max_bag_size
        self.max_bag_duration_ns = int(round(max_bag_duration_s * 1e9))
        self._files: list[FileRecordInfo] = []
        self._closing = False
        self._retiring: list[threading.Thread] = []
        self._fsync = fsync
        self._recording = {
            **software_provenance(),
            'writer': _LIBRARY,
            'flush_interval_s': repr(flush_interval_s),
            'flush_bytes': str(self.flush_bytes),
            'fsync': str(bool(fsync)).lower(),
            'compression': self.compression,
            'max_bag_size': str(max_bag_size),
            'max_bag_duration_s': repr(float(max_bag_duration_s)),
            'created_unix_ns': str(time.time_ns()),
        }
        self.path.mkdir(parents=True)
        self._open_file(config)
        write_metadata_file(self.path, self._bag_metadata())

    def _open_file(self, config: Mapping[str, Any] | None) -> None:
        """Open the next MCAP file, write its header and metadata records (the configuration
        only in the first) and the schemas and channels of the topics added so far.

        The file is written as ``NAME_k.mcap.opening`` and takes its name once that much is
        handed to the OS: a recording killed while it opens a file (at a split) leaves no
        empty ``.mcap`` file, which no reader could open."""
        self.mcap_path = self.path / f'{self.path.name}_{len(self._files)}.mcap'
        opening = self.mcap_path.with_name(self.mcap_path.name + OPENING_SUFFIX)
        self._files.append(FileRecordInfo(self.mcap_path.name))
        self._file = open(opening, 'xb', buffering=256 * 1024)
        self._mcap = McapWriter(
            self._file,
            chunk_size=1 << 62,  # chunks are closed by the flush policy, not by the library
            compression=_COMPRESSION[self.compression],
            index_types=IndexType.ALL,
            enable_crcs=True,
            enable_data_crcs=True,  # DataEnd's CRC also covers the records outside chunks
        )
        self._mcap.start(profile='ros2', library=_LIBRARY)
        self._mcap.add_metadata('rosbag2', {'serialized_metadata': serialized_metadata(self._bag_metadata())})
        self._mcap.add_metadata(RECORDING_RECORD, self._recording)
        if config:
            self._mcap.add_metadata(CONFIG_RECORD, config_record(config))
        self._schemas = {}
        for name, entry in self._topics.items():
            entry.channel_id = self._register(name, entry.info)
        self._fsyncer: Fsyncer | None = None
        if self._fsync:
            self._fsyncer = Fsyncer(self._file.fileno())
            self._fsyncer.start()
        self._flush_file()
        os.replace(opening, self.mcap_path)

    def _register(self, topic: str, info: TopicRecordInfo, encoding: str = '', text: str = '') -> int:
        """Register ``topic``'s schema (once per file) and channel in the open file; its channel id."""
        schema_id = self._schemas.get(info.msgtype)
        if schema_id is None:
            if not text:
                encoding, text = self._definitions[info.msgtype]
            schema_id = self._mcap.register_schema(info.msgtype, encoding, text.encode('utf-8'))
            self._schemas[info.msgtype] = schema_id
            self._definitions[info.msgtype] = (encoding, text)
        return self._mcap.register_channel(
            topic,
            info.serialization_format,
            schema_id,
            {'offered_qos_profiles': qos_profiles_to_yaml(info.offered_qos_profiles),
             'topic_type_hash': info.type_description_hash},
        )

    def _split_due(self) -> bool:
        """The open file has reached a split bound (checked after a flush)."""
        current = self._files[-1]
        if self._closing or not current.message_count:
            return False
        if self.max_bag_size and self._file.tell() >= self.max_bag_size:
            return True
        return bool(self.max_bag_duration_ns and current.start_ns is not None and current.end_ns is not None
                    and current.end_ns - current.start_ns >= self.max_bag_duration_ns)

    def _split(self) -> None:
        """Hand the open file to a thread of its own that finishes it (:func:`~.file_retire.retire_file`), and open
        the next: the writing thread (in the composed bench, the loop's) only opens the next file.
        Every chunk of the old file is in the OS already; a recording killed before the thread
        finishes it leaves a file without its summary, which the reader scans."""
        serialized = serialized_metadata(self._bag_metadata())
        retire = threading.Thread(target=retire_file, args=(self._mcap, self._file, self._fsyncer, serialized),
                                  name='bag-retire', daemon=True)
        self._open_file(None)
        write_metadata_file(self.path, self._bag_metadata(), fsync=False)
        retire.start()     # after the next file is open: the two would share the GIL
        self._retiring = [t for t in self._retiring if t.is_alive()] + [retire]

    # -- topics ----------------------------------------------------------------------------
    def add_topic(
        self,
        topic: str,
        msgtype: str,
        *,
        qos: QosProfile | Sequence[QosProfile] | None = None,
        msgdef: tuple[str, str] | None = None,
        type_hash: str | None = None,
        serialization_format: str = 'cdr',
    ) -> None:
        """Declare a topic (one MCAP channel). Adding a known topic again is a no-op.

        Args:
            topic: Topic name, e.g. ``/load_cell/wrench``.
            msgtype: Full type name, e.g. ``geometry_msgs/msg/WrenchStamped``.
            qos: The profile(s) the publishers offered; default :data:`RELIABLE_QOS`.
            msgdef: ``(encoding, text)`` of the schema, to copy a definition from another
                bag; default: generated from the typestore.
            type_hash: RIHS01 hash to go with ``msgdef``.
            serialization_format: ``cdr``.

        Raises:
            ValueError: Bad names, a topic already added with another type, or a type
                unknown to the typestore while ``msgdef`` is not given.
        """
        self._check_open()
        if not isinstance(topic, str) or not topic.startswith('/'):
            raise ValueError(f'topic must be an absolute name starting with "/", got {topic!r}')
        if not isinstance(msgtype, str) or msgtype.count('/') != 2:
            raise ValueError(f'msgtype must look like "pkg/msg/Type", got {msgtype!r}')
        known = self._topics.get(topic)
        if known is not None:
            if known.info.msgtype != msgtype:
                raise ValueError(
                    f'topic {topic} was added with type {known.info.msgtype}, not {msgtype}'
                )
            return
        profiles = [RELIABLE_QOS] if qos is None else ([qos] if isinstance(qos, QosProfile) else list(qos))
        if msgdef is None:
            definition = message_definition(msgtype, self._store)
            encoding, text, rihs = definition.encoding, definition.text, definition.type_hash
        else:
            encoding, text = msgdef
            rihs = type_hash or ''
        if type_hash is not None:
            rihs = type_hash
        info = TopicRecordInfo(topic, msgtype, profiles, rihs, serialization_format)
        if msgtype not in self._schemas:
            self._definitions[msgtype] = (encoding, text)
        self._topics[topic] = _Topic(info, self._register(topic, info))
        self._counts[topic] = 0
        write_metadata_file(self.path, self._bag_metadata())

    @property
    def topics(self) -> dict[str, str]:
        """Topic -> type of every added topic."""
        return {name: t.info.msgtype for name, t in self._topics.items()}

    # -- messages --------------------------------------------------------------------------
    def write(
        self,
        topic: str,
        data: bytes | bytearray | memoryview,
        log_time_ns: int,
        *,
        msgtype: str | None = None,
        publish_time_ns: int | None = None,
    ) -> None:
        """Write one serialized (CDR) message.

        Args:
            topic: Topic name; added on first use if ``msgtype`` is given.
            data: The CDR bytes as received (``raw=True`` subscription).
            log_time_ns: Receive time [ns] (the bench clock; sim time in simulation).
            msgtype: Type name, needed only for a topic not added yet.
            publish_time_ns: Send time [ns] if known, else the receive time is stored.

        Raises:
            ValueError: Unknown topic without ``msgtype``, or a negative time.
        """
        entry = self._topics.get(topic)
        if entry is None:
            if msgtype is None:
                raise ValueError(f'topic {topic!r} was not added; pass msgtype= or call add_topic')
            self.add_topic(topic, msgtype)
            entry = self._topics[topic]
        elif self._closed:
            self._check_open()
        if log_time_ns < 0:
            raise ValueError(f'log_time_ns must be >= 0, got {log_time_ns}')
        self._mcap.add_message(
            entry.channel_id,
            log_time_ns,
            data if isinstance(data, bytes) else bytes(data),
            log_time_ns if publish_time_ns is None else publish_time_ns,
        )
        self._counts[topic] += 1
        self.message_count += 1
        if self.start_ns is None or log_time_ns < self.start_ns:
            self.start_ns = log_time_ns
        if self.end_ns is None or log_time_ns > self.end_ns:
            self.end_ns = log_time_ns
        current = self._files[-1]
        current.message_count += 1
        if current.start_ns is None or log_time_ns < current.start_ns:
            current.start_ns = log_time_ns
        if current.end_ns is None or log_time_ns > current.end_ns:
            current.end_ns = log_time_ns
        if self._pending_msgs == 0:
            self._chunk_opened_wall = self._clock()
            if self._last_flush_stamp is None:
                self._last_flush_stamp = log_time_ns
        self._pending_msgs += 1
        self._pending_bytes += len(data) + 31  # message record: 9 opcode/length + 22 header
        if (
            log_time_ns - self._last_flush_stamp >= self.flush_interval_ns
            or self._pending_bytes >= self.flush_bytes
            or (self._clock() - self._chunk_opened_wall) * 1e9 >= self.flush_interval_ns
        ):
            self.flush()

    def write_message(self, topic: str, msg: Any, log_time_ns: int, *, msgtype: str | None = None) -> None:
        """Serialize ``msg`` (a rosbags message object) with the typestore and write it."""
        msgtype = msgtype or getattr(msg, '__msgtype__', None)
        if msgtype is None:
            raise ValueError('msg has no __msgtype__; pass msgtype=')
        self.write(topic, self._store.serialize_cdr(msg, msgtype), log_time_ns, msgtype=msgtype)

    # -- metadata --------------------------------------------------------------------------
    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write an MCAP Metadata record (name and string map) now."""
        self._check_open()
        if not isinstance(name, str) or not name:
            raise ValueError(f'name must be a non-empty string, got {name!r}')
        bad = [k for k, v in data.items() if not isinstance(k, str) or not isinstance(v, str)]
        if bad:
            raise ValueError(f'metadata keys and values must be strings; bad keys: {bad!r}')
        self.flush()  # keep the record after the messages that preceded it
        self._mcap.add_metadata(name, dict(data))
        self._flush_file()

    def record_config_change(self, changes: Mapping[str, Any], log_time_ns: int) -> None:
        """Record a change of the configuration (e.g. a gain set live) at bench time."""
        self.add_metadata(CONFIG_UPDATE_RECORD, config_update_record(changes, log_time_ns))

    # -- flushing and closing ----------------------------------------------------------------
    def _flush_file(self) -> None:
        self._mcap.flush()  # closes the open chunk (if it holds messages), writes, flushes
        if self._fsyncer is not None:
            self._fsyncer.request()

    def flush(self) -> None:
        """Close the open chunk and hand it to the OS now (then fsync, if enabled)."""
        self._check_open()
        if self._pending_msgs:
            self._flush_file()
            self.flush_count += 1
            self._last_flush_stamp = self.end_ns
            self.flushed_until_ns = self.end_ns
            self._pending_msgs = 0
            self._pending_bytes = 0
            if self._split_due():
                self._split()
        self._refresh_metadata()

    def _refresh_metadata(self) -> None:
        """Rewrite ``metadata.yaml`` (no fsync) when it lags what the file holds and the interval passed."""
        if self._pending_msgs or self._metadata_count == self.message_count:
            return
        now = self._clock()
        if now - self._metadata_wall >= self.metadata_interval_s:
            write_metadata_file(self.path, self._bag_metadata(), fsync=False)
            self._metadata_wall = now
            self._metadata_count = self.message_count

    def poll(self) -> None:
        """Flush if the open chunk is older than the flush interval in wall time.

        Call from a timer (e.g. every 10 ms) so the bound holds when messages stop.
        """
        if self._pending_msgs and (self._clock() - self._chunk_opened_wall) * 1e9 >= self.flush_interval_ns:
            self.flush()
        else:
            self._refresh_metadata()

    def _bag_metadata(self) -> dict[str, Any]:
        topics = []
        for name, entry in self._topics.items():
            entry.info.message_count = self._counts[name]
            topics.append(entry.info)
        return bag_metadata_dict(
            files=self._files,
            topics=topics,
            start_ns=self.start_ns,
            end_ns=self.end_ns,
            message_count=self.message_count,
            custom_data=self._custom_data,
            ros_distro=self.ros_distro,
        )

    def close(self) -> None:
        """Write the last chunk, the summary and footer, and the final ``metadata.yaml``."""
        if self._closed:
            return
        self._closing = True   # the last flush does not open a file of its own
        self.flush()
        self._mcap.add_metadata('rosbag2', {'serialized_metadata': serialized_metadata(self._bag_metadata())})
        self._mcap.finish()
        self._closed = True
        if self._fsyncer is not None:
            self._fsyncer.stop()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        for retire in self._retiring:
            retire.join()
        write_metadata_file(self.path, self._bag_metadata())

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f'bag {self.path} is closed')

    @property
    def mcap_paths(self) -> list[Path]:
        """The bag's ``.mcap`` files so far, in order (more than one once it has split)."""
        return [self.path / f.path for f in self._files]

    @property
    def fsync_count(self) -> int:
        """fsyncs the background thread has completed (0 with ``fsync=False``)."""
        return self._fsyncer.count if self._fsyncer is not None else 0

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        # Close properly even after an error: the data written so far stays a valid bag.
        self.close()

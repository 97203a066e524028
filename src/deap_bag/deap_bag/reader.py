"""Read rosbag2 MCAP bags: ours, ``ros2 bag record -s mcap`` ones, and unfinished ones.

A bag is a folder with ``metadata.yaml`` and one or more ``.mcap`` files (rosbag2 splits
long recordings into ``name_0.mcap``, ``name_1.mcap`` ...); a lone ``.mcap`` file is
accepted too. Files are read with :mod:`.mcap_scan`, which does not need the footer and
summary, so a bag whose writer was killed reads up to its last complete chunk (``complete``
is then False and ``problems`` says where the file stops; see :mod:`.recover` to rewrite
it as a clean bag). A damaged chunk costs that chunk only: it is skipped and listed in
:attr:`BagReader.damage` (:meth:`BagReader.damage_lines` says it in one line each, with
the messages and time span lost); :meth:`BagReader.verify` reads every chunk once so that
the list is complete before the messages are used. A ``metadata.yaml`` that cannot be used
(not UTF-8, not YAML, wrong types, missing keys) is ignored with a line in
:attr:`BagReader.warnings` when the folder's ``.mcap`` files can be read without it, and
is a :class:`BagError` otherwise. Where a damaged chunk held the only Channel or Schema
record of a topic, the topic is rebuilt from ``metadata.yaml`` (by name for a schema; by
position for a channel of this package's writer, which numbers channels in the order
``metadata.yaml`` lists the topics), and said so in :attr:`BagReader.warnings`.

Messages come out in receive-time (``log_time``) order, as ``ros2 bag play`` plays them.
"""

from __future__ import annotations

import heapq
from collections.abc import Collection, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from operator import itemgetter
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from rosbags.typesys.store import Typestore

from .bag_folder import OPENING_SUFFIX, BagError, resolve_bag
from .bag_metadata import METADATA_FILENAME
from .columnar import decode_columns
from .mcap_scan import ChannelInfo, Damage, McapFile, McapFormatError, McapScan, SchemaInfo, Segment, holds_nothing
from .qos import QosProfile, parse_qos_profiles, qos_profiles_to_yaml
from .run_config import (
    CONFIG_RECORD,
    CONFIG_UPDATE_RECORD,
    LOG_TIME_KEY,
    config_from_record,
)
from .schemas import bench_typestore, message_definition, new_bench_typestore, register_schema

#: The MCAP Header ``library`` of :class:`.writer.BagWriter`.
OUR_LIBRARY = 'deap_bag.writer'
#: MCAP Metadata record :mod:`.recover` writes into a recovered bag: what the source lost.
RECOVERY_RECORD = 'deap_bench.recovery'


class RawMessage(NamedTuple):
    """One message as recorded: CDR bytes, receive time in ns."""

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes


class DecodedMessage(NamedTuple):
    """One message deserialised with the typestore."""

    topic: str
    msgtype: str
    log_time_ns: int
    msg: Any


#: Messages :meth:`BagReader.column_batches` gathers before it decodes them (about 10 MB of
#: the bench's messages): few enough calls that decoding costs what one pass costs.
BATCH_MESSAGES = 200_000


class TopicColumns(NamedTuple):
    """All messages of one topic as numpy arrays, sorted by receive time."""

    log_time_ns: np.ndarray  #: int64 receive times
    fields: dict[str, np.ndarray]  #: flattened field path -> values


@dataclass
class TopicInfo:
    """A recorded topic."""

    name: str
    msgtype: str
    message_count: int = 0
    serialization_format: str = 'cdr'
    offered_qos_profiles: list[QosProfile] = field(default_factory=list)
    type_description_hash: str = ''
    schema_encoding: str = ''
    schema_text: str = ''


class BagReader:
    """Read a rosbag2 MCAP bag.

    Args:
        path: Bag folder (with ``metadata.yaml``) or a single ``.mcap`` file.
        typestore: Typestore for deserialising; default: ROS 2 Jazzy plus ``deap_msgs``,
            extended with any type a schema in the bag defines that it lacks.

    Raises:
        FileNotFoundError: ``path`` does not exist.
        BagError: ``path`` is not a bag, a file in it is not MCAP, or its ``metadata.yaml``
            cannot be used and there is no ``.mcap`` file to read instead.
    """

    def __init__(self, path: Path | str, *, typestore: Typestore | None = None) -> None:
        self.path = Path(path)
        self.bag_dir, files, self.bag_metadata, self.warnings = resolve_bag(self.path)
        self.files = list(files)
        # a writer killed while it opened its next file (at a split) leaves it under its
        # temporary name: every file listed may be finished, yet the recording did not end
        self._opening = (sorted(p.name for p in self.bag_dir.glob('*.mcap' + OPENING_SUFFIX))
                         if self.path.is_dir() else [])
        for name in self._opening:   # said here only: info, export and recover print warnings and problems
            self.warnings.append(f'{self.bag_dir / name}: the recording ended as it opened this file '
                                 '(it holds no message and is left out)')
        self._mcaps: list[McapFile] = []
        self._indexed: list[bool] = []
        self._typestore = typestore
        self._own_typestore = typestore is not None
        try:
            for file in list(self.files):
                try:
                    mc = McapFile(file)
                except OSError as exc:
                    raise BagError(f'{file}: cannot be read: {exc.strerror or exc}') from None
                except McapFormatError as exc:
                    if not holds_nothing(file):
                        raise BagError(str(exc)) from None
                    self.files.remove(file)   # a writer killed as it opened the file: nothing is lost
                    self.warnings.append(f'{file} is empty: the recording ended as it was opened; '
                                         'it holds no message and is left out')
                    continue
                self._mcaps.append(mc)
                indexed = mc.needs_index()
                if indexed:
                    mc.build_index()
                else:
                    mc.settle_times()
                self._indexed.append(indexed)
                self._rebuild_topics(mc)
                mc.release_pages()   # the scan read the file's summary (or all of it, to index it)
            if not self.files:
                raise BagError(f'{self.path}: no file of the bag holds anything ({"; ".join(self.warnings)})')
        except BaseException:
            self.close()
            raise
        self._channels: dict[tuple[int, int], TopicInfo] = {}
        self.topics: dict[str, TopicInfo] = {}
        self._counted: set[int] = set()
        self._collect_topics()
        for name, data in self.metadata_records:
            if name == RECOVERY_RECORD and data.get('complete') != 'true':
                spans = data.get('lost_spans_ns') or ''
                after = data.get('lost_after_ns') or ''
                self.warnings.append(
                    f'{self.path} was recovered from an incomplete bag ({data.get("source", "?")}): '
                    f'{data.get("lost_messages", "unknown")} messages of damaged parts lost'
                    + (f' (receive times {spans.replace(",", ", ")} ns)' if spans else '')
                    + (f', and the end of an unfinished chunk (until {after} ns)' if after else '')
                    + ('; the source was unfinished: what its writer had not flushed is not in it'
                       if data.get('source_finished') == 'false' else ''))

    # -- lifecycle -----------------------------------------------------------------------
    def close(self) -> None:
        """Release the memory maps."""
        for mc in self._mcaps:
            mc.close()
        self._mcaps = []

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- topics rebuilt from metadata.yaml ----------------------------------------------------
    def _metadata_topics(self) -> list[tuple[str, str, Any, str]]:
        """(name, type, offered QoS, type hash) of each topic ``metadata.yaml`` lists, in order."""
        out = []
        for item in (self.bag_metadata or {}).get('topics_with_message_count') or []:
            meta = item.get('topic_metadata') if isinstance(item, dict) else None
            if not isinstance(meta, dict) or not isinstance(meta.get('name'), str) \
                    or not isinstance(meta.get('type'), str):
                return []
            hash_ = meta.get('type_description_hash')
            out.append((meta['name'], meta['type'], meta.get('offered_qos_profiles'),
                        hash_ if isinstance(hash_, str) else ''))
        return out

    def _rebuilt_schema(self, scan: McapScan, sid: int, msgtype: str) -> None:
        try:
            definition = message_definition(msgtype, self._typestore)
            encoding, text = definition.encoding, definition.text.encode('utf-8')
        except Exception:
            encoding, text = 'ros2msg', b''
        scan.schemas[sid] = SchemaInfo(sid, msgtype, encoding, text)

    def _rebuild_topics(self, mc: McapFile) -> None:
        """Give channels whose Schema or Channel record was lost with a damaged chunk their
        topic from ``metadata.yaml`` (module docstring)."""
        scan = mc.scan
        lost_schema = [ch for ch in scan.channels.values() if ch.schema_id and ch.schema_id not in scan.schemas]
        if not (lost_schema or scan.orphan_counts):
            return
        listed = self._metadata_topics()
        by_name = {name: (name, msgtype, qos, hash_) for name, msgtype, qos, hash_ in listed}
        for ch in lost_schema:
            if ch.topic in by_name:
                self._rebuilt_schema(scan, ch.schema_id, by_name[ch.topic][1])
                self.warnings.append(f'{mc.path}: the schema of {ch.topic} was in a damaged chunk; '
                                     f'its type {by_name[ch.topic][1]} is taken from {METADATA_FILENAME}')
        if not scan.orphan_counts:
            return
        consistent = scan.library == OUR_LIBRARY and listed and all(
            cid <= len(listed) and listed[cid - 1][0] == ch.topic for cid, ch in scan.channels.items())
        rebuilt = []
        for cid in sorted(scan.orphan_counts):
            if not consistent or not 1 <= cid <= len(listed):
                continue
            name, msgtype, qos, hash_ = listed[cid - 1]
            try:
                qos_text = qos_profiles_to_yaml(parse_qos_profiles(qos))
            except (ValueError, TypeError, KeyError, AttributeError):
                qos_text = ''
            sid = next((s.id for s in scan.schemas.values() if s.name == msgtype), None)
            if sid is None:
                sid = 0x10000 + cid  # beyond MCAP's u16 schema ids: cannot clash
                self._rebuilt_schema(scan, sid, msgtype)
            scan.channels[cid] = ChannelInfo(cid, sid, name, 'cdr',
                                             {'offered_qos_profiles': qos_text, 'topic_type_hash': hash_})
            rebuilt.append(name)
            del scan.orphan_counts[cid]
        if rebuilt:
            self.warnings.append(f'{mc.path}: the Channel records of {", ".join(rebuilt)} were in a damaged '
                                 f'chunk; rebuilt from {METADATA_FILENAME}')
        if scan.orphan_counts:
            n = sum(scan.orphan_counts.values())
            first = min((d.offset for d in scan.damage), default=0)  # the chunk that held the records
            scan.damage.append(Damage(
                first, f'channel(s) {", ".join(map(str, sorted(scan.orphan_counts)))} are defined only in a damaged '
                   'chunk', lost_messages=n, lost_per_channel=dict(scan.orphan_counts)))

    # -- what the bag holds ---------------------------------------------------------------
    def _collect_topics(self) -> None:
        for fi, mc in enumerate(self._mcaps):
            scan = mc.scan
            counts = scan.statistics.channel_message_counts if scan.statistics else {}
            for cid, ch in scan.channels.items():
                info = self.topics.get(ch.topic)
                if info is None:
                    info = self._topic_info(mc, ch)
                    self.topics[ch.topic] = info
                info.message_count += counts.get(cid, 0)
                self._channels[(fi, cid)] = info

    @staticmethod
    def _topic_info(mc: McapFile, ch: ChannelInfo) -> TopicInfo:
        schema = mc.scan.schemas.get(ch.schema_id)
        try:
            qos = parse_qos_profiles(ch.metadata.get('offered_qos_profiles'))
        except (ValueError, TypeError, KeyError):
            qos = []
        return TopicInfo(
            name=ch.topic,
            msgtype=schema.name if schema else '',
            serialization_format=ch.message_encoding,
            offered_qos_profiles=qos,
            type_description_hash=ch.metadata.get('topic_type_hash', ''),
            schema_encoding=schema.encoding if schema else '',
            schema_text=schema.data.decode('utf-8', 'replace') if schema else '',
        )

    @property
    def complete(self) -> bool:
        """True if the writer finished every file (its DataEnd record or footer is there)
        and was not stopped opening another.

        A finished file may still be damaged: see :attr:`damage`."""
        return not self._opening and all(mc.scan.complete for mc in self._mcaps)

    @property
    def problems(self) -> list[str]:
        """Why files end early (empty for a finished bag)."""
        return [f'{mc.path.name}: {mc.scan.problem}' for mc in self._mcaps if mc.scan.problem]

    @property
    def damage(self) -> list[tuple[Path, Damage]]:
        """Damaged parts of the files found so far, as (file, damage), in file order.

        Chunks are checked when read; after :meth:`verify` (or reading every message) the
        list is complete.
        """
        return [(mc.path, d) for mc in self._mcaps for d in mc.scan.damage]

    @property
    def lost_message_count(self) -> int | None:
        """Messages lost with the damage found so far (None if some loss is of unknown size)."""
        counts = [d.lost_messages for _, d in self.damage]
        return None if None in counts else sum(counts)

    def damage_lines(self) -> list[str]:
        """One line per damaged part: file, byte offset, what is wrong, what was skipped."""
        for mc in self._mcaps:
            mc.check_data_crc()
            mc.fill_spans()
        self._discount_lost()
        starts = [self.start_ns] + [d.start_ns for _, d in self.damage]
        origin = min((t for t in starts if t is not None), default=None)
        lines = []
        for fi, mc in enumerate(self._mcaps):
            for d in mc.scan.damage:
                text = f'{mc.path}: byte {d.offset}: {d.what.replace(f" at offset {d.offset}", "")}; ' \
                       f'{d.skipped_text(origin)}'
                per_topic: dict[str, int] = {}
                for cid, n in sorted(d.lost_per_channel.items()):
                    info = self._channels.get((fi, cid))
                    name = info.name if info is not None else f'channel {cid}'
                    per_topic[name] = per_topic.get(name, 0) + n
                if per_topic and d.lost_messages:
                    text += ' (' + ', '.join(f'{name} {n}' for name, n in per_topic.items() if n) + ')'
                lines.append(text)
        return lines

    def verify(self) -> list[str]:
        """Read every chunk once (decompress, CRC check) and return :meth:`damage_lines`."""
        for mc in self._mcaps:
            mc.verify()
        return self.damage_lines()

    def _discount_lost(self) -> None:
        """Take the messages of skipped chunks off the per-topic counts of a summary."""
        for fi, mc in enumerate(self._mcaps):
            if self._indexed[fi]:
                continue  # counted from what was read
            for d in mc.scan.damage:
                if id(d) in self._counted:
                    continue
                self._counted.add(id(d))
                for cid, n in d.lost_per_channel.items():
                    info = self._channels.get((fi, cid))
                    if info is not None:
                        info.message_count = max(0, info.message_count - n)

    @property
    def scans(self) -> list[McapScan]:
        """What scanning each file found (segments, where the data ends, problems)."""
        return [mc.scan for mc in self._mcaps]

    def salvaged_message_count(self) -> int:
        """Messages read from chunks cut short by the end of a file (CRC not checkable)."""
        return sum(len(mc.segment_messages(seg, learn=False))
                   for mc in self._mcaps for seg in mc.scan.segments if seg.truncated)

    @property
    def message_count(self) -> int:
        return sum(t.message_count for t in self.topics.values())

    @property
    def start_ns(self) -> int | None:
        """Receive time of the first message, None for an empty bag."""
        starts = [mc.scan.statistics.start_ns for mc in self._mcaps
                  if mc.scan.statistics and mc.scan.statistics.message_count]
        return min(starts) if starts else None

    @property
    def end_ns(self) -> int | None:
        """Receive time of the last message, None for an empty bag."""
        ends = [mc.scan.statistics.end_ns for mc in self._mcaps
                if mc.scan.statistics and mc.scan.statistics.message_count]
        return max(ends) if ends else None

    @property
    def duration_ns(self) -> int:
        start, end = self.start_ns, self.end_ns
        return 0 if start is None or end is None else end - start

    @property
    def metadata_records(self) -> list[tuple[str, dict[str, str]]]:
        """Every MCAP Metadata record, in file order, as (name, string map)."""
        return [rec for mc in self._mcaps for rec in mc.scan.metadata]

    @property
    def config(self) -> dict[str, Any] | None:
        """The run's configuration (the first ``deap_bench.config`` record), or None."""
        for name, data in self.metadata_records:
            if name == CONFIG_RECORD:
                return config_from_record(data)
        return None

    @property
    def config_updates(self) -> list[tuple[int, dict[str, Any]]]:
        """Later changes of the configuration as (bench time in ns, changes), in order."""
        out = []
        for name, data in self.metadata_records:
            if name == CONFIG_UPDATE_RECORD:
                out.append((int(data.get(LOG_TIME_KEY, 0)), config_from_record(data)))
        return out

    @property
    def typestore(self) -> Typestore:
        """Typestore that knows every type in the bag it could parse a schema of."""
        if self._typestore is None:
            self._typestore = bench_typestore()
        missing = [t for t in self.topics.values()
                   if t.msgtype and t.msgtype not in self._typestore.fielddefs]
        if missing:
            if not self._own_typestore:
                self._typestore = new_bench_typestore()
                self._own_typestore = True
            for info in missing:
                register_schema(self._typestore, info.msgtype, info.schema_encoding, info.schema_text)
        return self._typestore

    # -- messages ---------------------------------------------------------------------------
    def _selected(self, topics: Collection[str] | None) -> set[tuple[int, int]]:
        if topics is None:
            return set(self._channels)
        if isinstance(topics, str):
            topics = [topics]
        unknown = set(topics) - set(self.topics)
        if unknown:
            raise ValueError(f'topics {sorted(unknown)} are not in bag {self.path}')
        return {key for key, info in self._channels.items() if info.name in topics}

    def _segments(self, keys: set[tuple[int, int]]) -> list[tuple[int, int, Segment]]:
        files = {fi for fi, _ in keys}
        segs = [(fi, k, seg) for fi, mc in enumerate(self._mcaps) if fi in files
                for k, seg in enumerate(mc.scan.segments)]
        segs.sort(key=lambda s: (s[2].start_ns, s[0], s[1]))
        return segs

    def _raw_tuples(
        self, keys: set[tuple[int, int]], start_ns: int | None, stop_ns: int | None, ordered: bool
    ) -> Iterator[tuple[int, int, int, int, bytes]]:
        """Yield (file index, channel id, log time, publish time, data), by log time if ``ordered``.

        Segments are read one at a time; segments whose time ranges overlap are merged.
        """
        lo = -1 if start_ns is None else start_ns
        hi = 1 << 64 if stop_ns is None else stop_ns

        def parse(fi: int, seg: Segment) -> list[tuple[int, int, int, int, bytes]]:
            msgs = [(fi, cid, t, pub, data)
                    for cid, _, t, pub, data in self._mcaps[fi].segment_messages(seg, learn=False)
                    if (fi, cid) in keys and lo <= t < hi]
            if ordered and any(msgs[i][2] > msgs[i + 1][2] for i in range(len(msgs) - 1)):
                msgs.sort(key=itemgetter(2))
            return msgs

        segs = [s for s in self._segments(keys) if s[2].end_ns >= lo and s[2].start_ns < hi]
        if not ordered:
            segs.sort(key=lambda s: (s[0], s[1]))
            for fi, _, seg in segs:
                yield from parse(fi, seg)
            return
        cluster: list[tuple[int, Segment]] = []
        cluster_end = -1
        for fi, _, seg in [*segs, (-1, -1, None)]:
            if cluster and (seg is None or seg.start_ns >= cluster_end):
                if len(cluster) == 1:
                    yield from parse(*cluster[0])
                else:
                    yield from heapq.merge(*(parse(f, s) for f, s in cluster), key=itemgetter(2))
                cluster = []
            if seg is not None:
                cluster_end = seg.end_ns if not cluster else max(cluster_end, seg.end_ns)
                cluster.append((fi, seg))

    def iter_records(
        self, topics: Collection[str] | None = None, *, ordered: bool = True
    ) -> Iterator[tuple[TopicInfo, int, int, bytes]]:
        """Yield ``(topic info, log_time_ns, publish_time_ns, data)``; used to copy bags."""
        channels = self._channels
        for fi, cid, t, pub, data in self._raw_tuples(self._selected(topics), None, None, ordered):
            yield channels[(fi, cid)], t, pub, data

    def iter_raw(
        self,
        topics: Collection[str] | None = None,
        *,
        start_ns: int | None = None,
        stop_ns: int | None = None,
        ordered: bool = True,
    ) -> Iterator[RawMessage]:
        """Yield ``(topic, msgtype, log_time_ns, cdr_bytes)``.

        Args:
            topics: Only these topics (default all).
            start_ns: Only messages received at or after this time.
            stop_ns: Only messages received before this time.
            ordered: Sort by receive time (default); False yields in file order.
        """
        keys = self._selected(topics)
        channels = self._channels
        for fi, cid, t, _, data in self._raw_tuples(keys, start_ns, stop_ns, ordered):
            info = channels[(fi, cid)]
            yield RawMessage(info.name, info.msgtype, t, data)

    def iter_messages(
        self,
        topics: Collection[str] | None = None,
        *,
        start_ns: int | None = None,
        stop_ns: int | None = None,
    ) -> Iterator[DecodedMessage]:
        """Yield ``(topic, msgtype, log_time_ns, message)`` deserialised with :attr:`typestore`."""
        store = self.typestore
        keys = self._selected(topics)
        unknown = sorted({self._channels[k].msgtype for k in keys} - set(store.fielddefs))
        if unknown:
            raise BagError(
                f'cannot deserialize {", ".join(unknown)}: no usable definition in the bag or '
                'the typestore (select other topics, or use iter_raw)'
            )
        for topic, msgtype, t, data in self.iter_raw(topics, start_ns=start_ns, stop_ns=stop_ns):
            yield DecodedMessage(topic, msgtype, t, store.deserialize_cdr(data, msgtype))

    def read_columns(self, topics: Iterable[str],
                     fields: Mapping[str, Collection[str]] | None = None) -> dict[str, TopicColumns]:
        """Read whole topics into numpy columns (one pass over the bag for all of them).

        Topics absent from the bag are left out of the result; ``fields`` keeps only the
        named columns of a topic (:meth:`column_batches`). Types with sequences raise
        :class:`~.columnar.UnsupportedLayout`.
        """
        pieces: dict[str, list[TopicColumns]] = {}
        for batch in self.column_batches(topics, fields):
            for name, cols in batch.items():
                pieces.setdefault(name, []).append(cols)
        out: dict[str, TopicColumns] = {}
        for name, parts in pieces.items():
            times = np.concatenate([b.log_time_ns for b in parts])
            order = np.argsort(times, kind='stable')
            cols = {k: np.concatenate([b.fields[k] for b in parts])[order] for k in parts[0].fields}
            out[name] = TopicColumns(times[order], cols)
        for name in dict.fromkeys(topics):   # in the bag, but no message could be read
            if name in self.topics and name not in out:
                keep = None if fields is None or name not in fields else set(fields[name])
                cols = decode_columns(self.typestore, self.topics[name].msgtype, [])
                out[name] = TopicColumns(np.empty(0, dtype=np.int64),
                                         {k: v for k, v in cols.items() if keep is None or k in keep})
        return out

    def column_batches(self, topics: Iterable[str], fields: Mapping[str, Collection[str]] | None = None,
                       batch_messages: int | None = None) -> Iterator[dict[str, TopicColumns]]:
        """Yield {topic: its messages of a run of chunks as columns sorted by receive time},
        the chunks in order of their first receive time, about ``batch_messages`` (default
        :data:`BATCH_MESSAGES`) messages at a time: memory for one batch, whatever the
        length of the bag.

        ``fields`` maps a topic to the flattened fields to keep (an empty list keeps the
        receive times alone and decodes nothing); topics it does not name keep every field.
        Topics absent from the bag are skipped.
        """
        wanted = [t for t in dict.fromkeys(topics) if t in self.topics]
        if not wanted:
            return
        keys = self._selected(wanted)
        ids = {name: [fi << 16 | cid for fi, cid in keys if self._channels[(fi, cid)].name == name]
               for name in wanted}
        cids: list[int] = []
        times: list[int] = []
        datas: list[bytes] = []
        segments = self._segments(keys)
        batch_messages = BATCH_MESSAGES if batch_messages is None else batch_messages
        for n, (fi, _k, seg) in enumerate(segments):
            msgs = self._mcaps[fi].segment_messages(seg, learn=False)
            if msgs:
                c, _, t, _, d = zip(*msgs)
                cids.extend((fi << 16 | x for x in c) if fi else c)
                times.extend(t)
                datas.extend(d)
            if len(cids) >= batch_messages or (n == len(segments) - 1 and cids):
                for mc in self._mcaps:   # a batch may span the files of a split bag
                    mc.release_pages()
                yield dict(self._decoded(wanted, ids, fields, np.asarray(cids, dtype=np.int64),
                                         np.asarray(times, dtype=np.int64), datas))
                cids, times, datas = [], [], []

    def _decoded(self, wanted: list[str], ids: Mapping[str, list[int]],
                 fields: Mapping[str, Collection[str]] | None, cid_arr: np.ndarray,
                 time_arr: np.ndarray, datas: list[bytes]) -> Iterator[tuple[str, TopicColumns]]:
        """One batch of :meth:`column_batches`: each topic's messages, sorted and decoded."""
        for name in wanted:
            idx = np.flatnonzero(np.isin(cid_arr, ids[name]))
            if not len(idx):
                continue
            idx = idx[np.argsort(time_arr[idx], kind='stable')]
            keep = None if fields is None or name not in fields else set(fields[name])
            cols = {} if keep is not None and not keep else decode_columns(
                self.typestore, self.topics[name].msgtype, [datas[i] for i in idx.tolist()])
            if keep:
                cols = {k: v for k, v in cols.items() if k in keep}
            yield name, TopicColumns(time_arr[idx], cols)

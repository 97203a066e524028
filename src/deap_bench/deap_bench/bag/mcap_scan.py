"""A lean, fault-tolerant scanner of MCAP files (finished or not).

Why not ``mcap.reader`` (mcap 1.6.0; checked by cutting bags, uncompressed, zstd, lz4 and
unchunked, at ~3,900 offsets and at every byte of one chunk): ``make_reader`` picks the
seeking reader, which needs the footer and summary a killed writer never wrote (0 messages
from every truncated file), and ``NonSeekingReader.iter_messages()`` sorts by log time by
default, so the exception at the cut tail loses every message. ``StreamReader`` does yield
every record before the cut (if one catches ``McapError`` *and* ``struct.error``, both
raised there), but it reads a chunk whole before yielding it: a chunk cut short is lost
entirely, and ``breakup_chunk`` on the partial chunk raises, or returns its last message
with a truncated payload. An uncompressed chunk cut short is what SIGKILL leaves with the
default ``compression='none'``; this scanner keeps its complete messages
(``Segment.truncated``). It also stops at opcode 0x00 (a zero-filled tail after a power
cut), which the library skips as an unknown record, and it builds no dataclass per record
(``StreamReader`` takes about 5 µs per message here). This scanner walks the top-level
records of the file once, memory-mapped, keeping only where each chunk is; messages are
parsed with ``struct.unpack_from`` when a chunk is read (about 1 µs per message). It stops
at the first record that does not fit in the file or is malformed and reports where and
why, so everything before a crash is readable.

Layout handled (MCAP spec, https://mcap.dev/spec): magic, Header, then any of Schema,
Channel, Message, Chunk (+ MessageIndex), Metadata, Attachment records, then DataEnd,
the summary section (Schema, Channel, Statistics, indexes, SummaryOffset), Footer, magic.
Messages outside chunks (rosbag2's ``fastwrite`` preset) are grouped into segments that are
read like uncompressed chunks.
"""

from __future__ import annotations

import mmap
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

MCAP_MAGIC = b'\x89MCAP0\r\n'

OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_CHUNK_INDEX = 0x08
OP_ATTACHMENT = 0x09
OP_ATTACHMENT_INDEX = 0x0A
OP_STATISTICS = 0x0B
OP_METADATA = 0x0C
OP_METADATA_INDEX = 0x0D
OP_SUMMARY_OFFSET = 0x0E
OP_DATA_END = 0x0F
_KNOWN_OPS = frozenset(range(0x01, 0x10))

_REC = struct.Struct('<BQ')
_U16 = struct.Struct('<H')
_U32 = struct.Struct('<I')
_U64 = struct.Struct('<Q')
_MSG = struct.Struct('<HIQQ')  # channel_id, sequence, log_time, publish_time
_REC_MSG = struct.Struct('<BQHIQQ')  # a message record's opcode, length and header
_CHUNK = struct.Struct('<QQQI')  # start, end, uncompressed_size, uncompressed_crc
_STATS = struct.Struct('<QHIIIIQQ')


@dataclass
class SchemaInfo:
    """An MCAP Schema record."""

    id: int
    name: str
    encoding: str
    data: bytes


@dataclass
class ChannelInfo:
    """An MCAP Channel record."""

    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclass
class Segment:
    """A run of records to parse: a Chunk, or messages written outside chunks."""

    offset: int  #: file offset of the (first) record
    data_start: int  #: file offset of the (compressed) records
    data_size: int  #: bytes available at ``data_start``
    uncompressed_size: int
    crc: int
    compression: str
    start_ns: int
    end_ns: int
    chunked: bool = True
    truncated: bool = False  #: a chunk cut short by the end of the file


@dataclass
class Statistics:
    """The Statistics record of a finished file."""

    message_count: int
    schema_count: int
    channel_count: int
    chunk_count: int
    start_ns: int
    end_ns: int
    channel_message_counts: dict[int, int]


@dataclass
class Message:
    """One message as stored (not deserialised)."""

    channel_id: int
    sequence: int
    log_time_ns: int
    publish_time_ns: int
    data: bytes


@dataclass
class McapScan:
    """What one pass over the top-level records of a file found."""

    path: Path
    size: int
    profile: str = ''
    library: str = ''
    schemas: dict[int, SchemaInfo] = field(default_factory=dict)
    channels: dict[int, ChannelInfo] = field(default_factory=dict)
    metadata: list[tuple[str, dict[str, str]]] = field(default_factory=list)
    segments: list[Segment] = field(default_factory=list)
    statistics: Statistics | None = None
    complete: bool = False  #: footer and closing magic present
    data_end: int = 0  #: offset up to which the data section is intact
    problem: str | None = None  #: why the scan stopped early, None if it did not


class McapFormatError(ValueError):
    """The file is not an MCAP file (bad magic, empty) or not readable at all."""


def _string(buf: bytes, pos: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, pos)
    end = pos + 4 + n
    if end > len(buf):
        raise struct.error('string runs past its record')
    return bytes(buf[pos + 4:end]).decode('utf-8'), end


def _string_map(buf: bytes, pos: int) -> tuple[dict[str, str], int]:
    (n,) = _U32.unpack_from(buf, pos)
    pos += 4
    end = pos + n
    out: dict[str, str] = {}
    while pos < end:
        key, pos = _string(buf, pos)
        value, pos = _string(buf, pos)
        out[key] = value
    return out, end


def parse_schema(buf: bytes, pos: int) -> SchemaInfo:
    (sid,) = _U16.unpack_from(buf, pos)
    name, pos = _string(buf, pos + 2)
    encoding, pos = _string(buf, pos)
    (n,) = _U32.unpack_from(buf, pos)
    return SchemaInfo(sid, name, encoding, bytes(buf[pos + 4:pos + 4 + n]))


def parse_channel(buf: bytes, pos: int) -> ChannelInfo:
    cid, sid = struct.unpack_from('<HH', buf, pos)
    topic, pos = _string(buf, pos + 4)
    encoding, pos = _string(buf, pos)
    meta, _ = _string_map(buf, pos)
    return ChannelInfo(cid, sid, topic, encoding, meta)


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == '':
        return data
    if compression == 'zstd':
        import zstandard

        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == 'lz4':
        import lz4.frame

        return lz4.frame.decompress(data)
    raise McapFormatError(f'unsupported chunk compression {compression!r}')


class McapFile:
    """A memory-mapped MCAP file and the result of scanning it.

    Use as a context manager or call :meth:`close`. ``scan`` holds schemas, channels,
    metadata records and segments; :meth:`messages` parses the segments.
    """

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        size = self.path.stat().st_size
        if size < len(MCAP_MAGIC):
            raise McapFormatError(f'{self.path} is not an MCAP file ({size} bytes)')
        self._fh = open(self.path, 'rb')  # noqa: SIM115 - closed in close()
        try:
            self._buf = mmap.mmap(self._fh.fileno(), 0, access=mmap.ACCESS_READ)
        except (OSError, ValueError) as exc:
            self._fh.close()
            raise McapFormatError(f'{self.path} cannot be mapped: {exc}') from None
        if self._buf[:8] != MCAP_MAGIC:
            self.close()
            raise McapFormatError(f'{self.path} is not an MCAP file (bad magic)')
        self.scan = self._scan()
        self._indexed = False

    # -- lifecycle ---------------------------------------------------------------------
    def close(self) -> None:
        buf, self._buf = getattr(self, '_buf', None), None
        if buf is not None:
            buf.close()
        fh = getattr(self, '_fh', None)
        if fh is not None:
            fh.close()

    def __enter__(self) -> McapFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- top-level scan ----------------------------------------------------------------
    def _scan(self) -> McapScan:  # noqa: C901 - one dispatch over record types
        buf = self._buf
        size = len(buf)
        scan = McapScan(self.path, size)
        pos = 8
        in_summary = False
        loose: Segment | None = None

        def stop(problem: str | None) -> None:
            """End the scan at ``pos``: close a loose run and note where the data ends."""
            nonlocal loose
            if loose is not None:
                loose.data_size = loose.uncompressed_size = pos - loose.data_start
                scan.segments.append(loose)
                loose = None
            if not in_summary:
                scan.data_end = pos
            if problem is not None:
                scan.problem = problem

        while True:
            if pos + 9 > size:
                if pos == size:
                    stop(f'file ends after {size} bytes without summary or footer '
                         '(the writer did not close it)')
                else:
                    stop(f'file ends at byte {size} inside a record header (offset {pos})')
                break
            op, length = _REC.unpack_from(buf, pos)
            body = pos + 9
            end = body + length
            if op not in _KNOWN_OPS and op < 0x80:  # 0x80-0xff: user records, skipped
                stop(f'invalid opcode 0x{op:02x} at offset {pos}')
                break
            if end > size:
                stop(f'record 0x{op:02x} at offset {pos} needs {length} bytes, file has {size - body}')
                if op == OP_CHUNK and not in_summary:
                    part = self._partial_chunk(pos, body, size)
                    if part is not None:
                        scan.segments.append(part)
                break
            if loose is not None and op not in (OP_MESSAGE, OP_SCHEMA, OP_CHANNEL):
                loose.data_size = loose.uncompressed_size = pos - loose.data_start
                scan.segments.append(loose)
                loose = None
            try:
                if op == OP_MESSAGE:
                    if not in_summary:
                        _, _, log_time, _ = _MSG.unpack_from(buf, body)
                        if loose is None:
                            loose = Segment(pos, pos, 0, 0, 0, '', log_time, log_time, chunked=False)
                        elif log_time < loose.start_ns:
                            loose.start_ns = log_time
                        elif log_time > loose.end_ns:
                            loose.end_ns = log_time
                elif op == OP_SCHEMA:
                    rec = parse_schema(buf, body)
                    scan.schemas[rec.id] = rec
                elif op == OP_CHANNEL:
                    ch = parse_channel(buf, body)
                    scan.channels[ch.id] = ch
                elif op == OP_CHUNK:
                    start, stop_ns, usize, crc = _CHUNK.unpack_from(buf, body)
                    compression, p = _string(buf, body + 28)
                    (csize,) = _U64.unpack_from(buf, p)
                    if p + 8 + csize > end:
                        raise struct.error('chunk records run past the chunk record')
                    scan.segments.append(
                        Segment(pos, p + 8, csize, usize, crc, compression, start, stop_ns)
                    )
                elif op == OP_HEADER:
                    scan.profile, p = _string(buf, body)
                    scan.library, _ = _string(buf, p)
                elif op == OP_METADATA:
                    name, p = _string(buf, body)
                    meta, _ = _string_map(buf, p)
                    scan.metadata.append((name, meta))
                elif op == OP_DATA_END:
                    stop(None)
                    in_summary = True
                elif op == OP_STATISTICS:
                    vals = _STATS.unpack_from(buf, body)
                    p = body + _STATS.size
                    (n,) = _U32.unpack_from(buf, p)
                    counts = dict(struct.iter_unpack('<HQ', buf[p + 4:p + 4 + n]))
                    scan.statistics = Statistics(
                        vals[0], vals[1], vals[2], vals[5], vals[6], vals[7], counts
                    )
                elif op == OP_FOOTER:
                    stop(None)
                    scan.complete = bytes(buf[end:end + 8]) == MCAP_MAGIC
                    if not scan.complete:
                        scan.problem = f'footer at offset {pos} is not followed by the MCAP magic'
                    break
            except (struct.error, UnicodeDecodeError) as exc:
                stop(f'malformed record 0x{op:02x} at offset {pos}: {exc}')
                break
            pos = end
        return scan

    def _partial_chunk(self, pos: int, body: int, size: int) -> Segment | None:
        """Describe a chunk cut short by the end of the file, if its header survived."""
        try:
            start, stop, usize, crc = _CHUNK.unpack_from(self._buf, body)
            compression, p = _string(self._buf, body + 28)
            if p + 8 > size:
                return None
        except struct.error:
            return None
        return Segment(pos, p + 8, size - (p + 8), usize, crc, compression, start, stop, True, True)

    # -- reading segments ------------------------------------------------------------------
    def segment_records(self, seg: Segment) -> bytes:
        """Return the uncompressed records of a segment (verifying the chunk CRC).

        A truncated uncompressed chunk returns the bytes that are there; a truncated
        compressed chunk returns nothing (b''). Raises McapFormatError on a CRC mismatch.
        """
        raw = self._buf[seg.data_start:seg.data_start + seg.data_size]
        if seg.truncated:
            return raw if seg.compression == '' else b''
        data = _decompress(seg.compression, raw, seg.uncompressed_size)
        if seg.chunked and seg.crc and zlib.crc32(data) != seg.crc:
            raise McapFormatError(f'chunk at offset {seg.offset} fails its CRC check')
        return data

    def segment_messages(self, seg: Segment, learn: bool = True) -> list[tuple]:
        """Parse one segment into ``(channel_id, sequence, log_time, publish_time, data)``.

        Schemas and channels met on the way are added to ``scan`` when ``learn``. Parsing a
        truncated segment stops at the first incomplete record.
        """
        data = self.segment_records(seg)
        out: list[tuple] = []
        append = out.append
        unpack_rec = _REC.unpack_from
        unpack_msg = _REC_MSG.unpack_from
        pos, end = 0, len(data)
        scan = self.scan
        while pos + 9 <= end:
            if pos + 31 <= end:  # room for a message header: read opcode, length and header at once
                op, length, cid, seq, log_time, pub_time = unpack_msg(data, pos)
            else:
                op, length = unpack_rec(data, pos)
            body = pos + 9
            nxt = body + length
            if nxt > end:
                break
            if op == OP_MESSAGE:
                if length < 22:
                    break  # malformed: a message record holds at least its 22-byte header
                append((cid, seq, log_time, pub_time, data[body + 22:nxt]))
            elif learn and op == OP_SCHEMA:
                rec = parse_schema(data, body)
                scan.schemas.setdefault(rec.id, rec)
            elif learn and op == OP_CHANNEL:
                ch = parse_channel(data, body)
                scan.channels.setdefault(ch.id, ch)
            elif op not in (OP_SCHEMA, OP_CHANNEL) and (seg.truncated or not seg.chunked):
                break  # a cut chunk or a loose run holds nothing else; stop at garbage
            pos = nxt
        return out

    def build_index(self) -> None:
        """Read every segment once to learn schemas, channels and message counts.

        Needed for files without a summary (a killed writer) or whose summary does not
        repeat schemas and channels. Fills ``scan.statistics`` if it was missing.
        """
        if self._indexed:
            return
        counts: dict[int, int] = {}
        start, stop, total = None, None, 0
        good: list[Segment] = []
        for seg in self.scan.segments:
            try:
                msgs = self.segment_messages(seg)
            except McapFormatError as exc:
                self.scan.problem = self.scan.problem or str(exc)
                break
            good.append(seg)
            for cid, _, log_time, _, _ in msgs:
                counts[cid] = counts.get(cid, 0) + 1
                start = log_time if start is None or log_time < start else start
                stop = log_time if stop is None or log_time > stop else stop
            total += len(msgs)
        self.scan.segments = good
        if self.scan.statistics is None:
            self.scan.statistics = Statistics(
                total, len(self.scan.schemas), len(self.scan.channels),
                sum(1 for s in good if s.chunked), start or 0, stop or 0, counts,
            )
        self._indexed = True

    def needs_index(self) -> bool:
        """True if schemas, channels or counts are not all known without reading chunks."""
        stats = self.scan.statistics
        return (
            stats is None
            or not self.scan.complete
            or len(self.scan.channels) < stats.channel_count
            or len(self.scan.schemas) < stats.schema_count
        )

    def iter_messages(self) -> Iterator[Message]:
        """Yield every message in file order (not sorted by time)."""
        for seg in self.scan.segments:
            for cid, seq, log_time, pub_time, data in self.segment_messages(seg):
                yield Message(cid, seq, log_time, pub_time, data)

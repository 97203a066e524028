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
parsed with ``struct.unpack_from`` when a chunk is read (about 1 µs per message).

Damage costs the damaged part only. A record that is malformed (a length that disagrees
with its contents, an invalid opcode, bad UTF-8) is skipped by resynchronising on the next
record that validates completely (a Chunk whose lengths agree with each other, a
MessageIndex, Metadata or DataEnd record; never a record that could lie inside a chunk's
data); a Chunk whose record length and inner length disagree is read by whichever of the
two ends at a valid record. A chunk whose data fails to decompress or fails its CRC is
skipped when it is read. Each is a :class:`Damage`: the offset, what is wrong, and the
messages lost with their time span, counted from the MessageIndex records the writer put
after the chunk. A summary that fails the footer's CRC is ignored (schemas, channels and
counts then come from the data section). Only what cannot be followed by any valid record
ends the scan (a file cut short by a killed writer, a zero-filled tail), reported in
``McapScan.problem``.

Layout handled (MCAP spec, https://mcap.dev/spec): magic, Header, then any of Schema,
Channel, Message, Chunk (+ MessageIndex), Metadata, Attachment records, then DataEnd,
the summary section (Schema, Channel, Statistics, indexes, SummaryOffset), Footer, magic.
Messages outside chunks (rosbag2's ``fastwrite`` preset) are grouped into segments that are
read like uncompressed chunks.
"""

from __future__ import annotations

import mmap
import re
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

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
_OP_NAMES = {
    OP_HEADER: 'header', OP_FOOTER: 'footer', OP_SCHEMA: 'schema', OP_CHANNEL: 'channel',
    OP_MESSAGE: 'message', OP_CHUNK: 'chunk', OP_MESSAGE_INDEX: 'message index',
    OP_CHUNK_INDEX: 'chunk index', OP_ATTACHMENT: 'attachment', OP_ATTACHMENT_INDEX: 'attachment index',
    OP_STATISTICS: 'statistics', OP_METADATA: 'metadata', OP_METADATA_INDEX: 'metadata index',
    OP_SUMMARY_OFFSET: 'summary offset', OP_DATA_END: 'data end',
}


def _op_name(op: int) -> str:
    return f'{_OP_NAMES.get(op, "user")} record (0x{op:02x})'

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
    #: Messages per channel the MessageIndex records after the chunk list (None: no index).
    index_counts: dict[int, int] | None = None
    index_start_ns: int | None = None
    index_end_ns: int | None = None
    bad: str | None = None  #: why the chunk cannot be read (set when it was read and failed)
    read: bool = False  #: the chunk has been read (and checked) once


@dataclass
class Damage:
    """A damaged part of a file: where, what is wrong, and what was lost with it."""

    offset: int  #: file offset where the damage starts
    what: str  #: what is wrong there
    end_offset: int | None = None  #: first byte read again after bytes skipped (None: none skipped)
    lost_messages: int | None = 0  #: messages lost with it (None: not known)
    lost_per_channel: dict[int, int] = field(default_factory=dict)
    start_ns: int | None = None  #: receive time of the first message lost (or a bound)
    end_ns: int | None = None  #: receive time of the last message lost (or a bound)
    span_is_bound: bool = False  #: the span is the gap between the readable neighbours

    def skipped_text(self, origin_ns: int | None = None) -> str:
        """What was skipped, e.g. ``skipped 100 messages received 0.050-0.099 s into the bag``."""
        skipped = f'skipped bytes {self.offset}-{self.end_offset - 1}, ' if self.end_offset else ''
        if self.lost_messages == 0:
            return f'{skipped}no message lost'
        n = 'an unknown number of' if self.lost_messages is None else str(self.lost_messages)
        text = f'{skipped}lost {n} message{"" if self.lost_messages == 1 else "s"}'
        if self.start_ns is not None and self.end_ns is not None:
            if origin_ns is None:
                span = f'{self.start_ns} to {self.end_ns} ns'
            else:
                span = f'{(self.start_ns - origin_ns) * 1e-9:.3f} to {(self.end_ns - origin_ns) * 1e-9:.3f} s'
            text += (' between ' if self.span_is_bound else ' received ') + span
            if origin_ns is not None:
                text += ' into the bag'
        return text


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
    complete: bool = False  #: the writer finished the file (DataEnd or footer and magic present)
    data_end: int = 0  #: offset up to which the data section was read
    problem: str | None = None  #: why the scan stopped early, None if it did not
    damage: list[Damage] = field(default_factory=list)  #: damaged parts, in file order
    #: Messages on channels no readable Channel record defines, per channel id.
    orphan_counts: dict[int, int] = field(default_factory=dict)
    data_crc: int = 0  #: the DataEnd record's CRC of the data section (0: none)
    data_end_record: int = 0  #: offset of the DataEnd record (the data section ends there)


class McapFormatError(ValueError):
    """The file is not an MCAP file (bad magic, empty) or not readable at all."""


class _Bad(Exception):
    """A record that does not validate (``truncated``: it runs past the end of the file)."""

    def __init__(self, reason: str, truncated: bool = False) -> None:
        super().__init__(reason)
        self.truncated = truncated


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
    if end > len(buf):
        raise struct.error('string map runs past its record')
    out: dict[str, str] = {}
    while pos < end:
        key, pos = _string(buf, pos)
        value, pos = _string(buf, pos)
        out[key] = value
    if pos != end:
        raise struct.error('string map overruns its length')
    return out, end


def parse_schema(buf: bytes, pos: int, end: int | None = None) -> SchemaInfo:
    (sid,) = _U16.unpack_from(buf, pos)
    name, pos = _string(buf, pos + 2)
    encoding, pos = _string(buf, pos)
    (n,) = _U32.unpack_from(buf, pos)
    if end is not None and pos + 4 + n != end:
        raise struct.error('schema fields disagree with the record length')
    return SchemaInfo(sid, name, encoding, bytes(buf[pos + 4:pos + 4 + n]))


def parse_channel(buf: bytes, pos: int, end: int | None = None) -> ChannelInfo:
    cid, sid = struct.unpack_from('<HH', buf, pos)
    topic, pos = _string(buf, pos + 4)
    encoding, pos = _string(buf, pos)
    meta, pos = _string_map(buf, pos)
    if end is not None and pos != end:
        raise struct.error('channel fields disagree with the record length')
    return ChannelInfo(cid, sid, topic, encoding, meta)


#: Largest output a chunk may decompress to when its header's size is not to be trusted.
_MAX_CHUNK_BYTES = 1 << 30


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    """Decompress a chunk's records; McapFormatError if they do not decompress.

    Streaming decompression: neither the chunk header's size nor the frame's content size
    (neither is covered by a CRC) decides how much is allocated.
    """
    if compression == '':
        return data
    try:
        if compression == 'zstd':
            import zstandard

            dobj = zstandard.ZstdDecompressor().decompressobj()
            out = dobj.decompress(data)
            if not dobj.eof:
                raise ValueError('the zstd frame is incomplete')
        elif compression == 'lz4':
            import lz4.frame

            dec = lz4.frame.LZ4FrameDecompressor()
            out = dec.decompress(data, max_length=max(size, _MAX_CHUNK_BYTES))
            if not dec.eof:
                raise ValueError('the lz4 frame is incomplete')
        else:
            raise McapFormatError(f'unknown chunk compression {compression!r}')
    except McapFormatError:
        raise
    except Exception as exc:  # noqa: BLE001 - zstandard.ZstdError, lz4's RuntimeError, MemoryError ...
        raise McapFormatError(f'chunk data does not decompress ({compression}: {exc})') from None
    return out


_CHUNK_HEADER = _CHUNK.size + 4  # start, end, uncompressed size and CRC, compression length
#: Records the scan may resynchronise on: they never occur inside a chunk's records, and each
#: is validated completely (lengths that agree with the contents).
_RESYNC_OPS = frozenset((OP_CHUNK, OP_MESSAGE_INDEX, OP_METADATA, OP_DATA_END, OP_STATISTICS))
_RESYNC_RE = re.compile(b'[' + b''.join(re.escape(bytes([op])) for op in sorted(_RESYNC_OPS)) + b']')


class McapFile:
    """A memory-mapped MCAP file and the result of scanning it.

    Use as a context manager or call :meth:`close`. ``scan`` holds schemas, channels,
    metadata records, segments and damage; :meth:`messages` parses the segments.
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
        self._top_channels: set[int] = set()  # channels defined by top-level records so far
        damaged_magic = None
        if self._buf[:8] != MCAP_MAGIC:
            # One damaged byte of the magic: accepted if a valid Header record follows it.
            try:
                op, _, _ = self._validate(8)
            except (_Bad, struct.error):
                op = None
            differ = sum(a != b for a, b in zip(self._buf[:8], MCAP_MAGIC))
            if op != OP_HEADER or differ > 1:
                self.close()
                raise McapFormatError(f'{self.path} is not an MCAP file (bad magic)')
            damaged_magic = Damage(0, f'the MCAP magic is damaged ({bytes(self._buf[:8])!r}); '
                                      'the Header record after it is valid')
        self.scan = self._scan()
        if damaged_magic is not None:
            self.scan.damage.insert(0, damaged_magic)
        self._check_index_times()
        self._indexed = False
        self._data_crc_checked = False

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

    # -- validating one record -----------------------------------------------------------
    def _validate(self, pos: int, *, fix_chunk_length: bool = True) -> tuple[int, int, object]:
        """Parse the record at ``pos`` completely: ``(opcode, end, parsed contents)``.

        Raises _Bad if it does not validate (``truncated`` if it runs past the file's end).
        """
        buf = self._buf
        size = len(buf)
        if pos + 9 > size:
            raise _Bad(f'file ends at byte {size} inside a record header (offset {pos})', truncated=True)
        op, length = _REC.unpack_from(buf, pos)
        body = pos + 9
        end = body + length
        if op not in _KNOWN_OPS and op < 0x80:  # 0x80-0xff: user records, skipped
            raise _Bad(f'invalid opcode 0x{op:02x} at offset {pos}')
        try:
            if op == OP_CHUNK:
                return op, *self._validate_chunk(pos, length, fix_chunk_length)
            if end > size:
                raise _Bad(f'{_op_name(op)} at offset {pos} needs {length} bytes, file has {size - body}',
                           truncated=True)
            if op == OP_MESSAGE:
                if length < 22:
                    raise _Bad(f'message record at offset {pos} is {length} bytes, shorter than its header')
                cid, _, log_time, _ = _MSG.unpack_from(buf, body)
                if cid not in self._top_channels:
                    # Messages outside chunks follow the Channel record of their channel at the
                    # top level (an unchunked file); anything else is another record damaged.
                    raise _Bad(f'message record at offset {pos} outside the chunks, on channel {cid} that '
                               'no channel record before it defines')
                return op, end, log_time
            if op == OP_MESSAGE_INDEX:
                cid, n = struct.unpack_from('<HI', buf, body)
                if n % 16 or 6 + n != length:
                    raise _Bad(f'message index at offset {pos}: its entries ({n} bytes) disagree with '
                               f'its length ({length})')
                if not n:
                    return op, end, (cid, 0, 0, 0, body + 6)
                # first and last entry's times: the range when the entries are in time order,
                # as writers add them (exact ranges, where needed, from _index_range)
                lo, hi = _U64.unpack_from(buf, body + 6)[0], _U64.unpack_from(buf, body + 6 + n - 16)[0]
                return op, end, (cid, n // 16, lo, hi, body + 6)
            if op == OP_SCHEMA:
                return op, end, parse_schema(buf, body, end)
            if op == OP_CHANNEL:
                return op, end, parse_channel(buf, body, end)
            if op == OP_METADATA:
                name, p = _string(buf, body)
                meta, p = _string_map(buf, p)
                if p != end:
                    raise _Bad(f'metadata record at offset {pos}: its fields disagree with its length')
                return op, end, (name, meta)
            if op == OP_HEADER:
                profile, p = _string(buf, body)
                library, p = _string(buf, p)
                if p != end:
                    raise _Bad(f'header record at offset {pos}: its fields disagree with its length')
                return op, end, (profile, library)
            if op == OP_DATA_END:
                if length != 4:
                    raise _Bad(f'data end record at offset {pos} is {length} bytes, not 4')
                return op, end, _U32.unpack_from(buf, body)[0]
            if op == OP_STATISTICS:
                vals = _STATS.unpack_from(buf, body)
                p = body + _STATS.size
                (n,) = _U32.unpack_from(buf, p)
                if n % 10 or _STATS.size + 4 + n != length or vals[6] > vals[7]:
                    raise _Bad(f'statistics record at offset {pos} is malformed')
                counts = dict(struct.iter_unpack('<HQ', buf[p + 4:p + 4 + n]))
                return op, end, Statistics(vals[0], vals[1], vals[2], vals[5], vals[6], vals[7], counts)
            if op == OP_FOOTER:
                if length != 20:
                    raise _Bad(f'footer record at offset {pos} is {length} bytes, not 20')
                return op, end, struct.unpack_from('<QQI', buf, body)
            if op == OP_SUMMARY_OFFSET and length != 17:
                raise _Bad(f'summary offset record at offset {pos} is {length} bytes, not 17')
            return op, end, None
        except (struct.error, UnicodeDecodeError) as exc:
            raise _Bad(f'malformed {_op_name(op)} at offset {pos}: {exc}') from None

    def _validate_chunk(self, pos: int, length: int, fix_length: bool) -> tuple[int, Segment]:
        """A chunk's end and segment; a damaged record or inner length is settled by which
        of the two ends where a valid record (or the file) begins."""
        buf = self._buf
        size = len(buf)
        body = pos + 9
        if body + _CHUNK_HEADER > size:
            raise _Bad(f'chunk at offset {pos} is cut short in its header (file ends at byte {size})',
                       truncated=True)
        start, stop, usize, crc = _CHUNK.unpack_from(buf, body)
        (clen,) = _U32.unpack_from(buf, body + _CHUNK.size)
        if clen > 4:
            raise _Bad(f'chunk at offset {pos}: compression name of {clen} bytes')
        compression, p = _string(buf, body + _CHUNK.size)
        if compression not in ('', 'zstd', 'lz4'):
            raise _Bad(f'chunk at offset {pos}: unknown compression {compression!r}')
        if p + 8 > size:
            raise _Bad(f'chunk at offset {pos} is cut short in its header (file ends at byte {size})',
                       truncated=True)
        (csize,) = _U64.unpack_from(buf, p)
        data = p + 8
        outer, inner = body + length, data + csize
        if outer == inner and outer <= size:
            return outer, Segment(pos, data, csize, usize, crc, compression, start, stop)
        if not fix_length:
            raise _Bad(f'chunk at offset {pos}: record length {length} disagrees with its data length {csize}')
        for end, which in ((inner, 'record'), (outer, 'data')):
            if data <= end <= size and self._starts_record(end):
                seg = Segment(pos, data, end - data, usize, crc, compression, start, stop)
                self._length_note = (f'chunk at offset {pos}: its {which} length field is damaged '
                                     f'(record {length}, data {csize}); read by the other one')
                return end, seg
        if outer > size and inner > size:
            raise _Bad(f'{_op_name(OP_CHUNK)} at offset {pos} needs {length} bytes, file has {size - body}',
                       truncated=True)
        raise _Bad(f'chunk at offset {pos}: record length {length} disagrees with its data length {csize}')

    def _starts_record(self, pos: int) -> bool:
        """True if ``pos`` is the end of the file or the start of a record that validates."""
        if pos == len(self._buf):
            return True
        try:
            self._validate(pos, fix_chunk_length=False)
        except (_Bad, struct.error):
            return False
        return True

    def _resync(self, pos: int) -> int | None:
        """Offset of the next record from ``pos`` on that validates (and whose successor
        validates too, or is the end of the file), None if there is none."""
        for m in _RESYNC_RE.finditer(self._buf, pos):
            q = m.start()
            try:
                _, end, _ = self._validate(q, fix_chunk_length=False)
            except (_Bad, struct.error):
                continue
            if self._starts_record(end):
                return q
        return None

    # -- top-level scan ----------------------------------------------------------------
    def _scan(self) -> McapScan:  # noqa: C901 - one dispatch over record types
        buf = self._buf
        size = len(buf)
        scan = McapScan(self.path, size)
        pos = 8
        in_summary = False
        summary_start = None
        loose: Segment | None = None
        owner: Segment | Damage | None = None  # what the MessageIndex records that follow describe
        before: Segment | None = None  # the chunk read before a damaged region
        prev: tuple[int, int] | None = None  # offset and opcode of the record before
        chain: Segment | None = None
        summary: dict[str, Any] = {'schemas': {}, 'channels': {}, 'statistics': None}
        self._length_note = None

        def close_loose() -> None:
            nonlocal loose
            if loose is not None:
                loose.data_size = loose.uncompressed_size = pos - loose.data_start
                scan.segments.append(loose)
                loose = None

        def stop(problem: str | None) -> None:
            """End the scan at ``pos``: close a loose run and note where the data ends."""
            close_loose()
            if not in_summary:
                scan.data_end = pos
            if problem is not None:
                scan.problem = problem

        while True:
            if pos == size:
                if not scan.complete:
                    stop(f'file ends after {size} bytes without summary or footer '
                         '(the writer did not close it)')
                break
            try:
                op, end, rec = self._validate(pos)
            except _Bad as bad:
                nxt = self._resync(pos + 1)
                if in_summary:
                    scan.damage.append(Damage(pos, f'the summary is damaged ({bad}); ignored, schemas, '
                                                   'channels and counts are taken from the data section'))
                    summary = None
                    break
                if nxt is None:
                    if bad.truncated or buf[pos] == 0:
                        op = buf[pos]
                        if op == OP_CHUNK:
                            part = self._partial_chunk(pos, pos + 9, size)
                            if part is not None:
                                scan.segments.append(part)
                        stop(str(bad))
                    else:
                        d = Damage(pos, f'{bad}; the rest of the file ({size - pos} bytes) holds no valid '
                                        'record', size, lost_messages=None)
                        scan.damage.append(d)
                        stop(str(d.what))
                    break
                close_loose()
                # A region that starts as a chunk (or with an unknown opcode) may have held
                # messages; the MessageIndex records after it say how many.
                maybe_chunk = buf[pos] == OP_CHUNK or buf[pos] not in _KNOWN_OPS
                before = owner if isinstance(owner, Segment) else None
                owner = Damage(pos, str(bad), nxt, lost_messages=None if maybe_chunk else 0)
                scan.damage.append(owner)
                prev = None
                pos = nxt
                continue
            if self._length_note is not None:
                scan.damage.append(Damage(pos, self._length_note))
                self._length_note = None
            if loose is not None and op not in (OP_MESSAGE, OP_SCHEMA, OP_CHANNEL):
                close_loose()
            if op != OP_MESSAGE_INDEX:
                chain = owner if isinstance(owner, Segment) else None  # a chunk whose indexes this interrupts
                owner = before = None
            elif owner is None and not in_summary and prev is not None:
                # Message indexes after a record that is no chunk: that record was a damaged
                # opcode (read as a user or attachment record, say): one more index of the
                # chunk before it, or else a chunk.
                cid, _, lo, hi, _ = rec
                if chain is not None and cid not in (chain.index_counts or {}) \
                        and chain.start_ns <= lo and hi <= chain.end_ns:
                    owner = chain
                    scan.damage.append(Damage(prev[0], f'the {_op_name(prev[1])} at offset {prev[0]} lies between '
                                                       'message indexes: a message index with a damaged opcode',
                                              pos))
                else:
                    owner = Damage(prev[0], f'the {_op_name(prev[1])} at offset {prev[0]} is followed by message '
                                            'indexes: a chunk with a damaged opcode', pos, lost_messages=None)
                    scan.damage.append(owner)
            prev = (pos, op)
            if op == OP_MESSAGE:
                if not in_summary:
                    log_time = rec
                    if loose is None:
                        loose = Segment(pos, pos, 0, 0, 0, '', log_time, log_time, chunked=False)
                    elif log_time < loose.start_ns:
                        loose.start_ns = log_time
                    elif log_time > loose.end_ns:
                        loose.end_ns = log_time
            elif op == OP_SCHEMA:
                (summary['schemas'] if in_summary else scan.schemas)[rec.id] = rec
            elif op == OP_CHANNEL:
                (summary['channels'] if in_summary else scan.channels)[rec.id] = rec
                if not in_summary:
                    self._top_channels.add(rec.id)
            elif op == OP_CHUNK:
                scan.segments.append(rec)
                owner = rec
            elif op == OP_MESSAGE_INDEX:
                cid, n, lo, hi, entries = rec
                if n > 1 and lo > hi:
                    lo, hi = self._index_range(entries, n)
                if isinstance(owner, Damage) and before is not None and cid not in (before.index_counts or {}) \
                        and before.start_ns <= lo and hi <= before.end_ns:
                    owner = before  # the damaged record was an index of the chunk before it
                before = None
                if isinstance(owner, Segment):
                    counts = owner.index_counts = owner.index_counts or {}
                    counts[cid] = counts.get(cid, 0) + n
                    if n:
                        owner.index_start_ns = lo if owner.index_start_ns is None else min(lo, owner.index_start_ns)
                        owner.index_end_ns = hi if owner.index_end_ns is None else max(hi, owner.index_end_ns)
                elif isinstance(owner, Damage):
                    owner.lost_per_channel[cid] = owner.lost_per_channel.get(cid, 0) + n
                    owner.lost_messages = (owner.lost_messages or 0) + n
                    if n:
                        lo, hi = self._index_range(entries, n)
                        owner.start_ns = lo if owner.start_ns is None else min(lo, owner.start_ns)
                        owner.end_ns = hi if owner.end_ns is None else max(hi, owner.end_ns)
            elif op == OP_HEADER:
                scan.profile, scan.library = rec
            elif op == OP_METADATA:
                scan.metadata.append(rec)
            elif op == OP_DATA_END:
                stop(None)
                scan.data_crc, scan.data_end_record = rec, pos
                in_summary = True
                scan.complete = True
                summary_start = end
            elif op == OP_STATISTICS:
                if in_summary:
                    summary['statistics'] = rec
            elif op == OP_FOOTER:
                stop(None)
                if bytes(buf[end:end + 8]) != MCAP_MAGIC:
                    scan.damage.append(Damage(end, 'the footer is not followed by the MCAP magic'))
                summary = self._check_summary(scan, summary, summary_start, pos, rec)
                scan.complete = True
                break
            pos = end
        if summary is not None:
            if summary_start is None or not scan.complete:
                summary = None  # no footer to check it by
        if summary is not None:
            for sid, s in summary['schemas'].items():
                scan.schemas.setdefault(sid, s)
            for cid, c in summary['channels'].items():
                scan.channels.setdefault(cid, c)
            scan.statistics = summary['statistics']
        return scan

    def _index_range(self, entries: int, n: int) -> tuple[int, int]:
        """Smallest and largest time of ``n`` MessageIndex entries at offset ``entries``."""
        times = np.frombuffer(self._buf, dtype='<u8', count=2 * n, offset=entries)[::2]
        lo, hi = int(times.min()), int(times.max())
        del times  # no view may outlive its use: the map is closed later
        return lo, hi

    def _check_summary(self, scan: McapScan, summary: dict | None, summary_start: int | None,
                       footer_pos: int, footer: tuple[int, int, int]) -> dict | None:
        """The summary if the footer's CRC (when it has one) confirms it, else None."""
        if summary is None:
            return None
        start_field, _, crc = footer
        start = start_field if 8 < start_field <= footer_pos else (summary_start or footer_pos)
        if crc and zlib.crc32(self._buf[start:footer_pos + 9 + 16]) != crc:
            scan.damage.append(Damage(start, 'the summary fails its CRC check; ignored, schemas, channels '
                                             'and counts are taken from the data section'))
            return None
        return summary

    def _check_index_times(self) -> None:
        """Note the chunks whose header and MessageIndex records disagree on their time range
        (the header's times are not covered by the chunk's CRC); :meth:`settle_times`
        reads them."""
        self._suspect = [seg for seg in self.scan.segments if seg.index_start_ns is not None
                         and (seg.index_start_ns, seg.index_end_ns) != (seg.start_ns, seg.end_ns)]

    def settle_times(self) -> None:
        """Read the chunks whose header and index disagree on their time range and set the
        range from their messages (a header's times are not covered by the chunk's CRC)."""
        for seg in self._suspect:
            msgs = self.segment_messages(seg, learn=True)
            if msgs:
                times = [m[2] for m in msgs]
                seg.start_ns, seg.end_ns = min(times), max(times)
        self._suspect.clear()

    def _partial_chunk(self, pos: int, body: int, size: int) -> Segment | None:
        """Describe a chunk cut short by the end of the file, if its header survived."""
        try:
            start, stop, usize, crc = _CHUNK.unpack_from(self._buf, body)
            compression, p = _string(self._buf, body + 28)
            if p + 8 > size:
                return None
        except (struct.error, UnicodeDecodeError):
            return None
        return Segment(pos, p + 8, size - (p + 8), usize, crc, compression, start, stop, True, True)

    # -- reading segments ------------------------------------------------------------------
    def segment_records(self, seg: Segment) -> bytes:
        """Return the uncompressed records of a segment (verifying the chunk CRC).

        A truncated uncompressed chunk returns the bytes that are there; a truncated
        compressed chunk returns nothing (b''). Raises McapFormatError if the data does
        not decompress or fails the CRC check.
        """
        raw = self._buf[seg.data_start:seg.data_start + seg.data_size]
        if seg.truncated:
            return raw if seg.compression == '' else b''
        data = _decompress(seg.compression, raw, seg.uncompressed_size)
        if seg.chunked and seg.crc and zlib.crc32(data) != seg.crc:
            raise McapFormatError(f'chunk at offset {seg.offset} fails its CRC check')
        if seg.chunked and not seg.crc and len(data) != seg.uncompressed_size:
            raise McapFormatError(f'chunk at offset {seg.offset} decompresses to {len(data)} bytes, '
                                  f'its header says {seg.uncompressed_size} (and it has no CRC)')
        return data

    def _skip(self, seg: Segment, reason: str) -> None:
        """Mark a segment unreadable and note it as damage, with what its index says it held."""
        seg.bad = reason
        counts = seg.index_counts
        start, end = seg.index_start_ns, seg.index_end_ns
        if start is None and seg.start_ns <= seg.end_ns:
            start, end = seg.start_ns, seg.end_ns
        what = reason.replace(f' at offset {seg.offset}', '')
        if not what.startswith('chunk'):
            what = f'chunk: {what}'
        self.scan.damage.append(Damage(
            seg.offset, what, seg.data_start + seg.data_size,
            lost_messages=sum(counts.values()) if counts is not None else None,
            lost_per_channel=dict(counts or {}), start_ns=start, end_ns=end))
        self.scan.damage.sort(key=lambda d: d.offset)

    def segment_messages(self, seg: Segment, learn: bool = True) -> list[tuple]:
        """Parse one segment into ``(channel_id, sequence, log_time, publish_time, data)``.

        Schemas and channels met on the way are added to ``scan`` when ``learn``. Parsing a
        truncated segment stops at the first incomplete record. A chunk that does not
        decompress or fails its CRC gives no message and is added to ``scan.damage`` (once).
        """
        if seg.bad is not None:
            return []
        seg.read = True
        try:
            data = self.segment_records(seg)
        except McapFormatError as exc:
            self._skip(seg, str(exc))
            return []
        out: list[tuple] = []
        append = out.append
        unpack_rec = _REC.unpack_from
        unpack_msg = _REC_MSG.unpack_from
        pos, end = 0, len(data)
        scan = self.scan
        try:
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
        except (struct.error, UnicodeDecodeError) as exc:
            if seg.truncated or not seg.chunked:
                return out  # the records before the garbage are complete
            self._skip(seg, f'chunk at offset {seg.offset} holds a malformed record: {exc}')
            return []
        return out

    def build_index(self) -> None:
        """Read every segment once to learn schemas, channels and message counts.

        Needed for files without a summary (a killed writer, a damaged summary) or whose
        summary does not repeat schemas and channels. Fills ``scan.statistics`` if it was
        missing, and ``scan.orphan_counts`` with messages on channels no readable record
        defines. Chunks that cannot be read are skipped (``scan.damage``).
        """
        if self._indexed:
            return
        self.settle_times()
        counts: dict[int, int] = {}
        start, stop, total = None, None, 0
        for seg in self.scan.segments:
            msgs = self.segment_messages(seg)
            if seg.bad is not None:
                continue
            for cid, _, log_time, _, _ in msgs:
                counts[cid] = counts.get(cid, 0) + 1
                start = log_time if start is None or log_time < start else start
                stop = log_time if stop is None or log_time > stop else stop
            total += len(msgs)
        if self.scan.statistics is None:
            self.scan.statistics = Statistics(
                total, len(self.scan.schemas), len(self.scan.channels),
                sum(1 for s in self.scan.segments if s.chunked and s.bad is None),
                start or 0, stop or 0, counts,
            )
        self.scan.orphan_counts = {cid: n for cid, n in counts.items() if cid not in self.scan.channels}
        self._indexed = True

    def verify(self) -> list[Damage]:
        """Read every chunk once (decompress, CRC) so that ``scan.damage`` is complete.

        Where the DataEnd record holds a CRC of the data section and no damage was found
        in it, the CRC is checked too: it also covers the records outside chunks (metadata,
        message indexes), which have no CRC of their own.
        """
        self.settle_times()
        for seg in self.scan.segments:
            self.segment_messages(seg, learn=False)
        self.check_data_crc()
        self.fill_spans()
        return self.scan.damage

    def check_data_crc(self) -> None:
        """Check the data section's CRC once every chunk has been read (see :meth:`verify`)."""
        scan = self.scan
        if self._data_crc_checked or not scan.data_crc or any(not s.read for s in scan.segments):
            return
        self._data_crc_checked = True
        if not any(d.offset < scan.data_end_record for d in scan.damage) \
                and zlib.crc32(self._buf[:scan.data_end_record]) != scan.data_crc:
            scan.damage.append(Damage(8, 'the data section fails its CRC check while every chunk passes its '
                                         'own: a record outside the chunks (metadata such as the run\'s '
                                         'configuration, or a message index) is damaged; not located'))

    def fill_spans(self) -> None:
        """Give lost data without a time span of its own the gap between its readable neighbours."""
        good = [s for s in self.scan.segments if s.bad is None]
        for d in self.scan.damage:
            if d.lost_messages == 0 or d.start_ns is not None:
                continue
            before = [s.end_ns for s in good if s.offset < d.offset]
            after = [s.start_ns for s in good if s.offset > d.offset]
            if before or after:
                d.start_ns = max(before) if before else (min(after) if after else None)
                d.end_ns = min(after) if after else max(before)
                d.span_is_bound = True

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

"""The MCAP records the scanner knows: opcodes, field layouts, what a scan yields, and the parsers
of strings, Schema and Channel records (MCAP spec, https://mcap.dev/spec).

Parsers raise ``struct.error`` (or ``UnicodeDecodeError``) on a record that does not hold
together; the scanner turns them into :class:`BadRecord` or :class:`Damage`.
"""

from __future__ import annotations

import struct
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
KNOWN_OPS = frozenset(range(0x01, 0x10))
OP_NAMES = {
    OP_HEADER: 'header', OP_FOOTER: 'footer', OP_SCHEMA: 'schema', OP_CHANNEL: 'channel',
    OP_MESSAGE: 'message', OP_CHUNK: 'chunk', OP_MESSAGE_INDEX: 'message index',
    OP_CHUNK_INDEX: 'chunk index', OP_ATTACHMENT: 'attachment', OP_ATTACHMENT_INDEX: 'attachment index',
    OP_STATISTICS: 'statistics', OP_METADATA: 'metadata', OP_METADATA_INDEX: 'metadata index',
    OP_SUMMARY_OFFSET: 'summary offset', OP_DATA_END: 'data end',
}


def op_name(op: int) -> str:
    """A record's name for messages, e.g. ``chunk record (0x06)``."""
    return f'{OP_NAMES.get(op, "user")} record (0x{op:02x})'


#: Fixed-size fields, little-endian as the MCAP spec has them.
RECORD_HEADER = struct.Struct('<BQ')
U16 = struct.Struct('<H')
U32 = struct.Struct('<I')
U64 = struct.Struct('<Q')
MESSAGE_HEADER = struct.Struct('<HIQQ')  # channel_id, sequence, log_time, publish_time
RECORD_AND_MESSAGE_HEADER = struct.Struct('<BQHIQQ')  # a message record's opcode, length and header
CHUNK_FIELDS = struct.Struct('<QQQI')  # start, end, uncompressed_size, uncompressed_crc
STATISTICS_FIELDS = struct.Struct('<QHIIIIQQ')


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


class BadRecord(Exception):
    """A record that does not validate (``truncated``: it runs past the end of the file)."""

    def __init__(self, reason: str, truncated: bool = False) -> None:
        super().__init__(reason)
        self.truncated = truncated


def read_string(buf: bytes, pos: int) -> tuple[str, int]:
    """The length-prefixed UTF-8 string at ``pos`` and the offset after it."""
    (n,) = U32.unpack_from(buf, pos)
    end = pos + 4 + n
    if end > len(buf):
        raise struct.error('string runs past its record')
    return bytes(buf[pos + 4:end]).decode('utf-8'), end


def read_string_map(buf: bytes, pos: int) -> tuple[dict[str, str], int]:
    """The length-prefixed string-to-string map at ``pos`` and the offset after it."""
    (n,) = U32.unpack_from(buf, pos)
    pos += 4
    end = pos + n
    if end > len(buf):
        raise struct.error('string map runs past its record')
    out: dict[str, str] = {}
    while pos < end:
        key, pos = read_string(buf, pos)
        value, pos = read_string(buf, pos)
        out[key] = value
    if pos != end:
        raise struct.error('string map overruns its length')
    return out, end


def parse_schema(buf: bytes, pos: int, end: int | None = None) -> SchemaInfo:
    """The Schema record whose body starts at ``pos`` (``end``: where its record ends, checked)."""
    (sid,) = U16.unpack_from(buf, pos)
    name, pos = read_string(buf, pos + 2)
    encoding, pos = read_string(buf, pos)
    (n,) = U32.unpack_from(buf, pos)
    if end is not None and pos + 4 + n != end:
        raise struct.error('schema fields disagree with the record length')
    return SchemaInfo(sid, name, encoding, bytes(buf[pos + 4:pos + 4 + n]))


def parse_channel(buf: bytes, pos: int, end: int | None = None) -> ChannelInfo:
    """The Channel record whose body starts at ``pos`` (``end``: where its record ends, checked)."""
    cid, sid = struct.unpack_from('<HH', buf, pos)
    topic, pos = read_string(buf, pos + 4)
    encoding, pos = read_string(buf, pos)
    meta, pos = read_string_map(buf, pos)
    if end is not None and pos != end:
        raise struct.error('channel fields disagree with the record length')
    return ChannelInfo(cid, sid, topic, encoding, meta)

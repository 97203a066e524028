"""Validating one top-level MCAP record completely, and finding the next one after damage.

A record validates when its length agrees with its contents (a Chunk's record length with
its data length, a MessageIndex's length with its entries, strings and maps with their
record). Resynchronising after damage looks only for records that never occur inside a
chunk's records (:data:`RESYNC_OPS`), and only accepts one that is followed by another
valid record (or the end of the file).
"""

from __future__ import annotations

import re
import struct

import numpy as np

from .mcap_records import (
    CHUNK_FIELDS,
    KNOWN_OPS,
    MESSAGE_HEADER,
    OP_CHANNEL,
    OP_CHUNK,
    OP_DATA_END,
    OP_FOOTER,
    OP_HEADER,
    OP_MESSAGE,
    OP_MESSAGE_INDEX,
    OP_METADATA,
    OP_SCHEMA,
    OP_STATISTICS,
    OP_SUMMARY_OFFSET,
    RECORD_HEADER,
    STATISTICS_FIELDS,
    U32,
    U64,
    BadRecord,
    Segment,
    Statistics,
    op_name,
    parse_channel,
    parse_schema,
    read_string,
    read_string_map,
)

CHUNK_HEADER_SIZE = CHUNK_FIELDS.size + 4  # start, end, uncompressed size and CRC, compression length
#: Records the scan may resynchronise on: they never occur inside a chunk's records, and each
#: is validated completely (lengths that agree with the contents).
RESYNC_OPS = frozenset((OP_CHUNK, OP_MESSAGE_INDEX, OP_METADATA, OP_DATA_END, OP_STATISTICS))
RESYNC_RE = re.compile(b'[' + b''.join(re.escape(bytes([op])) for op in sorted(RESYNC_OPS)) + b']')


class RecordValidator:
    """Parses and validates the records of a memory-mapped MCAP file, one offset at a time.

    ``top_channels`` holds the channels defined by top-level Channel records so far (a message
    outside the chunks must be on one of them); ``length_note`` says how the last chunk whose
    two length fields disagree was read (set by :meth:`validate`, cleared by its reader).
    """

    def __init__(self, buf: bytes) -> None:
        self.buf = buf
        self.top_channels: set[int] = set()
        self.length_note: str | None = None

    def validate(self, pos: int, *, fix_chunk_length: bool = True) -> tuple[int, int, object]:
        """Parse the record at ``pos`` completely: ``(opcode, end, parsed contents)``.

        Raises BadRecord if it does not validate (``truncated`` if it runs past the file's end).
        """
        buf = self.buf
        size = len(buf)
        if pos + 9 > size:
            raise BadRecord(f'file ends at byte {size} inside a record header (offset {pos})', truncated=True)
        op, length = RECORD_HEADER.unpack_from(buf, pos)
        body = pos + 9
        end = body + length
        if op not in KNOWN_OPS and op < 0x80:  # 0x80-0xff: user records, skipped
            raise BadRecord(f'invalid opcode 0x{op:02x} at offset {pos}')
        try:
            if op == OP_CHUNK:
                return op, *self.validate_chunk(pos, length, fix_chunk_length)
            if end > size:
                raise BadRecord(f'{op_name(op)} at offset {pos} needs {length} bytes, file has {size - body}',
                                truncated=True)
            if op == OP_MESSAGE:
                if length < 22:
                    raise BadRecord(f'message record at offset {pos} is {length} bytes, shorter than its header')
                cid, _, log_time, _ = MESSAGE_HEADER.unpack_from(buf, body)
                if cid not in self.top_channels:
                    # Messages outside chunks follow the Channel record of their channel at the
                    # top level (an unchunked file); anything else is another record damaged.
                    raise BadRecord(f'message record at offset {pos} outside the chunks, on channel {cid} that '
                                    'no channel record before it defines')
                return op, end, log_time
            if op == OP_MESSAGE_INDEX:
                cid, n = struct.unpack_from('<HI', buf, body)
                if n % 16 or 6 + n != length:
                    raise BadRecord(f'message index at offset {pos}: its entries ({n} bytes) disagree with '
                                    f'its length ({length})')
                if not n:
                    return op, end, (cid, 0, 0, 0, body + 6)
                # first and last entry's times: the range when the entries are in time order,
                # as writers add them (exact ranges, where needed, from _index_range)
                lo, hi = U64.unpack_from(buf, body + 6)[0], U64.unpack_from(buf, body + 6 + n - 16)[0]
                return op, end, (cid, n // 16, lo, hi, body + 6)
            if op == OP_SCHEMA:
                return op, end, parse_schema(buf, body, end)
            if op == OP_CHANNEL:
                return op, end, parse_channel(buf, body, end)
            if op == OP_METADATA:
                name, p = read_string(buf, body)
                meta, p = read_string_map(buf, p)
                if p != end:
                    raise BadRecord(f'metadata record at offset {pos}: its fields disagree with its length')
                return op, end, (name, meta)
            if op == OP_HEADER:
                profile, p = read_string(buf, body)
                library, p = read_string(buf, p)
                if p != end:
                    raise BadRecord(f'header record at offset {pos}: its fields disagree with its length')
                return op, end, (profile, library)
            if op == OP_DATA_END:
                if length != 4:
                    raise BadRecord(f'data end record at offset {pos} is {length} bytes, not 4')
                return op, end, U32.unpack_from(buf, body)[0]
            if op == OP_STATISTICS:
                vals = STATISTICS_FIELDS.unpack_from(buf, body)
                p = body + STATISTICS_FIELDS.size
                (n,) = U32.unpack_from(buf, p)
                if n % 10 or STATISTICS_FIELDS.size + 4 + n != length or vals[6] > vals[7]:
                    raise BadRecord(f'statistics record at offset {pos} is malformed')
                counts = dict(struct.iter_unpack('<HQ', buf[p + 4:p + 4 + n]))
                return op, end, Statistics(vals[0], vals[1], vals[2], vals[5], vals[6], vals[7], counts)
            if op == OP_FOOTER:
                if length != 20:
                    raise BadRecord(f'footer record at offset {pos} is {length} bytes, not 20')
                return op, end, struct.unpack_from('<QQI', buf, body)
            if op == OP_SUMMARY_OFFSET and length != 17:
                raise BadRecord(f'summary offset record at offset {pos} is {length} bytes, not 17')
            return op, end, None
        except (struct.error, UnicodeDecodeError) as exc:
            raise BadRecord(f'malformed {op_name(op)} at offset {pos}: {exc}') from None

    def validate_chunk(self, pos: int, length: int, fix_length: bool) -> tuple[int, Segment]:
        """A chunk's end and segment; a damaged record or inner length is settled by which
        of the two ends where a valid record (or the file) begins."""
        buf = self.buf
        size = len(buf)
        body = pos + 9
        if body + CHUNK_HEADER_SIZE > size:
            raise BadRecord(f'chunk at offset {pos} is cut short in its header (file ends at byte {size})',
                            truncated=True)
        start, stop, usize, crc = CHUNK_FIELDS.unpack_from(buf, body)
        (clen,) = U32.unpack_from(buf, body + CHUNK_FIELDS.size)
        if clen > 4:
            raise BadRecord(f'chunk at offset {pos}: compression name of {clen} bytes')
        compression, p = read_string(buf, body + CHUNK_FIELDS.size)
        if compression not in ('', 'zstd', 'lz4'):
            raise BadRecord(f'chunk at offset {pos}: unknown compression {compression!r}')
        if p + 8 > size:
            raise BadRecord(f'chunk at offset {pos} is cut short in its header (file ends at byte {size})',
                            truncated=True)
        (csize,) = U64.unpack_from(buf, p)
        data = p + 8
        outer, inner = body + length, data + csize
        if outer == inner and outer <= size:
            return outer, Segment(pos, data, csize, usize, crc, compression, start, stop)
        if not fix_length:
            raise BadRecord(f'chunk at offset {pos}: record length {length} disagrees with its data length {csize}')
        for end, which in ((inner, 'record'), (outer, 'data')):
            if data <= end <= size and self.starts_record(end):
                seg = Segment(pos, data, end - data, usize, crc, compression, start, stop)
                self.length_note = (f'chunk at offset {pos}: its {which} length field is damaged '
                                    f'(record {length}, data {csize}); read by the other one')
                return end, seg
        if outer > size and inner > size:
            raise BadRecord(f'{op_name(OP_CHUNK)} at offset {pos} needs {length} bytes, file has {size - body}',
                            truncated=True)
        raise BadRecord(f'chunk at offset {pos}: record length {length} disagrees with its data length {csize}')

    def starts_record(self, pos: int) -> bool:
        """True if ``pos`` is the end of the file or the start of a record that validates."""
        if pos == len(self.buf):
            return True
        try:
            self.validate(pos, fix_chunk_length=False)
        except (BadRecord, struct.error):
            return False
        return True

    def resync(self, pos: int) -> int | None:
        """Offset of the next record from ``pos`` on that validates (and whose successor
        validates too, or is the end of the file), None if there is none."""
        for m in RESYNC_RE.finditer(self.buf, pos):
            q = m.start()
            try:
                _, end, _ = self.validate(q, fix_chunk_length=False)
            except (BadRecord, struct.error):
                continue
            if self.starts_record(end):
                return q
        return None

    def index_range(self, entries: int, n: int) -> tuple[int, int]:
        """Smallest and largest time of ``n`` MessageIndex entries at offset ``entries``."""
        times = np.frombuffer(self.buf, dtype='<u8', count=2 * n, offset=entries)[::2]
        lo, hi = int(times.min()), int(times.max())
        del times  # no view may outlive its use: the map is closed later
        return lo, hi

    def partial_chunk(self, pos: int, body: int, size: int) -> Segment | None:
        """Describe a chunk cut short by the end of the file, if its header survived."""
        try:
            start, stop, usize, crc = CHUNK_FIELDS.unpack_from(self.buf, body)
            compression, p = read_string(self.buf, body + 28)
            if p + 8 > size:
                return None
        except (struct.error, UnicodeDecodeError):
            return None
        return Segment(pos, p + 8, size - (p + 8), usize, crc, compression, start, stop, True, True)

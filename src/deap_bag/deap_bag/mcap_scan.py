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

This module holds :class:`McapFile` (the file, its scan, reading its segments) and re-exports
the names of the modules it is made of: :mod:`.mcap_records` (opcodes, layouts, the
dataclasses a scan yields), :mod:`.mcap_validator` (validating one record, resynchronising),
:mod:`.mcap_scanner` (the pass over the top-level records) and :mod:`.mcap_chunks`
(decompressing and parsing a segment).
"""

from __future__ import annotations

import mmap
import struct
import zlib
from collections.abc import Iterator
from pathlib import Path

from .mcap_chunks import MAX_CHUNK_BYTES, decompress, parse_records, segment_records
from .mcap_records import (
    KNOWN_OPS,
    MCAP_MAGIC,
    OP_ATTACHMENT,
    OP_ATTACHMENT_INDEX,
    OP_CHANNEL,
    OP_CHUNK,
    OP_CHUNK_INDEX,
    OP_DATA_END,
    OP_FOOTER,
    OP_HEADER,
    OP_MESSAGE,
    OP_MESSAGE_INDEX,
    OP_METADATA,
    OP_METADATA_INDEX,
    OP_NAMES,
    OP_SCHEMA,
    OP_STATISTICS,
    OP_SUMMARY_OFFSET,
    BadRecord,
    ChannelInfo,
    Damage,
    McapFormatError,
    McapScan,
    Message,
    SchemaInfo,
    Segment,
    Statistics,
    op_name,
    parse_channel,
    parse_schema,
)
from .mcap_scanner import TopLevelScanner
from .mcap_validator import RecordValidator

#: Bytes :meth:`McapFile._crc_of` checks at a time.
_CRC_BLOCK = 1 << 24


def holds_nothing(path: Path) -> bool:
    """The file is shorter than the MCAP magic: its writer stopped before it wrote a byte of it."""
    try:
        return path.stat().st_size < len(MCAP_MAGIC)
    except OSError:
        return False


class McapFile:
    """A memory-mapped MCAP file and the result of scanning it.

    Use as a context manager or call :meth:`close`. ``scan`` holds schemas, channels,
    metadata records, segments and damage; :meth:`iter_messages` parses the segments.
    """

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        size = self.path.stat().st_size
        if size < len(MCAP_MAGIC):
            raise McapFormatError(f'{self.path} is not an MCAP file ({size} bytes)')
        self._fh = open(self.path, 'rb')
        try:
            self._buf = mmap.mmap(self._fh.fileno(), 0, access=mmap.ACCESS_READ)
        except (OSError, ValueError) as exc:
            self._fh.close()
            raise McapFormatError(f'{self.path} cannot be mapped: {exc}') from None
        self._records = RecordValidator(self._buf)
        damaged_magic = None
        if self._buf[:8] != MCAP_MAGIC:
            # One damaged byte of the magic: accepted if a valid Header record follows it.
            try:
                op, _, _ = self._records.validate(8)
            except (BadRecord, struct.error):
                op = None
            differ = sum(a != b for a, b in zip(self._buf[:8], MCAP_MAGIC))
            if op != OP_HEADER or differ > 1:
                self.close()
                raise McapFormatError(f'{self.path} is not an MCAP file (bad magic)')
            damaged_magic = Damage(0, f'the MCAP magic is damaged ({bytes(self._buf[:8])!r}); '
                                      'the Header record after it is valid')
        self.scan = TopLevelScanner(self.path, self._records).run()
        if damaged_magic is not None:
            self.scan.damage.insert(0, damaged_magic)
        self._check_index_times()
        self._indexed = False
        self._data_crc_checked = False

    # -- lifecycle ---------------------------------------------------------------------
    def close(self) -> None:
        buf, self._buf = getattr(self, '_buf', None), None
        records = getattr(self, '_records', None)
        if records is not None:
            records.buf = None
        if buf is not None:
            buf.close()
        fh = getattr(self, '_fh', None)
        if fh is not None:
            fh.close()

    def __enter__(self) -> McapFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- chunk time ranges ---------------------------------------------------------------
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

    # -- reading segments ------------------------------------------------------------------
    def segment_records(self, seg: Segment) -> bytes:
        """Return the uncompressed records of a segment (verifying the chunk CRC).

        A truncated uncompressed chunk returns the bytes that are there; a truncated
        compressed chunk returns nothing (b''). Raises McapFormatError if the data does
        not decompress or fails the CRC check.
        """
        return segment_records(self._buf, seg)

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
        out, error = parse_records(data, seg, self.scan, learn)
        if error is not None and seg.chunked and not seg.truncated:
            self._skip(seg, f'chunk at offset {seg.offset} holds a malformed record: {error}')
            return []
        return out  # after a malformed record in a cut chunk or a loose run: the complete ones before it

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
                and self._crc_of(scan.data_end_record) != scan.data_crc:
            scan.damage.append(Damage(8, 'the data section fails its CRC check while every chunk passes its '
                                         'own: a record outside the chunks (metadata such as the run\'s '
                                         'configuration, or a message index) is damaged; not located'))

    def _crc_of(self, end: int) -> int:
        """CRC-32 of the first ``end`` bytes, 16 MiB at a time (a slice of the map would copy it)."""
        view, crc = memoryview(self._buf), 0
        try:
            for start in range(0, end, _CRC_BLOCK):
                crc = zlib.crc32(view[start:min(end, start + _CRC_BLOCK)], crc)
                self.release_pages()
        finally:
            view.release()
        return crc

    def release_pages(self) -> None:
        """Let go of the file's pages this process has read (they stay in the page cache): the
        memory of a reader is then that of what it decoded, not the size of the file."""
        if hasattr(mmap, 'MADV_DONTNEED') and len(self._buf):
            self._buf.madvise(mmap.MADV_DONTNEED)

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


__all__ = [
    'KNOWN_OPS', 'MAX_CHUNK_BYTES', 'MCAP_MAGIC', 'OP_ATTACHMENT', 'OP_ATTACHMENT_INDEX', 'OP_CHANNEL',
    'OP_CHUNK', 'OP_CHUNK_INDEX', 'OP_DATA_END', 'OP_FOOTER', 'OP_HEADER', 'OP_MESSAGE', 'OP_MESSAGE_INDEX',
    'OP_METADATA', 'OP_METADATA_INDEX', 'OP_NAMES', 'OP_SCHEMA', 'OP_STATISTICS', 'OP_SUMMARY_OFFSET',
    'BadRecord', 'ChannelInfo', 'Damage', 'McapFile', 'McapFormatError', 'McapScan', 'Message', 'SchemaInfo',
    'Segment', 'Statistics', 'decompress', 'holds_nothing', 'op_name', 'parse_channel', 'parse_schema',
]

"""The one pass over the top-level records of an MCAP file that yields its :class:`McapScan`.

The pass keeps where each chunk is (not its messages), the schemas, channels and metadata
records, the summary (used only when the footer's CRC confirms it) and the damage met on
the way. A record that does not validate starts a :class:`Damage` region that ends at the
next record that does (:meth:`RecordValidator.resync`); the MessageIndex records after a
region count the messages it held.
"""

from __future__ import annotations

import mmap
import zlib
from pathlib import Path
from typing import Any

from .mcap_records import (
    KNOWN_OPS,
    MCAP_MAGIC,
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
    BadRecord,
    Damage,
    McapScan,
    Segment,
    op_name,
)
from .mcap_validator import RecordValidator

#: Bytes the scan reads between two releases of the pages it read (64 MiB).
_RELEASE_EVERY = 1 << 26


class TopLevelScanner:
    """Walks the top-level records of a file once, from the Header to the Footer (or the damage
    that ends the file), filling a :class:`McapScan`."""

    def __init__(self, path: Path, records: RecordValidator) -> None:
        self.records = records
        self.buf = records.buf
        self.size = len(self.buf)
        self.scan = McapScan(path, self.size)
        self.pos = 8  #: offset of the record being read
        self.in_summary = False
        self.summary_start: int | None = None
        self.loose: Segment | None = None  #: the run of messages outside chunks being read
        self.owner: Segment | Damage | None = None  #: what the MessageIndex records that follow describe
        self.before: Segment | None = None  #: the chunk read before a damaged region
        self.prev: tuple[int, int] | None = None  #: offset and opcode of the record before
        self.chain: Segment | None = None  #: a chunk whose indexes the current record interrupts
        self.summary: dict[str, Any] | None = {'schemas': {}, 'channels': {}, 'statistics': None}
        records.length_note = None

    def run(self) -> McapScan:
        """Read every top-level record; the summary's schemas, channels and statistics are
        added when the footer confirms it."""
        released = 0
        while self._step():
            if self.pos - released >= _RELEASE_EVERY and hasattr(self.buf, 'madvise'):
                # the pages read so far go back to the page cache: the scan's memory is not the file's size
                self.buf.madvise(mmap.MADV_DONTNEED)
                released = self.pos
        summary, scan = self.summary, self.scan
        if summary is not None:
            if self.summary_start is None or not scan.complete:
                summary = None  # no footer to check it by
        if summary is not None:
            for sid, s in summary['schemas'].items():
                scan.schemas.setdefault(sid, s)
            for cid, c in summary['channels'].items():
                scan.channels.setdefault(cid, c)
            scan.statistics = summary['statistics']
        return scan

    def _step(self) -> bool:
        """Read the record at ``pos`` and move past it; False when the scan ends."""
        if self.pos == self.size:
            if not self.scan.complete:
                self._stop(f'file ends after {self.size} bytes without summary or footer '
                           '(the writer did not close it)')
            return False
        try:
            op, end, rec = self.records.validate(self.pos)
        except BadRecord as bad:
            return self._skip_damaged(bad)
        self._follow(op, rec)
        if not self._take(op, end, rec):
            return False
        self.pos = end
        return True

    def _close_loose(self) -> None:
        """End the run of messages outside chunks at ``pos``."""
        loose = self.loose
        if loose is not None:
            loose.data_size = loose.uncompressed_size = self.pos - loose.data_start
            self.scan.segments.append(loose)
            self.loose = None

    def _stop(self, problem: str | None) -> None:
        """End the scan at ``pos``: close a loose run and note where the data ends."""
        self._close_loose()
        if not self.in_summary:
            self.scan.data_end = self.pos
        if problem is not None:
            self.scan.problem = problem

    def _skip_damaged(self, bad: BadRecord) -> bool:
        """Note the damaged record at ``pos`` and resynchronise after it; False when nothing
        valid follows it (or it lies in the summary)."""
        buf, pos, size, scan = self.buf, self.pos, self.size, self.scan
        nxt = self.records.resync(pos + 1)
        if self.in_summary:
            scan.damage.append(Damage(pos, f'the summary is damaged ({bad}); ignored, schemas, '
                                           'channels and counts are taken from the data section'))
            self.summary = None
            return False
        if nxt is None:
            if bad.truncated or buf[pos] == 0:
                if buf[pos] == OP_CHUNK:
                    part = self.records.partial_chunk(pos, pos + 9, size)
                    if part is not None:
                        scan.segments.append(part)
                self._stop(str(bad))
            else:
                d = Damage(pos, f'{bad}; the rest of the file ({size - pos} bytes) holds no valid '
                                'record', size, lost_messages=None)
                scan.damage.append(d)
                self._stop(str(d.what))
            return False
        self._close_loose()
        # A region that starts as a chunk (or with an unknown opcode) may have held
        # messages; the MessageIndex records after it say how many.
        maybe_chunk = buf[pos] == OP_CHUNK or buf[pos] not in KNOWN_OPS
        self.before = self.owner if isinstance(self.owner, Segment) else None
        self.owner = Damage(pos, str(bad), nxt, lost_messages=None if maybe_chunk else 0)
        scan.damage.append(self.owner)
        self.prev = None
        self.pos = nxt
        return True

    def _follow(self, op: int, rec: Any) -> None:
        """Settle what a valid record at ``pos`` continues: a chunk length note, a loose run
        it ends, and whom the MessageIndex records from here on describe."""
        pos, scan = self.pos, self.scan
        if self.records.length_note is not None:
            scan.damage.append(Damage(pos, self.records.length_note))
            self.records.length_note = None
        if self.loose is not None and op not in (OP_MESSAGE, OP_SCHEMA, OP_CHANNEL):
            self._close_loose()
        if op != OP_MESSAGE_INDEX:
            self.chain = self.owner if isinstance(self.owner, Segment) else None
            self.owner = self.before = None
        elif self.owner is None and not self.in_summary and self.prev is not None:
            # Message indexes after a record that is no chunk: that record is a damaged
            # opcode (read as a user or attachment record, say): one more index of the
            # chunk before it, or else a chunk.
            cid, _, lo, hi, _ = rec
            chain, (prev_pos, prev_op) = self.chain, self.prev
            if chain is not None and cid not in (chain.index_counts or {}) \
                    and chain.start_ns <= lo and hi <= chain.end_ns:
                self.owner = chain
                scan.damage.append(Damage(prev_pos, f'the {op_name(prev_op)} at offset {prev_pos} lies between '
                                                    'message indexes: a message index with a damaged opcode',
                                          pos))
            else:
                self.owner = Damage(prev_pos, f'the {op_name(prev_op)} at offset {prev_pos} is followed by '
                                              'message indexes: a chunk with a damaged opcode', pos,
                                    lost_messages=None)
                scan.damage.append(self.owner)
        self.prev = (pos, op)

    def _take(self, op: int, end: int, rec: Any) -> bool:
        """Keep what the valid record at ``pos`` holds; False when it ends the file (the footer)."""
        scan, in_summary, summary = self.scan, self.in_summary, self.summary
        if op == OP_MESSAGE:
            if not in_summary:
                self._take_loose_message(rec)
        elif op == OP_SCHEMA:
            (summary['schemas'] if in_summary else scan.schemas)[rec.id] = rec
        elif op == OP_CHANNEL:
            (summary['channels'] if in_summary else scan.channels)[rec.id] = rec
            if not in_summary:
                self.records.top_channels.add(rec.id)
        elif op == OP_CHUNK:
            scan.segments.append(rec)
            self.owner = rec
        elif op == OP_MESSAGE_INDEX:
            self._take_index(rec)
        elif op == OP_HEADER:
            scan.profile, scan.library = rec
        elif op == OP_METADATA:
            scan.metadata.append(rec)
        elif op == OP_DATA_END:
            self._stop(None)
            scan.data_crc, scan.data_end_record = rec, self.pos
            self.in_summary = True
            scan.complete = True
            self.summary_start = end
        elif op == OP_STATISTICS:
            if in_summary:
                summary['statistics'] = rec
        elif op == OP_FOOTER:
            self._stop(None)
            if bytes(self.buf[end:end + 8]) != MCAP_MAGIC:
                scan.damage.append(Damage(end, 'the footer is not followed by the MCAP magic'))
            self.summary = self._check_summary(rec)
            scan.complete = True
            return False
        return True

    def _take_loose_message(self, log_time: int) -> None:
        """Add the message record at ``pos`` (outside the chunks) to the loose run."""
        loose = self.loose
        if loose is None:
            self.loose = Segment(self.pos, self.pos, 0, 0, 0, '', log_time, log_time, chunked=False)
        elif log_time < loose.start_ns:
            loose.start_ns = log_time
        elif log_time > loose.end_ns:
            loose.end_ns = log_time

    def _take_index(self, rec: tuple[int, int, int, int, int]) -> None:
        """Count a MessageIndex record's messages for the chunk (or damage) it describes."""
        cid, n, lo, hi, entries = rec
        if n > 1 and lo > hi:
            lo, hi = self.records.index_range(entries, n)
        owner, before = self.owner, self.before
        if isinstance(owner, Damage) and before is not None and cid not in (before.index_counts or {}) \
                and before.start_ns <= lo and hi <= before.end_ns:
            owner = self.owner = before  # the damaged record is an index of the chunk before it
        self.before = None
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
                lo, hi = self.records.index_range(entries, n)
                owner.start_ns = lo if owner.start_ns is None else min(lo, owner.start_ns)
                owner.end_ns = hi if owner.end_ns is None else max(hi, owner.end_ns)

    def _check_summary(self, footer: tuple[int, int, int]) -> dict | None:
        """The summary if the footer's CRC (when it has one) confirms it, else None."""
        summary, footer_pos = self.summary, self.pos
        if summary is None:
            return None
        start_field, _, crc = footer
        start = start_field if 8 < start_field <= footer_pos else (self.summary_start or footer_pos)
        if crc and zlib.crc32(self.buf[start:footer_pos + 9 + 16]) != crc:
            self.scan.damage.append(Damage(start, 'the summary fails its CRC check; ignored, schemas, channels '
                                                  'and counts are taken from the data section'))
            return None
        return summary

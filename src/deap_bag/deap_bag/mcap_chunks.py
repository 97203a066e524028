"""Decoding the records of a segment: decompressing a chunk, checking its CRC, parsing its messages.

A segment is a Chunk or a run of messages written outside chunks (:class:`Segment`); its
records are parsed with ``struct.unpack_from`` into plain tuples (no dataclass per message).
"""

from __future__ import annotations

import struct
import zlib

from .mcap_records import (
    OP_CHANNEL,
    OP_MESSAGE,
    OP_SCHEMA,
    RECORD_AND_MESSAGE_HEADER,
    RECORD_HEADER,
    McapFormatError,
    McapScan,
    Segment,
    parse_channel,
    parse_schema,
)

#: Largest output a chunk may decompress to when its header's size is not to be trusted.
MAX_CHUNK_BYTES = 1 << 30


def decompress(compression: str, data: bytes, size: int) -> bytes:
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
            out = dec.decompress(data, max_length=max(size, MAX_CHUNK_BYTES))
            if not dec.eof:
                raise ValueError('the lz4 frame is incomplete')
        else:
            raise McapFormatError(f'unknown chunk compression {compression!r}')
    except McapFormatError:
        raise
    except Exception as exc:
        raise McapFormatError(f'chunk data does not decompress ({compression}: {exc})') from None
    return out


def segment_records(buf: bytes, seg: Segment) -> bytes:
    """Return the uncompressed records of a segment of ``buf`` (verifying the chunk CRC).

    A truncated uncompressed chunk returns the bytes that are there; a truncated
    compressed chunk returns nothing (b''). Raises McapFormatError if the data does
    not decompress or fails the CRC check.
    """
    raw = buf[seg.data_start:seg.data_start + seg.data_size]
    if seg.truncated:
        return raw if seg.compression == '' else b''
    data = decompress(seg.compression, raw, seg.uncompressed_size)
    if seg.chunked and seg.crc and zlib.crc32(data) != seg.crc:
        raise McapFormatError(f'chunk at offset {seg.offset} fails its CRC check')
    if seg.chunked and not seg.crc and len(data) != seg.uncompressed_size:
        raise McapFormatError(f'chunk at offset {seg.offset} decompresses to {len(data)} bytes, '
                              f'its header says {seg.uncompressed_size} (and it has no CRC)')
    return data


def parse_records(data: bytes, seg: Segment, scan: McapScan,
                  learn: bool) -> tuple[list[tuple], struct.error | UnicodeDecodeError | None]:
    """Parse a segment's records into ``(channel_id, sequence, log_time, publish_time, data)``.

    Schemas and channels met on the way are added to ``scan`` when ``learn``. Parsing stops
    at the first incomplete record, and (in a cut chunk or a loose run) at the first record
    that is neither a message, a schema nor a channel. Returns the messages parsed and the
    error a malformed record raised (None if none did); the messages before it are complete.
    """
    out: list[tuple] = []
    append = out.append
    unpack_rec = RECORD_HEADER.unpack_from
    unpack_msg = RECORD_AND_MESSAGE_HEADER.unpack_from
    pos, end = 0, len(data)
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
        return out, exc
    return out, None

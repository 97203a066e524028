"""Damaged bags: a flipped byte costs the record it hits only, and says so in one line.

Bags are written by the project's own writer (finished, and unfinished: the file as a
killed writer leaves it), then single bytes are flipped at many offsets: record headers,
chunk headers, compressed payloads, CRCs, message indexes, metadata, summary and footer.
The ground truth (which chunk holds which messages) comes from the intact finished file
read by the ``mcap`` library, not by the scanner under test.
"""

from __future__ import annotations

import shutil
import struct
from pathlib import Path

import pytest
from mcap.reader import make_reader

from deap_bag import BagReader, BagWriter, bench_typestore
from deap_bag.mcap_scan import McapFile

STORE = bench_typestore()
F64 = STORE.types['std_msgs/msg/Float64']
T0 = 1_700_000_000_000_000_000
MS = 1_000_000
TOPICS = ('/x', '/y')
_REC = struct.Struct('<BQ')


def write_pair(root: Path, compression: str, ticks: int = 300) -> tuple[Path, Path]:
    """A finished bag and, beside it, the same bag as a killed writer leaves it (a copy
    taken after the last flush, before close: no summary, no footer, metadata.yaml as at
    open). Two Float64 topics at 1 kHz; a chunk every 50 ms."""
    fin = root / 'fin'
    w = BagWriter(fin, fsync=False, compression=compression, config={'controller': {'type': 'pid'}})
    for topic in TOPICS:
        w.add_topic(topic, 'std_msgs/msg/Float64')
    for i in range(ticks):
        for k, topic in enumerate(TOPICS):
            w.write(topic, STORE.serialize_cdr(F64(data=float(i)), 'std_msgs/msg/Float64'), T0 + i * MS + k)
    w.flush()
    unf = root / 'unf'
    unf.mkdir()
    shutil.copy(fin / 'metadata.yaml', unf / 'metadata.yaml')
    shutil.copy(fin / 'fin_0.mcap', unf / 'unf_0.mcap')
    w.close()
    text = (unf / 'metadata.yaml').read_text().replace('fin_0.mcap', 'unf_0.mcap')
    (unf / 'metadata.yaml').write_text(text)
    return fin, unf


def truth(fin: Path) -> tuple[list[tuple[str, int, bytes]], list[tuple[int, int, set]]]:
    """Every message of the intact bag, and (chunk offset, chunk end, its messages) per chunk."""
    with open(fin / 'fin_0.mcap', 'rb') as fh:
        reader = make_reader(fh)
        chunks = reader.get_summary().chunk_indexes
        messages = [(ch.topic, m.log_time, bytes(m.data)) for _, ch, m in reader.iter_messages()]
    per_chunk = []
    for c in chunks:
        held = {msg for msg in messages if c.message_start_time <= msg[1] <= c.message_end_time}
        per_chunk.append((c.chunk_start_offset, c.chunk_start_offset + c.chunk_length, held))
    return messages, per_chunk


def records(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, end, opcode) of each top-level record of an intact file."""
    out, pos = [], 8
    while pos + 9 <= len(data):
        op, length = _REC.unpack_from(data, pos)
        out.append((pos, pos + 9 + length, op))
        pos += 9 + length
        if op == 0x02:
            break
    return out


def flip_offsets(data: bytes) -> list[int]:
    """Offsets to flip: the magic, every record's opcode, length and first body bytes, its
    middle and last byte; every header byte of the second chunk (times, sizes, CRC,
    compression, data length); the footer and closing magic."""
    offsets = {0, 3, 7}
    recs = records(data)
    for pos, end, _op in recs:
        offsets.update({pos, pos + 1, pos + 8, pos + 9, pos + 10, (pos + end) // 2, end - 1})
    chunks = [r for r in recs if r[2] == 0x06]
    if len(chunks) > 1:
        pos = chunks[1][0]
        offsets.update(range(pos, pos + 9 + 40 + 8))
    offsets.update(range(len(data) - 8 - 29, len(data)))  # footer record and magic
    return sorted(o for o in offsets if o < len(data))


def read_damaged(bag: Path, mcap_name: str, data: bytes, offset: int, mask: int, work: Path):
    work.mkdir(exist_ok=True)
    shutil.copy(bag / 'metadata.yaml', work / 'metadata.yaml')
    flipped = bytearray(data)
    flipped[offset] ^= mask
    (work / mcap_name).write_bytes(bytes(flipped))
    with BagReader(work) as r:
        lines = r.verify()
        got = [(m.topic, m.log_time_ns, bytes(m.data)) for m in r.iter_raw()]
        return got, lines, r.lost_message_count


@pytest.mark.parametrize('compression', ['none', 'zstd', 'lz4'])
@pytest.mark.parametrize('finished', [True, False], ids=['finished', 'unfinished'])
def test_a_flipped_byte_costs_its_chunk_only(tmp_path, compression, finished):
    fin, unf = write_pair(tmp_path, compression)
    messages, chunks = truth(fin)
    assert len(messages) == 600 and len(chunks) == 6
    bag = fin if finished else unf
    name = 'fin_0.mcap' if finished else 'unf_0.mcap'
    data = (bag / name).read_bytes()
    work = tmp_path / 'work'
    lost_chunks = set()
    offsets = flip_offsets(data)
    assert len(offsets) > 100
    for i, offset in enumerate(offsets):
        mask = 0xFF if i % 2 else 1 << (offset % 8)  # all bits, or a single bit
        got, lines, lost = read_damaged(bag, name, data, offset, mask, work)
        where = f'byte {offset} ^ 0x{mask:02x}'
        assert len(got) == len(set(got)), where  # no message twice
        assert [t for _, t, _ in got] == sorted(t for _, t, _ in got), where
        assert set(got) <= set(messages), where  # nothing damaged is handed out
        missing = set(messages) - set(got)
        hit = next(((start, held) for start, end, held in chunks if start <= offset < end), None)
        if hit is None:
            assert not missing, where  # outside the chunks no message is lost
            continue
        start, held = hit
        assert missing <= held, where  # every other chunk is read
        assert lost == len(missing), (where, lines)  # the count of lost messages is right
        if missing:
            lost_chunks.add(start)
            times = sorted(t for _, t, _ in missing)
            line = next(line for line in lines if f'byte {start}:' in line)
            assert str(work / name) in line
            assert f'lost {len(missing)} messages received {(times[0] - T0) * 1e-9:.3f} to ' \
                   f'{(times[-1] - T0) * 1e-9:.3f} s into the bag' in line, line
    assert len(lost_chunks) == 6  # each chunk was hit somewhere that costs it


def test_a_chunk_failing_its_crc_in_a_finished_bag_is_skipped_and_counted(tmp_path):
    fin, _ = write_pair(tmp_path, 'zstd', ticks=2000)
    messages, chunks = truth(fin)
    start, end, held = chunks[7]
    data = bytearray((fin / 'fin_0.mcap').read_bytes())
    data[end - 10] ^= 0x55  # in the compressed records
    (fin / 'fin_0.mcap').write_bytes(bytes(data))
    with BagReader(fin) as r:
        assert r.complete and r.message_count == 4000  # the summary's count, before reading
        got = [(m.topic, m.log_time_ns, bytes(m.data)) for m in r.iter_raw()]
        lines = r.damage_lines()
        assert r.message_count == 4000 - len(held) and r.lost_message_count == len(held)
        assert sum(t.message_count for t in r.topics.values()) == len(got)
    assert set(got) == set(messages) - held
    assert len(lines) == 1 and f'byte {start}: chunk' in lines[0] and 'lost' in lines[0]


def test_an_unfinished_bag_reads_past_a_bad_chunk(tmp_path):
    _, unf = write_pair(tmp_path, 'none', ticks=1000)
    with BagReader(unf) as r:
        segs = r.scans[0].segments
        intact = r.message_count
    seg = segs[3]
    data = bytearray((unf / 'unf_0.mcap').read_bytes())
    data[seg.data_start + 200] ^= 0x01
    (unf / 'unf_0.mcap').write_bytes(bytes(data))
    with BagReader(unf) as r:
        assert not r.complete
        lost = r.lost_message_count
        assert lost and r.message_count == intact - lost  # read to the end, not to the bad chunk
        assert len(list(r.iter_raw())) == intact - lost
        assert [line.split(': ', 2)[1] for line in r.damage_lines()] == [f'byte {seg.offset}']


def test_channels_lost_with_the_first_chunk_come_back_from_metadata_yaml(tmp_path):
    # The writer puts the Schema and Channel records into the first chunk; an unfinished
    # file has no summary repeating them.
    _, unf = write_pair(tmp_path, 'none')
    with BagReader(unf) as r:
        first = r.scans[0].segments[0]
        every = [(m.topic, m.log_time_ns) for m in r.iter_raw()]
    data = bytearray((unf / 'unf_0.mcap').read_bytes())
    data[first.data_start + 30] ^= 0x08  # inside the Schema record
    (unf / 'unf_0.mcap').write_bytes(bytes(data))
    with BagReader(unf) as r:
        assert sorted(r.topics) == list(TOPICS)
        assert r.topics['/x'].msgtype == 'std_msgs/msg/Float64'
        assert any('rebuilt from metadata.yaml' in w for w in r.warnings)
        got = [(m.topic, m.log_time_ns) for m in r.iter_raw()]
        assert [m.msg.data for m in r.iter_messages(['/x'])][:1] == [float(first.end_ns - T0) // MS + 1]
    assert got == [m for m in every if m[1] > first.end_ns]
    # without metadata.yaml the messages cannot be attributed: counted as lost
    (unf / 'metadata.yaml').unlink()
    with BagReader(unf) as r:
        assert r.topics == {}
        assert r.lost_message_count == len(every)
        assert any('defined only in a damaged chunk' in line for line in r.damage_lines())


def test_a_damaged_summary_is_ignored_and_the_data_section_read(tmp_path):
    fin, _ = write_pair(tmp_path, 'none')
    data = bytearray((fin / 'fin_0.mcap').read_bytes())
    with McapFile(fin / 'fin_0.mcap') as mc:
        summary = mc.scan.data_end_record + 13
    stats_count = data.find(struct.pack('<Q', 600), summary)  # the Statistics message count
    data[stats_count] ^= 0x01  # a count that still parses: only the CRC tells
    (fin / 'fin_0.mcap').write_bytes(bytes(data))
    with BagReader(fin) as r:
        assert r.message_count == 600 and r.complete
        assert 'summary fails its CRC check' in r.damage_lines()[0]


def test_a_changed_metadata_record_fails_the_data_section_crc(tmp_path):
    fin, _ = write_pair(tmp_path, 'none')
    data = bytearray((fin / 'fin_0.mcap').read_bytes())
    at = data.find(b'"pid"')
    data[at + 1] ^= 0x02  # "pid" -> "rid": still valid text
    (fin / 'fin_0.mcap').write_bytes(bytes(data))
    with BagReader(fin) as r:
        lines = r.verify()
        assert r.config == {'controller': {'type': 'rid'}}
    assert len(lines) == 1 and 'data section fails its CRC check' in lines[0] and 'no message lost' in lines[0]


def test_a_damaged_magic_byte_is_tolerated_but_not_a_foreign_file(tmp_path):
    fin, _ = write_pair(tmp_path, 'none')
    data = bytearray((fin / 'fin_0.mcap').read_bytes())
    data[1] ^= 0x20
    (fin / 'fin_0.mcap').write_bytes(bytes(data))
    with BagReader(fin) as r:
        assert r.message_count == 600 and 'magic is damaged' in r.verify()[0]
    (fin / 'fin_0.mcap').write_bytes(b'PK\x03\x04' + bytes(data[4:]))
    with pytest.raises(ValueError, match='bad magic'):
        BagReader(fin)

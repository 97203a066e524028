"""The serial load-cell backend against the fake board on a real pseudo-terminal.

No mocks: bytes go through a pty. Tests wait on the backend's condition
(re-checked after every chunk it reads), never on bare sleeps.
"""

import math
import threading
import time

import pytest

from deap_driver.backends import BackendError, Sample
from deap_driver.backends.serial_link import SerialLink
from deap_driver.backends.serial_load_cell import BoardClock, SerialLoadCell, SerialLoadCellSettings
from deap_driver.fake_board import FakeLoadCell
from deap_driver.load_cell_logic import LoadCellLogic
from deap_driver.protocol import LoadCellStreamDecoder, Reject, format_load_cell_line

#: the fake board's threads share this process: no full collection may stop them (conftest)
pytestmark = pytest.mark.usefixtures('frozen_heap')

TIMEOUT_S = 5.0
# Volts per count at the bridge with the defaults: (2.5 V / 2^23) / 128.
V_PER_COUNT = 2.5 / 8388608 / 128


@pytest.fixture
def board(tmp_path):
    fake = FakeLoadCell(str(tmp_path / 'load_cell'))
    yield fake
    fake.close()


#: Most tests here write lines of board times 1 ms apart far faster than 1 ms apart (a board
#: whose clock runs ahead of the host's), which the stamp mapping would rightly take for
#: stamps after their arrival (BoardClock): they give it a second of tolerance. The tests of
#: that check stream in real time with the default.
WRITTEN_AT_ONCE_TOLERANCE_S = 1.0


def open_backend(board, **kwargs):
    kwargs.setdefault('reconnect_interval_s', 0.02)
    kwargs.setdefault('stamp_tolerance_s', WRITTEN_AT_ONCE_TOLERANCE_S)
    backend = SerialLoadCell(SerialLoadCellSettings(port=board.port.host_path, **kwargs))
    board.write_raw(b'\n')  # the first LF after connecting ends the discarded partial line
    return backend


@pytest.fixture
def backend(board):
    lc = open_backend(board)
    yield lc
    lc.close()


def wait_samples(lc, n):
    assert lc.wait_until(lambda: lc.stats()['samples'] >= n, TIMEOUT_S), lc.stats()


def wait_rejected(lc, n):
    assert lc.wait_until(lambda: lc.rejected_total >= n, TIMEOUT_S), lc.stats()


def test_samples_arrive_converted_and_stamped(board, backend):
    for k, counts in enumerate([0, 1000, -1000, 8388607, -8388608]):
        board.write_sample(1000 * (k + 1), counts)
    wait_samples(backend, 5)
    got = backend.read_available()
    assert [s.signal_v for s in got] == pytest.approx(
        [0.0, 1000 * V_PER_COUNT, -1000 * V_PER_COUNT, 8388607 * V_PER_COUNT,
         -8388608 * V_PER_COUNT], rel=1e-12)
    assert 8388607 * V_PER_COUNT == pytest.approx(0.01953125, rel=1e-6)   # 2.5 V / 128
    assert all(isinstance(s, Sample) for s in got)
    diffs = [b.stamp_s - a.stamp_s for a, b in zip(got, got[1:])]
    # Board spacing (1 ms) within a chunk; between chunks the offset may fall by
    # at most half the board step, or grow by the 100 ppm drift allowance over at most
    # the 5 ms of board time written (BoardClock).
    assert all(0.5e-3 - 1e-9 <= d <= 1e-3 + 100e-6 * 5e-3 + 1e-9 for d in diffs), diffs
    assert backend.read_available() == []
    assert backend.rejected_total == 0
    assert backend.connected


def test_line_split_across_reads(board, backend):
    line = format_load_cell_line(5000, 1234)
    board.write_raw(line[:3])
    assert backend.wait_until(lambda: backend.stats()['bytes_in'] >= 4, TIMEOUT_S)
    assert backend.read_available() == []
    board.write_raw(line[3:])
    wait_samples(backend, 1)
    assert [s.signal_v for s in backend.read_available()] == pytest.approx([1234 * V_PER_COUNT])


def test_garbage_truncated_out_of_order_and_too_long_are_counted_and_skipped(board, backend):
    board.write_sample(1000, 11)
    board.write_raw(board.fault_bytes('garbage', 2000, 22))
    board.write_sample(3000, 33)
    board.write_raw(board.fault_bytes('truncated', 4000, 44))   # b'400', no LF
    board.write_sample(5000, 55)
    board.write_raw(board.fault_bytes('out_of_order', 6000, 66))
    board.write_sample(7000, 77)
    board.write_raw(board.fault_bytes('too_long', 8000, 88))
    board.write_raw(b'\xc3\xa9\xc3\xa9,1\n')                  # non-ASCII
    board.write_sample(9000, 99)
    wait_samples(backend, 4)
    wait_rejected(backend, 5)
    counts = [round(s.signal_v / V_PER_COUNT) for s in backend.read_available()]
    assert counts == [11, 33, 77, 99]
    # garbage and the two-byte UTF-8 line: non_ascii; '400' + '5000,55' fused into
    # '4005000,55', 4 s after 3000 us: time_jump; the stamp 6000 - 5000 = 1000 us, not
    # after 3000 us: out_of_order.
    assert backend.rejected == {'non_ascii': 2, 'time_jump': 1, 'out_of_order': 1,
                                'too_long': 1}
    assert backend.rejected_total == 5


def test_no_sample_is_ever_non_finite_under_random_bytes(board, backend):
    import random
    rng = random.Random(3)
    for k in range(200):
        if k % 3 == 0:
            board.write_raw(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 40))))
        board.write_sample(1000 * (k + 1), rng.randrange(-8388608, 8388608))
    board.write_raw(b'\n')
    board.write_sample(10_000_000, 5)
    assert backend.wait_until(
        lambda: backend.stats()['bytes_in'] >= board.port.bytes_written - 1, TIMEOUT_S)
    got = backend.read_available()
    assert len(got) > 100
    assert all(math.isfinite(s.signal_v) and math.isfinite(s.stamp_s) for s in got)
    assert all(b.stamp_s > a.stamp_s for a, b in zip(got, got[1:]))
    assert all(abs(s.signal_v) <= 8388608 * V_PER_COUNT for s in got)


def test_unplug_reports_disconnected_then_reconnects(board, backend):
    board.write_sample(1000, 1)
    wait_samples(backend, 1)
    backend.read_available()
    board.write_raw(b'2000,')                       # cut off by the unplug
    assert backend.wait_until(lambda: backend.stats()['bytes_in'] >= 13, TIMEOUT_S)
    board.port.unplug()
    assert backend.wait_until(lambda: not backend.connected, TIMEOUT_S)
    assert backend.read_available() == []
    stats = backend.stats()
    assert stats['disconnects'] == 1 and stats['rejected_truncated'] == 1
    assert stats['last_error']
    # The driver's logic sees no sample and reports stale.
    logic = LoadCellLogic()
    assert logic.is_stale(time.monotonic())
    board.port.replug()                              # new pty behind the same symlink
    assert backend.wait_until(lambda: backend.connected, TIMEOUT_S)
    assert backend.stats()['connects'] == 2
    board.write_raw(b'\n')
    board.write_sample(10, 7)                        # a restarted board: time from 0 again
    wait_samples(backend, 2)
    assert [round(s.signal_v / V_PER_COUNT) for s in backend.read_available()] == [7]


def test_the_link_reports_a_drop_only_after_counting_it(board):
    """``connected`` turns False only after the drop is counted and ``on_disconnect``
    ran, so a reader woken by the change never sees the counters of before."""
    in_callback, release = threading.Event(), threading.Event()
    during = {}

    def on_disconnect(reason):
        during.update(connected=link.connected, disconnects=link.disconnects, reason=reason)
        in_callback.set()
        release.wait(TIMEOUT_S)

    link = SerialLink(board.port.host_path, baudrate=115200, on_data=lambda data, t: None,
                      on_disconnect=on_disconnect, reconnect_interval_s=60.0)
    link.start()
    try:
        assert link.connected and link.connects == 1
        board.port.unplug()
        assert in_callback.wait(TIMEOUT_S)
        assert during['connected'] and during['disconnects'] == 1
        assert during['reason'].startswith('read failed')
        assert link.connected            # still, while on_disconnect runs
        assert link.write(b'x\n') is False and link.write_failures == 1   # the port is gone
        release.set()
        assert link.wait_until(lambda: not link.connected, TIMEOUT_S)
        assert link.disconnects == 1   # (last_error: by now perhaps the first reopen's)
    finally:
        release.set()
        link.close()
    assert not link.connected


def test_missing_port_fails_at_start(tmp_path):
    with pytest.raises(BackendError, match='cannot open'):
        SerialLoadCell(SerialLoadCellSettings(port=str(tmp_path / 'nothing')))


def test_on_samples_runs_after_each_chunk_that_queued_samples_and_only_then(board):
    calls = []
    lc = SerialLoadCell(SerialLoadCellSettings(port=board.port.host_path,
                                               stamp_tolerance_s=WRITTEN_AT_ONCE_TOLERANCE_S),
                        on_samples=lambda: calls.append(lc.stats()['samples']))
    try:
        board.write_raw(b'\n')
        board.write_raw(b'garbage\n')
        wait_rejected(lc, 1)
        assert calls == []   # a chunk with no sample in it hands nothing over
        board.write_sample(1000, 5)
        wait_samples(lc, 1)
        assert lc.wait_until(lambda: len(calls) >= 1, TIMEOUT_S)
        assert calls[0] == 1   # called once the sample is queued: read_available() has it
        assert [round(s.signal_v / V_PER_COUNT) for s in lc.read_available()] == [5]
    finally:
        lc.close()


def test_queue_overflow_keeps_newest(board):
    lc = open_backend(board, queue_size=3)
    try:
        board.write_raw(b''.join(format_load_cell_line(1000 * (k + 1), k) for k in range(10)))
        wait_samples(lc, 10)
        assert [round(s.signal_v / V_PER_COUNT) for s in lc.read_available()] == [7, 8, 9]
        assert lc.stats()['queue_overflow'] == 7
    finally:
        lc.close()


def test_required_checksum(tmp_path):
    fake = FakeLoadCell(str(tmp_path / 'lc'), with_checksum=True)
    lc = SerialLoadCell(SerialLoadCellSettings(port=fake.port.host_path, require_checksum=True,
                                               stamp_tolerance_s=WRITTEN_AT_ONCE_TOLERANCE_S))
    try:
        fake.write_raw(b'\n')
        fake.write_sample(1000, 5)
        fake.write_sample(2000, 6, with_checksum=False)
        fake.write_raw(b'3000,7*00\n')
        fake.write_sample(4000, 8)
        wait_samples(lc, 2)
        wait_rejected(lc, 2)
        assert [round(s.signal_v / V_PER_COUNT) for s in lc.read_available()] == [5, 8]
        assert lc.rejected == {'missing_checksum': 1, 'bad_checksum': 1}
    finally:
        lc.close()
        fake.close()


def test_live_conversion_change(board, backend):
    backend.reconfigure(SerialLoadCellSettings(port=board.port.host_path, adc_gain=64.0))
    board.write_sample(1000, 1000)
    wait_samples(backend, 1)
    assert backend.read_available()[0].signal_v == pytest.approx(1000 * 2.5 / 8388608 / 64)


def test_streaming_with_faults_end_to_end_through_the_logic(board, backend):
    # 1 kHz stream of 2.0 N with every fault kind injected; the logic yields
    # only finite forces equal to 2.0 N (within one count).
    board.start_streaming(1000.0, lambda t: 2.0,
                          fault_every={'garbage': 50, 'out_of_order': 70, 'truncated': 90})
    wait_samples(backend, 300)
    board.stop_streaming()
    logic = LoadCellLogic()
    readings = [logic.process(s.stamp_s, s.signal_v) for s in backend.read_available()]
    assert len(readings) >= 300 and all(r is not None for r in readings)
    one_count_n = V_PER_COUNT / (3.0e-3 / 22.24)
    assert all(abs(r.force_n - 2.0) <= one_count_n for r in readings)
    rejected = backend.rejected
    assert rejected.get('out_of_order', 0) >= 1 and rejected.get('malformed', 0) >= 1
    assert logic.counters.dropped == 0


def test_close_is_idempotent_and_prompt(board):
    lc = open_backend(board)
    t0 = time.monotonic()
    lc.close()
    lc.close()
    assert time.monotonic() - t0 < 1.0
    assert not lc.connected


# ------------------------------------------------ stamps a bad line cannot poison
# The decoder, the board clock and the logic as the backend and the node chain them, without
# a port: a 1 kHz board read in chunks of two lines, each chunk 0.3 ms after its last sample.
def _run_stream(t_us_of, n=2000, **clock_kwargs):
    """(board times accepted by the logic, their host stamps, decoder, clock, logic)."""
    decoder = LoadCellStreamDecoder()
    decoder.feed(b'\n')                     # ends the partial line discarded at connecting
    clock = BoardClock(**clock_kwargs)
    logic = LoadCellLogic()
    board_us, stamps = [], []
    for j in range(0, n, 2):
        received_s = 100.0 + (j + 1) * 1e-3 + 0.3e-3
        raw = decoder.feed(b''.join(format_load_cell_line(t_us_of(k), 5) for k in (j, j + 1)))
        for item, stamp_s in zip(raw, clock.map_chunk([r.t_us * 1e-6 for r in raw], received_s)):
            if stamp_s is not None and logic.process(stamp_s, 0.0, received_s) is not None:
                board_us.append(item.t_us)
                stamps.append(stamp_s)
    return board_us, stamps, decoder, clock, logic


def _largest_gap_s(stamps):
    return max(b - a for a, b in zip(stamps, stamps[1:]))


def test_a_line_stamped_0_9_s_ahead_costs_five_samples_and_moves_nothing():
    # sample 1000's t_us corrupted to 0.9 s ahead: the decoder takes it (within max_gap_s) and
    # rejects the next four as not after it, then re-takes its time base (resync_lines 5)
    board_us, stamps, decoder, clock, logic = _run_stream(
        lambda k: 1000 * k + 1 + (900_000 if k == 1000 else 0))
    assert clock.outliers == 1 and clock.relocks == 0
    assert decoder.rejected[Reject.OUT_OF_ORDER] == 4 and decoder.resyncs == 1
    assert logic.counters.dropped == 0           # (before: 895 dropped as not after it)
    assert len(board_us) == 2000 - 5
    assert all(b > a for a, b in zip(board_us, board_us[1:]))   # the bad one not among them
    assert not set(range(1_000_001, 1_005_001, 1000)) & set(board_us)
    # the five lost samples are the only gap, and the mapping kept its offset
    assert _largest_gap_s(stamps) == pytest.approx(6e-3, abs=1e-9)
    # (host minus board time: the 0.3 ms latency of every chunk, less the board's 1 us)
    assert stamps[-1] - board_us[-1] * 1e-6 == pytest.approx(100.000299, abs=1e-9)


def test_a_stamp_ahead_is_dropped_and_the_next_sample_mapped_as_before():
    c = BoardClock(drift_ppm=0.0)
    assert c.map_chunk([0.000, 0.001], 10.001) == pytest.approx([10.0, 10.001])
    assert c.map_chunk([0.002, 0.9], 10.002) == [pytest.approx(10.002), None]
    assert c.offset_s == pytest.approx(10.0) and c.outliers == 1
    assert c.map_chunk([0.003], 10.0031) == pytest.approx([10.003])
    # an outlier between good samples never adds up to a re-lock
    for k in range(20):
        assert c.to_host(1.0 + k * 1e-3, 10.004 + k * 2e-3) is None
        assert c.to_host(0.0041 + k * 2e-3, 10.0042 + k * 2e-3) is not None
    assert c.relocks == 0 and c.outliers == 21


def test_a_board_clock_that_restarts_is_relocked_after_consistent_samples():
    # the board restarts at sample 1000: t_us from 7 us again
    board_us, stamps, decoder, clock, logic = _run_stream(
        lambda k: 1000 * k + 1 if k < 1000 else 1000 * (k - 1000) + 7)
    assert decoder.resyncs == 1 and clock.relocks == 1
    assert clock.outliers == clock_relock_default() - 1
    assert logic.counters.dropped == 0
    # lost: the decoder's four and the clock's four before the one that re-locks it
    assert len(board_us) == 2000 - 4 - 4
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    assert _largest_gap_s(stamps) == pytest.approx(9e-3, abs=1e-6)
    assert stamps[-1] == pytest.approx(100.0 + 1999e-3 + 0.3e-3, abs=1e-6)


def test_a_board_clock_that_jumps_ahead_is_relocked_not_dropped_for_ever():
    # t_us jumps 0.5 s ahead at sample 1000 (less than max_gap_s: the decoder takes it)
    board_us, stamps, decoder, clock, logic = _run_stream(
        lambda k: 1000 * k + 1 + (500_000 if k >= 1000 else 0))
    assert decoder.resyncs == 0 and clock.relocks == 1 and clock.outliers == 4
    assert len(board_us) == 2000 - 4 and logic.counters.dropped == 0
    assert _largest_gap_s(stamps) == pytest.approx(5e-3, abs=1e-6)
    assert stamps[-1] == pytest.approx(100.0 + 1999e-3 + 0.3e-3, abs=1e-6)


def test_a_late_first_chunk_is_relocked_with_stamps_still_increasing():
    c = BoardClock(drift_ppm=0.0)
    c.map_chunk([0.000, 0.001], 10.051)          # 50 ms late: offset 10.05, too high
    out = [c.to_host(0.002 + k * 1e-3, 10.0021 + k * 1e-3) for k in range(10)]
    assert out[:4] == [None] * 4 and c.relocks == 1
    got = [10.051] + [s for s in out if s is not None]
    assert all(b > a for a, b in zip(got, got[1:]))
    # it falls by half of each board step until it is the latency seen (0.1 ms)
    for k in range(10, 200):
        last = c.to_host(0.002 + k * 1e-3, 10.0021 + k * 1e-3)
    assert last == pytest.approx(10.0021 + 199e-3, abs=1e-9)


def test_board_clock_settings_are_checked():
    with pytest.raises(ValueError, match='tolerance_s'):
        BoardClock(tolerance_s=0.0)
    with pytest.raises(ValueError, match='relock_samples'):
        BoardClock(relock_samples=0)


def clock_relock_default():
    return SerialLoadCellSettings().clock_relock_samples


def test_a_bad_line_in_a_live_stream_is_counted_and_costs_at_most_5_ms(board):
    """The fake board streams 1 kHz in real time; one line 0.9 s ahead is written among
    its lines. The backend drops it (stamp_outliers), and the logic -- the node's -- sees
    every other sample but the decoder's four, never stale."""
    lc = open_backend(board, stamp_tolerance_s=SerialLoadCellSettings().stamp_tolerance_s)
    logic = LoadCellLogic()
    got = []

    def take() -> None:
        for s in lc.read_available():
            reading = logic.process(s.stamp_s, s.signal_v, time.monotonic())
            if reading is not None:
                got.append(reading.stamp_s)

    try:
        board.start_streaming(1000.0, lambda t: 2.0)
        assert lc.wait_until(lambda: lc.stats()['samples'] >= 300, TIMEOUT_S), lc.stats()
        take()
        ahead_us = (board.lines_sent + 900) * 1000 + 1       # 0.9 s after the board's time
        board.write_raw(format_load_cell_line(ahead_us, 1))
        sent = board.lines_sent
        assert lc.wait_until(lambda: lc.stats()['samples'] >= sent + 300, TIMEOUT_S), lc.stats()
        board.stop_streaming()
        take()
    finally:
        lc.close()
    stats = lc.stats()
    assert stats['stamp_outliers'] == 1 and stats['clock_relocks'] == 0, stats
    assert stats['rejected_out_of_order'] == 4 and stats['resyncs'] == 1, stats
    assert logic.counters.dropped == 0 and logic.counters.stale == 0
    # the bad line's slot and the decoder's four: 6 ms between two stamps (the offset may
    # have followed the latency by at most half a step meanwhile)
    assert _largest_gap_s(got) < 6.5e-3, sorted(b - a for a, b in zip(got, got[1:]))[-3:]

"""The serial load-cell backend against the fake board on a real pseudo-terminal.

No mocks: bytes go through a pty. Tests wait on the backend's condition
(re-checked after every chunk it reads), never on bare sleeps.
"""

import math
import time

import pytest

from deap_driver.backends import BackendError, Sample
from deap_driver.backends.serial_load_cell import SerialLoadCell, SerialLoadCellSettings
from deap_driver.fake_board import FakeLoadCell
from deap_driver.load_cell_logic import LoadCellLogic
from deap_driver.protocol import format_load_cell_line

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


def open_backend(board, **kwargs):
    kwargs.setdefault('reconnect_interval_s', 0.02)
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


def test_missing_port_fails_at_start(tmp_path):
    with pytest.raises(BackendError, match='cannot open'):
        SerialLoadCell(SerialLoadCellSettings(port=str(tmp_path / 'nothing')))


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
    lc = SerialLoadCell(SerialLoadCellSettings(port=fake.port.host_path, require_checksum=True))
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

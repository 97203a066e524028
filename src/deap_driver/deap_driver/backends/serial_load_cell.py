"""Load-cell backend for the acquisition board over a serial port (pyserial, no rclpy).

The board streams ``t_us,raw_counts`` lines (see `deap_driver.protocol`). A
reader thread (:class:`~deap_driver.backends.serial_link.SerialLink`)
decodes them as they arrive and queues :class:`~deap_driver.backends.base.Sample`
items, then calls ``on_samples`` (the node hands the drain to its executor there);
the node drains the queue with :meth:`SerialLoadCell.read_available`, which
never blocks. Bad lines are counted
by reason and never reach the node. When the device goes away the backend
reports ``connected = False``, keeps trying to reopen the port, and the
driver sees no samples (so it reports stale data).

Sample stamps are on the host's monotonic clock (the ``clock`` argument,
``time.monotonic`` by default): the board's ``t_us`` plus an offset that
follows the lower envelope of ``received - board time`` (:class:`BoardClock`),
so the spacing of the board's stamps is kept (the low-pass uses it) while
the stamps stay within the smallest transport latency of the receive time.
A line the decoder accepts but whose ``t_us`` that mapping puts after its
receive time by more than ``stamp_tolerance_s`` (a corrupted stamp) is
dropped, counted in ``stamp_outliers``, and leaves the mapping as it was;
``clock_relock_samples`` such samples in a row that agree among themselves
(the board clock jumped) re-take the mapping from them (``clock_relocks``).
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from deap_common.params import param_specs, setting, validate_settings
from deap_driver.backends.base import LoadCellBackend, Sample
from deap_driver.backends.serial_link import SerialLink
from deap_driver.protocol import DEFAULT_BAUDRATE, LoadCellStreamDecoder


@dataclass(frozen=True)
class SerialLoadCellSettings:
    """Tunables of the serial load-cell backend (ROS parameters ``serial.*`` of ``load_cell``)."""

    port: str = setting(
        '/dev/ttyACM0', 'Serial port of the load-cell link: a device path or a pyserial URL',
        read_only=True)
    baudrate: int = setting(DEFAULT_BAUDRATE, 'Baud rate (8N1, no flow control)', 'baud',
                            min=1200, max=12_000_000, read_only=True)
    volts_per_count: float = setting(
        2.5 / 2 ** 23, 'ADC least-significant bit at the ADC input (Vref / 2^(bits-1))', 'V',
        min=1e-15, max=1.0)
    adc_gain: float = setting(
        128.0, 'Gain between the bridge and the ADC input; '
        'signal_v = counts*volts_per_count/adc_gain',
        'V/V', min=1e-3, max=1e6)
    adc_bits: int = setting(24, 'ADC resolution; counts outside +-2^(bits-1) are rejected', 'bit',
                            min=2, max=32, read_only=True)
    require_checksum: bool = setting(
        False, 'Reject lines without a valid *HH checksum', read_only=True)
    max_gap_s: float = setting(
        1.0, 'A stamp more than this after the previous one is rejected as a time jump', 's',
        min=1e-4, max=3600.0, read_only=True)
    resync_lines: int = setting(
        5, 'Consecutive consistent rejected lines after which the time base is re-taken',
        'lines', min=1, max=10000, read_only=True)
    reconnect_interval_s: float = setting(
        0.5, 'Period of the attempts to reopen a lost port', 's', min=0.01, max=60.0,
        read_only=True)
    read_coalesce_s: float = setting(
        0.0, 'After each received chunk the reader waits this long before reading again '
        '(bounds wake-ups to 1/this; adds at most this latency); 0 = read every chunk at once',
        's', min=0.0, max=0.1, read_only=True)
    queue_size: int = setting(
        10000, 'Samples held for the node between two polls; older ones are dropped',
        'samples', min=1, max=10_000_000, read_only=True)
    clock_drift_ppm: float = setting(
        100.0, 'Largest drift of the board clock against the host clock assumed by the '
        'stamp mapping', 'ppm', min=0.0, max=100000.0, read_only=True)
    stamp_tolerance_s: float = setting(
        0.002, 'A sample the stamp mapping puts more than this after its receive time '
        '(a corrupted t_us) is dropped and counted in stamp_outliers', 's',
        min=1e-5, max=3600.0, read_only=True)
    clock_relock_samples: int = setting(
        5, 'Consecutive samples agreeing among themselves but not with the stamp mapping '
        '(the board clock jumped) after which the mapping is taken from them', 'samples',
        min=1, max=100000, read_only=True)

    def __post_init__(self) -> None:
        validate_settings(self)
        if not self.port:
            raise ValueError('port must not be empty')


SERIAL_LOAD_CELL_PARAMS = param_specs(SerialLoadCellSettings)


class _Estimate:
    """One estimate of host minus board time: the lower envelope of ``received - board time``.

    Fed board times in order: :meth:`fits` says whether one agrees with it (after the
    last one, and not put after its chunk's receive time by more than the tolerance),
    :meth:`add` takes it, :meth:`commit` folds the chunk's last one in at the chunk's
    receive time. Before its first commit it has no envelope, and any later board time
    fits.
    """

    __slots__ = ('floor_s', 'last_s', 'previous_s', 'committed_s', 'pending_s', 'count')

    def __init__(self) -> None:
        self.floor_s: float | None = None    #: host minus board time after the last commit [s]
        self.last_s = -math.inf              #: the last board time added [s]
        self.previous_s = -math.inf          #: the board time added before it [s]
        self.committed_s = -math.inf         #: the board time of the last commit [s]
        self.pending_s: float | None = None  #: the last board time added since then [s]
        self.count = 0                       #: board times added

    def fits(self, board_s: float, received_s: float, drift: float, tolerance_s: float) -> bool:
        if board_s <= self.last_s:
            return False
        if self.floor_s is None:
            return True
        return (board_s + self.floor_s - received_s
                <= tolerance_s + drift * (board_s - self.committed_s))

    def add(self, board_s: float) -> None:
        self.previous_s, self.last_s = self.last_s, board_s
        self.pending_s = board_s
        self.count += 1

    def commit(self, received_s: float, drift: float) -> None:
        last = self.pending_s
        if last is None:
            return
        candidate = received_s - last
        self.floor_s = (candidate if self.floor_s is None
                        else min(self.floor_s + drift * (last - self.committed_s), candidate))
        self.committed_s = last
        self.pending_s = None


class BoardClock:
    """Maps board time to host time through an offset on the lower envelope of latency.

    The estimate of host minus board time follows, per chunk,
    ``floor = min(floor + drift * dt_board, received - last_board_time)``: the
    smallest latency seen (the last sample of a chunk can not have been
    received before it was taken), allowed to grow by the assumed clock drift
    so that a slow board clock is followed too. The samples of one chunk share
    one offset, so their host stamps keep the board's spacing exactly. The
    offset is the estimate, except that it falls by at most
    ``max_fall_fraction`` of the board time since the previous sample, so
    that the host stamps strictly increase.

    A sample the estimate can not explain -- a board time not after the
    previous one, or one the estimate puts more than ``tolerance_s`` (plus the
    drift allowance) after its chunk was received, i.e. taken after it
    arrived, as a line with a corrupted ``t_us`` -- is an outlier: it gets no
    stamp (``None``), is counted in :attr:`outliers`, and moves nothing. The
    outliers in a row that agree among themselves form a candidate estimate
    of their own; when ``relock_samples`` of them do (the board's clock did
    jump: it restarted or wrapped; or the first chunk came late and the
    estimate is too high), the candidate becomes the estimate (counted in
    :attr:`relocks`) and the sample that completed it is stamped.
    """

    def __init__(self, drift_ppm: float = 100.0, max_fall_fraction: float = 0.5, *,
                 tolerance_s: float = 0.002, relock_samples: int = 5) -> None:
        if drift_ppm < 0.0:
            raise ValueError(f'drift_ppm must be >= 0, got {drift_ppm}')
        if not 0.0 < max_fall_fraction < 1.0:
            raise ValueError(f'max_fall_fraction must be in (0, 1), got {max_fall_fraction}')
        if not tolerance_s > 0.0:
            raise ValueError(f'tolerance_s must be > 0, got {tolerance_s}')
        if relock_samples < 1:
            raise ValueError(f'relock_samples must be >= 1, got {relock_samples}')
        self._drift = drift_ppm * 1e-6
        self._max_fall = max_fall_fraction
        self._tolerance_s = tolerance_s
        self._relock_samples = relock_samples
        self._estimate = _Estimate()
        self._candidate: _Estimate | None = None
        self._offset_s: float | None = None
        self._last_host_s = -math.inf
        self.outliers = 0  #: samples given no stamp: the estimate could not explain them
        self.relocks = 0   #: times a candidate estimate replaced the estimate

    @property
    def offset_s(self) -> float | None:
        """Host time minus board time in use [s] (``None`` before the first chunk)."""
        return self._offset_s

    def reset(self) -> None:
        """Forget the estimate (a reconnection): the next chunk starts a new one."""
        self._estimate = _Estimate()
        self._candidate = None
        self._offset_s = None

    def map_chunk(self, board_s: list[float], received_s: float) -> list[float | None]:
        """Host stamps [s] of the board times of one chunk received at ``received_s``;
        ``None`` for an outlier (class docstring)."""
        drift, tolerance = self._drift, self._tolerance_s
        out: list[float | None] = [None] * len(board_s)
        estimate = self._estimate
        run: list[int] = []          # the samples stamped through ``estimate``
        before_s = estimate.last_s   # the board time before the run's first
        for k, b in enumerate(board_s):
            if estimate.fits(b, received_s, drift, tolerance):
                if not run:
                    before_s = estimate.last_s
                estimate.add(b)
                run.append(k)
                self._candidate = None
                continue
            candidate = self._candidate
            if candidate is None or not candidate.fits(b, received_s, drift, tolerance):
                candidate = self._candidate = _Estimate()
            candidate.add(b)
            if candidate.count < self._relock_samples:
                self.outliers += 1
                continue
            # enough samples in a row agree with the candidate: it is the estimate now
            self._stamp_run(estimate, board_s, run, before_s, received_s, out)
            self.relocks += 1
            estimate = self._estimate = candidate
            self._candidate = None
            run, before_s = [k], candidate.previous_s
        self._stamp_run(estimate, board_s, run, before_s, received_s, out)
        if self._candidate is not None:
            self._candidate.commit(received_s, drift)
        return out

    def to_host(self, board_s: float, received_s: float) -> float | None:
        """Host stamp of a single sample (a chunk of one); ``None`` for an outlier."""
        return self.map_chunk([board_s], received_s)[0]

    def _stamp_run(self, estimate: _Estimate, board_s: list[float], run: list[int],
                   before_s: float, received_s: float, out: list[float | None]) -> None:
        """Commit ``estimate`` at ``received_s``; stamp ``run`` (indices into ``board_s``,
        the first after board time ``before_s``) with one offset."""
        estimate.commit(received_s, self._drift)
        if not run:
            return
        offset = estimate.floor_s
        assert offset is not None
        first = board_s[run[0]]
        if self._offset_s is not None:
            # the first stamp at least (1 - max_fall) of its board spacing after the last one
            gap = first - before_s if before_s > -math.inf else 0.0
            offset = max(offset, self._last_host_s + max((1.0 - self._max_fall) * gap, 1e-6)
                         - first)
        self._offset_s = offset
        for k in run:
            out[k] = board_s[k] + offset
        self._last_host_s = board_s[run[-1]] + offset


class SerialLoadCell(LoadCellBackend):
    """The ``serial`` load-cell backend (see the module docstring)."""

    def __init__(self, settings: SerialLoadCellSettings | None = None, *,
                 clock: Callable[[], float] = time.monotonic,
                 on_samples: Callable[[], None] | None = None) -> None:
        """``on_samples()`` runs in the reader thread after each chunk that queued samples."""
        self._on_samples = on_samples
        self._settings = settings if settings is not None else SerialLoadCellSettings()
        s = self._settings
        self._decoder = LoadCellStreamDecoder(
            require_checksum=s.require_checksum, adc_bits=s.adc_bits,
            max_gap_us=max(1, round(s.max_gap_s * 1e6)), resync_lines=s.resync_lines)
        self._board_clock = BoardClock(s.clock_drift_ppm, tolerance_s=s.stamp_tolerance_s,
                                       relock_samples=s.clock_relock_samples)
        self._volts_per_signal_count = s.volts_per_count / s.adc_gain
        self._lock = threading.Lock()
        self._queue: deque[Sample] = deque()
        self.queue_overflow = 0
        self.samples_received = 0
        self._link = SerialLink(s.port, baudrate=s.baudrate, on_data=self._on_data,
                                on_disconnect=self._on_disconnect,
                                reconnect_interval_s=s.reconnect_interval_s,
                                coalesce_s=s.read_coalesce_s,
                                clock=clock, name='load_cell')
        self._link.start()

    @property
    def settings(self) -> SerialLoadCellSettings:
        return self._settings

    @property
    def connected(self) -> bool:
        return self._link.connected

    def reconfigure(self, settings: SerialLoadCellSettings) -> None:
        """Apply a new ``volts_per_count`` / ``adc_gain`` live (other fields are start-up only)."""
        with self._lock:
            self._volts_per_signal_count = settings.volts_per_count / settings.adc_gain
            self._settings = settings

    def read_available(self) -> list[Sample]:
        with self._lock:
            if not self._queue:
                return []
            out = list(self._queue)
            self._queue.clear()
        return out

    def wait_until(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        """Block until ``predicate()`` holds (re-checked after each chunk) or timeout."""
        return self._link.wait_until(predicate, timeout_s)

    @property
    def rejected(self) -> dict[str, int]:
        """Rejected lines by reason (`deap_driver.protocol.Reject` values)."""
        with self._lock:
            return {reason.value: n for reason, n in self._decoder.rejected.items()}

    @property
    def rejected_total(self) -> int:
        with self._lock:
            return sum(self._decoder.rejected.values())

    def stats(self) -> dict[str, int | float | str]:
        link = self._link
        with self._lock:
            out: dict[str, int | float | str] = {
                'connected': int(link.connected),
                'connects': link.connects,
                'disconnects': link.disconnects,
                'bytes_in': link.bytes_in,
                'samples': self.samples_received,
                'rejected': sum(self._decoder.rejected.values()),
                'resyncs': self._decoder.resyncs,
                'stamp_outliers': self._board_clock.outliers,
                'clock_relocks': self._board_clock.relocks,
                'queue_overflow': self.queue_overflow,
                'last_error': link.last_error,
                'last_rejection': (f'{self._decoder.last_rejection.reason.value}: '
                                   f'{self._decoder.last_rejection.detail}'
                                   if self._decoder.last_rejection else ''),
            }
            for reason, n in self._decoder.rejected.items():
                out[f'rejected_{reason.value}'] = n
        return out

    def close(self) -> None:
        self._link.close()

    # -------------------------------------------------------- reader thread
    def _on_data(self, data: bytes, received_s: float) -> None:
        if self._queue_chunk(data, received_s) and self._on_samples is not None:
            self._on_samples()

    def _queue_chunk(self, data: bytes, received_s: float) -> int:
        """Decode, stamp and queue one chunk; the number of samples queued."""
        with self._lock:
            raw = self._decoder.feed(data)
            if not raw:
                return 0
            scale = self._volts_per_signal_count
            stamps = self._board_clock.map_chunk([item.t_us * 1e-6 for item in raw], received_s)
            queue = self._queue
            room = self._settings.queue_size - len(queue)
            taken = 0
            for item, stamp_s in zip(raw, stamps):
                if stamp_s is None:   # an outlier of the board clock: dropped, counted there
                    continue
                if room <= 0:
                    queue.popleft()
                    self.queue_overflow += 1
                else:
                    room -= 1
                queue.append(Sample(stamp_s, item.counts * scale))
                taken += 1
            self.samples_received += taken
        return taken

    def _on_disconnect(self, reason: str) -> None:
        with self._lock:
            self._decoder.reset()
            self._board_clock.reset()

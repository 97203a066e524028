"""Load-cell signal processing: calibration, tare, low-pass, staleness, range (no rclpy).

The load cell (22.24 N rated, 3 mV full scale) gives a bridge voltage
``signal_v``; Eq. 14 of the paper, ``V_f = C2 * F`` with
``C2 = 3e-3 V / 22.24 N``, plus a zero offset gives the force

    force_n = (signal_v - offset_v) / C2

:class:`LoadCellLogic` turns backend samples ``(stamp_s, signal_v)`` into
:class:`ForceReading`:

* an optional first-order low-pass (``lowpass_cutoff_hz``, 0 = off) on the
  signal, discretised exactly for the actual sample spacing,
  ``alpha = 1 - exp(-2*pi*fc*dt)`` with ``dt`` from the sample stamps;
* :meth:`LoadCellLogic.tare` sets ``offset_v`` to the mean raw signal of the
  last ``tare_samples`` samples (the filter follows at once, because it acts
  on the signal before the offset is taken off);
* out-of-range detection: a raw (unfiltered) force outside
  ``[force_min_n, force_max_n]`` or beyond the rated ``rated_capacity_n``
  is flagged ``in_range=False`` and counted, but still returned;
* it never yields a NaN: non-finite samples and samples whose stamp does
  not increase are counted and dropped;
* staleness: :meth:`LoadCellLogic.is_stale` is true when no sample was
  accepted within ``stale_timeout_s``.

Per-sample work uses plain floats and ``math`` (it runs at up to 1 kHz).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from deap_common.params import param_specs, setting, validate_settings

#: Rated capacity of the paper's load cell [N] (5 lbf).
RATED_CAPACITY_N = 22.24
#: Full-scale output of the paper's load cell [V].
FULL_SCALE_SIGNAL_V = 3.0e-3
#: C2 of Eq. 14 [V/N].
PAPER_C2_V_PER_N = FULL_SCALE_SIGNAL_V / RATED_CAPACITY_N
#: The smallest |C2| of a real load cell [V/N]: a strain-gauge bridge gives at least
#: ~0.5 mV/V, at 1 V of excitation over a 100 kN capacity 5e-9 V/N. A smaller one is a
#: typing error (a force of 1e-320 V/N is infinite), refused (docs/topics-and-parameters.md).
C2_MIN_MAGNITUDE_V_PER_N = 1e-9


@dataclass(frozen=True)
class LoadCellSettings:
    """Tunables of the load-cell signal processing (ROS parameters of ``load_cell``)."""

    c2_v_per_n: float = setting(
        PAPER_C2_V_PER_N, 'Sensitivity C2 of Eq. 14, V_f = C2*F (3 mV / 22.24 N); '
        'negative to flip the sign of force.y', 'V/N', min=-1.0, max=1.0)
    offset_v: float = setting(
        0.0, 'Zero offset of the bridge signal, subtracted before Eq. 14; set by tare',
        'V', min=-1.0, max=1.0)
    lowpass_cutoff_hz: float = setting(
        0.0, 'Cut-off of the first-order low-pass on the signal; 0 = off', 'Hz',
        min=0.0, max=10000.0)
    tare_samples: int = setting(
        100, 'Number of most recent samples averaged by tare', 'samples',
        min=1, max=100000)
    stale_timeout_s: float = setting(
        0.1, 'The force is stale when no sample was accepted for longer than this', 's',
        min=0.001, max=60.0)
    rated_capacity_n: float = setting(
        RATED_CAPACITY_N, 'Rated capacity of the load cell; |F| above it is out of range',
        'N', min=0.001, max=100000.0)
    force_min_n: float = setting(
        -RATED_CAPACITY_N, 'Lowest force considered in range', 'N', min=-100000.0, max=100000.0)
    force_max_n: float = setting(
        RATED_CAPACITY_N, 'Highest force considered in range', 'N', min=-100000.0, max=100000.0)

    def __post_init__(self) -> None:
        validate_settings(self)
        if self.c2_v_per_n == 0.0:
            raise ValueError('c2_v_per_n must not be 0')
        if abs(self.c2_v_per_n) < C2_MIN_MAGNITUDE_V_PER_N:
            raise ValueError(f'c2_v_per_n = {self.c2_v_per_n!r} V/N is not a load cell\'s '
                             f'sensitivity: |c2_v_per_n| must be at least '
                             f'{C2_MIN_MAGNITUDE_V_PER_N:g} V/N (a bridge of 0.5 mV/V at 1 V '
                             'over 100 kN)')
        if not self.force_min_n < self.force_max_n:
            raise ValueError(f'force_min_n ({self.force_min_n} N) must be below '
                             f'force_max_n ({self.force_max_n} N)')


LOAD_CELL_PARAMS = param_specs(LoadCellSettings)


@dataclass(frozen=True)
class ForceReading:
    """One processed load-cell sample."""

    stamp_s: float      #: sample time, as given by the backend [s]
    force_n: float      #: calibrated (and filtered, if enabled) force [N]
    raw_force_n: float  #: calibrated force before the low-pass [N]
    signal_v: float     #: the raw bridge signal [V]
    in_range: bool      #: raw force within the configured and rated range


@dataclass
class LoadCellCounters:
    """Diagnostics counters (cumulative since start)."""

    samples: int = 0          #: samples accepted
    dropped: int = 0          #: samples dropped: non-finite value or stamp, or stamp not increasing
    non_finite: int = 0       #: ... of which non-finite
    out_of_order: int = 0     #: ... of which with a stamp not after the previous one
    out_of_range: int = 0     #: accepted samples flagged out of range
    stale: int = 0            #: transitions from fresh to stale


def calibrate(signal_v: float, offset_v: float, c2_v_per_n: float) -> float:
    """Eq. 14 inverted: force [N] from the bridge signal [V]."""
    return (signal_v - offset_v) / c2_v_per_n


def lowpass_alpha(cutoff_hz: float, dt_s: float) -> float:
    """Smoothing factor of the exact first-order low-pass for a step ``dt_s``.

    ``y += alpha * (x - y)`` with ``alpha = 1 - exp(-2*pi*fc*dt)``; 1 (no
    filtering) when the cut-off is 0.
    """
    if cutoff_hz <= 0.0:
        return 1.0
    return -math.expm1(-2.0 * math.pi * cutoff_hz * dt_s)


class LoadCellLogic:
    """Stateful processing of one load cell's samples (see the module docstring)."""

    def __init__(self, settings: LoadCellSettings | None = None) -> None:
        self._settings = settings if settings is not None else LoadCellSettings()
        self._offset_v = self._settings.offset_v
        self._tare_buffer: deque[float] = deque(maxlen=self._settings.tare_samples)
        self._filtered_v: float | None = None
        self._last_stamp_s: float | None = None
        self._last_received_s: float | None = None
        self._stale = True
        self._last: ForceReading | None = None
        self.counters = LoadCellCounters()

    @property
    def settings(self) -> LoadCellSettings:
        return self._settings

    @property
    def offset_v(self) -> float:
        """The zero offset in use [V] (from the settings or the last tare)."""
        return self._offset_v

    @property
    def last_reading(self) -> ForceReading | None:
        return self._last

    def reconfigure(self, settings: LoadCellSettings) -> None:
        """Apply new settings live. A changed ``offset_v`` replaces the tare offset."""
        if settings.offset_v != self._settings.offset_v:
            self._offset_v = settings.offset_v
        if settings.tare_samples != self._settings.tare_samples:
            self._tare_buffer = deque(self._tare_buffer, maxlen=settings.tare_samples)
        self._settings = settings

    def reset_filter(self) -> None:
        """Forget the low-pass state; the next sample starts it afresh."""
        self._filtered_v = None

    def process(self, stamp_s: float, signal_v: float,
                received_s: float | None = None) -> ForceReading | None:
        """Process one sample; ``None`` when it is dropped (never a NaN force).

        ``received_s`` is when the sample arrived on the caller's clock (the
        one later passed to :meth:`is_stale`); it defaults to ``stamp_s``.
        """
        c = self.counters
        received = stamp_s if received_s is None else received_s
        if not (math.isfinite(signal_v) and math.isfinite(stamp_s) and math.isfinite(received)):
            c.dropped += 1
            c.non_finite += 1
            return None
        last = self._last_stamp_s
        if last is not None and stamp_s <= last:
            c.dropped += 1
            c.out_of_order += 1
            return None
        s = self._settings
        if self._filtered_v is None or last is None:
            filtered = signal_v
        else:
            filtered = self._filtered_v + lowpass_alpha(s.lowpass_cutoff_hz, stamp_s - last) * (
                signal_v - self._filtered_v)
        self._filtered_v = filtered
        self._last_stamp_s = stamp_s
        self._last_received_s = received
        self._stale = False
        self._tare_buffer.append(signal_v)
        raw_force = (signal_v - self._offset_v) / s.c2_v_per_n
        in_range = (s.force_min_n <= raw_force <= s.force_max_n
                    and abs(raw_force) <= s.rated_capacity_n)
        c.samples += 1
        if not in_range:
            c.out_of_range += 1
        reading = ForceReading(stamp_s, (filtered - self._offset_v) / s.c2_v_per_n,
                               raw_force, signal_v, in_range)
        self._last = reading
        return reading

    def is_stale(self, now_s: float) -> bool:
        """True when no sample was accepted within ``stale_timeout_s`` before ``now_s``.

        Counts each transition from fresh to stale in ``counters.stale``.
        """
        stale = (self._last_received_s is None
                 or now_s - self._last_received_s > self._settings.stale_timeout_s)
        if stale and not self._stale:
            self.counters.stale += 1
        self._stale = stale
        return stale

    def tare(self, now_s: float | None = None) -> float:
        """Set the offset to the mean signal of the last ``tare_samples`` samples; return it [V].

        Raises ``ValueError`` when fewer samples than that were received, or
        when ``now_s`` is given and the data are stale.
        """
        need = self._settings.tare_samples
        if len(self._tare_buffer) < need:
            raise ValueError(f'tare needs {need} samples, only {len(self._tare_buffer)} received')
        if now_s is not None and self.is_stale(now_s):
            raise ValueError('tare refused: the load cell is stale')
        self._offset_v = math.fsum(self._tare_buffer) / len(self._tare_buffer)
        return self._offset_v

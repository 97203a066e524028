"""Safety core of the high-voltage amplifier driver (no rclpy, no I/O, no clock).

The driver node owns one :class:`HvSafety` and feeds it explicit inputs, each
with the time ``now_s`` read from a monotonic clock (``time.monotonic()`` or
the node's steady clock); it writes :attr:`HvSafety.output_v` to the
amplifier backend and :attr:`HvSafety.amplifier_enabled` to its enable line.
Because the clock is an argument, every rule is testable without sleeping.

The quantity limited here is the amplifier *input* ``V_sig`` (0-10 V), which
the amplifier turns into the high voltage ``V_kv = C10 * V_sig + C11``
(Eq. 12 of the paper, C10 ~ 1071, C11 ~ 210 V).

Rules
-----
* **Arming.** The output is 0 unless armed. :meth:`HvSafety.arm` is refused
  while a fault is latched or the load cell is stale (no force sample within
  ``sensor_timeout_s``). Arming clears the commanded target to 0, so a
  command received before arming never energises the output.
* **Limits.** A valid command is clamped to ``v_sig_limit_v``, the smaller of
  ``v_sig_max_v`` and the V_sig giving ``v_kv_max_v`` through Eq. 12:
  ``(v_kv_max_v - C11) / C10``.
* **Slew.** While no fault is latched the output moves towards the target
  by at most ``slew_rate_v_per_s * dt`` per :meth:`HvSafety.update`, up or
  down, whatever is asked: between two updates ``|dV| <= slew * dt``.
* **Faults** (latched, each with a :class:`FaultCode` and a reason):
  a command that is NaN, infinite, negative or above the amplifier's input
  range ``AMPLIFIER_INPUT_RANGE_V`` -- no controller sends one, so it is a
  fault, not a value to clamp (``INVALID_COMMAND``); while armed, no
  :meth:`HvSafety.update` for longer than ``sensor_timeout_s`` -- the
  driver's own process did not run, and the output was unsupervised for
  longer than the load-cell watchdog allows (``DRIVER_STALL``; checked
  before the two watchdogs below, so a stall of the driver is not reported
  as a silent sensor or controller, whichever of its callbacks runs first
  after the stall: the gap is between updates); no
  command for longer than ``command_timeout_s`` while armed, counted from the
  first command after arming or reset -- before it the output is 0 anyway,
  so a bench armed before its controller starts does not trip
  (``COMMAND_TIMEOUT``); no force sample for longer than
  ``sensor_timeout_s`` while armed (``SENSOR_STALE``); a force jump -- the
  spread max(F) - min(F) over the last ``breakdown_window_s`` above
  ``breakdown_force_jump_n`` while the output may be live -- the signature
  of a dielectric breakdown (``BREAKDOWN``); an over-current flag from the
  backend or a monitored current above ``over_current_limit_a``
  (``OVER_CURRENT``); a backend failure reported by the node (``BACKEND``);
  any other reason the node raises (``EXTERNAL``).
* **On a fault the output steps to 0 in the same call** that detects it (a
  fast fall is the safe direction; the slew limit bounds rises and the
  orderly disarm ramp only), the amplifier is disabled, and
  :attr:`HvSafety.fault_time_s` and :attr:`HvSafety.zero_time_s` are set.
  Event faults (invalid command, force jump, over-current) are detected in
  the event call itself; timeouts are detected by the next ``update`` after
  the deadline, so their latency is at most one update period; a driver
  stall by the update that ends it.
* **Reset.** Only :meth:`HvSafety.reset` clears a latched fault. It keeps
  the arm state, clears the target to 0 and restarts the watchdogs, so the
  output stays at 0 and then ramps from 0 under the slew limit following
  commands received *after* the reset only.
* **Disarm / shutdown.** :meth:`HvSafety.disarm` ramps the output to 0 at
  the slew limit in subsequent updates (the amplifier stays enabled until
  the output reaches 0); :meth:`HvSafety.ramp_down_steps` lists the values a
  node writes at a fixed period to run that ramp before exiting.

Each rule is checked in ``tests/test_driver_hv_safety.py``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from enum import Enum, IntEnum

from deap_common.params import param_specs, setting, validate_settings

# Eq. 12 fit of the paper: V_kv = C10 * V_sig + C11.
PAPER_C10_V_PER_V = 1071.0
PAPER_C11_V = 210.0


AMPLIFIER_INPUT_RANGE_V = 10.0
"""Full scale of the amplifier input V_sig (0-10 V; about 0-10.9 kV through Eq. 12): a
command above it is invalid, not clamped."""


@dataclass(frozen=True)
class HvSafetySettings:
    """Tunables of the HV safety core (ROS parameters of ``hv_amplifier``)."""

    v_sig_max_v: float = setting(
        10.0, 'Absolute limit of the command at the amplifier input V_sig', 'V',
        min=0.0, max=10.0)
    v_kv_max_v: float = setting(
        7450.0, 'Absolute limit of the high voltage V_kv; converted to a V_sig limit '
        'through Eq. 12 (the default film breaks down at 7.5 kV, paper Sec. 5.2; set this '
        'below the breakdown voltage of the film on the bench)', 'V',
        min=0.0, max=10000.0)
    c10_v_per_v: float = setting(
        PAPER_C10_V_PER_V, 'Gain C10 of the amplifier model Eq. 12, V_kv = C10*V_sig + C11',
        'V/V', min=1.0, max=10000.0)
    c11_v: float = setting(
        PAPER_C11_V, 'Offset C11 of the amplifier model Eq. 12', 'V',
        min=-1000.0, max=1000.0)
    slew_rate_v_per_s: float = setting(
        20.0, 'Largest rate of change of V_sig, up or down, whatever is commanded '
        '(20 V/s = 21 kV/s, about the amplifier\'s own slew)', 'V/s',
        min=0.01, max=1000.0)
    command_timeout_s: float = setting(
        0.5, 'While armed, longer than this without a command latches a fault', 's',
        min=0.001, max=60.0)
    sensor_timeout_s: float = setting(
        0.2, 'While armed, longer than this without a load-cell force sample '
        'latches a fault; arming needs a sample at most this old', 's',
        min=0.001, max=60.0)
    breakdown_force_jump_n: float = setting(
        0.5, 'Breakdown signature: a spread of the force above this within '
        'breakdown_window_s latches a fault', 'N', min=0.001, max=100.0)
    breakdown_window_s: float = setting(
        0.01, 'Time window of the breakdown force-jump detector', 's',
        min=0.0001, max=10.0)
    over_current_limit_a: float = setting(
        2.0e-4, 'A monitored amplifier output current above this latches a fault', 'A',
        min=1.0e-7, max=1.0)

    def __post_init__(self) -> None:
        validate_settings(self)
        if self.v_kv_max_v <= self.c11_v:
            raise ValueError(
                f'v_kv_max_v = {self.v_kv_max_v} V must exceed c11_v = {self.c11_v} V '
                '(otherwise Eq. 12 allows no V_sig above 0)')

    @property
    def v_sig_limit_v(self) -> float:
        """The V_sig limit actually enforced: min(v_sig_max_v, (v_kv_max_v - C11)/C10)."""
        return min(self.v_sig_max_v, (self.v_kv_max_v - self.c11_v) / self.c10_v_per_v)

    def v_kv_of(self, v_sig_v: float) -> float:
        """Eq. 12: the high voltage for an amplifier input V_sig (0 when V_sig is 0)."""
        return self.c10_v_per_v * v_sig_v + self.c11_v if v_sig_v > 0.0 else 0.0


HV_SAFETY_PARAMS = param_specs(HvSafetySettings)


class FaultCode(IntEnum):
    """Why the output was forced to zero. The integer is stable (diagnostics, bags)."""

    NONE = 0
    INVALID_COMMAND = 1
    COMMAND_TIMEOUT = 2
    SENSOR_STALE = 3
    BREAKDOWN = 4
    OVER_CURRENT = 5
    BACKEND = 6
    EXTERNAL = 7
    DRIVER_STALL = 8


@dataclass(frozen=True)
class Fault:
    """A latched fault: code, human-readable reason, time it was latched [s]."""

    code: FaultCode
    reason: str
    time_s: float


class HvState(str, Enum):
    """Coarse state for diagnostics. FAULT wins over the arm flag."""

    DISARMED = 'disarmed'
    ARMED = 'armed'
    FAULT = 'fault'


def _check_time(now_s: float) -> float:
    if not math.isfinite(now_s):
        raise ValueError(f'now_s must be finite, got {now_s!r}')
    return float(now_s)


class HvSafety:
    """The HV driver's safety state machine (see the module docstring for the rules)."""

    def __init__(self, settings: HvSafetySettings | None = None, now_s: float = 0.0) -> None:
        self._settings = settings if settings is not None else HvSafetySettings()
        now_s = _check_time(now_s)
        self._armed = False
        self._fault: Fault | None = None
        self._output_v = 0.0
        self._target_v = 0.0
        self._clamped = False
        self._last_update_s = now_s
        self._last_command_s: float | None = None
        self._last_force_s: float | None = None
        self._last_force_stamp_s: float | None = None
        # Monotonic deques of (stamp_s, force_n) for the sliding max and min.
        self._force_max: deque[tuple[float, float]] = deque()
        self._force_min: deque[tuple[float, float]] = deque()
        self._zero_pending = False
        self._fault_time_s: float | None = None
        self._zero_time_s: float | None = None
        self.rejected_commands = 0
        self.fault_count = 0

    # ----------------------------------------------------------------- state
    @property
    def settings(self) -> HvSafetySettings:
        return self._settings

    @property
    def armed(self) -> bool:
        return self._armed

    @property
    def fault(self) -> Fault | None:
        """The latched fault, or ``None``."""
        return self._fault

    @property
    def state(self) -> HvState:
        if self._fault is not None:
            return HvState.FAULT
        return HvState.ARMED if self._armed else HvState.DISARMED

    @property
    def output_v(self) -> float:
        """The V_sig to write to the amplifier now [V]."""
        return self._output_v

    @property
    def output_kv_v(self) -> float:
        """The high voltage Eq. 12 predicts for :attr:`output_v` [V]."""
        return self._settings.v_kv_of(self._output_v)

    @property
    def target_v(self) -> float:
        """The clamped commanded V_sig the output slews towards (0 unless armed) [V]."""
        return self._target_v if self._armed and self._fault is None else 0.0

    @property
    def clamped(self) -> bool:
        """True when the last valid command was above the limit and was clamped."""
        return self._clamped

    @property
    def amplifier_enabled(self) -> bool:
        """The amplifier's enable line: on while armed without fault, or while ramping down."""
        if self._fault is not None:
            return False
        return self._armed or self._output_v > 0.0

    @property
    def fault_time_s(self) -> float | None:
        """Time the most recent fault was latched [s]."""
        return self._fault_time_s

    @property
    def zero_time_s(self) -> float | None:
        """Time the output reached 0 after the most recent fault or disarm [s]."""
        return self._zero_time_s

    @property
    def ramp_down_time_s(self) -> float:
        """Time a disarm ramp from the present output to 0 takes [s]."""
        return self._output_v / self._settings.slew_rate_v_per_s

    def sensor_fresh(self, now_s: float) -> bool:
        """True when a force sample arrived at most ``sensor_timeout_s`` before ``now_s``."""
        return (self._last_force_s is not None
                and now_s - self._last_force_s <= self._settings.sensor_timeout_s)

    # ---------------------------------------------------------------- inputs
    def reconfigure(self, settings: HvSafetySettings) -> None:
        """Apply new settings live; the output is re-clamped to the new limit at once."""
        self._settings = settings
        limit = settings.v_sig_limit_v
        self._target_v = min(self._target_v, limit)
        self._output_v = min(self._output_v, limit)

    def arm(self, now_s: float) -> tuple[bool, str]:
        """Arm the output. Returns ``(ok, reason)``; refused with a reason when unsafe."""
        now_s = _check_time(now_s)
        if self._fault is not None:
            fault = self._fault
            return False, f'fault latched ({fault.code.name}: {fault.reason}); reset first'
        if not self.sensor_fresh(now_s):
            return False, (f'load cell stale: no force sample within '
                           f'{self._settings.sensor_timeout_s} s')
        if not self._armed:
            self._armed = True
            self._target_v = 0.0
            self._clamped = False
            self._last_command_s = None
            self._last_update_s = now_s
            self._zero_pending = False
        return True, 'armed'

    def disarm(self, now_s: float) -> None:
        """Disarm: the output ramps to 0 at the slew limit in the next updates."""
        now_s = _check_time(now_s)
        self._armed = False
        self._target_v = 0.0
        if self._output_v > 0.0:
            self._zero_pending = True
            self._zero_time_s = None
        elif self._fault is None:
            self._zero_time_s = now_s

    shutdown = disarm

    def command(self, v_sig_v: float, now_s: float) -> Fault | None:
        """A new command V_sig [V]. Returns the fault it latched, if any.

        NaN, infinite, negative commands and those above the amplifier's input
        range (:data:`AMPLIFIER_INPUT_RANGE_V`) latch ``INVALID_COMMAND`` (armed
        or not). Valid commands refresh the command watchdog and set the target
        (clamped to :attr:`HvSafetySettings.v_sig_limit_v`).
        """
        now_s = _check_time(now_s)
        try:
            value = float(v_sig_v)
        except (TypeError, ValueError):
            value = math.nan
        if not math.isfinite(value) or value < 0.0 or value > AMPLIFIER_INPUT_RANGE_V:
            self.rejected_commands += 1
            return self._latch(
                FaultCode.INVALID_COMMAND,
                f'command {v_sig_v!r} V rejected (NaN, infinite, negative or above the '
                f'amplifier input range 0-{AMPLIFIER_INPUT_RANGE_V:g} V)', now_s)
        self._last_command_s = now_s
        limit = self._settings.v_sig_limit_v
        self._clamped = value > limit
        self._target_v = limit if self._clamped else value
        return None

    def force_sample(self, force_n: float, now_s: float,
                     stamp_s: float | None = None) -> Fault | None:
        """A load-cell force [N] received at ``now_s``, taken at ``stamp_s`` (default ``now_s``).

        Refreshes the sensor watchdog; feeds the breakdown detector, which
        latches ``BREAKDOWN`` when the force spread within
        ``breakdown_window_s`` exceeds ``breakdown_force_jump_n`` while the
        output may be live (armed or still ramping down). Non-finite forces
        are ignored (they neither refresh the watchdog nor feed the detector).
        """
        now_s = _check_time(now_s)
        if not math.isfinite(force_n):
            return None
        self._last_force_s = now_s
        stamp = now_s if stamp_s is None or not math.isfinite(stamp_s) else float(stamp_s)
        if self._last_force_stamp_s is not None and stamp < self._last_force_stamp_s:
            stamp = self._last_force_stamp_s
        self._last_force_stamp_s = stamp
        horizon = stamp - self._settings.breakdown_window_s
        hi, lo = self._force_max, self._force_min
        while hi and hi[0][0] < horizon:
            hi.popleft()
        while lo and lo[0][0] < horizon:
            lo.popleft()
        while hi and hi[-1][1] <= force_n:
            hi.pop()
        hi.append((stamp, force_n))
        while lo and lo[-1][1] >= force_n:
            lo.pop()
        lo.append((stamp, force_n))
        spread = hi[0][1] - lo[0][1]
        if (spread > self._settings.breakdown_force_jump_n and self._fault is None
                and (self._armed or self._output_v > 0.0)):
            return self._latch(
                FaultCode.BREAKDOWN,
                f'force jumped by {spread:.3f} N within {self._settings.breakdown_window_s} s '
                f'(threshold {self._settings.breakdown_force_jump_n} N): breakdown suspected',
                now_s)
        return None

    def monitor(self, now_s: float, *, current_a: float | None = None,
                over_current: bool = False, detail: str = '') -> Fault | None:
        """A monitor reading from the backend: over-current flag and/or output current [A]."""
        now_s = _check_time(now_s)
        if over_current:
            suffix = f': {detail}' if detail else ''
            return self._latch(FaultCode.OVER_CURRENT, 'amplifier reported over-current' + suffix,
                               now_s)
        if current_a is not None and math.isfinite(current_a) and \
                abs(current_a) > self._settings.over_current_limit_a:
            return self._latch(
                FaultCode.OVER_CURRENT,
                f'output current {current_a * 1e6:.1f} uA above limit '
                f'{self._settings.over_current_limit_a * 1e6:.1f} uA', now_s)
        return None

    def board_fault(self, code: str, text: str, now_s: float) -> Fault | None:
        """A fault line from the amplifier board: ``OC`` is an over-current, others ``BACKEND``."""
        detail = f'{code} {text}'.strip()
        if code == 'OC':
            return self.monitor(now_s, over_current=True, detail=detail)
        return self._latch(FaultCode.BACKEND, f'amplifier board fault: {detail}',
                           _check_time(now_s))

    def raise_fault(self, code: FaultCode, reason: str, now_s: float) -> Fault | None:
        """Latch a fault found by the node (e.g. ``BACKEND`` when the port went away)."""
        if code is FaultCode.NONE:
            raise ValueError('code must not be FaultCode.NONE')
        return self._latch(code, reason, _check_time(now_s))

    def reset(self, now_s: float) -> tuple[bool, str]:
        """Clear a latched fault. The output stays 0 until commands received after now."""
        now_s = _check_time(now_s)
        if self._fault is None:
            return True, 'no fault latched'
        previous = self._fault
        self._fault = None
        self._target_v = 0.0
        self._clamped = False
        self._output_v = 0.0
        self._last_command_s = None
        self._last_update_s = now_s
        self._force_max.clear()
        self._force_min.clear()
        return True, f'cleared {previous.code.name}: {previous.reason}'

    def update(self, now_s: float) -> float:
        """Advance to ``now_s``: stall rule, watchdogs, slew; return :attr:`output_v`."""
        now_s = _check_time(now_s)
        dt = now_s - self._last_update_s
        if dt < 0.0:
            dt = 0.0
        self._last_update_s = max(self._last_update_s, now_s)
        s = self._settings
        if self._armed and self._fault is None:
            since = self._last_command_s
            if dt > s.sensor_timeout_s:
                self._latch(FaultCode.DRIVER_STALL,
                            f'driver not run for {dt:.3f} s (no update for longer than '
                            f'sensor_timeout_s {s.sensor_timeout_s} s: the output was '
                            'unsupervised for longer than the load-cell watchdog allows)', now_s)
            elif since is not None and now_s - since > s.command_timeout_s:
                self._latch(FaultCode.COMMAND_TIMEOUT,
                            f'no command for {now_s - since:.3f} s '
                            f'(timeout {s.command_timeout_s} s)', now_s)
            elif not self.sensor_fresh(now_s):
                age = ('never' if self._last_force_s is None
                       else f'{now_s - self._last_force_s:.3f} s ago')
                self._latch(FaultCode.SENSOR_STALE,
                            f'load cell stale: last force sample {age} '
                            f'(timeout {s.sensor_timeout_s} s)', now_s)
        if self._fault is None:
            target = self.target_v
            step = s.slew_rate_v_per_s * dt
            out = self._output_v
            if target > out:
                out = min(target, out + step)
            elif target < out:
                out = max(target, out - step)
            self._output_v = min(out, s.v_sig_limit_v)
        if self._zero_pending and self._output_v == 0.0:
            self._zero_pending = False
            self._zero_time_s = now_s
        return self._output_v

    def ramp_down_steps(self, period_s: float) -> list[float]:
        """The outputs to write every ``period_s`` to ramp from :attr:`output_v` to 0.

        Each step falls by ``slew_rate_v_per_s * period_s`` (the last one
        less) and the list ends with exactly 0.0; empty when already 0. A
        node runs it at shutdown when it can no longer run its timer.
        """
        if not (math.isfinite(period_s) and period_s > 0.0):
            raise ValueError(f'period_s must be finite and > 0, got {period_s!r}')
        step = self._settings.slew_rate_v_per_s * period_s
        out, steps = self._output_v, []
        n = math.ceil(out / step - 1e-9) if out > 0.0 else 0
        for k in range(1, n):
            steps.append(out - k * step)
        if n:
            steps.append(0.0)
        return steps

    # -------------------------------------------------------------- internal
    def _latch(self, code: FaultCode, reason: str, now_s: float) -> Fault | None:
        if self._fault is not None:
            return None  # the first cause stays latched
        self._fault = Fault(code, reason, now_s)
        self.fault_count += 1
        self._fault_time_s = now_s
        self._output_v = 0.0
        self._target_v = 0.0
        self._zero_pending = False
        self._zero_time_s = now_s
        return self._fault

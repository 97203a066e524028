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
  down, whatever is asked: between two updates ``|dV| <= slew * dt``. A
  rise counts at most :data:`RISE_INTERVAL_MAX_S` of ``dt``: after a stall
  of the driver's process the output resumes its ramp where it was instead
  of catching up in one write (the DAC would step, and the HV with it).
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
  ``sensor_timeout_s`` while armed (``SENSOR_STALE``); while the output
  may be live (armed or ramping down), a persistent step of the force -- the
  mean over ``breakdown_window_s`` against the mean over the
  ``breakdown_reference_s`` before it, above ``breakdown_force_jump_n`` --
  or a collapse of the monitored HV with the output held, the signatures of
  a dielectric breakdown (``BREAKDOWN``; a ring of the clamp mode averages
  out of the reference mean and is no step); a sustained oscillation of the
  force, its 5 Hz high-passed RMS above ``oscillation_rms_n`` for
  ``oscillation_persist_s`` (``OSCILLATION``); an over-current flag from the
  backend or a monitored current above ``over_current_limit_a``
  (``OVER_CURRENT``); a monitored current that is NaN, infinite or negative
  (``MONITOR_INVALID``); a backend failure reported by the node
  (``BACKEND``); any other reason the node raises (``EXTERNAL``). The
  detectors of the force live in :mod:`deap_driver.force_watch`.
* **On a fault the output steps to 0 in the same call** that detects it (a
  fast fall is the safe direction; the slew limit bounds rises and the
  orderly disarm ramp only), the amplifier is disabled, and
  :attr:`HvSafety.fault_time_s` and :attr:`HvSafety.zero_time_s` are set.
  ``OSCILLATION`` (:data:`RAMPED_FAULTS`) is the exception: the film is
  intact, so its output ramps down at the slew limit, the amplifier enabled
  until it reaches 0; a fault that steps to 0 during that ramp replaces it.
  Event faults (invalid command, force step, oscillation, monitor readings)
  are detected in the event call itself; timeouts are detected by the next
  ``update`` after the deadline, so their latency is at most one update
  period; a driver stall by the update that ends it.
* **Live limits.** :meth:`HvSafety.change_refusal` refuses, while the output
  is armed or ramping down, a change of settings that loosens a limit
  (:func:`loosened`: a higher HV or V_sig limit, a faster slew, a longer
  timeout, a higher trip threshold, a longer detection window, an amplifier
  model that raises the V_sig limit); tightening is accepted live and
  :meth:`HvSafety.reconfigure` applies it within one update; disarmed,
  every change within the ranges is accepted.
* **Reset.** Only :meth:`HvSafety.reset` clears a latched fault. It keeps
  the arm state, clears the target to 0 and restarts the watchdogs, so the
  output stays at 0 and then ramps from 0 under the slew limit following
  commands received *after* the reset only.
* **Disarm / shutdown.** :meth:`HvSafety.disarm` ramps the output to 0 at
  the slew limit in subsequent updates (the amplifier stays enabled until
  the output reaches 0); :meth:`HvSafety.ramp_down_steps` lists the values a
  node writes at a fixed period to run that ramp before exiting.

The settings and the rules for changing them live in :mod:`.hv_settings`, the fault
codes and states in :mod:`.hv_faults`; this module holds the state machine and
re-exports both.

Each rule is checked in ``tests/test_driver_hv_safety_*.py`` (one file per group of
rules), the invariants over random sequences in
``src/deap_driver/test/test_driver_hv_safety_properties.py``.
"""

from __future__ import annotations

import math

from deap_driver.force_watch import Oscillation, OscillationDetector, StepDetector
from deap_driver.hv_faults import RAMPED_FAULTS, Fault, FaultCode, HvState
from deap_driver.hv_settings import (
    AMPLIFIER_INPUT_RANGE_V,
    AMPLIFIER_MODEL,
    DISARM_HINT,
    FIXED_WHILE_ARMED,
    HV_COLLAPSE_OUTPUT_SETTLE_S,
    HV_SAFETY_PARAMS,
    LOWER_IS_SAFER,
    MONITOR_CURRENT_TOLERANCE_A,
    MONITOR_GAP_MAX_S,
    PAPER_C10_V_PER_V,
    PAPER_C11_V,
    HvSafetySettings,
    changed_settings,
    describe_change,
    limits_in_force,
    loosened,
)

#: The longest interval one update's rise is judged over [s] (four periods of the
#: default 200 Hz update): a longer gap between updates (a stalled process)
#: does not let the output step up by ``slew * gap`` in one write.
RISE_INTERVAL_MAX_S = 0.02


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
        self._step = self._step_detector(self._settings)
        self._oscillation = self._oscillation_detector(self._settings)
        self._last_monitor: tuple[float, float, float] | None = None  # (now_s, hv_v, output_v)
        # the output's own falls, for the HV collapse: its peak since the last fall by more
        # than hv_collapse_fraction, and when that fall was (HV_COLLAPSE_OUTPUT_SETTLE_S)
        self._output_peak_v = 0.0
        self._output_fell_s: float | None = None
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
        """The amplifier's enable line: on while armed without fault, or while ramping down.

        A fault disables it at once, but for the faults of :data:`RAMPED_FAULTS`, which
        keep it on while their ramp runs down to 0.
        """
        if self._fault is not None:
            return self._fault.code in RAMPED_FAULTS and self._output_v > 0.0
        return self._armed or self._output_v > 0.0

    @property
    def live(self) -> bool:
        """True while the output may be non-zero: armed without fault, or ramping down."""
        return (self._armed and self._fault is None) or self._output_v > 0.0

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
    def change_refusal(self, settings: HvSafetySettings) -> str | None:
        """Why ``settings`` may not replace the present ones now, or None when they may.

        While the output is armed or still ramping down, a change that loosens a
        limit (:func:`loosened`) is refused, with the changes and the way out; a
        change that tightens one is accepted. While disarmed every change (within
        the settings' ranges) is accepted.
        """
        if not (self._armed or self._output_v > 0.0):
            return None
        looser = loosened(self._settings, settings)
        if not looser:
            return None
        return (f'refused while the amplifier is armed: {"; ".join(looser)} would loosen a '
                f'safety limit; {DISARM_HINT}')

    def reconfigure(self, settings: HvSafetySettings) -> None:
        """Apply new settings live; the output is re-clamped to the new limit at once.

        The node checks :meth:`change_refusal` first; this applies what it accepted. A
        lower limit clamps the target and the output in this call (a fall is the safe
        direction), a slower slew and shorter timeouts apply from the next update.
        """
        old = self._settings
        self._settings = settings
        limit = settings.v_sig_limit_v
        self._target_v = min(self._target_v, limit)
        self._output_v = min(self._output_v, limit)
        self._track_output_fall(self._last_update_s)
        if (settings.breakdown_window_s, settings.breakdown_reference_s) != (
                old.breakdown_window_s, old.breakdown_reference_s):
            self._step = self._step_detector(settings)
        if (settings.oscillation_rms_n, settings.oscillation_window_s,
                settings.oscillation_persist_s) != (old.oscillation_rms_n, old.oscillation_window_s,
                                                    old.oscillation_persist_s):
            self._oscillation = self._oscillation_detector(settings)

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
            self._last_monitor = None
            self._output_peak_v = self._output_v
            self._oscillation.hold()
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

        Refreshes the sensor watchdog and feeds the two force detectors
        (:mod:`deap_driver.force_watch`) while the output may be live (armed or
        still ramping down): a persistent step of the mean force above
        ``breakdown_force_jump_n`` latches ``BREAKDOWN``; a sustained oscillation
        above ``oscillation_rms_n`` for ``oscillation_persist_s`` latches
        ``OSCILLATION``, whose output ramps down. Non-finite forces are ignored
        (they neither refresh the watchdog nor feed the detectors).
        """
        now_s = _check_time(now_s)
        if not math.isfinite(force_n):
            return None
        self._last_force_s = now_s
        stamp = now_s if stamp_s is None or not math.isfinite(stamp_s) else float(stamp_s)
        if self._last_force_stamp_s is not None and stamp < self._last_force_stamp_s:
            stamp = self._last_force_stamp_s
        self._last_force_stamp_s = stamp
        step_n = self._step.add(stamp, force_n)
        ramping = self._fault is not None and self._fault.code in RAMPED_FAULTS
        watching = (self._fault is None or ramping) and (self._armed or self._output_v > 0.0)
        ring = self._oscillation.add(stamp, force_n, live=watching and not ramping)
        s = self._settings
        if watching and step_n is not None and step_n > s.breakdown_force_jump_n:
            return self._latch(
                FaultCode.BREAKDOWN,
                f'force stepped by {step_n:.3f} N (mean over {s.breakdown_window_s * 1e3:g} ms '
                f'against the {s.breakdown_reference_s * 1e3:g} ms before; threshold '
                f'{s.breakdown_force_jump_n} N): breakdown suspected', now_s)
        if ring is not None and self._fault is None:
            return self._latch(FaultCode.OSCILLATION, _describe_ring(ring, s), now_s)
        return None

    def monitor(self, now_s: float, *, current_a: float | None = None,
                over_current: bool = False, detail: str = '',
                hv_v: float | None = None) -> Fault | None:
        """A monitor reading from the backend: over-current flag, output current [A], HV [V].

        An over-current flag, or a current above ``over_current_limit_a``, latches
        ``OVER_CURRENT``. A current that is NaN, infinite or negative (below
        ``-MONITOR_CURRENT_TOLERANCE_A``) is a broken monitor: ``MONITOR_INVALID``.
        A monitored HV that falls by more than ``hv_collapse_fraction`` between two
        readings (from at least ``hv_collapse_min_v``, at most
        ``MONITOR_GAP_MAX_S`` apart) while the output was held -- it fell by less
        than that fraction itself, then and for ``HV_COLLAPSE_OUTPUT_SETTLE_S`` before
        (a reading lags the output it shows: after the output's own fall, a late reading
        from before it and a later one are no collapse, whatever the output is now) --
        is a short across the film: ``BREAKDOWN``.
        """
        now_s = _check_time(now_s)
        s = self._settings
        if over_current:
            suffix = f': {detail}' if detail else ''
            return self._latch(FaultCode.OVER_CURRENT, 'amplifier reported over-current' + suffix,
                               now_s)
        if current_a is not None:
            if not math.isfinite(current_a) or current_a < -MONITOR_CURRENT_TOLERANCE_A:
                return self._latch(
                    FaultCode.MONITOR_INVALID,
                    f'monitored output current {current_a!r} A is not a current (NaN, infinite '
                    'or negative): the current monitor is broken', now_s)
            if current_a > s.over_current_limit_a:
                return self._latch(
                    FaultCode.OVER_CURRENT,
                    f'output current {current_a * 1e6:.1f} uA above limit '
                    f'{s.over_current_limit_a * 1e6:.1f} uA', now_s)
        if hv_v is None or not math.isfinite(hv_v):
            return None
        last, self._last_monitor = self._last_monitor, (now_s, float(hv_v), self._output_v)
        if last is None or self._fault is not None or not self._armed:
            return None
        last_s, last_hv_v, last_output_v = last
        kept = 1.0 - s.hv_collapse_fraction
        settled = (self._output_fell_s is None
                   or now_s - self._output_fell_s > HV_COLLAPSE_OUTPUT_SETTLE_S)
        if (now_s - last_s <= MONITOR_GAP_MAX_S and last_hv_v >= s.hv_collapse_min_v
                and hv_v < kept * last_hv_v and self._output_v >= kept * last_output_v
                and settled):
            return self._latch(
                FaultCode.BREAKDOWN,
                f'monitored HV collapsed from {last_hv_v:.0f} V to {hv_v:.0f} V within '
                f'{(now_s - last_s) * 1e3:.0f} ms with the output held: breakdown suspected',
                now_s)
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
        self._output_peak_v = 0.0
        self._last_command_s = None
        self._last_update_s = now_s
        self._step.clear()
        self._oscillation.hold()
        self._last_monitor = None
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
        if self._fault is None or self._fault.code in RAMPED_FAULTS:
            target = self.target_v
            out = self._output_v
            if target > out:
                out = min(target, out + s.slew_rate_v_per_s * min(dt, RISE_INTERVAL_MAX_S))
            elif target < out:
                out = max(target, out - s.slew_rate_v_per_s * dt)
            self._output_v = min(out, s.v_sig_limit_v)
            self._track_output_fall(now_s)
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
    @staticmethod
    def _step_detector(s: HvSafetySettings) -> StepDetector:
        return StepDetector(s.breakdown_window_s, s.breakdown_reference_s)

    @staticmethod
    def _oscillation_detector(s: HvSafetySettings) -> OscillationDetector:
        return OscillationDetector(s.oscillation_rms_n, s.oscillation_window_s,
                                   s.oscillation_persist_s)

    def _track_output_fall(self, now_s: float) -> None:
        """Note when the output fell by more than ``hv_collapse_fraction`` from its peak."""
        out = self._output_v
        if out > self._output_peak_v:
            self._output_peak_v = out
        elif out < (1.0 - self._settings.hv_collapse_fraction) * self._output_peak_v:
            self._output_fell_s = now_s
            self._output_peak_v = out

    def _latch(self, code: FaultCode, reason: str, now_s: float) -> Fault | None:
        """Latch a fault: the output to 0 now, or (:data:`RAMPED_FAULTS`) down at the slew limit.

        The first cause stays latched; only a fault that steps to 0 replaces a ramped
        one whose ramp is still running (a breakdown during the ramp of an
        oscillation): its output steps to 0 too.
        """
        current = self._fault
        if current is not None and not (current.code in RAMPED_FAULTS and self._output_v > 0.0
                                        and code not in RAMPED_FAULTS):
            return None
        self._fault = Fault(code, reason, now_s)
        self.fault_count += 1
        self._fault_time_s = now_s
        self._target_v = 0.0
        if code in RAMPED_FAULTS and self._output_v > 0.0:
            self._zero_pending = True
            self._zero_time_s = None
            return self._fault
        self._output_v = 0.0
        self._zero_pending = False
        self._zero_time_s = now_s
        return self._fault


def _describe_ring(ring: Oscillation, s: HvSafetySettings) -> str:
    frequency = 'unknown frequency' if math.isnan(ring.frequency_hz) else f'{ring.frequency_hz:.1f} Hz'
    return (f'sustained oscillation of the force: {ring.amplitude_n:.3f} N amplitude at '
            f'{frequency} for {ring.duration_s:.2f} s (RMS above {s.oscillation_rms_n} N for '
            f'{s.oscillation_persist_s} s); output ramped down')


__all__ = [
    'AMPLIFIER_INPUT_RANGE_V', 'AMPLIFIER_MODEL', 'DISARM_HINT', 'FIXED_WHILE_ARMED', 'HV_SAFETY_PARAMS',
    'HV_COLLAPSE_OUTPUT_SETTLE_S', 'LOWER_IS_SAFER', 'MONITOR_CURRENT_TOLERANCE_A', 'MONITOR_GAP_MAX_S',
    'PAPER_C10_V_PER_V', 'PAPER_C11_V', 'RISE_INTERVAL_MAX_S',
    'RAMPED_FAULTS', 'Fault', 'FaultCode', 'HvSafety', 'HvSafetySettings', 'HvState', 'changed_settings',
    'describe_change', 'limits_in_force', 'loosened',
]

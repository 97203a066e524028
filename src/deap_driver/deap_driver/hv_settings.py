"""The settings of the HV safety core (:mod:`.hv_safety`) and the rules for changing them.

:class:`HvSafetySettings` holds the tunables (the ROS parameters of ``hv_amplifier``) and
the amplifier model of Eq. 12; :func:`loosened` says which changes make the bench less
safe (refused while the output is armed), :func:`changed_settings` and
:func:`limits_in_force` describe them for logs and diagnostics.
"""

from __future__ import annotations

from dataclasses import dataclass

from deap_common.params import param_specs, setting, validate_settings

# Eq. 12 fit of the paper: V_kv = C10 * V_sig + C11.
PAPER_C10_V_PER_V = 1071.0
PAPER_C11_V = 210.0


#: A monitored current below minus this is negative, not a monitor's offset [A].
MONITOR_CURRENT_TOLERANCE_A = 1.0e-6
#: Two monitor readings further apart than this are not compared for an HV collapse [s].
MONITOR_GAP_MAX_S = 0.1
#: An HV collapse is not judged for this long after the output itself fell by more than
#: ``hv_collapse_fraction`` [s]: a monitor reading shows what the amplifier was given some
#: time before it is read (a plant or board that was not run, a backlog on the wire), so a
#: pair of readings may straddle the output's own fall even when the output is low at both.
#: Longer than the lag of a monitor behind the output that latches no other fault (the
#: amplifier watchdog's 0.5 s), with the gap between two compared readings.
HV_COLLAPSE_OUTPUT_SETTLE_S = 1.0

AMPLIFIER_INPUT_RANGE_V = 10.0
"""Full scale of the amplifier input V_sig (0-10 V; about 0-10.9 kV through Eq. 12): a
command above it is invalid, not clamped."""


@dataclass(frozen=True)
class HvSafetySettings:
    """Tunables of the HV safety core (ROS parameters of ``hv_amplifier``)."""

    v_sig_max_v: float = setting(
        10.0, 'Absolute limit of the command at the amplifier input V_sig (the amplifier\'s '
        'input range is 0-10 V)', 'V', min=0.0, max=10.0)
    v_kv_max_v: float = setting(
        7450.0, 'Absolute limit of the high voltage V_kv; converted to a V_sig limit '
        'through Eq. 12 (the default film breaks down at 7.5 kV, paper Sec. 5.2; set this '
        'below the breakdown voltage of the film on the bench; at most the amplifier\'s '
        '10 kV full scale)', 'V', min=0.0, max=10000.0)
    c10_v_per_v: float = setting(
        PAPER_C10_V_PER_V, 'Gain C10 of the amplifier model Eq. 12, V_kv = C10*V_sig + C11 '
        '(the paper fits 1071; a 10 kV amplifier with a 10 V input has about 1000)',
        'V/V', min=500.0, max=2000.0)
    c11_v: float = setting(
        PAPER_C11_V, 'Offset C11 of the amplifier model Eq. 12 (the paper fits 210 V)', 'V',
        min=-1000.0, max=1000.0)
    slew_rate_v_per_s: float = setting(
        20.0, 'Largest rate of change of V_sig, up or down, whatever is commanded '
        '(20 V/s = 21 kV/s, about the amplifier\'s own slew; at most 100 V/s, five times it)',
        'V/s', min=0.01, max=100.0)
    command_timeout_s: float = setting(
        0.5, 'While armed, longer than this without a command latches a fault (at most 1 s: '
        'the board\'s own watchdog is 0.5 s, and a silent controller must not leave a live '
        'film unsupervised longer)', 's', min=0.02, max=1.0)
    sensor_timeout_s: float = setting(
        0.2, 'While armed, longer than this without a load-cell force sample '
        'latches a fault; arming needs a sample at most this old (at most 1 s, as the '
        'command timeout; at least four updates of the driver at its default 200 Hz)', 's',
        min=0.02, max=1.0)
    breakdown_force_jump_n: float = setting(
        0.5, 'Breakdown signature: a persistent step of the force, the mean over '
        'breakdown_window_s against the mean over the breakdown_reference_s before it, above '
        'this latches BREAKDOWN (at most 1 N: a breakdown of the default film drops the force '
        'by more than 1.3 N)', 'N', min=0.05, max=1.0)
    breakdown_window_s: float = setting(
        0.005, 'Length of the mean after a force step of the breakdown detector (at most '
        '10 ms: a breakdown must latch within 10 ms)', 's', min=0.001, max=0.01)
    breakdown_reference_s: float = setting(
        0.025, 'Length of the mean before a force step of the breakdown detector: one period '
        'of the clamp and load-cell mode (40 Hz with the default film), so that a ring '
        'averages out and is no step', 's', min=0.005, max=0.1)
    oscillation_rms_n: float = setting(
        0.1, 'A sustained oscillation: the RMS of the force high-passed at 5 Hz above this '
        'for oscillation_persist_s latches OSCILLATION and ramps the output down (0.1 N RMS '
        'is a ring of 0.28 N peak to peak; the load cell\'s noise is about 0.015 N RMS)',
        'N', min=0.02, max=0.5)
    oscillation_window_s: float = setting(
        0.5, 'Averaging time of the oscillation detector\'s mean square', 's',
        min=0.05, max=2.0)
    oscillation_persist_s: float = setting(
        1.0, 'How long the oscillation must last above oscillation_rms_n before it latches '
        '(longer than the step response of a set-point change)', 's', min=0.1, max=5.0)
    hv_collapse_fraction: float = setting(
        0.5, 'Breakdown signature: the monitored high voltage falling by more than this '
        'fraction between two monitor readings while the output is held (a short across the '
        'film) latches BREAKDOWN', '-', min=0.1, max=0.9)
    hv_collapse_min_v: float = setting(
        1000.0, 'The HV collapse is watched only from a monitored high voltage of at least '
        'this', 'V', min=100.0, max=10000.0)
    amplifier_rated_current_a: float = setting(
        5.0e-4, 'Rated output current of the amplifier: over_current_limit_a may not be set '
        'above it', 'A', min=1.0e-6, max=1.0e-2)
    over_current_limit_a: float = setting(
        2.0e-4, 'A monitored amplifier output current above this latches a fault (at most '
        'amplifier_rated_current_a)', 'A', min=1.0e-7, max=1.0e-2)

    def __post_init__(self) -> None:
        validate_settings(self)
        if self.v_kv_max_v <= self.c11_v:
            raise ValueError(
                f'v_kv_max_v = {self.v_kv_max_v} V must exceed c11_v = {self.c11_v} V '
                '(otherwise Eq. 12 allows no V_sig above 0)')
        if self.over_current_limit_a > self.amplifier_rated_current_a:
            raise ValueError(
                f'over_current_limit_a = {self.over_current_limit_a} A must not exceed '
                f'amplifier_rated_current_a = {self.amplifier_rated_current_a} A')

    @property
    def v_sig_limit_v(self) -> float:
        """The V_sig limit actually enforced: min(v_sig_max_v, (v_kv_max_v - C11)/C10)."""
        return min(self.v_sig_max_v, (self.v_kv_max_v - self.c11_v) / self.c10_v_per_v)

    def v_kv_of(self, v_sig_v: float) -> float:
        """Eq. 12: the high voltage for an amplifier input V_sig (0 when V_sig is 0)."""
        return self.c10_v_per_v * v_sig_v + self.c11_v if v_sig_v > 0.0 else 0.0


HV_SAFETY_PARAMS = param_specs(HvSafetySettings)



#: The safety settings whose lower value is the safer one: raising any of them while the
#: output is armed loosens a limit (a higher HV or V_sig limit, a faster slew, a longer
#: timeout, a higher trip threshold, a longer detection window or persistence).
LOWER_IS_SAFER: tuple[str, ...] = (
    'v_sig_max_v', 'v_kv_max_v', 'slew_rate_v_per_s', 'command_timeout_s', 'sensor_timeout_s',
    'breakdown_force_jump_n', 'breakdown_window_s', 'oscillation_rms_n', 'oscillation_window_s',
    'oscillation_persist_s', 'hv_collapse_fraction', 'hv_collapse_min_v',
    'amplifier_rated_current_a', 'over_current_limit_a')
#: Safety settings with no safer direction: any change of them while armed is refused.
FIXED_WHILE_ARMED: tuple[str, ...] = ('breakdown_reference_s',)
#: The amplifier model (Eq. 12): a change is refused while armed when it raises the V_sig limit.
AMPLIFIER_MODEL: tuple[str, ...] = ('c10_v_per_v', 'c11_v')

#: What an operator types to disarm (the way out named by a refusal).
DISARM_HINT = 'disarm first: ros2 lifecycle set /hv_amplifier deactivate'


def _unit(name: str) -> str:
    return next((spec.unit for spec in HV_SAFETY_PARAMS if spec.name == name), '')


def describe_change(name: str, old: float, new: float) -> str:
    """``'v_kv_max_v 7450 -> 9500 V'``: one setting's change, for logs and refusals."""
    unit = _unit(name)
    return f'{name} {old:g} -> {new:g}{" " + unit if unit else ""}'


def loosened(old: HvSafetySettings, new: HvSafetySettings) -> list[str]:
    """The changes from ``old`` to ``new`` that make the bench less safe, described.

    A setting of :data:`LOWER_IS_SAFER` raised, one of :data:`FIXED_WHILE_ARMED`
    changed, or an amplifier model (:data:`AMPLIFIER_MODEL`) that raises the
    enforced V_sig limit :attr:`HvSafetySettings.v_sig_limit_v`.
    """
    out = [describe_change(n, getattr(old, n), getattr(new, n))
           for n in LOWER_IS_SAFER if getattr(new, n) > getattr(old, n)]
    out += [describe_change(n, getattr(old, n), getattr(new, n))
            for n in FIXED_WHILE_ARMED if getattr(new, n) != getattr(old, n)]
    model_changed = any(getattr(new, n) != getattr(old, n) for n in AMPLIFIER_MODEL)
    if model_changed and new.v_sig_limit_v > old.v_sig_limit_v:
        changes = ', '.join(describe_change(n, getattr(old, n), getattr(new, n))
                            for n in AMPLIFIER_MODEL if getattr(new, n) != getattr(old, n))
        out.append(f'{changes} (raises the V_sig limit {old.v_sig_limit_v:.4f} -> '
                   f'{new.v_sig_limit_v:.4f} V)')
    return out


def limits_in_force(s: HvSafetySettings) -> str:
    """The limits a run has, in one line (the diagnostics' ``limits``, the change log)."""
    return (f'HV {s.v_kv_max_v:g} V (V_sig {s.v_sig_limit_v:.4f} V), slew '
            f'{s.slew_rate_v_per_s:g} V/s, command timeout {s.command_timeout_s:g} s, '
            f'sensor timeout {s.sensor_timeout_s:g} s, breakdown step {s.breakdown_force_jump_n:g} N, '
            f'oscillation {s.oscillation_rms_n:g} N RMS for {s.oscillation_persist_s:g} s, '
            f'over-current {s.over_current_limit_a * 1e6:g} uA')


def changed_settings(old: HvSafetySettings, new: HvSafetySettings) -> list[str]:
    """Every safety setting that differs between ``old`` and ``new``, described."""
    return [describe_change(spec.name, getattr(old, spec.name), getattr(new, spec.name))
            for spec in HV_SAFETY_PARAMS if getattr(new, spec.name) != getattr(old, spec.name)]

"""The controller node's tunables as ParamSpecs, and the laws they build (no rclpy).

The node's own settings (command limits, the amplifier model of Eq. 12, the
set-point checks, the measurement low-pass) are :data:`NODE_LAW_PARAMS`. Each
control law found in the entry-point group ``deap_control.laws``
(:mod:`deap_control.laws.registry`) adds its own under its name: ``pid.*``,
``nonlinear.*``, ``feedforward.*``, ``creep_compensated.*``, and those of any
law a lab installs. Every law keeps its own gains (§5.3 tunes each at the
calibration force); switching ``controller_type`` picks the other set,
bumplessly. Everything here is validated the same way whether it comes from
a YAML file, ``--ros-args -p`` or ``ros2 param set``.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from dataclasses import dataclass
from typing import Any

from deap_common.params import ParamSpec
from deap_control.laws import ControlLaw, LawContext, LawRegistry, OutputLimits
from deap_control.laws.film_model import thickness_table
from deap_model import DEFAULT_PARAMETERS, Parameters, reachable_force_range_n

NODE_LAW_PARAMS: tuple[ParamSpec, ...] = (
    # defaults: config/force_controller.yaml (tests/test_config_files.py checks they agree)
    ParamSpec('amplifier_gain_c10', 1071.0, 'C10 of the amplifier model Eq. 12 (used by Eq. 18 '
              'and the feedforward)', 'V/V', min=1.0, max=10000.0),
    ParamSpec('amplifier_offset_c11_v', 210.0, 'C11 of the amplifier model Eq. 12 (used by Eq. 18 '
              'and the feedforward)', 'V', min=-1000.0, max=1000.0),
    ParamSpec('command_min_v', 0.0, 'Lowest command V_sig', 'V', min=0.0, max=10.0),
    ParamSpec('command_max_v', 10.0, 'Highest command V_sig (the HV driver has its own limit)',
              'V', min=0.0, max=10.0),
    ParamSpec('command_rate_limit_v_per_s', 0.0, 'Largest rate of change of the command; 0 = none',
              'V/s', min=0.0, max=10000.0),
    ParamSpec('max_dt_s', 0.1, 'A longer gap between load-cell stamps re-synchronises the law',
              's', min=1e-4, max=10.0),
    ParamSpec('setpoint_min_n', 2.0, 'Set points below this are refused', 'N',
              min=0.0, max=100.0),
    ParamSpec('setpoint_max_n', 5.0, 'Set points above this are refused', 'N',
              min=0.0, max=100.0),
    ParamSpec('breakdown_margin', 0.01, 'A set point is refused when the film model says it '
              'needs a voltage within this fraction of the breakdown voltage', '',
              min=0.0, max=0.5),
    ParamSpec('measurement_lowpass_hz', 3.0, 'Cut-off of the first-order low-pass on the measured '
              'force before the law sees it (the load cell publishes it raw); 0 = off', 'Hz',
              min=0.0, max=500.0),
    ParamSpec('sensor_timeout_s', 0.15, 'No load-cell sample for this long: command 0 and report '
              'a fault until data returns and a new set point arrives (below the HV driver\'s '
              '0.2 s, so that the controller goes to 0 first; at most 1 s, as the driver\'s)', 's',
              min=0.001, max=1.0),
)
"""The node's settings shared by every law (not under a law's prefix)."""


def discover_laws() -> LawRegistry:
    """The laws of the entry-point group ``deap_control.laws`` on ``sys.path``.

    ``pid`` and ``nonlinear`` are entries of this package's own ``setup.py``;
    when the installed metadata lacks them (a stale build), they are registered
    from this package directly.
    """
    from deap_control.laws import NonlinearController, PidController
    from deap_control.laws.registry import load_entry
    found = LawRegistry.discover()
    missing = [(name, law) for name, law in (('pid', PidController), ('nonlinear', NonlinearController))
               if name not in found.names]
    if not missing:
        return found
    return LawRegistry([*(load_entry(n, f'{law.__module__}:{law.__qualname__}', lambda law=law: law)
                          for n, law in missing), *found.entries])


def controller_params(registry: LawRegistry) -> tuple[ParamSpec, ...]:
    """Every tunable of the node for the laws of ``registry``: the law choice, each loaded
    law's under its prefix, then the shared settings."""
    names = registry.names
    return (
        ParamSpec('controller_type', 'pid', 'Control law, one of the entry-point group '
                  'deap_control.laws: pid (Eqs. 10-11), nonlinear (Eqs. 16-19), feedforward '
                  '(model inverse + PID), creep_compensated (nonlinear + Prony creep feed-forward), '
                  'or a lab\'s own', choices=names),
        *registry.specs(),
        *NODE_LAW_PARAMS,
    )


LAWS: LawRegistry = discover_laws()
"""The laws installed where this module was imported."""

CONTROLLER_PARAMS: tuple[ParamSpec, ...] = controller_params(LAWS)
"""The node's tunables for :data:`LAWS` (what ``tools/param_table.py`` lists)."""


AMPLIFIER_STATUS_TIMEOUT_S = 1.0
"""A live ``/hv_amplifier/status`` older than this no longer counts as live (the HV
driver sends one at 50 Hz while live)."""


@dataclass(frozen=True)
class AmplifierLimits:
    """What the HV driver does to every command (from its ``/hv_amplifier/status``).

    Attributes:
        v_sig_limit_v: the V_sig it clamps every command to [V].
        slew_rate_v_per_s: the largest rate of change of V_sig it lets through [V/s].
    """

    v_sig_limit_v: float
    slew_rate_v_per_s: float


def limits(values: Mapping[str, Any], amplifier: AmplifierLimits | None = None) -> OutputLimits:
    """The law's output limits: the node's own, tightened to what the HV driver applies.

    With ``amplifier`` the command range ends at the driver's V_sig clamp and the rate
    limit is the driver's slew (or the node's own rate limit, if lower): the law's
    model of the actuator is then the driver itself, so its back-calculation
    anti-windup tracks what the amplifier really gets, not the 0-10 V input range.
    """
    min_v, max_v = values['command_min_v'], values['command_max_v']
    rate = values['command_rate_limit_v_per_s']
    if amplifier is not None:
        max_v = max(min(max_v, amplifier.v_sig_limit_v), min_v + 1e-6)
        slew = amplifier.slew_rate_v_per_s
        if slew > 0.0:
            rate = slew if rate <= 0.0 else min(rate, slew)
    return OutputLimits(min_v=min_v, max_v=max_v, max_rate_v_per_s=rate,
                        max_dt_s=values['max_dt_s'])


def law_context(values: Mapping[str, Any], film: Parameters = DEFAULT_PARAMETERS,
                thickness=None, amplifier: AmplifierLimits | None = None) -> LawContext:
    """What every law shares, from the node's values, its film model and, when known,
    the HV driver's limits (:func:`limits`)."""
    return LawContext(limits=limits(values, amplifier), amplifier_gain_c10=values['amplifier_gain_c10'],
                      amplifier_offset_c11_v=values['amplifier_offset_c11_v'], film=film,
                      thickness=thickness if thickness is not None else thickness_table(film))


def build_law(values: Mapping[str, Any], film: Parameters = DEFAULT_PARAMETERS,
              thickness=None, registry: LawRegistry | None = None) -> ControlLaw:
    """The law ``values['controller_type']`` names, with its values and the shared settings.

    Raises:
        ValueError: the law is unknown, could not be loaded, or refuses its values.
    """
    registry = LAWS if registry is None else registry
    return registry.build(values['controller_type'], values, law_context(values, film, thickness))


#: The controller's safety parameters and their safer direction: while the amplifier is live
#: a change the other way is refused (as the HV driver's, deap_driver.hv_safety). The output
#: limits (command_max_v, command_rate_limit_v_per_s) shape the law's command; the HV driver
#: enforces the safety limits on the output, so they stay free.
SAFETY_PARAMS_SAFER: dict[str, str] = {
    'setpoint_min_n': 'higher', 'setpoint_max_n': 'lower', 'breakdown_margin': 'higher',
    'sensor_timeout_s': 'lower'}

#: What an operator types to disarm (the way out named by a refusal).
DISARM_HINT = 'disarm first: ros2 lifecycle set /hv_amplifier deactivate'


def loosened(old: Mapping[str, Any], new: Mapping[str, Any]) -> list[str]:
    """The changes of the controller's safety parameters from ``old`` to ``new`` that loosen
    them (a wider set-point range, a thinner breakdown margin, a longer sensor timeout)."""
    out = []
    for name, safer in SAFETY_PARAMS_SAFER.items():
        a, b = old[name], new[name]
        if (b < a) if safer == 'higher' else (b > a):
            out.append(f'{name} {a:g} -> {b:g}')
    return out


def live_refusal(old: Mapping[str, Any], new: Mapping[str, Any], actuator_live: bool) -> str | None:
    """Why ``new`` may not replace ``old`` while the amplifier is live, or None."""
    looser = loosened(old, new) if actuator_live else []
    if not looser:
        return None
    return (f'refused while the amplifier is live: {"; ".join(looser)} would loosen a safety '
            f'limit of the controller; {DISARM_HINT}')


def check(values: Mapping[str, Any], film: Parameters = DEFAULT_PARAMETERS, *,
          thickness=None, registry: LawRegistry | None = None,
          laws: Collection[str] | None = None) -> str | None:
    """Why this full set of values cannot run, or None (cross-parameter rules).

    The law ``controller_type`` names must be loadable and build from its
    values; so must every law in ``laws`` (default: every loaded law).
    """
    registry = LAWS if registry is None else registry
    if values['setpoint_min_n'] >= values['setpoint_max_n']:
        return (f'setpoint_min_n ({values["setpoint_min_n"]} N) must be below setpoint_max_n '
                f'({values["setpoint_max_n"]} N)')
    try:
        context = law_context(values, film, thickness)
    except ValueError as exc:
        return str(exc)
    active = values['controller_type']
    reason = registry.why_not(active)
    if reason is not None:
        return reason
    names = [n for n in registry.names if registry.why_not(n) is None] if laws is None else laws
    for name in dict.fromkeys([active, *names]):
        if registry.why_not(name) is not None:
            continue
        try:
            registry.build(name, values, context)
        except ValueError as exc:
            return str(exc)
    return None


def reachable_range_n(values: Mapping[str, Any], film: Parameters = DEFAULT_PARAMETERS
                      ) -> tuple[float, float]:
    """Forces the film model says can be held below breakdown (with the margin) [N]."""
    return reachable_force_range_n(film, margin_fraction=values['breakdown_margin'])

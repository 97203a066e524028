"""The feedforward and creep_compensated laws, offline (no ROS).

Their models are checked against the plant's own physics (the static film of
Eqs. 1, 9, 12, 13 and the viscoelastic creep of deap_sim.plant.Plant), then
the laws' targets (deap_analysis.law_comparison.target_verdicts) are checked
on the paper's staircase and a hold of the last level, against the nonlinear
law, on the noise-free bench.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from deap_analysis.law_comparison import compare_laws, format_table, target_verdicts
from deap_control import settings
from deap_control.laws import CreepPredictor
from deap_control.laws.creep import creep_kernel
from deap_control.laws.film_model import FilmInverse, thickness_table
from deap_model import DEFAULT_PARAMETERS, pretension_force_n, static_force_n, v_sig_for_voltage
from deap_sim.closed_loop import Staircase, simulate
from deap_sim.plant import Plant

NOISE_FREE = DEFAULT_PARAMETERS.replace(load_cell_noise_rms_v=0.0)
DEFAULTS = {spec.name: spec.default for spec in settings.CONTROLLER_PARAMS}


def build(name: str, **own):
    values = {**DEFAULTS, **{f'{name}.{k}': v for k, v in own.items()}, 'controller_type': name}
    return settings.build_law(values)


@pytest.mark.parametrize('force_n', [4.3, 4.0, 3.1, 2.5])
def test_film_inverse_gives_the_static_force(force_n):
    film = FilmInverse(DEFAULT_PARAMETERS, thickness_table(DEFAULT_PARAMETERS))
    v = film.high_voltage_for_force_v(film.mechanical_force_n - force_n)
    assert static_force_n(v) == pytest.approx(force_n, abs=2e-5)     # 20 uN of 3 mN band
    assert film.high_voltage_for_force_v(-1.0) == 0.0


def test_creep_predictor_follows_the_plants_creep():
    """Driven with the plant's own Eq. 13 force, the predictor's drop is the plant's."""
    plant = Plant(NOISE_FREE, seed=0)
    predictor = CreepPredictor(creep_kernel(NOISE_FREE))
    f_mech = pretension_force_n(NOISE_FREE)
    v_sig = v_sig_for_voltage(6000.0)
    last_drop_n, errors = 0.0, []
    for k in range(30001):                     # 30 s at 1 kHz, a step to 6 kV at 1 s
        t = k * 1e-3
        predictor.advance(t)                   # the force of the last sample held until now:
        errors.append(abs(predictor.total_drop_n - last_drop_n))   # what the plant computed for it
        plant.step(v_sig if t >= 1.0 else 0.0, True)
        predictor.apply(plant.state.electrostatic_force_n)
        last_drop_n = f_mech - plant.state.force_n
    assert max(errors) < 1e-9
    kappa = NOISE_FREE.electrostatic_creep_fraction
    f_es = plant.state.electrostatic_force_n
    # after 29 s the fast and middle terms (1.5 s, 15 s) have crept, the 90 s one partly
    assert 0.6 * kappa * f_es < predictor.history_drop_n < kappa * f_es
    assert predictor.total_drop_n == pytest.approx(f_es + predictor.history_drop_n, rel=1e-3)


def test_creep_compensation_gain_zero_is_the_nonlinear_law():
    profile = Staircase((4.3, 3.7), dwell_s=1.0, lead_in_s=1.0)
    plain = simulate(build('nonlinear'), profile, params=NOISE_FREE)
    off = simulate(build('creep_compensated', creep_compensation_gain=0.0), profile, params=NOISE_FREE)
    assert np.allclose(plain.command_v, off.command_v, rtol=0.0, atol=1e-12)
    on = simulate(build('creep_compensated'), profile, params=NOISE_FREE)
    assert not np.allclose(plain.command_v, on.command_v, atol=1e-4)


def test_feedforward_applies_the_model_voltage_along_a_half_cosine():
    law = build('feedforward', creep_compensation_gain=0.0, transition_time_s=0.1)
    film = FilmInverse(DEFAULT_PARAMETERS, thickness_table())
    law.reset(command_v=1.0)
    law.update(4.3, 4.3, 0.0)                  # first step: from the force it measures
    assert law.shaped_setpoint_n == 4.3
    shaped = []
    for k in range(1, 151):
        law.update(4.0, 4.3, k * 1e-3)
        shaped.append(law.shaped_setpoint_n)
    # the transition starts at the first sample of the new set point (t = 1 ms) ...
    assert shaped[0] == 4.3
    assert shaped[50] == pytest.approx(4.15, abs=1e-9)   # ... is half way 50 ms later ...
    assert shaped[99] > 4.0 and shaped[100:] == pytest.approx([4.0] * 50)   # ... there at 100 ms
    assert np.all(np.diff(shaped) <= 0.0)
    assert law.feedforward_v == pytest.approx(film.high_voltage_for_force_v(film.mechanical_force_n - 4.0))


def test_targets_on_the_staircase_and_a_hold():
    """The laws' targets, noise-free, with a 20 s hold (bench/four_laws.py holds 60 s)."""
    figures = compare_laws(('nonlinear', 'feedforward', 'creep_compensated'), params=NOISE_FREE,
                           hold_s=20.0)
    print(format_table(figures))
    verdicts = target_verdicts(figures)
    assert len(verdicts) == 4
    for what, ok, detail in verdicts:
        assert ok, f'{what}: {detail}'
    by = {f.name: f for f in figures}
    # every law holds the force: the command drifts alike (the film creeps, Figs. 10-11) ...
    nl, cc = by['nonlinear'].hold, by['creep_compensated'].hold
    assert cc.command_drift_v == pytest.approx(nl.command_drift_v, rel=0.1) and nl.command_drift_v < -0.02
    # ... the nonlinear law through its integral, the compensated law through its model
    assert abs(nl.i_term_drift_v) > 0.5 * abs(nl.command_drift_v) * 1.071
    assert all(math.isnan(f.breakdown_time_s) for f in figures)

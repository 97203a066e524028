"""Identifying the film model from an open-loop ramp: ``identify`` on a ramp of the
simulated plant, stepped offline, recovers the plant's true parameters; bad input ends with a
message and exit code 1, and nothing is written."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from deap_analysis import load_run
from deap_analysis.identification import IdentificationError, identify, quasi_static_error
from deap_analysis.identify_cli import main
from deap_analysis.synthetic import simulated_voltage_ramp, write_staircase_run, write_voltage_ramp_run
from deap_control.laws import NonlinearController, NonlinearSettings, PidGains
from deap_control.laws.film_model import mechanical_force_n, thickness_table
from deap_model import DEFAULT_PARAMETERS, load_parameters_yaml, prestretched_film
from deap_sim.closed_loop import PAPER_STAIRCASE, simulate, step_metrics
from deap_testing.shipped_laws import GAIN_NAMES, defaults, limits_from_config

TRUE = DEFAULT_PARAMETERS
#: A base file that is wrong in everything the ramp determines.
WRONG_BASE = TRUE.replace(relative_permittivity=4.0, electrostatic_creep_fraction=0.08, ogden_mu1_pa=35e3,
                          amplifier_gain_c10=1000.0, amplifier_offset_c11_v=150.0)


@pytest.fixture(scope='module')
def ramp_bag(tmp_path_factory):
    d = tmp_path_factory.mktemp('ramp')
    ramp = simulated_voltage_ramp(TRUE)  # the demo's voltage_ramp: V_sig 0 -> 8 V over 47 s, to breakdown
    assert ramp['breakdown'].any()
    return write_voltage_ramp_run(d / 'open_loop', ramp), ramp


def c_es(params) -> float:
    return prestretched_film(params).electrostatic_coefficient


def test_identify_recovers_the_plant_within_5_percent(ramp_bag):
    bag, ramp = ramp_bag
    found = identify(load_run(bag), WRONG_BASE)
    p = found.params
    relative = {
        'C10': p.amplifier_gain_c10 / TRUE.amplifier_gain_c10,
        'C11': p.amplifier_offset_c11_v / TRUE.amplifier_offset_c11_v,
        'pre-tension': prestretched_film(p).pretension_force_n / prestretched_film(TRUE).pretension_force_n,
        'x0 eps (Eq. 13)': c_es(p) / c_es(TRUE),
        'creep fraction': p.electrostatic_creep_fraction / TRUE.electrostatic_creep_fraction,
    }
    for name, ratio in relative.items():
        assert abs(ratio - 1) < 0.05, f'{name}: {ratio - 1:+.2%}'
    v = np.linspace(0.0, float(ramp['voltage_v'].max()), 25)
    assert quasi_static_error(p, TRUE, v) < 0.01  # the static F(V) over the ramp
    assert found.film.rms_error_n < 1.2 * 6.7e-3  # the load cell's noise, no more
    assert found.film.binned_rms_error_n < 3e-3


def test_cli_writes_a_film_params_file_the_controller_reads(ramp_bag, tmp_path, capsys):
    bag, _ = ramp_bag
    out = tmp_path / 'film.yaml'
    assert main([str(bag), '-o', str(out)]) == 0
    printed = capsys.readouterr().out
    assert 'C10 =' in printed and 'max' in printed and 'RMS' in printed and str(out) in printed
    p = load_parameters_yaml(out)
    assert p.relative_permittivity == pytest.approx(TRUE.relative_permittivity, rel=0.05)
    assert p.prestretch_x == TRUE.prestretch_x  # the base's geometry kept


def nonlinear_for(params) -> NonlinearController:
    d = defaults()
    n = d['nonlinear']
    settings = NonlinearSettings(
        mechanical_force_n=mechanical_force_n(params), calibration_force_n=n['calibration_force_n'],
        amplifier_gain_c10=params.amplifier_gain_c10, amplifier_offset_c11_v=params.amplifier_offset_c11_v,
        min_electrostatic_force_n=n['min_electrostatic_force_n'], force_filter_s=n['force_filter_s'])
    return NonlinearController(PidGains(**{k: n[k] for k in GAIN_NAMES}), settings, thickness_table(params),
                               limits_from_config())


def test_the_nonlinear_law_with_the_identified_film_does_as_well(ramp_bag):
    bag, _ = ramp_bag
    identified = identify(load_run(bag), DEFAULT_PARAMETERS).params
    results = {}
    for name, film in (('defaults', DEFAULT_PARAMETERS), ('identified', identified)):
        run = simulate(nonlinear_for(film), PAPER_STAIRCASE, params=TRUE.replace(load_cell_noise_rms_v=0.0))
        results[name] = step_metrics(run, PAPER_STAIRCASE)
    for d, i in zip(results['defaults'], results['identified']):
        assert math.isfinite(i.settling_time_s)
        assert i.settling_time_s <= d.settling_time_s * 1.05 + 0.01
        assert i.overshoot_pct <= d.overshoot_pct + 0.5


# --------------------------------------------------------------------------- bad input
def run_cli(args, tmp_path, capsys) -> tuple[int, str, Path]:
    out = tmp_path / 'film.yaml'
    rc = main([*map(str, args), '-o', str(out)])
    captured = capsys.readouterr()
    assert 'Traceback' not in captured.err + captured.out
    return rc, captured.err, out


def test_a_bag_without_the_topics_is_refused(tmp_path, capsys):
    bag = write_staircase_run(tmp_path / 'no_ramp', duration_s=2.0)  # wrench and voltage, but ...
    from deap_bag import BagWriter, bench_typestore
    store = bench_typestore()
    only_sp = tmp_path / 'setpoint_only'
    with BagWriter(only_sp, fsync=False) as w:
        data = store.serialize_cdr(store.types['std_msgs/msg/Float64'](data=2.0), 'std_msgs/msg/Float64')
        for i in range(50):
            w.write('/force_setpoint', data, 10**18 + i * 10**6, msgtype='std_msgs/msg/Float64')
    rc, err, out = run_cli([only_sp], tmp_path, capsys)
    assert rc == 1 and '/load_cell/wrench' in err and '/hv_amplifier/voltage' in err and not out.exists()
    rc, err, out = run_cli([tmp_path / 'missing'], tmp_path, capsys)
    assert rc == 1 and 'does not exist' in err and not out.exists()
    assert bag.exists()


def test_a_ramp_that_never_rises_is_refused(tmp_path, capsys):
    flat = simulated_voltage_ramp(TRUE, v_sig_to_v=0.0, duration_s=5.0)  # V_sig held at 0: 210 V
    bag = write_voltage_ramp_run(tmp_path / 'flat', flat)
    rc, err, out = run_cli([bag], tmp_path, capsys)
    assert rc == 1 and 'never rises' in err and not out.exists()


def test_a_fit_that_does_not_explain_the_data_is_refused(tmp_path, capsys):
    ramp = simulated_voltage_ramp(TRUE, duration_s=10.0, v_sig_to_v=5.0)
    # a force that *rises* with the voltage: no film of Eqs. 9, 13 does that
    ramp['measured_force_n'] = 4.0 + 2.0 * (ramp['voltage_v'] / 5000.0) ** 2 + np.random.default_rng(0).normal(
        0.0, 6.7e-3, ramp['t_s'].shape)
    bag = write_voltage_ramp_run(tmp_path / 'wrong', ramp)
    rc, err, out = run_cli([bag], tmp_path, capsys)
    assert rc == 1 and 'does not fit' in err and not out.exists()
    with pytest.raises(IdentificationError):
        identify(load_run(bag), TRUE)

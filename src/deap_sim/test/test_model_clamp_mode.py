"""The clamp mode between the film's force and the force the load cell senses (deap_model.clamp_mode)."""

import math

import numpy as np
import pytest

from deap_model import DEFAULT_PARAMETERS, Parameters, pretension_force_n, v_sig_for_voltage
from deap_model.clamp_mode import ClampMode, clamp_mode_transition
from deap_sim.plant import Plant

P = DEFAULT_PARAMETERS


def second_order_step(t: float, f_n: float, zeta: float) -> float:
    """Unit step response of w²/(s² + 2 zeta w s + w²), underdamped (textbook formula)."""
    w = 2.0 * math.pi * f_n
    wd = w * math.sqrt(1.0 - zeta * zeta)
    return 1.0 - math.exp(-zeta * w * t) * (math.cos(wd * t) + zeta / math.sqrt(1.0 - zeta * zeta)
                                            * math.sin(wd * t))


@pytest.mark.parametrize('f_n, zeta, dt', [(40.0, 0.03, 1e-3), (8.0, 0.1, 1e-3), (40.0, 0.03, 7e-3)])
def test_step_response_is_exact_at_the_samples(f_n, zeta, dt):
    mode = ClampMode(f_n, zeta, force_n=0.0)
    for k in range(1, 300):
        assert mode.step(1.0, dt) == pytest.approx(second_order_step(k * dt, f_n, zeta), abs=1e-12)


def test_transition_matrix_of_an_undamped_mode():
    # zeta = 0: exp(A h) = [[cos wh, sin(wh)/w], [-w sin wh, cos wh]]
    w, h = 2.0 * math.pi * 10.0, 1e-3
    p00, p01, p10, p11 = clamp_mode_transition(10.0, 0.0, h)
    assert (p00, p01, p10, p11) == pytest.approx(
        (math.cos(w * h), math.sin(w * h) / w, -w * math.sin(w * h), math.cos(w * h)), rel=1e-12)


def test_undamped_mode_keeps_its_amplitude_and_overdamped_one_never_overshoots():
    ring = ClampMode(25.0, 0.0, force_n=0.0)
    ys = [ring.step(1.0, 1e-3) for _ in range(4000)]
    assert max(ys[-1000:]) == pytest.approx(2.0, abs=1e-3)     # 0 -> 2 -> 0 ... forever
    assert min(ys[-1000:]) == pytest.approx(0.0, abs=1e-3)
    slow = ClampMode(25.0, 2.0, force_n=0.0)
    ys = [slow.step(1.0, 1e-3) for _ in range(2000)]
    assert all(b >= a for a, b in zip(ys, ys[1:])) and ys[-1] == pytest.approx(1.0, abs=1e-9)


def test_rigid_path_and_reset():
    rigid = ClampMode(0.0, 0.03, force_n=4.0)
    assert rigid.force_n == 4.0 and rigid.rate_n_per_s == 0.0
    assert rigid.step(3.0, 1e-3) == 3.0
    mode = ClampMode(40.0, 0.03, force_n=4.0)
    mode.step(3.0, 1e-3)
    assert mode.force_n != 3.0 and mode.rate_n_per_s < 0.0
    mode.reset(2.5)
    assert (mode.force_n, mode.rate_n_per_s) == (2.5, 0.0)
    assert mode.step(2.5, 1e-3) == pytest.approx(2.5, abs=1e-15)   # at rest it stays at rest


def test_bad_arguments_name_themselves():
    with pytest.raises(ValueError, match='frequency_hz'):
        ClampMode(-1.0, 0.03)
    with pytest.raises(ValueError, match='damping_ratio'):
        ClampMode(40.0, math.nan)
    with pytest.raises(ValueError, match='force_n'):
        ClampMode(40.0, 0.03, force_n=math.inf)
    with pytest.raises(ValueError, match='frequency_hz'):
        clamp_mode_transition(0.0, 0.03, 1e-3)
    with pytest.raises(ValueError, match='dt_s'):
        clamp_mode_transition(40.0, 0.03, 0.0)
    for name, value in (('clamp_mode_frequency_hz', -1.0), ('clamp_mode_damping_ratio', -0.1),
                        ('clamp_mode_damping_ratio', 11.0)):
        with pytest.raises(ValueError, match=name):
            Parameters(**{name: value})


# ------------------------------------------------------------------ in the plant
INSTANT = P.replace(load_cell_noise_rms_v=0.0, electrostatic_creep_fraction=0.0, amplifier_tau_s=0.0,
                    amplifier_slew_v_per_s=1e9)


def ringing_after_a_voltage_step(params: Parameters) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
    """(t, film force, sensed force, force before, force after) for 0 -> 4 kV in one step."""
    plant = Plant(params)
    for _ in range(500):
        plant.step(0.0, True)               # 210 V (C11), at rest
    before = plant.state.force_n
    v_sig = v_sig_for_voltage(4000.0, params)
    t, film, sensed = [], [], []
    for k in range(1, 1001):
        plant.step(v_sig, True)
        s = plant.state
        t.append(k * 1e-3)
        film.append(s.force_n)
        sensed.append(s.load_cell_force_n)
    return np.array(t), np.array(film), np.array(sensed), before, film[-1]


def test_plant_sensed_force_rings_at_the_mode_frequency_with_its_damping():
    f_n, zeta = P.clamp_mode_frequency_hz, P.clamp_mode_damping_ratio
    t, film, sensed, before, after = ringing_after_a_voltage_step(INSTANT)
    # the film's force (ground truth) steps at once; the load cell rings about it
    assert np.all(film == after)
    x = sensed - after
    peaks = np.flatnonzero((x[1:-1] > x[:-2]) & (x[1:-1] >= x[2:])) + 1
    peaks = peaks[x[peaks] > 0.0]
    period_s = float(np.mean(np.diff(t[peaks[:6]])))
    # damped frequency f_d = f_n sqrt(1 - zeta^2), to a sample of the peak times
    assert 1.0 / period_s == pytest.approx(f_n * math.sqrt(1.0 - zeta * zeta), abs=0.5)
    # logarithmic decrement between successive positive peaks: 2 pi zeta / sqrt(1 - zeta^2)
    decrement = float(np.mean(np.log(x[peaks[:5]] / x[peaks[1:6]])))
    assert decrement == pytest.approx(2.0 * math.pi * zeta / math.sqrt(1.0 - zeta * zeta), rel=0.05)
    # first overshoot ~ exp(-pi zeta / sqrt(1 - zeta^2)) of the step (it rings about the new force)
    assert -x.min() / (before - after) == pytest.approx(math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2)),
                                                         rel=0.02)
    # after 1 s only the envelope exp(-zeta w t) of the ringing is left
    envelope = math.exp(-zeta * 2.0 * math.pi * f_n * t[-1]) * (before - after)
    assert abs(sensed[-1] - after) <= 1.05 * envelope


def test_reading_is_the_sensed_force_and_rigid_mount_is_the_film_force():
    plant = Plant(INSTANT)
    c2 = INSTANT.load_cell_sensitivity_v_per_n
    lsb_n = 2.0 * INSTANT.adc_range_v / 2 ** INSTANT.adc_bits / c2
    v_sig = v_sig_for_voltage(4000.0, INSTANT)
    for _ in range(30):
        reading = plant.step(v_sig, True)
        s = plant.state
        assert reading / c2 == pytest.approx(s.load_cell_force_n, abs=lsb_n)
    assert abs(s.load_cell_force_n - s.force_n) > 0.1       # still ringing after 30 ms
    rigid = Plant(INSTANT.replace(clamp_mode_frequency_hz=0.0))
    for _ in range(30):
        rigid.step(v_sig, True)
        assert rigid.state.load_cell_force_n == rigid.state.force_n


def test_at_rest_the_load_cell_senses_the_pretension():
    plant = Plant(P)
    assert plant.state.load_cell_force_n == pytest.approx(pretension_force_n(P))
    for _ in range(100):
        plant.step(0.0, False)
    assert plant.state.load_cell_force_n == pytest.approx(pretension_force_n(P), abs=1e-12)


def test_breakdown_still_shows_as_a_fast_jump_of_the_sensed_force():
    """The HV driver latches BREAKDOWN on a 0.5 N spread within 10 ms of the raw force."""
    plant = Plant(P.replace(load_cell_noise_rms_v=0.0))
    v_sig = 9.0                         # target 9849 V: through breakdown at ~7.5 kV
    sensed = []
    while not plant.breakdown:
        plant.step(v_sig, True)
        sensed.append(plant.state.load_cell_force_n)
    before = sensed[-1]
    for _ in range(10):
        plant.step(v_sig, True)
        sensed.append(plant.state.load_cell_force_n)
    residual = 0.25 * pretension_force_n(P)
    assert plant.state.force_n == pytest.approx(residual)
    assert max(sensed[-11:]) - min(sensed[-11:]) > 0.5
    assert before - residual > 1.0

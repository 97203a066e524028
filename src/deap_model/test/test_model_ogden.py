"""Eq. 20 (Ogden), its biaxial and tangent forms, the fit, and the Sec. 5.1 stretch test."""

import math
import time

import numpy as np
import pytest
from scipy.optimize import brentq

from deap_model import (
    DEFAULT_PARAMETERS,
    OgdenModel,
    fit_ogden,
    ogden_stress_pa,
    prestretched_film,
    simulate_stretch_test,
)

M = OgdenModel(1.0e4, 2.0, 100.0, 4.0)


def test_eq20_by_hand():
    # lambda = 2: 1e4 (4 - 2^-1) + 100 (16 - 2^-2) = 35000 + 1575 = 36575 Pa
    assert ogden_stress_pa(2.0, 1.0e4, 2.0, 100.0, 4.0) == pytest.approx(36575.0, rel=1e-12)
    assert M.stress_pa(2.0) == pytest.approx(36575.0, rel=1e-12)
    assert M.nominal_stress_pa(2.0) == pytest.approx(36575.0 / 2.0, rel=1e-12)
    assert M.stress_pa(1.0) == 0.0


def test_eq20_vectorised_and_compressive_below_one():
    s = M.stress_pa(np.array([0.5, 1.0, 2.0]))
    assert s.shape == (3,)
    assert s[0] < 0.0 and s[1] == 0.0
    assert s[2] == pytest.approx(36575.0, rel=1e-12)


def test_shear_modulus_by_hand():
    assert M.shear_modulus_pa == pytest.approx(0.5 * (1e4 * 2 + 100 * 4), rel=1e-12)  # 10200 Pa


def test_biaxial_stress_by_hand():
    # lambda_x = 2, lambda_y = 1.5, lambda_z = 1/3
    sx, sy = M.biaxial_stress_pa(2.0, 1.5)
    assert sx == pytest.approx(1e4 * (4 - 1 / 9) + 100 * (16 - 1 / 81), rel=1e-12)
    assert sy == pytest.approx(1e4 * (2.25 - 1 / 9) + 100 * (1.5 ** 4 - 1 / 81), rel=1e-12)


def test_tangent_moduli_at_rest_are_three_times_shear_modulus():
    for e in M.tangent_moduli_pa(1.0, 1.0):
        assert e == pytest.approx(3 * M.shear_modulus_pa, rel=1e-12)


def test_tangent_modulus_x_matches_finite_difference():
    # E_x = d sigma_x / d eps_x with sigma_y held (and sigma_z = 0 by the membrane state)
    lx, ly = 3.0, 2.5
    _, sy0 = M.biaxial_stress_pa(lx, ly)
    h = 1e-6
    lx1 = lx * math.exp(h)
    ly1 = brentq(lambda ly_: M.biaxial_stress_pa(lx1, ly_)[1] - sy0, 0.5 * ly, 2 * ly, xtol=1e-15)
    sx0, _ = M.biaxial_stress_pa(lx, ly)
    sx1, _ = M.biaxial_stress_pa(lx1, ly1)
    assert M.tangent_moduli_pa(lx, ly)[0] == pytest.approx((sx1 - sx0) / h, rel=1e-4)


def test_default_pretension_by_hand():
    # sigma_y at 5 x 4.6 (lambda_z = 1/23): 39400 (4.6^2 - 23^-2) + 500 (4.6^4 - 23^-4) = 1.0575e6 Pa
    sigma_y = 39400 * (4.6 ** 2 - 23.0 ** -2) + 500 * (4.6 ** 4 - 23.0 ** -4)
    force = 2 * sigma_y * 0.100 * 0.5e-3 / 23  # two layers, 100 mm wide, 21.7 µm thick
    film = prestretched_film(DEFAULT_PARAMETERS)
    assert film.stress_y_pa == pytest.approx(sigma_y, rel=1e-12)
    assert film.pretension_force_n == pytest.approx(force, rel=1e-12)
    assert 4.55 < force < 4.65


def test_fit_recovers_exact_parameters():
    lam = np.linspace(1.05, 11.0, 60)
    fit = fit_ogden(lam, M.nominal_stress_pa(lam))
    for got, want in zip(fit.model.as_tuple(), M.as_tuple()):
        assert got == pytest.approx(want, rel=1e-4)
    assert fit.max_relative_error < 1e-6
    assert fit.nominal


def test_fit_recovers_parameters_from_noisy_data():
    true = OgdenModel(39.4e3, 2.0, 500.0, 4.0)
    lam = np.linspace(1.1, 11.0, 100)
    rng = np.random.default_rng(1)
    noisy = true.nominal_stress_pa(lam) * (1 + 0.002 * rng.standard_normal(lam.size))
    fit = fit_ogden(lam, noisy)
    mu1, a1, mu2, a2 = fit.model.as_tuple()
    assert mu1 == pytest.approx(39.4e3, rel=0.02)
    assert a1 == pytest.approx(2.0, rel=0.02)
    assert a2 == pytest.approx(4.0, rel=0.02)
    assert mu2 == pytest.approx(500.0, rel=0.15)  # mu2 and alpha2 trade off (Ogden et al. 2004)
    curve = fit.model.nominal_stress_pa(lam) / true.nominal_stress_pa(lam)
    assert np.max(np.abs(curve - 1)) < 0.01
    # 0.2 % noise: the worst point is a few sigma off
    assert 0.002 < fit.max_relative_error < 0.015
    assert fit.rms_error_pa > 0.0


def test_fit_true_stress_mode():
    lam = np.linspace(1.05, 8.0, 40)
    fit = fit_ogden(lam, M.stress_pa(lam), nominal=False)
    assert fit.model.alpha1 == pytest.approx(2.0, rel=1e-4)
    assert not fit.nominal


def test_fit_errors():
    with pytest.raises(ValueError, match='same length'):
        fit_ogden([1.1, 1.2, 1.3, 1.4], [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match='at least 4'):
        fit_ogden([1.1, 1.2, 1.3], [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match='stretch'):
        fit_ogden([0.0, 1.2, 1.3, 1.4], [1.0, 2.0, 3.0, 4.0])
    with pytest.raises(ValueError, match='stress_pa'):
        fit_ogden([1.1, 1.2, 1.3, 1.4], [1.0, math.nan, 3.0, 4.0])
    with pytest.raises(ValueError, match='stretch'):
        ogden_stress_pa(-1.0, 1.0, 2.0, 1.0, 4.0)
    with pytest.raises(ValueError, match='shear modulus'):
        OgdenModel(0.0, 2.0, 0.0, 4.0)
    with pytest.raises(ValueError, match='stretch_y'):
        M.biaxial_stress_pa(2.0, math.nan)


@pytest.fixture(scope='module')
def stretch_test():
    start = time.perf_counter()
    result = simulate_stretch_test(DEFAULT_PARAMETERS)
    return result, time.perf_counter() - start


def test_stretch_test_is_fast_and_follows_the_protocol(stretch_test):
    result, elapsed = stretch_test
    assert elapsed < 2.0
    # 10 mm initial distance, +1 mm every 180 s (each over 1 s), rupture at lambda = 11:
    # the 100th increment starts at 100 * 180 s and ends 1 s later
    assert result.rupture_time_s == pytest.approx(100 * 180.0 + 1.0, abs=0.11)
    assert np.max(result.stretch) == pytest.approx(11.0)
    assert np.all(np.diff(result.stretch) >= 0.0)
    assert result.time_s[1] - result.time_s[0] == pytest.approx(0.1)
    assert result.true_force_n[0] == 0.0
    after = result.time_s > result.rupture_time_s
    assert np.all(result.true_force_n[after] == 0.0)
    assert len(result.dwell_end_index) == 99


def test_stretch_test_force_relaxes_after_each_step(stretch_test):
    result, _ = stretch_test
    per_dwell = 1800
    for k in (1, 10, 50, 98):
        start = k * per_dwell + 11  # after the 1 s ramp of increment k
        dwell = result.true_force_n[start:(k + 1) * per_dwell]
        assert np.all(np.diff(dwell) <= 1e-12)  # monotonic decay
        assert dwell[0] > dwell[-1]
        # toward the relaxed (Ogden) value, from above
        lam = result.stretch[start]
        relaxed = prestretched_film(DEFAULT_PARAMETERS).ogden.nominal_stress_pa(lam) * 0.02 * 0.5e-3
        assert dwell[-1] > relaxed
        assert dwell[-1] - relaxed < 0.25 * (dwell[0] - relaxed)


def test_stretch_test_noise_is_the_load_cell_noise(stretch_test):
    result, _ = stretch_test
    noise = result.force_n - result.true_force_n
    sigma = 9.0e-7 / (3e-3 / 22.24)  # 0.03 % of 3 mV FS, in newtons: 6.67 mN
    assert np.std(noise) == pytest.approx(sigma, rel=0.02)


def test_ogden_fit_to_simulated_stretch_test(stretch_test):
    result, _ = stretch_test
    lam, stress = result.relaxed_points()
    fit = fit_ogden(lam, stress)
    assert fit.max_relative_error < 0.037  # the paper's 3.7 %
    assert fit.model.alpha1 == pytest.approx(2.0, rel=0.05)
    assert fit.model.mu1_pa == pytest.approx(39.4e3, rel=0.05)


def test_stretch_test_errors():
    with pytest.raises(ValueError, match='dwell_s'):
        simulate_stretch_test(dwell_s=0.0)
    with pytest.raises(ValueError, match='step_duration_s'):
        simulate_stretch_test(step_duration_s=200.0)
    with pytest.raises(ValueError, match='sample_rate_hz'):
        simulate_stretch_test(sample_rate_hz=-1.0)

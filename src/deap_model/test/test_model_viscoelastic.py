"""Prony series, the recursive hereditary integral, stress relaxation (Fig. 5) and creep (Figs. 10-11)."""

import math

import numpy as np
import pytest

from deap_model import HereditaryFilter, PronyKernel, PronySeries, hereditary_response

G = PronySeries((0.3, 0.2, 0.1), (1.5, 15.0, 90.0))


def test_prony_by_hand():
    assert G.g_inf == pytest.approx(0.4, rel=1e-12)
    assert G.relaxation(0.0) == pytest.approx(1.0, rel=1e-12)
    # G(15 s) = 0.4 + 0.3 e^-10 + 0.2 e^-1 + 0.1 e^(-1/6)
    assert G.relaxation(15.0) == pytest.approx(
        0.4 + 0.3 * math.exp(-10) + 0.2 * math.exp(-1) + 0.1 * math.exp(-1 / 6), rel=1e-12)
    assert G.relaxation(1e5) == pytest.approx(0.4, rel=1e-12)


def test_step_response_is_the_relaxation_function():
    f = HereditaryFilter(G.relaxation_kernel())
    dt = 0.5
    out = [f.step(2.0, dt) for _ in range(400)]
    # the jump enters at the start of the first interval: y_n = 2 G(n dt), n = 0, 1, ...
    for n in (0, 1, 10, 100, 399):
        t = n * dt
        want = 2 * (0.4 + 0.3 * math.exp(-t / 1.5) + 0.2 * math.exp(-t / 15) + 0.1 * math.exp(-t / 90))
        assert out[n] == pytest.approx(want, rel=1e-12)


def test_relaxation_decays_monotonically_toward_long_term_value():
    f = HereditaryFilter(G.relaxation_kernel())
    out = np.array([f.step(1.0, 0.1) for _ in range(10000)])  # 1000 s
    assert out[0] == pytest.approx(1.0)
    assert np.all(np.diff(out) < 0.0)
    assert out[-1] == pytest.approx(0.4, abs=1e-4)
    assert np.all(out > 0.4)


def test_superposition_of_two_steps():
    f = HereditaryFilter(G.relaxation_kernel())
    dt = 1.0
    for _ in range(10):
        f.step(1.0, dt)
    y = f.step(3.0, dt)  # second step of +2 at t = 10 s
    want = 1 * float(G.relaxation(10.0)) + 2 * float(G.relaxation(0.0))
    assert y == pytest.approx(want, rel=1e-12)


def test_starts_relaxed_at_initial_input():
    f = HereditaryFilter(G.relaxation_kernel(), initial_input=5.0)
    assert f.output == pytest.approx(2.0)
    assert f.step(5.0, 1.0) == pytest.approx(2.0)  # nothing changes
    f.reset(0.0)
    assert f.output == 0.0 and f.internal_states == (0.0, 0.0, 0.0)


def test_creep_kernel_grows_force_drop_by_kappa():
    kernel = G.creep_kernel(0.04)
    assert kernel.instantaneous == pytest.approx(1.0, rel=1e-12)
    assert kernel.c_inf == pytest.approx(1.04, rel=1e-12)
    f = HereditaryFilter(kernel)
    out = np.array([f.step(2.0, 0.1) for _ in range(20000)])  # 2000 s at constant input
    assert out[0] == pytest.approx(2.0, rel=1e-12)
    assert np.all(np.diff(out) > 0.0)
    assert out[-1] == pytest.approx(2.08, rel=1e-4)
    # at t = 15 s: 2 [1.04 - 0.04 (0.5 e^-10 + (1/3) e^-1 + (1/6) e^-1/6)]
    t = 150 * 0.1
    assert out[150] == pytest.approx(
        2 * (1.04 - 0.04 * (0.5 * math.exp(-t / 1.5) + math.exp(-t / 15) / 3 + math.exp(-t / 90) / 6)), rel=1e-12)


def test_creep_recovers_after_unloading():
    f = HereditaryFilter(G.creep_kernel(0.1))
    for _ in range(5000):
        f.step(1.0, 0.1)
    y0 = f.step(0.0, 0.1)
    # the load is gone but the crept part (kappa * 1) recovers only slowly
    assert y0 == pytest.approx(0.1, abs=1e-3)
    later = [f.step(0.0, 0.1) for _ in range(5000)]
    assert later[-1] == pytest.approx(0.0, abs=1e-4)
    assert all(b <= a for a, b in zip(later, later[1:]))


def test_vectorised_response_equals_the_recursion():
    rng = np.random.default_rng(3)
    x = np.cumsum(rng.normal(0, 1, 500))
    kernel = G.relaxation_kernel()
    f = HereditaryFilter(kernel, initial_input=x[0])
    loop = np.array([f.step(v, 0.2) for v in x])
    assert np.allclose(hereditary_response(kernel, x, 0.2), loop, rtol=1e-12, atol=1e-12)


def test_zero_creep_kernel_is_identity():
    f = HereditaryFilter(G.creep_kernel(0.0))
    assert [f.step(v, 0.1) for v in (1.0, 2.0, 0.5)] == pytest.approx([1.0, 2.0, 0.5])


def test_errors_name_the_argument():
    with pytest.raises(ValueError, match='sum of weights'):
        PronySeries((0.6, 0.4), (1.0, 2.0))
    with pytest.raises(ValueError, match=r'weights\[0\]'):
        PronySeries((-0.1,), (1.0,))
    with pytest.raises(ValueError, match=r'tau_s\[1\]'):
        PronySeries((0.1, 0.1), (1.0, 0.0))
    with pytest.raises(ValueError, match='same length'):
        PronySeries((0.1,), (1.0, 2.0))
    with pytest.raises(ValueError, match='creep_fraction'):
        G.creep_kernel(-0.1)
    f = HereditaryFilter(G.relaxation_kernel())
    with pytest.raises(ValueError, match='dt_s'):
        f.step(1.0, 0.0)
    with pytest.raises(ValueError, match='x must be finite'):
        f.step(math.nan, 0.1)
    with pytest.raises(ValueError, match='dt_s'):
        hereditary_response(G.relaxation_kernel(), [1.0, 2.0], -1.0)
    with pytest.raises(ValueError, match='t_s'):
        G.relaxation(-1.0)
    with pytest.raises(ValueError, match=r'tau_s\[0\]'):
        PronyKernel(1.0, (0.1,), (-1.0,))

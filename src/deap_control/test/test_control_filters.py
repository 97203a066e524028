"""The controller-side measurement low-pass (deap_control.laws.filters.FirstOrderLowPass)."""

import math

import pytest

from deap_control.laws.filters import FirstOrderLowPass


def test_first_sample_initialises_the_output():
    lp = FirstOrderLowPass(3.0)
    assert lp.output is None
    assert lp.update(4.2, 10.0) == 4.2
    assert lp.output == 4.2


def test_step_response_follows_the_exact_discretisation():
    fc, h = 3.0, 1e-3
    lp = FirstOrderLowPass(fc)
    lp.update(0.0, 0.0)
    alpha = 1.0 - math.exp(-2.0 * math.pi * fc * h)      # 1 - exp(-0.0188496) = 0.018673
    assert alpha == pytest.approx(0.018673, rel=1e-4)
    expected = 0.0
    for k in range(1, 201):
        expected += alpha * (1.0 - expected)
        assert lp.update(1.0, k * h) == pytest.approx(expected, rel=1e-12)
    # and the discretisation is exact: 1 - exp(-t/tau) at t = 0.2 s, tau = 1/(2 pi 3 Hz)
    assert lp.output == pytest.approx(1.0 - math.exp(-0.2 * 2.0 * math.pi * fc), rel=1e-12)


def test_dt_comes_from_the_stamps():
    fc = 10.0
    lp = FirstOrderLowPass(fc)
    lp.update(0.0, 1.0)
    # one 5 ms gap equals five 1 ms samples of a held input
    one_gap = lp.update(1.0, 1.005)
    lp.reset()
    lp.update(0.0, 1.0)
    for k in range(1, 6):
        five = lp.update(1.0, 1.0 + k * 1e-3)
    assert one_gap == pytest.approx(five, rel=1e-12)
    assert one_gap == pytest.approx(1.0 - math.exp(-2.0 * math.pi * fc * 0.005), rel=1e-12)


def test_stamp_not_advancing_changes_nothing():
    lp = FirstOrderLowPass(3.0)
    lp.update(0.0, 1.0)
    y = lp.update(1.0, 1.001)
    assert lp.update(100.0, 1.001) == y
    assert lp.update(100.0, 0.5) == y
    assert lp.output == y


def test_zero_hertz_is_off():
    lp = FirstOrderLowPass(0.0)
    lp.update(1.0, 0.0)
    assert lp.update(5.0, 0.001) == 5.0
    assert lp.update(-2.0, 0.002) == -2.0


def test_reset_restarts_from_the_next_sample():
    lp = FirstOrderLowPass(3.0)
    lp.update(0.0, 0.0)
    lp.update(1.0, 0.001)
    lp.reset()
    assert lp.output is None
    assert lp.update(7.0, 0.002) == 7.0


def test_cutoff_changes_live_without_a_jump():
    lp = FirstOrderLowPass(0.0)
    lp.update(2.0, 0.0)
    lp.cutoff_hz = 1.0
    assert lp.cutoff_hz == 1.0
    assert lp.output == 2.0
    y = lp.update(3.0, 0.01)
    assert y == pytest.approx(2.0 + (1.0 - math.exp(-2.0 * math.pi * 0.01)), rel=1e-12)


@pytest.mark.parametrize('bad', [-1.0, math.nan, math.inf, True, '3'])
def test_bad_cutoff_is_refused(bad):
    with pytest.raises(ValueError, match='cutoff_hz'):
        FirstOrderLowPass(bad)
    lp = FirstOrderLowPass(3.0)
    with pytest.raises(ValueError, match='cutoff_hz'):
        lp.cutoff_hz = bad
    assert lp.cutoff_hz == 3.0


def test_bad_sample_is_refused_and_state_kept():
    lp = FirstOrderLowPass(3.0)
    lp.update(1.0, 0.0)
    with pytest.raises(ValueError, match='value'):
        lp.update(math.nan, 0.001)
    with pytest.raises(ValueError, match='stamp_s'):
        lp.update(1.0, math.inf)
    assert lp.output == 1.0
    assert lp.update(1.0, 0.001) == 1.0

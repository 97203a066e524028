"""deap_sim.stepping: the plant keeps wall-clock time on a late or skipping timer."""

import pytest

from deap_sim.stepping import WallClockStepper


def test_on_time_ticks_run_one_step_each():
    s = WallClockStepper(0.001, 500)
    assert [s.due(1.0 + k * 0.001) for k in range(100)] == [1] * 100
    assert s.steps == 100 and s.lagged_steps == 0


def test_early_and_jittered_ticks_neither_skip_nor_run_ahead():
    s = WallClockStepper(0.001, 500)
    s.due(1.0005)                                    # a late first tick sets the phase
    ticks = [1.0 + k * 0.001 + (0.0002 if k % 2 else 0.0) for k in range(1, 1000)]
    step_times = []
    for t in ticks:
        assert s.due(t) == 1
        step_times.append(s.last_step_s)
        assert s.last_step_s <= t                     # never a step from after its tick
    assert s.steps == 1000
    # the early ticks moved the phase back to the earliest one: 1 ms a step from then on
    assert step_times[0] == pytest.approx(1.0012) and step_times[1] == pytest.approx(1.002)
    assert all(later - earlier == pytest.approx(0.001, abs=1e-9)
               for earlier, later in zip(step_times[1:], step_times[2:]))


def test_last_step_time_is_that_of_the_last_step_not_of_the_tick():
    s = WallClockStepper(0.001, 500)
    assert s.last_step_s is None
    s.due(2.0)
    assert s.last_step_s == 2.0                      # the first tick is step 1, due then
    assert s.due(2.001) == 1 and s.last_step_s == pytest.approx(2.001)
    assert s.due(2.0504) == 49                       # caught up: steps at 2.002 ... 2.050
    assert s.last_step_s == pytest.approx(2.050)
    assert s.due(2.0512) == 1 and s.last_step_s == pytest.approx(2.051)


def test_a_stall_is_caught_up_at_the_next_tick():
    s = WallClockStepper(0.001, 500)
    for k in range(10):
        s.due(k * 0.001)
    assert s.due(0.009 + 0.300) == 300              # 300 ms without a tick: 300 steps now
    assert s.steps == 310 and s.behind_s == 0.0
    assert s.due(0.310) == 1                         # and back to one a tick


def test_a_stall_longer_than_the_bound_leaves_the_time_behind():
    s = WallClockStepper(0.001, 100)
    s.due(0.0)
    assert s.due(0.250) == 100
    assert s.lagged_steps == 150 and s.behind_s == pytest.approx(0.150)
    assert s.last_step_s == pytest.approx(0.250)     # the dropped steps are time gone by
    assert s.due(0.251) == 1                         # the lag is not caught up later
    assert s.last_step_s == pytest.approx(0.251)


@pytest.mark.parametrize('kwargs', [{'dt_s': 0.0, 'max_steps': 1}, {'dt_s': 0.001, 'max_steps': 0},
                                    {'dt_s': 0.001, 'max_steps': 1.5}, {'dt_s': float('nan'), 'max_steps': 1}])
def test_bad_arguments_are_refused(kwargs):
    with pytest.raises(ValueError):
        WallClockStepper(**kwargs)


def test_nonfinite_time_is_refused():
    with pytest.raises(ValueError):
        WallClockStepper(0.001, 10).due(float('inf'))

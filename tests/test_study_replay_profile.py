"""The profile file a study's case is replayed with on the simulated bench loads in the bench's
experiment runner (``deap_study.replay`` writes it, ``deap_bench.profiles`` reads it): the
study's staircase, then back to its first level after the last dwell."""

from __future__ import annotations

import pytest

from deap_bench.profiles import load_profile
from deap_study import replay
from deap_study.cases import expand
from deap_study.spec import StudySpec

SPEC = {
    'study': 'replay-profile', 'seed': 7,
    'laws': [{'controller_type': 'nonlinear'}],
    'profile': {'levels_n': [4.3, 4.0], 'dwell_s': 0.6, 'lead_in_s': 0.6},
}


def test_the_case_profile_is_the_study_staircase_for_the_experiment_runner(tmp_path):
    spec = StudySpec.from_mapping(SPEC, source='test')
    _params_path, profile_path, _commands, _notes = replay.write_bench_files(spec, expand(spec)[0], tmp_path)
    profile = load_profile(profile_path)
    assert profile.kind == 'setpoint'
    assert profile.duration_s == pytest.approx(spec.profile.duration_s + spec.profile.dwell_s)
    assert [profile.value_at(t) for t in (0.0, 1.0, 1.5)] == [4.3, 4.0, 4.3]

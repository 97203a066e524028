"""The control-law interface and the entry-point group deap_control.laws, without ROS.

Every law of the group builds from its declared parameters, starts bumplessly
from a given command, takes new gains live without a jump of the command, and
keeps its command within the limits. The registry refuses, with a reason, an
unknown name, a law whose import fails and a class that is not a law.
"""

from __future__ import annotations

import importlib.metadata
import math
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from deap_control import settings
from deap_control.laws import (
    ENTRY_POINT_GROUP,
    ControlLaw,
    CreepCompensatedController,
    FeedforwardController,
    LawContext,
    LawRegistry,
    NonlinearController,
    OutputLimits,
    PidController,
    default_params,
)
from deap_control.laws.registry import load_entry
from deap_model import DEFAULT_PARAMETERS
from deap_sim.closed_loop import PAPER_STAIRCASE, simulate

OURS = ('pid', 'nonlinear', 'feedforward', 'creep_compensated')
DEFAULTS = {spec.name: spec.default for spec in settings.CONTROLLER_PARAMS}


def context() -> LawContext:
    return settings.law_context(DEFAULTS)


def test_our_four_laws_are_entry_points_of_the_group():
    found = {ep.name: ep.value for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}
    assert found['pid'] == 'deap_control.laws.pid:PidController'
    assert found['nonlinear'] == 'deap_control.laws.nonlinear:NonlinearController'
    assert found['feedforward'] == 'deap_control.laws.feedforward:FeedforwardController'
    assert found['creep_compensated'] == 'deap_control.laws.creep:CreepCompensatedController'
    laws = settings.discover_laws()
    assert laws.names[:2] == ('pid', 'nonlinear')          # the paper's two first
    assert set(OURS) <= set(laws.names) and not laws.errors
    assert laws.law('feedforward') is FeedforwardController


def test_node_parameters_are_each_laws_specs_under_its_name():
    names = [spec.name for spec in settings.CONTROLLER_PARAMS]
    assert len(names) == len(set(names))
    choice = next(s for s in settings.CONTROLLER_PARAMS if s.name == 'controller_type')
    assert choice.default == 'pid' and set(OURS) <= set(choice.choices)
    for law in (PidController, NonlinearController, FeedforwardController, CreepCompensatedController):
        for spec in law.param_specs():
            assert f'{law.controller_type}.{spec.name}' in names
    assert 'feedforward.transition_time_s' in names and 'creep_compensated.creep_compensation_gain' in names
    assert 'amplifier_gain_c10' in names and 'pid.amplifier_gain_c10' not in names


@pytest.mark.parametrize('name', OURS)
def test_each_law_starts_bumplessly_and_retunes_without_a_jump(name):
    laws = settings.LAWS
    law = laws.build(name, DEFAULTS, context())
    assert isinstance(law, ControlLaw) and law.controller_type == name
    law.reset(command_v=3.0)
    first = law.update(4.0, 4.02, 1.0)
    assert first.command_v == pytest.approx(3.0, abs=1e-12)   # bumpless start
    for k in range(1, 200):
        out = law.update(4.0, 4.02 - 1e-4 * k, 1.0 + 1e-3 * k)
    before = out.command_v
    params = laws.params_of(name, DEFAULTS)
    law.configure({**params, 'kp': params['kp'] * 3.0, 'ti_s': params['ti_s'] * 2.0}, context())
    after = law.update(4.0, 4.02 - 1e-4 * 200, 1.0 + 0.2)
    # one sample later the command moved by what one sample of the new gains does, not a jump
    assert abs(after.command_v - before) < 0.05, (before, after.command_v)
    assert law.last_output is after


@pytest.mark.parametrize('name', OURS)
def test_each_law_keeps_its_command_within_the_limits(name):
    limits = OutputLimits(min_v=0.5, max_v=4.0)
    ctx = settings.law_context({**DEFAULTS, 'command_min_v': 0.5, 'command_max_v': 4.0})
    assert ctx.limits == limits
    law = settings.LAWS.build(name, DEFAULTS, ctx)
    law.reset(command_v=1.0)
    commands = [law.update(sp, meas, 1e-3 * k).command_v
                for k, (sp, meas) in enumerate([(2.5, 4.5)] * 300 + [(4.5, 2.5)] * 300)]
    assert all(0.5 <= c <= 4.0 for c in commands)
    assert max(commands) == pytest.approx(4.0) and min(commands) == pytest.approx(0.5)


def test_bad_values_are_refused_by_name():
    assert settings.check({**DEFAULTS, 'controller_type': 'nonlinear'}) is None
    reason = settings.check({**DEFAULTS, 'controller_type': 'bang_bang'})
    assert 'bang_bang' in reason and 'pid' in reason
    # a cross-parameter rule of one law, named with its law
    bad = {**DEFAULTS, 'feedforward.calibration_force_n': 4.6}
    assert settings.check(bad, laws=['pid']) is None          # only the laws asked about
    assert settings.check(bad).startswith('feedforward: ')


class _NotALaw:
    controller_type = 'not_a_law'


class _Misnamed(PidController):
    controller_type = 'something_else'


def _broken_import():
    import deap_control.no_such_module  # noqa: F401


def test_registry_refuses_unknown_broken_and_improper_laws_with_a_reason():
    registry = LawRegistry([
        load_entry('pid', 'deap_control.laws.pid:PidController', lambda: PidController),
        load_entry('lab_broken', 'lab.broken:Law', _broken_import),
        load_entry('not_a_law', 'x:_NotALaw', lambda: _NotALaw),
        load_entry('misnamed', 'x:_Misnamed', lambda: _Misnamed),
    ])
    assert registry.names == ('pid', 'lab_broken', 'misnamed', 'not_a_law')
    assert 'could not be loaded' in registry.why_not('lab_broken')
    assert 'ModuleNotFoundError' in registry.why_not('lab_broken')
    assert 'not a subclass' in registry.why_not('not_a_law')
    assert "'something_else'" in registry.why_not('misnamed')
    assert 'no control law' in registry.why_not('nope')
    assert registry.why_not('pid') is None
    with pytest.raises(ValueError, match='could not be loaded'):
        registry.law('lab_broken')
    # only the loaded laws declare parameters; the broken ones stay offered with their reason
    assert {s.name.split('.')[0] for s in registry.specs()} == {'pid'}
    specs = settings.controller_params(registry)
    assert next(s for s in specs if s.name == 'controller_type').choices == registry.names
    reason = settings.check({**DEFAULTS, 'controller_type': 'lab_broken'}, registry=registry)
    assert 'could not be loaded' in reason


def test_a_law_that_fails_to_build_is_refused_not_raised():
    class Fragile(PidController):
        controller_type = 'fragile'

        @classmethod
        def from_params(cls, params, context):
            raise RuntimeError('needs a calibration file')

    registry = LawRegistry.of({'pid': PidController, 'fragile': Fragile})
    with pytest.raises(ValueError, match='fragile: building the law failed: RuntimeError'):
        registry.build('fragile', {}, context())
    assert 'needs a calibration file' in settings.check(
        {**DEFAULTS, 'controller_type': 'fragile'}, registry=registry)


def test_a_law_from_another_distribution_is_found_on_the_path(tmp_path: Path):
    """A throwaway package: its *.dist-info on PYTHONPATH is enough for discovery."""
    write_lab_package(tmp_path)
    code = textwrap.dedent('''
        from deap_control import settings
        laws = settings.discover_laws()
        print(','.join(laws.names))
        print(laws.why_not('lab_broken'))
        law = laws.build('lab_gain', {}, settings.law_context(
            {s.name: s.default for s in settings.CONTROLLER_PARAMS}))
        print(type(law).__name__, law.gains.kp)
    ''')
    import os
    env = {**os.environ, 'PYTHONPATH': f'{tmp_path}{os.pathsep}{os.environ.get("PYTHONPATH", "")}'}
    result = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                            timeout=60, check=True)
    names, broken, built = result.stdout.strip().splitlines()
    assert names.split(',')[:2] == ['pid', 'nonlinear']
    assert {'lab_gain', 'lab_nan', 'lab_broken', 'feedforward'} <= set(names.split(','))
    assert 'could not be loaded' in broken and 'ModuleNotFoundError' in broken
    assert built == 'LabGain 1.5'


def test_the_closed_loop_runs_any_law_of_the_interface():
    law = settings.LAWS.build('creep_compensated', DEFAULTS, context())
    run = simulate(law, PAPER_STAIRCASE, params=DEFAULT_PARAMETERS.replace(load_cell_noise_rms_v=0.0))
    assert math.isnan(run.breakdown_time_s)
    assert abs(run.force_n[-1] - 2.5) < 0.003
    assert default_params(FeedforwardController)['transition_time_s'] == \
        DEFAULTS['feedforward.transition_time_s']


# ---------------------------------------------------------------- the throwaway package
LAB_LAWS = '''\
"""A lab's own control laws (a throwaway package for the tests)."""
import math

from deap_control.laws import PidController
from deap_control.laws.pid import gain_specs


class LabGain(PidController):
    """A PI law with its own gains under lab_gain.*."""
    controller_type = 'lab_gain'

    @classmethod
    def param_specs(cls):
        return gain_specs('lab law', 1.5, 0.05, 0.0, 0.0)


class LabNan(LabGain):
    """Runs well for lab_nan.good_steps samples, then returns NaN."""
    controller_type = 'lab_nan'

    @classmethod
    def param_specs(cls):
        from deap_common.params import ParamSpec
        return LabGain.param_specs() + (ParamSpec('good_steps', 100, 'samples before NaN', min=0),)

    @classmethod
    def from_params(cls, params, context):
        law = super().from_params(params, context)
        law.good_steps = params['good_steps']
        return law

    def update(self, setpoint_n, measured_force_n, stamp_s):
        out = super().update(setpoint_n, measured_force_n, stamp_s)
        self.steps = getattr(self, 'steps', 0) + 1
        if self.steps > self.good_steps:
            out.command_v = math.nan
        return out
'''

ENTRY_POINTS = '''\
[deap_control.laws]
lab_gain = lab_laws:LabGain
lab_nan = lab_laws:LabNan
lab_broken = lab_laws.broken:Broken
'''


def write_lab_package(prefix: Path) -> Path:
    """``lab_laws`` (three laws: a good one, one that returns NaN, one whose import fails) and
    its ``lab_laws-0.1.dist-info`` in ``prefix``, as pip would install them; return ``prefix``."""
    package = prefix / 'lab_laws'
    package.mkdir(parents=True)
    (package / '__init__.py').write_text(LAB_LAWS)
    (package / 'broken.py').write_text('import lab_laws_missing_dependency  # noqa\n')
    info = prefix / 'lab_laws-0.1.dist-info'
    info.mkdir()
    (info / 'METADATA').write_text('Metadata-Version: 2.1\nName: lab-laws\nVersion: 0.1\n')
    (info / 'entry_points.txt').write_text(ENTRY_POINTS)
    return prefix


def test_the_tuner_builds_any_law_with_pid_gains_by_name():
    from deap_control.laws import PidGains
    from deap_sim.closed_loop import law_factory
    gains = PidGains(kp=0.3, ti_s=0.05, td_s=0.002, derivative_filter_s=0.0002)
    for name in OURS:
        law = law_factory(name)(gains)
        assert law.controller_type == name and law.gains == gains
    lab = LawRegistry.of({'pid': PidController, 'gainless': _Gainless})
    with pytest.raises(ValueError, match='no PID gains'):
        law_factory('gainless', registry=lab)
    with pytest.raises(ValueError, match='no control law'):
        law_factory('nope')


class _Gainless(PidController):
    controller_type = 'gainless'

    @classmethod
    def param_specs(cls):
        return ()


def test_tune_gains_takes_a_law_by_name():
    from deap_sim.closed_loop import Staircase, step_metrics, tune_gains
    start = (0.6,), (0.012,), (0.0117,)
    gains, score = tune_gains('creep_compensated', grid=start, restarts=1, max_iterations=8,
                              levels_n=(4.3, 4.0), dwell_s=1.0, lead_in_s=1.0)
    profile = Staircase((4.3, 4.0), dwell_s=1.0, lead_in_s=1.0)
    from deap_control.laws import PidGains
    from deap_sim.closed_loop import law_factory
    noise_free = DEFAULT_PARAMETERS.replace(load_cell_noise_rms_v=0.0)
    first = step_metrics(simulate(law_factory('creep_compensated')(
        PidGains(0.6, 0.012, 0.0117, 0.00117)), profile, params=noise_free), profile)[0]
    assert score <= first.settling_time_s + 0.2 * max(0.0, first.overshoot_pct - 0.5) + 1e-9
    tuned = step_metrics(simulate(law_factory('creep_compensated')(gains), profile, params=noise_free),
                         profile)[0]
    assert tuned.settling_time_s + 0.2 * max(0.0, tuned.overshoot_pct - 0.5) == pytest.approx(score)

"""The bench starter's arrangements, checked without starting anything (deap_bench.starter)."""

from __future__ import annotations

from pathlib import Path

import pytest

from deap_bench.starter import Bench, BenchConfig, BenchStarter, NodeConfig, composed_params, domain_from_environment


class RecordingStarter(BenchStarter):
    """A starter whose ``run`` only notes what it would start."""

    def __init__(self, log_dir: Path) -> None:
        super().__init__(log_dir)
        self.calls: list[tuple[str, str, tuple[str, ...], dict]] = []

    def run(self, package, executable, *args, **kwargs):
        self.calls.append((package, executable, args, kwargs))
        return object()


def test_composed_params_name_each_node():
    assert composed_params({'plant': {'a': 1}, 'hv_amplifier': {'b': True}, 'load_cell': None}) == {
        'plant:a': 1, 'hv_amplifier:b': True}


def test_the_bench_nodes_in_start_order():
    assert BenchConfig().node_names() == ('plant', 'load_cell', 'hv_amplifier')
    assert BenchConfig(controller=True, recorder=True).node_names() == (
        'plant', 'load_cell', 'hv_amplifier', 'force_controller', 'recorder')


def test_the_composed_bench_is_one_process_with_per_node_parameters(tmp_path):
    with RecordingStarter(tmp_path) as starter:
        bench = starter.start_bench(BenchConfig(composed=True, controller=True, nodes={
            'hv_amplifier': NodeConfig({'auto_activate': True}),
            'force_controller': NodeConfig({'kp': 0.5}, params_file=tmp_path / 'c.yaml')}))
        (package, executable, args, kwargs), = starter.calls
        assert (package, executable, args) == ('deap_bench', 'bench', ('--controller',))
        assert kwargs['params'] == {'hv_amplifier:auto_activate': True, 'force_controller:kp': 0.5}
        assert kwargs['params_file'] == tmp_path / 'c.yaml'
        assert bench.composed and len(bench.distinct) == 1 and bench['plant'] is bench['force_controller']
        with pytest.raises(ValueError, match='one parameter file'):
            starter.start_bench(BenchConfig(nodes={'plant': NodeConfig(params_file=tmp_path / 'a'),
                                                   'load_cell': NodeConfig(params_file=tmp_path / 'b')}))


def test_one_process_per_node(tmp_path):
    with RecordingStarter(tmp_path) as starter:
        bench = starter.start_bench(BenchConfig(composed=False, controller=True,
                                                nodes={'load_cell': NodeConfig({'lowpass_cutoff_hz': 50.0})}))
        assert [(c[0], c[1]) for c in starter.calls] == [
            ('deap_sim', 'plant'), ('deap_driver', 'load_cell'), ('deap_driver', 'hv_amplifier'),
            ('deap_control', 'force_controller')]
        assert starter.calls[0][3]['params'] is None
        assert starter.calls[1][3]['params'] == {'lowpass_cutoff_hz': 50.0}
        assert not bench.composed and len(bench.distinct) == 4


def test_distinct_keeps_the_start_order():
    a, b = object(), object()
    assert Bench(False, {'x': a, 'y': b, 'z': a}).distinct == [a, b]


def test_the_domain_from_the_environment():
    assert domain_from_environment({}) is None
    assert domain_from_environment({'ROS_DOMAIN_ID': ' 17 '}) == 17
    with pytest.raises(ValueError, match='must be an integer'):
        domain_from_environment({'ROS_DOMAIN_ID': 'x'})

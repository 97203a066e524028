"""What the recorder subscribes with and stores besides messages (run_info, topic_qos), no ROS graph."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from deap_bag import QosProfile
from deap_bag.run_config import config_from_record
from deap_bag.run_info import (
    DEFAULT_TOPICS,
    RunConfig,
    TopicStats,
    parameter_changes,
    parse_profile,
    software_versions,
    stats_lines,
    stats_record,
)
from deap_bench.topic_qos import Policies, incompatible, subscription_policies

RELIABLE = QosProfile(reliability='reliable', durability='volatile')
BEST_EFFORT = QosProfile(reliability='best_effort', durability='volatile')
LATCHED = QosProfile(reliability='reliable', durability='transient_local')


# ---------------------------------------------------------------------------- QoS requested
def test_recorder_asks_for_what_every_publisher_offers():
    assert subscription_policies([]) == Policies('reliable', 'volatile', 0)
    assert subscription_policies([RELIABLE, RELIABLE]) == Policies('reliable', 'volatile', 0)
    # one best-effort publisher: a reliable request would not match it
    assert subscription_policies([RELIABLE, BEST_EFFORT]).reliability == 'best_effort'
    assert subscription_policies([LATCHED]) == Policies('reliable', 'transient_local', 0)
    # one volatile publisher: a transient-local request would not match it
    assert subscription_policies([LATCHED, RELIABLE]).durability == 'volatile'
    with pytest.raises(ValueError, match='offered'):
        subscription_policies('reliable')


def test_incompatible_offers_are_recognised():
    reliable_request = Policies('reliable', 'volatile', 0)
    latched_request = Policies('reliable', 'transient_local', 0)
    assert incompatible(reliable_request, BEST_EFFORT)
    assert not incompatible(reliable_request, LATCHED)  # more than asked for matches
    assert incompatible(latched_request, RELIABLE)
    assert not incompatible(Policies('best_effort', 'volatile', 0), RELIABLE)


# ---------------------------------------------------------------------------- configuration
def test_default_topics_are_designs_plus_the_profile():
    assert DEFAULT_TOPICS == (
        '/force_setpoint', '/load_cell/wrench', '/hv_amplifier/command', '/hv_amplifier/voltage',
        '/controller/state', '/sim/actuator_state', '/parameter_events', '/diagnostics',
        '/experiment/profile')


def test_run_config_collects_nodes_profile_and_controller_type():
    config = RunConfig(recorder={'bag': 'runs/a'}, software={'git_revision': 'abc'},
                       expected_nodes=('/plant', '/force_controller'))
    assert config.as_dict() == {'nodes': {}, 'recorder': {'bag': 'runs/a'},
                                'software': {'git_revision': 'abc'},
                                'nodes_missing': ['/plant', '/force_controller']}
    config.set_node_parameters('/plant', {'rate_hz': 1000.0, 'gains': (1.0, 2.0), 'x': math.nan})
    config.set_node_parameters('/force_controller', {'controller_type': 'nonlinear'})
    config.set_profile('steps_n: [0.5, 1.0]\nhold_s: 2\n')
    out = config.as_dict()
    assert out['nodes']['/plant'] == {'rate_hz': 1000.0, 'gains': [1.0, 2.0], 'x': 'nan'}
    assert out['controller'] == {'type': 'nonlinear'}
    assert out['profile'] == {'steps_n': [0.5, 1.0], 'hold_s': 2}
    assert out['nodes_missing'] == []
    json.dumps(out)  # storable as the record's __json__
    with pytest.raises(ValueError, match='node'):
        config.set_node_parameters('plant', {})


def test_profile_text_that_is_not_yaml_is_kept_verbatim():
    assert parse_profile('name: ramp') == {'name': 'ramp'}
    assert parse_profile('[1, 2') == {'text': '[1, 2'}
    assert parse_profile('') is None
    with pytest.raises(ValueError, match='text'):
        parse_profile(b'name: ramp')


def test_parameter_events_become_configuration_changes():
    assert parameter_changes('/hv_amplifier', {}, {'slew_rate_v_per_s': 8.5}) == {
        'nodes': {'/hv_amplifier': {'slew_rate_v_per_s': 8.5}}}
    assert parameter_changes('/force_controller', {'pid.kp': 0.2}, {'controller_type': 'pid'},
                             ['old']) == {
        'nodes': {'/force_controller': {'pid.kp': 0.2, 'controller_type': 'pid', 'old': None}},
        'controller': {'type': 'pid'}}
    assert parameter_changes('/plant', {}, {}) == {}
    with pytest.raises(ValueError, match='node'):
        parameter_changes('', {}, {'a': 1})


def test_software_versions_name_every_package():
    info = software_versions(['deap_bench', 'surely_not_installed_dist'])
    assert info['deap_bench_version'] == '0.1.0'
    assert info['surely_not_installed_dist_version'] == 'unknown'
    assert {'mcap_version', 'rosbags_version', 'python_version'} <= set(info)


# ---------------------------------------------------------------------------- counts
def test_stats_record_reads_back_with_totals():
    stats = {
        '/load_cell/wrench': TopicStats('geometry_msgs/msg/WrenchStamped', 'reliable', 'volatile',
                                        publishers=1, received=2998, lost=2),
        '/diagnostics': TopicStats('diagnostic_msgs/msg/DiagnosticArray', 'reliable', 'volatile',
                                   publishers=2, received=6, incompatible=1, paused=3),
    }
    record = stats_record(stats, duration_s=3.0, not_found=['/controller/state'])
    assert record['topics./load_cell/wrench.received'] == '2998'
    assert record['lost_total'] == '2'
    back = config_from_record(record)
    assert back['received_total'] == 3004 and back['duration_s'] == 3.0
    assert back['topics']['/diagnostics'] == {
        'msgtype': 'diagnostic_msgs/msg/DiagnosticArray', 'reliability': 'reliable',
        'durability': 'volatile', 'publishers': 2, 'received': 6, 'lost': 0, 'incompatible': 1,
        'paused': 3}
    assert back['topics_not_found'] == ['/controller/state']
    lines = stats_lines(stats)
    assert lines[0].startswith('/diagnostics ') and '1 incompatible' in lines[0]
    assert '3 while paused, not recorded' in lines[0] and 'paused' not in lines[1]
    assert 'received     2998  lost     2' in lines[1]
    with pytest.raises(ValueError, match='duration_s'):
        stats_record(stats, duration_s=-1.0)


def test_config_file_holds_the_node_defaults():
    import yaml

    from deap_bench.recorder_node import NODE_PARAMS, RECORDED_NODES, RECORDED_TOPICS
    path = Path(__file__).resolve().parents[3] / 'src' / 'deap_bench' / 'config' / 'recorder.yaml'
    values = yaml.safe_load(path.read_text())['recorder']['ros__parameters']
    assert values == {**{spec.name: spec.default for spec in NODE_PARAMS},
                      'topics': list(RECORDED_TOPICS), 'nodes': list(RECORDED_NODES)}


# ---------------------------------------------------------------------------- namespaces
def test_a_run_recorded_in_a_namespace_names_its_bench_topics_there():
    from deap_bag.run_info import bench_topic_names, in_namespace, recorded_namespace
    assert in_namespace('/load_cell/wrench', '/bench2') == '/bench2/load_cell/wrench'
    assert in_namespace('/load_cell/wrench', '/') == in_namespace('/load_cell/wrench', '') == '/load_cell/wrench'
    assert recorded_namespace({'recorder': {'namespace': '/bench2'}}) == '/bench2'
    for older in (None, {}, {'recorder': {}}, {'recorder': 'x'}, {'recorder': {'namespace': 'rel'}}):
        assert recorded_namespace(older) == '/'          # a bag that does not say: the root's
    names = bench_topic_names({'recorder': {'namespace': '/bench2'}}, ('wrench', 'setpoint'))
    assert names == {'wrench': '/bench2/load_cell/wrench', 'setpoint': '/bench2/force_setpoint'}
    config = RunConfig(controller_node='/bench2/force_controller')
    config.set_node_parameters('/bench2/force_controller', {'controller_type': 'nonlinear'})
    assert config.as_dict()['controller'] == {'type': 'nonlinear'}
    assert parameter_changes('/bench2/force_controller', {}, {'controller_type': 'pid'},
                             controller_node='/bench2/force_controller')['controller'] == {'type': 'pid'}
    assert 'controller' not in parameter_changes('/force_controller', {}, {'controller_type': 'pid'},
                                                 controller_node='/bench2/force_controller')

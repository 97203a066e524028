"""When the player publishes what (deap_bench.playback) and with which QoS (topic_qos), no ROS graph."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from deap_bag import BagReader, BagWriter, QosProfile
from deap_bench.playback import Playback, PlaybackClock
from deap_bench.topic_qos import (
    PLAYER_LATCHED_DEPTH,
    PLAYER_VOLATILE_DEPTH,
    Policies,
    message_class,
    publisher_policies,
)

MS = 1_000_000
T0 = 1_700_000_000_000_000_000  # bag time of the first message [ns]
NOW = 5_000_000_000  # player clock at start [ns]
A_MS = [0, 10, 20, 30, 40, 50, 60, 70, 80, 90]  # /a every 10 ms
B_MS = [5, 55]  # /b twice


@pytest.fixture
def bag(tmp_path):
    path = tmp_path / 'clip'
    with BagWriter(path, fsync=False) as writer:
        writer.add_topic('/a', 'std_msgs/msg/Float64')
        writer.add_topic('/b', 'std_msgs/msg/Float64')
        events = sorted([(t, '/a') for t in A_MS] + [(t, '/b') for t in B_MS])
        for t_ms, topic in events:
            writer.write(topic, f'{topic}{t_ms}'.encode(), T0 + t_ms * MS)
    with BagReader(path) as reader:
        yield reader


def names(messages) -> list[str]:
    return [m.data.decode() for m in messages]


# ---------------------------------------------------------------------------- the clock
def test_clock_maps_bag_time_to_player_time():
    clock = PlaybackClock(2.0, anchor_log_ns=1000, anchor_wall_ns=5000)
    assert clock.due_ns(1000) == 5000
    assert clock.due_ns(3000) == 6000  # 2000 ns of bag time at twice the speed
    assert clock.bag_time_ns(6000) == 3000


def test_rate_change_keeps_the_bag_position():
    clock = PlaybackClock(2.0, anchor_log_ns=1000, anchor_wall_ns=5000)
    clock.set_rate(0.5, 6000)  # at bag time 3000
    assert (clock.anchor_log_ns, clock.anchor_wall_ns, clock.rate) == (3000, 6000, 0.5)
    assert clock.due_ns(3000) == 6000
    assert clock.due_ns(4000) == 8000  # 1000 ns of bag time at half speed


@pytest.mark.parametrize('rate', [0.0, -1.0, math.nan, math.inf, True, '1'])
def test_bad_rates_are_refused(rate):
    with pytest.raises(ValueError, match='rate'):
        PlaybackClock(rate, 0, 0)
    clock = PlaybackClock(1.0, 0, 0)
    with pytest.raises(ValueError, match='rate'):
        clock.set_rate(rate, 0)


# ---------------------------------------------------------------------------- the replay
def test_messages_come_out_when_due_in_bag_order(bag):
    playback = Playback(bag)
    playback.start(NOW)
    assert playback.next_due_ns() == NOW
    assert names(playback.due(NOW)) == ['/a0']
    assert names(playback.due(NOW + 4 * MS)) == []
    assert names(playback.due(NOW + 10 * MS)) == ['/b5', '/a10']
    assert playback.next_due_ns() == NOW + 20 * MS
    assert names(playback.due(NOW + 55 * MS)) == ['/a20', '/a30', '/a40', '/a50', '/b55']
    assert not playback.finished
    assert names(playback.due(NOW + 90 * MS)) == ['/a60', '/a70', '/a80', '/a90']
    assert playback.finished and playback.published == 12 and playback.passes == 1
    assert playback.next_due_ns() is None


def test_the_bag_time_for_clock_waits_at_the_start_runs_with_the_rate_and_holds_at_the_end(bag):
    playback = Playback(bag, rate=2.0, start_offset_s=0.010)
    assert playback.bag_time_ns(NOW - 7 * MS) == T0 + 10 * MS   # not started: the window's start
    playback.start(NOW)
    assert playback.bag_time_ns(NOW + 20 * MS) == T0 + 10 * MS  # /a10 not handed out yet: not past it
    playback.due(NOW + 20 * MS)
    assert playback.bag_time_ns(NOW + 20 * MS) == T0 + 50 * MS  # twice as fast
    assert names(playback.due(NOW + 39 * MS))[-1] == '/a80'
    # past /a90's due time (NOW + 40 ms) but before it is handed out: not ahead of it
    assert playback.bag_time_ns(NOW + 44 * MS) == T0 + 90 * MS and not playback.finished
    assert names(playback.due(NOW + 45 * MS)) == ['/a90'] and playback.finished
    assert playback.bag_time_ns(NOW + 500 * MS) == T0 + 90 * MS  # the last message, held


def test_rate_two_plays_in_half_the_time(bag):
    playback = Playback(bag, rate=2.0)
    playback.start(NOW)
    assert names(playback.due(NOW + 25 * MS)) == ['/a0', '/b5', '/a10', '/a20', '/a30', '/a40', '/a50']
    assert names(playback.due(NOW + 45 * MS - 1)) == ['/b55', '/a60', '/a70', '/a80']
    assert names(playback.due(NOW + 45 * MS)) == ['/a90']


def test_rate_change_mid_replay(bag):
    playback = Playback(bag)
    playback.start(NOW)
    assert names(playback.due(NOW + 20 * MS)) == ['/a0', '/b5', '/a10', '/a20']
    playback.set_rate(0.5, NOW + 20 * MS)  # from bag time 20 ms on, half speed
    assert playback.next_due_ns() == NOW + 40 * MS  # /a30: 10 ms of bag time -> 20 ms
    assert names(playback.due(NOW + 39 * MS)) == []
    assert names(playback.due(NOW + 40 * MS)) == ['/a30']


def test_offset_duration_and_topics_choose_the_window(bag):
    playback = Playback(bag, start_offset_s=0.020, duration_s=0.040)  # [20, 60) ms
    playback.start(NOW)
    assert playback.next_due_ns() == NOW  # the window starts at once
    assert names(playback.due(NOW + 35 * MS)) == ['/a20', '/a30', '/a40', '/a50', '/b55']
    assert playback.finished
    only_b = Playback(bag, topics=['/b'])
    only_b.start(NOW)
    assert only_b.next_due_ns() == NOW + 5 * MS  # the window starts at the bag's first message
    assert names(only_b.due(NOW + 1000 * MS)) == ['/b5', '/b55']


def test_loop_starts_each_pass_where_the_last_one_ended(bag):
    playback = Playback(bag, loop=True)
    playback.start(NOW)
    first = names(playback.due(NOW + 89 * MS))
    assert first[-1] == '/a80' and playback.passes == 1
    # the window ends with its last message (90 ms): pass 2 is anchored there
    assert names(playback.due(NOW + 90 * MS)) == ['/a90', '/a0']
    assert playback.passes == 2 and not playback.finished
    assert names(playback.due(NOW + 100 * MS)) == ['/b5', '/a10']


def test_loop_with_a_duration_repeats_every_duration(bag):
    playback = Playback(bag, duration_s=0.050, loop=True)  # [0, 50) ms
    playback.start(NOW)
    assert names(playback.due(NOW + 49 * MS)) == ['/a0', '/b5', '/a10', '/a20', '/a30', '/a40']
    assert playback.next_due_ns() == NOW + 50 * MS
    assert names(playback.due(NOW + 50 * MS)) == ['/a0']
    playback.loop = False  # switched off live: this pass is the last
    assert names(playback.due(NOW + 200 * MS)) == ['/b5', '/a10', '/a20', '/a30', '/a40']
    assert playback.finished and playback.passes == 2


def test_an_empty_window_finishes_at_once_even_when_looping(bag):
    playback = Playback(bag, start_offset_s=1.0, loop=True)
    playback.start(NOW)
    assert playback.finished and playback.passes == 0
    assert playback.due(NOW + 10_000 * MS) == []


def test_bad_windows_and_topics_are_refused(bag):
    with pytest.raises(ValueError, match=r"topics \['/c'\] are not in bag"):
        Playback(bag, topics=['/a', '/c'])
    with pytest.raises(ValueError, match='start_offset_s'):
        Playback(bag, start_offset_s=-0.1)
    with pytest.raises(ValueError, match='duration_s'):
        Playback(bag, duration_s=math.nan)
    with pytest.raises(ValueError, match='rate'):
        Playback(bag, rate=0.0)
    with pytest.raises(RuntimeError, match='start'):
        Playback(bag).due(NOW)


# ---------------------------------------------------------------------------- QoS offered
RELIABLE = QosProfile(reliability='reliable', durability='volatile')
BEST_EFFORT = QosProfile(reliability='best_effort', durability='volatile')
LATCHED = QosProfile(reliability='reliable', durability='transient_local')


def test_player_offers_what_any_recorded_publisher_offered():
    assert publisher_policies([]) == Policies('reliable', 'volatile', PLAYER_VOLATILE_DEPTH)
    assert publisher_policies([BEST_EFFORT]) == Policies('best_effort', 'volatile', 1000)
    assert publisher_policies([BEST_EFFORT, RELIABLE]).reliability == 'reliable'
    assert publisher_policies([LATCHED]) == Policies('reliable', 'transient_local', PLAYER_LATCHED_DEPTH)
    assert publisher_policies([RELIABLE, LATCHED]).durability == 'transient_local'
    known_depth = QosProfile(history='keep_last', depth=7)
    assert publisher_policies([known_depth, RELIABLE]).depth == 7
    with pytest.raises(ValueError, match='recorded'):
        publisher_policies(['reliable'])


def test_message_class_resolves_installed_types_only():
    from std_msgs.msg import Float64
    assert message_class('std_msgs/msg/Float64') is Float64
    with pytest.raises(ValueError, match='pkg/msg/Type'):
        message_class('std_msgs/Float64')
    with pytest.raises(ValueError, match='not installed'):
        message_class('no_such_pkg/msg/Thing')
    with pytest.raises(ValueError, match='not installed'):
        message_class('std_msgs/msg/NoSuchType')


def test_config_file_holds_the_node_defaults():
    import yaml

    from deap_bench.player_node import NODE_PARAMS
    path = Path(__file__).resolve().parents[3] / 'src' / 'deap_bench' / 'config' / 'player.yaml'
    values = yaml.safe_load(path.read_text())['player']['ros__parameters']
    assert values == {spec.name: spec.default for spec in NODE_PARAMS}

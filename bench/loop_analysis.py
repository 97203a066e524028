"""The closed-loop benchmark's figures: latency, jitter, loss, CPU and targets of one window.

Part of ``bench/closed_loop_latency.py`` (the method is in its docstring and
``bench/README.md``): :func:`analyse` turns the raw data of one window
(:class:`loop_graph.LoopData`) into the figures the JSON holds, with the
targets of ``bench/README.md`` (:func:`loop_targets`); :func:`print_loop` and
:func:`print_comparison` print them.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import fmt_ms, nested_get, summary
from loop_graph import BRIDGE, NODES, WINDOWS, LoopData

from deap_bench.starter import SIM_BENCH_NODES

RATE_HZ = 1000.0
PERIOD_NS = 1_000_000
#: Load-cell-rate topics and the slower ones, with their nominal rates [Hz].
TOPIC_RATES_HZ = {
    '/sim/load_cell_bridge_v': 1000.0,
    '/load_cell/wrench': 1000.0,
    '/controller/state': 1000.0,
    '/hv_amplifier/command': 1000.0,
    '/hv_amplifier/voltage': 100.0,
    '/sim/actuator_state': 100.0,
}
#: Targets of bench/README.md.
MAX_LATENCY_RATIO = 1.5
MAX_NODE_CPU_PCT = 30.0
MAX_LOOP_GAP_MS = 20.0
MAX_SIM_BENCH_CPU_PCT = 60.0
MAX_GRAPH_CPU_PCT = 120.0


def stamp_ns(header: Any) -> int:
    """A message header's stamp [ns]."""
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def _jitter(times_ns: list[int]) -> dict[str, Any]:
    import numpy as np
    t = np.asarray(times_ns, dtype=np.int64)
    if t.size < 2:
        return {'intervals_ms': summary([]), 'abs_deviation_ms': summary([])}
    d_ms = np.diff(t) * 1e-6
    return {'intervals_ms': summary(d_ms, (1.0, 50.0, 99.0)),
            'abs_deviation_ms': summary(np.abs(d_ms - PERIOD_NS * 1e-6)),
            'intervals_over_1_5_ms': int(np.count_nonzero(d_ms > 1.5)),
            'intervals_over_5_ms': int(np.count_nonzero(d_ms > 5.0))}


def _load_cell_counters(diag: tuple[list[int], list[Any]], window: list[int], wrenches: list[Any],
                        bridge_arrivals_ns: list[int]) -> dict[str, Any]:
    """The load cell's own counters between its first and last /diagnostics of the window.

    ``samples`` (accepted and published) and ``received`` (bridge samples from
    the plant) against the wrenches the observer got with stamps in the same
    interval (exact: a sample is counted before it is stamped, on the node's
    one thread) and the bridge samples that arrived here in it: that
    difference is a loss *or* the samples the load cell had not yet taken
    when it sent its last report (its backlog), so it bounds the loss.
    """
    _arrivals, msgs = diag
    points = []
    for i in window:
        for status in msgs[i].status:
            if status.name == 'load_cell':
                kv = {v.key: v.value for v in status.values}
                if 'samples' in kv and 'received' in kv:
                    points.append((stamp_ns(msgs[i].header), int(kv['samples']), int(kv['received']),
                                   int(kv.get('dropped', 0))))
    if len(points) < 2:
        return {'reports': len(points)}
    (s0, n0, r0, d0), (s1, n1, r1, d1) = points[0], points[-1]
    seen = sum(1 for m in wrenches if s0 < stamp_ns(m.header) <= s1)
    bridge_seen = sum(1 for a in bridge_arrivals_ns if s0 < a <= s1)
    return {'reports': len(points), 'interval_s': (s1 - s0) * 1e-9,
            'bridge_received_by_load_cell': r1 - r0, 'bridge_seen_by_observer': bridge_seen,
            'published': n1 - n0, 'dropped_by_logic': d1 - d0, 'wrenches_seen_by_observer': seen,
            'bridge_seen_minus_received': bridge_seen - (r1 - r0),
            'lost_in_load_cell': (r1 - r0) - (n1 - n0),
            'lost_load_cell_to_observer': (n1 - n0) - seen}


def pair_commands(states: list[Any], commands: list[Any], search: int = 50, *,
                  state_arrivals_ns: list[int] | None = None, command_arrivals_ns: list[int] | None = None,
                  resync_slack_ns: int = 1_000_000_000) -> tuple[list[tuple[int, int]], int]:
    """Pair state i with the command the controller published just before it.

    In order, each pair checked by value (``state.command_v == command.data``,
    NaN equal to NaN); a state whose command is not among the next ``search``
    unpaired commands stays unpaired. Returns ``(pairs, unpaired_states)``.

    With the arrival times of both (in order), a state not paired so is looked
    for further on among the commands that arrived no later than
    ``resync_slack_ns`` after it: the first equal one. That re-synchronises
    the pairing after a burst of more than ``search`` states that never
    reached the observer while their commands did (a reliable publisher
    keeping 100 samples drops the oldest while a stalled subscriber does not
    acknowledge them), which would otherwise leave every later state unpaired.
    """
    import bisect
    resync = state_arrivals_ns is not None and command_arrivals_ns is not None

    def equal(c: float, v: float) -> bool:
        return c == v or (math.isnan(c) and math.isnan(v))

    pairs, unpaired, j = [], 0, 0
    for i, s in enumerate(states):
        v = s.command_v
        found = next((k for k in range(j, min(j + search, len(commands))) if equal(commands[k].data, v)), None)
        if found is None and resync:
            end = bisect.bisect_right(command_arrivals_ns, state_arrivals_ns[i] + resync_slack_ns)
            found = next((k for k in range(j + search, end) if equal(commands[k].data, v)), None)
        if found is None:
            unpaired += 1
        else:
            pairs.append((i, found))
            j = found + 1
    return pairs, unpaired


def _in_window(data: LoopData) -> dict[str, list[int]]:
    """Per topic, the indices of the messages that arrived within the window."""
    t0, t1 = data.t_start_ns, data.t_end_ns
    return {topic: [i for i, a in enumerate(arrivals) if t0 <= a <= t1]
            for topic, (arrivals, _msgs) in data.recordings.items()}


def _chain(data: LoopData, idx: dict[str, list[int]], window_s: float) -> tuple[dict[str, Any], dict[str, Any]]:
    """The chain plant steps -> wrenches -> states -> commands, and the latencies along it [ms]."""
    t0, t1 = data.t_start_ns, data.t_end_ns
    rec = data.recordings
    counts = {topic: len(ix) for topic, ix in idx.items()}
    w_arr, w_msgs = rec['/load_cell/wrench']
    s_arr, s_msgs = rec['/controller/state']
    c_arr, c_msgs = rec['/hv_amplifier/command']
    w_stamps = [stamp_ns(w_msgs[i].header) for i in idx['/load_cell/wrench']]
    state_stamps = {stamp_ns(m.header) for m in s_msgs}
    all_wrench_stamps = {stamp_ns(m.header) for m in w_msgs}
    states_in_window = idx['/controller/state']
    pairs, unpaired_states = pair_commands(s_msgs, c_msgs, state_arrivals_ns=s_arr, command_arrivals_ns=c_arr)
    latency_ms, state_after_command_ms = [], []
    paired_in_window = 0
    for i, k in pairs:
        if t0 <= c_arr[k] <= t1:
            paired_in_window += 1
            if stamp_ns(s_msgs[i].header) in all_wrench_stamps:
                latency_ms.append((c_arr[k] - stamp_ns(s_msgs[i].header)) * 1e-6)
                state_after_command_ms.append((s_arr[i] - c_arr[k]) * 1e-6)
    paired_states = {i for i, _ in pairs}
    chain = {
        'plant_steps': counts[BRIDGE],
        'plant_steps_expected': RATE_HZ * window_s,
        'plant_real_time_ratio': counts[BRIDGE] / (RATE_HZ * window_s),
        'wrench_lost_vs_plant_steps': counts[BRIDGE] - counts['/load_cell/wrench'],
        'wrench_without_controller_state': sum(1 for s in w_stamps if s not in state_stamps),
        'controller_states_not_from_a_wrench': sum(1 for i in states_in_window
                                                   if stamp_ns(s_msgs[i].header) not in all_wrench_stamps),
        'states_without_command': sum(1 for i in states_in_window if i not in paired_states),
        'commands_paired': paired_in_window,
        'load_cell_diagnostics': _load_cell_counters(rec['/diagnostics'], idx['/diagnostics'], w_msgs,
                                                     rec[BRIDGE][0]),
        'note': 'plant -> wrench is a count difference over the window (exact to +-1 at the edges); '
                'wrench -> state is matched by stamp (exact); state -> command by order and value',
    }
    timing = {
        'sensor_to_command_latency_ms': summary(latency_ms, (50.0, 90.0, 99.0, 99.9)),
        'state_after_command_ms': summary(state_after_command_ms),
        'wrench_stamp_to_observer_ms': summary([(w_arr[i] - stamp_ns(w_msgs[i].header)) * 1e-6
                                                for i in idx['/load_cell/wrench']]),
        'pairing': {'states': len(s_msgs), 'commands': len(c_msgs), 'pairs': len(pairs),
                    'unpaired_states': unpaired_states},
    }
    return chain, timing


def _hold(data: LoopData, idx: dict[str, list[int]]) -> dict[str, Any]:
    """The force held in the window, and the controller's faults and the HV driver's disarms in it."""
    import numpy as np
    s_msgs = data.recordings['/controller/state'][1]
    states_in_window = idx['/controller/state']
    forces = np.array([s_msgs[i].measured_force_n for i in states_in_window])
    fault_flags = [bool(s_msgs[i].fault) for i in states_in_window]
    return {'measured_force_mean_n': float(np.nanmean(forces)) if np.isfinite(forces).any() else math.nan,
            'measured_force_std_n': float(np.nanstd(forces)) if np.isfinite(forces).any() else math.nan,
            'controller_fault_states': sum(fault_flags),
            'controller_fault_episodes': sum(1 for a, b in zip([False] + fault_flags, fault_flags) if b and not a),
            'hv_disarmed_during_run': data.hv_disarmed_during_run}


def _ratio_to_floor(latency: dict[str, float], floor: dict[str, Any]) -> dict[str, Any]:
    """The latency's p50, p99 and max against the floor's round trip, half of it and its one-way ping."""
    two_hop = floor['round_trip_ms']
    one_hop = floor['half_round_trip_ms']
    return {
        'p50_vs_round_trip': latency['p50'] / two_hop['p50'],
        'p99_vs_round_trip': latency['p99'] / two_hop['p99'],
        'max_vs_round_trip': latency['max'] / two_hop['max'],
        'p50_vs_half_round_trip': latency['p50'] / one_hop['p50'],
        'p99_vs_half_round_trip': latency['p99'] / one_hop['p99'],
        'p99_vs_one_way_ping': latency['p99'] / floor['one_way_ping_ms']['p99'],
        'note': 'the loop path has the two hops of the floor\'s round trip (load_cell -> controller '
                '-> subscriber) plus the plant -> load_cell wire when the sample is stamped by the plant; '
                'a one-hop floor puts any two-hop path at >= 2x',
    }


def analyse(data: LoopData, floor: dict[str, Any] | None) -> dict[str, Any]:
    """The loop's figures from the raw data of ``loop_graph.run_loop`` (and the floor, if measured)."""
    window_s = (data.t_end_ns - data.t_start_ns) * 1e-9
    rec = data.recordings
    idx = _in_window(data)
    loss_vs_rate = {topic: {'received': len(idx[topic]), 'expected': TOPIC_RATES_HZ[topic] * window_s,
                            'missing': TOPIC_RATES_HZ[topic] * window_s - len(idx[topic])}
                    for topic in rec if topic in TOPIC_RATES_HZ}
    chain, timing = _chain(data, idx, window_s)
    w_arr, w_msgs = rec['/load_cell/wrench']
    out: dict[str, Any] = {
        'window_s': window_s,
        'startup_s': data.startup_s,
        'load_average_1min': {'start': data.load_average_1min_at_start, 'end': data.load_average_1min_at_end},
        'hold': _hold(data, idx),
        **timing,
        'jitter': {'wrench_stamps': _jitter([stamp_ns(w_msgs[i].header) for i in idx['/load_cell/wrench']]),
                   'wrench_arrivals': _jitter([w_arr[i] for i in idx['/load_cell/wrench']]),
                   'plant_bridge_arrivals': _jitter([rec[BRIDGE][0][i] for i in idx[BRIDGE]])},
        'loss_vs_rate': loss_vs_rate,
        'chain': chain,
        'cpu_pct': data.cpu,
        'log_dir': data.log_dir,
        'window': data.window,
        'runs': WINDOWS[data.window],
        'exit_codes': data.exit_codes,
    }
    out['largest_loop_gap_ms'] = _largest_gap(out['jitter'])
    out['cpu_summary'] = _cpu_summary(data.window, data.cpu)
    out['recorder'] = _recorder_view(data.recorder)
    if data.recorder_bag is not None:
        out['recorder_bag'] = data.recorder_bag
    if floor is not None:
        out['ratio_to_floor'] = _ratio_to_floor(out['sensor_to_command_latency_ms'], floor)
    out['targets'] = loop_targets(out)
    return out


def _largest_gap(jitter: dict[str, Any]) -> dict[str, float]:
    """The largest interval between consecutive /load_cell/wrench stamps, and arrivals, in the window [ms]."""
    stamps = jitter['wrench_stamps']['intervals_ms']['max']
    arrivals = jitter['wrench_arrivals']['intervals_ms']['max']
    return {'wrench_stamps': stamps, 'wrench_arrivals': arrivals,
            'max': max(stamps, arrivals) if math.isfinite(stamps) and math.isfinite(arrivals) else math.nan}


def _cpu_summary(window: str, cpu: dict[str, dict[str, float]]) -> dict[str, Any]:
    """The whole graph's CPU (every process but the observer) and the simulated bench's, in % of a core.

    Simulated bench: the sum of plant, load_cell and hv_amplifier processes, or
    the ``bench`` process when it runs only those (``composed_sim``); for
    ``composed`` it comes from the ``composed_sim`` window
    (:func:`attach_simulated_bench`).
    """
    graph = [n for n in cpu if n != 'observer']
    out: dict[str, Any] = {'graph_processes': graph,
                           'graph_total_pct': sum(cpu[n]['mean_pct'] for n in graph),
                           'simulated_bench_pct': None, 'simulated_bench_from': None}
    if all(n in cpu for n in SIM_BENCH_NODES):
        out['simulated_bench_pct'] = sum(cpu[n]['mean_pct'] for n in SIM_BENCH_NODES)
        out['simulated_bench_from'] = 'the sum of the plant, load_cell and hv_amplifier processes'
    elif window == 'composed_sim' and 'bench' in cpu:
        out['simulated_bench_pct'] = cpu['bench']['mean_pct']
        out['simulated_bench_from'] = 'the `bench` process (plant, load_cell, hv_amplifier)'
    return out


def _recorder_view(stats: dict[str, Any] | None) -> dict[str, Any] | None:
    """The recorder's own counts (its whole run): received and lost per topic, and the totals."""
    if not stats:
        return None
    return {'duration_s': stats.get('duration_s'), 'received_total': stats.get('received_total'),
            'lost_total': stats.get('lost_total'),
            'topics': {t: {'received': v.get('received'), 'lost': v.get('lost'),
                           'incompatible': v.get('incompatible')}
                       for t, v in (stats.get('topics') or {}).items()},
            'topics_not_found': stats.get('topics_not_found', []),
            'note': "the recorder's whole run (start to stop), not only the window; lost = DDS SAMPLE_LOST"}


def attach_simulated_bench(composed: dict[str, Any], sim_window: dict[str, Any]) -> None:
    """Give ``composed`` the simulated bench's CPU measured in the ``composed_sim`` window; redo its targets."""
    c = sim_window['cpu_summary']
    composed['cpu_summary']['simulated_bench_pct'] = c['simulated_bench_pct']
    composed['cpu_summary']['simulated_bench_from'] = (
        f"the `bench` process of the composed_sim window ({sim_window['window_s']:.1f} s): "
        '`bench` without --controller/--recorder, force_controller and recorder as processes')
    composed['targets'] = loop_targets(composed)


def _target(figure: str, value: float | None, fmt: str, target: str, met: bool | None,
            **detail: Any) -> dict[str, Any]:
    """One target as the JSON holds it and ``bench/common.py targets`` prints it (``met`` None: a figure)."""
    if value is not None and not math.isfinite(value):
        met = None if met is None else False
    return {'figure': figure, 'value': value, 'fmt': fmt, 'target': target, 'met': met, **detail}


def loop_targets(r: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The targets of bench/README.md for one window's figures (:func:`analyse`)."""
    chain, window = r['chain'], r['window']
    lost = (max(0, chain['wrench_lost_vs_plant_steps'] - 1) + chain['wrench_without_controller_state']
            + chain['states_without_command'])
    missing = r['loss_vs_rate']['/load_cell/wrench']['missing']
    targets = {
        'no_sample_lost': _target('samples lost along the chain', lost, '{:.0f}', '0', lost == 0,
                                  note='plant steps -> wrenches (+-1) -> states -> commands'),
        'wrench_at_full_rate': _target('/load_cell/wrench missing vs 1 kHz', missing, '{:.0f}', '0 (+-1)',
                                       missing <= 1.0),
    }
    rec = r.get('recorder')
    if rec is not None and rec.get('lost_total') is not None:
        targets['recorder_lost_nothing'] = _target("samples lost by the recorder (its run)",
                                                   float(rec['lost_total']), '{:.0f}', '0',
                                                   rec['lost_total'] == 0)
    lat = r['sensor_to_command_latency_ms']
    targets['p99_latency'] = _target('p99 sensor-to-command latency', lat['p99'], '{:.3f} ms', '(figure)', None)
    ratio = nested_get(r, 'ratio_to_floor', 'p99_vs_round_trip')
    targets['p99_latency_within_1_5x_floor'] = _target(
        'p99 latency / floor (two-hop round trip)', ratio, '{:.2f}x', f'<= {MAX_LATENCY_RATIO:g}x',
        None if ratio is None else ratio <= MAX_LATENCY_RATIO,
        ratio_vs_half_round_trip=nested_get(r, 'ratio_to_floor', 'p99_vs_half_round_trip'))
    gap = r['largest_loop_gap_ms']
    targets['largest_loop_gap_under_20ms'] = _target(
        'largest loop gap (/load_cell/wrench stamps, arrivals)', gap['max'], '{:.1f} ms',
        f'< {MAX_LOOP_GAP_MS:g} ms', gap['max'] < MAX_LOOP_GAP_MS,
        wrench_stamps_ms=gap['wrench_stamps'], wrench_arrivals_ms=gap['wrench_arrivals'])
    cpu = r['cpu_summary']
    total = cpu['graph_total_pct']
    targets['whole_graph_cpu_within_120pct'] = _target(
        f"CPU of the whole graph ({len(cpu['graph_processes'])} process"
        f"{'es' if len(cpu['graph_processes']) != 1 else ''})", total, '{:.0f} % of a core',
        f'<= {MAX_GRAPH_CPU_PCT:g} %', total <= MAX_GRAPH_CPU_PCT)
    sim = cpu['simulated_bench_pct']
    targets['simulated_bench_cpu_within_60pct'] = _target(
        'CPU of the simulated bench (plant, load_cell, hv_amplifier)', sim, '{:.0f} % of a core',
        f'<= {MAX_SIM_BENCH_CPU_PCT:g} %' if window == 'composed' else f'(composed: <= {MAX_SIM_BENCH_CPU_PCT:g} %)',
        (None if sim is None else sim <= MAX_SIM_BENCH_CPU_PCT) if window == 'composed' else None,
        measured_as=cpu['simulated_bench_from'])
    if window == 'processes':
        per_node = {n: r['cpu_pct'][n]['mean_pct'] for n in NODES if n in r['cpu_pct']}
        busiest = max(per_node, key=per_node.get) if per_node else None
        targets['node_cpu_under_30pct'] = _target(
            f'CPU of the busiest node process ({busiest})', per_node.get(busiest) if busiest else None,
            '{:.1f} % of a core', f'< {MAX_NODE_CPU_PCT:g} %',
            all(v < MAX_NODE_CPU_PCT for v in per_node.values()), mean_pct=per_node)
    return targets


def print_loop(r: dict[str, Any]) -> None:
    la = r['load_average_1min']
    print(f"closed loop [{r['window']}: {r['runs']}]")
    print(f"  over {r['window_s']:.1f} s (load average {la['start']:.2f} -> {la['end']:.2f}), "
          f"holding {r['hold']['measured_force_mean_n']:.4f} N "
          f"(std {r['hold']['measured_force_std_n'] * 1e3:.2f} mN; controller faults "
          f"{r['hold']['controller_fault_episodes']}x, {r['hold']['controller_fault_states']} states in fault; "
          f"HV disarmed {r['hold']['hv_disarmed_during_run']}x):")
    lat = r['sensor_to_command_latency_ms']
    print(f"  sensor-to-command latency    {fmt_ms(lat)} (p99.9 {lat['p99.9']:.3f}, n {lat['n']})")
    print(f"  wrench stamp -> observer     {fmt_ms(r['wrench_stamp_to_observer_ms'])}")
    print(f"  state after its command      {fmt_ms(r['state_after_command_ms'])}")
    if 'ratio_to_floor' in r:
        f = r['ratio_to_floor']
        print(f"  ratio to the floor           p50 {f['p50_vs_round_trip']:.2f}x / p99 {f['p99_vs_round_trip']:.2f}x"
              f" / max {f['max_vs_round_trip']:.2f}x the round trip; p99 {f['p99_vs_half_round_trip']:.2f}x half of it")
    for name, j in r['jitter'].items():
        d = j['abs_deviation_ms']
        print(f"  jitter {name:22s} |interval - 1 ms| {fmt_ms(d)}; "
              f"{j.get('intervals_over_1_5_ms', 0)} intervals > 1.5 ms, {j.get('intervals_over_5_ms', 0)} > 5 ms")
    g = r['largest_loop_gap_ms']
    print(f"  largest loop gap             {g['wrench_stamps']:.2f} ms between wrench stamps, "
          f"{g['wrench_arrivals']:.2f} ms between their arrivals here")
    c = r['chain']
    print(f"  plant ticks (bridge samples) {c['plant_steps']} of {c['plant_steps_expected']:.0f} "
          f"({100 * c['plant_real_time_ratio']:.2f} % of the rate); lost: wrench vs ticks "
          f"{c['wrench_lost_vs_plant_steps']}, wrench without state {c['wrench_without_controller_state']}, "
          f"state without command {c['states_without_command']}")
    lc = c['load_cell_diagnostics']
    if 'published' in lc:
        print(f"  load cell's own counters over {lc['interval_s']:.1f} s: {lc['bridge_received_by_load_cell']} "
              f"received ({lc['bridge_seen_by_observer']} bridge samples arrived here: loss or backlog), "
              f"{lc['published']} published, {lc['wrenches_seen_by_observer']} of them seen here")
    for topic, v in r['loss_vs_rate'].items():
        print(f"  {topic:26s} {v['received']:6d} received, {v['expected']:8.0f} expected at the rate, "
              f"{v['missing']:5.0f} missing")
    rec = r.get('recorder')
    if rec:
        print(f"  recorder's own counts over its {rec['duration_s'] or 0:.1f} s: {rec['received_total']} received, "
              f"{rec['lost_total']} lost" + ''.join(f"; {t} {v['lost']}" for t, v in rec['topics'].items()
                                                     if v.get('lost')))
    print('  CPU % of one core (mean / busiest second): ' + ', '.join(
        f"{n} {c['mean_pct']:.1f}/{c['peak_pct']:.0f}" for n, c in r['cpu_pct'].items()))
    cs = r['cpu_summary']
    sim = cs['simulated_bench_pct']
    print(f"  CPU of the whole graph {cs['graph_total_pct']:.1f} %; simulated bench "
          + (f"{sim:.1f} % ({cs['simulated_bench_from']})" if sim is not None else 'not measured here'))
    print_window_targets(r)


def print_window_targets(r: dict[str, Any]) -> None:
    """``target <figure>: <value> (<target>) met|MISSED`` for each target of one window."""
    for t in r['targets'].values():
        value = 'not measured' if t['value'] is None else t['fmt'].format(t['value'])
        verdict = '-' if t['met'] is None else ('met' if t['met'] else 'MISSED')
        print(f"  target {t['figure']}: {value} ({t['target']}) {verdict}")


def print_comparison(arrangements: dict[str, dict[str, Any]]) -> None:
    """The arrangements side by side: loss, latency (and its ratio to the floor), loop gap, CPU."""
    names = list(arrangements)

    def cell(r: dict[str, Any], key: str) -> str:
        t = r['targets'].get(key)
        if t is None:
            return ''
        value = 'n/a' if t['value'] is None else t['fmt'].format(t['value'])
        return value + ('' if t['met'] is None else (' met' if t['met'] else ' MISSED'))

    def lat(r: dict[str, Any], k: str) -> str:
        v = r['sensor_to_command_latency_ms'][k]
        f = nested_get(r, 'ratio_to_floor', f'{k}_vs_round_trip')
        return f'{v:.3f} ms' + ('' if f is None else f' ({f:.2f}x)')

    rows = [('samples lost along the chain', lambda r: cell(r, 'no_sample_lost')),
            ('/load_cell/wrench missing', lambda r: cell(r, 'wrench_at_full_rate')),
            ('lost by the recorder (its run)', lambda r: cell(r, 'recorder_lost_nothing')),
            ('latency p50 (x floor)', lambda r: lat(r, 'p50')),
            ('latency p99 (x floor)', lambda r: lat(r, 'p99')),
            ('latency max (x floor)', lambda r: lat(r, 'max')),
            ('p99 target (<= 1.5x)', lambda r: cell(r, 'p99_latency_within_1_5x_floor')),
            ('largest gap, stamps', lambda r: f"{r['largest_loop_gap_ms']['wrench_stamps']:.1f} ms"),
            ('largest gap, arrivals', lambda r: f"{r['largest_loop_gap_ms']['wrench_arrivals']:.1f} ms"),
            ('gap target (< 20 ms)', lambda r: cell(r, 'largest_loop_gap_under_20ms')),
            ('CPU per process [%]', lambda r: ', '.join(f"{n} {c['mean_pct']:.0f}" for n, c in r['cpu_pct'].items()
                                                       if n != 'observer')),
            ('CPU observer [%]', lambda r: f"{r['cpu_pct'].get('observer', {}).get('mean_pct', math.nan):.0f}"),
            ('CPU whole graph (<= 120 %)', lambda r: cell(r, 'whole_graph_cpu_within_120pct')),
            ('CPU simulated bench (<= 60 %)', lambda r: cell(r, 'simulated_bench_cpu_within_60pct'))]
    table = [('', *names)] + [(label, *(fn(arrangements[n]) for n in names)) for label, fn in rows]
    widths = [max(len(row[i]) for row in table) for i in range(len(table[0]))]
    print('arrangements side by side (latency ratios to the floor\'s round trip):')
    for row in table:
        print('  ' + '  '.join(c.ljust(w) for c, w in zip(row, widths)).rstrip())


__all__ = ['analyse', 'attach_simulated_bench', 'loop_targets', 'pair_commands', 'print_comparison',
           'print_loop', 'print_window_targets']

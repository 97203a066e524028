"""The soak benchmark for a minute (``bench/soak.py --duration 60``).

The composed simulated bench, its controller (the nonlinear law) and its recorder hold the
repeating staircase while the recorder splits its bag every 20 s; the benchmark reads the
split bag back as one run. What an hour by hand shows in figures (docs/performance.md),
a minute here shows as a pass or a fail: every file listed, the loop never stopped long
enough for a watchdog, the amplifier live and the controller unfaulted throughout.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
DURATION_S = 60.0
SPLIT_S = 20.0
#: The share of the minute's 1 kHz samples that must be in the bag. The simulated bench
#: skips the stamps of ticks its process was held up for (1 % in a quiet hour, 6 % beside
#: the whole suite): what this catches is a loop that stopped for seconds, or a lost file.
COUNT_FRACTION_MIN = 0.85

def test_a_minute_of_the_soak_splits_its_bag_and_loses_nothing_to_a_split(tmp_path: Path) -> None:
    bag, out = tmp_path / 'bag', tmp_path / 'soak.json'
    proc = subprocess.run(
        [sys.executable, str(REPO / 'bench' / 'soak.py'), '--duration', f'{DURATION_S:g}', '--step-s', '5',
         '--split-s', f'{SPLIT_S:g}', '--sample-s', '5', '--keep-bag', str(bag), '--out', str(out)],
        capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    print(proc.stdout.strip().splitlines()[0])
    result = json.loads(out.read_text())

    # one run in several files, each listed in metadata.yaml and read back
    on_disk = sorted(p.name for p in bag.glob('*.mcap'))
    listed = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert len(on_disk) >= DURATION_S // SPLIT_S, on_disk
    assert sorted(result['files']) == on_disk
    assert sorted(Path(f).name for f in listed['relative_file_paths']) == on_disk

    # the loop ran the whole minute at 1 kHz, through every split: no gap a watchdog would see
    # (the HV driver's is 0.2 s; a split that finished the old file in the loop stopped it 0.9 s)
    for topic, count in result['messages'].items():
        assert count >= COUNT_FRACTION_MIN * DURATION_S * 1000, (topic, count, result['lost_samples'])
    assert result['loop_gaps_over_ms']['100'] == 0, result['loop_gaps_over_ms']
    assert result['controller_fault_samples'] == 0
    assert result['not_live_samples'] == 0

    # the bench process sampled throughout
    samples = result['bench_process']['samples']
    assert len(samples) >= DURATION_S / 5 - 2
    assert all(s['rss_bytes'] > 0 and s['cpu_pct'] > 0 for s in samples)

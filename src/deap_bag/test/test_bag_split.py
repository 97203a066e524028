"""Split bags (``BagWriter(max_bag_size=..., max_bag_duration_s=...)``): every file a finished
MCAP file of its own, ``metadata.yaml`` listing them all, the reader giving the run back as one,
and a writer killed mid-run losing less than 100 ms, of its last file only."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest
import yaml
from mcap.reader import make_reader

from deap_bag import BagReader, BagWriter, bench_typestore
from deap_bag.file_retire import RETIRE_SWITCH_INTERVAL_S

STORE = bench_typestore()
T = STORE.types
T0 = 1_700_000_000_000_000_000  # ns
FLOAT = 'std_msgs/msg/Float64'
MAGIC = b'\x89MCAP0\r\n'


def cdr(value: float) -> bytes:
    return STORE.serialize_cdr(T[FLOAT](data=value), FLOAT)


def metadata(bag) -> dict:
    return yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']


def finished(path) -> bool:
    """The file ends with the MCAP magic after its footer, and has its summary (a whole file)."""
    with open(path, 'rb') as fh:
        fh.seek(-8, os.SEEK_END)
        if fh.read() != MAGIC:
            return False
        fh.seek(0)
        return make_reader(fh).get_summary() is not None


def test_a_bag_split_by_duration_reads_back_as_one_run(tmp_path):
    bag = tmp_path / 'run'
    with BagWriter(bag, fsync=False, clock=lambda: 0.0, max_bag_duration_s=1.0,
                   config={'force_controller': {'kp': 0.5}}) as w:
        for i in range(3500):   # 3.5 s at 1 kHz, two topics
            w.write('/x', cdr(i), T0 + i * 1_000_000, msgtype=FLOAT)
            if i % 10 == 0:
                w.write('/y', cdr(-i), T0 + i * 1_000_000 + 1, msgtype=FLOAT)
            if i == 1700:
                w.record_config_change({'force_controller.kp': 0.6}, T0 + i * 1_000_000)
        paths = w.mcap_paths
    assert [p.name for p in paths] == ['run_0.mcap', 'run_1.mcap', 'run_2.mcap', 'run_3.mcap']
    assert all(finished(p) for p in paths)
    info = metadata(bag)
    assert info['relative_file_paths'] == [p.name for p in paths]
    assert sum(f['message_count'] for f in info['files']) == info['message_count'] == 3500 + 350
    assert all(f['message_count'] > 0 for f in info['files'])
    # a file spans a second of receive time at most (it splits at the first flush after it)
    spans = [f['duration']['nanoseconds'] for f in info['files']]
    assert all(s <= 1_000_000_000 + 50_000_000 for s in spans) and spans[0] >= 1_000_000_000
    starts = [f['starting_time']['nanoseconds_since_epoch'] for f in info['files']]
    assert starts == sorted(starts) and starts[0] == T0
    with BagReader(bag) as r:
        assert r.complete and not r.problems and r.message_count == 3500 + 350
        assert r.config == {'force_controller': {'kp': 0.5}}
        assert [changes for _, changes in r.config_updates] == [{'force_controller.kp': 0.6}]
        xs = [(m.log_time_ns, m.msg.data) for m in r.iter_messages(['/x'])]
    assert [t for t, _ in xs] == [T0 + i * 1_000_000 for i in range(3500)]
    assert [v for _, v in xs] == [float(i) for i in range(3500)]


def test_a_bag_split_by_size_keeps_each_file_near_the_bound(tmp_path):
    bag = tmp_path / 'run'
    payload = STORE.serialize_cdr(T['std_msgs/msg/String'](data='x' * 900), 'std_msgs/msg/String')
    with BagWriter(bag, fsync=True, max_bag_size=200 * 1024, flush_bytes=32 * 1024) as w:
        for i in range(900):   # ~830 KB
            w.write('/s', payload, T0 + i * 1_000_000, msgtype='std_msgs/msg/String')
        paths = w.mcap_paths
    sizes = [p.stat().st_size for p in paths]
    assert len(paths) == 4 and all(finished(p) for p in paths), sizes
    # each but the last reached the bound at a flush and holds at most one more chunk
    assert all(200 * 1024 <= s <= 200 * 1024 + 40 * 1024 for s in sizes[:-1]), sizes
    with BagReader(bag) as r:
        assert r.message_count == 900 and r.complete


@pytest.mark.parametrize('kwargs, message', [
    ({'max_bag_size': 1000}, 'max_bag_size must be 0 (no split) or at least 88064 bytes'),
    ({'max_bag_size': -1}, 'max_bag_size'),
    ({'max_bag_duration_s': -1.0}, 'max_bag_duration_s'),
    ({'max_bag_duration_s': float('inf')}, 'max_bag_duration_s'),
])
def test_a_bad_split_bound_is_refused_before_anything_is_written(tmp_path, kwargs, message):
    with pytest.raises(ValueError, match=message.replace('(', r'\(').replace(')', r'\)')):
        BagWriter(tmp_path / 'b', **kwargs)
    assert not (tmp_path / 'b').exists()


WRITER = textwrap.dedent('''
    import sys, time
    from deap_bag import BagWriter, bench_typestore
    store = bench_typestore()
    data = store.serialize_cdr(store.types['std_msgs/msg/Float64'](data=1.0), 'std_msgs/msg/Float64')
    w = BagWriter(sys.argv[1], max_bag_duration_s=0.5)
    print('open', flush=True)
    next_s = time.monotonic()
    while True:                      # 1 kHz, stamped with the wall clock
        w.write('/x', data, time.time_ns(), msgtype='std_msgs/msg/Float64')
        w.poll()
        next_s += 0.001
        time.sleep(max(0.0, next_s - time.monotonic()))
''')


def test_a_killed_writer_loses_under_100_ms_of_its_last_file_only(tmp_path):
    bag = tmp_path / 'run'
    child = subprocess.Popen([sys.executable, '-c', WRITER, str(bag)], stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == 'open'
        deadline = time.monotonic() + 30.0
        while not (bag / 'run_3.mcap').exists():   # three files finished: 1.5 s of messages
            assert time.monotonic() < deadline and child.poll() is None
            time.sleep(0.01)
        time.sleep(0.2)
        killed_ns = time.time_ns()
        os.kill(child.pid, signal.SIGKILL)
    finally:
        child.kill()
        child.wait(10)
    files = sorted(bag.glob('run_*.mcap'), key=lambda p: int(p.stem.split('_')[1]))
    assert len(files) >= 4
    # the file before the last may still be being finished by its thread as the kill came (it has
    # every chunk then, and is scanned)
    assert all(finished(p) for p in files[:-2]) and not finished(files[-1])
    with BagReader(bag) as r:
        last_ns = r.end_ns
        counts = [sum(1 for _ in BagReader(p).iter_raw()) for p in files[:-1]]
    assert killed_ns - last_ns < 100_000_000
    assert all(c >= 400 for c in counts), counts   # ~500 messages in each finished file


def test_the_split_leaves_finishing_the_old_file_to_a_thread_of_its_own(tmp_path, monkeypatch):
    import threading

    from mcap.writer import Writer
    real_finish = Writer.finish
    release = threading.Event()
    finishing: list[str] = []

    switch: list[float] = []
    before_s = sys.getswitchinterval()

    def held_finish(self):
        finishing.append(threading.current_thread().name)
        switch.append(sys.getswitchinterval())
        assert release.wait(10.0)
        real_finish(self)
    monkeypatch.setattr(Writer, 'finish', held_finish)
    bag = tmp_path / 'run'
    w = BagWriter(bag, fsync=False, clock=lambda: 0.0, max_bag_duration_s=1.0)
    for i in range(1500):   # the split after 1 s: the writes go on while run_0.mcap is finished
        w.write('/x', cdr(i), T0 + i * 1_000_000, msgtype=FLOAT)
    assert [p.name for p in w.mcap_paths] == ['run_0.mcap', 'run_1.mcap']
    deadline = time.monotonic() + 10.0
    while not finishing:
        assert time.monotonic() < deadline, 'nothing finishes run_0.mcap'
        time.sleep(0.01)
    assert finishing == ['bag-retire']
    assert not finished(bag / 'run_0.mcap')
    with BagReader(bag) as reader:        # read meanwhile: run_0.mcap by scanning
        assert reader.message_count >= 1000
    release.set()
    w.close()
    assert finishing == ['bag-retire', 'MainThread']    # the last file at close
    # the retire runs with the short switch interval (the loop's threads wait less for the GIL),
    # and the process's own is back once it is done (close() waits for it)
    assert switch[0] == RETIRE_SWITCH_INTERVAL_S
    assert sys.getswitchinterval() == before_s
    assert finished(bag / 'run_0.mcap') and finished(bag / 'run_1.mcap')
    with BagReader(bag) as reader:
        assert reader.complete
        assert [m.log_time_ns for m in reader.iter_raw()] == [T0 + i * 1_000_000 for i in range(1500)]


def test_without_metadata_yaml_the_files_are_read_in_the_order_they_were_written(tmp_path):
    bag = tmp_path / 'run'
    with BagWriter(bag, fsync=False, clock=lambda: 0.0, max_bag_duration_s=0.1) as w:
        for i in range(2000):   # files of 150 ms: the first flush (every 50 ms) past 100 ms
            w.write('/x', cdr(i), T0 + i * 1_000_000, msgtype=FLOAT)
    (bag / 'metadata.yaml').unlink()
    with BagReader(bag) as r:
        assert len(r.files) >= 11   # run_10.mcap sorts before run_2.mcap by name
        assert [p.name for p in r.files] == [f'run_{i}.mcap' for i in range(len(r.files))]
        assert r.message_count == 2000


def test_info_lists_every_file_and_export_gives_the_split_run_as_the_whole(tmp_path):
    from deap_bag.export import to_dataframe
    from deap_bag.info import disagreements, info_text

    split, whole = tmp_path / 'split', tmp_path / 'whole'
    writers = [BagWriter(split, fsync=False, clock=lambda: 0.0, max_bag_duration_s=0.5),
               BagWriter(whole, fsync=False, clock=lambda: 0.0)]
    for w in writers:
        with w:
            for i in range(2000):
                w.write('/x', cdr(0.5 * i), T0 + i * 1_000_000, msgtype=FLOAT)
    with BagReader(split) as r:
        text = info_text(r)
        assert not disagreements(r)
        names = [p.name for p in r.files]
    assert len(names) >= 3
    files = text.split('Files:', 1)[1].split('Bag size:', 1)[0].split()
    assert files == names and 'Messages:          2000' in text
    a, b = to_dataframe(split, '/x'), to_dataframe(whole, '/x')
    assert a.equals(b) and len(a) == 2000


def test_the_flush_at_close_opens_no_empty_file(tmp_path):
    bag = tmp_path / 'run'
    with BagWriter(bag, fsync=False, clock=lambda: 0.0, max_bag_duration_s=0.1, flush_interval_s=1.0) as w:
        for i in range(150):   # 150 ms in the open chunk: the close's flush reaches the bound
            w.write('/x', cdr(i), T0 + i * 1_000_000, msgtype=FLOAT)
        assert w.flush_count == 0
    assert [f['message_count'] for f in metadata(bag)['files']] == [150]
    assert [p.name for p in bag.glob('*.mcap')] == ['run_0.mcap']


def test_a_file_opened_as_the_recording_was_killed_is_read_though_not_listed(tmp_path):
    bag = tmp_path / 'run'
    w = BagWriter(bag, fsync=False, clock=lambda: 0.0, max_bag_duration_s=0.1)
    for i in range(250):
        w.write('/x', cdr(i), T0 + i * 1_000_000, msgtype=FLOAT)
    names = [p.name for p in w.mcap_paths]   # the last one open, unfinished
    assert len(names) >= 2
    # as if killed after the next file was opened and before metadata.yaml listed it
    info = metadata(bag)
    info['relative_file_paths'] = names[:-1]
    (bag / 'metadata.yaml').write_text(yaml.safe_dump({'rosbag2_bagfile_information': info}, sort_keys=False))
    w._file.flush()
    with BagReader(bag) as r:
        assert [p.name for p in r.files] == names
        assert not r.complete and any('does not list' in x for x in r.warnings)
    w.close()


class _Killed(BaseException):
    """What the writer meets in these tests where a SIGKILL would stop it."""


def test_a_writer_stopped_as_it_opens_a_split_file_leaves_no_empty_mcap(tmp_path, monkeypatch):
    import deap_bag.writer as writer_module
    bag = tmp_path / 'run'
    w = BagWriter(bag, fsync=False, clock=lambda: 0.0, max_bag_duration_s=1.0)
    real_replace = os.replace
    opened: list[str] = []

    def killed_at_the_split(src, dst):
        if str(dst).endswith('.mcap'):       # (metadata.yaml is replaced too)
            opened.append(os.path.basename(dst))
            raise _Killed                     # run_0.mcap was opened before the patch
        real_replace(src, dst)
    monkeypatch.setattr(writer_module.os, 'replace', killed_at_the_split)
    with pytest.raises(_Killed):
        for i in range(1500):   # the split after 1 s opens run_1.mcap
            w.write('/x', cdr(i), T0 + i * 1_000_000, msgtype=FLOAT)
    assert opened == ['run_1.mcap']
    assert sorted(p.name for p in bag.iterdir() if p.suffix == '.mcap') == ['run_0.mcap']
    assert (bag / 'run_1.mcap.opening').stat().st_size > 0         # its header, under the other name
    with BagReader(bag) as reader:
        assert [m.log_time_ns for m in reader.iter_raw()][-1] >= T0 + 999_000_000
        assert reader.message_count >= 1000
        # run_0.mcap is finished, yet the recording did not end: the bag says so
        assert not reader.complete
        assert sum('run_1.mcap.opening: the recording ended as it opened' in line
                   for line in reader.warnings + reader.problems) == 1   # one line where info prints both


def test_an_empty_mcap_file_of_a_killed_recording_is_left_out_with_a_warning(tmp_path):
    bag = tmp_path / 'run'
    with BagWriter(bag, fsync=False, clock=lambda: 0.0, max_bag_duration_s=1.0) as w:
        for i in range(1500):
            w.write('/x', cdr(i), T0 + i * 1_000_000, msgtype=FLOAT)
    (bag / 'run_2.mcap').write_bytes(b'')   # as another writer (or an older one) killed at a split leaves it
    (bag / 'run_3.mcap').write_bytes(MAGIC[:5])
    with BagReader(bag) as reader:
        assert [f.name for f in reader.files] == ['run_0.mcap', 'run_1.mcap']
        assert reader.message_count == 1500
        assert sum('is empty: the recording ended as it was opened' in w for w in reader.warnings) == 2
    (bag / 'run_3.mcap').write_bytes(b'\x00' * 64)   # more than the magic, and not MCAP: damage, said so
    with pytest.raises(Exception, match='not an MCAP file'):
        BagReader(bag)

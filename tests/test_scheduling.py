"""SCHED_FIFO for a loop node's executor thread (deap_common.scheduling), no ROS graph.

Each check runs in a thread of its own: the policy is per thread, and the
test process's own threads must stay on the normal scheduler.
"""

import os
import threading

import pytest

from deap_common import scheduling


def _in_thread(fn):
    result = {}

    def run():
        try:
            result['value'] = fn()
        except BaseException as exc:
            result['error'] = exc

    thread = threading.Thread(target=run)
    thread.start()
    thread.join(timeout=10)
    if 'error' in result:
        raise result['error']
    return result['value']


def test_zero_asks_for_nothing():
    assert _in_thread(lambda: (scheduling.configure_sched_fifo(0), scheduling.current_policy())) \
        == (None, scheduling.current_policy())


@pytest.mark.parametrize('priority', [-1, 100])
def test_out_of_range_is_refused(priority):
    with pytest.raises(ValueError, match='outside 1-99'):
        scheduling.configure_sched_fifo(priority)


ROOT = pytest.mark.skipif(os.geteuid() != 0, reason='SCHED_FIFO needs rtprio rights')


def _policy_of_a_new_thread():
    return _in_thread(scheduling.current_policy)


@ROOT
def test_the_calling_thread_alone():
    before = scheduling.current_policy()
    reason, policy = _in_thread(lambda: (scheduling.configure_sched_fifo(50, whole_process=False),
                                         scheduling.current_policy()))
    assert reason is None
    assert policy == ('SCHED_FIFO', 50)
    assert scheduling.current_policy() == before == ('SCHED_OTHER', 0)


@ROOT
def test_the_whole_process_in_a_child():
    """Every thread, those started before and after: run in a child process (this one stays)."""
    import multiprocessing

    def child(queue):
        ready, stop = threading.Event(), threading.Event()
        seen = {}

        def earlier():
            ready.set()
            stop.wait(10)
            seen['earlier'] = scheduling.current_policy()

        thread = threading.Thread(target=earlier)
        thread.start()
        ready.wait(10)
        reason = scheduling.configure_sched_fifo(30)
        later = _policy_of_a_new_thread()
        stop.set()
        thread.join(10)
        queue.put((reason, scheduling.current_policy(), seen['earlier'], later))

    context = multiprocessing.get_context('fork')
    queue = context.Queue()
    process = context.Process(target=child, args=(queue,))
    process.start()
    result = queue.get(timeout=30)
    process.join(30)
    assert result == (None, ('SCHED_FIFO', 30), ('SCHED_FIFO', 30), ('SCHED_FIFO', 30))
    assert scheduling.current_policy() == ('SCHED_OTHER', 0)


def test_without_the_right_it_says_how_to_get_it(monkeypatch):
    def refuse(*_args):
        raise PermissionError(1, 'Operation not permitted')

    monkeypatch.setattr(os, 'sched_setscheduler', refuse)
    reason = scheduling.configure_sched_fifo(50)
    assert reason.startswith('SCHED_FIFO priority 50 not permitted (rtprio limit ')
    assert 'rtprio 99" in /etc/security/limits.conf' in reason
    assert 'thread_priority:=0' in reason


def test_the_parameter_is_off_unless_set_and_the_lab_value_is_ros2_controls():
    spec = scheduling.THREAD_PRIORITY_PARAM
    assert (spec.name, spec.default, spec.min, spec.max, spec.read_only) == \
        ('thread_priority', 0, 0, 99, True)
    assert scheduling.RECOMMENDED_PRIORITY == 50


@ROOT
def test_reset_on_fork_starts_children_on_the_normal_scheduler():
    import subprocess
    import sys

    def run_child():
        assert scheduling.configure_sched_fifo(20, whole_process=False, reset_on_fork=True) is None
        return (scheduling.current_policy(), subprocess.run(
            [sys.executable, '-c', 'import os; print(os.sched_getscheduler(0))'],
            capture_output=True, text=True, check=True).stdout.strip())

    policy, child = _in_thread(run_child)
    assert policy == ('SCHED_FIFO', 20)
    assert int(child) == os.SCHED_OTHER


def test_auto_is_the_lab_priority_where_permitted_else_off(monkeypatch):
    permitted = scheduling.fifo_permitted(scheduling.RECOMMENDED_PRIORITY)
    assert scheduling.resolve_priority('auto') == (scheduling.RECOMMENDED_PRIORITY if permitted else 0)
    assert scheduling.current_policy() == ('SCHED_OTHER', 0)   # the check left no trace here
    monkeypatch.setattr(scheduling, 'fifo_permitted', lambda _p=50: False)
    assert scheduling.resolve_priority(' AUTO ') == 0
    assert scheduling.resolve_priority('40') == 40 and scheduling.resolve_priority('0') == 0
    for bad in ('100', '-1', 'high', ''):
        with pytest.raises(ValueError, match='0-99 or auto'):
            scheduling.resolve_priority(bad)
    assert not scheduling.fifo_permitted(0) and not scheduling.fifo_permitted(100)


def test_lock_memory_locks_the_pages_or_says_why_not():
    import subprocess
    import sys
    code = ('from deap_common.scheduling import lock_memory; why = lock_memory(); '
            'lck = [l for l in open("/proc/self/status") if l.startswith("VmLck")][0].split()[1]; '
            'print(why, int(lck))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, check=True).stdout.split()
    why, locked_kb = ' '.join(out[:-1]), int(out[-1])
    if why == 'None':
        assert locked_kb > 1000          # the interpreter and its libraries, at least
    else:
        assert 'mlockall refused' in why and 'ulimit -l' in why and locked_kb == 0

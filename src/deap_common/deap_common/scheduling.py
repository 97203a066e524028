"""Real-time scheduling of a loop node's process (Linux ``SCHED_FIFO``).

A lab PC is never idle. At the normal scheduler's priority, any busy process
(a compile, a second ``ros2`` call, a test) can keep the 1 kHz loop off the
CPU for tens of milliseconds, and 0.2 s of that trips the HV driver's
watchdog. The drivers, the plant and the controller therefore can ask for
``SCHED_FIFO``, as ``ros2_control``'s controller manager does for its
update loop (its ``thread_priority`` parameter, 50 there, realtime_tools'
``configure_sched_fifo``); here it is off unless set (``thread_priority``
0), for

* every thread of the process, Fast DDS's included, not only the
  executor's: a callback that publishes can wait on a writer's lock that a
  DDS thread holds, and a DDS thread at the normal priority behind a busy
  process would hold it for as long as that process runs (priority
  inversion). Threads started later inherit the policy. A runaway thread
  can take one core, never the machine, where the kernel keeps a share of
  every second for the rest (``/proc/sys/kernel/sched_rt_runtime_us``,
  950000 of ``sched_rt_period_us`` 1000000 by default: 5 %; a machine set
  to 1000000 or -1 keeps none);
* where the user may not (no ``rtprio`` in ``/etc/security/limits.conf``,
  ``ulimit -r`` 0), the node says so once and runs at the normal priority;
* with it, the process's memory is locked (:func:`lock_memory`, as ros2_control's
  ``lock_memory``): a page reclaimed from a real-time process would stall it
  behind the disk. Where ``ulimit -l`` refuses, the node says so and runs on.

This module is pure (no rclpy): :func:`configure_sched_fifo` is called by
:func:`deap_common.rosutil.spin` with the highest ``thread_priority`` of the
nodes it spins, before it spins them.
"""

from __future__ import annotations

import os

from deap_common.params import ParamSpec


def thread_priority_param(default: int = 0, why: str = '') -> ParamSpec:
    """The ``thread_priority`` parameter; read once, when the node's executor starts."""
    return ParamSpec(
        'thread_priority', default,
        "SCHED_FIFO priority (1-99) of this node's process (its executor's and DDS's threads), "
        "as ros2_control's thread_priority; 0 = the normal scheduler" + (f' ({why})' if why else '')
        + '. Needs rtprio rights (ulimit -r); without them the node warns and runs at the normal '
        'priority', '', min=0, max=99, read_only=True)


#: What each node of the loop declares (plant, both drivers, controller). Off by default:
#: a real-time graph takes the CPU from everything at the normal priority, the test
#: suite's observers and a second bench on the same machine included; a lab PC that
#: runs one bench sets 50 (ros2_control's default), the recorder 40.
RECOMMENDED_PRIORITY = 50
THREAD_PRIORITY_PARAM = thread_priority_param(0)

_HOW_TO_ALLOW = ('allow it with "@realtime - rtprio 99" in /etc/security/limits.conf and the user '
                 'in group realtime (or run as root), or set thread_priority:=0 to silence this')


def configure_sched_fifo(priority: int, *, whole_process: bool = True,
                         reset_on_fork: bool = False) -> str | None:
    """Put this process's threads (or only the calling one) on ``SCHED_FIFO``; None, or why not.

    ``priority`` 0 asks for nothing (None). Out-of-range priorities raise
    ValueError: the parameter's range already refuses them. A thread that
    ends while this runs is skipped. ``reset_on_fork``: the processes this one
    starts begin on the normal scheduler (``SCHED_RESET_ON_FORK``), as a test
    process that launches nodes wants.
    """
    if priority == 0:
        return None
    if not 1 <= priority <= 99:
        raise ValueError(f'SCHED_FIFO priority {priority} outside 1-99')
    if not hasattr(os, 'sched_setscheduler'):
        return 'this system has no SCHED_FIFO (not Linux)'
    param = os.sched_param(priority)
    policy = os.SCHED_FIFO | (os.SCHED_RESET_ON_FORK if reset_on_fork else 0)
    try:
        os.sched_setscheduler(0, policy, param)  # first the caller: refused here, if at all
        for tid in _thread_ids() if whole_process else ():
            try:
                os.sched_setscheduler(tid, policy, param)
            except ProcessLookupError:
                pass  # the thread has ended
    except PermissionError:
        limit = _rtprio_limit()
        return (f'SCHED_FIFO priority {priority} not permitted (rtprio limit {limit}); '
                + _HOW_TO_ALLOW)
    except OSError as exc:
        return f'SCHED_FIFO priority {priority} refused: {exc}'
    return None


_MCL_CURRENT, _MCL_FUTURE = 1, 2


def lock_memory() -> str | None:
    """Lock this process's pages in memory, now and later (``mlockall``); None, or why not.

    As realtime_tools' ``lock_memory``: a page the kernel reclaims (file-backed code and
    libraries, dropped under memory pressure or by a proactive reclaimer such as DAMON's
    ``pageout``) costs a disk read when it is next touched, and a thread on ``SCHED_FIFO``
    waits for that read like any other.
    """
    import ctypes
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
            return f'mlockall refused: {os.strerror(ctypes.get_errno())} (ulimit -l)'
    except (OSError, AttributeError) as exc:
        return f'mlockall unavailable: {exc}'
    return None


def fifo_permitted(priority: int = RECOMMENDED_PRIORITY) -> bool:
    """Whether this process may put a thread on ``SCHED_FIFO`` at ``priority`` (tried on a
    short-lived thread of its own, which ends on the normal scheduler)."""
    import threading
    if not hasattr(os, 'sched_setscheduler') or not 1 <= priority <= 99:
        return False
    result: list[bool] = []

    def attempt() -> None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except OSError:
            result.append(False)
            return
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        result.append(True)
    thread = threading.Thread(target=attempt, name='fifo-check')
    thread.start()
    thread.join()
    return bool(result and result[0])


def resolve_priority(text: str, default: int = RECOMMENDED_PRIORITY) -> int:
    """A priority setting as text: a number 0-99, or ``auto`` (``default`` if
    :func:`fifo_permitted`, else 0). Raises ValueError for anything else."""
    text = text.strip().lower()
    if text == 'auto':
        return default if fifo_permitted(default) else 0
    if not text.isdigit() or not 0 <= int(text) <= 99:
        raise ValueError(f'a SCHED_FIFO priority is 0-99 or auto, got {text!r}')
    return int(text)


def restore_normal_scheduling() -> None:
    """Every thread of this process back on the normal scheduler (undoes :func:`configure_sched_fifo`)."""
    for tid in _thread_ids():
        try:
            os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
        except ProcessLookupError:
            pass


def current_policy(tid: int = 0) -> tuple[str, int]:
    """A thread's policy name and priority, e.g. ``('SCHED_FIFO', 50)``; 0 = the calling one."""
    policy = os.sched_getscheduler(tid) & ~os.SCHED_RESET_ON_FORK
    names = {os.SCHED_OTHER: 'SCHED_OTHER', os.SCHED_FIFO: 'SCHED_FIFO', os.SCHED_RR: 'SCHED_RR'}
    return names.get(policy, str(policy)), os.sched_getparam(tid).sched_priority


def _thread_ids() -> list[int]:
    return [int(tid) for tid in os.listdir('/proc/self/task')]


def _rtprio_limit() -> str:
    import resource
    soft, _hard = resource.getrlimit(resource.RLIMIT_RTPRIO)
    return 'unlimited' if soft == resource.RLIM_INFINITY else str(soft)

"""deap_common.handover: a background thread hands work to each executor the bench spins.

One node in this process on the test's own domain, spun by the EventsExecutor (the bench's)
and by the SingleThreadedExecutor; a thread notifies as the serial reader does.
"""

from __future__ import annotations

import threading

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor

from deap_common.handover import Handover

TIMEOUT_S = 10.0
NOTIFICATIONS = 2000


@pytest.fixture
def context(ros_graph):
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_graph.domain_id,
               signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    yield ctx
    ctx.try_shutdown()


class Drain:
    """The callback: counts its runs and the work it took, and which thread ran it."""

    def __init__(self) -> None:
        self.waiting = 0
        self.taken = 0
        self.runs = 0
        self.threads: set[int] = set()
        self.changed = threading.Condition()

    def add(self) -> None:
        with self.changed:
            self.waiting += 1

    def __call__(self) -> None:
        with self.changed:
            self.taken += self.waiting
            self.waiting = 0
            self.runs += 1
            self.threads.add(threading.get_ident())
            self.changed.notify_all()

    def wait_for(self, predicate, timeout_s: float) -> bool:
        with self.changed:
            return self.changed.wait_for(predicate, timeout_s)


@pytest.mark.parametrize('executor_type', [EventsExecutor, SingleThreadedExecutor])
def test_every_notification_is_answered_on_the_executor_thread(context, executor_type):
    node = rclpy.create_node('handover_test', context=context)
    executor = executor_type(context=context)
    executor.add_node(node)
    drain = Drain()
    handover = Handover(node, drain)
    spinning = threading.Event()
    stop = threading.Event()
    spin_ident: list[int] = []

    def spin() -> None:
        spin_ident.append(threading.get_ident())
        spinning.set()
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    try:
        assert spinning.wait(TIMEOUT_S)
        for _ in range(NOTIFICATIONS):   # as fast as a reader can: bursts while a run is pending
            drain.add()
            handover.notify()
        # every task posted has run, and the last run took what the last notification left
        assert drain.wait_for(lambda: drain.runs == handover.posted and drain.waiting == 0, TIMEOUT_S), \
            (drain.taken, drain.runs, handover.posted)
    finally:
        stop.set()
        spinner.join(TIMEOUT_S)
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
    assert drain.taken == NOTIFICATIONS
    assert drain.threads == set(spin_ident)
    assert 1 <= handover.posted <= NOTIFICATIONS
    assert handover.failed == 0


def test_a_notification_before_the_node_has_an_executor_posts_nothing(context):
    node = rclpy.create_node('handover_idle', context=context)
    try:
        drain = Drain()
        handover = Handover(node, drain)
        handover.notify()
        assert handover.posted == 0 and drain.runs == 0
    finally:
        node.destroy_node()

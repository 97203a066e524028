"""Hand work from a background thread to a node's executor at once (rclpy, no polling timer).

A serial reader thread that has queued samples wants the executor to drain them now, not
when a polling timer next comes round. A guard condition is rclpy's way, but the
``EventsExecutor`` refuses guard conditions ("Guard conditions not supported"); its
``create_task`` is thread-safe (it posts to the executor's event loop), as is the
``SingleThreadedExecutor``'s (a lock and its own guard condition). :class:`Handover` posts
one task per burst: while one is pending, further :meth:`notify` calls post nothing, so a
stalled executor never collects a backlog of tasks.
"""

from __future__ import annotations

from collections.abc import Callable

from rclpy.node import Node


class Handover:
    """Runs ``callback()`` on ``node``'s executor soon after :meth:`notify` (from any thread).

    ``callback`` runs at least once after every :meth:`notify` whose node has an executor;
    a notification before the node is added to one is dropped (the caller's own timer, if
    it has one, catches up). ``callback`` should take everything that is waiting: one run
    may answer several notifications.
    """

    def __init__(self, node: Node, callback: Callable[[], None]) -> None:
        self._node = node
        self._callback = callback
        self._pending = False
        self.posted = 0  #: tasks posted to the executor
        self.failed = 0  #: posts the executor refused (it was shutting down)

    def notify(self) -> None:
        """Ask for ``callback`` to run on the executor's thread; never blocks."""
        if self._pending:
            return
        executor = self._node.executor
        if executor is None:
            return
        self._pending = True
        try:
            executor.create_task(self._run)
        except RuntimeError:   # the executor is shutting down: nothing will run it
            self._pending = False
            self.failed += 1
            return
        self.posted += 1

    def _run(self) -> None:
        # cleared before the callback takes the work: a notify() after this posts again
        self._pending = False
        self._callback()

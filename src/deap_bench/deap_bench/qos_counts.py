"""A subscription's DDS lost-sample and incompatible-QoS totals, read by polling.

rclpy hands QoS events (``SubscriptionEventCallbacks``) to a callback that the executor
registers with the middleware. In rmw_fastrtps 8.4 (the pinned Jazzy wheels) that path
can deadlock. The DDS receive thread holds the reader's mutex while it reports a lost
sample to rmw, and rmw then locks its event mutex. The executor's ``rcl_take_event``
locks the event mutex first, then asks the reader for its SAMPLE_LOST status, which
locks the reader's mutex. This AB-BA lock-order inversion was fixed upstream in
ros2/rmw_fastrtps#890. A recorder that lost a burst of samples hung in it, its only
thread blocked in ``DataReaderImpl::get_sample_lost_status``.

Without a callback the middleware leaves these statuses out of the reader's listener
mask, so the receive thread never takes the event mutex. Only the thread that polls
locks both, always in one order. :class:`QosCounts` takes the two events from the
executor's thread when :meth:`QosCounts.poll` is called, on a timer.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from rclpy.event_handler import QoSSubscriptionEventType
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

_LOST = QoSSubscriptionEventType.RCL_SUBSCRIPTION_MESSAGE_LOST
_INCOMPATIBLE = QoSSubscriptionEventType.RCL_SUBSCRIPTION_REQUESTED_INCOMPATIBLE_QOS


@dataclass(frozen=True)
class Totals:
    """The totals since the subscription was created."""

    lost: int
    incompatible: int


class QosCounts:
    """The MESSAGE_LOST and REQUESTED_INCOMPATIBLE_QOS totals of one subscription.

    The subscription must be created with
    ``SubscriptionEventCallbacks(use_default_callbacks=False)`` so that no event callback
    is registered for it. :meth:`destroy` before the subscription is destroyed.
    """

    def __init__(self, subscription: Any) -> None:
        handle = subscription.handle
        with handle:
            self._lost = _rclpy.EventHandle(handle, _LOST)
            self._incompatible = _rclpy.EventHandle(handle, _INCOMPATIBLE)
        self._totals = Totals(0, 0)

    def poll(self) -> Totals:
        """Take both events (``None`` when nothing changed) and return the totals."""
        lost = _take(self._lost)
        incompatible = _take(self._incompatible)
        self._totals = Totals(
            self._totals.lost if lost is None else int(lost.total_count),
            self._totals.incompatible if incompatible is None else int(incompatible.total_count))
        return self._totals

    def destroy(self) -> None:
        self._lost.destroy_when_not_in_use()
        self._incompatible.destroy_when_not_in_use()


def _take(event: Any) -> Any:
    with event:
        return event.take_event()

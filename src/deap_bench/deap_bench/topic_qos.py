"""Which QoS the recorder subscribes with and the player publishes with (no rclpy).

Also :func:`message_class`, the generated Python class of a type name, which both
nodes need to create their (raw) subscriptions and publishers.

DDS matches a subscription to a publisher only if the request is no stricter than the
offer: a ``reliable`` request does not match a ``best_effort`` offer, a
``transient_local`` request does not match a ``volatile`` one. So, as rosbag2 does
(``adapt_request_to_offers``):

* the **recorder** asks for the strictest policy *every* publisher offers: reliable
  only if all publishers are reliable (then it gets every sample by retransmission),
  transient-local only if all are (then it also gets the latched history);
* the **player** offers the most generous policy *any* recorded publisher offered:
  reliable if any was, transient-local if any was, so that every subscriber one of the
  original publishers matched matches the player too. A bag with no recorded profile
  (another tool's) is played reliable and volatile, rosbag2's default.

History and depth are not discoverable (rmw reports ``unknown`` and 0), so they are
chosen here: the recorder keeps *all* samples (KEEP_ALL; see :mod:`.recorder_node` for
why this makes every loss visible) and the player keeps the last
:data:`PLAYER_VOLATILE_DEPTH` samples per volatile topic (room for a slow reliable
subscriber) and :data:`PLAYER_LATCHED_DEPTH` for a latched one (a late joiner gets the
newest value, as from the original latched publisher).
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from typing import Any, NamedTuple

from deap_bag.qos import QosProfile

#: Depth of a volatile publisher of the player (1 s of a 1 kHz topic).
PLAYER_VOLATILE_DEPTH = 1000
#: Depth of a transient-local (latched) publisher of the player when the bag has none.
PLAYER_LATCHED_DEPTH = 1


class Policies(NamedTuple):
    """The QoS policies a node must choose itself (rmw's policy names)."""

    reliability: str  #: ``reliable`` or ``best_effort``
    durability: str  #: ``transient_local`` or ``volatile``
    depth: int  #: keep-last depth; 0 means keep all


def _check_profiles(profiles: Sequence[QosProfile], name: str) -> None:
    if isinstance(profiles, (str, bytes)) or not all(isinstance(p, QosProfile) for p in profiles):
        raise ValueError(f'{name} must be a sequence of QosProfile, got {profiles!r}')


def subscription_policies(offered: Sequence[QosProfile]) -> Policies:
    """The request that matches every publisher in ``offered`` and loses nothing.

    Reliable if every offer is reliable (else best effort), transient-local if every
    offer is (else volatile), keep-all history (depth 0). No offer at all (no publisher
    yet) gives reliable and volatile.

    Raises:
        ValueError: ``offered`` is not a sequence of :class:`QosProfile`.
    """
    _check_profiles(offered, 'offered')
    reliable = all(p.reliability == 'reliable' for p in offered)
    latched = bool(offered) and all(p.durability == 'transient_local' for p in offered)
    return Policies('reliable' if reliable else 'best_effort',
                    'transient_local' if latched else 'volatile', 0)


def publisher_policies(recorded: Sequence[QosProfile]) -> Policies:
    """The offer that matches every subscriber any of the ``recorded`` publishers matched.

    Reliable if any recorded offer was reliable or none was recorded (else best effort),
    transient-local if any was (else volatile). Depth: the largest recorded keep-last
    depth if one is known, else :data:`PLAYER_LATCHED_DEPTH` for a latched topic and
    :data:`PLAYER_VOLATILE_DEPTH` for a volatile one.

    Raises:
        ValueError: ``recorded`` is not a sequence of :class:`QosProfile`.
    """
    _check_profiles(recorded, 'recorded')
    reliable = not recorded or any(p.reliability == 'reliable' for p in recorded)
    latched = any(p.durability == 'transient_local' for p in recorded)
    known = [p.depth for p in recorded if p.history == 'keep_last' and p.depth > 0]
    if known:
        depth = max(known)
    else:
        depth = PLAYER_LATCHED_DEPTH if latched else PLAYER_VOLATILE_DEPTH
    return Policies('reliable' if reliable else 'best_effort',
                    'transient_local' if latched else 'volatile', depth)


def incompatible(request: Policies, offer: QosProfile) -> bool:
    """True if a subscription with ``request`` cannot match a publisher offering ``offer``."""
    return ((request.reliability == 'reliable' and offer.reliability == 'best_effort')
            or (request.durability == 'transient_local' and offer.durability == 'volatile'))


def message_class(msgtype: str) -> Any:
    """The generated Python class of ``pkg/msg/Type`` (what rclpy needs for its type support).

    Raises:
        ValueError: ``msgtype`` is malformed or its package is not installed.
    """
    parts = msgtype.split('/') if isinstance(msgtype, str) else []
    if len(parts) != 3 or not all(parts) or parts[1] != 'msg':
        raise ValueError(f'msgtype must look like "pkg/msg/Type", got {msgtype!r}')
    pkg, _, name = parts
    try:
        return getattr(importlib.import_module(f'{pkg}.msg'), name)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f'message type {msgtype} is not installed ({exc})') from None


__all__ = ['PLAYER_LATCHED_DEPTH', 'PLAYER_VOLATILE_DEPTH', 'Policies', 'incompatible', 'message_class',
           'publisher_policies', 'subscription_policies']

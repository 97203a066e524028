"""Decoders for the CDR of the bench's 1 kHz messages, for ``raw=True`` subscriptions.

rclpy turns every message it takes into Python objects through the generated
classes: a ``WrenchStamped`` is six of them and costs ~80 us to build, a
``Float64`` half that. At 1 kHz that conversion was the largest single cost
of a subscription (``bench/subscription_cost.py`` prints what a 1 kHz
subscription costs either way). The loop's subscribers read two or three
numbers of each message, so they take the serialized bytes and read those
numbers here with :mod:`struct`, ~2 us a message.

The layouts are those of the ROS 2 types as serialized by every ROS 2 RMW:
plain CDR (XCDR1), a 4-byte encapsulation header whose second byte says the
byte order (0 big-endian, 1 little-endian), then the fields, each aligned to
its own size counted from the end of the header. ``tests/test_cdr.py``
checks each decoder against ``rclpy.serialization`` for both byte orders.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any, NamedTuple

_HEADER_BYTES = 4
_BYTE_ORDER = {0: '>', 1: '<'}  # the low byte of the encapsulation kind (CDR_BE, CDR_LE)


class WireValue(NamedTuple):
    """A ``deap_msgs/WireSample``: a wire's value and when it was sampled."""

    sec: int
    nanosec: int
    value_v: float

    @property
    def stamp_ns(self) -> int:
        return self.sec * 1_000_000_000 + self.nanosec


class Wrench(NamedTuple):
    """The fields of a ``geometry_msgs/WrenchStamped`` that the loop reads."""

    sec: int
    nanosec: int
    frame_id: str
    force_x_n: float
    force_y_n: float
    force_z_n: float
    torque_x_nm: float
    torque_y_nm: float
    torque_z_nm: float

    @property
    def stamp_s(self) -> float:
        return self.sec + self.nanosec * 1e-9


def _structs(fmt: str) -> dict[int, struct.Struct]:
    return {kind: struct.Struct(order + fmt) for kind, order in _BYTE_ORDER.items()}


_FLOAT64 = _structs('4xd')          # std_msgs/Float64: float64 data at payload offset 0
_WIRE_SAMPLE = _structs('4xiId')    # builtin_interfaces/Time stamp, float64 value_v at 8
_STAMP_AND_LENGTH = _structs('4xiII')  # Header: stamp, then frame_id's length (with its NUL)
_SIX_DOUBLES = _structs('6d')


def _kind(data: bytes) -> int:
    if len(data) < _HEADER_BYTES or data[0] != 0 or data[1] not in _BYTE_ORDER:
        raise ValueError(f'not plain CDR: encapsulation header {bytes(data[:4]).hex() or "empty"}')
    return data[1]


def decode_float64(data: bytes) -> float:
    """The ``data`` field of a serialized ``std_msgs/Float64``."""
    return _FLOAT64[_kind(data)].unpack_from(data)[0]


def decode_wire_sample(data: bytes) -> WireValue:
    """A serialized ``deap_msgs/WireSample``."""
    return WireValue(*_WIRE_SAMPLE[_kind(data)].unpack_from(data))


def decode_wrench_stamped(data: bytes) -> Wrench:
    """A serialized ``geometry_msgs/WrenchStamped`` (header, then force and torque)."""
    kind = _kind(data)
    sec, nanosec, length = _STAMP_AND_LENGTH[kind].unpack_from(data)
    start = _HEADER_BYTES + 12
    if length < 1 or start + length > len(data):
        raise ValueError(f'WrenchStamped: frame_id of {length} bytes in a message of {len(data)}')
    frame_id = bytes(data[start:start + length - 1]).decode()
    offset = start + length
    offset += -(offset - _HEADER_BYTES) % 8  # the doubles align to 8 from the payload's start
    return Wrench(sec, nanosec, frame_id, *_SIX_DOUBLES[kind].unpack_from(data, offset))


#: The decoder of each message type a loop subscription takes raw, by its ROS name.
DECODERS: dict[str, Callable[[bytes], Any]] = {
    'std_msgs/msg/Float64': decode_float64,
    'deap_msgs/msg/WireSample': decode_wire_sample,
    'geometry_msgs/msg/WrenchStamped': decode_wrench_stamped,
}


def decoder_for(msg_type: type) -> Callable[[bytes], Any]:
    """The decoder of ``msg_type`` (a generated ROS message class); KeyError names the known ones."""
    module = msg_type.__module__.split('.')  # e.g. std_msgs.msg._float64
    name = f'{module[0]}/msg/{msg_type.__name__}'
    try:
        return DECODERS[name]
    except KeyError:
        raise KeyError(f'no CDR decoder for {name}; known: {", ".join(sorted(DECODERS))}') from None

"""QoS profiles as rosbag2 (Jazzy) stores them, without rclpy.

rosbag2 stores the QoS profiles the publishers of a topic offered twice: as the
``offered_qos_profiles`` entry of the MCAP channel metadata (a YAML *string*) and in
``metadata.yaml`` (a YAML list since metadata version 9). Version 9 (Jazzy) writes the
policies as rmw's strings (``keep_last``, ``reliable``, ``volatile``, ``automatic``, and
``unknown``); versions up to 8 wrote rmw's enum integers. Durations are ``{sec, nsec}``; an
infinite duration is rmw's ``RMW_DURATION_INFINITE`` = {9223372036, 854775807}.
rosbag2's reader detects either form, so both the string and the integer forms read back.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import yaml

#: rmw's RMW_DURATION_INFINITE, in nanoseconds (sec = 9223372036, nsec = 854775807).
INFINITE_DURATION_NS = 9_223_372_036_854_775_807

# rmw enum values (rmw/types.h) <-> the strings of rmw/qos_string_conversions.h.
_HISTORY = ('system_default', 'keep_last', 'keep_all', 'unknown')
_RELIABILITY = ('system_default', 'reliable', 'best_effort', 'unknown', 'best_available')
_DURABILITY = ('system_default', 'transient_local', 'volatile', 'unknown', 'best_available')
_LIVELINESS = (
    'system_default', 'automatic', 'manual_by_node', 'manual_by_topic', 'unknown', 'best_available'
)
_POLICIES = {
    'history': _HISTORY,
    'reliability': _RELIABILITY,
    'durability': _DURABILITY,
    'liveliness': _LIVELINESS,
}


def _duration_dict(ns: int) -> dict[str, int]:
    return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}


def _policy_name(field: str, value: Any) -> str:
    names = _POLICIES[field]
    if isinstance(value, bool):
        raise ValueError(f'{field} must be a policy name or rmw integer, got {value!r}')
    if isinstance(value, int):
        if not 0 <= value < len(names):
            raise ValueError(f'{field} integer {value} is not an rmw {field} policy')
        return names[value]
    name = getattr(value, 'name', value)  # rclpy's QoS*Policy enums carry .name
    if not isinstance(name, str) or name.lower() not in names:
        raise ValueError(f'{field} {value!r} is not one of {", ".join(names)}')
    return name.lower()


@dataclass(frozen=True)
class QosProfile:
    """One offered QoS profile, in the terms rosbag2 records it."""

    history: str = 'unknown'
    depth: int = 0
    reliability: str = 'reliable'
    durability: str = 'volatile'
    deadline_ns: int = INFINITE_DURATION_NS
    lifespan_ns: int = INFINITE_DURATION_NS
    liveliness: str = 'automatic'
    liveliness_lease_duration_ns: int = INFINITE_DURATION_NS
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self) -> None:
        for field in _POLICIES:
            object.__setattr__(self, field, _policy_name(field, getattr(self, field)))
        for field in ('depth', 'deadline_ns', 'lifespan_ns', 'liveliness_lease_duration_ns'):
            value = getattr(self, field)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f'{field} must be a non-negative integer, got {value!r}')

    def to_dict(self, version: int = 9) -> dict[str, Any]:
        """Return the profile as rosbag2 serialises it for metadata ``version``."""
        def pol(field: str) -> str | int:
            name = getattr(self, field)
            return name if version >= 9 else _POLICIES[field].index(name)

        return {
            'history': pol('history'),
            'depth': self.depth,
            'reliability': pol('reliability'),
            'durability': pol('durability'),
            'deadline': _duration_dict(self.deadline_ns),
            'lifespan': _duration_dict(self.lifespan_ns),
            'liveliness': pol('liveliness'),
            'liveliness_lease_duration': _duration_dict(self.liveliness_lease_duration_ns),
            'avoid_ros_namespace_conventions': self.avoid_ros_namespace_conventions,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> QosProfile:
        """Parse one profile in either the version-9 (strings) or the old (integers) form."""
        def dur(key: str) -> int:
            item = data.get(key) or {'sec': 0, 'nsec': 0}
            return int(item['sec']) * 1_000_000_000 + int(item['nsec'])

        try:
            return cls(
                history=data['history'],
                depth=int(data.get('depth', 0)),
                reliability=data['reliability'],
                durability=data['durability'],
                deadline_ns=dur('deadline'),
                lifespan_ns=dur('lifespan'),
                liveliness=data.get('liveliness', 'automatic'),
                liveliness_lease_duration_ns=dur('liveliness_lease_duration'),
                avoid_ros_namespace_conventions=bool(data.get('avoid_ros_namespace_conventions', False)),
            )
        except KeyError as exc:
            raise ValueError(f'QoS profile lacks key {exc}') from None

    @classmethod
    def from_rclpy(cls, profile: Any) -> QosProfile:
        """Convert an ``rclpy.qos.QoSProfile`` (duck-typed; rclpy is not imported).

        For the profiles publishers *offer*, take them from
        ``node.get_publishers_info_by_topic(topic)[i].qos_profile``.
        """
        def ns(duration: Any) -> int:
            return int(getattr(duration, 'nanoseconds', duration))

        return cls(
            history=profile.history,
            depth=int(profile.depth),
            reliability=profile.reliability,
            durability=profile.durability,
            deadline_ns=ns(profile.deadline),
            lifespan_ns=ns(profile.lifespan),
            liveliness=profile.liveliness,
            liveliness_lease_duration_ns=ns(profile.liveliness_lease_duration),
            avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
        )


#: What a reliable publisher offers as rosbag2 records it from discovery (history is not
#: discoverable, so rmw reports ``unknown`` and depth 0).
RELIABLE_QOS = QosProfile()
#: The sensor-data profile (best effort) as rosbag2 records it.
SENSOR_DATA_QOS = QosProfile(reliability='best_effort')


def qos_profiles_to_list(profiles: Sequence[QosProfile], version: int = 9) -> list[dict[str, Any]]:
    """Profiles as the list ``metadata.yaml`` holds for ``version`` >= 9."""
    return [p.to_dict(version) for p in profiles]


def qos_profiles_to_yaml(profiles: Sequence[QosProfile], version: int = 9) -> str:
    """Profiles as the YAML string of the MCAP channel metadata ``offered_qos_profiles``.

    Block style as yaml-cpp writes it (``- history: keep_last`` / ``  depth: 10`` ...);
    an empty list is the empty string, as rosbag2 writes it.
    """
    if not profiles:
        return ''
    text = yaml.safe_dump(
        qos_profiles_to_list(profiles, version), sort_keys=False, default_flow_style=False
    )
    return text.rstrip('\n')


#: PyYAML's safe loader, libyaml's C implementation where PyYAML was built with it.
_SAFE_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)


def parse_qos_profiles(value: str | Sequence[Mapping[str, Any]] | None) -> list[QosProfile]:
    """Parse ``offered_qos_profiles`` given as a YAML string or an already loaded list."""
    if value is None or value == '':
        return []
    items = yaml.load(value, Loader=_SAFE_LOADER) if isinstance(value, str) else value
    if items is None:
        return []
    if not isinstance(items, list):
        raise ValueError(f'offered_qos_profiles must be a list, got {type(items).__name__}')
    return [QosProfile.from_dict(item) for item in items]


__all__ = [
    'INFINITE_DURATION_NS',
    'QosProfile',
    'RELIABLE_QOS',
    'SENSOR_DATA_QOS',
    'parse_qos_profiles',
    'qos_profiles_to_list',
    'qos_profiles_to_yaml',
]

"""What the recorder stores about a run besides its messages (no rclpy).

* :class:`RunConfig` collects the run's configuration as it becomes known -- the
  parameters of each bench node (fetched over its ``list_parameters`` and
  ``get_parameters`` services), the set-point profile (the YAML text of
  ``/experiment/profile``), the recorder's own settings and the software versions -- and
  renders the mapping stored as the ``deap_bench.config`` MCAP metadata record
  (:mod:`deap_bag.run_config`). Layout::

      nodes:        {'/plant': {name: value, ...}, '/force_controller': {...}, ...}
      controller:   {'type': 'pid'}          # from /force_controller's controller_type
      profile:      <the parsed profile YAML>  (absent until one arrives)
      recorder:     {'bag': ..., 'namespace': '/', 'topics': [...], 'flush_interval_s': ..., ...}
      software:     {'git_revision': ..., 'deap_bench_version': ..., ...}
      nodes_missing: [bench nodes not found or not answering when the record was written]

* :func:`parameter_changes` turns one ``rcl_interfaces/ParameterEvent`` (as plain
  values) into the same layout, for ``BagWriter.record_config_change``.
* :func:`recorded_namespace` is the namespace the recorder ran in (its topics and nodes
  are the bench's in it), :func:`in_namespace` a root name moved there.
* :class:`TopicStats` are the recorder's per-topic counts; :func:`stats_record` is the
  ``deap_bench.recorder_stats`` metadata record written at close.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from typing import Any

import yaml

from .run_config import config_record, software_provenance
from .schemas import BENCH_TOPICS

#: The bench's nodes whose parameters are the run's configuration (docs/architecture.md, "Parameters").
BENCH_NODES: tuple[str, ...] = ('/plant', '/load_cell', '/hv_amplifier', '/force_controller')
#: The node whose ``controller_type`` parameter names the control law.
CONTROLLER_NODE = '/force_controller'
#: The latched topic on which the experiment node publishes its set-point profile (YAML).
PROFILE_TOPIC = '/experiment/profile'
#: What the recorder records by default: every topic of docs/architecture.md plus the profile.
DEFAULT_TOPICS: tuple[str, ...] = tuple(spec.topic for spec in BENCH_TOPICS.values()) + (PROFILE_TOPIC,)
#: Name of the MCAP metadata record holding the recorder's counts, written at close.
STATS_RECORD = 'deap_bench.recorder_stats'
#: Distributions whose versions go into ``software``.
SOFTWARE_DISTRIBUTIONS: tuple[str, ...] = (
    'deap_common', 'deap_sim', 'deap_driver', 'deap_control', 'rclpy', 'numpy', 'scipy', 'pyyaml')


def software_versions(distributions: Iterable[str] = SOFTWARE_DISTRIBUTIONS) -> dict[str, str]:
    """Git revision of the checkout and versions of the bench's packages.

    :func:`deap_bag.run_config.software_provenance` (deap_bench, mcap, rosbags,
    Python, ``git describe``) plus ``<dist>_version`` of each of ``distributions``
    (``unknown`` if not installed).
    """
    info = software_provenance()
    for dist in distributions:
        try:
            info[f'{dist}_version'] = version(dist)
        except PackageNotFoundError:
            info[f'{dist}_version'] = 'unknown'
    return info


def parse_profile(text: str) -> Any:
    """The set-point profile from the YAML text of ``/experiment/profile``.

    Text that is not YAML is kept as ``{'text': text}`` (the topic is recorded verbatim
    anyway); a YAML scalar is returned as it is.
    """
    if not isinstance(text, str):
        raise ValueError(f'text must be a string, got {type(text).__name__}')
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return {'text': text}


def _plain(value: Any) -> Any:
    """A parameter value as JSON-friendly Python (arrays as lists, NaN as text)."""
    if hasattr(value, 'tolist'):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    if isinstance(value, bytes):
        return list(value)
    return value


def _check_node(node: str) -> None:
    if not isinstance(node, str) or not node.startswith('/'):
        raise ValueError(f'node must be a fully qualified name starting with "/", got {node!r}')


@dataclass
class RunConfig:
    """The configuration of a run, filled in as the recorder learns it."""

    recorder: dict[str, Any] = field(default_factory=dict)
    software: dict[str, str] = field(default_factory=dict)
    nodes: dict[str, dict[str, Any]] = field(default_factory=dict)
    profile: Any = None
    has_profile: bool = False
    expected_nodes: tuple[str, ...] = BENCH_NODES
    controller_node: str = CONTROLLER_NODE   #: whose ``controller_type`` is the run's law

    def set_node_parameters(self, node: str, values: Mapping[str, Any]) -> None:
        """Store all parameters of ``node`` (replacing what was known of it)."""
        _check_node(node)
        self.nodes[node] = {str(k): _plain(v) for k, v in values.items()}

    def set_profile(self, text: str) -> None:
        """Store the set-point profile from its YAML text."""
        self.profile = parse_profile(text)
        self.has_profile = True

    @property
    def missing_nodes(self) -> list[str]:
        """Expected bench nodes whose parameters are not known."""
        return [n for n in self.expected_nodes if n not in self.nodes]

    def as_dict(self) -> dict[str, Any]:
        """The mapping stored as the ``deap_bench.config`` record."""
        out: dict[str, Any] = {
            'nodes': copy.deepcopy(self.nodes),
            'recorder': copy.deepcopy(self.recorder),
            'software': dict(self.software),
            'nodes_missing': self.missing_nodes,
        }
        controller_type = self.nodes.get(self.controller_node, {}).get('controller_type')
        if isinstance(controller_type, str):
            out['controller'] = {'type': controller_type}
        if self.has_profile:
            out['profile'] = copy.deepcopy(self.profile)
        return out


def parameter_changes(node: str, new: Mapping[str, Any], changed: Mapping[str, Any],
                      deleted: Iterable[str] = (), controller_node: str = CONTROLLER_NODE) -> dict[str, Any]:
    """One ParameterEvent as a configuration change (same layout as :class:`RunConfig`).

    Args:
        node: The event's node, fully qualified (``/force_controller``).
        new: Parameters declared, name -> value.
        changed: Parameters set, name -> value.
        deleted: Names of parameters undeclared (stored as None).
        controller_node: The controller's full name (the bench's, in the recorder's namespace).

    Returns:
        ``{'nodes': {node: {name: value}}}``, plus ``{'controller': {'type': ...}}`` when
        the controller's law changes; empty if the event changes nothing.
    """
    _check_node(node)
    values = {str(k): _plain(v) for k, v in {**new, **changed}.items()}
    values.update({str(name): None for name in deleted})
    if not values:
        return {}
    out: dict[str, Any] = {'nodes': {node: values}}
    if node == controller_node and isinstance(values.get('controller_type'), str):
        out['controller'] = {'type': values['controller_type']}
    return out


def in_namespace(name: str, namespace: str) -> str:
    """``name``, a name of the root namespace (``/load_cell/wrench``), in ``namespace``."""
    return name if namespace in ('', '/') else namespace.rstrip('/') + name


def bench_topic_names(config: Mapping[str, Any] | None, roles: Iterable[str]) -> dict[str, str]:
    """The bench topic of each role (:data:`~deap_bag.schemas.BENCH_TOPICS`) as a run with
    ``config`` recorded it: in the recorder's namespace (:func:`recorded_namespace`)."""
    namespace = recorded_namespace(config)
    return {role: in_namespace(BENCH_TOPICS[role].topic, namespace) for role in roles}


def recorded_namespace(config: Mapping[str, Any] | None) -> str:
    """The namespace the recorder of a run ran in: ``config['recorder']['namespace']``,
    ``/`` where the configuration does not say (no record, or a recorder that did not store it)."""
    recorder = (config or {}).get('recorder')
    namespace = recorder.get('namespace') if isinstance(recorder, Mapping) else None
    return namespace if isinstance(namespace, str) and namespace.startswith('/') else '/'


@dataclass
class TopicStats:
    """What the recorder saw of one topic.

    ``received`` counts messages taken and written to the bag; ``paused`` those taken
    while the recording was paused, not written; ``lost`` is the DDS SAMPLE_LOST total
    of the subscription (samples the publishers sent that it will never receive);
    ``incompatible`` counts publishers it could not match.
    """

    msgtype: str
    reliability: str
    durability: str
    publishers: int = 0
    received: int = 0
    lost: int = 0
    incompatible: int = 0
    paused: int = 0

    def as_dict(self) -> dict[str, Any]:
        return {
            'msgtype': self.msgtype, 'reliability': self.reliability,
            'durability': self.durability, 'publishers': self.publishers,
            'received': self.received, 'lost': self.lost, 'incompatible': self.incompatible,
            'paused': self.paused,
        }


def stats_record(stats: Mapping[str, TopicStats], *, duration_s: float,
                 not_found: Sequence[str] = ()) -> dict[str, str]:
    """The string map of the ``deap_bench.recorder_stats`` record.

    Flattened as ``topics./load_cell/wrench.received`` etc. plus the whole as JSON
    (read back with :func:`deap_bag.run_config.config_from_record`).
    """
    if not (isinstance(duration_s, (int, float)) and math.isfinite(duration_s) and duration_s >= 0):
        raise ValueError(f'duration_s must be a finite number >= 0, got {duration_s!r}')
    data = {
        'duration_s': float(duration_s),
        'received_total': sum(s.received for s in stats.values()),
        'lost_total': sum(s.lost for s in stats.values()),
        'topics': {name: s.as_dict() for name, s in stats.items()},
        'topics_not_found': list(not_found),
    }
    return config_record(data)


def stats_lines(stats: Mapping[str, TopicStats]) -> list[str]:
    """One human-readable line per topic (for the log at close)."""
    width = max((len(n) for n in stats), default=0)
    return [f'{name:<{width}}  received {s.received:>8d}  lost {s.lost:>5d}  '
            f'({s.reliability}, {s.durability}, {s.publishers} publisher(s)'
            + (f', {s.incompatible} incompatible' if s.incompatible else '')
            + (f', {s.paused} while paused, not recorded' if s.paused else '') + ')'
            for name, s in sorted(stats.items())]


__all__ = ['BENCH_NODES', 'CONTROLLER_NODE', 'DEFAULT_TOPICS', 'PROFILE_TOPIC', 'STATS_RECORD',
           'RunConfig', 'TopicStats', 'bench_topic_names', 'in_namespace', 'parameter_changes', 'parse_profile',
           'recorded_namespace', 'software_versions',
           'stats_lines', 'stats_record']

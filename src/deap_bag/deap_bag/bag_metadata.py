"""rosbag2's bag metadata (``metadata.yaml``, version 9 as ROS 2 Jazzy writes it).

The same document is written twice, as rosbag2's MCAP storage plugin does: as the file
``metadata.yaml`` beside the ``.mcap`` file (wrapped in ``rosbag2_bagfile_information``),
and as the ``serialized_metadata`` entry of an MCAP Metadata record named ``rosbag2``
(unwrapped). The fields and their order follow ``YAML::convert<BagMetadata>::encode`` of
rosbag2_storage (Jazzy): version, storage_identifier, duration, starting_time,
message_count, topics_with_message_count (topic_metadata: name, type,
serialization_format, offered_qos_profiles, type_description_hash; message_count),
compression_format, compression_mode, relative_file_paths, files, custom_data,
ros_distro.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .qos import QosProfile, qos_profiles_to_list, qos_profiles_to_yaml

#: rosbag2_storage::BagMetadata::version in Jazzy.
METADATA_VERSION = 9
#: ``starting_time`` rosbag2 writes for a bag without messages (INT64_MAX).
EMPTY_STARTING_TIME_NS = 9_223_372_036_854_775_807
METADATA_FILENAME = 'metadata.yaml'


@dataclass
class FileRecordInfo:
    """One ``.mcap`` file of a (split) bag as ``files`` lists it: its path relative to the
    bag folder, the receive times of its first and last messages [ns] and its message count."""

    path: str
    start_ns: int | None = None
    end_ns: int | None = None
    message_count: int = 0


def _span(start_ns: int | None, end_ns: int | None, count: int) -> tuple[int, int]:
    """(starting time, duration) [ns] as rosbag2 writes them; INT64_MAX and 0 without messages."""
    if start_ns is None or end_ns is None or count == 0:
        return EMPTY_STARTING_TIME_NS, 0
    return int(start_ns), max(0, int(end_ns) - int(start_ns))


@dataclass
class TopicRecordInfo:
    """One topic of a bag as ``topics_with_message_count`` lists it."""

    name: str
    msgtype: str
    offered_qos_profiles: list[QosProfile] = field(default_factory=list)
    type_description_hash: str = ''
    serialization_format: str = 'cdr'
    message_count: int = 0


def bag_metadata_dict(
    *,
    relative_file: str | None = None,
    files: Sequence[FileRecordInfo] | None = None,
    topics: Sequence[TopicRecordInfo],
    start_ns: int | None,
    end_ns: int | None,
    message_count: int,
    custom_data: Mapping[str, str] | None = None,
    ros_distro: str = 'jazzy',
    version: int = METADATA_VERSION,
) -> dict[str, Any]:
    """Return rosbag2's BagMetadata as a mapping, in rosbag2's field order.

    ``duration`` is ``end_ns - start_ns`` (rosbag2: last receive time minus the first);
    a bag without messages has ``starting_time`` INT64_MAX and duration 0, as rosbag2
    writes it. ``files`` are the files of a split bag, in order; ``relative_file`` names the
    one file of a bag that is not split (one of the two is needed).
    """
    if message_count < 0:
        raise ValueError(f'message_count must be >= 0, got {message_count}')
    if (files is None) == (relative_file is None):
        raise ValueError('give either relative_file or files')
    start, duration = _span(start_ns, end_ns, message_count)
    if files is None:
        files = [FileRecordInfo(str(relative_file), start_ns, end_ns, message_count)]

    def qos(profiles: list[QosProfile]) -> list[dict[str, Any]] | str:
        if version >= 9:
            return qos_profiles_to_list(profiles, version)
        return qos_profiles_to_yaml(profiles, version)

    return {
        'version': version,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': int(message_count),
        'topics_with_message_count': [
            {
                'topic_metadata': {
                    'name': t.name,
                    'type': t.msgtype,
                    'serialization_format': t.serialization_format,
                    'offered_qos_profiles': qos(t.offered_qos_profiles),
                    'type_description_hash': t.type_description_hash,
                },
                'message_count': int(t.message_count),
            }
            for t in topics
        ],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [f.path for f in files],
        'files': [
            {
                'path': f.path,
                'starting_time': {'nanoseconds_since_epoch': _span(f.start_ns, f.end_ns, f.message_count)[0]},
                'duration': {'nanoseconds': _span(f.start_ns, f.end_ns, f.message_count)[1]},
                'message_count': int(f.message_count),
            }
            for f in files
        ],
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': ros_distro,
    }


#: libyaml's emitter where PyYAML has it (its wheels do), ten times faster than the Python one:
#: the recorder rewrites ``metadata.yaml`` on the writing thread.
_DUMPER = getattr(yaml, 'CSafeDumper', yaml.SafeDumper)


def dump_yaml(data: Mapping[str, Any]) -> str:
    """Dump in block style, keys in insertion order (as yaml-cpp does)."""
    return yaml.dump(dict(data), Dumper=_DUMPER, sort_keys=False, default_flow_style=False, width=1 << 16)


def serialized_metadata(data: Mapping[str, Any]) -> str:
    """The ``serialized_metadata`` entry of the MCAP ``rosbag2`` Metadata record."""
    return dump_yaml(data)


def write_metadata_file(bag_dir: Path, data: Mapping[str, Any], *, fsync: bool = True) -> Path:
    """Write ``metadata.yaml`` atomically (temporary file, ``fsync`` unless told not to, rename)."""
    path = Path(bag_dir) / METADATA_FILENAME
    tmp = path.with_name(METADATA_FILENAME + '.tmp')
    text = dump_yaml({'rosbag2_bagfile_information': dict(data)})
    with open(tmp, 'w', encoding='utf-8') as fh:
        fh.write(text)
        fh.flush()
        if fsync:
            os.fsync(fh.fileno())
    os.replace(tmp, path)
    return path


#: PyYAML's safe loader, libyaml's C implementation where PyYAML was built with it (10x faster).
_SAFE_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)


class MetadataError(ValueError):
    """``metadata.yaml`` exists but cannot be used; the message names the file and the problem."""


#: Keys the reader needs, the types they must have, and what the type means.
_REQUIRED = (
    ('storage_identifier', str, 'a string'),
)
#: Keys that are optional here but, when present, must have these types.
_OPTIONAL = (
    ('relative_file_paths', list, 'a list of file names'),
    ('message_count', int, 'an integer'),
    ('compression_mode', str, 'a string'),
    ('compression_format', str, 'a string'),
    ('topics_with_message_count', list, 'a list'),
)


def read_metadata_file(bag_dir: Path) -> dict[str, Any] | None:
    """Return the ``rosbag2_bagfile_information`` mapping, or None if there is no file.

    The keys this package uses are checked: ``storage_identifier`` (string) must be there;
    ``relative_file_paths`` (list of file names), ``message_count`` (integer >= 0),
    ``compression_mode``, ``compression_format`` (strings) and ``topics_with_message_count``
    (list) must have those types where present (null counts as absent).

    Raises:
        MetadataError: The file exists but cannot be read, is not UTF-8, not YAML, or not a
            rosbag2 metadata file of the expected types; one line naming the file and why.
    """
    path = Path(bag_dir) / METADATA_FILENAME
    if not path.exists():
        return None
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise MetadataError(f'{path} cannot be read: {exc.strerror or exc}') from None
    try:
        text = raw.decode('utf-8')
    except UnicodeDecodeError as exc:
        raise MetadataError(f'{path} is not UTF-8 text (byte {exc.start}: {raw[exc.start:exc.start + 1]!r})') \
            from None
    try:
        doc = yaml.load(text, Loader=_SAFE_LOADER)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' (line {mark.line + 1}, column {mark.column + 1})' if mark is not None else ''
        problem = getattr(exc, 'problem', None) or str(exc).splitlines()[0]
        raise MetadataError(f'{path} is not valid YAML{where}: {problem}') from None
    if not isinstance(doc, dict) or not isinstance(doc.get('rosbag2_bagfile_information'), dict):
        raise MetadataError(f'{path} has no rosbag2_bagfile_information mapping')
    info = doc['rosbag2_bagfile_information']
    for key, typ, meaning in _REQUIRED:
        if key not in info or info[key] is None:
            raise MetadataError(f'{path} has no {key}')
        if not isinstance(info[key], typ) or isinstance(info[key], bool):
            raise MetadataError(f'{path}: {key} must be {meaning}, got {type(info[key]).__name__} '
                                f'{info[key]!r:.40}')
    for key, typ, meaning in _OPTIONAL:
        value = info.get(key)
        if value is not None and (not isinstance(value, typ) or isinstance(value, bool)):
            raise MetadataError(f'{path}: {key} must be {meaning}, got {type(value).__name__} {value!r:.40}')
    bad = [rel for rel in info.get('relative_file_paths') or [] if not isinstance(rel, str) or not rel]
    if bad:
        raise MetadataError(f'{path}: relative_file_paths must be file names, got {bad[0]!r:.40}')
    count = info.get('message_count')
    if count is not None and count < 0:
        raise MetadataError(f'{path}: message_count must be >= 0, got {count}')
    return info

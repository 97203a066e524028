"""What a bag holds: ``ros2 run deap_bench info BAG``, as ``ros2 bag info BAG`` prints it.

The text is rosbag2 Jazzy's (``rosbag2_py/format_bag_metadata.cpp``): files, size, storage,
distribution, duration, start and end in local time, the message count and one line per
topic with its type, count and serialization format. The counts and times are read from
the files, not from ``metadata.yaml``: a bag whose recorder was killed has a
``metadata.yaml`` that may say 0 messages, and ``ros2 bag info`` prints that, where this
prints what the files hold. Where they disagree, or the bag is unfinished or damaged, a
line on stderr says so. ``--qos`` adds the publishers' offered QoS of each topic,
``-t`` prints the topic names only (as ``ros2 bag info -t``).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

from .qos import qos_profiles_to_yaml
from .reader import BagError, BagReader

#: The width of the longest field name and its colon, plus one space (rosbag2's indentation).
INDENT = 19


def file_size_text(size: int) -> str:
    """rosbag2's size: ``512 B``, ``1.2 KiB``, ``3.4 MiB`` (one decimal from KiB)."""
    value, units = float(size), ('B', 'KiB', 'MiB', 'GiB', 'TiB')
    index = 0
    while value >= 1024 and index < len(units) - 1:
        value /= 1024
        index += 1
    return f'{value:.0f} {units[0]}' if index == 0 else f'{value:.1f} {units[index]}'


def seconds_text(ns: int) -> str:
    """``12.345678901``: whole seconds and nine digits of nanoseconds."""
    sec, frac = divmod(int(ns), 1_000_000_000)
    return f'{sec}.{frac:09d}'


def time_point_text(ns: int) -> str:
    """rosbag2's time point: ``Dec 24 2026 04:00:00.123456789 (1798084800.123456789)``, local time."""
    sec, frac = divmod(int(ns), 1_000_000_000)
    local = time.localtime(sec)
    return f'{time.strftime("%b %e %Y", local)} {time.strftime("%H:%M:%S", local)}.{frac:09d} ({seconds_text(ns)})'


def info_text(reader: BagReader) -> str:
    """The text ``ros2 bag info`` prints for the bag of ``reader`` (the counts from its files)."""
    meta = reader.bag_metadata or {}
    distro = str(meta.get('ros_distro') or 'unknown')
    files = [str(f.relative_to(reader.bag_dir)) if f.is_relative_to(reader.bag_dir) else f.name
             for f in reader.files]
    start = reader.start_ns or 0
    duration = reader.duration_ns if reader.start_ns is not None else 0
    pad = ' ' * INDENT
    lines = ['', 'Files:             ' + f'\n{pad}'.join(files),
             'Bag size:          ' + file_size_text(sum(f.stat().st_size for f in reader.files)),
             'Storage id:        mcap',
             'ROS Distro:        ' + distro,
             'Duration:          ' + seconds_text(duration) + 's',
             'Start:             ' + time_point_text(start),
             'End:               ' + time_point_text(start + duration),
             'Messages:          ' + str(reader.message_count)]
    topics = [f'Topic: {t.name} | Type: {t.msgtype} | Count: {t.message_count} | '
              f'Serialization Format: {t.serialization_format}' for t in reader.topics.values()]
    lines.append('Topic information: ' + f'\n{pad}'.join(topics))
    lines += ['Service:           0', 'Service information: ']
    return '\n'.join(lines)


def qos_text(reader: BagReader) -> str:
    """Each topic's offered QoS profiles as ``metadata.yaml`` stores them."""
    out = []
    for t in reader.topics.values():
        profiles = qos_profiles_to_yaml(t.offered_qos_profiles).strip() or '(none recorded)'
        out.append(f'{t.name}:\n' + '\n'.join('  ' + line for line in profiles.splitlines()))
    return '\n'.join(out)


def disagreements(reader: BagReader) -> list[str]:
    """Where ``metadata.yaml`` says other counts than the files hold, one line each."""
    meta = reader.bag_metadata
    if not meta:
        return []
    said = meta.get('message_count')
    if said is None or int(said) == reader.message_count:
        return []
    return [f'metadata.yaml says {said} messages, the files hold {reader.message_count} '
            '(a recording that was killed; `ros2 bag info` prints the former)']


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='info', description=__doc__.splitlines()[0])
    parser.add_argument('bag', help='bag folder (or one .mcap file)')
    parser.add_argument('-t', '--topic-name', action='store_true', help='only display topic names')
    parser.add_argument('--qos', action='store_true', help="also print each topic's offered QoS profiles")
    args = parser.parse_args(argv)
    try:
        with BagReader(args.bag) as reader:
            notes = reader.warnings + reader.problems + reader.verify() + disagreements(reader)
            if args.topic_name:
                print('\n'.join(reader.topics))
            else:
                print(info_text(reader))
                if args.qos:
                    print(qos_text(reader))
    except (BagError, FileNotFoundError, OSError) as exc:
        print(f'info: {exc}', file=sys.stderr)
        return 1
    for line in dict.fromkeys(notes):
        print(f'info: {line}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

"""Rewrite an unfinished (killed) or damaged MCAP bag as a clean one, and say what was recovered and lost.

A writer killed with SIGKILL leaves ``NAME_0.mcap`` without summary or footer, perhaps
ending inside a chunk, and ``metadata.yaml`` as it was at open (zero counts). This reads
every complete record (:mod:`.mcap_scan`), keeps the complete messages of a chunk cut
short if it was not compressed, skips damaged chunks (each costs its own messages only),
and writes a new bag with the same topics, schemas, QoS and metadata records, a summary,
and a final ``metadata.yaml``.

What was lost is written into the recovered bag, so that it never passes for a complete
recording: an MCAP Metadata record ``deap_bench.recovery`` (source, messages recovered,
``lost_messages``, ``lost_spans_ns``, one line per damaged part, ``complete`` true only
if nothing was lost), and the same counts in ``custom_data`` of ``metadata.yaml``
(``deap_bench.recovery.*``). :class:`.reader.BagReader` reads the record back and warns
about the loss (:attr:`.reader.BagReader.warnings`).

Exit status: 0 when the bag was written (a line ``warning: ...`` on stderr says when
messages were lost); 1 if the source is unusable (not a bag, not MCAP, or damaged so that
no message could be read; nothing is written) or the output exists.

Usage::

    python -m deap_bag.recover BAG [-o OUT] [--force]

The rosbag2 tools: ``ros2 bag reindex BAG -s mcap`` rebuilds ``metadata.yaml`` of a
rosbag2 bag from its storage files (rosbag2's MCAP reader falls back to scanning a file
without summary); a truncated ``.mcap`` file itself is repaired by the MCAP CLI,
``mcap recover IN.mcap -o OUT.mcap`` (``mcap doctor`` checks one).
"""

from __future__ import annotations

import argparse
import shutil
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from .bag_metadata import METADATA_FILENAME
from .reader import RECOVERY_RECORD, BagError, BagReader
from .run_config import CONFIG_RECORD, config_from_record, flatten_config
from .writer import BagWriter


@dataclass
class RecoveryReport:
    """What :func:`recover_bag` found and wrote."""

    source: Path
    output: Path
    was_complete: bool
    messages: int
    per_topic: dict[str, int]
    start_ns: int | None
    end_ns: int | None
    salvaged_messages: int  #: complete messages taken from a chunk cut short
    discarded_bytes: int  #: bytes after the last intact record
    lost_until_ns: int | None  #: end time of a chunk cut short (what it would have held)
    metadata_yaml_count: int | None  #: message count metadata.yaml claimed, if any
    problems: list[str] = field(default_factory=list)
    damage: list[str] = field(default_factory=list)  #: one line per damaged part of the source
    lost_messages: int | None = 0  #: messages of damaged parts (None: some loss of unknown size)
    lost_spans_ns: list[tuple[int, int]] = field(default_factory=list)  #: receive-time spans lost

    @property
    def lossless(self) -> bool:
        """True if nothing of the source is known to be lost (no damage, no chunk cut short)."""
        return not self.damage and self.lost_until_ns is None and not self.discarded_bytes

    @property
    def duration_s(self) -> float:
        """Bench time covered by the recovered messages [s]."""
        if self.start_ns is None or self.end_ns is None:
            return 0.0
        return (self.end_ns - self.start_ns) * 1e-9

    def summary(self) -> str:
        """Human-readable report, one fact per line."""
        state = 'finished' if self.was_complete else 'unfinished'
        if self.damage:
            lost = 'an unknown number of' if self.lost_messages is None else str(self.lost_messages)
            state += f'; damaged: {len(self.damage)} part(s), {lost} messages lost'
        lines = [
            f'source:     {self.source} ({state})',
            f'recovered:  {self.messages} messages, {self.duration_s:.3f} s of bench time',
        ]
        for topic, n in sorted(self.per_topic.items()):
            lines.append(f'  {topic}: {n}')
        if self.salvaged_messages:
            lines.append(f'salvaged:   {self.salvaged_messages} messages from a chunk cut short')
        if self.discarded_bytes:
            lines.append(f'discarded:  {self.discarded_bytes} bytes after the last intact record')
        if self.lost_until_ns is not None and self.end_ns is not None:
            lost = max(0, self.lost_until_ns - self.end_ns) * 1e-9
            lines.append(f'lost:       up to {lost * 1e3:.1f} ms of a chunk cut short')
        for line in self.damage:
            lines.append(f'damaged:    {line}')
        if self.metadata_yaml_count:
            lines.append(f'metadata.yaml claimed {self.metadata_yaml_count} messages')
        for problem in self.problems:
            lines.append(f'note:       {problem}')
        lines.append(f'written:    {self.output}')
        return '\n'.join(lines)


def _default_output(src: Path) -> Path:
    base = src if src.is_dir() else src.with_suffix('')
    return base.with_name(base.name + '_recovered')


def _clear_output(dst: Path, overwrite: bool) -> None:
    """Remove the bag folder at ``dst`` if ``overwrite``; FileExistsError if it is not to be removed."""
    if dst.exists():
        if not overwrite:
            raise FileExistsError(f'output {dst} exists; pass overwrite=True (--force) to replace it')
        if not dst.is_dir() or not ((dst / METADATA_FILENAME).exists() or not any(dst.iterdir())):
            raise FileExistsError(f'output {dst} exists and is not a bag folder; not removing it')
        shutil.rmtree(dst)


def _custom_data(reader: BagReader, recovery: dict[str, str]) -> dict[str, str]:
    """``custom_data`` of the recovered bag: the run's configuration and the recovery counts."""
    config = None
    for name, data in reader.metadata_records:
        if name == CONFIG_RECORD:
            config = config_from_record(data)
            break
    custom = dict(flatten_config(config)) if config else {}
    custom.update({f'{RECOVERY_RECORD}.{key}': recovery[key]
                   for key in ('complete', 'lost_messages', 'lost_spans_ns', 'lost_after_ns')})
    return custom


def _copy_bag(reader: BagReader, dst: Path, custom: dict[str, str], recovery: dict[str, str],
              ) -> tuple[dict[str, int], int | None, int | None, list[str]]:
    """Write the topics, metadata records and messages of ``reader`` as a bag at ``dst``.

    Returns the messages written per topic, the first and last receive time [ns] and the
    problems met (the reader's warnings and problems, topics without a schema).
    """
    per_topic: dict[str, int] = {}
    start = end = None
    writer = BagWriter(
        dst,
        flush_interval_s=3600.0,
        flush_bytes=4 << 20,
        fsync=False,
        custom_data=custom,
    )
    problems = list(reader.warnings) + list(reader.problems)
    skipped = {name for name, info in reader.topics.items() if not info.msgtype}
    problems += [f'topic {name} has no schema; not copied' for name in sorted(skipped)]
    try:
        for info in reader.topics.values():
            if info.name in skipped:
                continue
            writer.add_topic(
                info.name,
                info.msgtype,
                qos=info.offered_qos_profiles,
                msgdef=(info.schema_encoding or 'ros2msg', info.schema_text)
                if info.schema_text or info.msgtype not in reader.typestore.fielddefs else None,
                type_hash=info.type_description_hash,
                serialization_format=info.serialization_format,
            )
        for name, data in reader.metadata_records:
            if name not in ('rosbag2', RECOVERY_RECORD):
                writer.add_metadata(name, data)
        writer.add_metadata(RECOVERY_RECORD, recovery)
        copied = [name for name in reader.topics if name not in skipped]
        for info, t, pub, data in reader.iter_records(copied):
            writer.write(info.name, data, t, publish_time_ns=pub)
            per_topic[info.name] = per_topic.get(info.name, 0) + 1
            start = t if start is None or t < start else start
            end = t if end is None or t > end else end
    finally:
        writer.close()
    return per_topic, start, end, problems


def recover_bag(
    source: Path | str,
    output: Path | str | None = None,
    *,
    overwrite: bool = False,
) -> RecoveryReport:
    """Rewrite ``source`` (bag folder or ``.mcap`` file) as a finished bag at ``output``.

    Args:
        source: The unfinished bag.
        output: Folder to create; default ``<source>_recovered`` beside it.
        overwrite: Replace ``output`` if it is an existing bag folder.

    Raises:
        FileNotFoundError: ``source`` does not exist.
        FileExistsError: ``output`` exists and ``overwrite`` is False.
        BagError: ``source`` is not an MCAP bag, or no message of it can be read while
            some of it is damaged (nothing is written then).
    """
    src = Path(source)
    dst = Path(output) if output is not None else _default_output(src)
    _clear_output(dst, overwrite)

    with BagReader(src) as reader:
        damage = reader.verify()
        if damage and reader.message_count == 0:
            raise BagError(f'no message of {src} can be read: {damage[0]}')
        lost = reader.lost_message_count
        spans = sorted((d.start_ns, d.end_ns) for _, d in reader.damage
                       if d.lost_messages != 0 and d.start_ns is not None and d.end_ns is not None)
        scans = reader.scans
        truncated = [seg for scan in scans for seg in scan.segments if seg.truncated]
        salvaged = reader.salvaged_message_count()
        meta_count = None
        if reader.bag_metadata is not None:
            meta_count = int(reader.bag_metadata.get('message_count') or 0)
        truncated_lost = max((seg.end_ns for seg in truncated), default=None)
        complete = reader.complete and not damage and truncated_lost is None
        recovery = {
            'source': str(src),
            'source_finished': str(reader.complete).lower(),
            'lost_messages': 'unknown' if lost is None else str(lost),
            'lost_spans_ns': ','.join(f'{a}-{b}' for a, b in spans),
            'lost_after_ns': '' if truncated_lost is None else str(truncated_lost),
            'damage': '\n'.join(damage),
            'complete': str(complete).lower(),
        }
        per_topic, start, end, problems = _copy_bag(reader, dst, _custom_data(reader, recovery), recovery)
        return RecoveryReport(
            source=src,
            output=dst,
            was_complete=reader.complete,
            messages=sum(per_topic.values()),
            per_topic=per_topic,
            start_ns=start,
            end_ns=end,
            salvaged_messages=salvaged,
            discarded_bytes=sum(scan.size - scan.data_end for scan in scans if not scan.complete),
            lost_until_ns=truncated_lost,
            metadata_yaml_count=meta_count,
            problems=problems,
            damage=damage,
            lost_messages=lost,
            lost_spans_ns=spans,
        )


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``python -m deap_bag.recover BAG [-o OUT] [--force]``."""
    parser = argparse.ArgumentParser(
        prog='python -m deap_bag.recover',
        description='Rewrite an unfinished rosbag2 MCAP bag (e.g. after the recorder was killed) '
                    'as a finished one and report how much was recovered.',
    )
    parser.add_argument('bag', type=Path, help='bag folder or .mcap file')
    parser.add_argument('-o', '--output', type=Path, default=None,
                        help='output bag folder (default: BAG_recovered)')
    parser.add_argument('--force', action='store_true', help='replace an existing output bag')
    args = parser.parse_args(argv)
    try:
        report = recover_bag(args.bag, args.output, overwrite=args.force)
    except (FileNotFoundError, FileExistsError, BagError) as exc:
        print(f'recover: error: {exc}', file=sys.stderr)
        return 1
    except OSError as exc:
        print(f'recover: error: {exc.filename or args.bag}: {exc.strerror or exc}', file=sys.stderr)
        return 1
    except Exception as exc:
        print(f'recover: error: {args.bag} cannot be recovered ({type(exc).__name__}: {exc})', file=sys.stderr)
        return 1
    print(report.summary())
    if report.damage:
        lost = 'an unknown number of' if report.lost_messages is None else str(report.lost_messages)
        print(f'recover: warning: {args.bag} is damaged ({len(report.damage)} part(s), {lost} messages lost); '
              f'{report.output} holds the rest and records the loss', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())

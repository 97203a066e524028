"""A bag's topics as tables: ``ros2 run deap_bench export BAG --format csv|parquet``.

One file per topic, one row per message, in receive-time order:

* ``log_time_ns``: when the recorder received the message (the bag's time);
* ``stamp_ns``: the message's ``header.stamp`` in ns, for a type with a header;
* every field, flattened to its dotted path (``wrench.force.y``, ``header.frame_id``).

A type whose fields the column decoder lays out (:mod:`.columnar`: no sequences) is
decoded in bulk; another (``/diagnostics``, ``/parameter_events``) message by message, each
sequence field as JSON text (a list of objects for a sequence of messages). The file of
``/load_cell/wrench`` is ``load_cell__wrench.csv`` (``/`` becomes ``__``).

:func:`topic_table` gives one topic as a pyarrow table, :func:`to_dataframe` as a pandas
DataFrame (for a notebook). A damaged or unfinished bag is read as far as it goes; what was
skipped is said in one line each on stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from .columnar import header_stamp_ns, supports_columns
from .reader import BagError, BagReader

FORMATS = ('csv', 'parquet')


def file_name(topic: str, fmt: str) -> str:
    """The export file of ``topic``: ``/load_cell/wrench`` -> ``load_cell__wrench.csv``."""
    return topic.strip('/').replace('/', '__') + '.' + fmt


def topic_table(reader: BagReader, topic: str) -> pa.Table:
    """``topic`` of ``reader`` as a table (module docstring for the columns).

    Raises:
        BagError: the bag has no such topic, or its type has no definition to decode it.
    """
    if topic not in reader.topics:
        raise BagError(f'{reader.path}: no topic {topic} (it holds {", ".join(sorted(reader.topics)) or "none"})')
    msgtype = reader.topics[topic].msgtype
    store = reader.typestore
    if msgtype in store.fielddefs and supports_columns(store, msgtype):
        cols = reader.read_columns([topic])[topic]
        log_time_ns, fields = cols.log_time_ns, dict(cols.fields)
    else:
        times, rows = [], []
        for m in reader.iter_messages([topic]):
            times.append(m.log_time_ns)
            rows.append(flatten(m.msg))
        log_time_ns = np.asarray(times, dtype=np.int64)
        names = list(dict.fromkeys(name for row in rows for name in row))
        fields = {name: [row.get(name) for row in rows] for name in names}
    columns: dict[str, Any] = {'log_time_ns': pa.array(log_time_ns, type=pa.int64())}
    stamp_ns = header_stamp_ns(fields)
    if stamp_ns is not None:
        columns['stamp_ns'] = pa.array(stamp_ns, type=pa.int64())
    for name, values in fields.items():
        columns[name] = pa.array(values)
    return pa.table(columns)


def flatten(msg: Any, prefix: str = '') -> dict[str, Any]:
    """The fields of a rosbags message by dotted path; sequences as JSON text."""
    out: dict[str, Any] = {}
    for name in msg.__dataclass_fields__:
        if name == '__msgtype__':
            continue
        value = getattr(msg, name)
        path = prefix + name
        if hasattr(value, '__dataclass_fields__'):
            out.update(flatten(value, path + '.'))
        elif isinstance(value, (list, tuple, np.ndarray)):
            out[path] = json.dumps(_plain(value), ensure_ascii=False)
        else:
            out[path] = value
    return out


def _plain(value: Any) -> Any:
    if hasattr(value, '__dataclass_fields__'):
        return {k: _plain(getattr(value, k)) for k in value.__dataclass_fields__ if k != '__msgtype__'}
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, float) and not np.isfinite(value):
        return str(value)
    return value


def to_dataframe(bag: str | Path | BagReader, topic: str) -> Any:
    """``topic`` of ``bag`` (a bag folder, an ``.mcap`` file or an open reader) as a pandas
    DataFrame indexed by ``log_time_ns`` (module docstring for the columns).

    Raises:
        BagError: as :func:`topic_table`.
    """
    if isinstance(bag, BagReader):
        frame = topic_table(bag, topic).to_pandas()
    else:
        with BagReader(bag) as reader:
            frame = topic_table(reader, topic).to_pandas()
    return frame.set_index('log_time_ns')


def export(bag: str | Path, out_dir: str | Path, fmt: str = 'csv', topics: Sequence[str] | None = None,
           say: Any = print) -> list[Path]:
    """Write ``topics`` of ``bag`` (default: every topic) into ``out_dir`` as ``fmt`` files.

    Raises:
        BagError: the bag cannot be read, or a topic is not in it.
        ValueError: an unknown format.
    """
    import pyarrow.csv as pa_csv
    import pyarrow.parquet as pq
    if fmt not in FORMATS:
        raise ValueError(f'--format must be one of {", ".join(FORMATS)}, got {fmt!r}')
    out = Path(out_dir)
    written = []
    with BagReader(bag) as reader:
        for line in reader.warnings + reader.problems:
            say(f'export: {line}', file=sys.stderr)
        chosen = list(dict.fromkeys(topics)) if topics else list(reader.topics)
        missing = [t for t in chosen if t not in reader.topics]
        if missing:
            raise BagError(f'{bag}: no topic {", ".join(missing)} (it holds {", ".join(sorted(reader.topics))})')
        tables = {topic: topic_table(reader, topic) for topic in chosen}
        for line in reader.damage_lines():
            say(f'export: {line}', file=sys.stderr)
    out.mkdir(parents=True, exist_ok=True)
    for topic, table in tables.items():
        path = out / file_name(topic, fmt)
        if fmt == 'csv':
            pa_csv.write_csv(table, path)
        else:
            pq.write_table(table, path)
        written.append(path)
        say(f'{topic}: {table.num_rows} messages, {table.num_columns} columns -> {path}')
    return written


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='export', description=__doc__.splitlines()[0])
    parser.add_argument('bag', help='bag folder (or one .mcap file)')
    parser.add_argument('--format', choices=FORMATS, default='csv', help='file format (default: csv)')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC', help='topics to export (default: all)')
    parser.add_argument('-o', '--out', help='output folder (default: BAG_export next to the bag)')
    args = parser.parse_args(argv)
    bag = Path(args.bag)
    out = Path(args.out) if args.out else bag.parent / f'{bag.name.removesuffix(".mcap")}_export'
    try:
        export(bag, out, args.format, args.topics)
    except (BagError, FileNotFoundError, OSError) as exc:
        print(f'export: {exc}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

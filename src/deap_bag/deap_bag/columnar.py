"""Vectorised decoding of many CDR messages of one type into numpy columns.

Deserialising message by message with rosbags costs about 5 µs per message; a 10-minute
run at 1 kHz on five topics is three million messages. But the messages of one topic
almost always share one byte layout (same string lengths, e.g. the same ``frame_id``),
and then every numeric field sits at the same byte offset in every message. This module
groups the messages by layout and reads each field of a group with one numpy view.

CDR as ROS 2 writes it (XCDR1, little-endian, encapsulation header ``00 01 00 00``):
each primitive is aligned to its size (8-byte types to 8) relative to the first byte after
the 4-byte header; a string is a 4-aligned ``uint32`` length counting the terminating NUL,
then the bytes. Messages whose layout differs (another string length) are split into their
own group on that length; anything else (big-endian data, a layout that does not add up)
falls back to rosbags for those messages. Types holding sequences are not decoded here
(:func:`supports_columns` says which); use the reader's ``iter_messages`` for them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
from rosbags.interfaces import Nodetype
from rosbags.typesys.store import Typestore

_PRIMITIVES: dict[str, tuple[str, int]] = {
    'bool': ('?', 1),
    'byte': ('u1', 1),
    'octet': ('u1', 1),
    'char': ('u1', 1),
    'uint8': ('u1', 1),
    'int8': ('i1', 1),
    'int16': ('<i2', 2),
    'uint16': ('<u2', 2),
    'int32': ('<i4', 4),
    'uint32': ('<u4', 4),
    'int64': ('<i8', 8),
    'uint64': ('<u8', 8),
    'float32': ('<f4', 4),
    'float64': ('<f8', 8),
}
_HEADER = 4  # CDR encapsulation header


#: The columns of a ``std_msgs/Header`` stamp, as :func:`decode_columns` names them.
STAMP_FIELDS = ('header.stamp.sec', 'header.stamp.nanosec')


def header_stamp_ns(fields: Mapping[str, Any]) -> np.ndarray | None:
    """The header stamps of decoded columns as int64 nanoseconds; None when they have no stamp."""
    if not all(name in fields for name in STAMP_FIELDS):
        return None
    sec, nanosec = (np.asarray(fields[name], dtype=np.int64) for name in STAMP_FIELDS)
    return sec * 1_000_000_000 + nanosec


class _Prim(NamedTuple):
    path: str
    dtype: str
    size: int


class _Str(NamedTuple):
    path: str


class UnsupportedLayout(ValueError):
    """The type holds fields (sequences, wide strings) this decoder does not lay out."""


def _layout(store: Typestore, msgtype: str, prefix: str = '') -> list[_Prim | _Str]:
    try:
        _, fields = store.fielddefs[msgtype]
    except KeyError:
        raise UnsupportedLayout(f'msgtype {msgtype!r} is not known to the typestore') from None
    items: list[_Prim | _Str] = []

    def scalar(path: str, node: int, arg: Any) -> None:
        if node == Nodetype.BASE:
            base = arg[0]
            if base == 'string':
                items.append(_Str(path))
            elif base in _PRIMITIVES:
                items.append(_Prim(path, *_PRIMITIVES[base]))
            else:
                raise UnsupportedLayout(f'field {path} has type {base!r}')
        elif node == Nodetype.NAME:
            items.extend(_layout(store, arg, path + '.'))
        else:
            raise UnsupportedLayout(f'field {path} is a nested array or sequence')

    for name, (node, arg) in fields:
        path = prefix + name
        if node in (Nodetype.BASE, Nodetype.NAME):
            scalar(path, node, arg)
        elif node == Nodetype.ARRAY:
            (sub_node, sub_arg), count = arg
            for i in range(count):
                scalar(f'{path}[{i}]', sub_node, sub_arg)
        else:
            raise UnsupportedLayout(f'field {path} is a sequence')
    return items


def supports_columns(store: Typestore, msgtype: str) -> bool:
    """True if :func:`decode_columns` can lay out ``msgtype`` (no sequences)."""
    try:
        _layout(store, msgtype)
    except UnsupportedLayout:
        return False
    return True


def field_names(store: Typestore, msgtype: str) -> list[str]:
    """Flattened field paths of ``msgtype`` (``header.stamp.sec``, ``wrench.force.y`` ...)."""
    return [item.path for item in _layout(store, msgtype)]


class _Split(NamedTuple):
    column: int  # byte offset of the uint32 whose value differs between rows


def _extract(items: list[_Prim | _Str], mat: np.ndarray) -> dict[str, np.ndarray] | _Split | None:
    """Read every field of a group of equally long messages, or say where they differ."""
    rows, width = mat.shape
    out: dict[str, np.ndarray] = {}
    o = 0  # offset relative to the end of the encapsulation header
    for item in items:
        if isinstance(item, _Prim):
            o += -o % item.size
            a = _HEADER + o
            if a + item.size > width:
                return None
            out[item.path] = np.ascontiguousarray(mat[:, a:a + item.size]).view(item.dtype).ravel()
            o += item.size
        else:
            o += -o % 4
            a = _HEADER + o
            if a + 4 > width:
                return None
            lengths = np.ascontiguousarray(mat[:, a:a + 4]).view('<u4').ravel()
            n = int(lengths[0])
            if rows > 1 and not np.all(lengths == n):
                return _Split(a)
            if a + 4 + n > width:
                return None
            if n <= 1:
                out[item.path] = np.full(rows, '', dtype=object)
            else:
                chars = mat[:, a + 4:a + 3 + n]
                if np.array_equal(chars, np.broadcast_to(chars[0], chars.shape)):
                    # the usual case (frame_id, controller_type): one string for the whole group
                    out[item.path] = np.full(rows, bytes(chars[0]).decode('utf-8'), dtype=object)
                else:
                    raw = np.ascontiguousarray(chars).view(f'S{n - 1}').ravel()
                    out[item.path] = np.char.decode(raw, 'utf-8').astype(object)
            o += 4 + n
    if _HEADER + o > width:
        return None
    return out


def _get(msg: Any, path: str) -> Any:
    obj = msg
    for part in path.split('.'):
        if part.endswith(']'):
            name, index = part[:-1].split('[')
            obj = getattr(obj, name)[int(index)]
        else:
            obj = getattr(obj, part)
    return obj


def decode_columns(
    store: Typestore, msgtype: str, datas: Sequence[bytes]
) -> dict[str, np.ndarray]:
    """Decode CDR messages of one type into one numpy array per flattened field.

    Args:
        store: Typestore that knows ``msgtype``.
        msgtype: e.g. ``geometry_msgs/msg/WrenchStamped``.
        datas: Serialized messages (with the 4-byte encapsulation header).

    Returns:
        ``{path: array}`` in the order of ``datas``; numeric fields have their CDR dtype
        (``float64``, ``int32``, ``bool`` ...), strings are object arrays of ``str``.

    Raises:
        UnsupportedLayout: ``msgtype`` holds sequences (see :func:`supports_columns`).
    """
    items = _layout(store, msgtype)
    n = len(datas)
    dtypes = {item.path: (np.dtype(item.dtype) if isinstance(item, _Prim) else np.dtype(object))
              for item in items}
    result = {path: np.empty(n, dtype=dt) for path, dt in dtypes.items()}
    if n == 0:
        return result
    lengths = np.fromiter(map(len, datas), dtype=np.int64, count=n)
    order = np.argsort(lengths, kind='stable')
    bounds = np.flatnonzero(np.diff(lengths[order])) + 1
    queue: list[tuple[np.ndarray, np.ndarray]] = []
    for idx in np.split(order, bounds):
        width = int(lengths[idx[0]])
        if width < _HEADER:
            raise ValueError(f'a {msgtype} message of {width} bytes is too short for CDR')
        mat = np.frombuffer(b''.join([datas[i] for i in idx]), dtype=np.uint8).reshape(len(idx), width)
        queue.append((idx, mat))

    fallback: list[int] = []
    while queue:
        idx, mat = queue.pop()
        little = (mat[:, 0] == 0) & (mat[:, 1] == 1)
        if not little.all():
            fallback.extend(idx[~little].tolist())
            if little.any():
                queue.append((idx[little], mat[little]))
            continue
        got = _extract(items, mat)
        if isinstance(got, _Split):
            keys = np.ascontiguousarray(mat[:, got.column:got.column + 4]).view('<u4').ravel()
            for value in np.unique(keys):
                sel = keys == value
                queue.append((idx[sel], mat[sel]))
        elif got is None:
            fallback.extend(idx.tolist())
        else:
            for path, values in got.items():
                result[path][idx] = values
    for i in fallback:
        msg = store.deserialize_cdr(datas[i], msgtype)
        for path in result:
            result[path][i] = _get(msg, path)
    return result

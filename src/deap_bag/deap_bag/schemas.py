"""Message types of the bench and their ``ros2msg`` schemas (no rclpy).

The bench records six message types (docs/architecture.md, "Topics"): ``std_msgs/msg/Float64``
(set point, amplifier command, HV monitor), ``geometry_msgs/msg/WrenchStamped``
(load cell, force along y), the project's own ``deap_msgs/msg/ControllerState`` and
``deap_msgs/msg/ActuatorState``, plus ``std_msgs/msg/String``,
``diagnostic_msgs/msg/DiagnosticArray`` and ``rcl_interfaces/msg/ParameterEvent``.

Types are resolved with a rosbags typestore (``Stores.ROS2_JAZZY``) extended with the
``deap_msgs`` definitions read from their ``.msg`` files. The schema written into a bag is
the concatenated definition rosbag2 writes: the root type's fields, then every dependency
after a line of 80 ``=`` and a ``MSG: pkg/Type`` line. rosbags generates it without the
comments of the ``.msg`` files; rosbag2 copies the files verbatim. Both parse the same in
rosbag2, rosbags, Foxglove and PlotJuggler. The RIHS01 type hashes rosbags computes agree
with rosidl's (checked for every type above against the ``.json`` type descriptions
rosidl generates).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Iterable, Mapping
from functools import cache
from pathlib import Path
from typing import NamedTuple

from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

#: Separator between a definition and each of its dependencies (rosbag2, rosbags, ROS 1).
MSGDEF_SEPARATOR = '=' * 80 + '\n'

#: Environment variable naming a directory holding ``ControllerState.msg`` etc.
DEAP_MSGS_DIR_ENV = 'DEAP_MSGS_DIR'


class TopicSpec(NamedTuple):
    """Default name and type of one recorded topic (docs/architecture.md, "Topics")."""

    topic: str
    msgtype: str


#: The topics of the bench, by role. Every name is remappable; these are the defaults.
BENCH_TOPICS: Mapping[str, TopicSpec] = {
    'setpoint': TopicSpec('/force_setpoint', 'std_msgs/msg/Float64'),
    'wrench': TopicSpec('/load_cell/wrench', 'geometry_msgs/msg/WrenchStamped'),
    'command': TopicSpec('/hv_amplifier/command', 'std_msgs/msg/Float64'),
    'hv_voltage': TopicSpec('/hv_amplifier/voltage', 'std_msgs/msg/Float64'),
    'controller_state': TopicSpec('/controller/state', 'deap_msgs/msg/ControllerState'),
    'actuator_state': TopicSpec('/sim/actuator_state', 'deap_msgs/msg/ActuatorState'),
    'parameter_events': TopicSpec('/parameter_events', 'rcl_interfaces/msg/ParameterEvent'),
    'diagnostics': TopicSpec('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray'),
}

#: Message types the typestore of :func:`bench_typestore` must know.
BENCH_MSGTYPES: tuple[str, ...] = (
    'std_msgs/msg/Float64',
    'std_msgs/msg/String',
    'geometry_msgs/msg/WrenchStamped',
    'diagnostic_msgs/msg/DiagnosticArray',
    'rcl_interfaces/msg/ParameterEvent',
    'deap_msgs/msg/ControllerState',
    'deap_msgs/msg/ActuatorState',
)


def _candidate_msg_dirs() -> Iterable[Path]:
    """Directories that may hold the ``deap_msgs`` ``.msg`` files, most specific first."""
    env = os.environ.get(DEAP_MSGS_DIR_ENV)
    if env:
        yield Path(env)
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            yield Path(prefix) / 'share' / 'deap_msgs' / 'msg'
    # Source checkout: src/deap_bag/deap_bag/schemas.py -> src/deap_msgs/msg
    yield Path(__file__).resolve().parents[3] / 'deap_msgs' / 'msg'


def find_deap_msgs_dir() -> Path:
    """Return the directory holding ``ControllerState.msg`` and ``ActuatorState.msg``.

    Searched in order: ``$DEAP_MSGS_DIR``, ``share/deap_msgs/msg`` under every entry of
    ``$AMENT_PREFIX_PATH`` (an installed workspace), and ``src/deap_msgs/msg`` of the
    source tree this module sits in.

    Raises:
        FileNotFoundError: No candidate directory holds the definitions.
    """
    tried = []
    for cand in _candidate_msg_dirs():
        tried.append(str(cand))
        if (cand / 'ControllerState.msg').is_file() and (cand / 'ActuatorState.msg').is_file():
            return cand
    raise FileNotFoundError(
        'deap_msgs message definitions not found; set $DEAP_MSGS_DIR or source the workspace '
        f'(tried: {", ".join(tried)})'
    )


def deap_msgs_types(msg_dir: Path | None = None) -> dict:
    """Parse every ``*.msg`` file of ``deap_msgs`` into a rosbags types dictionary."""
    msg_dir = find_deap_msgs_dir() if msg_dir is None else Path(msg_dir)
    types: dict = {}
    for path in sorted(msg_dir.glob('*.msg')):
        types.update(get_types_from_msg(path.read_text(encoding='utf-8'), f'deap_msgs/msg/{path.stem}'))
    if not types:
        raise FileNotFoundError(f'msg_dir {msg_dir} holds no .msg files')
    return types


def _jazzy_with_deap_msgs(msg_dir: str | None) -> Typestore:
    store = get_typestore(Stores.ROS2_JAZZY)
    try:
        types = deap_msgs_types(None if msg_dir is None else Path(msg_dir))
    except FileNotFoundError as exc:
        if msg_dir is not None:
            raise
        # Standard types still work; deap_msgs ones fail in message_definition with this hint.
        warnings.warn(f'{exc}; deap_msgs types are unavailable', RuntimeWarning, stacklevel=3)
        return store
    store.register(types)
    return store


@cache
def _cached_typestore(msg_dir: str | None) -> Typestore:
    return _jazzy_with_deap_msgs(msg_dir)


def bench_typestore(msg_dir: Path | str | None = None) -> Typestore:
    """Return a rosbags typestore for ROS 2 Jazzy with ``deap_msgs`` registered.

    The store is cached per ``msg_dir``; callers that register further types (e.g. from a
    bag's schemas, see :func:`register_schema`) should pass their own copy via
    :func:`new_bench_typestore`.
    """
    return _cached_typestore(None if msg_dir is None else str(msg_dir))


def new_bench_typestore(msg_dir: Path | str | None = None) -> Typestore:
    """Return a fresh (uncached) Jazzy typestore with ``deap_msgs`` registered."""
    return _jazzy_with_deap_msgs(None if msg_dir is None else str(msg_dir))


class MessageDefinition(NamedTuple):
    """What goes into an MCAP Schema record and the channel's ``topic_type_hash``."""

    encoding: str  #: ``ros2msg`` or ``ros2idl``
    text: str  #: concatenated definition, dependencies after ``MSGDEF_SEPARATOR``
    type_hash: str  #: ``RIHS01_<sha256>``


def message_definition(msgtype: str, typestore: Typestore | None = None) -> MessageDefinition:
    """Return the ``ros2msg`` schema text and RIHS01 hash of ``msgtype``.

    Args:
        msgtype: Full type name, e.g. ``geometry_msgs/msg/WrenchStamped``.
        typestore: Store to resolve the type in; default :func:`bench_typestore`.

    Raises:
        ValueError: ``msgtype`` is not known to the typestore.
    """
    store = bench_typestore() if typestore is None else typestore
    if msgtype not in store.fielddefs:
        hint = ''
        if msgtype.startswith('deap_msgs/'):
            hint = f' (are the deap_msgs definitions found? set ${DEAP_MSGS_DIR_ENV} or source the workspace)'
        raise ValueError(f'msgtype {msgtype!r} is not known to the typestore{hint}')
    text, _ = store.generate_msgdef(msgtype, ros_version=2)
    return MessageDefinition('ros2msg', text, store.hash_rihs01(msgtype))


def register_schema(typestore: Typestore, msgtype: str, encoding: str, text: str) -> bool:
    """Register the type a bag's schema defines, if the store does not know it yet.

    Handles the concatenated ``ros2msg`` form and the ``ros2idl`` form (sections
    introduced by ``IDL: pkg/msg/Type``). Returns True if the type is (now) known.
    Conflicting definitions of an already known type are left as the store has them.
    """
    if msgtype in typestore.fielddefs:
        return True
    try:
        if encoding == 'ros2msg':
            typestore.register(get_types_from_msg(text, msgtype))
        elif encoding in ('ros2idl', 'omgidl'):
            types: dict = {}
            if text.startswith(MSGDEF_SEPARATOR + 'IDL: '):
                for section in text.split(MSGDEF_SEPARATOR)[1:]:
                    _, idl = section.split('\n', 1)
                    types.update(get_types_from_idl(idl))
            else:
                types.update(get_types_from_idl(text))
            typestore.register(types)
        else:
            return False
    except Exception:
        return False
    return msgtype in typestore.fielddefs

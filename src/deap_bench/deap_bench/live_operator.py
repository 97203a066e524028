"""What the live view lets an operator do from Foxglove, and how each request is checked (no rclpy).

Started with ``operator:=true``, ``ros2 run deap_bench live`` is an operator
panel, as ``foxglove_bridge`` is (:mod:`deap_bench.live_panel` holds the ROS
side). Without it the view is read-only and offers no capability at all.

* **Parameters** of every node of the graph, named as ``foxglove_bridge``
  names them: ``<node's full name>.<parameter>`` (``/hv_amplifier.slew_rate_v_per_s``).
  They are read and set through the nodes' own parameter services, so every
  validation of a node applies, and a refusal comes back to the panel as an
  error status with the node's reason.
* **Publishing** of one topic only: the set point (``force_setpoint`` in the
  view's namespace, ``std_msgs/msg/Float64``), in JSON or CDR, and only
  within the controller's ``setpoint_min_n``..``setpoint_max_n``; the
  controller checks it again. Any other topic is refused when it is
  advertised, the HV command topic included.
* **Services**: the bench's ``std_srvs/srv/Trigger`` services
  (:data:`OPERATOR_SERVICES`) that are on the graph, called with JSON.
* **The connection graph**: who publishes, subscribes and serves what.
"""

from __future__ import annotations

import json
import math
import struct

from deap_common import cdr

#: The one topic the panel may publish, relative to the live view's namespace, and its type.
SETPOINT_TOPIC = 'force_setpoint'
SETPOINT_TYPE = 'std_msgs/msg/Float64'
#: The message encodings the panel may publish in.
PUBLISH_ENCODINGS = ('json', 'cdr')
#: The Trigger services the panel offers where they are on the graph (relative names).
OPERATOR_SERVICES = ('hv_amplifier/reset', 'load_cell/tare', 'plant/reset', 'experiment/start',
                     'recorder/pause', 'recorder/resume')
TRIGGER_TYPE = 'std_srvs/srv/Trigger'
#: JSON schemas of a Trigger request and response, as the panel's service call is sent and read.
TRIGGER_REQUEST_SCHEMA = json.dumps({'type': 'object', 'properties': {}})
TRIGGER_RESPONSE_SCHEMA = json.dumps({'type': 'object', 'properties': {
    'success': {'type': 'boolean'}, 'message': {'type': 'string'}}})

def parameter_name(node: str, name: str) -> str:
    """The panel's name of parameter ``name`` of the node whose full name is ``node``."""
    return f'{node}.{name}'


def split_parameter_name(full: str) -> tuple[str, str]:
    """``(node's full name, parameter)`` of a panel parameter name (ROS names hold no dots).

    Raises:
        ValueError: not ``/node.parameter``.
    """
    node, dot, name = full.partition('.')
    if not dot or not node.startswith('/') or not name or node == '/':
        raise ValueError(f'{full!r} is not a parameter of a node: "/node.parameter", e.g. '
                         '"/hv_amplifier.slew_rate_v_per_s"')
    return node, name


def advertise_refusal(topic: str, schema_name: str, encoding: str, setpoint_topic: str) -> str | None:
    """Why the panel may not publish on ``topic``, or None when it may."""
    if topic != setpoint_topic:
        return (f'{topic}: the panel publishes {setpoint_topic} only (the HV command and every other '
                'topic are not writable from Foxglove)')
    if schema_name and schema_name != SETPOINT_TYPE:
        return f'{topic} is {SETPOINT_TYPE}, not {schema_name}'
    if encoding not in PUBLISH_ENCODINGS:
        return f'{topic}: encoding {encoding!r} not understood (use {" or ".join(PUBLISH_ENCODINGS)})'
    return None


def decode_float64(encoding: str, data: bytes) -> float:
    """The ``data`` field of a ``std_msgs/msg/Float64`` in ``encoding`` (``json`` or ``cdr``).

    Raises:
        ValueError: not such a message, or not a finite number.
    """
    if encoding == 'json':
        try:
            doc = json.loads(data)
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f'not JSON: {exc}') from None
        value = doc.get('data') if isinstance(doc, dict) else None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f'a {SETPOINT_TYPE} is {{"data": <number>}}, got {data[:80]!r}')
    elif encoding == 'cdr':
        try:
            value = cdr.decode_float64(data)
        except (ValueError, struct.error):
            raise ValueError(f'not a CDR {SETPOINT_TYPE} ({len(data)} bytes)') from None
    else:
        raise ValueError(f'encoding {encoding!r} not understood')
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f'set point {value} is not a finite number')
    return value


def setpoint_refusal(value_n: float, min_n: float, max_n: float) -> str | None:
    """Why the set point ``value_n`` is not sent, or None: the controller's own bounds."""
    if not min_n <= value_n <= max_n:
        return (f'set point {value_n:g} N not sent: the controller takes {min_n:g}-{max_n:g} N '
                '(its setpoint_min_n, setpoint_max_n)')
    return None


#: rcl_interfaces/msg/ParameterType codes: the Python type a value of each takes.
_SCALARS = {1: bool, 2: int, 3: float, 4: str}
_ARRAYS = {6: bool, 7: int, 8: float, 9: str}


def _coerce_scalar(kind: type, value: object) -> object:
    if kind is float and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if kind is int and isinstance(value, float) and value.is_integer():
        return int(value)
    if type(value) is not kind:
        raise ValueError(f'expected {kind.__name__}, got {value!r}')
    return value


def coerce_parameter_value(type_code: int, value: object) -> object:
    """``value`` as the Python value of a ROS parameter of ``type_code`` (its current type).

    The panel sends JSON: a double may arrive as a whole number, an integer as ``3.0``.

    Raises:
        ValueError: ``value`` cannot be a value of that type (the parameter's node is not asked).
    """
    if type_code in _SCALARS:
        return _coerce_scalar(_SCALARS[type_code], value)
    if type_code in _ARRAYS and isinstance(value, (list, tuple)):
        return [_coerce_scalar(_ARRAYS[type_code], v) for v in value]
    if type_code == 5 and isinstance(value, (bytes, bytearray)):
        return bytes(value)
    raise ValueError(f'a parameter of type {type_code} cannot take {value!r}')


def trigger_response_json(success: bool, message: str) -> bytes:
    """A ``std_srvs/srv/Trigger`` response as the panel reads it."""
    return json.dumps({'success': bool(success), 'message': message}).encode()


__all__ = ['OPERATOR_SERVICES', 'PUBLISH_ENCODINGS', 'SETPOINT_TOPIC', 'SETPOINT_TYPE', 'TRIGGER_REQUEST_SCHEMA',
           'TRIGGER_RESPONSE_SCHEMA', 'TRIGGER_TYPE', 'advertise_refusal', 'coerce_parameter_value', 'decode_float64',
           'parameter_name',
           'setpoint_refusal', 'split_parameter_name', 'trigger_response_json']

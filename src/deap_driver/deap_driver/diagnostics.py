"""What the two driver nodes share on the ROS side: diagnostic_msgs helpers and the
parameters both declare (``backend``, ``diagnostics_period_s``)."""

from __future__ import annotations

from collections.abc import Mapping

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from deap_common.params import ParamSpec

#: Both drivers' ``backend`` parameter.
BACKEND_PARAM = ParamSpec('backend', 'sim', 'I/O backend: sim (plant wire topics) or serial '
                          '(acquisition board)', read_only=True, choices=('sim', 'serial'))
#: Both drivers' ``diagnostics_period_s`` parameter.
DIAGNOSTICS_PERIOD_PARAM = ParamSpec('diagnostics_period_s', 1.0, 'Period of /diagnostics reports',
                                     's', min=0.05, max=60.0)

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
STALE = DiagnosticStatus.STALE


def status_array(node, name: str, level: bytes, message: str,
                 values: Mapping[str, object], hardware_id: str) -> DiagnosticArray:
    """One DiagnosticArray with one status, stamped now."""
    status = DiagnosticStatus(level=level, name=name, message=message,
                              hardware_id=hardware_id)
    status.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    array = DiagnosticArray()
    array.header.stamp = node.get_clock().now().to_msg()
    array.status = [status]
    return array

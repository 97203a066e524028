"""The live view as an operator panel: parameters, the set point, services and the graph (ROS side).

:class:`OperatorPanel` does what :mod:`deap_bench.live_operator` allows, for the
Foxglove WebSocket server of :mod:`deap_bench.live_node` started with
``operator:=true``. Two kinds of thread touch it:

* the server's threads call the listener methods (``on_get_parameters``,
  ``on_set_parameters``, ``on_client_advertise``, ``on_message_data``, the
  service handlers). They send ROS requests with ``call_async`` and wait for
  the answer on an event, at most ``call_timeout_s``; the executor, spinning in
  the main thread, completes them. Nothing they do creates a ROS entity.
* the executor thread runs :meth:`sync` (the live view's timer): it subscribes
  ``/parameter_events`` while the panel watches parameters and, every
  :data:`GRAPH_PERIOD_S`, creates the parameter clients of nodes that
  appeared, advertises the Trigger services that appeared on the graph,
  withdraws those that left, and publishes the connection graph while a
  client watches it.

A refusal (a node's, or the panel's own: another topic, an out-of-range set
point) is an error status on the panel with the reason, and a warning in the
live view's log; nothing is sent then.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import foxglove
from foxglove import ConnectionGraph, MessageSchema, Schema, Service, ServiceSchema, StatusLevel
from foxglove.websocket import Capability
from rcl_interfaces.msg import ParameterEvent
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from deap_bench.live_operator import (
    OPERATOR_SERVICES,
    PUBLISH_ENCODINGS,
    SETPOINT_TOPIC,
    TRIGGER_REQUEST_SCHEMA,
    TRIGGER_RESPONSE_SCHEMA,
    TRIGGER_TYPE,
    advertise_refusal,
    coerce_parameter_value,
    decode_float64,
    parameter_name,
    setpoint_refusal,
    split_parameter_name,
    trigger_response_json,
)
from deap_common import rosutil

#: What the server offers in operator mode (read-only: nothing).
CAPABILITIES = [Capability.Parameters, Capability.ClientPublish, Capability.Services,
                Capability.ConnectionGraph]
#: Encodings a client may publish in (the services are called with JSON).
SUPPORTED_ENCODINGS = list(PUBLISH_ENCODINGS)
#: How often the panel follows the graph (nodes, services, the connection graph) [s].
GRAPH_PERIOD_S = 1.0
_DOUBLE, _DOUBLE_ARRAY = 3, 8


def _trigger_schema() -> ServiceSchema:
    return ServiceSchema(TRIGGER_TYPE, request=MessageSchema(encoding='json', schema=Schema(
        name='std_srvs/srv/Trigger_Request', encoding='jsonschema', data=TRIGGER_REQUEST_SCHEMA.encode())),
        response=MessageSchema(encoding='json', schema=Schema(
            name='std_srvs/srv/Trigger_Response', encoding='jsonschema', data=TRIGGER_RESPONSE_SCHEMA.encode())))


def _fox_parameter(name: str, value: Any) -> foxglove.Parameter:
    """A ROS parameter value (rcl_interfaces/msg/ParameterValue) as the panel shows it."""
    kind = value.type
    hint = (foxglove.ParameterType.Float64 if kind == _DOUBLE else
            foxglove.ParameterType.Float64Array if kind == _DOUBLE_ARRAY else None)
    native = parameter_value_to_python(value)
    if isinstance(native, (list, tuple)) or hasattr(native, 'tolist'):
        native = list(native.tolist() if hasattr(native, 'tolist') else native)
    return foxglove.Parameter(name, value=native, type=hint)


def _node_ids(infos: list[Any]) -> list[str]:
    """The full names of the nodes of endpoint infos, each once."""
    return sorted({f'{i.node_namespace.rstrip("/")}/{i.node_name}' for i in infos})


class OperatorPanel:
    """The operator side of one live view, and the server's listener; :meth:`attach` gives it the server.

    ``watchers`` takes the channel subscriptions (the live view's, as when it is read-only).
    """

    def __init__(self, node: Node, watchers: Any, call_timeout_s: float = 2.0) -> None:
        self._node = node
        self._watchers = watchers
        self._timeout_s = call_timeout_s
        self._log = node.get_logger()
        self._lock = threading.Lock()
        self._server: Any = None
        self._params: dict[str, AsyncParameterClient] = {}          # node's full name -> client
        self._publishers: dict[tuple[int, int], str] = {}            # (client, channel) -> encoding
        self._watched_params: set[str] = set()
        self._param_events: Any = None
        self._graph_watched = False
        self._services: dict[str, Any] = {}                          # advertised name -> ROS client
        self._next_graph_s = 0.0
        namespace = node.get_namespace().rstrip('/')
        self.setpoint_topic = node.resolve_topic_name(SETPOINT_TOPIC)
        self._controller = f'{namespace}/force_controller'
        self._service_names = [f'{namespace}/{name}' for name in OPERATOR_SERVICES]
        self._setpoint_pub = node.create_publisher(Float64, SETPOINT_TOPIC, rosutil.RELIABLE_QOS)
        self._triggers = {name: node.create_client(Trigger, name) for name in self._service_names}

    def attach(self, server: Any) -> None:
        self._server = server

    # ------------------------------------------------------------ executor thread
    def sync(self) -> None:
        """The parameter events while watched; every :data:`GRAPH_PERIOD_S` the graph (module docstring)."""
        with self._lock:
            want_events = bool(self._watched_params)
            graph = self._graph_watched
        if want_events and self._param_events is None:
            self._param_events = self._node.create_subscription(
                ParameterEvent, '/parameter_events', self._on_parameter_event, 100)
        elif not want_events and self._param_events is not None:
            self._node.destroy_subscription(self._param_events)
            self._param_events = None
        now = time.monotonic()
        if now < self._next_graph_s:
            return
        self._next_graph_s = now + GRAPH_PERIOD_S
        me = self._node.get_fully_qualified_name()
        for full in self._graph_nodes():
            if full not in self._params and full != me:
                self._params[full] = AsyncParameterClient(self._node, full)
        # on the graph, and matched by the panel's own client (the graph may know a service
        # a little before the client can reach it)
        served = {name for name, _types in self._node.get_service_names_and_types()}
        present = [name for name in self._service_names
                   if name in served and self._triggers[name].service_is_ready()]
        added = [name for name in present if name not in self._services]
        gone = [name for name in self._services if name not in present]
        if gone and self._server is not None:
            self._server.remove_services(gone)
            for name in gone:
                del self._services[name]
        if added and self._server is not None:
            self._server.add_services([Service(name, schema=_trigger_schema(), handler=self._trigger(name))
                                       for name in added])
            self._services.update({name: self._triggers[name] for name in added})
        if graph and self._server is not None:
            self._server.publish_connection_graph(self._graph())

    def _graph_nodes(self) -> list[str]:
        return sorted(f'{ns.rstrip("/")}/{name}' for name, ns in self._node.get_node_names_and_namespaces()
                      if not name.startswith('_'))

    def _graph(self) -> ConnectionGraph:
        node, graph = self._node, ConnectionGraph()
        for topic, _types in node.get_topic_names_and_types():
            pubs = _node_ids(node.get_publishers_info_by_topic(topic))
            subs = _node_ids(node.get_subscriptions_info_by_topic(topic))
            if pubs:
                graph.set_published_topic(topic, pubs)
            if subs:
                graph.set_subscribed_topic(topic, subs)
        providers: dict[str, list[str]] = {}
        for name, ns in node.get_node_names_and_namespaces():
            full = f'{ns.rstrip("/")}/{name}'
            for service, _types in node.get_service_names_and_types_by_node(name, ns):
                providers.setdefault(service, []).append(full)
        for service, ids in providers.items():
            graph.set_advertised_service(service, sorted(ids))
        return graph

    def _on_parameter_event(self, event: ParameterEvent) -> None:
        changed = [_fox_parameter(parameter_name(event.node, p.name), p.value)
                   for p in list(event.new_parameters) + list(event.changed_parameters)]
        with self._lock:
            watched = [p for p in changed if p.name in self._watched_params]
        if watched and self._server is not None:
            self._server.publish_parameter_values(watched)

    # ------------------------------------------------------------ the server's threads
    def _wait(self, future: Any, what: str) -> Any:
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        if not future.done() and not done.wait(self._timeout_s):
            future.cancel()
            raise TimeoutError(f'{what}: no answer within {self._timeout_s:g} s')
        return future.result()

    def _await(self, ready: Callable[[], bool], what: str) -> None:
        """Poll ``ready()`` until it holds, at most ``call_timeout_s``; LookupError(``what``) if not."""
        deadline = time.monotonic() + self._timeout_s
        while not ready():
            if time.monotonic() >= deadline:
                raise LookupError(what)
            time.sleep(0.05)

    def _client_of(self, full_node: str) -> AsyncParameterClient:
        """The parameter client of ``full_node``, once its services are matched (at most ``call_timeout_s``).

        A node the panel has not met yet (just started, or the live view just started) is
        looked for at once: the executor's next :meth:`sync` follows the graph."""
        def matched() -> bool:
            client = self._params.get(full_node)
            if client is None:
                self._next_graph_s = 0.0
            return client is not None and client.services_are_ready()
        self._await(matched, f'{full_node}: no such node with parameter services on the graph')
        return self._params[full_node]

    def _values(self, full_node: str, names: list[str]) -> list[Any]:
        client = self._client_of(full_node)
        if not names:
            names = list(self._wait(client.list_parameters(), f'{full_node}: list parameters').result.names)
        values = self._wait(client.get_parameters(names), f'{full_node}: get parameters').values
        return list(zip(names, values))

    def _get(self, names: list[str]) -> list[foxglove.Parameter]:
        """The named parameters; none named: every parameter of every node that answers."""
        out = []
        if not names:
            for node, client in list(self._params.items()):
                if not client.services_are_ready():
                    continue                      # a node that has gone: not a refusal
                try:
                    out += [_fox_parameter(parameter_name(node, n), v) for n, v in self._values(node, [])]
                except TimeoutError as exc:
                    self._log.warning(f'panel: {exc}')
            return out
        by_node: dict[str, list[str]] = {}
        for full in names:
            node, name = split_parameter_name(full)
            by_node.setdefault(node, []).append(name)
        for node, wanted in by_node.items():
            out += [_fox_parameter(parameter_name(node, n), v) for n, v in self._values(node, wanted)
                    if v.type != 0]
        return out

    def _error(self, message: str) -> None:
        self._log.warning(f'panel: {message}')
        if self._server is not None:
            self._server.publish_status(message, StatusLevel.Error)

    def on_get_parameters(self, client: Any, param_names: list[str], request_id: str | None = None) -> list[Any]:
        try:
            return self._get(list(param_names))
        except (LookupError, TimeoutError, ValueError) as exc:
            self._error(f'parameters not read: {exc}')
            return []

    def on_set_parameters(self, client: Any, parameters: list[Any], request_id: str | None = None) -> list[Any]:
        by_node: dict[str, list[tuple[str, Any]]] = {}
        try:
            for p in parameters:
                node, name = split_parameter_name(p.name)
                by_node.setdefault(node, []).append((name, p.get_value()))
        except ValueError as exc:
            self._error(str(exc))
            return []
        for node, items in by_node.items():
            try:
                current = dict(self._values(node, [name for name, _ in items]))
                ros = [Parameter(name, Parameter.Type(current[name].type),
                                 coerce_parameter_value(current[name].type, value)) for name, value in items]
                results = self._wait(self._client_of(node).set_parameters(ros), f'{node}: set parameters').results
            except (LookupError, TimeoutError, ValueError) as exc:
                self._error(f'{node}: not set: {exc}')
                continue
            for (name, value), result in zip(items, results):
                if result.successful:
                    self._log.info(f'panel: {parameter_name(node, name)} set to {value!r}')
                else:
                    self._error(f'{parameter_name(node, name)} = {value!r} refused: {result.reason}')
        try:   # what the nodes hold now, refused ones included, so that the panel shows the truth
            return self._get([p.name for p in parameters])
        except (LookupError, TimeoutError, ValueError) as exc:
            self._error(f'parameters not read back: {exc}')
            return []

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self._watchers.on_subscribe(client, channel)

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        self._watchers.on_unsubscribe(client, channel)

    def on_parameters_subscribe(self, param_names: list[str]) -> None:
        with self._lock:
            self._watched_params.update(param_names)

    def on_parameters_unsubscribe(self, param_names: list[str]) -> None:
        with self._lock:
            self._watched_params.difference_update(param_names)

    def on_connection_graph_subscribe(self) -> None:
        with self._lock:
            self._graph_watched = True

    def on_connection_graph_unsubscribe(self) -> None:
        with self._lock:
            self._graph_watched = False

    def on_client_advertise(self, client: Any, channel: Any) -> None:
        refusal = advertise_refusal(channel.topic, channel.schema_name, channel.encoding, self.setpoint_topic)
        if refusal is not None:
            self._error(f'client {client.id}: {refusal}')
            return
        with self._lock:
            self._publishers[(client.id, channel.id)] = channel.encoding
        self._log.info(f'panel: client {client.id} may publish {self.setpoint_topic} ({channel.encoding})')

    def on_client_unadvertise(self, client: Any, client_channel_id: int) -> None:
        with self._lock:
            self._publishers.pop((client.id, client_channel_id), None)

    def on_message_data(self, client: Any, client_channel_id: int, data: bytes) -> None:
        with self._lock:
            encoding = self._publishers.get((client.id, client_channel_id))
        if encoding is None:
            return   # a refused channel: said when it was advertised
        try:
            value_n = decode_float64(encoding, data)
            bounds = dict(self._values(self._controller, ['setpoint_min_n', 'setpoint_max_n']))
            refusal = setpoint_refusal(value_n, bounds['setpoint_min_n'].double_value,
                                       bounds['setpoint_max_n'].double_value)
        except (LookupError, TimeoutError, ValueError) as exc:
            self._error(f'set point not sent: {exc}')
            return
        if refusal is not None:
            self._error(refusal)
            return
        self._setpoint_pub.publish(Float64(data=value_n))
        self._log.info(f'panel: set point {value_n:g} N sent on {self.setpoint_topic} (client {client.id})')

    def _trigger(self, name: str) -> Callable[[Any], bytes]:
        ros_client = self._triggers[name]

        def handle(_request: Any) -> bytes:
            try:
                self._await(ros_client.service_is_ready, f'{name} is not on the graph')
            except LookupError as exc:
                self._error(str(exc))
                raise
            response = self._wait(ros_client.call_async(Trigger.Request()), name)
            self._log.info(f'panel: {name} called: success {response.success}, {response.message!r}')
            return trigger_response_json(response.success, response.message)
        return handle


__all__ = ['CAPABILITIES', 'OperatorPanel', 'SUPPORTED_ENCODINGS']

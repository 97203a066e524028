"""The stand-in's own node: discovery of the graph without a daemon, names, service calls."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.node import Node

#: How long a listing waits at least for the other participants to be discovered [s]: with no
#: daemon that has known them all along, a new participant discovers the graph in 0.4-1.6 s
#: (this project's DDS profile announces every participant once a second).
DISCOVERY_S = 1.6
#: How long the graph must then stay unchanged before a listing is taken as whole [s].
SETTLE_S = 0.5
#: The longest a listing waits for the graph to settle [s].
SETTLE_MAX_S = 4.0
#: ros2cli's default wait for a node or a service [s].
WAIT_S = 5.0
#: What ros2cli's DirectNode spins before a command starts [s].
DIRECT_NODE_SPIN_S = 0.5


def absolute(name: str) -> str:
    """``name`` with a leading ``/`` (ros2cli's ``get_absolute_node_name``)."""
    return name if not name or name.startswith('/') else '/' + name


def hidden(name: str) -> bool:
    """A name with a token starting with ``_`` (hidden from listings by default)."""
    return any(token.startswith('_') for token in name.split('/'))


class Graph:
    """An rclpy context and a hidden node for one command (a context manager)."""

    def __init__(self, name: str = 'ros2cli', *, direct: bool = True) -> None:
        rclpy.init()
        self.node: Node = rclpy.create_node(f'_{name}_{os.getpid()}', start_parameter_services=False)
        self._started = time.monotonic()
        if direct:   # as ros2cli's DirectNode: discovery gets a head start
            self.spin_for(DIRECT_NODE_SPIN_S)

    def __enter__(self) -> Graph:
        return self

    def __exit__(self, *exc: object) -> None:
        self.node.destroy_node()
        rclpy.try_shutdown()

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            rclpy.spin_once(self.node, timeout_sec=min(left, 0.05))

    def wait_for(self, ready: Callable[[], bool], timeout_s: float = WAIT_S) -> bool:
        """Spin until ``ready()`` or ``timeout_s``; its last answer."""
        end = time.monotonic() + timeout_s
        while not ready():
            if time.monotonic() >= end:
                return False
            rclpy.spin_once(self.node, timeout_sec=0.05)
        return True

    def settle(self) -> None:
        """Spin for :data:`DISCOVERY_S`, and on until the graph has not changed for :data:`SETTLE_S`
        (at most :data:`SETTLE_MAX_S` from the start)."""
        def snapshot() -> tuple:
            return (tuple(sorted(self.node.get_node_names_and_namespaces())),
                    tuple(sorted((n, tuple(t)) for n, t in self.node.get_topic_names_and_types())),
                    tuple(sorted((n, tuple(t)) for n, t in self.node.get_service_names_and_types())))
        last, since = snapshot(), time.monotonic()
        while (time.monotonic() - since < SETTLE_S or time.monotonic() - self._started < DISCOVERY_S) \
                and time.monotonic() - self._started < SETTLE_MAX_S:
            rclpy.spin_once(self.node, timeout_sec=0.05)
            now = snapshot()
            if now != last:
                last, since = now, time.monotonic()

    def node_names(self, include_hidden: bool = False) -> list[str]:
        names = []
        for name, namespace in self.node.get_node_names_and_namespaces():
            full = (namespace.rstrip('/') + '/' + name) if namespace != '/' else '/' + name
            if include_hidden or not hidden(full):
                names.append(full)
        return names

    def has_node(self, name: str, include_hidden: bool = False, timeout_s: float = WAIT_S) -> bool:
        return self.wait_for(lambda: name in self.node_names(include_hidden), timeout_s)

    def topics(self, include_hidden: bool = False) -> list[tuple[str, list[str]]]:
        return [(n, t) for n, t in self.node.get_topic_names_and_types() if include_hidden or not hidden(n)]

    def services(self, include_hidden: bool = False) -> list[tuple[str, list[str]]]:
        return [(n, t) for n, t in self.node.get_service_names_and_types() if include_hidden or not hidden(n)]

    def call(self, srv_type: Any, service: str, request: Any, timeout_s: float | None = WAIT_S) -> Any:
        """The response of one call of ``service`` (None when it never answers within ``timeout_s``)."""
        client = self.node.create_client(srv_type, service)
        try:
            if not self.wait_for(client.service_is_ready, timeout_s if timeout_s is not None else 1e9):
                return None
            future = client.call_async(request)
            self.wait_for(future.done, timeout_s if timeout_s is not None else 1e9)
            return future.result() if future.done() else None
        finally:
            self.node.destroy_client(client)

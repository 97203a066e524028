"""A minimal client of Foxglove's WebSocket protocol, standard library only.

For the tests and the benchmark of the live view (:mod:`deap_bench.live_node`):
it connects (RFC 6455 handshake, subprotocol ``foxglove.sdk.v1``), collects the
``serverInfo``, ``advertise`` and ``advertiseServices`` operations, subscribes to
channels and returns the binary ``messageData`` frames (subscription id, log
time, payload). For the operator panel it also advertises a client channel and
publishes on it, gets and sets parameters, calls services (their responses are
:class:`ServiceResponse`) and subscribes to the connection graph. Not a viewer:
Foxglove itself is the viewer.

Protocol reference: https://github.com/foxglove/foxglove-sdk, ``ws-protocol``.
"""

from __future__ import annotations

import base64
import json
import os
import socket
import struct
import time
from typing import Any, NamedTuple

#: The subprotocol the foxglove-sdk server speaks.
SUBPROTOCOL = 'foxglove.sdk.v1'
#: Opcode of a ``messageData`` binary frame (server) and of a client's message (client).
MESSAGE_DATA_OPCODE = 0x01
#: Opcodes of a service call (client) and of its response (server).
SERVICE_CALL_OPCODE = 0x02
SERVICE_RESPONSE_OPCODE = 0x03

_TEXT, _BINARY, _CLOSE, _PING, _PONG = 0x1, 0x2, 0x8, 0x9, 0xA


class MessageData(NamedTuple):
    """One message the server sent on a subscription."""

    subscription_id: int
    log_time_ns: int
    payload: bytes


class ServiceResponse(NamedTuple):
    """The server's response to a service call."""

    service_id: int
    call_id: int
    encoding: str
    payload: bytes


class Channel(NamedTuple):
    """One advertised channel."""

    id: int
    topic: str
    encoding: str
    schema_name: str
    schema_encoding: str
    schema: str


class FoxgloveClient:
    """One connection to a Foxglove WebSocket server.

    ``connect`` waits for ``serverInfo``; every advertised channel is in
    :attr:`channels` (by topic) as soon as its ``advertise`` is read
    (:meth:`wait_channels`).
    """

    def __init__(self, host: str, port: int, *, timeout_s: float = 10.0) -> None:
        self.host, self.port, self.timeout_s = host, port, timeout_s
        self.server_info: dict[str, Any] | None = None
        self.channels: dict[str, Channel] = {}
        self._sock: socket.socket | None = None
        self._buf = b''
        self._next_sub_id = 1
        self._next_client_channel = 1
        self._next_call_id = 1
        self.subscriptions: dict[int, str] = {}  #: subscription id -> topic
        self.services: dict[str, dict[str, Any]] = {}  #: advertised services by name

    # ------------------------------------------------------------ connection
    def connect(self) -> FoxgloveClient:
        """Open the connection and read ``serverInfo``.

        Raises:
            ConnectionError: the server refused the upgrade or the subprotocol.
            TimeoutError: no ``serverInfo`` within ``timeout_s``.
        """
        sock = socket.create_connection((self.host, self.port), timeout=self.timeout_s)
        self._sock = sock
        key = base64.b64encode(os.urandom(16)).decode()
        sock.sendall((f'GET / HTTP/1.1\r\nHost: {self.host}:{self.port}\r\n'
                      'Upgrade: websocket\r\nConnection: Upgrade\r\n'
                      f'Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n'
                      f'Sec-WebSocket-Protocol: {SUBPROTOCOL}\r\n\r\n').encode())
        while b'\r\n\r\n' not in self._buf:
            self._read_more()
        header, self._buf = self._buf.split(b'\r\n\r\n', 1)
        lines = header.decode('latin-1').split('\r\n')
        if ' 101 ' not in lines[0] + ' ':
            raise ConnectionError(f'WebSocket upgrade refused: {lines[0]}')
        fields = {k.strip().lower(): v.strip() for k, _, v in (ln.partition(':') for ln in lines[1:])}
        if fields.get('sec-websocket-protocol') != SUBPROTOCOL:
            raise ConnectionError(f'server did not accept subprotocol {SUBPROTOCOL}: {fields}')
        self.server_info = self.wait_op('serverInfo')
        return self

    def close(self, *, abrupt: bool = False) -> None:
        """Close: with a close frame, or (``abrupt``) by resetting the TCP connection."""
        sock, self._sock = self._sock, None
        if sock is None:
            return
        try:
            if abrupt:  # RST instead of FIN: a client that vanishes
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack('ii', 1, 0))
            else:
                self._send_frame(_CLOSE, struct.pack('>H', 1000), sock)
        except OSError:
            pass
        finally:
            sock.close()

    def __enter__(self) -> FoxgloveClient:
        return self.connect() if self._sock is None else self

    def __exit__(self, *_exc: Any) -> None:
        self.close()

    # ------------------------------------------------------------ operations
    def subscribe(self, topics: list[str]) -> dict[str, int]:
        """Subscribe to the channels of ``topics``; return their subscription ids.

        Raises:
            KeyError: a topic is not advertised (yet).
        """
        subs, ids = [], {}
        for topic in topics:
            sub_id = self._next_sub_id
            self._next_sub_id += 1
            subs.append({'id': sub_id, 'channelId': self.channels[topic].id})
            self.subscriptions[sub_id] = topic
            ids[topic] = sub_id
        self.send_json({'op': 'subscribe', 'subscriptions': subs})
        return ids

    def send_json(self, message: dict[str, Any]) -> None:
        self._send_frame(_TEXT, json.dumps(message).encode())

    def advertise(self, topic: str, encoding: str, schema_name: str) -> int:
        """Advertise a client channel (``clientPublish``); return its id."""
        channel_id = self._next_client_channel
        self._next_client_channel += 1
        self.send_json({'op': 'advertise', 'channels': [
            {'id': channel_id, 'topic': topic, 'encoding': encoding, 'schemaName': schema_name}]})
        return channel_id

    def publish(self, channel_id: int, payload: bytes) -> None:
        """Send one message on a client channel."""
        self._send_frame(_BINARY, struct.pack('<BI', MESSAGE_DATA_OPCODE, channel_id) + payload)

    def call_service(self, name: str, payload: bytes, encoding: str = 'json') -> int:
        """Call the advertised service ``name``; return the call id (its response carries it).

        Raises:
            KeyError: no such service is advertised (yet).
        """
        call_id = self._next_call_id
        self._next_call_id += 1
        enc = encoding.encode()
        self._send_frame(_BINARY, struct.pack('<BIII', SERVICE_CALL_OPCODE, self.services[name]['id'], call_id,
                                              len(enc)) + enc + payload)
        return call_id

    def wait_services(self, names: list[str], timeout_s: float | None = None) -> dict[str, dict[str, Any]]:
        """Read until every service of ``names`` is advertised; return them."""
        deadline = time.monotonic() + (self.timeout_s if timeout_s is None else timeout_s)
        while not all(n in self.services for n in names):
            self.receive(deadline)
        return {n: self.services[n] for n in names}

    def wait_channels(self, topics: list[str], timeout_s: float | None = None) -> dict[str, Channel]:
        """Read until every topic of ``topics`` is advertised; return their channels."""
        deadline = time.monotonic() + (self.timeout_s if timeout_s is None else timeout_s)
        while not all(t in self.channels for t in topics):
            self.receive(deadline)
        return {t: self.channels[t] for t in topics}

    def wait_op(self, op: str, timeout_s: float | None = None) -> dict[str, Any]:
        """Read until a JSON operation ``op`` arrives; return it."""
        deadline = time.monotonic() + (self.timeout_s if timeout_s is None else timeout_s)
        while True:
            item = self.receive(deadline)
            if isinstance(item, dict) and item.get('op') == op:
                return item

    def receive(self, deadline: float | None = None) -> dict[str, Any] | MessageData | ServiceResponse:
        """The next JSON operation or message (advertisements are also kept in :attr:`channels`).

        Raises:
            TimeoutError: nothing before ``deadline`` (monotonic seconds).
            ConnectionError: the server closed the connection.
        """
        while True:
            opcode, payload = self._read_frame(deadline)
            if opcode == _TEXT:
                message = json.loads(payload)
                if message.get('op') == 'advertise':
                    for ch in message['channels']:
                        self.channels[ch['topic']] = Channel(
                            ch['id'], ch['topic'], ch['encoding'], ch.get('schemaName', ''),
                            ch.get('schemaEncoding', ''), ch.get('schema', ''))
                elif message.get('op') == 'unadvertise':
                    gone = set(message.get('channelIds', []))
                    self.channels = {t: c for t, c in self.channels.items() if c.id not in gone}
                elif message.get('op') == 'advertiseServices':
                    self.services.update({s['name']: s for s in message['services']})
                elif message.get('op') == 'unadvertiseServices':
                    gone = set(message.get('serviceIds', []))
                    self.services = {n: s for n, s in self.services.items() if s['id'] not in gone}
                return message
            if opcode == _BINARY:
                if payload[:1] == bytes([MESSAGE_DATA_OPCODE]):
                    sub_id, log_time = struct.unpack_from('<IQ', payload, 1)
                    return MessageData(sub_id, log_time, payload[13:])
                if payload[:1] == bytes([SERVICE_RESPONSE_OPCODE]):
                    service_id, call_id, n = struct.unpack_from('<III', payload, 1)
                    return ServiceResponse(service_id, call_id, payload[13:13 + n].decode(), payload[13 + n:])
                continue  # time, ...: not used here
            if opcode == _PING:
                self._send_frame(_PONG, payload)
            elif opcode == _CLOSE:
                self.close(abrupt=True)
                raise ConnectionError('the server closed the connection')

    # ------------------------------------------------------------ framing
    def _read_more(self, deadline: float | None = None) -> None:
        if self._sock is None:
            raise ConnectionError('not connected')
        if deadline is not None:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError('timed out waiting for the Foxglove server')
            self._sock.settimeout(left)
        try:
            data = self._sock.recv(65536)
        except TimeoutError:
            raise TimeoutError('timed out waiting for the Foxglove server') from None
        if not data:
            raise ConnectionError('the server closed the connection')
        self._buf += data

    def _need(self, n: int, deadline: float | None) -> None:
        while len(self._buf) < n:
            self._read_more(deadline)

    def _read_frame(self, deadline: float | None) -> tuple[int, bytes]:
        self._need(2, deadline)
        b0, b1 = self._buf[0], self._buf[1]
        length, offset = b1 & 0x7F, 2
        if length == 126:
            self._need(4, deadline)
            length, offset = struct.unpack_from('>H', self._buf, 2)[0], 4
        elif length == 127:
            self._need(10, deadline)
            length, offset = struct.unpack_from('>Q', self._buf, 2)[0], 10
        if b1 & 0x80:
            raise ConnectionError('the server sent a masked frame')
        if not b0 & 0x80:
            raise ConnectionError('fragmented frames are not supported by this client')
        self._need(offset + length, deadline)
        payload = self._buf[offset:offset + length]
        self._buf = self._buf[offset + length:]
        return b0 & 0x0F, payload

    def _send_frame(self, opcode: int, payload: bytes, sock: socket.socket | None = None) -> None:
        sock = sock or self._sock
        if sock is None:
            raise ConnectionError('not connected')
        n = len(payload)
        if n < 126:
            header = struct.pack('>BB', 0x80 | opcode, 0x80 | n)
        elif n < 1 << 16:
            header = struct.pack('>BBH', 0x80 | opcode, 0x80 | 126, n)
        else:
            header = struct.pack('>BBQ', 0x80 | opcode, 0x80 | 127, n)
        mask = os.urandom(4)
        masked = bytes(b ^ mask[i & 3] for i, b in enumerate(payload))
        sock.sendall(header + mask + masked)


__all__ = ['Channel', 'FoxgloveClient', 'MESSAGE_DATA_OPCODE', 'MessageData', 'SERVICE_CALL_OPCODE',
           'SERVICE_RESPONSE_OPCODE', 'SUBPROTOCOL', 'ServiceResponse']

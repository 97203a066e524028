"""A serial port with a reader thread that survives unplugging (pyserial, no rclpy).

:class:`SerialLink` opens a port with ``serial.serial_for_url`` (a device
path such as ``/dev/ttyACM0`` or ``/dev/serial/by-id/...``, or any pyserial
URL), runs one daemon reader thread that hands every received chunk to a
callback, and reconnects: when the device goes away (``SerialException`` or
``OSError``, e.g. USB unplugged or the far end of a pty closed) the link
reports itself disconnected, calls ``on_disconnect`` and tries to reopen the
same path every ``reconnect_interval_s`` (a udev ``by-id`` symlink keeps the
path stable across replugs). Nothing raises into the caller after start-up.

CPU: the reader blocks in ``select`` on the port's file descriptor (plain
``read`` for pyserial URLs without one) and, after each chunk, may wait
``coalesce_s`` before reading again, so a 1 kHz stream of lines costs at
most ``1 / coalesce_s`` wake-ups per second instead of one per line, for at
most ``coalesce_s`` of added latency (both of the project's backends read
every chunk at once: ``coalesce_s`` 0); an idle link costs nothing.
``close`` wakes the reader at once through a pipe.
"""

from __future__ import annotations

import os
import select
import threading
import time
from collections.abc import Callable

import serial

from deap_driver.backends.base import BackendError


class SerialLink:
    """One serial port, one reader thread, automatic reconnection.

    ``on_data(data, received_s)`` runs in the reader thread for every chunk;
    ``on_connect()`` runs after each successful (re)open, in the thread that
    opened the port, before data is read (the amplifier backend sends its
    safe-state lines there); ``on_disconnect(reason)`` runs in the reader
    thread when the device went away.
    """

    def __init__(self, url: str, *, baudrate: int,
                 on_data: Callable[[bytes, float], None],
                 on_connect: Callable[[], None] | None = None,
                 on_disconnect: Callable[[str], None] | None = None,
                 reconnect_interval_s: float = 0.5,
                 read_timeout_s: float = 0.1,
                 write_timeout_s: float = 0.1,
                 coalesce_s: float = 0.002,
                 clock: Callable[[], float] = time.monotonic,
                 name: str = 'serial') -> None:
        if not url:
            raise ValueError('url (the serial port) must not be empty')
        if reconnect_interval_s <= 0.0:
            raise ValueError(f'reconnect_interval_s must be > 0, got {reconnect_interval_s}')
        self._url = url
        self._baudrate = baudrate
        self._on_data = on_data
        self._on_connect = on_connect
        self._on_disconnect = on_disconnect
        self._reconnect_interval_s = reconnect_interval_s
        self._read_timeout_s = read_timeout_s
        self._write_timeout_s = write_timeout_s
        if coalesce_s < 0.0:
            raise ValueError(f'coalesce_s must be >= 0, got {coalesce_s}')
        self._coalesce_s = coalesce_s
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        self._clock = clock
        self._name = name
        self._port: serial.SerialBase | None = None
        # What ``connected`` reads: set after a (re)open's bookkeeping and
        # ``on_connect``, cleared after a drop's counters and ``on_disconnect``,
        # so a reader woken by either change sees the counters that go with it.
        self._connected = False
        self._port_lock = threading.RLock()
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.connects = 0
        self.disconnects = 0
        self.bytes_in = 0
        self.bytes_out = 0
        self.write_failures = 0
        self.last_error = ''

    # ---------------------------------------------------------------- public
    @property
    def url(self) -> str:
        return self._url

    @property
    def connected(self) -> bool:
        return self._connected

    def start(self) -> None:
        """Open the port (raises :class:`BackendError` if that fails) and start reading."""
        if self._thread is not None:
            raise RuntimeError('SerialLink already started')
        if not self._try_open():
            self.close()
            raise BackendError(f'{self._name}: cannot open {self._url}: {self.last_error}')
        self._thread = threading.Thread(target=self._run, name=f'{self._name}-reader',
                                        daemon=True)
        self._thread.start()

    def write(self, data: bytes) -> bool:
        """Send ``data``; False (and counted) when disconnected or the write failed."""
        with self._port_lock:
            port = self._port
            if port is None:
                self.write_failures += 1
                return False
            try:
                port.write(data)
                port.flush()
            except (serial.SerialException, OSError) as exc:
                self.write_failures += 1
                self._drop(f'write failed: {exc}')
                return False
        self.bytes_out += len(data)
        return True

    def wait_until(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        """Block until ``predicate()`` is true (re-checked after every chunk and
        state change) or ``timeout_s`` passed; return the last value."""
        with self._cond:
            return self._cond.wait_for(predicate, timeout_s)

    def notify(self) -> None:
        """Wake :meth:`wait_until` callers (after state changed outside the reader)."""
        with self._cond:
            self._cond.notify_all()

    def close(self) -> None:
        """Stop the reader and close the port. Idempotent."""
        if self._stop.is_set():
            return
        self._stop.set()
        os.write(self._wake_w, b'x')
        with self._port_lock:
            port = self._port
            if port is not None:
                try:
                    port.cancel_read()
                except (serial.SerialException, OSError, AttributeError):
                    pass
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        with self._port_lock:
            port, self._port = self._port, None
            self._connected = False
            if port is not None:
                try:
                    port.close()
                except (serial.SerialException, OSError):
                    pass
        for fd in (self._wake_r, self._wake_w):
            os.close(fd)
        self.notify()

    # -------------------------------------------------------------- internal
    def _try_open(self) -> bool:
        try:
            port = serial.serial_for_url(
                self._url, baudrate=self._baudrate, bytesize=serial.EIGHTBITS,
                parity=serial.PARITY_NONE, stopbits=serial.STOPBITS_ONE,
                timeout=self._read_timeout_s, write_timeout=self._write_timeout_s,
                exclusive=True)
        except (serial.SerialException, OSError, ValueError) as exc:
            self.last_error = str(exc)
            return False
        with self._port_lock:
            self._port = port
            self.connects += 1
            if self._on_connect is not None:
                self._on_connect()
            self._connected = self._port is not None
        self.notify()
        return self._connected

    def _drop(self, reason: str) -> None:
        """Close the port once (the swap under the lock makes a concurrent
        reader and writer drop it once between them), count it, run
        ``on_disconnect``, and only then report the link disconnected."""
        with self._port_lock:
            port, self._port = self._port, None
        if port is None:
            return
        try:
            port.close()
        except (serial.SerialException, OSError):
            pass
        self.disconnects += 1
        self.last_error = reason
        if self._on_disconnect is not None:
            self._on_disconnect(reason)
        self._connected = False
        self.notify()

    @staticmethod
    def _fileno(port: serial.SerialBase) -> int | None:
        try:
            return port.fileno()
        except (AttributeError, serial.SerialException, OSError, ValueError):
            return None

    def _read_chunk(self, port: serial.SerialBase, fd: int | None) -> bytes:
        """Wait for data (up to the read timeout) and return what is there."""
        if fd is None:
            return port.read(max(1, port.in_waiting))
        ready, _, _ = select.select([fd, self._wake_r], [], [], self._read_timeout_s)
        if fd not in ready:
            return b''
        try:
            data = os.read(fd, 65536)
        except BlockingIOError:
            return b''
        if not data:
            raise serial.SerialException('device reports readiness to read but returned no data')
        return data

    def _run(self) -> None:
        fd: int | None = None
        current = None
        while not self._stop.is_set():
            port = self._port
            if port is None:
                if not self._try_open():
                    self._stop.wait(self._reconnect_interval_s)
                continue
            if port is not current:
                current, fd = port, self._fileno(port)
            try:
                data = self._read_chunk(port, fd)
            except (serial.SerialException, OSError, TypeError, AttributeError) as exc:
                # TypeError/AttributeError: pyserial internals after a concurrent close.
                if self._stop.is_set():
                    break
                self._drop(f'read failed: {exc}')
                continue
            if data:
                self.bytes_in += len(data)
                self._on_data(data, self._clock())
                self.notify()
                if self._coalesce_s > 0.0:
                    self._stop.wait(self._coalesce_s)

"""HV-amplifier backend for the acquisition board over a serial port (pyserial, no rclpy).

Sends ``V <mV>``, ``E 0|1`` and ``R`` lines and reads ``M``/``F``/``I`` lines
back (see `deap_driver.protocol`). It is only I/O: it sends exactly what the
driver's safety core (`deap_driver.hv_safety`) tells it, with additions that
only ever make things safer:

* on every (re)connection, and on :meth:`SerialAmplifier.close`, it sends
  ``E 0`` then ``V 0``; after a reconnection the output stays disabled
  until the driver calls ``set_enabled(True)`` again;
* :meth:`SerialAmplifier.write` refuses a value outside 0-10 V or NaN: it
  sends ``E 0``/``V 0`` and raises ``ValueError``;
* the board's state in every ``M`` line is compared with what the driver
  asked (`deap_driver.protocol.BoardStateCheck`): a faulted board is reported
  through :meth:`SerialAmplifier.take_faults` with the board's code even when
  its ``F`` line was lost; a board enabled while the driver has it disabled
  is sent ``E 0``/``V 0`` at once; that one, a board disabled while the
  driver has it enabled and a silent monitor while enabled are reported by
  :meth:`SerialAmplifier.take_state_mismatches`.

A reader thread parses the board's lines; :meth:`SerialAmplifier.read_monitor`
returns the latest reading, :meth:`SerialAmplifier.take_faults` the faults
and :meth:`SerialAmplifier.take_state_mismatches` the disagreements since the
previous call. None blocks.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from deap_common.params import param_specs, setting, validate_settings
from deap_driver.backends.base import AmplifierBackend, AmplifierMonitor, BoardFault
from deap_driver.backends.serial_link import SerialLink
from deap_driver.protocol import (
    DEFAULT_BAUDRATE,
    MAX_COMMAND_MV,
    AmplifierStreamDecoder,
    BoardState,
    BoardStateCheck,
    FaultLine,
    InfoLine,
    MonitorLine,
    format_enable_command,
    format_reset_command,
    format_voltage_command,
)


@dataclass(frozen=True)
class SerialAmplifierSettings:
    """Tunables of the serial amplifier backend (``serial.*`` parameters of ``hv_amplifier``)."""

    port: str = setting(
        '/dev/ttyACM1', 'Serial port of the amplifier link: a device path or a pyserial URL',
        read_only=True)
    baudrate: int = setting(DEFAULT_BAUDRATE, 'Baud rate (8N1, no flow control)', 'baud',
                            min=1200, max=12_000_000, read_only=True)
    use_checksum: bool = setting(
        False, 'Append *HH checksums to commands and require them on board lines',
        read_only=True)
    reconnect_interval_s: float = setting(
        0.5, 'Period of the attempts to reopen a lost port', 's', min=0.01, max=60.0,
        read_only=True)

    def __post_init__(self) -> None:
        validate_settings(self)
        if not self.port:
            raise ValueError('port must not be empty')


SERIAL_AMPLIFIER_PARAMS = param_specs(SerialAmplifierSettings)

_MAX_FAULTS = 1000


class SerialAmplifier(AmplifierBackend):
    """The ``serial`` amplifier backend (see the module docstring)."""

    def __init__(self, settings: SerialAmplifierSettings | None = None, *,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._settings = settings if settings is not None else SerialAmplifierSettings()
        s = self._settings
        self._clock = clock
        self._decoder = AmplifierStreamDecoder(require_checksum=s.use_checksum)
        self._lock = threading.Lock()
        self._monitor: AmplifierMonitor | None = None
        self._over_current = False
        self._faults: deque[BoardFault] = deque(maxlen=_MAX_FAULTS)
        self._mismatches: deque[str] = deque(maxlen=_MAX_FAULTS)
        self._check = BoardStateCheck()
        self.faults_received = 0
        self.faults_from_monitor = 0
        self.state_mismatches = 0
        self.resets_sent = 0
        self.monitor_lines = 0
        self.commands_sent = 0
        self._last_v_sig_v = 0.0
        self._enabled = False
        self._closed = False
        self._banner: str | None = None
        self._link = SerialLink(s.port, baudrate=s.baudrate, on_data=self._on_data,
                                on_connect=self._send_safe_state,
                                on_disconnect=self._on_disconnect,
                                reconnect_interval_s=s.reconnect_interval_s,
                                coalesce_s=0.0,  # fault lines must not wait
                                clock=clock, name='hv_amplifier')
        self._link.start()

    @property
    def settings(self) -> SerialAmplifierSettings:
        return self._settings

    @property
    def connected(self) -> bool:
        return self._link.connected

    @property
    def enabled(self) -> bool:
        """The enable state last sent (False after any reconnection)."""
        return self._enabled

    @property
    def last_v_sig_v(self) -> float:
        """The V_sig last sent [V]."""
        return self._last_v_sig_v

    def write(self, v_sig_v: float) -> bool:
        if not (math.isfinite(v_sig_v) and 0.0 <= v_sig_v <= MAX_COMMAND_MV / 1000.0):
            self._send_safe_state()
            raise ValueError(f'v_sig_v = {v_sig_v!r} V is outside 0-10 V; output set to 0')
        ok = self._link.write(format_voltage_command(
            v_sig_v, with_checksum=self._settings.use_checksum))
        if ok:
            self.commands_sent += 1
            self._last_v_sig_v = float(v_sig_v)
        return ok

    @property
    def board_state(self) -> BoardState | None:
        """The board's state in its latest valid ``M`` line (``None`` before the first)."""
        with self._lock:
            return self._check.board_state

    def set_enabled(self, enabled: bool) -> bool:
        ok = self._link.write(format_enable_command(bool(enabled),
                                                    with_checksum=self._settings.use_checksum))
        with self._lock:
            # what the driver wants, sent or not: the board's state is held against it
            self._check.enable_sent(bool(enabled), self._clock())
        if ok:
            self.commands_sent += 1
            self._enabled = bool(enabled)
        return ok

    def reset_board(self) -> bool:
        """Send ``R``: the board clears its latched fault (and returns to 0, disabled)."""
        ok = self._link.write(format_reset_command(with_checksum=self._settings.use_checksum))
        if ok:
            with self._lock:
                self._check.reset_sent(self._clock())
            self.commands_sent += 1
            self.resets_sent += 1
            self._enabled = False
        return ok

    def take_state_mismatches(self) -> list[str]:
        """Why the board's state disagreed with the driver's since the previous call
        (each a reason for a ``BACKEND`` fault); a silent monitor is looked for here."""
        with self._lock:
            silent = self._check.poll(self._clock())
            if silent is not None:
                self.state_mismatches += 1
                self._mismatches.append(silent.text)
            out = list(self._mismatches)
            self._mismatches.clear()
        return out

    def read_monitor(self) -> AmplifierMonitor | None:
        with self._lock:
            monitor = self._monitor
            if monitor is None:
                return None
            if self._over_current:
                monitor = monitor._replace(over_current=True)
                self._over_current = False
            return monitor

    def take_faults(self) -> list[BoardFault]:
        with self._lock:
            out = list(self._faults)
            self._faults.clear()
        return out

    @property
    def board_banner(self) -> str | None:
        """The first ``I`` line naming the firmware (``deap-board firmware X``), None before it."""
        with self._lock:
            return self._banner

    def wait_until(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        """Block until ``predicate()`` holds (re-checked after each chunk) or timeout."""
        return self._link.wait_until(predicate, timeout_s)

    def stats(self) -> dict[str, int | float | str]:
        link = self._link
        with self._lock:
            out: dict[str, int | float | str] = {
                'connected': int(link.connected),
                'connects': link.connects,
                'disconnects': link.disconnects,
                'bytes_in': link.bytes_in,
                'bytes_out': link.bytes_out,
                'write_failures': link.write_failures,
                'commands_sent': self.commands_sent,
                'monitor_lines': self.monitor_lines,
                'faults': self.faults_received,
                'faults_from_monitor': self.faults_from_monitor,
                'state_mismatches': self.state_mismatches,
                'resets_sent': self.resets_sent,
                'board_state': (self._check.board_state.wire().decode('ascii')
                                if self._check.board_state is not None else ''),
                'rejected': sum(self._decoder.rejected.values()),
                'last_error': link.last_error,
            }
            for reason, n in self._decoder.rejected.items():
                out[f'rejected_{reason.value}'] = n
        return out

    def close(self) -> None:
        """Send ``E 0`` and ``V 0`` (if connected), then release the port. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._send_safe_state()
        self._link.close()

    # -------------------------------------------------------------- internal
    def _send_safe_state(self) -> None:
        checksum = self._settings.use_checksum
        self._link.write(format_enable_command(False, with_checksum=checksum))
        self._link.write(format_voltage_command(0.0, with_checksum=checksum))
        self._enabled = False
        self._last_v_sig_v = 0.0
        with self._lock:
            self._check.safe_state_sent(self._clock())

    def _on_data(self, data: bytes, received_s: float) -> None:
        disable = False
        with self._lock:
            for item in self._decoder.feed(data):
                if isinstance(item, MonitorLine):
                    self.monitor_lines += 1
                    self._monitor = AmplifierMonitor(received_s, item.hv_v, item.current_a, False)
                    for finding in self._check.monitor(item.state, received_s):
                        if finding.kind == 'fault':
                            # a faulted board whose F line did not arrive: reported as one
                            self.faults_from_monitor += 1
                            self._faults.append(BoardFault(received_s, finding.code,
                                                           finding.text))
                            self._over_current |= finding.code == 'OC'
                            self._enabled = False
                        else:
                            self.state_mismatches += 1
                            self._mismatches.append(finding.text)
                            disable |= finding.kind == 'enabled'
                elif isinstance(item, InfoLine):
                    if self._banner is None and 'firmware' in item.text:
                        self._banner = item.text
                elif isinstance(item, FaultLine):
                    self.faults_received += 1
                    self._faults.append(BoardFault(received_s, item.code, item.text))
                    self._check.fault_line(item.code, received_s)
                    if item.over_current:
                        self._over_current = True
                    # The board zeroed and disabled its output.
                    self._enabled = False
        if disable:   # outside the lock: a failed write reconnects, which takes it
            checksum = self._settings.use_checksum
            self._link.write(format_enable_command(False, with_checksum=checksum))
            self._link.write(format_voltage_command(0.0, with_checksum=checksum))
            self._enabled = False

    def _on_disconnect(self, reason: str) -> None:
        with self._lock:
            self._decoder.reset()
            self._enabled = False

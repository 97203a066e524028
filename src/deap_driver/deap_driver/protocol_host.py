"""The host's rules of the board protocol: comparing the board's state with what the host
sent (:class:`BoardStateCheck`) and when to write ``R``, ``V`` and ``E`` (:class:`OutputSchedule`).

Pure: every call takes the time; the caller does the I/O.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from .protocol_lines import KEEPALIVE_PERIOD_S, MONITOR_TIMEOUT_S, STATE_GRACE_S, BoardState


class StateFinding(NamedTuple):
    """A disagreement between the board's state and the host's (:class:`BoardStateCheck`).

    ``kind``: ``fault`` (the board is faulted; ``code`` is its fault code),
    ``enabled`` (the board is enabled while the host has it disabled: send ``E 0``),
    ``disabled`` (the board is disabled while the host has it enabled) or
    ``silent`` (no valid ``M`` line for ``monitor_timeout_s`` while enabled).
    """

    kind: str
    code: str
    text: str


class BoardStateCheck:
    """The host's half of the board-state rule: the state of every ``M`` line
    against what the host last sent. Pure: every call takes the time.

    The host tells it what it sent (:meth:`enable_sent`, :meth:`reset_sent`,
    :meth:`safe_state_sent`) and what the board said (:meth:`fault_line`,
    :meth:`monitor`); :meth:`monitor` and :meth:`poll` return the findings.

    * A faulted board is a ``fault`` finding (with the board's code) once per
      fault: after an ``F`` line or a finding, again only after an ``R`` -- or at
      every ``M`` line while the host has it enabled. ``M`` lines received within
      ``grace_s`` after an ``R`` are not taken as faulted (the board may not have
      read the ``R`` yet).
    * An enabled board while the host has it disabled is an ``enabled``
      finding; a disabled or faulted board while the host has it enabled, a
      ``disabled`` one (or a ``fault`` one). Neither is looked for within
      ``grace_s`` of a change of the host's enable state, an ``R`` or the safe
      state of a connection; after a finding the grace starts again, so a
      lasting disagreement is found again every ``grace_s``.
    * While the host has the board enabled, no valid ``M`` line for
      ``monitor_timeout_s`` is a ``silent`` finding (once per silence).
    """

    def __init__(self, *, grace_s: float = STATE_GRACE_S,
                 monitor_timeout_s: float = MONITOR_TIMEOUT_S) -> None:
        self.grace_s = grace_s
        self.monitor_timeout_s = monitor_timeout_s
        self.wanted_enabled = False
        self.board_state: BoardState | None = None
        self._quiet_until = -math.inf        # no enabled/disabled findings before
        self._reset_until = -math.inf        # no fault findings before
        self._fault_reported = False
        self._last_monitor_s: float | None = None
        self._enabled_since_s = -math.inf
        self._silent_reported = False

    def _quiet(self, now_s: float) -> None:
        self._quiet_until = now_s + self.grace_s

    def enable_sent(self, enabled: bool, now_s: float) -> None:
        """The host sent (or tried to send) ``E 1`` / ``E 0``."""
        if enabled != self.wanted_enabled:
            self._quiet(now_s)
            if enabled:
                self._enabled_since_s = now_s
                self._silent_reported = False
        self.wanted_enabled = enabled

    def safe_state_sent(self, now_s: float) -> None:
        """The host sent ``E 0``/``V 0`` by itself (a connection): its wish is unchanged."""
        self._quiet(now_s)

    def reset_sent(self, now_s: float) -> None:
        """The host sent ``R``: the board's fault, if any, is cleared from now."""
        self._fault_reported = False
        self._reset_until = now_s + self.grace_s
        self._quiet(now_s)

    def fault_line(self, code: str, now_s: float) -> None:
        """The board sent an ``F`` line (the host reports it itself)."""
        self._fault_reported = True

    def monitor(self, state: BoardState, now_s: float) -> list[StateFinding]:
        """A valid ``M`` line with the board's ``state``: the findings it makes."""
        self.board_state = state
        self._last_monitor_s = now_s
        self._silent_reported = False
        out: list[StateFinding] = []
        quiet = now_s < self._quiet_until
        if state.faulted:
            if now_s >= self._reset_until and (not self._fault_reported
                                               or (self.wanted_enabled and not quiet)):
                self._fault_reported = True
                out.append(StateFinding('fault', state.code,
                                        f'the board reports {state.code} in its monitor line'))
                if self.wanted_enabled:
                    self._quiet(now_s)
            return out
        if quiet:
            return out
        if state.enabled and not self.wanted_enabled:
            out.append(StateFinding('enabled', '', 'the board is enabled while the host has '
                                    'it disabled (a corrupted E 0?); E 0 sent'))
            self._quiet(now_s)
        elif not state.enabled and self.wanted_enabled:
            out.append(StateFinding('disabled', '', 'the board is disabled while the host has '
                                    'it enabled (a lost E 1, a restarted board or a '
                                    'reconnection)'))
            self._quiet(now_s)
        return out

    def poll(self, now_s: float) -> StateFinding | None:
        """The ``silent`` finding, if the monitor went quiet while enabled."""
        if not self.wanted_enabled or self._silent_reported:
            return None
        since = max(self._enabled_since_s, self._last_monitor_s or -math.inf)
        if now_s - since > self.monitor_timeout_s:
            self._silent_reported = True
            return StateFinding('silent', '', f'no valid monitor line from the board for '
                                f'{now_s - since:.3f} s while enabled (timeout '
                                f'{self.monitor_timeout_s} s)')
        return None


class OutputSchedule:
    """When the host writes ``R``, ``V`` and ``E`` (the host rules). Pure: the caller
    passes the time and writes what :meth:`due` returns, in order.

    * ``V`` when the value changes, before every ``E 1`` and at least every
      ``keepalive_s`` (the board watchdog's feed, also while disabled: ``V 0``);
    * ``E`` when the enable state changes -- so ``E 1`` only when arming or
      after a reset, never as a keep-alive -- and ``E 0`` again on a forced write;
    * ``R`` first, once after each fault the safety core cleared: a latched
      fault is cleared only by a reset, so the host resets the board too.
    """

    def __init__(self, keepalive_s: float = KEEPALIVE_PERIOD_S) -> None:
        self.keepalive_s = keepalive_s
        self._value = math.nan
        self._enabled: bool | None = None
        self._write_s = -math.inf
        self._faults_reset = 0

    def due(self, value_v: float, enabled: bool, *, faulted: bool, fault_count: int,
            now_s: float, force: bool = False) -> list[tuple[str, float | bool | None]]:
        """The writes due now: ``('R', None)``, ``('V', volts)``, ``('E', enabled)``."""
        out: list[tuple[str, float | bool | None]] = []
        reset = not faulted and fault_count != self._faults_reset
        if reset:
            self._faults_reset = fault_count
            out.append(('R', None))
        output = value_v if enabled else 0.0
        # a V always goes before an E 1: an R clears the board's watchdog feed
        enabling = enabled and self._enabled is not True
        keepalive = force or reset or enabling or now_s - self._write_s > self.keepalive_s
        if keepalive or output != self._value:
            out.append(('V', output))
        if enabled != self._enabled or (force and not enabled):
            out.append(('E', enabled))
        self._value, self._enabled = output, enabled
        if keepalive:
            self._write_s = now_s
        return out

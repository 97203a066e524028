"""Property tests of the HV safety core's invariants (hypothesis), over random sequences.

Each example is a sequence of operations on one :class:`HvSafety` -- commands (valid and
not), force samples (steady, stepping, ringing), clock steps (a stall included), arm,
disarm, reset, monitor readings and live changes of the settings -- and after every
operation the invariants of docs/safety.md are checked:

* the output is never above the enforced V_sig limit, nor below 0;
* between updates it never rises faster than the slew limit, and it falls faster only
  to 0 on a fault or to a lower limit that was just set;
* a fault other than the ramped ones sets 0 (and disables the amplifier) in the same call;
* nothing is energised without an arm, or a reset that follows a fault, and a command
  received after it;
* the command and sensor watchdogs fire at the first update past their deadlines.
"""

from __future__ import annotations

import dataclasses
import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from deap_driver.hv_safety import RAMPED_FAULTS, HvSafety, HvSafetySettings

SETTINGS = HvSafetySettings()

command = st.tuples(st.just('command'), st.one_of(
    st.floats(0.0, 10.0), st.sampled_from([math.nan, math.inf, -1.0, 10.5, 1e300])))
force = st.tuples(st.just('force'), st.floats(1.0, 5.0))
advance = st.tuples(st.just('advance'), st.sampled_from([0.0, 0.0005, 0.001, 0.005, 0.02, 0.1,
                                                         0.3]))
simple = st.tuples(st.sampled_from(['arm', 'disarm', 'reset', 'over_current', 'bad_current']),
                   st.none())
current = st.tuples(st.just('current'), st.floats(0.0, 4.0e-4))
retune = st.tuples(st.just('retune'), st.tuples(
    st.sampled_from(['v_kv_max_v', 'slew_rate_v_per_s', 'command_timeout_s', 'sensor_timeout_s']),
    st.floats(0.3, 1.5)))
OPERATIONS = st.lists(st.one_of(command, force, advance, simple, current, retune,
                                st.tuples(st.just('hold'), st.integers(1, 50))),
                      min_size=1, max_size=120)


class Checked:
    """An HvSafety driven by operations, with the invariants asserted after each."""

    def __init__(self) -> None:
        self.t = 0.0
        self.core = HvSafety(SETTINGS, now_s=0.0)
        self.force_n = 3.0
        self.last_command_s: float | None = None   # the last valid command since arm/reset
        self.commanded_since_energise = False       # a valid command since the last arm/reset
        self.last_force_s: float | None = None

    # ------------------------------------------------------------ operations
    def run(self, op: str, arg) -> None:
        core = self.core
        before_out, before_faults = core.output_v, core.fault_count
        before_limit = core.settings.v_sig_limit_v
        t0 = self.t
        updated = False
        armed_live = core.armed and core.fault is None
        if op == 'command':
            if core.command(arg, self.t) is None:
                self.last_command_s = self.t
                self.commanded_since_energise = True
        elif op == 'force':
            self.force_n = arg
            core.force_sample(arg, self.t)
            self.last_force_s = self.t
        elif op == 'advance':
            self.t = round(self.t + arg, 9)
            core.update(self.t)
            updated = True
        elif op == 'hold':                          # the loop runs at 1 kHz for arg ms
            for _ in range(arg):
                self.t = round(self.t + 0.001, 9)
                core.force_sample(self.force_n, self.t)
                self.last_force_s = self.t
                if core.armed and core.fault is None and self.commanded_since_energise:
                    core.command(core.target_v or 2.0, self.t)
                    self.last_command_s = self.t
                prev = core.output_v
                core.update(self.t)
                self._check_output(prev, 0.001, before_limit, core.fault_count > before_faults)
            return self._check_common(before_out, before_faults)
        elif op == 'arm':
            ok, _ = core.arm(self.t)
            if ok and not armed_live:
                self.commanded_since_energise = False
                self.last_command_s = None
        elif op == 'disarm':
            core.disarm(self.t)
        elif op == 'reset':
            had_fault = core.fault is not None
            core.reset(self.t)
            if had_fault:
                self.commanded_since_energise = False
                self.last_command_s = None
        elif op == 'over_current':
            core.monitor(self.t, over_current=True)
        elif op == 'bad_current':
            core.monitor(self.t, current_a=math.nan)
        elif op == 'current':
            core.monitor(self.t, current_a=arg)
        elif op == 'retune':
            name, factor = arg
            spec_value = getattr(core.settings, name) * factor
            try:
                new = dataclasses.replace(core.settings, **{name: spec_value})
            except ValueError:
                return self._check_common(before_out, before_faults)
            if core.change_refusal(new) is None:
                core.reconfigure(new)
            else:                                       # refused: only looser ones, while armed
                assert core.armed or core.output_v > 0.0
                assert getattr(new, name) > getattr(core.settings, name)
        if updated:
            self._check_output(before_out, self.t - t0, before_limit,
                               core.fault_count > before_faults)
            self._check_watchdogs(armed_live)
        elif core.output_v > before_out:
            raise AssertionError(f'{op} raised the output outside an update')
        self._check_common(before_out, before_faults)

    # ------------------------------------------------------------ invariants
    def _check_output(self, before: float, dt: float, before_limit: float, faulted: bool) -> None:
        core = self.core
        out = core.output_v
        rise = out - before
        assert rise <= core.settings.slew_rate_v_per_s * dt + 1e-9, (before, out, dt)
        fall = before - out
        if fall > core.settings.slew_rate_v_per_s * dt + 1e-9:
            assert (faulted and out == 0.0) or out <= core.settings.v_sig_limit_v + 1e-12, \
                (before, out, dt)
        if rise > 0.0:
            assert core.fault is None or core.fault.code in RAMPED_FAULTS
            assert core.armed and self.commanded_since_energise, 'energised without arm/command'

    def _check_watchdogs(self, armed_live: bool) -> None:
        core = self.core
        s = core.settings
        if not armed_live:
            return
        if self.last_command_s is not None and self.t - self.last_command_s > s.command_timeout_s:
            assert core.fault is not None, 'command watchdog missed its deadline'
        if self.last_force_s is None or self.t - self.last_force_s > s.sensor_timeout_s:
            assert core.fault is not None, 'sensor watchdog missed its deadline'

    def _check_common(self, before_out: float, before_faults: int) -> None:
        core = self.core
        assert 0.0 <= core.output_v <= core.settings.v_sig_limit_v + 1e-12
        if core.fault_count > before_faults and core.fault.code not in RAMPED_FAULTS:
            assert core.output_v == 0.0 and not core.amplifier_enabled
        if core.fault is not None and core.fault.code not in RAMPED_FAULTS:
            assert core.output_v == 0.0 and not core.amplifier_enabled


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(OPERATIONS)
def test_safety_invariants_hold_for_any_sequence(operations):
    checked = Checked()
    checked.core.force_sample(3.0, 0.0)
    checked.last_force_s = 0.0
    for op, arg in operations:
        checked.run(op, arg)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.sampled_from([0.001, 0.002, 0.01]), st.floats(0.0, 10.0)),
                min_size=10, max_size=300),
       st.sampled_from([0.05, 0.2, 0.5]))
def test_the_command_watchdog_fires_within_one_update_of_its_deadline(steps, timeout_s):
    core = HvSafety(HvSafetySettings(command_timeout_s=timeout_s, sensor_timeout_s=1.0), now_s=0.0)
    core.force_sample(3.0, 0.0)
    assert core.arm(0.0)[0]
    t = 0.0
    core.command(1.0, t)
    for dt, _value in steps:                       # the controller has gone: updates only
        t = round(t + dt, 9)
        core.force_sample(3.0, t)
        core.update(t)
        if t > timeout_s:
            assert core.fault is not None and core.fault_time_s <= t
            assert core.fault_time_s - timeout_s <= dt + 1e-9
            break

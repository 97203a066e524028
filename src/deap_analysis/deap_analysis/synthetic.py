"""Synthetic bench runs with known answers, written as real bags (tests, benchmarks, demos).

The force follows a linear closed-loop response to the set-point staircase, by
superposition of the unit step response ``s(t)`` of a first-order (time constant τ) or
second-order (damping ζ, natural frequency ω_n) system, so every metric has a closed
form. The voltage comes from a toy pre-stretched actuator, ``F = F0 - k V²`` (force falls
as the voltage rises, §4), and the command from the amplifier line of Eq. 12,
``V_kv = C10 V_sig + C11``. This is a stand-in for ``deap_sim``, not a model of the film.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from deap_bag.schemas import BENCH_TOPICS, bench_typestore
from deap_bag.writer import BagWriter

#: Amplifier gain and offset of Eq. 12 (§4: C10 ≈ 1071, C11 ≈ 210 V).
C10 = 1071.0
C11_V = 210.0
#: Toy actuator: force at zero voltage [N] and the V² coefficient [N/V²] (F(7.5 kV) = 1.5 N).
F0_N = 4.5
K_N_PER_V2 = 3.0 / 7500.0 ** 2


def unit_step_response(t_s: np.ndarray, *, kind: str = 'second_order', zeta: float = 0.3,
                       wn_rad_s: float = 2 * math.pi * 2.0, tau_s: float = 0.1) -> np.ndarray:
    """Unit step response at ``t_s`` (0 for t < 0).

    ``kind='first_order'``: ``1 - exp(-t/τ)``; ``kind='second_order'``: the standard
    response of ``ω_n² / (s² + 2ζω_n s + ω_n²)`` for any ζ > 0.
    """
    t = np.asarray(t_s, dtype=float)
    tp = np.clip(t, 0.0, None)
    if kind == 'first_order':
        if not tau_s > 0:
            raise ValueError(f'tau_s must be positive, got {tau_s}')
        y = 1.0 - np.exp(-tp / tau_s)
    elif kind == 'second_order':
        if not (zeta > 0 and wn_rad_s > 0):
            raise ValueError(f'zeta and wn_rad_s must be positive, got {zeta}, {wn_rad_s}')
        if zeta < 1:
            wd = wn_rad_s * math.sqrt(1 - zeta ** 2)
            y = 1 - np.exp(-zeta * wn_rad_s * tp) * (np.cos(wd * tp)
                                                  + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * tp))
        elif zeta == 1:
            y = 1 - np.exp(-wn_rad_s * tp) * (1 + wn_rad_s * tp)
        else:
            r = math.sqrt(zeta ** 2 - 1)
            s1, s2 = -wn_rad_s * (zeta - r), -wn_rad_s * (zeta + r)
            y = 1 + (s2 * np.exp(s1 * tp) - s1 * np.exp(s2 * tp)) / (s1 - s2)
    else:
        raise ValueError(f"kind must be 'first_order' or 'second_order', got {kind!r}")
    return np.where(t >= 0, y, 0.0)


def staircase_response(t_s: np.ndarray, initial_n: float, steps: Sequence[tuple[float, float]],
                       **response: Any) -> tuple[np.ndarray, np.ndarray]:
    """(set point, force) at ``t_s`` for a staircase ``[(t_step_s, new_value_n), ...]``."""
    t = np.asarray(t_s, dtype=float)
    sp = np.full_like(t, float(initial_n))
    force = np.full_like(t, float(initial_n))
    level = float(initial_n)
    for t_k, value in sorted(steps):
        sp[t >= t_k] = value
        force += (value - level) * unit_step_response(t - t_k, **response)
        level = value
    return sp, force


def voltage_for_force(force_n: np.ndarray) -> np.ndarray:
    """High voltage of the toy actuator that gives ``force_n`` [V]."""
    return np.sqrt(np.clip((F0_N - np.asarray(force_n, dtype=float)) / K_N_PER_V2, 0.0, None))


def toy_force_model(voltage_v: Any) -> Any:
    """Force of the toy actuator at ``voltage_v``: ``F0 - k V²`` [N]."""
    return F0_N - K_N_PER_V2 * np.asarray(voltage_v, dtype=float) ** 2


class _BenchMessages:
    """CDR bytes of the bench's messages, built with the bench's typestore (for the writers below)."""

    def __init__(self) -> None:
        store = bench_typestore()
        self._types, self._serialize = store.types, store.serialize_cdr
        self.topics = {role: spec.topic for role, spec in BENCH_TOPICS.items()}

    def _cdr(self, typename: str, **fields: Any) -> bytes:
        msgtype = self._types[typename]
        return self._serialize(msgtype(**fields), msgtype.__msgtype__)

    def header(self, ns: int, frame_id: str) -> Any:
        time_type, header_type = self._types['builtin_interfaces/msg/Time'], self._types['std_msgs/msg/Header']
        return header_type(stamp=time_type(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000),
                           frame_id=frame_id)

    def float64(self, value: float) -> bytes:
        return self._cdr('std_msgs/msg/Float64', data=float(value))

    def wrench(self, ns: int, force_y_n: float) -> bytes:
        vec3, wrench = self._types['geometry_msgs/msg/Vector3'], self._types['geometry_msgs/msg/Wrench']
        zero = vec3(x=0.0, y=0.0, z=0.0)
        return self._cdr('geometry_msgs/msg/WrenchStamped', header=self.header(ns, 'load_cell'),
                         wrench=wrench(force=vec3(x=0.0, y=float(force_y_n), z=0.0), torque=zero))

    def actuator_state(self, ns: int, voltage_v: float, force_n: float, *, breakdown: bool = False,
                       **fields: float) -> bytes:
        """``deap_msgs/ActuatorState``; ``load_cell_force_n`` not given is ``force_n`` (no clamp
        mode: the load cell senses the film's force), the other fields not given are NaN."""
        values = {name: fields.get(name, math.nan) for name in (
            'electrostatic_force_n', 'thickness_m', 'stretch_x', 'stretch_y',
            'electric_field_v_per_m', 'maxwell_pressure_pa')}
        values['load_cell_force_n'] = float(fields.get('load_cell_force_n', force_n))
        return self._cdr('deap_msgs/msg/ActuatorState', header=self.header(ns, 'film'),
                         voltage_v=float(voltage_v), force_n=float(force_n), breakdown=bool(breakdown),
                         **values)

    def controller_state(self, ns: int, **fields: Any) -> bytes:
        return self._cdr('deap_msgs/msg/ControllerState', header=self.header(ns, 'load_cell'), **fields)


def write_run(
    path: Path | str,
    *,
    t_s: np.ndarray,
    setpoint_n: np.ndarray | None,
    force_n: np.ndarray,
    voltage_v: np.ndarray,
    controller_type: str = 'pid',
    config: Mapping[str, Any] | None = None,
    start_ns: int = 1_700_000_000_000_000_000,
    include_actuator: bool = True,
    flush_interval_s: float = 0.05,
    fsync: bool = False,
) -> Path:
    """Write arrays sampled at ``t_s`` as a bag with the bench's topics and types."""
    msgs = _BenchMessages()
    top = msgs.topics
    command_v = (np.asarray(voltage_v) - C11_V) / C10
    cfg = dict(config or {'controller': {'type': controller_type}, 'source': 'synthetic'})
    with BagWriter(path, config=cfg, flush_interval_s=flush_interval_s, fsync=fsync) as w:
        w.add_topic(top['wrench'], 'geometry_msgs/msg/WrenchStamped')
        w.add_topic(top['command'], 'std_msgs/msg/Float64')
        w.add_topic(top['hv_voltage'], 'std_msgs/msg/Float64')
        if setpoint_n is not None:
            w.add_topic(top['setpoint'], 'std_msgs/msg/Float64')
            w.add_topic(top['controller_state'], 'deap_msgs/msg/ControllerState')
        if include_actuator:
            w.add_topic(top['actuator_state'], 'deap_msgs/msg/ActuatorState')
        for i, t in enumerate(np.asarray(t_s, dtype=float)):
            ns = start_ns + int(round(t * 1e9))
            f, v, c = float(force_n[i]), float(voltage_v[i]), float(command_v[i])
            if setpoint_n is not None:
                w.write(top['setpoint'], msgs.float64(setpoint_n[i]), ns)
            w.write(top['wrench'], msgs.wrench(ns, f), ns + 10_000)
            if setpoint_n is not None:
                sp = float(setpoint_n[i])
                w.write(top['controller_state'], msgs.controller_state(
                    ns, controller_type=controller_type,
                    setpoint_n=sp, measured_force_n=f, error_n=sp - f, p_term_v=0.0, i_term_v=c,
                    d_term_v=0.0, gain_factor=1.0, raw_gain_factor=math.nan,
                    thickness_estimate_m=math.nan, electrostatic_force_estimate_n=math.nan, command_v=c,
                    saturated=False, fault=False, fault_reason='', actuator_live=True,
                    actuator_reason='', applied_v_sig_v=c), ns + 20_000)
            w.write(top['command'], msgs.float64(c), ns + 30_000)
            w.write(top['hv_voltage'], msgs.float64(v), ns + 40_000)
            if include_actuator:
                w.write(top['actuator_state'], msgs.actuator_state(
                    ns, v, f, electrostatic_force_n=F0_N - f, thickness_m=21.7e-6, stretch_x=5.0,
                    stretch_y=4.6, electric_field_v_per_m=v / 21.7e-6, maxwell_pressure_pa=0.0),
                    ns + 50_000)
    return Path(path)


def write_staircase_run(
    path: Path | str,
    *,
    duration_s: float = 10.0,
    rate_hz: float = 1000.0,
    initial_n: float = 4.0,
    steps: Sequence[tuple[float, float]] = ((1.0, 3.5), (4.0, 3.0), (7.0, 3.5)),
    noise_n: float = 0.0,
    seed: int = 0,
    controller_type: str = 'pid',
    include_actuator: bool = True,
    **response: Any,
) -> Path:
    """A closed-loop staircase run (Figs. 8-11 in miniature); ``response`` as for
    :func:`unit_step_response`."""
    if not (duration_s > 0 and rate_hz > 0):
        raise ValueError(f'duration_s and rate_hz must be positive, got {duration_s}, {rate_hz}')
    t = np.arange(int(round(duration_s * rate_hz))) / rate_hz
    sp, force = staircase_response(t, initial_n, steps, **response)
    if noise_n:
        force = force + np.random.default_rng(seed).normal(0.0, noise_n, size=t.shape)
    return write_run(path, t_s=t, setpoint_n=sp, force_n=force, voltage_v=voltage_for_force(force),
                     controller_type=controller_type, include_actuator=include_actuator)


def write_ramp_run(
    path: Path | str,
    *,
    duration_s: float = 120.0,
    rate_hz: float = 100.0,
    v_max_v: float = 7500.0,
    noise_n: float = 0.0,
    seed: int = 0,
) -> Path:
    """An open-loop voltage ramp 0 → ``v_max_v`` (§5.2) of the toy actuator."""
    t = np.arange(int(round(duration_s * rate_hz))) / rate_hz
    v = v_max_v * t / duration_s
    force = toy_force_model(v)
    if noise_n:
        force = force + np.random.default_rng(seed).normal(0.0, noise_n, size=t.shape)
    return write_run(path, t_s=t, setpoint_n=None, force_n=force, voltage_v=v,
                     controller_type='open_loop',
                     config={'experiment': 'open_loop_ramp', 'v_max_v': v_max_v})


def write_bench_run(
    path: Path | str,
    *,
    t_s: np.ndarray,
    setpoint_n: np.ndarray,
    measured_force_n: np.ndarray,
    true_force_n: np.ndarray,
    voltage_v: np.ndarray,
    true_decimation: int = 10,
    controller_type: str = 'pid',
    start_ns: int = 1_700_000_000_000_000_000,
    load_cell_force_n: np.ndarray | None = None,
) -> Path:
    """A bag like the simulated bench's: the load cell's noisy force on ``/load_cell/wrench`` at
    every sample, the plant's true forces on ``/sim/actuator_state`` every ``true_decimation``
    samples (the plant node's ``state_decimation``; ``force_n`` the film's, ``true_force_n``,
    ``load_cell_force_n`` the load cell's before noise, default the film's), with header stamps
    at the samples, set point and HV monitor.

    For tests that analyse the same run on both forces (e.g. arrays from
    ``deap_sim.closed_loop.simulate``: ``raw_force_n``, ``force_n`` and ``load_cell_force_n``).
    """
    if isinstance(true_decimation, bool) or not isinstance(true_decimation, int) or true_decimation < 1:
        raise ValueError(f'true_decimation must be an integer >= 1, got {true_decimation!r}')
    msgs = _BenchMessages()
    top = msgs.topics
    cfg = {'controller': {'type': controller_type}, 'source': 'synthetic bench'}
    with BagWriter(path, config=cfg, flush_interval_s=0.5, fsync=False) as w:
        for role, msgtype in (('wrench', 'geometry_msgs/msg/WrenchStamped'), ('setpoint', 'std_msgs/msg/Float64'),
                              ('hv_voltage', 'std_msgs/msg/Float64'),
                              ('actuator_state', 'deap_msgs/msg/ActuatorState')):
            w.add_topic(top[role], msgtype)
        last_sp = math.nan
        for i, t in enumerate(np.asarray(t_s, dtype=float)):
            ns = start_ns + int(round(t * 1e9))
            sp = float(setpoint_n[i])
            if sp != last_sp:
                w.write(top['setpoint'], msgs.float64(sp), ns)
                last_sp = sp
            w.write(top['wrench'], msgs.wrench(ns, measured_force_n[i]), ns + 10_000)
            if i % true_decimation == 0:
                v, f = float(voltage_v[i]), float(true_force_n[i])
                lc = f if load_cell_force_n is None else float(load_cell_force_n[i])
                w.write(top['hv_voltage'], msgs.float64(v), ns + 40_000)
                w.write(top['actuator_state'], msgs.actuator_state(ns, v, f, load_cell_force_n=lc), ns + 50_000)
    return Path(path)


def simulated_voltage_ramp(params: Any = None, *, v_sig_to_v: float = 8.0, duration_s: float = 47.0,
                           lead_s: float = 1.0, seed: int = 0, dt_s: float = 1e-3) -> dict[str, np.ndarray]:
    """The open-loop ramp of the demo (V_sig 0 -> ``v_sig_to_v`` over ``duration_s``) on the
    simulated plant (``deap_sim.plant.Plant``, offline, no ROS), stopped at breakdown.

    Returns arrays at every step: ``t_s``, ``command_v`` (V_sig), ``voltage_v`` (the plant's
    high voltage), ``measured_force_n`` (bridge / C2, what the load-cell driver publishes),
    ``true_force_n`` (the film's force) and ``breakdown`` (bool). The amplifier is enabled
    with V_sig = 0 for ``lead_s`` first.
    """
    from deap_model import DEFAULT_PARAMETERS
    from deap_sim.plant import Plant

    params = DEFAULT_PARAMETERS if params is None else params
    plant = Plant(params, seed=seed, dt_s=dt_s)
    c2 = params.load_cell_sensitivity_v_per_n
    n = int(round((lead_s + duration_s) / dt_s))
    out = {k: np.empty(n) for k in ('t_s', 'command_v', 'voltage_v', 'measured_force_n', 'true_force_n')}
    broken = np.zeros(n, dtype=bool)
    for i in range(n):
        t = (i + 1) * dt_s
        u = v_sig_to_v * min(max(t - lead_s, 0.0) / duration_s, 1.0)
        bridge = plant.step(u, True)
        s = plant.state
        out['t_s'][i], out['command_v'][i], out['voltage_v'][i] = t, u, s.voltage_v
        out['measured_force_n'][i], out['true_force_n'][i] = bridge / c2, s.force_n
        broken[i] = s.breakdown
        if s.breakdown:  # a little after the breakdown, as a recording would
            n = min(n, i + 200)
        if i + 1 >= n:
            break
    out = {k: v[:n] for k, v in out.items()}
    out['breakdown'] = broken[:n]
    return out


def write_voltage_ramp_run(path: Path | str, ramp: Mapping[str, np.ndarray], *, monitor_decimation: int = 10,
                           include_command: bool = True, include_actuator: bool = True,
                           start_ns: int = 1_700_000_000_000_000_000) -> Path:
    """Write :func:`simulated_voltage_ramp` arrays as the bench would record them: the force on
    ``/load_cell/wrench`` at every sample; the HV monitor, the command and ``/sim/actuator_state``
    every ``monitor_decimation`` samples."""
    msgs = _BenchMessages()
    top = msgs.topics
    cfg = {'experiment': 'open_loop_ramp', 'source': 'simulated plant (offline)'}
    with BagWriter(path, config=cfg, flush_interval_s=0.5, fsync=False) as w:
        w.add_topic(top['wrench'], 'geometry_msgs/msg/WrenchStamped')
        w.add_topic(top['hv_voltage'], 'std_msgs/msg/Float64')
        if include_command:
            w.add_topic(top['command'], 'std_msgs/msg/Float64')
        if include_actuator:
            w.add_topic(top['actuator_state'], 'deap_msgs/msg/ActuatorState')
        for i, t in enumerate(np.asarray(ramp['t_s'], dtype=float)):
            ns = start_ns + int(round(t * 1e9))
            w.write(top['wrench'], msgs.wrench(ns, ramp['measured_force_n'][i]), ns)
            if i % monitor_decimation == 0:
                if include_command:
                    w.write(top['command'], msgs.float64(ramp['command_v'][i]), ns + 10_000)
                w.write(top['hv_voltage'], msgs.float64(ramp['voltage_v'][i]), ns + 20_000)
                if include_actuator:
                    w.write(top['actuator_state'], msgs.actuator_state(
                        ns, ramp['voltage_v'][i], ramp['true_force_n'][i],
                        breakdown=bool(ramp['breakdown'][i])), ns + 30_000)
    return Path(path)

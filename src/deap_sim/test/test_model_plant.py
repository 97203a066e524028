"""The stepped Plant: Fig. 7 open-loop ramp, breakdown, creep drift, sensor, ground truth, speed."""

import dataclasses
import math
import statistics
import time
from pathlib import Path

import pytest

from deap_model import (
    DEFAULT_PARAMETERS,
    breakdown_voltage_v,
    pretension_force_n,
    static_force_n,
    thickness_m,
    v_sig_for_voltage,
    voltage_for_force_v,
)
from deap_sim.plant import Plant, PlantState

P = DEFAULT_PARAMETERS
C2 = 3e-3 / 22.24
MSG = Path(__file__).resolve().parents[3] / 'src' / 'deap_msgs' / 'msg' / 'ActuatorState.msg'
QUIET = P.replace(load_cell_noise_rms_v=0.0, electrostatic_creep_fraction=0.0)


def hold(plant, v_sig, enabled, seconds, dt=1e-3):
    out = None
    for _ in range(round(seconds / dt)):
        out = plant.step(v_sig, enabled, dt)
    return out


def test_at_rest_reads_the_pretension():
    plant = Plant(P)
    s = plant.state
    assert s.voltage_v == 0.0 and not s.breakdown and not s.over_current
    assert s.force_n == pytest.approx(pretension_force_n(P))
    assert s.thickness_m == pytest.approx(0.5e-3 / 23)
    assert (s.stretch_x, s.stretch_y) == (5.0, 4.6)
    reading = hold(plant, 0.0, False, 0.1)
    assert reading == pytest.approx(C2 * pretension_force_n(P), abs=5 * 9e-7)


def test_disabled_amplifier_never_energises_the_film():
    plant = Plant(P)
    hold(plant, 5.0, False, 1.0)
    assert plant.state.voltage_v == 0.0
    assert plant.state.electrostatic_force_n == 0.0
    assert not plant.state.amplifier_enabled


def test_enabled_at_zero_input_gives_the_offset():
    plant = Plant(P)
    hold(plant, 0.0, True, 0.5)
    assert plant.state.voltage_v == pytest.approx(210.0)
    assert plant.state.amplifier_enabled


def test_first_step_is_slew_limited():
    plant = Plant(P)
    plant.step(6.0, True)
    assert plant.state.voltage_v == pytest.approx(20.0)  # 20 kV/s * 1 ms


@pytest.fixture(scope='module')
def ramp():
    """Sec. 5.2 / Fig. 7: V_kv ramps from 210 V at 60.75 V/s, reaching 7.5 kV after 2 minutes."""
    plant = Plant(P, seed=1)
    rate = (7500.0 - 210.0) / 1071.0 / 120.0  # V_sig per second
    at_7kv = []
    n = 0
    while not plant.breakdown and n < 150_000:
        n += 1
        reading = plant.step(rate * n * 1e-3, True)
        if 6990.0 <= plant.state.voltage_v <= 7010.0:
            at_7kv.append((reading, plant.state))
    return plant, at_7kv


def test_fig7_open_loop_ramp_reads_about_2_7_n_at_7_kv(ramp):
    _, at_7kv = ramp
    measured = statistics.fmean(r / C2 for r, _ in at_7kv)
    assert 2.6 < measured < 2.75
    # the ramp reads a little below the static model: viscoelastic accommodation (Sec. 5.2)
    state = at_7kv[len(at_7kv) // 2][1]
    assert 0.0 < static_force_n(state.voltage_v, P) - state.force_n < 0.1


def test_ramp_breaks_down_near_7_5_kv_after_about_2_minutes(ramp):
    plant, _ = ramp
    assert plant.breakdown
    assert 7.4e3 < plant.breakdown_event_voltage_v < 7.6e3
    assert plant.breakdown_event_voltage_v == pytest.approx(breakdown_voltage_v(P), abs=1.0)
    assert 115.0 < plant.time_s < 125.0


def test_breakdown_is_latched_until_reset():
    plant = Plant(P)
    hold(plant, 9.0, True, 1.0)  # 9849 V target: through breakdown
    s = plant.state
    assert s.breakdown and s.over_current
    assert s.voltage_v == 0.0 and s.electrostatic_force_n == 0.0 and s.electric_field_v_per_m == 0.0
    residual = 0.25 * pretension_force_n(P)
    assert s.force_n == pytest.approx(residual)
    for v_sig, enabled in ((0.0, True), (5.0, True), (0.0, False)):
        hold(plant, v_sig, enabled, 0.2)
        assert plant.state.breakdown and plant.state.force_n == pytest.approx(residual)
        assert plant.state.voltage_v == 0.0
    plant.reset()
    s = plant.state
    assert not s.breakdown and not s.over_current and s.time_s == 0.0
    assert s.force_n == pytest.approx(pretension_force_n(P))
    assert math.isnan(plant.breakdown_event_voltage_v)


def test_pull_in_breaks_the_film_down_too():
    plant = Plant(P.replace(bulk_to_shear_ratio=100.0))  # pull-in near 4 kV
    hold(plant, 6.0, True, 1.0)
    assert plant.breakdown
    assert plant.breakdown_event_voltage_v < 4.5e3


def test_constant_voltage_force_drifts_down_toward_long_term_value():
    plant = Plant(P.replace(load_cell_noise_rms_v=0.0))
    dt = 0.01
    v_sig = v_sig_for_voltage(6000.0, P)
    hold(plant, v_sig, True, 1.0, dt)  # amplifier settled
    forces = []
    for _ in range(60_000):  # 600 s
        plant.step(v_sig, True, dt)
        forces.append(plant.state.force_n)
    f_es = plant.state.electrostatic_force_n
    assert all(b <= a + 1e-12 for a, b in zip(forces, forces[1:]))
    assert forces[0] - forces[-1] > 0.02  # visible drift the controller must compensate (Fig. 11)
    # toward F_mech - (1 + kappa) F_es
    assert forces[-1] == pytest.approx(pretension_force_n(P) - 1.04 * f_es, abs=0.002)


def test_settled_plant_agrees_with_static_model():
    plant = Plant(QUIET)
    for v in (1000.0, 4000.0, 7000.0):
        hold(plant, v_sig_for_voltage(v, QUIET), True, 1.0)
        s = plant.state
        assert s.voltage_v == pytest.approx(v, rel=1e-9)
        assert s.thickness_m == pytest.approx(thickness_m(v, QUIET), rel=1e-12)
        assert s.force_n == pytest.approx(static_force_n(v, QUIET), rel=1e-9)
        assert s.electric_field_v_per_m == pytest.approx(v / s.thickness_m, rel=1e-12)
        assert s.maxwell_pressure_pa == pytest.approx(4.7 * 8.8541878188e-12 * (v / s.thickness_m) ** 2, rel=1e-9)


def test_set_point_2_5_n_is_held_without_breakdown():
    plant = Plant(QUIET)
    v = voltage_for_force_v(2.5, QUIET)
    hold(plant, v_sig_for_voltage(v, QUIET), True, 2.0)
    assert not plant.breakdown
    assert plant.state.force_n == pytest.approx(2.5, abs=1e-6)


def test_sensor_noise_and_quantisation():
    plant = Plant(P.replace(electrostatic_creep_fraction=0.0), seed=5)
    readings = [plant.step(0.0, False) for _ in range(20_000)]
    assert statistics.stdev(readings) == pytest.approx(9e-7, rel=0.03)
    assert statistics.fmean(readings) == pytest.approx(C2 * pretension_force_n(P), abs=3e-8)
    lsb = 0.0390625 / 2 ** 24
    assert all(abs(r / lsb - round(r / lsb)) < 1e-6 for r in readings[:100])


def test_seeded_runs_repeat_and_reset_reseeds():
    a, b = Plant(P, seed=3), Plant(P, seed=3)
    run_a = [a.step(2.0, True) for _ in range(200)]
    assert run_a == [b.step(2.0, True) for _ in range(200)]
    a.reset()
    assert [a.step(2.0, True) for _ in range(200)] == run_a
    a.reset(seed=4)
    assert [a.step(2.0, True) for _ in range(200)] != run_a


def test_state_matches_actuator_state_message():
    fields = []
    for line in MSG.read_text(encoding='utf-8').splitlines():
        line = line.split('#', 1)[0].strip()
        if line:
            type_, name = line.split()[:2]
            if name != 'header':
                fields.append(name)
    assert fields  # the message was parsed
    names = {f.name for f in dataclasses.fields(PlantState)}
    assert set(fields) <= names


def test_variable_dt_and_errors():
    plant = Plant(P)
    plant.step(1.0, True, 0.002)
    assert plant.time_s == pytest.approx(0.002)
    for dt in (0.0, -1e-3, math.nan, math.inf):
        with pytest.raises(ValueError, match='dt_s'):
            plant.step(1.0, True, dt)
    with pytest.raises(ValueError, match='v_sig_v'):
        plant.step(math.nan, True)
    with pytest.raises(ValueError, match='dt_s'):
        Plant(P, dt_s=0.0)
    with pytest.raises(ValueError, match='params'):
        Plant({'layers': 2})


def test_step_is_fast():
    plant = Plant(P)
    n = 20_000
    start = time.perf_counter()
    for _ in range(n):
        plant.step(3.0, True)
    per_step = (time.perf_counter() - start) / n
    assert per_step < 30e-6  # budget 20 µs; measured ~3 µs on CPython 3.11


def test_plant_thickness_converges_in_one_step_on_a_voltage_jump():
    """Newton from the last z runs until converged: a jump to 4 kV on the spreading strip (5.5 % thinner)."""
    params = P.replace(electrode_spread_modulus_pa=28e6, electrode_width_m=0.00772, load_cell_noise_rms_v=0.0,
                       electrostatic_creep_fraction=0.0, amplifier_tau_s=0.0, amplifier_slew_v_per_s=1e9)
    plant = Plant(params)
    plant.step(v_sig_for_voltage(4000.0, params), True)
    s = plant.state
    assert s.voltage_v == pytest.approx(4000.0, rel=1e-9)
    assert s.thickness_m == pytest.approx(thickness_m(4000.0, params), rel=1e-12)
    assert s.force_n == pytest.approx(static_force_n(4000.0, params), rel=1e-9)

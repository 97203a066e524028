"""Model against measurement for the open-loop voltage ramp (§5.2, Fig. 7).

§5.2 ramps the voltage until breakdown (about 7.5 kV after 2 minutes) and compares the
measured force with the model of Eqs. 2-6: "the mean square error obtained is only
10.5 mN. The maximum absolute error of the developed model is 26.7 mN, approximately 1 %
of the experimental value", the maximum being near 7 kV. A mean *square* error in mN is
dimensionally a root-mean-square error, so both are reported: ``mse_n2`` [N²] and
``rmse_n`` [N] (the number to set beside the paper's 10.5 mN), with the maximum absolute
error [N], that error relative to the measured force at the same sample (the paper's
"≈ 1 %"), and the voltage where it occurs.

The model is any callable ``F(V)`` mapping high voltage [V] to force [N] (e.g. built
from ``deap_model``); it is called once on the whole voltage array and, if it only
takes scalars, once per sample.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from .loader import RunData

ForceModel = Callable[[Any], Any]


@dataclass(frozen=True)
class OpenLoopError:
    """Model-vs-measurement error over a voltage ramp."""

    samples: int
    mse_n2: float  #: mean of (measured - model)² [N²]
    rmse_n: float  #: √mse [N] (the paper's "mean square error 10.5 mN")
    mean_error_n: float  #: mean of (measured - model) [N] (bias)
    max_abs_error_n: float  #: largest |measured - model| [N]
    max_abs_error_rel: float  #: that error / |measured| at the same sample [-]
    voltage_at_max_error_v: float  #: where it occurs [V]

    def to_dict(self) -> dict[str, Any]:
        return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in asdict(self).items()}


def evaluate_model(model: ForceModel, voltage_v: np.ndarray) -> np.ndarray:
    """``model`` on every voltage: vectorised if it accepts an array, else per sample."""
    voltage_v = np.asarray(voltage_v, dtype=float)
    try:
        out = np.asarray(model(voltage_v), dtype=float)
        if out.shape == voltage_v.shape:
            return out
    except (TypeError, ValueError):
        pass
    return np.array([float(model(float(v))) for v in voltage_v], dtype=float)


def open_loop_error(
    voltage_v: np.ndarray,
    force_n: np.ndarray,
    model: ForceModel,
    *,
    valid: np.ndarray | None = None,
) -> OpenLoopError:
    """Error of ``model`` against measured ``force_n`` at the applied ``voltage_v``.

    Args:
        voltage_v: High voltage at each force sample [V].
        force_n: Measured force [N].
        model: ``F(V)`` [V -> N].
        valid: Optional mask of samples to use (e.g. before breakdown).

    Raises:
        ValueError: Arrays of different shapes, or no finite sample left.
    """
    v = np.asarray(voltage_v, dtype=float)
    f = np.asarray(force_n, dtype=float)
    if v.shape != f.shape or v.ndim != 1:
        raise ValueError(f'voltage_v and force_n must be 1-D of equal length, got {v.shape} and {f.shape}')
    keep = np.isfinite(v) & np.isfinite(f)
    if valid is not None:
        valid = np.asarray(valid, dtype=bool)
        if valid.shape != v.shape:
            raise ValueError(f'valid must have the shape of voltage_v {v.shape}, got {valid.shape}')
        keep &= valid
    if not keep.any():
        raise ValueError('no finite (voltage, force) sample to compare')
    v, f = v[keep], f[keep]
    model_n = evaluate_model(model, v)
    err = f - model_n
    ok = np.isfinite(err)
    if not ok.any():
        raise ValueError('the model returned no finite force for the measured voltages')
    v, f, err = v[ok], f[ok], err[ok]
    k = int(np.argmax(np.abs(err)))
    mse = float(np.mean(err ** 2))
    return OpenLoopError(
        samples=int(len(err)),
        mse_n2=mse,
        rmse_n=math.sqrt(mse),
        mean_error_n=float(np.mean(err)),
        max_abs_error_n=float(abs(err[k])),
        max_abs_error_rel=float(abs(err[k]) / abs(f[k])) if f[k] != 0 else math.inf,
        voltage_at_max_error_v=float(v[k]),
    )


def ramp_samples(run: RunData, *, until_breakdown: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """(high voltage, measured force) at each force sample of an open-loop run.

    The HV monitor is interpolated onto the force sample times. With ``until_breakdown``
    the samples stop at the highest voltage reached (the ramp ends at breakdown) or, in
    simulation, where ``/sim/actuator_state`` first reports ``breakdown``.

    Raises:
        ValueError: The run has no force or no HV-monitor samples.
    """
    if len(run.force) == 0 or len(run.hv_voltage) == 0:
        raise ValueError(f'run {run.path} needs /load_cell/wrench and /hv_amplifier/voltage samples')
    t = run.force.t_s
    v = np.interp(t, run.hv_voltage.t_s, run.hv_voltage['voltage_v'], left=np.nan, right=np.nan)
    f = np.asarray(run.force['force_n'], dtype=float)
    if until_breakdown:
        end = t[-1]
        if np.isfinite(v).any():
            end = min(end, run.hv_voltage.t_s[int(np.nanargmax(run.hv_voltage['voltage_v']))])
        bd = run.actuator.columns.get('breakdown')
        if bd is not None and bd.any():
            end = min(end, run.actuator.t_s[int(np.argmax(bd))])
        keep = t <= end
        v, f = v[keep], f[keep]
    return v, f

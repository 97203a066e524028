"""Figures like the paper's Figs. 7-11, as PNG files (matplotlib, Agg, no pyplot state).

* :func:`figure_run`: force and set point against time (Figs. 8, 9) above the applied
  voltage against time (Figs. 10, 11).
* :func:`figure_comparison`: two runs (PID and nonlinear) side by side, same axes.
* :func:`figure_force_vs_voltage`: force against voltage, measured and model (Fig. 7).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .loader import RunData
from .open_loop import ForceModel, evaluate_model


def _new_figure(rows: int, cols: int, *, width_in: float, height_in: float,
                sharex: bool | str = False, sharey: bool | str = False) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=(width_in, height_in), layout='constrained')
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, sharex=sharex, sharey=sharey, squeeze=False)
    return fig, axes


def save_png(fig: Figure, path: Path | str, dpi: int = 120) -> Path:
    """Write ``fig`` as PNG (creating the folder) and return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format='png', dpi=dpi)
    return path


def plot_force(ax: Axes, run: RunData, title: str | None = None) -> None:
    """Measured force and set point against time [N vs s] (Figs. 8, 9)."""
    if len(run.force):
        ax.plot(run.force.t_s, run.force['force_n'], lw=0.8, label='measured force')
    if len(run.setpoint):
        t = np.append(run.setpoint.t_s, max(run.duration_s, run.setpoint.t_s[-1]))
        sp = np.append(run.setpoint['setpoint_n'], run.setpoint['setpoint_n'][-1])
        ax.plot(t, sp, lw=1.0, ls='--', drawstyle='steps-post', label='set point')
    ax.set_ylabel('force [N]')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best', fontsize='small')
    if title:
        ax.set_title(title)


def plot_voltage(ax: Axes, run: RunData) -> None:
    """Applied high voltage against time [kV vs s] (Figs. 10, 11).

    Uses the HV monitor; without one, the amplifier command V_sig [V].
    """
    if len(run.hv_voltage):
        ax.plot(run.hv_voltage.t_s, run.hv_voltage['voltage_v'] * 1e-3, lw=0.8, color='C3',
                label='high voltage (monitor)')
        ax.set_ylabel('voltage [kV]')
    elif len(run.command):
        ax.plot(run.command.t_s, run.command['command_v'], lw=0.8, color='C3',
                label='amplifier command V_sig')
        ax.set_ylabel('command [V]')
    ax.set_xlabel('time [s]')
    ax.grid(True, alpha=0.3)
    if ax.lines:
        ax.legend(loc='best', fontsize='small')


def figure_run(run: RunData, title: str | None = None) -> Figure:
    """Force and set point (top) and applied voltage (bottom) of one run."""
    fig, axes = _new_figure(2, 1, width_in=8, height_in=6, sharex=True)
    plot_force(axes[0, 0], run, title or run.label)
    plot_voltage(axes[1, 0], run)
    return fig


def figure_comparison(run_a: RunData, run_b: RunData, labels: Sequence[str] | None = None) -> Figure:
    """Two runs side by side: force and set point above voltage, shared axes per row."""
    labels = list(labels) if labels is not None else [run_a.label, run_b.label]
    if len(labels) != 2:
        raise ValueError(f'labels must name the two runs, got {labels!r}')
    fig, axes = _new_figure(2, 2, width_in=13, height_in=6.5, sharex=True, sharey='row')
    for col, (run, label) in enumerate(zip((run_a, run_b), labels)):
        plot_force(axes[0, col], run, label)
        plot_voltage(axes[1, col], run)
    return fig


def figure_force_vs_voltage(
    voltage_v: np.ndarray, force_n: np.ndarray, model: ForceModel | None = None, title: str | None = None
) -> Figure:
    """Force against high voltage, measured (points) and the model's F(V) (line) (Fig. 7)."""
    fig, axes = _new_figure(1, 1, width_in=7, height_in=5)
    ax = axes[0, 0]
    v = np.asarray(voltage_v, dtype=float)
    ax.plot(v * 1e-3, force_n, '.', ms=2, alpha=0.5, label='measured')
    if model is not None and np.isfinite(v).any():
        grid = np.linspace(np.nanmin(v), np.nanmax(v), 400)
        ax.plot(grid * 1e-3, evaluate_model(model, grid), lw=1.5, color='k', label='model')
    ax.set_xlabel('voltage [kV]')
    ax.set_ylabel('force [N]')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best', fontsize='small')
    if title:
        ax.set_title(title)
    return fig

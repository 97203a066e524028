"""Analysis of recorded runs (numpy, no rclpy): steps, metrics, open-loop error, plots.

* :func:`load_run`: a bag as numpy arrays per topic (:class:`RunData`).
* :func:`detect_steps`, :func:`step_metrics`: rise time, overshoot, settling time,
  steady-state error, IAE, oscillation amplitude and frequency of each set-point step.
* :func:`open_loop_error`: model F(V) against the measured force of a voltage ramp (§5.2).
* :mod:`.plots`: Figs. 7-11 as PNG; :mod:`.report`: Markdown tables and JSON;
  :mod:`.cli`: the ``analyze`` command.
"""

from .loader import RunData, Signal, load_run, sample_and_hold
from .metrics import StepMetrics, step_metrics
from .open_loop import OpenLoopError, open_loop_error, ramp_samples
from .report import RunReport, analyze_run, comparison_table_markdown, steps_table_markdown
from .steps import Step, detect_steps

__all__ = [
    'OpenLoopError',
    'RunData',
    'RunReport',
    'Signal',
    'Step',
    'StepMetrics',
    'analyze_run',
    'comparison_table_markdown',
    'detect_steps',
    'load_run',
    'open_loop_error',
    'ramp_samples',
    'sample_and_hold',
    'step_metrics',
    'steps_table_markdown',
]
